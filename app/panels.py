"""The side panel of one tab: every widget, and the markdown the results are shown in.

Widgets only; :class:`app.session.Session` wires their callbacks. The markdown renderers are
pure functions of the worker's result messages (testable without a server).
"""

from __future__ import annotations

import math
from typing import Any

import viser

from app.figures import CHART_TITLES, placeholder
from dmc import LIMITS, InputError, Scenario
from dmc.planner.scenario import CASE_DESCRIPTIONS, CASES, MAX_SPIN_DEG_S

SPEEDS = ("×1", "×2", "×5", "×10", "×20", "×50", "×100")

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
    "clr": ("clearance", "clearance", None, 0.0, 0.5, 0.005, "m"),
}
for _, _field, _i, _lo, _hi, _s, _u in INPUTS.values():  # GUI ranges lie inside the library's
    assert LIMITS[_field][0] <= _lo and _hi <= LIMITS[_field][1]


def input_values(s: Scenario) -> dict[str, float]:
    """The value of every input (key of :data:`INPUTS`) that scenario ``s`` sets."""
    out = {}
    for key, (_label, field, idx, *_rest) in INPUTS.items():
        v = getattr(s, field)
        out[key] = float(v[idx] if idx is not None else v)
    return out


def spin_rate_and_axis(
    s: Scenario, axis_if_still: tuple[float, float, float] = (0.0, 0.0, 1.0)
) -> tuple[float, tuple[float, float, float]]:
    """(rate [deg/s], unit axis) of a scenario's target spin (``axis_if_still`` when it does
    not spin)."""
    w = [float(x) for x in s.target_spin]
    n = math.sqrt(sum(x * x for x in w))
    if n == 0.0:
        return 0.0, axis_if_still
    return math.degrees(n), (w[0] / n, w[1] / n, w[2] / n)


def spin_from_inputs(rate_deg_s: float, axis: tuple[float, ...]) -> tuple[float, float, float]:
    """The scenario's target_spin [rad/s] from the spin inputs; refuses (naming the input) a
    rate out of range or a zero axis."""
    if not math.isfinite(rate_deg_s) or not 0.0 <= rate_deg_s <= MAX_SPIN_DEG_S + 1e-12:
        raise InputError(
            "target spin",
            f"{rate_deg_s:g} deg/s is outside the allowed range [0, {MAX_SPIN_DEG_S:g}] deg/s",
        )
    if rate_deg_s == 0.0:
        return (0.0, 0.0, 0.0)
    n = math.sqrt(sum(float(a) ** 2 for a in axis))
    if not math.isfinite(n) or n < 1e-6:
        raise InputError("spin axis", f"{list(axis)} has no direction: give a non-zero axis")
    w = math.radians(rate_deg_s) / n
    x, y, z = (float(a) * w for a in axis)
    return (x, y, z)


def start_angles_text(s: Scenario) -> str:
    """The start angles input's text: φ_m(t_0) of scenario ``s`` in degrees, as ``dmc plan
    --q0-deg`` takes them."""
    return ", ".join(f"{math.degrees(a):.6g}" for a in s.q0_arm)


def start_angles_from_text(text: str) -> tuple[float, ...]:
    """φ_m(t_0) (7,) [rad] from the start angles input (7 numbers in degrees, separated by
    commas or spaces); refuses, naming the input, anything else. The joint limits are the
    chaser's, checked with the scenario."""
    parts = [p for p in text.replace(",", " ").split() if p]
    try:
        deg = [float(p) for p in parts]
    except ValueError:
        raise InputError("start angles", f"{text!r} is not 7 numbers [deg]") from None
    if len(deg) != 7 or not all(math.isfinite(v) for v in deg):
        raise InputError(
            "start angles", f"{text!r} is not 7 finite numbers [deg] (one per arm joint)"
        )
    return tuple(math.radians(v) for v in deg)


def check_inputs(values: dict[str, float]) -> None:
    """Raise :class:`InputError` naming the first input outside its range (or not finite)."""
    for key, v in values.items():
        label, _field, _idx, lo, hi, _step, unit = INPUTS[key]
        if not math.isfinite(v) or v < lo - 1e-12 or v > hi + 1e-12:
            raise InputError(
                label, f"{v:g} {unit} is outside the allowed range [{lo:g}, {hi:g}] {unit}"
            )


