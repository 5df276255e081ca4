"""``dmc reproduce``: section 5 of the paper rerun with our model, as one HTML file.

Plans C1, C2 and C3 on the paper's scenario twice: as the paper does, blind to the bodies'
shapes, and flyable, with the default 5 cm clearance (and C4); writes each trajectory (CSV +
sidecar) and a self-contained ``report.html``: Table 2 both ways (ours beside the paper's),
what the clearance costs, the clearance over time, figs. 3-18 and the base attitude with and
without DMC. For another chaser (``--urdf``) the grasp point and the start may be its own;
a case with no plan there is a row of its table that says why, and the report is written
with the others.
"""

from __future__ import annotations

import hashlib
import html
import math
from pathlib import Path

import plotly.io as pio

from dmc import charts
from dmc.errors import InfeasiblePlanError
from dmc.export import save_plan
from dmc.files import atomic_write
from dmc.model import DEFAULT_URDF, ChaserModel
from dmc.planner import PAPER_SCENARIO, PlanResult, Scenario, plan

#: Table 2 of the paper.
PAPER_TABLE2 = {
    "C1": {"Sm": 14.85, "Sr": 51.9791, "path": 0.7031},
    "C2": {"Sm": 9.29, "Sr": 84.1925, "path": 0.7058},
    "C3": {"Sm": 11.31, "Sr": 79.7115, "path": 0.7029},
}


#: the cases the report plans blind to the shapes (the paper's) and flyable
BLIND_CASES = ("C1", "C2", "C3")
FLYABLE_CASES = ("C1", "C2", "C3", "C4")
N_PLANS = len(BLIND_CASES) + len(FLYABLE_CASES)


def run_cases(
    model: ChaserModel,
    cases=BLIND_CASES,
    avoid_collisions: bool = True,
    scenario: Scenario = PAPER_SCENARIO,
) -> tuple[dict[str, PlanResult], dict[str, InfeasiblePlanError]]:
    """Plan each case on ``scenario`` (the paper's by default), flyable or
    (``avoid_collisions=False``) shape-blind as in the paper: the plans, and for each case
    with none, why. One solve runs first, untimed, so that the solve times exclude loading the
    compiled kernels."""
    s = scenario.with_(avoid_collisions=avoid_collisions)
    try:
        plan(model, s.with_(case="C3"))
    except InfeasiblePlanError:
        pass  # said below, for the case it belongs to
    out, refused = {}, {}
    for c in cases:
        try:
            out[c] = plan(model, s.with_(case=c))
        except InfeasiblePlanError as exc:
            refused[c] = exc
    return out, refused


def orderings(
    results: dict[str, PlanResult], flyable: bool = False
) -> list[tuple[str, bool | None, str]]:
    """The paper's two orderings among C1-C3, whether they hold here (None: not tested, a
    case has no plan), and why."""
    missing = [c for c in ("C1", "C2", "C3") if c not in results]
    if missing:
        why = (
            f"not tested: {' and '.join(missing)} {'has' if len(missing) == 1 else 'have'} no plan"
        )
        return [("C2 has the least Sm", None, why), ("C1 has the least Sr", None, why)]
    results = {c: results[c] for c in ("C1", "C2", "C3")}
    sm = {c: r.metrics.Sm_deg for c, r in results.items()}
    sr = {c: r.metrics.Sr for c, r in results.items()}
    fmt_sm = ", ".join(f"{c} {v:.2f}" for c, v in sm.items())
    fmt_sr = ", ".join(f"{c} {v:.3f}" for c, v in sr.items())
    out: list[tuple[str, bool | None, str]] = []
    least = min(sm, key=sm.__getitem__)
    why = (
        f"Sm [deg/s]: {fmt_sm}. The pseudoinverse gives, at each instant, the least-norm arm rates "
        "that absorb the wheels' momentum, so C2 moves the arm as little as its wheel profile "
        "allows, and C3's basic solution puts the same momentum into three joints only (larger "
        "rates). "
    )
    if least == "C2":
        why += "C1 shapes all seven joint profiles freely and ends with more joint motion."
    elif flyable and max(sm, key=sm.__getitem__) == "C2":
        why += (
            f"Here C2 moves most ({sm['C2'] / sm[least]:.1f}× {least}): least norm is "
            "instantaneous, for a given wheel profile, not over the whole manoeuvre, and to "
            "keep the clearance C2's arm reaches its configuration at t_f through nonholonomic "
            "loops (see what the clearance costs), which C1, shaping every joint's profile, "
            "does not need."
        )
    else:
        why += (
            f"Here {least} moves least: least norm is instantaneous, for a given wheel profile, "
            "not over the whole manoeuvre, and C1 stays close to its initial guess, a short "
            "joint path to a nearby inverse-kinematics solution. The paper itself notes that C1 "
            "depends strongly on its initial guess; its C1 moved more."
        )
    out.append(("C2 has the least Sm", least == "C2", why))
    least = min(sr, key=sr.__getitem__)
    why = (
        f"Sr [N m]: {fmt_sr}. In C1 the solver shapes the arm-rate profiles directly and the "
        "wheels only follow eq. (4), so it can choose arm motions whose coupling momentum "
        "changes gently; in C2 and C3 the wheel profile is the variable and the arm follows "
        "through a fixed inverse."
    )
    if least != "C1":
        why += f" Here {least}'s wheel profile happened to be gentler."
    out.append(("C1 has the least Sr", least == "C1", why))
    return out


