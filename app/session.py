"""One browser tab: its scenario, its solver worker, its GUI, its scene and its playback.

The session only builds widgets, posts requests to its worker and draws what comes back; every
number it shows comes from the dmc library (run in the worker) or from its public API.
"""

from __future__ import annotations

import json
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from app.debounce import Debouncer
from app.figures import CHART_TITLES, FigureJson, placeholder
from app.panels import (
    INPUTS,
    Panels,
    check_inputs,
    compare_markdown,
    input_values,
    results_markdown,
    spin_from_inputs,
    spin_rate_and_axis,
    start_angles_from_text,
    start_angles_text,
)
from app.presentation import STYLE, Presentation
from app.scene import ChaserScene
from app.sweep_panel import SweepPanel
from app.tour import HOME_VIEW, Tour
from dmc import PAPER_SCENARIO, ChaserModel, DmcError, InputError, Scenario, Trajectory
from dmc.capture import target_motion
from dmc.export import other_robot, scenario_from_sidecar, warm_start_from_sidecar
from dmc.planner.scenario import CASE_DESCRIPTIONS, check_scenario
from dmc.replay import replay_html

if TYPE_CHECKING:
    from app.main import Dashboard

DEBOUNCE_S = 0.25
LIVE_PERIOD_S = 0.1  # [s] while the gizmo is dragged, a new live re-plan at most this often
TARGET_KEYS = ("tx", "ty", "tz")
FPS = 30.0  # playback frames per second, by default (Dashboard(fps=...), dmc-dashboard --fps)
MIN_FPS, MAX_FPS = 1.0, 60.0


def _valid(values: dict[str, float]) -> bool:
    try:
        check_inputs(values)
    except InputError:
        return False
    return True


class QuietWrites:
    """Whether the session itself is writing input widgets, per thread. viser runs a widget's
    update callbacks synchronously in the thread that assigns its value, so a callback asks
    only about its own thread: a user's scrub arriving while the playback loop writes the time
    slider is not taken for the loop's own write (it was, and was dropped: the scene stayed at
    the loop's frame)."""

    def __init__(self) -> None:
        self._local = threading.local()

    def __bool__(self) -> bool:
        return getattr(self._local, "depth", 0) > 0

    @contextmanager
    def __call__(self) -> Iterator[None]:
        self._local.depth = getattr(self._local, "depth", 0) + 1
        try:
            yield
        finally:
            self._local.depth -= 1


