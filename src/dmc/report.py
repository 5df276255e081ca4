"""``dmc reproduce``: section 5 of the paper rerun with our model, as one HTML file.

Plans C1, C2 and C3 on the paper's scenario twice: as the paper does, blind to the bodies'
shapes, and flyable, with the default 5 cm clearance (and C4); writes each trajectory (CSV +
sidecar) and a self-contained ``report.html``: Table 2 both ways (ours beside the paper's),
what the clearance costs, the clearance over time, figs. 3-18 and the base attitude with and
without DMC.
"""

from __future__ import annotations

import html
import math
from pathlib import Path

import plotly.io as pio

from dmc import charts
from dmc.errors import InfeasiblePlanError
from dmc.export import save_plan
from dmc.files import atomic_write
from dmc.model import ChaserModel
from dmc.planner import PAPER_SCENARIO, PlanResult, plan

#: Table 2 of the paper.
PAPER_TABLE2 = {
    "C1": {"Sm": 14.85, "Sr": 51.9791, "path": 0.7031},
    "C2": {"Sm": 9.29, "Sr": 84.1925, "path": 0.7058},
    "C3": {"Sm": 11.31, "Sr": 79.7115, "path": 0.7029},
}


def run_cases(
    model: ChaserModel, cases=("C1", "C2", "C3"), avoid_collisions: bool = True
) -> dict[str, PlanResult]:
    """Plan each case on the paper's scenario (same initial guess for all), flyable or
    (``avoid_collisions=False``) shape-blind as in the paper. One solve runs first, untimed, so
    that the solve times exclude loading the compiled kernels."""
    s = PAPER_SCENARIO.with_(avoid_collisions=avoid_collisions)
    try:
        plan(model, s.with_(case="C3"))
    except InfeasiblePlanError:
        pass  # said below, for the case it belongs to
    out = {}
    for c in cases:
        try:
            out[c] = plan(model, s.with_(case=c))
        except InfeasiblePlanError as exc:
            how = "flyable" if avoid_collisions else "shape-blind"
            raise InfeasiblePlanError(
                exc.constraint,
                exc.violation,
                f"{c} ({how}) on the paper's scenario for {Path(model.urdf_path).name}: {exc}",
                exc.report,
            ) from None
    return out


def orderings(results: dict[str, PlanResult]) -> list[tuple[str, bool, str]]:
    """The paper's two orderings, whether they hold here, and why."""
    sm = {c: r.metrics.Sm_deg for c, r in results.items()}
    sr = {c: r.metrics.Sr for c, r in results.items()}
    fmt_sm = ", ".join(f"{c} {v:.2f}" for c, v in sm.items())
    fmt_sr = ", ".join(f"{c} {v:.3f}" for c, v in sr.items())
    out = []
    least = min(sm, key=sm.__getitem__)
    why = (
        f"Sm [deg/s]: {fmt_sm}. The pseudoinverse gives, at each instant, the least-norm arm rates "
        "that absorb the wheels' momentum, so C2 moves the arm as little as its wheel profile "
        "allows, and C3's basic solution puts the same momentum into three joints only (larger "
        "rates). "
    )
    if least == "C2":
        why += "C1 shapes all seven joint profiles freely and ends with more joint motion."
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


def table2_html(results: dict[str, PlanResult]) -> str:
    s = PAPER_SCENARIO
    rows = []
    for c, r in results.items():
        m, p = r.metrics, PAPER_TABLE2.get(c, {})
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
    paths = [r.metrics.path_length_m for r in results.values()]
    spread = (max(paths) - min(paths)) / min(paths) * 100
    ee = next(iter(results.values())).trajectory.ee_pos
    straight = float(math.dist(ee[0], ee[-1]))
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
sample interval. Path lengths of the cases differ by {spread:.2f} % (the straight-line
distance from the start to the target, {straight:.4f} m, is their lower bound). A negative
clearance is how deep the two bodies pass through each other.</p>"""


def cost_html(blind: dict[str, PlanResult], flyable: dict[str, PlanResult]) -> str:
    """What keeping the clearance costs, case by case."""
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
    return (
        "<table><tr><th>case</th><th>least clearance, blind [m]</th><th>flyable [m]</th>"
        "<th>Υ [m]</th><th>Sm [deg/s]</th><th>Sr [N m]</th><th>max |τ_r| [N m]</th></tr>"
        + "".join(rows)
        + "</table>"
    )


def differences_html(results: dict[str, PlanResult]) -> str:
    first = next(iter(results.values()))
    ee = first.trajectory.ee_pos
    straight = float(math.dist(ee[0], ee[-1]))
    max_tau = max(r.metrics.max_abs_tau_Nm for r in results.values())
    return f"""
