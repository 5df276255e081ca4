"""One browser tab: its scenario, its solver worker, its GUI, its scene and its playback.

The session only builds widgets, posts requests to its worker and draws what comes back; every
number it shows comes from the dmc library (run in the worker) or from its public API.
"""

from __future__ import annotations

import json
import math
import threading
import time
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from app.debounce import Debouncer
from app.figures import CHART_TITLES, FigureJson, placeholder
from app.scene import ChaserScene
from app.worker import SolveWorker
from dmc import LIMITS, PAPER_SCENARIO, InputError, Scenario, Trajectory
from dmc.export import initial_guess_from_sidecar, scenario_from_sidecar
from dmc.planner.scenario import CASE_DESCRIPTIONS, CASES

if TYPE_CHECKING:
    from app.main import Dashboard

DEBOUNCE_S = 0.25
SPEEDS = ("×1", "×2", "×5", "×10", "×20", "×50", "×100")
FPS = 30.0

# input name -> (label, scenario field, index or None, lo, hi, step, unit)
INPUTS: dict[str, tuple[str, str, int | None, float, float, float, str]] = {
    "tx": ("grasp x", "target", 0, -4.0, 4.0, 0.01, "m"),
    "ty": ("grasp y", "target", 1, -4.0, 4.0, 0.01, "m"),
    "tz": ("grasp z", "target", 2, -4.0, 4.0, 0.01, "m"),
    "vx": ("v_final x", "v_final", 0, -0.02, 0.02, 0.0001, "m/s"),
    "vy": ("v_final y", "v_final", 1, -0.02, 0.02, 0.0001, "m/s"),
    "vz": ("v_final z", "v_final", 2, -0.02, 0.02, 0.0001, "m/s"),
    "tau": ("torque limit", "tau_max", None, 0.001, 1.0, 0.001, "N m"),
    "tf": ("final time t_f", "t_f", None, 20.0, 600.0, 1.0, "s"),
}
for _, field, _i, lo, hi, _s, _u in INPUTS.values():  # the GUI ranges lie inside the library's
    assert LIMITS[field][0] <= lo and hi <= LIMITS[field][1]


def _fmt(x: float, unit: str) -> str:
    return f"{x:.4g} {unit}"