class Session:
    """Everything one tab owns. Thread-safe: worker messages arrive on a reader thread."""

    def __init__(self, dash: Dashboard, client: viser.ClientHandle) -> None:
        self.dash = dash
        self.client = client
        self.model = dash.model
        self.robot = dash.robot  # the chaser's URDF text for the solver (None: the package's)
        self.scenario: Scenario = PAPER_SCENARIO
        self.result: dict[str, Any] | None = None  # last good plan (worker's "done" message)
        self.traj: Trajectory | None = None
        self.stale_reason: str | None = None
        #: the grasp point [m] the last "out of reach" refusal suggested (offered by a button)
        self.suggested_target: tuple[float, ...] | None = None
        self.solving_id: int | None = None
        self._live_ids: set[int] = set()  # live re-plans (gizmo drag) whose plan may still show
        self._shown_id = 0  # request id of the plan on screen
        self._last_live = 0.0
        self._drag_seen = -1e9  # [s] monotonic time of the last drag update of the gizmo
        # the last live preview's iterate and Hessian factor ({"x", "hessian"}), if not shown
        self._live_start: dict | None = None
        self.compare_rows: dict | None = None
        self.t = 0.0
        self.closed = False
        self.events: list[tuple[float, str, Any]] = []  # (time, kind, detail), for tests
        self.last_input_at: float | None = None
        self.latencies: list[float] = []  # input change -> first frame of the new plan [s]
        self.plan_ready = threading.Condition()
        self.plans_shown = 0
        self._lock = threading.RLock()
        # the playback loop's frame and a scrub never interleave: a frame computed before a
        # pause would otherwise be drawn after the scrub that followed it
        self._frame_lock = threading.RLock()
        self._slider_t = 0.0  # the time slider's value as this session last wrote it [s]
        self._debounce = Debouncer(DEBOUNCE_S, self._submit)
        self._quiet = QuietWrites()  # true while this thread writes input values itself
        self._last_cursor = 0.0
        self._figs: dict[str, FigureJson]
        self.tour: Tour | None = None
        self.presentation: Presentation | None = None

        # space lighting: a sun and some earthshine, no HDRI (which also keeps software
        # WebGL fast)
        client.scene.configure_environment_map(None)
        client.scene.add_light_ambient("/lights/ambient", intensity=0.9)
        client.scene.add_light_directional(
            "/lights/sun", intensity=2.2, wxyz=(0.88, 0.28, -0.36, 0.12)
        )
        self.scene = ChaserScene(client, self.model)
        self.scene.show_start(self.scenario.q0_arm, self.scenario.q0_rw)
        self.ui = Panels(client.gui, self.scenario)
        self.ui.chaser_md.content = _chaser_text(self.model)
        self.sweep = SweepPanel(client.gui, self)
        self._figs = {key: placeholder(title) for key, title in CHART_TITLES.items()}
        self._wire()
        self.scene.set_target(np.array(self.scenario.target))
        self.scene.gizmo.on_update(self._on_gizmo)
        self._set_camera_default()
        self.worker = dash.pool.channel(self._on_worker)  # the shared solver pool
        default = dash.default_plan(timeout=0.0)
        if default is not None:
            self._show_plan(default, from_input=False)
        else:
            self._request_solve(immediate=True)
        threading.Thread(target=self._playback_loop, daemon=True).start()

    # ================================================================ GUI
    def _wire(self) -> None:
        ui = self.ui
        for key, h in ui.inputs.items():
            h.on_update(lambda ev, k=key: self._on_input(k))
        ui.case.on_update(lambda ev: self._on_input("case"))
        for h in (ui.spin_rate, ui.spin_axis, ui.match):
            h.on_update(lambda ev: self._on_input("spin"))
        ui.q0.on_update(lambda ev: self._on_input("q0"))
        ui.presets.on_click(lambda ev: self._on_preset(ev.target.value))
        ui.cancel_btn.on_click(lambda ev: self.cancel())
        ui.reach_btn.on_click(lambda ev: self.move_within_reach())
        ui.time.on_update(self._on_scrub)
        ui.ghost.on_update(lambda ev: self.scene.set_ghost_visible(ui.ghost.value))
        ui.home.on_click(lambda ev: self._set_camera_default())
        ui.compare_btn.on_click(lambda ev: self.compare())
        for what, button in ui.downloads.items():
            button.on_click(lambda ev, w=what: self._download(w))
        ui.upload.on_upload(lambda ev: self._on_upload(ev.target.value))
        ui.urdf_upload.on_upload(lambda ev: self._on_urdf_upload(ev.target.value))
        ui.present.on_update(lambda ev: self.set_presentation(ui.present.value))
        ui.tour.on_click(lambda ev: self.start_tour())

    def _set_camera_default(self) -> None:
        cam = self.client.camera
        cam.position, cam.look_at = HOME_VIEW

    # ================================================================ inputs
    def _scenario_from_inputs(self) -> Scenario:
        vals = {k: float(h.value) for k, h in self.ui.inputs.items()}
        check_inputs(vals)
        return self.scenario.with_(
            case=str(self.ui.case.value),
            target=(vals["tx"], vals["ty"], vals["tz"]),
            v_final=(vals["vx"], vals["vy"], vals["vz"]),
            tau_max=vals["tau"],
            t_f=vals["tf"],
            clearance=vals["clr"],
            target_spin=spin_from_inputs(
                float(self.ui.spin_rate.value), tuple(self.ui.spin_axis.value)
            ),
            match_orientation=bool(self.ui.match.value),
            q0_arm=self._start_angles(),
        )

    def _start_angles(self) -> tuple[float, ...]:
        """φ_m(t_0) [rad] from the start angles input: the scenario's own while its text is
        unchanged (the text rounds them to 6 digits)."""
        text = str(self.ui.q0.value)
        if text == start_angles_text(self.scenario):
            return tuple(self.scenario.q0_arm)
        return start_angles_from_text(text)

    def _on_input(self, key: str) -> None:
        if self._quiet:
            return
        self.last_input_at = time.perf_counter()
        self.ui.case_help.content = (
            f"<small>{CASE_DESCRIPTIONS.get(str(self.ui.case.value), '')}</small>"
        )
        if key in TARGET_KEYS:
            target = {k: float(self.ui.inputs[k].value) for k in TARGET_KEYS}
            if _valid(target):
                self.scene.set_target(np.array(list(target.values())))
        self._request_solve()

    def move_within_reach(self) -> None:
        """Move the grasp point to the one the last "out of reach" refusal suggested, and
        solve there."""
        target = self.suggested_target
        if target is None:
            return
        self._solve_now(self.scenario.with_(target=tuple(float(v) for v in target)))

    def _on_gizmo(self, event: Any) -> None:
        """Dragging the grasp point re-plans live: at most every LIVE_PERIOD_S a warm-started
        solve of the newest position is queued without stopping the one running, and each
        plan is shown as it lands; on release the final position is solved (with charts)."""
        pos = np.asarray(event.target.position, dtype=float)
        self.scene.set_target(pos, move_gizmo=False)
        try:
            check_inputs(dict(zip(TARGET_KEYS, pos.tolist(), strict=True)))
        except InputError as exc:
            if event.phase != "end":
                return  # the drag may come back into range
            self.ui.input_msg.content = (
                f"**Grasp point out of range:** {exc}; the gizmo was put back."
            )
            self.scene.set_target(np.array(self.scenario.target))
            return
        s = self.scenario.with_(target=tuple(float(v) for v in pos))
        now = time.perf_counter()
        self._drag_seen = time.monotonic() if event.phase != "end" else -1e9
        if event.phase != "end":
            if now - self._last_live >= LIVE_PERIOD_S:
                self._last_live = now
                self.write_inputs(s, move_gizmo=False, keys=TARGET_KEYS)
                self.last_input_at = now
                self._submit(s, live=True)
            return
        self._solve_now(s)

    def _solve_now(self, s: Scenario, start: dict | str | None = None) -> None:
        """Show scenario ``s`` in the inputs and solve it at once (no debounce); ``start`` as
        in :meth:`_submit`."""
        self.write_inputs(s)
        self.last_input_at = time.perf_counter()
        self._debounce.cancel()
        self._submit(s, start)

    def write_inputs(
        self, s: Scenario, move_gizmo: bool = True, keys: tuple[str, ...] | None = None
    ) -> None:
        """Put a scenario's values into the widgets without triggering solves (``keys``: only
        those number inputs, as during a drag of the grasp point)."""
        with self._quiet():
            for key, v in input_values(s).items():
                if keys is not None and key not in keys:
                    continue
                lo, hi = INPUTS[key][3], INPUTS[key][4]
                self.ui.inputs[key].value = min(max(v, lo), hi)
            if keys is None:
                self.ui.case.value = s.case
                ax = tuple(float(a) for a in self.ui.spin_axis.value)
                rate, axis = spin_rate_and_axis(s, (ax[0], ax[1], ax[2]))
                self.ui.spin_rate.value = rate
                self.ui.spin_axis.value = axis
                self.ui.match.value = s.match_orientation
                self.ui.q0.value = start_angles_text(s)
                self.ui.case_help.content = f"<small>{CASE_DESCRIPTIONS[s.case]}</small>"
        self.scene.set_target(np.array(s.target), move_gizmo=move_gizmo)

    def apply_scenario(self, s: Scenario, initial_guess: dict | None = None) -> None:
        """Load a whole scenario (preset, upload, tour) and solve it; an uploaded file's
        recorded solver start ({"x", "hessian"}), if any, reproduces its plan exactly."""
        self.scenario = s
        self._solve_now(s, initial_guess if initial_guess is not None else "default")

    def _on_preset(self, which: str) -> None:
        if which == "Paper scenario":
            self.apply_scenario(PAPER_SCENARIO.with_(case=str(self.ui.case.value)))
        elif self.result is not None:
            self.apply_scenario(Scenario.from_dict(self.result["scenario"]))

    def _on_upload(self, uploaded: Any) -> None:
        try:
            text = uploaded.content.decode("utf-8")
            s = scenario_from_sidecar(text)
            data = json.loads(text)
            start = warm_start_from_sidecar(data)
            check_inputs(input_values(s))
        except (InputError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            self._notify("Scenario not loaded", f"{uploaded.name}: {exc}", "red")
            return
        other = other_robot(self.model, data) if isinstance(data, dict) else None
        if other is None:
            self._notify("Scenario loaded", uploaded.name, "green")
        else:  # solved for this tab's chaser, which is not the one the file was planned for
            here = Path(self.model.urdf_path).name
            self._notify(
                "Scenario loaded for another chaser",
                f"{uploaded.name} was planned for {other}; it is solved here for {here} "
                "(Load chaser URDF to plan for that robot)",
                "yellow",
            )
        self.apply_scenario(s, None if start is None else _warm_message(start.x, start.hessian))

    def _on_urdf_upload(self, uploaded: Any) -> None:
        """Load another chaser for this tab: refused (the robot kept) if it does not follow
        the contract or the scenario does not fit it; else drawn and the scenario solved."""
        name = Path(str(uploaded.name)).name or "uploaded.urdf"
        try:
            text = uploaded.content.decode("utf-8")
            # no meshes come with an upload: a place where none are, so the shapes are drawn
            model = ChaserModel.from_urdf_text(text, Path(tempfile.gettempdir()) / "dmc" / name)
            check_scenario(self.scenario, model)
        except (DmcError, UnicodeDecodeError) as exc:
            self._notify("Chaser not loaded", f"{name}: {exc}", "red")
            self.ui.input_msg.content = f"**Chaser not loaded** ({name}): {exc}"
            return
        self.set_chaser(model, {"urdf": text, "urdf_name": name})
        self._notify("Chaser loaded", f"{name}: solving the scenario for it", "green")

    def set_chaser(self, model: ChaserModel, robot: dict | None) -> None:
        """Plan for ``model`` (its URDF text in ``robot`` for the solvers) from now on."""
        with self._lock:
            self.model, self.robot = model, robot
            self.result, self.traj = None, None
        self.scene.remove()  # (its nodes go first: the new ones take the same names)
        scene = ChaserScene(self.client, model)
        scene.show_start(self.scenario.q0_arm, self.scenario.q0_rw)
        scene.set_target(np.array(self.scenario.target))
        scene.gizmo.on_update(self._on_gizmo)
        scene.set_clean(self.presentation is not None)
        self.scene = scene
        self.ui.chaser_md.content = _chaser_text(model)
        self.ui.input_msg.content = ""
        self.apply_scenario(self.scenario)

    # ================================================================ solving
    def _request_solve(self, immediate: bool = False, scenario: Scenario | None = None) -> None:
        if immediate:
            self._debounce.cancel()
            self._submit(scenario)
        else:
            self._debounce.trigger()

    def _submit(
        self, scenario: Scenario | None = None, start: dict | str | None = None, live: bool = False
    ) -> None:
        """Post a solve. ``start``: None warm-starts from the last plan of the same case (its
        x and SLSQP's Hessian factor), "default" uses the default initial guess, a dict
        {"x", "hessian"} is the solver's start. ``live`` (a
        dragged gizmo): the running solve is not stopped, its plan still shows, no charts."""
        if self.closed:
            return
        try:
            s = scenario if scenario is not None else self._scenario_from_inputs()
        except InputError as exc:
            self.ui.input_msg.content = f"**Not solved:** {exc}"
            return
        self.ui.input_msg.content = ""
        if not live:
            self.suggested_target = None
            self.ui.reach_btn.visible = False
        warm = start if isinstance(start, dict) else None
        if (
            start is None
            and self.result is not None
            and self.result["scenario"]["case"] == s.case
            and self.result["scenario"]["n_knots"] == s.n_knots
            and self.result["scenario"]["target_spin"] == list(s.target_spin)
            and self.result["scenario"]["match_orientation"] == s.match_orientation
            and self.result["scenario"]["q0_arm"] == list(s.q0_arm)
        ):  # a warm start is for a small change: not for another tumble or capture rule
            warm = _warm_message(self.result["x"], self.result.get("hessian"))
            if live and self._live_start is not None:
                warm = self._live_start  # the last preview's iterate, if it was not shown
        if not live:
            self._live_start = None
        extra = dict(self.robot or {}, live=True) if live else self.robot
        # under the lock until the status is written: the answer (a grasp point refused
        # before solving comes back in milliseconds) is handled after it, never overwritten
        with self._lock:
            self.scenario = s
            self.solving_id = self.worker.submit(
                "solve", s.to_dict(), warm, extra, interrupt=not live
            )
            if live:
                self._live_ids.add(self.solving_id)
            else:
                self._live_ids.clear()
            self.events.append(
                (time.perf_counter(), "submit", dict(s.to_dict(), warm=warm is not None))
            )
            self.ui.status.content = f"**Solving {s.case}...**"
            self.ui.progress.visible = True
            self.ui.progress.value = 5.0
            self.ui.cancel_btn.disabled = False

    def cancel(self) -> None:
        self.worker.cancel()
        self.ui.status.content = "Cancelled. " + self._kept_text()
        self.ui.progress.visible = False
        self.ui.cancel_btn.disabled = True

    def compare(self) -> None:
        try:
            s = self._scenario_from_inputs()
        except InputError as exc:
            self.ui.input_msg.content = f"**Not solved:** {exc}"
            return
        self.ui.compare_md.content = "Solving C1, C2 and C3..."
        with self._lock:
            self.solving_id = self.worker.submit("compare", s.to_dict(), None, self.robot)
            self.ui.cancel_btn.disabled = False

    def _kept_text(self) -> str:
        return "The last good plan stays on screen." if self.result is not None else ""

    def _on_worker(self, msg: dict[str, Any]) -> None:
        # each solver process's messages arrive on its own thread: one message at a time here,
        # so that two live plans landing together cannot both pass the newest-plan check or
        # rebuild the scene's plan handles at once (the session's lock: a submit, which holds
        # it, may deliver a "cancelled" in its own thread)
        with self._lock:
            self._handle_worker(msg)

    def _handle_worker(self, msg: dict[str, Any]) -> None:
        if self.closed:
            return
        kind = msg["type"]
        self.events.append(
            (
                time.perf_counter(),
                kind,
                {k: v for k, v in msg.items() if k in ("id", "message", "reason")},
            )
        )
        if kind == "restarted":
            self._notify(
                "Solver restarted",
                f"The solver process was replaced: {msg['reason']}."
                f" {self._kept_text()} Change an input to solve again.",
                "yellow",
            )
            self.ui.status.content = f"**Solver restarted** ({msg['reason']}). {self._kept_text()}"
            self.ui.progress.visible = False
            self.ui.cancel_btn.disabled = True
            return
        rid = msg.get("id")
        if rid != self.solving_id and not (rid in self._live_ids and kind in ("done", "figures")):
            return  # stale (a live re-plan's plan still shows when it lands)
        if kind == "done" and rid in self._live_ids:
            if rid is not None and rid < self._shown_id:
                return  # a newer plan is on screen already
            self._live_ids.difference_update({i for i in self._live_ids if i < rid})
        if kind == "done" and rid is not None:
            self._shown_id = rid
            self._live_start = None
        if kind == "figures":
            self._set_figures(msg["figures"])
            return
        if kind == "progress":
            if rid in self._live_ids:
                return  # a live preview takes a few iterations: its plan shows as it lands
            self.ui.status.content = (
                f"**Solving {self.scenario.case}**: iteration {msg['iteration']}, "
                f"constraint violation {msg['violation']:.2e}, {msg['elapsed_s']:.2f} s"
            )
            self.ui.progress.value = min(95.0, 5.0 + 4.0 * msg["iteration"])
            return
        self.ui.progress.visible = False
        self.ui.cancel_btn.disabled = True
        if kind == "done":
            self._show_plan(msg, from_input=True)
        elif kind == "compared":
            self._show_compare(msg["rows"])
        elif kind in ("infeasible", "invalid", "error") and rid in self._live_ids:
            # a preview of a drag that found no plan in its few iterations: no alarm, the last
            # plan stays and the full solve on release has the last word; the next preview
            # goes on from where this one stopped (nearer the hand than the plan on screen)
            if msg.get("x") is not None:
                self._live_start = _warm_message(msg["x"], msg.get("hessian"))
            self.ui.status.content = (
                "**Live preview:** no plan here within a preview's iterations; the last plan "
                "stays on screen, and the grasp point is solved in full when you let go."
            )
        elif kind in ("infeasible", "invalid", "error"):
            reason = msg["message"]
            self.stale_reason = reason
            label = {
                "infeasible": "No feasible plan",
                "invalid": "Input refused",
                "error": "Solver error",
            }[kind]
            self.ui.status.content = f"**{label}:** {reason}\n\n{self._kept_text()}"
            if msg.get("suggested_target") is not None:
                self.suggested_target = tuple(msg["suggested_target"])
                self.ui.reach_btn.visible = True
            self._render_results()
            self._notify(label, reason, "red")
            with self.plan_ready:
                self.plan_ready.notify_all()
        elif kind == "cancelled" and not msg.get("stale"):
            self.ui.status.content = "Cancelled. " + self._kept_text()

    def _show_plan(self, msg: dict[str, Any], from_input: bool) -> None:
        traj = Trajectory.from_table(np.asarray(msg["table"]))
        ghost = Trajectory.from_table(np.asarray(msg["ghost"])) if "ghost" in msg else None
        s = Scenario.from_dict(msg["scenario"])
        # a live preview (gizmo dragged) is shown at the grasp, t_f, and holds still there
        # while the drag goes on (``_playback_loop``): each new preview would restart the
        # animation anyway, and software WebGL animating took 1.6 of the 2 cores here
        t_show = float(traj.t[-1]) if msg.get("id") in self._live_ids else 0.0
        with self._lock:
            self.result, self.traj, self.stale_reason = msg, traj, None
            self.t = t_show
        with self._quiet(), self._frame_lock:
            self.ui.time.max = s.t_f
            self.ui.time.value = round(t_show, 1)
            self._slider_t = self.ui.time.value
        self.scene.set_target_body(s.target_body)
        self.scene.set_plan(
            traj,
            ghost,
            target_motion(s).capture_velocity(s.v_final),
            msg.get("body_clearance"),
            s.clearance,
            t_show,
        )
        if from_input and self.last_input_at is not None:
            self.latencies.append(time.perf_counter() - self.last_input_at)
        self._set_figures(msg.get("figures", {}))
        rep = msg["report"]
        self.ui.status.content = (
            f"**Solved {s.case}** in {rep['solve_s']:.2f} s, {rep['iterations']} iterations."
        )
        self._render_results()
        with self.plan_ready:
            self.plans_shown += 1
            self.plan_ready.notify_all()

    def _set_figures(self, figures: dict[str, Any]) -> None:
        for key, fig in figures.items():
            if key in self.ui.plots:
                self._figs[key] = FigureJson.compact(fig)
                self.ui.plots[key].figure = self._figs[key].with_cursor(self.t)  # type: ignore[assignment]
        if figures:
            self._on_presentation(lambda p: p.refresh())
        if figures:
            self.events.append((time.perf_counter(), "charts", None))

    def _render_results(self) -> None:
        self.ui.results_md.content = results_markdown(self.result, self.stale_reason)

    def _show_compare(self, rows: dict[str, Any]) -> None:
        self.compare_rows = rows
        self.ui.compare_md.content = compare_markdown(rows)
        self.scene.set_compare_paths({c: np.asarray(r["ee"]) for c, r in rows.items() if "ee" in r})
        self.ui.status.content = "**Compared C1, C2, C3.**"

    def wait_for_plan(self, count: int, timeout: float = 30.0) -> bool:
        """Block until ``plans_shown >= count`` (tests and the tour)."""
        end = time.monotonic() + timeout
        with self.plan_ready:
            while self.plans_shown < count:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self.plan_ready.wait(left)
        return True

    # ================================================================ export
    def _download(self, what: str) -> None:
        if self.result is None or self.traj is None:
            self._notify("Nothing to export", "No plan has been solved yet.", "yellow")
            return
        case = self.result["scenario"]["case"]
        if what == "csv":
            name, data = f"dmc_plan_{case}.csv", self.traj.to_csv_text().encode()
        elif what == "replay":
            name = f"dmc_replay_{case}.html"
            data = replay_html(self.model, self.traj, self.result["sidecar"]).encode()
        elif what == "sidecar":
            name = f"dmc_plan_{case}.json"
            data = json.dumps(self.result["sidecar"], indent=2).encode()
        else:
            name = f"dmc_scenario_{case}.json"
            body = {
                "scenario": self.result["scenario"],
                "initial_guess": self.result["sidecar"]["initial_guess"],
                "initial_hessian": self.result["sidecar"].get("initial_hessian"),
            }
            data = json.dumps(body, indent=2).encode()
        self.client.send_file_download(name, data, save_immediately=True)

    # ================================================================ playback
    def _on_scrub(self, event: Any) -> None:
        if self._quiet:
            return
        # the value this scrub set, read before waiting for a playback frame in progress
        t = float(self.ui.time.value)
        with self._frame_lock:
            self.t = t
            self._slider_t = self.ui.time.value
            self.scene.show_frame(t)
        self._update_cursors(force=True)

    def _update_cursors(self, force: bool = False) -> None:
        """Move the charts' time cursors (each re-sends its figure: at most every 0.5 s, and
        not while the grasp point is dragged, when the charts wait for the released plan and
        the browser's time goes to the live plans)."""
        now = time.monotonic()
        if not force and (now - self._last_cursor < 0.5 or self._dragging(now)):
            return
        self._last_cursor = now
        for key, h in self.ui.plots.items():
            if self._figs[key].fig.get("data"):
                h.figure = self._figs[key].with_cursor(self.t)  # type: ignore[assignment]
        self._on_presentation(lambda p: p.refresh())

    def _dragging(self, now: float) -> bool:
        """Whether the grasp point's gizmo is being dragged (a lost "end" event counts as
        one 1 s after the last update)."""
        return now - self._drag_seen < 1.0

    def _playback_loop(self) -> None:
        last = time.monotonic()
        while not self.closed:
            time.sleep(1.0 / self.dash.fps)
            now = time.monotonic()
            dt, last = now - last, now
            traj = self.traj
            if traj is None or not self.ui.playing.value or self._dragging(now):
                continue
            speed = float(str(self.ui.speed.value).lstrip("×"))
            try:
                with self._frame_lock:
                    if not self.ui.playing.value:  # paused while this frame was due
                        continue
                    if self.ui.time.value != self._slider_t:
                        continue  # a scrub set the slider since this loop did: its frame wins
                    t = self.t + dt * speed
                    if t > traj.t[-1]:
                        t = 0.0 if self.ui.loop.value else float(traj.t[-1])
                    self.t = t
                    # the slider first, the frame after: a scrub that lands while the frame is
                    # drawn keeps its value (it waits for this frame, then shows its own)
                    with self._quiet():
                        self.ui.time.value = round(t, 1)
                    self._slider_t = self.ui.time.value
                    self.scene.show_frame(t)
                self._update_cursors()
            except Exception:  # a closed client mid-frame
                if self.closed:
                    return

    # ================================================================ presentation
    def set_presentation(self, on: bool) -> None:
        """Presentation layout on or off (see ``app.presentation``); off also ends the tour."""
        self.scene.set_clean(on)
        self.ui.style.content = STYLE if on else ""
        self.client.gui.configure_theme(
            control_width="large",
            dark_mode=True,
            show_share_button=False,
            brand_color=(255, 140, 40),
        )
        self.ui.caption.visible = on
        with self._lock:
            if on and self.presentation is None:
                self.presentation = Presentation(self)
            elif not on and self.presentation is not None:
                self.presentation.close()
                self.presentation = None
                if self.tour is not None:
                    self.tour.command("exit")

    def start_tour(self) -> None:
        if self.tour is not None and self.tour.running:
            return
        if not self.ui.present.value:
            self.ui.present.value = True  # runs set_presentation(True)
        self.tour = Tour(self)
        self.tour.start()

    def on_tour_button(self, label: str) -> None:
        """The presentation panel's buttons (and the keys that click them)."""
        if label == "Exit":
            self.ui.present.value = False  # runs set_presentation(False)
            return
        if self.tour is None or not self.tour.running:
            if label == "Next ▶":
                self.start_tour()
            return
        self.tour.command({"◀ Back": "back", "Next ▶": "next"}.get(label, "pause"))

    def set_tour_paused(self, paused: bool) -> None:
        self.ui.playing.value = not paused
        self._on_presentation(lambda p: p.set_paused(paused))

    def show_tour_chart(self, key: str) -> None:
        self._on_presentation(lambda p: p.show_chart(key))

    def _on_presentation(self, act: Callable[[Presentation], None]) -> None:
        """Run ``act`` on the presentation panel if it is open, under the session's lock: the
        tour, playback and result threads use the panel while the user may close it (a closed
        panel's handles are removed, and viser refuses to assign to them)."""
        with self._lock:
            if self.presentation is not None:
                act(self.presentation)

    def restart_playback(self, speed: float) -> None:
        """Play the plan shown from t = 0 at ``speed`` (once)."""
        self.ui.speed.value = f"×{speed:g}"
        self.ui.loop.value = False
        self.t = 0.0
        self.ui.playing.value = True

    def figure(self, key: str) -> FigureJson:
        """The current figure of chart ``key`` (side-panel layout)."""
        return self._figs[key]

    def show_caption(self, title: str, text: str) -> None:
        """A tour caption: in the presentation panel (large) and in the control panel."""
        self.ui.caption.content = f"### {title}\n{text}"
        self._on_presentation(lambda p: p.show_caption(title, text))

    # ================================================================ misc
    def _notify(self, title: str, body: str, color: str) -> None:
        try:
            self.client.add_notification(title, body, auto_close_seconds=8.0, color=color)  # type: ignore[call-overload]
        except Exception:
            pass

    def close(self) -> None:
        self.closed = True
        self._debounce.cancel()
        self.worker.close()
        self.sweep.close()


def _chaser_text(model: ChaserModel) -> str:
    """The Scenario folder's line saying which robot the tab plans for."""
    return f"<small>Chaser: {Path(model.urdf_path).name} (SHA-256 {model.urdf_sha256[:12]})</small>"


def _warm_message(x: Any, hessian: Any) -> dict:
    """A solve request's warm start: x and SLSQP's Hessian factor as lists (arrays or lists
    in; a factor of None: unknown, SLSQP starts from the identity)."""
    return {"x": _as_list(x), "hessian": None if hessian is None else _as_list(hessian)}


def _as_list(a: Any) -> list:
    return a if isinstance(a, list) else np.asarray(a, dtype=float).tolist()