<ul>
<li><b>Geometry and t_f are ours.</b> The paper gives Table 1's masses and inertias but no link
lengths, joint axes or mounting point, and no final time. Our arm (docs/model.md) starts
{straight:.3f} m from the target, so every case's path is close to that straight line; the paper's
paths are 0.70 m. We plan with t_f = {PAPER_SCENARIO.t_f:g} s.</li>
<li><b>Sr is far smaller here</b> (a few N m against 52-84): with t_f = {PAPER_SCENARIO.t_f:g} s our
wheels need at most {max_tau:.3f} N m, well inside ±{PAPER_SCENARIO.tau_max:g} N m. With
|τ_r,k| ≤ 0.2 N m per wheel, |τ_r| ≤ 0.35 N m per sample, so the paper's Sr = 52-84 needs at
least 150-245 samples even with every wheel at its limit: the paper's sum ran over a
manoeuvre longer than 150 s at 1 s samples, or over finer samples, and its wheels worked
much closer to their limit than ours. The paper states neither its t_f nor its Δt.</li>
<li><b>Sm</b> is reported in rad/s and deg/s: the paper's values (9-15) are consistent with deg/s summed over
1 s samples for a manoeuvre of about 100 s. Our C1
need not move more than the others, as the orderings above explain.</li>
<li><b>C3's three joints</b> are chosen by QR with column pivoting of H̃_bm at t_0, as MATLAB's
left division does; with our geometry they are joints {", ".join(map(str, results["C3"].metrics.moving_joints)) if "C3" in results else "-"}
(the paper's were 1-3). We keep the pivot set fixed along the manoeuvre so the same three
joints move throughout.</li>
</ul>"""


def write_report(out_dir: str | Path, model: ChaserModel | None = None) -> Path:
    """Run C1-C3 blind and C1-C4 flyable; write ``report.html``, ``paper_C*.csv`` (flyable)
    and ``blind_C*.csv`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    model = model or ChaserModel.from_urdf()
    blind = run_cases(model, avoid_collisions=False)
    flyable = run_cases(model, ("C1", "C2", "C3", "C4"))
    for c, r in flyable.items():
        save_plan(out / f"paper_{c}.csv", r, model)
    for c, r in blind.items():
        save_plan(out / f"blind_{c}.csv", r, model)
    s = PAPER_SCENARIO
    plans = {c: r.trajectory for c, r in flyable.items()}
    figs = charts.all_figures(model, plans, s)
    clear_fig = figs.pop("clearance")
    blind_fig = charts.clearance(model, {c: r.trajectory for c, r in blind.items()}, s)
    blind_fig.update_layout(title_text="Clearance of the shape-blind plans (the paper's way)")
    parts = [pio.to_html(clear_fig, full_html=False, include_plotlyjs=True)]
    parts.append(pio.to_html(blind_fig, full_html=False, include_plotlyjs=False))
    for fig in figs.values():
        parts.append(pio.to_html(fig, full_html=False, include_plotlyjs=False))
    order_rows = "".join(
        f"<tr><td>{html.escape(name)}</td><td>{'holds' if ok else 'does not hold'}</td>"
        f"<td class=text>{html.escape(why)}</td></tr>"
        for name, ok, why in orderings(blind)
    )
    fly_rows = "".join(
        f"<tr><td>{html.escape(name)}</td><td>{'holds' if ok else 'does not hold'}</td>"
        f"<td class=text>{html.escape(why)}</td></tr>"
        for name, ok, why in orderings({c: flyable[c] for c in ("C1", "C2", "C3")})
    )
    doc = f"""<!doctype html><html><head><meta charset="utf-8">
<title>dmc reproduce: section 5 of the DMC paper</title>
<style>body{{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}}
table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #ccc;padding:4px 8px;
text-align:right}}th{{background:#f3f3f3}}td:first-child,td.text{{text-align:left}}</style></head><body>
<h1>Reactionless approach trajectories: the paper's section 5 with our model</h1>
<p>Chaser: {html.escape(Path(model.urdf_path).name)} (SHA-256
{model.urdf_sha256[:16]}...).</p>
<p>Scenario: target r_h^des = {list(s.target)} m, v_h^des = {list(s.v_final)} m/s,
|τ_r| ≤ {s.tau_max} N m, φ_m(t_0) = [-10, 20, 25, -35, -160, 30, 20] deg, wheels at rest,
t_f = {s.t_f:g} s. All cases start from the same initial guess.</p>
<h2>Table 2, planned as the paper does (blind to the bodies' shapes)</h2>{table2_html(blind)}
<p>These plans cannot be flown: the least clearance column shows the arm passing through the
chaser's own body, as the paper's plans would with this geometry.</p>
<h2>Table 2, flyable: {s.clearance * 100:g} cm clearance, joint and wheel speed limits</h2>
{table2_html(flyable)}
<h2>What the clearance costs</h2>{cost_html(blind, flyable)}
<p>Keeping the arm above the chaser's top face near the grasp point needs a different arm
configuration at t_f. C1 and C4 shape all seven joints and find it with a path a little
longer than the blind one. C2 moves the arm only through the pseudoinverse of eq. (3): the
arm's configuration at t_f is reached through nonholonomic loops (momentum redistributed and
given back), so its path is much longer and its wheels work at their torque limit. C3 moves
three joints only, so its configuration at t_f is fixed by the grasp point up to elbow up or
down: it takes the other elbow.</p>
<p>Solve times are wall-clock seconds on the machine that wrote this report (SLSQP with exact
gradients; see benchmarks/bench_plan.py).</p>
<h2>The paper's orderings (blind plans)</h2><table><tr><th>claim</th><th>here</th><th>why</th></tr>
{order_rows}</table>
<h2>The same orderings for the flyable plans</h2>
<table><tr><th>claim</th><th>here</th><th>why</th></tr>{fly_rows}</table>
<h2>Where and why our numbers differ</h2>{differences_html(blind)}
<h2>Figures (flyable plans; the second clearance figure is the blind plans')</h2>{"".join(parts)}
</body></html>"""
    path = out / "report.html"
    atomic_write(path, doc)
    return path
