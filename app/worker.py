"""The solver process (``_serve``): requests come down a pipe, progress and results go back.

The page never waits on a solve: the pool (``app.pool``) sends one request at a time and reads
the answers on a reader thread. The newest request wins: the process skips requests that are
already stale and its progress callback stops a solve as soon as the shared ``latest`` value
no longer holds its id. :class:`SolveWorker` is a private process (a pool of one).
"""

from __future__ import annotations

import signal
import time
import traceback
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

Message = dict[str, Any]

#: Seconds a solve may ignore a cancel before the worker is killed and replaced.
KILL_AFTER_S = 3.0
#: SLSQP iterations of a live re-plan (gizmo dragged): warm-started from the plan on screen,
#: a few iterations restore every constraint for a grasp point a few mm away, and the preview
#: stops at the first iterate that keeps them all (``until_feasible``; going on to shorten
#: the path, C2's iterates left the constraints again and most previews were not shown); the
#: path is polished by the full solve on release. A preview that is not feasible is not shown.
LIVE_MAXITER = 10


def answer(msg: Message, send: Callable[[Message], None], wanted: Callable[[], bool]) -> None:
    """Answer one request (``solve``, ``compare`` or ``sweep``) of the dashboard: progress and
    the result go out through ``send``; ``wanted()`` turning false stops a solve (answered
    ``cancelled``). Runs in a pool process (``_serve``) or on a Dask worker
    (``app.dask_pool``); the model is loaded once per process."""
    import json
    import os

    from dmc import CancelledError, DmcError, InfeasiblePlanError, InputError, Scenario, plan
    from dmc.charts import all_figures
    from dmc.collision import clearance_by, collision_model, trajectory_distances
    from dmc.export import sidecar
    from dmc.rollout import without_wheels
    from dmc.sweep.rows import solve_batch, worker_model

    model = worker_model(msg.get("urdf"), msg.get("urdf_name") or "chaser.urdf")
    kind, rid = msg.get("type"), msg.get("id")

    def solve_one(sc: dict, warm: Any, want_figures: bool, live: bool = False) -> Message:
        t0 = time.perf_counter()

        def progress(p) -> bool:
            send(
                {
                    "type": "progress",
                    "id": rid,
                    "iteration": p.iteration,
                    "objective": p.objective,
                    "violation": p.violation,
                    "elapsed_s": time.perf_counter() - t0,
                }
            )
            return wanted()

        scenario = Scenario.from_dict(sc)
        x0 = warm_start(warm)
        if live:  # a preview while the gizmo moves: the first feasible warm iterate, no retries
            res = plan(
                model, scenario, warm_start=x0, progress=progress, maxiter=LIVE_MAXITER,
                until_feasible=True, fallback=False,
            )  # fmt: skip
        else:
            res = plan(model, scenario, warm_start=x0, progress=progress)
        out: Message = {
            "type": "done",
            "id": rid,
            "pid": os.getpid(),
            "scenario": scenario.to_dict(),
            "table": res.trajectory.table(),
            "metrics": res.metrics.to_dict(),
            "report": res.report.to_dict(),
            "x": res.x.tolist(),
            "hessian": None if res.hessian is None else res.hessian.tolist(),
            "pivots": None if res.pivots is None else list(res.pivots),
            "sidecar": sidecar(res, model),
            # least distance of each body at each sample (the scene tints links by it)
            "body_clearance": {
                k: v.tolist()
                for k, v in clearance_by(
                    collision_model(model, scenario.target_body),
                    trajectory_distances(model, scenario, res.trajectory.q_arm),
                    "body",
                ).items()
            },
        }
        if want_figures:  # the animation can start before the charts are built
            ghost = without_wheels(model, res.trajectory)
            out["ghost"] = ghost.table()
            out["total_s"] = time.perf_counter() - t0
            send(out)
            plans = {scenario.case: res.trajectory}
            figs = all_figures(model, plans, scenario, {scenario.case: ghost})
            return {
                "type": "figures",
                "id": rid,
                "figures": {k: json.loads(f.to_json()) for k, f in figs.items()},
            }
        out["total_s"] = time.perf_counter() - t0
        out["final"] = True  # no charts follow
        return out

    try:
        if kind == "solve":  # a live re-plan (gizmo dragged) skips the charts
            live = bool(msg.get("live"))
            send(solve_one(msg["scenario"], msg.get("warm"), not live, live))
        elif kind == "sweep":  # a line of a dashboard sweep (dmc.sweep.rows)
            job = msg["scenario"]
            records = solve_batch(
                job["spec"],
                job["digest"],
                list(job["rows"]),
                msg.get("urdf"),
                msg.get("urdf_name") or "chaser.urdf",
            )
            send({"type": "sweep_rows", "id": rid, "records": records})
        else:
            rows = {}
            for case in ("C1", "C2", "C3"):
                sc = dict(msg["scenario"], case=case)
                try:
                    r = solve_one(sc, None, False)
                except InfeasiblePlanError as e:  # one case's refusal is a result too
                    rows[case] = {"infeasible": str(e), "constraint": e.constraint}
                    continue
                rows[case] = {
                    "metrics": r["metrics"],
                    "report": r["report"],
                    "ee": r["table"][:, 31:34],  # ee_x, ee_y, ee_z
                }
            send({"type": "compared", "id": rid, "rows": rows})
    except CancelledError:
        send({"type": "cancelled", "id": rid, "stale": False})
    except InfeasiblePlanError as e:
        send(
            {
                "type": "infeasible",
                "id": rid,
                "constraint": e.constraint,
                "violation": e.violation,
                "message": str(e),
                # a grasp point out of reach: one within reach near it (the page offers it)
                "suggested_target": e.suggested_target,
                # a live preview's last iterate: the next preview starts from it
                "x": e.x.tolist() if e.x is not None and msg.get("live") else None,
                "hessian": (
                    e.hessian.tolist() if e.hessian is not None and msg.get("live") else None
                ),
            }
        )
    except InputError as e:
        send({"type": "invalid", "id": rid, "field": e.field, "message": str(e)})
    except DmcError as e:
        send({"type": "error", "id": rid, "message": str(e)})
    except Exception as e:  # a bug must not take the worker down silently
        send(
            {
                "type": "error",
                "id": rid,
                "message": f"{type(e).__name__}: {e}",
                "traceback": traceback.format_exc(),
            }
        )