def _start_to_target(results: dict[str, PlanResult]) -> float:
    """[m] the straight-line distance from the end effector's start to the grasp point (the
    same for every plan of one scenario)."""
    ee = next(iter(results.values())).trajectory.ee_pos
    return float(math.dist(ee[0], ee[-1]))


def table2_html(
    results: dict[str, PlanResult],
    refused: dict[str, InfeasiblePlanError] | None = None,
    scenario: Scenario = PAPER_SCENARIO,
) -> str:
    """Table 2: each case's plan beside the paper's numbers, and a row saying why for each
    case with no plan (``refused``)."""
    s = scenario
    refused = refused or {}
    rows = []
    for c in sorted({*results, *refused}):
        p = PAPER_TABLE2.get(c, {})
        if c in refused:
            rows.append(
                f"<tr><td>{c}</td><td colspan=14 class=text><b>no plan</b>: "
                f"{html.escape(str(refused[c]))}</td></tr>"
            )
            continue
        r = results[c]
        m = r.metrics
        rows.append(
            f"<tr><td>{c}</td><td>{m.Sm:.4f}</td><td>{m.Sm_deg:.2f}</td><td>{p.get('Sm', '')}</td>"
            f"<td>{m.Sr:.4f}</td><td>{p.get('Sr', '')}</td><td>{m.path_length_m:.4f}</td>"
            f"<td>{p.get('path', '')}</td><td>{m.max_abs_tau_Nm:.4f}</td>"
            f"<td>{m.final_position_error_m * 1e3:.2e}</td>"
            f"<td>{m.max_base_attitude_deviation_rad:.1e}</td>"
            f"<td>{', '.join(map(str, m.moving_joints))}</td>"
            f"<td>{m.min_clearance_m:.3f} ({' / '.join(m.min_clearance_pair)})</td>"
            f"<td>{r.report.solve_s:.2f}</td><td>{r.report.iterations}</td></tr>"
        )
    notes = ""
    if results:
        paths = [r.metrics.path_length_m for r in results.values()]
        spread = (max(paths) - min(paths)) / min(paths) * 100
        straight = _start_to_target(results)
        notes = (
            f"Path lengths of the cases differ by {spread:.2f} % (the straight-line distance "
            f"from the start to the target, {straight:.4f} m, is their lower bound). "
        )
    return f"""
<table>
<tr><th rowspan=2>case</th><th colspan=3>Sm = Σ|φ̇_m(t_i)|</th><th colspan=2>Sr = Σ|τ_r(t_i)| [N m]</th>
<th colspan=2>Υ path length [m]</th><th rowspan=2>max |τ_r| [N m]</th>
<th rowspan=2>final pos. error [mm]</th><th rowspan=2>max base rotation [rad]</th>
<th rowspan=2>moving joints</th><th rowspan=2>least clearance [m]</th>
<th rowspan=2>solve [s]</th><th rowspan=2>iterations</th></tr>
<tr><th>ours [rad/s]</th><th>ours [deg/s]</th><th>paper</th><th>ours</th><th>paper</th>
<th>ours</th><th>paper</th></tr>
{"".join(rows)}
</table>
<p>Sums run over the {s.n_samples} output samples t_i = 0, {s.dt:g}, ..., {s.t_f:g} s
(Δt = {s.dt:g} s, reading the paper's "i = 0 ... t_f" as 1 s samples); τ_r is eq. (10) over each
sample interval. {notes}A negative clearance is how deep the two bodies pass through each
other.</p>"""