class Panels:
    """The widgets of one tab (all handles are public attributes)."""

    def __init__(self, gui: viser.GuiApi, scenario: Scenario) -> None:
        self.inputs: dict[str, Any] = {}
        self.plots: dict[str, Any] = {}
        self.caption = gui.add_markdown("", visible=False)
        with gui.add_folder("Scenario"):
            self.case = gui.add_dropdown(
                "Case",
                CASES,
                initial_value=scenario.case,
                hint="; ".join(f"{k}: {v}" for k, v in CASE_DESCRIPTIONS.items()),
            )
            self.case_help = gui.add_markdown(f"<small>{CASE_DESCRIPTIONS[scenario.case]}</small>")
            self.chaser_md = gui.add_markdown("")
            initial = input_values(scenario)
            for key, (label, _field, _idx, lo, hi, step, unit) in INPUTS.items():
                self.inputs[key] = gui.add_slider(
                    f"{label} [{unit}]",
                    lo,
                    hi,
                    step,
                    initial[key],
                    hint=f"allowed {lo:g} ... {hi:g} {unit}",
                )
            rate, axis = spin_rate_and_axis(scenario)
            self.spin_rate = gui.add_slider(
                "target spin [deg/s]",
                0.0,
                MAX_SPIN_DEG_S,
                0.1,
                rate,
                hint=f"the target's tumble rate about its centre, 0 ... {MAX_SPIN_DEG_S:g} deg/s",
            )
            self.spin_axis = gui.add_vector3(
                "spin axis [-]",
                axis,
                min=(-1.0, -1.0, -1.0),
                max=(1.0, 1.0, 1.0),
                step=0.01,
                hint="direction of the spin, inertial frame (normalised; not all zero)",
            )
            self.match = gui.add_checkbox(
                "Match orientation at capture",
                scenario.match_orientation,
                hint="gripper axis along the handle's approach axis at t_f, turning with the "
                "target (C1, C4)",
            )
            self.q0 = gui.add_text(
                "start angles [deg]",
                start_angles_text(scenario),
                hint="the arm's joint angles at t_0, arm_joint1 ... arm_joint7 (the chaser "
                "starts at rest)",
            )
            self.input_msg = gui.add_markdown("")
            self.presets = gui.add_button_group("Presets", ("Paper scenario", "Reset to last plan"))
        with gui.add_folder("Solver"):
            self.status = gui.add_markdown("Starting the solver...")
            self.progress = gui.add_progress_bar(0.0, animated=True, visible=False)
            self.cancel_btn = gui.add_button("Cancel solve", color="red", disabled=True)
            self.reach_btn = gui.add_button(
                "Move the grasp point within reach",
                visible=False,
                hint="to the point the refusal names: near the closest one the arm gets to",
            )
        with gui.add_folder("Playback"):
            self.playing = gui.add_checkbox("Playing", True)
            self.time = gui.add_slider("Time [s]", 0.0, scenario.t_f, 0.1, 0.0)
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
            self.home = gui.add_button("Reset view", color="gray")
        with gui.add_folder("Results"):
            self.results_md = gui.add_markdown("")
        with gui.add_folder("Charts"):
            tabs = gui.add_tab_group()
            for key, title in CHART_TITLES.items():
                with tabs.add_tab(title):
                    self.plots[key] = gui.add_plotly(placeholder(title), aspect=1.15)  # type: ignore[arg-type]
        with gui.add_folder("Compare C1 / C2 / C3", expand_by_default=False):
            self.compare_btn = gui.add_button("Solve all three cases")
            self.compare_md = gui.add_markdown("")
        with gui.add_folder("Export", expand_by_default=False):
            self.downloads = {
                "csv": gui.add_button("Download trajectory CSV"),
                "sidecar": gui.add_button("Download JSON sidecar"),
                "scenario": gui.add_button("Download scenario JSON"),
                "replay": gui.add_button(
                    "Download replay (HTML)", hint="one file that plays this plan offline"
                ),
            }
            self.upload = gui.add_upload_button("Load scenario JSON", mime_type="application/json")
            self.urdf_upload = gui.add_upload_button(
                "Load chaser URDF",
                mime_type="*/*",
                hint="another chaser that follows the contract; meshes are not uploaded: its "
                "bodies are drawn from their collision shapes",
            )
        with gui.add_folder("Presentation", expand_by_default=False):
            self.present = gui.add_checkbox(
                "Presentation mode",
                False,
                hint="scene and one large chart, large text; Escape leaves",
            )
            self.tour = gui.add_button("Guided tour: C1, then C2, then C3")
            self.style = gui.add_html("")


def results_markdown(result: dict[str, Any] | None, stale_reason: str | None) -> str:
    """The Results table of a plan (the worker's ``done`` message)."""
    if result is None:
        return "No plan yet."
    m, s = result["metrics"], Scenario.from_dict(result["scenario"])
    warn = ""
    if stale_reason:
        warn = f"**⚠ Last good plan** (the latest request failed: {stale_reason})\n\n"
    piv = result.get("pivots")
    moving = ", ".join(str(j) for j in m["moving_joints"])
    rows = [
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
        f"| least clearance | {m['min_clearance_m']:.3f} m ({' / '.join(m['min_clearance_pair'])}"
        f" at {m['min_clearance_t_s']:.1f} s; kept: {s.clearance:g} m) |",
        f"| max joint / wheel rate | {m['max_abs_arm_rate_radps']:.3g} / "
        f"{m['max_abs_wheel_rate_radps']:.3g} rad/s |",
        f"| Δt of the sums | {m['sample_dt_s']:g} s |",
    ]
    rate, _ = spin_rate_and_axis(s)
    if "capture_rel_speed_mps" in m:
        what = f"target spinning {rate:.3g} deg/s" if rate else "target still"
        rows += [
            f"| capture ({what}) | speed rel. to handle {m['capture_rel_speed_mps'] * 1e3:.2f}"
            f" mm/s, turn rate rel. {m['capture_rel_angular_speed_radps']:.1e} rad/s |",
            f"| gripper axis at capture | {m['capture_axis_error_deg']:.2f}° from the handle's"
            f"{' (matched)' if s.match_orientation else ''} |",
        ]
    return warn + "\n".join(rows)


def compare_markdown(rows: dict[str, Any]) -> str:
    """Table 2 for the current scenario (the worker's ``compared`` message)."""
    lines = [
        "| case | Sm [deg/s] | Sr [N m] | Υ [m] | clearance [m] | solve [s] |",
        "|---|---|---|---|---|---|",
    ]
    for c, r in rows.items():
        if "infeasible" in r:
            lines.append(f"| {c} | no feasible plan ({r['constraint']}) | | | | |")
            continue
        m, rep = r["metrics"], r["report"]
        lines.append(
            f"| {c} | {m['Sm_deg']:.2f} | {m['Sr']:.3f} | {m['path_length_m']:.4f} | "
            f"{m['min_clearance_m']:.3f} | {rep['solve_s']:.2f} |"
        )
    lines.append("\nPaths in the scene: C1 blue, C2 red, C3 green.")
    return "\n".join(lines)