def _serve(conn: Connection, latest: Any) -> None:  # runs in the child process
    from dmc import PAPER_SCENARIO, plan
    from dmc.sweep.rows import worker_model

    # Ctrl-C in the dashboard's terminal reaches the whole process group: the dashboard stops
    # its solvers itself (a "stop" message, or the pipe's end), so they do not die of it with
    # a traceback each
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    plan(worker_model(), PAPER_SCENARIO)  # load the compiled kernels before the first request
    conn.send({"type": "ready"})
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        while conn.poll():  # only the newest request matters
            newer = conn.recv()
            if msg.get("type") == "solve":
                conn.send({"type": "cancelled", "id": msg["id"], "stale": True})
            msg = newer
        kind, rid = msg.get("type"), msg.get("id")
        if kind == "stop":
            return
        if kind == "crash":  # test hook: die like a segfaulting solver would
            import os

            os._exit(17)
        if kind == "hang":  # test hook: a solve stuck where it never checks for a stop
            time.sleep(3600)
        if kind not in ("solve", "compare", "sweep"):
            continue
        if latest.value != rid:
            conn.send({"type": "cancelled", "id": rid, "stale": True})
            continue
        answer(msg, conn.send, lambda rid=rid: latest.value == rid)


class SolveWorker:
    """A private solver process (a pool of one, ``app.pool``): for the dashboard's start-up
    solve and for tests. Same interface as a tab's :class:`~app.pool.PoolChannel`.

    Args:
        on_message: called on a background thread with every message from the worker
            (``progress``, ``done`` then ``figures`` for a solve, ``compared``, ``infeasible``,
            ``invalid``, ``error``, ``cancelled``) and with
            ``{"type": "restarted", "reason": ...}`` after a replacement.
    """

    def __init__(self, on_message: Callable[[Message], None]) -> None:
        from app.pool import SolverPool

        self._pool = SolverPool(1)
        self._channel = self._pool.channel(on_message)
        self.ready = self._pool.ready

    @property
    def pid(self) -> int | None:
        return self._pool.pids[0]

    @property
    def restarts(self) -> int:
        return self._pool.restarts

    def submit(
        self,
        kind: str,
        scenario: dict,
        warm: list | dict | None = None,
        extra: dict | None = None,
        interrupt: bool = True,
    ) -> int:
        """Queue a ``solve`` or ``compare`` request; returns its id. Older requests go stale."""
        return self._channel.submit(kind, scenario, warm, extra, interrupt)

    def cancel(self) -> None:
        """Stop the running solve; kill the worker if it does not stop in time."""
        self._channel.cancel()

    def crash_for_test(self) -> None:
        self._channel.crash_for_test()

    def close(self) -> None:
        self._channel.close()
        self._pool.close()


def warm_start(warm: Any) -> Any:
    """A request's warm start (a ``dmc.WarmStart`` or None) from None, the solver's x (a
    list), or {"x": list, "hessian": list or None} (SLSQP's Hessian factor at x, from the
    plan it came from)."""
    import numpy as np

    from dmc import WarmStart

    if warm is None:
        return None
    if isinstance(warm, dict):
        h = warm.get("hessian")
        return WarmStart(
            np.asarray(warm["x"], dtype=float), None if h is None else np.asarray(h, dtype=float)
        )
    return WarmStart(np.asarray(warm, dtype=float))