class Session:
    """Everything one tab owns. Thread-safe: worker messages arrive on a reader thread."""

    def __init__(self, dash: Dashboard, client: viser.ClientHandle) -> None:
        self.dash = dash
        self.client = client
        self.model = dash.model
        self.scenario: Scenario = PAPER_SCENARIO
        self.result: dict[str, Any] | None = None  # last good plan (worker's "done" message)
        self.traj: Trajectory | None = None
        self.stale_reason: str | None = None
        self.solving_id: int | None = None
        self.compare_rows: dict | None = None
        self.t = 0.0
        self.closed = False
        self.events: list[tuple[float, str, Any]] = []  # (time, kind, detail), for tests
        self.last_input_at: float | None = None
        self.latencies: list[float] = []  # input change -> first frame of the new plan [s]
        self.plan_ready = threading.Condition()
        self.plans_shown = 0
        self._lock = threading.RLock()
        self._debounce = Debouncer(DEBOUNCE_S, self._submit)
        self._quiet = 0  # >0 while the session itself writes input values
        self._last_cursor = 0.0
        self._figs: dict[str, FigureJson] = {}
        self._tour: threading.Thread | None = None
        self._tour_note: Any = None

        # space lighting: a sun and some earthshine, no HDRI (which also keeps software
        # WebGL fast)
        client.scene.configure_environment_map(None)
        client.scene.add_light_ambient("/lights/ambient", intensity=0.9)
        client.scene.add_light_directional(
            "/lights/sun", intensity=2.2, wxyz=(0.88, 0.28, -0.36, 0.12)
        )
        self.scene = ChaserScene(client, self.model)
        self._build_gui()
        self.scene.set_target(np.array(self.scenario.target))
        self.scene.gizmo.on_update(self._on_gizmo)
        self._set_camera_default()
        self.worker = SolveWorker(self._on_worker)
        default = dash.default_plan(timeout=0.0)
        if default is not None:
            self._show_plan(default, from_input=False)
        else:
            self._request_solve(immediate=True)
        threading.Thread(target=self._playback_loop, daemon=True).start()

    # ================================================================ GUI
    def _build_gui(self) -> None:
        gui = self.client.gui
        self.caption = gui.add_markdown("", visible=False)
        with gui.add_folder("Scenario"):
            self.case = gui.add_dropdown(
                "Case",
                CASES,
                initial_value=self.scenario.case,
                hint="; ".join(f"{k}: {v}" for k, v in CASE_DESCRIPTIONS.items()),
            )
            self.case_help = gui.add_markdown(
                f"<small>{CASE_DESCRIPTIONS[self.scenario.case]}</small>"
            )
            self.inputs: dict[str, Any] = {}
            for key, (label, field, idx, lo, hi, step, unit) in INPUTS.items():
                val = getattr(self.scenario, field)
                val = val[idx] if idx is not None else val
                h = gui.add_slider(
                    f"{label} [{unit}]",
                    lo,
                    hi,
                    step,
                    float(val),
                    hint=f"allowed {lo:g} ... {hi:g} {unit}",
                )
                h.on_update(lambda ev, k=key: self._on_input(k))
                self.inputs[key] = h
            self.case.on_update(lambda ev: self._on_input("case"))
            self.input_msg = gui.add_markdown("")
            row = gui.add_button_group("Presets", ("Paper scenario", "Reset to last plan"))
            row.on_click(lambda ev: self._on_preset(ev.target.value))
        with gui.add_folder("Solver"):
            self.status = gui.add_markdown("Starting the solver...")
            self.progress = gui.add_progress_bar(0.0, animated=True, visible=False)
            self.cancel_btn = gui.add_button("Cancel solve", color="red", disabled=True)
            self.cancel_btn.on_click(lambda ev: self.cancel())
        with gui.add_folder("Playback"):
            self.playing = gui.add_checkbox("Playing", True)
            self.time = gui.add_slider("Time [s]", 0.0, self.scenario.t_f, 0.1, 0.0)
            self.time.on_update(self._on_scrub)
            self.speed = gui.add_dropdown(
                "Speed",
                SPEEDS,
                initial_value="×10",
                hint="the manoeuvre takes minutes; ×10 plays 100 s in 10 s",
            )
            self.loop = gui.add_checkbox("Loop", True)
            self.ghost = gui.add_checkbox(
                "Ghost: no wheel compensation",
                False,
                hint="the same arm motion with idle wheels: the base turns",
            )
            self.ghost.on_update(lambda ev: self.scene.set_ghost_visible(self.ghost.value))
            home = gui.add_button("Reset view")
            home.on_click(lambda ev: self._set_camera_default())
        with gui.add_folder("Results"):
            self.results_md = gui.add_markdown("")
        with gui.add_folder("Charts"):
            tabs = gui.add_tab_group()
            self.plots: dict[str, Any] = {}
            for key, title in CHART_TITLES.items():
                with tabs.add_tab(title):
                    self._figs[key] = placeholder(title)
                    self.plots[key] = gui.add_plotly(self._figs[key], aspect=1.15)  # type: ignore[arg-type]
        with gui.add_folder("Compare C1 / C2 / C3", expand_by_default=False):
            self.compare_btn = gui.add_button("Solve all three cases")
            self.compare_btn.on_click(lambda ev: self.compare())
            self.compare_md = gui.add_markdown("")
        with gui.add_folder("Export", expand_by_default=False):
            b1 = gui.add_button("Download trajectory CSV")
            b1.on_click(lambda ev: self._download("csv"))
            b2 = gui.add_button("Download JSON sidecar")
            b2.on_click(lambda ev: self._download("sidecar"))
            b3 = gui.add_button("Download scenario JSON")
            b3.on_click(lambda ev: self._download("scenario"))
            up = gui.add_upload_button("Load scenario JSON", mime_type="application/json")
            up.on_upload(lambda ev: self._on_upload(ev.target.value))
        with gui.add_folder("Presentation", expand_by_default=False):
            self.present = gui.add_checkbox(
                "Presentation mode", False, hint="larger text, clean scene"
            )
            self.present.on_update(lambda ev: self.set_presentation(self.present.value))
            tour = gui.add_button("Guided tour: C1, then C2, then C3")
            tour.on_click(lambda ev: self.start_tour())
            self.style = gui.add_html("")

    def _set_camera_default(self) -> None:
        from app.main import HOME_VIEW

        cam = self.client.camera
        cam.position, cam.look_at = HOME_VIEW

    # ================================================================ inputs
    def _scenario_from_inputs(self) -> Scenario:
        vals = {k: float(h.value) for k, h in self.inputs.items()}
        for key, (label, _f, _i, lo, hi, _s, unit) in INPUTS.items():
            v = vals[key]
            if not math.isfinite(v) or v < lo - 1e-12 or v > hi + 1e-12:
                raise InputError(
                    label, f"{v} {unit} is outside the allowed range [{lo:g}, {hi:g}] {unit}"
                )
        return self.scenario.with_(
            case=str(self.case.value),
            target=(vals["tx"], vals["ty"], vals["tz"]),
            v_final=(vals["vx"], vals["vy"], vals["vz"]),
            tau_max=vals["tau"],
            t_f=vals["tf"],
        )

    def _on_input(self, key: str) -> None:
        if self._quiet:
            return
        self.last_input_at = time.perf_counter()
        self.case_help.content = f"<small>{CASE_DESCRIPTIONS.get(str(self.case.value), '')}</small>"
        target = np.array([float(self.inputs[k].value) for k in ("tx", "ty", "tz")])
        lo, hi = INPUTS["tx"][3], INPUTS["tx"][4]
        if key in ("tx", "ty", "tz") and np.all((target >= lo) & (target <= hi)):
            self.scene.set_target(target)
        self._request_solve()

    def _on_gizmo(self, event: Any) -> None:
        pos = np.asarray(event.target.position, dtype=float)
        self.scene.set_target(pos, move_gizmo=False)
        if event.phase != "end":
            return
        lo, hi = INPUTS["tx"][3], INPUTS["tx"][4]
        if np.any(pos < lo) or np.any(pos > hi):
            self.input_msg.content = (
                f"**Grasp point out of range:** each axis must lie in "
                f"[{lo:g}, {hi:g}] m; the gizmo was put back."
            )
            self.scene.set_target(np.array(self.scenario.target))
            return
        self.write_inputs(self.scenario.with_(target=tuple(float(v) for v in pos)))
        self.last_input_at = time.perf_counter()
        self._request_solve(immediate=True)

    def write_inputs(self, s: Scenario) -> None:
        """Put a scenario's values into the widgets without triggering solves."""
        self._quiet += 1
        try:
            for key, (_l, field, idx, lo, hi, _s, _u) in INPUTS.items():
                v = getattr(s, field)
                v = float(v[idx] if idx is not None else v)
                self.inputs[key].value = min(max(v, lo), hi)
            self.case.value = s.case
            self.case_help.content = f"<small>{CASE_DESCRIPTIONS[s.case]}</small>"
        finally:
            self._quiet -= 1
        self.scene.set_target(np.array(s.target))

    def apply_scenario(self, s: Scenario, initial_guess: list | None = None) -> None:
        """Load a whole scenario (preset, upload, tour) and solve it; an uploaded file's
        recorded solver start, if any, reproduces its plan exactly."""
        self.scenario = s
        self.write_inputs(s)
        self.last_input_at = time.perf_counter()
        self._debounce.cancel()
        self._submit(s, initial_guess if initial_guess is not None else "default")

    def _on_preset(self, which: str) -> None:
        if which == "Paper scenario":
            self.apply_scenario(PAPER_SCENARIO.with_(case=str(self.case.value)))
        elif self.result is not None:
            self.apply_scenario(Scenario.from_dict(self.result["scenario"]))

    def _on_upload(self, uploaded: Any) -> None:
        try:
            text = uploaded.content.decode("utf-8")
            s = scenario_from_sidecar(text)
            x0 = initial_guess_from_sidecar(json.loads(text))
            for label, field, idx, lo, hi, _st, unit in INPUTS.values():
                v = getattr(s, field)
                v = float(v[idx] if idx is not None else v)
                if not lo <= v <= hi:
                    raise InputError(
                        field,
                        f"{label} = {v:g} {unit} is outside the dashboard's "
                        f"range [{lo:g}, {hi:g}] {unit}",
                    )
        except (InputError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            self._notify("Scenario not loaded", f"{uploaded.name}: {exc}", "red")
            return
        self._notify("Scenario loaded", uploaded.name, "green")
        self.apply_scenario(s, None if x0 is None else x0.tolist())

    # ================================================================ solving
    def _request_solve(self, immediate: bool = False, scenario: Scenario | None = None) -> None:
        if immediate:
            self._debounce.cancel()
            self._submit(scenario)
        else:
            self._debounce.trigger()

    def _submit(self, scenario: Scenario | None = None, start: list | str | None = None) -> None:
        """Post a solve. ``start``: None warm-starts from the last plan of the same case,
        "default" uses the default initial guess, a list is the solver's x0."""
        if self.closed:
            return
        try:
            s = scenario if scenario is not None else self._scenario_from_inputs()
        except InputError as exc:
            self.input_msg.content = f"**Not solved:** {exc}"
            return
        self.input_msg.content = ""
        warm = start if isinstance(start, list) else None
        if (
            start is None
            and self.result is not None
            and self.result["scenario"]["case"] == s.case
            and self.result["scenario"]["n_knots"] == s.n_knots
        ):
            warm = self.result["x"]
        with self._lock:
            self.scenario = s
            self.solving_id = self.worker.submit("solve", s.to_dict(), warm)
        self.events.append(
            (time.perf_counter(), "submit", dict(s.to_dict(), warm=warm is not None))
        )
        self.status.content = f"**Solving {s.case}...**"
        self.progress.visible = True
        self.progress.value = 5.0
        self.cancel_btn.disabled = False

    def cancel(self) -> None:
        self.worker.cancel()
        self.status.content = "Cancelled. " + self._kept_text()
        self.progress.visible = False
        self.cancel_btn.disabled = True

    def compare(self) -> None:
        try:
            s = self._scenario_from_inputs()
        except InputError as exc:
            self.input_msg.content = f"**Not solved:** {exc}"
            return
        self.compare_md.content = "Solving C1, C2 and C3..."
        with self._lock:
            self.solving_id = self.worker.submit("compare", s.to_dict())
        self.cancel_btn.disabled = False

    def _kept_text(self) -> str:
        return "The last good plan stays on screen." if self.result is not None else ""

    def _on_worker(self, msg: dict[str, Any]) -> None:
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
            self.status.content = f"**Solver restarted** ({msg['reason']}). {self._kept_text()}"
            self.progress.visible = False
            self.cancel_btn.disabled = True
            return
        if msg.get("id") != self.solving_id:
            return  # stale
        if kind == "figures":
            self._set_figures(msg["figures"])
            return
        if kind == "progress":
            self.status.content = (
                f"**Solving {self.scenario.case}**: iteration {msg['iteration']}, "
                f"constraint violation {msg['violation']:.2e}, {msg['elapsed_s']:.2f} s"
            )
            self.progress.value = min(95.0, 5.0 + 4.0 * msg["iteration"])
            return
        self.progress.visible = False
        self.cancel_btn.disabled = True
        if kind == "done":
            self._show_plan(msg, from_input=True)
        elif kind == "compared":
            self._show_compare(msg["rows"])
        elif kind in ("infeasible", "invalid", "error"):
            reason = msg["message"]
            self.stale_reason = reason
            label = {
                "infeasible": "No feasible plan",
                "invalid": "Input refused",
                "error": "Solver error",
            }[kind]
            self.status.content = f"**{label}:** {reason}\n\n{self._kept_text()}"
            self._render_results()
            self._notify(label, reason, "red")
            with self.plan_ready:
                self.plan_ready.notify_all()
        elif kind == "cancelled" and not msg.get("stale"):
            self.status.content = "Cancelled. " + self._kept_text()

    def _show_plan(self, msg: dict[str, Any], from_input: bool) -> None:
        traj = Trajectory.from_table(np.asarray(msg["table"]))
        ghost = Trajectory.from_table(np.asarray(msg["ghost"])) if "ghost" in msg else None
        s = Scenario.from_dict(msg["scenario"])
        with self._lock:
            self.result, self.traj, self.stale_reason = msg, traj, None
            self.t = 0.0
        self._quiet += 1
        try:
            self.time.max = s.t_f
            self.time.value = 0.0
        finally:
            self._quiet -= 1
        self.scene.set_plan(traj, ghost, np.asarray(s.v_final))
        if from_input and self.last_input_at is not None:
            self.latencies.append(time.perf_counter() - self.last_input_at)
        self._set_figures(msg.get("figures", {}))
        rep = msg["report"]
        self.status.content = (
            f"**Solved {s.case}** in {rep['solve_s']:.2f} s, {rep['iterations']} iterations."
        )
        self._render_results()
        with self.plan_ready:
            self.plans_shown += 1
            self.plan_ready.notify_all()

    def _set_figures(self, figures: dict[str, Any]) -> None:
        for key, fig in figures.items():
            if key in self.plots:
                self._figs[key] = FigureJson.compact(fig)
                self.plots[key].figure = self._figs[key].with_cursor(self.t)  # type: ignore[assignment]
        if figures:
            self.events.append((time.perf_counter(), "charts", None))

    def _render_results(self) -> None:
        if self.result is None:
            self.results_md.content = "No plan yet."
            return
        m, s = self.result["metrics"], Scenario.from_dict(self.result["scenario"])
        warn = ""
        if self.stale_reason:
            warn = f"**⚠ Last good plan** (the latest request failed: {self.stale_reason})\n\n"
        piv = self.result.get("pivots")
        moving = ", ".join(str(j) for j in m["moving_joints"])
        self.results_md.content = warn + "\n".join(
            [
                f"| {s.case} | value |",
                "|---|---|",
                f"| path length Υ | {m['path_length_m']:.4f} m |",
                f"| Sm | {m['Sm']:.3f} rad/s ({m['Sm_deg']:.2f} deg/s) |",
                f"| Sr | {m['Sr']:.3f} N m |",
                f"| max \\|τ_r\\| | {m['max_abs_tau_Nm']:.4f} of {s.tau_max:g} N m |",
                f"| final position error | {m['final_position_error_m'] * 1e3:.2e} mm |",
                f"| final velocity error | {m['final_velocity_error_mps']:.1e} m/s |",
                f"| max base rotation | {m['max_base_attitude_deviation_rad']:.1e} rad |",
                f"| moving joints | {moving}{' (QR pivots)' if piv else ''} |",
                f"| Δt of the sums | {m['sample_dt_s']:g} s |",
            ]
        )

    def _show_compare(self, rows: dict[str, Any]) -> None:
        self.compare_rows = rows
        lines = ["| case | Sm [deg/s] | Sr [N m] | Υ [m] | solve [s] |", "|---|---|---|---|---|"]
        for c, r in rows.items():
            m, rep = r["metrics"], r["report"]
            lines.append(
                f"| {c} | {m['Sm_deg']:.2f} | {m['Sr']:.3f} | "
                f"{m['path_length_m']:.4f} | {rep['solve_s']:.2f} |"
            )
        lines.append("\nPaths in the scene: C1 blue, C2 red, C3 green.")
        self.compare_md.content = "\n".join(lines)
        self.scene.set_compare_paths({c: np.asarray(r["ee"]) for c, r in rows.items()})
        self.status.content = "**Compared C1, C2, C3.**"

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
        elif what == "sidecar":
            name = f"dmc_plan_{case}.json"
            data = json.dumps(self.result["sidecar"], indent=2).encode()
        else:
            name = f"dmc_scenario_{case}.json"
            body = {
                "scenario": self.result["scenario"],
                "initial_guess": self.result["sidecar"]["initial_guess"],
            }
            data = json.dumps(body, indent=2).encode()
        self.client.send_file_download(name, data, save_immediately=True)

    # ================================================================ playback
    def _on_scrub(self, event: Any) -> None:
        if self._quiet:
            return
        self.t = float(self.time.value)
        self.scene.show_frame(self.t)
        self._update_cursors(force=True)

    def _update_cursors(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_cursor < 0.5:
            return
        self._last_cursor = now
        for key, h in self.plots.items():
            if self._figs[key].fig.get("data"):
                h.figure = self._figs[key].with_cursor(self.t)  # type: ignore[assignment]

    def _playback_loop(self) -> None:
        last = time.monotonic()
        while not self.closed:
            time.sleep(1.0 / FPS)
            now = time.monotonic()
            dt, last = now - last, now
            traj = self.traj
            if traj is None or not self.playing.value:
                continue
            speed = float(str(self.speed.value).lstrip("×"))
            t = self.t + dt * speed
            if t > traj.t[-1]:
                t = 0.0 if self.loop.value else float(traj.t[-1])
            self.t = t
            try:
                self.scene.show_frame(t)
                self._quiet += 1
                try:
                    self.time.value = round(t, 1)
                finally:
                    self._quiet -= 1
                self._update_cursors()
            except Exception:  # a closed client mid-frame
                if self.closed:
                    return

    # ================================================================ presentation
    def set_presentation(self, on: bool) -> None:
        self.scene.set_clean(on)
        self.style.content = (
            "<style>body, .mantine-Text-root, .mantine-InputWrapper-label, "
            "button, input { font-size: 1.2rem !important; }</style>"
            if on
            else ""
        )
        self.client.gui.configure_theme(
            control_width="large",
            dark_mode=True,
            show_share_button=False,
            brand_color=(255, 140, 40),
        )
        self.caption.visible = on

    def start_tour(self) -> None:
        if self._tour is not None and self._tour.is_alive():
            return
        self._tour = threading.Thread(target=self._run_tour, daemon=True)
        self._tour.start()

    TOUR = (
        (
            "C1",
            "**C1 — arm rates as variables.** The solver shapes all seven joint-rate "
            "profiles; the wheels follow eq. (4) and the base never turns.",
        ),
        (
            "C2",
            "**C2 — wheel rates, pseudoinverse.** The wheels are the input; the arm takes "
            "their momentum with the least joint motion (eq. 3).",
        ),
        (
            "C3",
            "**C3 — wheel rates, QR basic solution.** Only three joints move; the rest of "
            "the arm rides along as one rigid link.",
        ),
    )

    def _run_tour(self) -> None:
        self.present.value = True
        self.playing.value = True
        self.speed.value = "×20"
        self.loop.value = False
        for i, (case, text) in enumerate(self.TOUR):
            if self.closed:
                return
            self.caption.content = f"### Step {i + 1} of 3\n{text}"
            self._tour_caption(f"Step {i + 1} of 3", text)
            n = self.plans_shown
            self.apply_scenario(PAPER_SCENARIO.with_(case=case))
            if not self.wait_for_plan(n + 1, timeout=60):
                self.caption.content = "Tour stopped: no plan arrived."
                return
            self._fly_camera(i)
            traj = self.traj
            end = time.monotonic() + (traj.t[-1] / 20.0 if traj is not None else 5.0) + 1.0
            while time.monotonic() < end and not self.closed:
                time.sleep(0.1)
        done = "The base attitude stayed fixed in all three cases: Distributed Momentum Control."
        self.caption.content = f"### Tour done\n{done}"
        self._tour_caption("Tour done", done)

    def _tour_caption(self, title: str, text: str) -> None:
        """The step's caption over the scene (a notification that stays until the next)."""
        if self._tour_note is not None:
            self._tour_note.remove()
        self._tour_note = self.client.add_notification(
            title, text.replace("**", ""), with_close_button=False, color="orange"
        )

    def _fly_camera(self, step: int) -> None:
        views = [
            ((-1.2, -6.4, 3.6), (1.1, -1.3, 1.3)),
            ((-6.0, -3.0, 4.0), (1.2, -1.2, 1.5)),
            ((2.0, -7.5, 7.0), (1.4, -1.5, 1.6)),
        ]
        (p1, l1) = views[step % len(views)]
        cam = self.client.camera
        p0, l0 = np.asarray(cam.position), np.asarray(cam.look_at)
        for k in range(1, 31):
            a = 0.5 - 0.5 * math.cos(math.pi * k / 30)
            with self.client.atomic():
                cam.position = tuple(p0 + a * (np.asarray(p1) - p0))
                cam.look_at = tuple(l0 + a * (np.asarray(l1) - l0))
            time.sleep(1 / 30)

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