def cost_html(blind: dict[str, PlanResult], flyable: dict[str, PlanResult]) -> str:
    """What keeping the clearance costs, case by case (the cases planned both ways)."""
    rows = []
    for c in blind:
        if c not in flyable:
            continue
        a, b = blind[c].metrics, flyable[c].metrics
        rows.append(
            f"<tr><td>{c}</td><td>{a.min_clearance_m:.3f}</td><td>{b.min_clearance_m:.3f}</td>"
            f"<td>{a.path_length_m:.4f} → {b.path_length_m:.4f} "
            f"({(b.path_length_m / a.path_length_m - 1) * 100:+.1f} %)</td>"
            f"<td>{a.Sm_deg:.2f} → {b.Sm_deg:.2f} ({(b.Sm / a.Sm - 1) * 100:+.0f} %)</td>"
            f"<td>{a.Sr:.3f} → {b.Sr:.3f} ({(b.Sr / a.Sr - 1) * 100:+.0f} %)</td>"
            f"<td>{a.max_abs_tau_Nm:.3f} → {b.max_abs_tau_Nm:.3f}</td></tr>"
        )
    if not rows:
        return "<p>No case planned both ways.</p>"
    return (
        "<table><tr><th>case</th><th>least clearance, blind [m]</th><th>flyable [m]</th>"
        "<th>Υ [m]</th><th>Sm [deg/s]</th><th>Sr [N m]</th><th>max |τ_r| [N m]</th></tr>"
        + "".join(rows)
        + "</table>"
    )


#: what the clearance costs on the package's chaser in the paper's scenario (read from its
#: plans; another chaser or grasp point has its own reasons)
PACKAGE_COST_TEXT = """<p>Keeping the arm above the chaser's top face near the grasp point needs a
different arm configuration at t_f. C1 and C4 shape all seven joints and find it with a path
a little longer than the blind one. C2 moves the arm only through the pseudoinverse of eq.
(3): the arm's configuration at t_f is reached through nonholonomic loops (momentum
redistributed and given back), so its path is much longer and its wheels work at their
torque limit. C3 moves three joints only, so its configuration at t_f is fixed by the grasp
point up to elbow up or down: it takes the other elbow.</p>"""


