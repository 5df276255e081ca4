"""``dmc-dashboard``: serve the mission planner's dashboard (see ../shared/contract.md).

dmc-dashboard [--host 127.0.0.1] [--port 8080] [--workers N] [--scheduler ADDRESS] [--urdf PATH]
"""

from __future__ import annotations

import argparse
import errno
import os
import socket
import sys
import threading
import time
import warnings
from pathlib import Path
from typing import Any

import viser

from app.pool import SolverPool
from app.session import FPS, MAX_FPS, MIN_FPS, Session
from app.tour import HOME_VIEW
from dmc import PAPER_SCENARIO, ChaserModel, DmcError, InputError
from dmc.cli import whole_number

# a tab that closes while its playback thread draws a frame: viser drops the update (nothing to
# deliver it to) and says so; that is how a closed tab should end, not news for the terminal
warnings.filterwarnings(
    "ignore", message="Queued a GuiUpdateMessage on a closed connection", category=UserWarning
)


class PortInUseError(RuntimeError):
    pass


def _check_port(host: str, port: int) -> None:
    if port == 0:
        return
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # TIME_WAIT is not "in use"
        try:
            s.bind((host, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise PortInUseError(
                    f"port {port} on {host} is already in use; pass --port with a free port"
                ) from None
            raise


class Dashboard:
    """The web app: one viser server, one :class:`Session` per browser tab.

    Args:
        host, port: where to listen (port 0 picks a free one; a taken port is an error).
        workers: solver processes shared by every tab (default: the number of cores).
        scheduler: an existing Dask scheduler's address: every tab's solves and sweeps run on
            that cluster instead (``app.dask_pool``).
        urdf: the chaser's robot description (default the package's); a tab can load another.
        fps: playback frames per second sent to each tab (1-60; each frame is a render in the
            browser, costly where it renders without a GPU).
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 8080,
        workers: int | None = None,
        scheduler: str | None = None,
        urdf: str | None = None,
        fps: float = FPS,
    ) -> None:
        if not (MIN_FPS <= fps <= MAX_FPS):  # also NaN
            raise InputError("fps", f"{fps} is outside {MIN_FPS:g}..{MAX_FPS:g} frames per second")
        #: playback frames per second that each tab's animation is sent at
        self.fps = float(fps)
        _check_port(host, port)
        self.model = ChaserModel.from_urdf() if urdf is None else ChaserModel.from_urdf(urdf)
        #: the chaser every tab starts with, as the solver requests carry it (None: the package's)
        self.robot = (
            None
            if urdf is None
            else {"urdf": Path(urdf).read_text(), "urdf_name": Path(self.model.urdf_path).name}
        )
        self.sessions: dict[int, Session] = {}
        self._default: dict[str, Any] | None = None
        #: why the paper scenario has no plan for this chaser (its start-up solve's answer)
        self.default_refusal: str | None = None
        self._pending_default: dict[str, Any] = {}
        self._default_ready = threading.Event()
        self.pool: SolverPool | DaskPool
        if scheduler:
            from app.dask_pool import DaskPool

            self.pool = DaskPool(scheduler)
        else:
            self.pool = SolverPool(workers or os.cpu_count() or 1)
        try:
            self._prewarm = self.pool.channel(self._on_prewarm)
            self._prewarm.submit("solve", PAPER_SCENARIO.to_dict(), None, self.robot)
            self.server = viser.ViserServer(host=host, port=port, label="dmc", verbose=False)
            if port != 0 and self.server.get_port() != port:
                raise PortInUseError(f"port {port} on {host} is already in use")
            self.server.gui.configure_theme(
                dark_mode=True,
                control_width="large",
                show_share_button=False,
                brand_color=(255, 140, 40),
            )
            self.server.scene.set_up_direction("+z")
            cam = self.server.initial_camera
            cam.position, cam.look_at = HOME_VIEW
            self.server.on_client_connect(self._connect)
            self.server.on_client_disconnect(self._disconnect)
        except BaseException:  # refused, or Ctrl-C while starting: what started goes too
            if hasattr(self, "server"):
                self.server.stop()
            self.pool.close()
            raise

    @property
    def url(self) -> str:
        host = self.server.get_host()
        return f"http://{host}:{self.server.get_port()}"

    def _on_prewarm(self, msg: dict[str, Any]) -> None:
        kind = msg["type"]
        if kind == "done":
            self._pending_default = msg
            return
        if kind == "figures":
            self._default = dict(self._pending_default, figures=msg["figures"])
        elif kind in ("infeasible", "invalid", "error", "restarted"):
            # a chaser that does not plan the paper's scenario (out of its reach, say): the
            # tabs solve it themselves and show why, rather than wait for a plan
            self.default_refusal = str(msg.get("message") or msg.get("reason"))
        else:
            return  # progress
        self._default_ready.set()
        threading.Thread(target=self._prewarm.close, daemon=True).start()

    def default_plan(self, timeout: float = 0.0) -> dict[str, Any] | None:
        """The paper scenario's plan (solved at start-up), if ready within ``timeout`` [s]."""
        self._default_ready.wait(timeout)
        return self._default

    def _connect(self, client: viser.ClientHandle) -> None:
        self.default_plan(timeout=20.0)
        self.sessions[client.client_id] = Session(self, client)

    def _disconnect(self, client: viser.ClientHandle) -> None:
        s = self.sessions.pop(client.client_id, None)
        if s is not None:
            s.close()

    def stop(self) -> None:
        for s in list(self.sessions.values()):
            s.close()
        self.sessions.clear()
        self._prewarm.close()
        self.server.stop()
        self.pool.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="dmc-dashboard", description=__doc__.splitlines()[0])
    ap.add_argument("--host", default="127.0.0.1", help="interface to listen on (default loopback)")
    ap.add_argument("--port", type=whole_number, default=8080, help="TCP port (default 8080)")
    ap.add_argument(
        "--workers",
        type=whole_number,
        default=None,
        metavar="N",
        help="solver processes shared by all tabs (default: the number of cores)",
    )
    ap.add_argument(
        "--urdf",
        default=None,
        metavar="PATH",
        help="the chaser's robot description (default: the package's assets/chaser.urdf)",
    )
    ap.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run every solve and sweep on this existing Dask cluster (tcp://host:port)",
    )
    ap.add_argument(
        "--fps",
        type=float,
        default=FPS,
        metavar="N",
        help=f"playback frames per second (default {FPS:g}; a browser that renders without a "
        "GPU spends most of two cores on 30: 5-10 keeps the machine free)",
    )
    a = ap.parse_args(argv)
    if a.workers is not None and a.workers < 1:
        print(f"dmc-dashboard: error: --workers {a.workers} must be at least 1", file=sys.stderr)
        return 2
    if not 0 <= a.port <= 65535:
        print(f"dmc-dashboard: error: --port {a.port} is outside 0..65535", file=sys.stderr)
        return 2
    try:
        dash = Dashboard(a.host, a.port, a.workers, a.scheduler, a.urdf, a.fps)
    except (PortInUseError, DmcError) as exc:
        text = str(exc)
        if isinstance(exc, InputError) and exc.field in ("scheduler", "fps"):
            text = "--" + text  # named as the option, as the other errors are
        print(f"dmc-dashboard: error: {text}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # while starting: the solver processes go with this one
        print("dmc-dashboard: interrupted while starting", file=sys.stderr)
        return 130
    try:  # Ctrl-C from here on stops the dashboard and its solvers, and exits 0
        ready = dash.default_plan(timeout=30.0) is not None
        state = "solved" if ready else "solving"
        if dash.default_refusal is not None:
            state = f"no plan for this chaser: {dash.default_refusal}"
        print(f"dmc dashboard: {dash.url}  (paper scenario {state}; Ctrl-C stops)", flush=True)
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        dash.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