def differences_html(results: dict[str, PlanResult], scenario: Scenario, package: bool) -> str:
    """Where and why the numbers differ from the paper's (``package``: the package's chaser,
    whose geometry docs/model.md describes)."""
    items = []
    arm = "Our arm (docs/model.md)" if package else "This chaser's arm"
    if results:
        straight = _start_to_target(results)
        items.append(
            f"""<li><b>Geometry and t_f are ours.</b> The paper gives Table 1's masses and
inertias but no link lengths, joint axes or mounting point, and no final time. {arm} starts
{straight:.3f} m from the target, so every case's path is at least that long; the paper's
paths are 0.70 m. We plan with t_f = {scenario.t_f:g} s.</li>"""
        )
        max_tau = max(r.metrics.max_abs_tau_Nm for r in results.values())
        sr = [r.metrics.Sr for r in results.values()]
        per_sample = math.sqrt(3.0) * scenario.tau_max  # |τ_r| with every wheel at its limit
        lo, hi = (math.ceil(PAPER_TABLE2[c]["Sr"] / per_sample) for c in ("C1", "C2"))
        items.append(
            f"""<li><b>Sr is far smaller here</b> ({min(sr):.1f}-{max(sr):.1f} N m against
52-84): over our {scenario.n_samples - 1} sample intervals |τ_r| averages at most
{max(sr) / (scenario.n_samples - 1):.3f} N m (its peak {max_tau:.3f} N m). With |τ_r,k| ≤
{scenario.tau_max:g} N m per wheel, |τ_r| ≤ {per_sample:.2f} N m per sample, so the paper's
Sr = 52-84 needs at least {lo}-{hi} samples even with every wheel at its limit all along: the
paper's sum ran over a manoeuvre longer than {lo} s at 1 s samples, or over finer samples.
The paper states neither its t_f nor its Δt.</li>"""
        )
    items.append(
        """<li><b>Sm</b> is reported in rad/s and deg/s: the paper's values (9-15) are consistent
with deg/s summed over 1 s samples for a manoeuvre of about 100 s. Our C1 need not move more
than the others, as the orderings above explain.</li>"""
    )
    if "C3" in results:
        joints = ", ".join(map(str, results["C3"].metrics.moving_joints))
        items.append(
            f"""<li><b>C3's three joints</b> are chosen by QR with column pivoting of H̃_bm at
t_0, as MATLAB's left division does; with this geometry they are joints {joints} (the paper's
were 1-3). We keep the pivot set fixed along the manoeuvre so the same three joints move
throughout.</li>"""
        )
    return "<ul>" + "".join(items) + "</ul>"


def _starts_text(blind: dict[str, PlanResult], flyable: dict[str, PlanResult]) -> str:
    """Which initial guess the plans start from (the flyable cases differ)."""
    text = (
        "The blind plans start from the same initial guess, the straight joint path to a "
        "reaching configuration; the flyable C1 and C2 from the straight joint path to one "
        "that keeps the clearance, the flyable C3 and C4 from the joint path of the flyable C1 "
        "plan (a detour around the body, which C4 follows exactly through its null-space "
        "term)."
    )
    other = [
        f"{c} {how}"
        for how, plans in (("blind", blind), ("flyable", flyable))
        for c, r in plans.items()
        if "; by " in r.report.message
    ]
    if other:
        text += (
            f" The {', '.join(other)} plan{'s' if len(other) > 1 else ''} came from another "
            "start, which its solver message names (in its sidecar)."
        )
    return text


def write_report(
    out_dir: str | Path, model: ChaserModel | None = None, scenario: Scenario | None = None
) -> tuple[Path, dict[str, str]]:
    """Run C1-C3 blind and C1-C4 flyable on ``scenario`` (default: the paper's); write
    ``report.html``, ``paper_C*.csv`` (flyable) and ``blind_C*.csv`` into ``out_dir``, for the
    cases that plan. Returns the report's path and, for each plan not found ("C3 flyable"),
    why."""
    out = Path(out_dir)
    model = model or ChaserModel.from_urdf()
    s = scenario or PAPER_SCENARIO
    blind, blind_refused = run_cases(model, BLIND_CASES, avoid_collisions=False, scenario=s)
    flyable, fly_refused = run_cases(model, FLYABLE_CASES, scenario=s)
    out.mkdir(parents=True, exist_ok=True)
    for c, r in flyable.items():
        save_plan(out / f"paper_{c}.csv", r, model)
    for c, r in blind.items():
        save_plan(out / f"blind_{c}.csv", r, model)
    package = model.urdf_sha256 == hashlib.sha256(DEFAULT_URDF.read_bytes()).hexdigest()
    paper = s == PAPER_SCENARIO
    parts = []
    if flyable:
        plans = {c: r.trajectory for c, r in flyable.items()}
        figs = charts.all_figures(model, plans, s)
        parts.append(pio.to_html(figs.pop("clearance"), full_html=False, include_plotlyjs=True))
        first = False
    else:
        figs, first = {}, True
    if blind:
        blind_fig = charts.clearance(model, {c: r.trajectory for c, r in blind.items()}, s)
        blind_fig.update_layout(title_text="Clearance of the shape-blind plans (the paper's way)")
        parts.append(pio.to_html(blind_fig, full_html=False, include_plotlyjs=first))
    for fig in figs.values():
        parts.append(pio.to_html(fig, full_html=False, include_plotlyjs=False))

    def claims(rows: list[tuple[str, bool | None, str]]) -> str:
        said = {True: "holds", False: "does not hold", None: "not tested"}
        return "".join(
            f"<tr><td>{html.escape(name)}</td><td>{said[ok]}</td>"
            f"<td class=text>{html.escape(why)}</td></tr>"
            for name, ok, why in rows
        )

    name = html.escape(Path(model.urdf_path).name)
    q0 = ", ".join(f"{math.degrees(v):g}" for v in s.q0_arm)
    changed = [
        what
        for what, same in (
            ("another grasp point", s.target == PAPER_SCENARIO.target),
            ("another start", s.q0_arm == PAPER_SCENARIO.q0_arm),
        )
        if not same
    ]
    scenario_name = "the paper's" + (f", with {' and '.join(changed)}" if changed else "")
    blind_note = ""
    if any(r.metrics.min_clearance_m < 0 for r in blind.values()):
        blind_note = (
            "<p>These plans cannot be flown: the least clearance column shows the arm passing "
            "through the chaser's own body, as the paper's plans would with this geometry.</p>"
        )
    refusals = {
        **{f"{c} blind": str(e) for c, e in blind_refused.items()},
        **{f"{c} flyable": str(e) for c, e in fly_refused.items()},
    }
    missing = ""
    if refusals:
        missing = (
            f"<p><b>{len(refusals)} of {N_PLANS} plans were not found</b> ({', '.join(refusals)}): "
            "their rows below say why.</p>"
        )
    doc = f"""<!doctype html><html><head><meta charset="utf-8">
<title>dmc reproduce: section 5 of the DMC paper</title>
<style>body{{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}}
table{{border-collapse:collapse;margin:1em 0;font-size:0.85em}}td,th{{border:1px solid #ccc;padding:4px 8px;
text-align:right}}th{{background:#f3f3f3}}td:first-child,td.text{{text-align:left}}</style></head><body>
<h1>Reactionless approach trajectories: the paper's section 5 with {"our model" if package else name}</h1>
<p>Chaser: {name} (SHA-256 {model.urdf_sha256[:16]}...).</p>
<p>Scenario ({scenario_name}): target r_h^des = {list(s.target)} m, v_h^des =
{list(s.v_final)} m/s, |τ_r| ≤ {s.tau_max} N m, φ_m(t_0) = [{q0}] deg, wheels at rest,
t_f = {s.t_f:g} s. {_starts_text(blind, flyable)}</p>{missing}
<h2>Table 2, planned as the paper does (blind to the bodies' shapes)</h2>
{table2_html(blind, blind_refused, s)}{blind_note}
<h2>Table 2, flyable: {s.clearance * 100:g} cm clearance, joint and wheel speed limits</h2>
{table2_html(flyable, fly_refused, s)}
<h2>What the clearance costs</h2>{cost_html(blind, flyable)}
{PACKAGE_COST_TEXT if package and paper else ""}
<p>Solve times are wall-clock seconds on the machine that wrote this report (SLSQP's method
with exact gradients; see benchmarks/bench_plan.py).</p>
<h2>The paper's orderings (blind plans)</h2><table><tr><th>claim</th><th>here</th><th>why</th></tr>
{claims(orderings(blind))}</table>
<h2>The same orderings for the flyable plans</h2>
<table><tr><th>claim</th><th>here</th><th>why</th></tr>{claims(orderings(flyable, True))}</table>
<h2>Where and why our numbers differ</h2>{differences_html(blind, s, package)}
<h2>Figures (flyable plans; the second clearance figure is the blind plans')</h2>{"".join(parts)}
</body></html>"""
    path = out / "report.html"
    atomic_write(path, doc)
    return path, refusals
