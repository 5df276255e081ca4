"""``plan``: a request built and solved (``build_problem`` then
:func:`~dmc.planner.solve.solve`), and, while no plan is found, the other starts an expert
would try, in order: an infeasibility is not the last word until they have failed too."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dmc.collision import CHAIN_INFLATION
from dmc.errors import InfeasiblePlanError
from dmc.planner.acceptance import POS_TOL
from dmc.planner.problem import CLEARANCE_PAD, Problem
from dmc.planner.scenario import Scenario
from dmc.planner.screening import SCREEN_M
from dmc.planner.solve import PlanResult, WarmStart, one_blas_thread, solve
from dmc.planner.starts import blocked_reach, regridded

#: SLSQP iterations a warm start gets before the default guess is tried. SLSQP starts each run
#: with an identity Hessian, so even a small move costs C2 a new descent of its flat valley:
#: re-solves after a move of up to 2 cm took 46-85 iterations (paper scenario), and a leash
#: of 60 turned one of five into "no plan" (the cold starts then failed too).
WARM_MAXITER = 100
#: [m] a warm start's Hessian factor is used only if the start ends this close to the new
#: grasp point (on the optimizer's grid). For moves of up to 2 cm it cuts C2's re-solves
#: several-fold; beyond, it can slow them: the paper's C2 after 5 cm moves took a median
#: 1.35 s with it and 0.84 s without, and a C2 sweep with neighbours 3.3-5 cm apart took
#: 220 s with it and 128 s without (49 rows, 1 worker; 35 and 39 of them solved)
CARRY_MAX_M = 0.03


@one_blas_thread
def plan(
    model,
    scenario: Scenario,
    warm_start: NDArray | WarmStart | None = None,
    fallback: bool = True,
    **kw,
) -> PlanResult:
    """Build and solve in one call (``build_problem`` then :func:`solve`).

    ``warm_start``: a previous plan's :attr:`PlanResult.warm_start` (its x and SLSQP's
    Hessian there; the Hessian is used when x's motion ends within ``CARRY_MAX_M`` of the
    new grasp point), or its x alone (SLSQP then starts from the identity).

    An infeasibility found by solving is not the last word until the other starts an expert
    would try have failed too: a warm start that leads nowhere is followed by a continuation
    from it (``HALFWAY``: through the grasp point halfway from where its motion ends), then
    by the case's own initial guess, and that by the other one (the straight joint path, or
    the joint path of the flyable C1 plan, which detours around the chaser's body and joint
    limits; C4 follows it exactly with its null-space term; when C1's own start finds no plan
    that path is the straight one, and is not solved twice), then, for a request on a grid
    other than the default's, by the same request's plan on the default grid refit onto its
    own (``DEFAULT_GRID``), then by the case's guess again with the clearance constrained
    from the start over a wider screen (``WIDE``), then with the clearance kept on the exact
    shapes only, from the closest iterate so far and from the case's guess (``TIGHT``: the
    optimizer's sphere chains ask up to CHAIN_INFLATION more), then by the case's guess moved
    a little in ``PERTURBED_STARTS`` fixed draws (``PERTURBED``). The error raised is that of
    the start whose last iterate came closest to a plan (the fewest constraints broken, then
    the smallest violation: a run can end far off, as one of C4's did with joint 7 307 deg
    past its limit where the others ended 2 cm from the grasp point), saying what else was
    tried and, where the clear-reach search found no reaching configuration that keeps the
    clearance (``Problem.reach_blocked``), how near the clearest one found comes
    (``dmc.planner.starts.blocked_reach``). Requests refused before solving (out of reach,
    inside the body, a case that cannot match the orientation) are refused at once.
    ``fallback=False`` (a live preview) solves once, from the warm start if there is one,
    with no second tries."""
    from dmc.planner.problem import build_problem

    t0 = time.perf_counter()
    hessian: NDArray | None = None
    if isinstance(warm_start, WarmStart):
        given: WarmStart = warm_start
        warm_start, hessian = np.asarray(given.x, dtype=float), given.hessian
    prob = build_problem(model, scenario, warm_start)
    warm = warm_start is not None and len(prob.x0) == len(warm_start)
    if warm and hessian is not None:
        if float(np.linalg.norm(_start_miss(prob))) > CARRY_MAX_M:
            hessian = None  # too far a move for the last run's curvature to guide the first steps
    kw["hessian"] = hessian if warm else None
    if not fallback:
        return solve(prob, warm_started=warm, t_start=t0, **kw)
    first: InfeasiblePlanError | None = None
    tried = []
    if warm:
        leash = min(kw.get("maxiter", WARM_MAXITER), WARM_MAXITER)
        short: dict[str, Any] = dict(kw, maxiter=leash)
        try:  # a warm start is near or nowhere: give it a short leash
            return solve(prob, warm_started=True, t_start=t0, **short)
        except InfeasiblePlanError:
            tried.append("the previous plan")
        half = _halfway_target(prob)
        if half is not None:
            res = _through(model, prob, half, t0, short)
            if res is not None:
                return res
            tried.append(HALFWAY)
        prob = build_problem(model, scenario)
    kw["hessian"] = None  # the other starts learn their own curvature
    try:
        return solve(prob, t_start=t0, **kw)
    except InfeasiblePlanError as exc:
        first = exc
        tried.append("the case's initial guess")
    failed = [("the case's initial guess", first)]  # each start that ran, and how it failed
    other = _other_start(prob)
    if other is not None and first.report is not None:
        # the other start falls back to the straight path when C1 finds no plan to follow:
        # the path the first start was, so not solved again
        # the same reaching configuration: its search (with the clearance, up to ~1 s where
        # no configuration keeps it) gives the same answer for the same request
        alt = (
            None
            if other == prob.guess
            else build_problem(model, scenario, start=other, **prob.same_reach())
        )
        if alt is None or alt.guess == prob.guess:
            tried.append(NO_FLYABLE)
        else:
            try:
                res = solve(alt, t_start=t0, **kw)
            except InfeasiblePlanError as exc:
                tried.append(START_NAMES[other])
                failed.append((START_NAMES[other], exc))
            else:
                return _found_by(res, START_NAMES[other], tried)
    coarse = _default_grid(scenario)
    if coarse is not None and first.report is not None:
        # the same request on the default grid, from its own start, refit onto this one: the
        # paper's C2 with 24 knots finds no plan from its own starts (52 s to "no plan");
        # from its 8-knot plan refit it plans in 28 iterations (1.3 s with that plan)
        try:
            source = plan(model, coarse, fallback=False, **kw)
        except InfeasiblePlanError:
            tried.append(f"{DEFAULT_GRID} (none there)")
        else:
            x0 = regridded(build_problem(model, coarse, source.x), source.x, prob)
            try:
                res = solve(
                    build_problem(model, scenario, x0, **prob.same_reach()), t_start=t0, **kw
                )
            except InfeasiblePlanError as exc:
                tried.append(DEFAULT_GRID)
                failed.append((DEFAULT_GRID, exc))
            else:
                return _found_by(res, DEFAULT_GRID, tried)
    if first.report is not None:
        # the case's own start again (its x0 and reaching configuration, not searched anew):
        # - WIDE: the clearance constrained from the start wherever the start's motion comes
        #   within SCREEN_WIDE_M (a run that wanders into pairs it was not constraining goes
        #   far before the dense check adds them);
        # - TIGHT: the clearance kept on the exact shapes only, from the closest iterate so
        #   far and from the case's start;
        # - PERTURBED: the case's start moved a little, in PERTURBED_STARTS fixed draws.
        # (SciPy's SLSQP from the case's start came last until 2026-12-21: see
        # ``dmc.planner.solve.OPTIMIZERS``.)
        draws = np.random.default_rng(0).normal(size=(PERTURBED_STARTS, len(prob.x0)))
        # (each: how a plan from it is noted, what the answer lists if it finds none (None:
        # not on its own), its start (None: the closest iterate so far), screen, optimizer and
        # clearance margin (None: the problem's own))
        n = PERTURBED_STARTS
        attempts: list[tuple[str, str | None, NDArray | None, float, str, float | None]] = []
        if scenario.avoid_collisions:  # else WIDE and TIGHT have nothing to change
            attempts.append((WIDE, WIDE, prob.x0, SCREEN_WIDE_M, "sqp", None))
        if scenario.avoid_collisions and not prob.tight_reach:  # (else it is TIGHT already)
            attempts += [
                (f"{TIGHT}, from the closest plan so far", None, None, SCREEN_M, "sqp", TIGHT_PAD),
                (f"{TIGHT}, from the case's initial guess", TIGHT, prob.x0, SCREEN_M, "sqp",
                 TIGHT_PAD),
            ]  # fmt: skip
        attempts += [
            (
                f"{PERTURBED} (draw {k + 1} of {n})",
                f"{PERTURBED} ({n} draws)" if k == n - 1 else None,
                prob.x0 + PERTURBATION * d,
                SCREEN_M,
                "sqp",
                None,
            )
            for k, d in enumerate(draws)
        ]
        for how, listed, x_given, screen_m, optimizer, pad in attempts:
            x_from = x_given
            if x_from is None:  # the closest iterate so far
                x_from = min(failed, key=lambda f: _closeness(f[1]))[1].x
            if x_from is None or len(x_from) != len(prob.x0):
                continue  # no iterate to go on from
            again = build_problem(model, scenario, x_from, screen_m=screen_m, **prob.same_reach())
            if pad is not None:
                again.clearance_pad = pad
                again.reset()
            try:
                res = solve(again, t_start=t0, optimizer=optimizer, **kw)
            except InfeasiblePlanError as exc:
                if listed is not None:
                    tried.append(listed)
                failed.append((how, exc))
            else:
                return _found_by(res, how, tried)
    how, closest = min(failed, key=lambda f: _closeness(f[1]))
    where = "" if closest is first else f"; the closest plan is from {how}"
    why = f"; {blocked_reach(prob)}" if prob.reach_blocked else ""
    raise InfeasiblePlanError(
        closest.constraint,
        closest.violation,
        f"{closest}{why} (starts tried: {', '.join(tried)}{where})",
        closest.report,
        closest.x,
        closest.broken,
    )


def _closeness(exc: InfeasiblePlanError) -> tuple[int, float]:
    """How far a failed start's last iterate is from a plan, for :func:`plan`'s answer: the
    constraints it breaks, then the largest violation of its rows (m, cm/s, rad, fraction of
    a limit: ``SolverReport.max_violation``); the smaller, the closer."""
    worst = exc.report.max_violation if exc.report is not None else math.inf
    return (len(exc.broken) if exc.broken else 1, float(worst))


def _found_by(res: PlanResult, how: str, tried: list[str]) -> PlanResult:
    """``res`` noted as found by the start ``how`` after none was from those ``tried``."""
    return _noted(res, f"by {how} (none found from {', '.join(tried)})")


def _noted(res: PlanResult, note: str) -> PlanResult:
    """``res`` with ``note`` (how it was found) after its report's message."""
    r = res.report
    return res._replace(report=r._replace(message=f"{r.message.strip()}; {note}"))


#: [m] the try after the other starts: the case's own start with every (sample, pair) constrained
#: from the start where its motion comes within this beyond the clearance (SCREEN_M
#: otherwise). Measured on C2 at 88 grasp points within 2 cm of the four chasers' own (two
#: draws of 11 each): 6 "no plan" after every other start; 3 of them plan this way
#: (short_arm_tilted's two in 0.7 and 1.0 s of this try, where "no plan" took 22 and 5 s), 2
#: with 15 cm
SCREEN_WIDE_M = 0.10
WIDE = f"the case's initial guess with the clearance screened {SCREEN_WIDE_M * 100:g} cm wide"
#: then the clearance kept on the exact shapes only: the optimizer's sphere chains stand out
#: of the capsules they cover by up to CHAIN_INFLATION, so near the limit of what the
#: geometry allows the spheres find no plan where the shapes have one; with the spheres'
#: margin lowered by that (TIGHT_PAD instead of CLEARANCE_PAD), the dense check on the
#: exact shapes decides, and adds margin where they come short (``_refine``). From the
#: closest iterate so far, then from the case's start. Measured (the paper's grasp point
#: moved to (1.8189, -1.7341, 1.6678) m, final velocity (6.9, 7.3, -1.2) mm/s, 6.5 cm
#: clearance): C1 and C4 answered "no plan" after 14.5 and 22.8 s, every start ending 1.6-3.5
#: mm short of the grasp point with link6 near the target; with 6.4 cm C1 plans, and its
#: plan keeps 6.83 cm on the exact shapes. Now C1 plans in 3.4 s (from its closest iterate,
#: 6.54 cm), C4 in 3.2 s (from its start, 6.72 cm), C3 in 1.2 s instead of 1.6 s (it had
#: planned from a perturbed start); C2 still finds none (9.9 s).
TIGHT = "the clearance kept on the exact shapes only"
TIGHT_PAD = CLEARANCE_PAD - CHAIN_INFLATION
#: last, the case's initial guess moved by PERTURBATION times a normal draw
#: (scaled variables: the guess's own are ~0.03-1.4), for each of PERTURBED_STARTS fixed
#: draws (numpy's default_rng(0)). C2's runs from nearby starts part ways. Measured with these
#: four (bench_geometries.py --cases C2 --nearby 23 --seed 11: each chaser's own grasp point
#: and 23 within 2 cm along each axis of it): 91 of 92 nearby planned instead of 89, 3 of them
#: from a perturbed start (2 by draw 2, 1 by draw 1; SciPy's SLSQP had planned one of them, and now
#: plans none); the one "no plan" takes 17 s instead of 11 s (a run from such a start that
#: finds none ends soon: the optimizer ends runs that stall after their restorations). The
#: 49-row C2 sweep: 47 planned instead of 44, in 24 s instead of 36-38 s
PERTURBED_STARTS = 4
PERTURBATION = 0.05
PERTURBED = "the case's initial guess perturbed"
START_NAMES = {
    "straight": "the straight joint path",
    "flyable": "the joint path of the flyable C1 plan",
}
_DEFAULTS = Scenario()
#: a request on another grid (knots or samples) that its own starts and the other one leave
#: without a plan is tried from the same request's plan on the default grid, its rate
#: profiles refit onto this one (``dmc.planner.starts.regridded``)
DEFAULT_GRID = (
    f"the plan with {_DEFAULTS.n_knots} knots and {_DEFAULTS.n_samples} samples refit onto "
    "this grid"
)


def _default_grid(s: Scenario) -> Scenario | None:
    """``s`` on the default grid (knots and samples), or None if it is on it."""
    d = _DEFAULTS
    if (s.n_knots, s.n_samples) == (d.n_knots, d.n_samples):
        return None
    return s.with_(n_knots=d.n_knots, n_samples=d.n_samples)


#: listed when the case's start or its other one is the flyable C1 plan's path and C1's run
#: from its own start finds no plan (``dmc.planner.starts.flyable_path``): the straight path is
#: then that start, and is not solved twice
NO_FLYABLE = "the joint path of the flyable C1 plan (C1's own start finds none)"


#: a warm start that leads nowhere is followed first by a continuation: the grasp point
#: halfway between where its motion ends and the requested one, planned from it, and the
#: request planned from that plan. A move can cross a crease past which the previous plan's
#: kind of motion stops reaching the grasp point, where the cold starts find nothing either:
#: corner_mount's shape-blind C2 after a 1.9 cm move answered "no plan" after 5.4 s and
#: every start, and so did its flyable C2 after a 2 cm move; through the halfway point they
#: plan, in 1.5 s and 1.7 s (4.3 s when tried after the cold starts).
HALFWAY = "the previous plan through the grasp point halfway to it"
HALFWAY_MIN_M = 2 * POS_TOL  # [m] a warm start that ends nearer than this: no halfway point


def _start_miss(prob: Problem) -> NDArray:
    """(3,) [m] where the motion of ``prob``'s x0 ends less the grasp point (eq. (5)'s rows,
    on the optimizer's grid)."""
    return np.asarray(prob.evaluate(prob.x0).eq[:3], dtype=float)


def _halfway_target(prob: Problem) -> NDArray | None:
    """The grasp point halfway from where the motion of ``prob``'s x0 (a warm start) ends to
    the requested one, (3,) [m] (None: it ends within HALFWAY_MIN_M of it)."""
    miss = _start_miss(prob)
    if float(np.linalg.norm(miss)) < HALFWAY_MIN_M:
        return None
    return np.asarray(prob.scenario.target, dtype=float) + miss / 2


def _through(model, prob: Problem, via: NDArray, t0: float, kw: dict) -> PlanResult | None:
    """The request of ``prob`` planned by continuation from its x0: to the grasp point ``via``
    (3,) [m] first, then from that plan to the request (None: no plan that way)."""
    from dmc.planner.problem import build_problem

    s = prob.scenario
    s_via = s.with_(target=tuple(float(v) for v in via))
    try:
        mid = solve(build_problem(model, s_via, prob.x0), warm_started=True, t_start=t0, **kw)
        end = build_problem(model, s, mid.x, **prob.same_reach())
        # the Hessian as plan() would carry it from that start (so the sidecar repeats it)
        near = float(np.linalg.norm(_start_miss(end))) <= CARRY_MAX_M
        carried: dict[str, Any] = dict(kw, hessian=mid.hessian if near else None)
        res = solve(end, warm_started=True, t_start=t0, **carried)
    except InfeasiblePlanError:
        return None
    return _noted(
        res,
        f"through the grasp point halfway from the previous plan's "
        f"({mid.report.iterations} iterations there)",
    )


def _other_start(prob: Problem) -> str | None:
    """The start not yet tried for this problem (None: there is none)."""
    s = prob.scenario
    if s.case == "C1":
        return None
    uses_flyable = prob.motion.spinning or (s.avoid_collisions and s.case in ("C3", "C4"))
    if s.case == "C4" and prob.motion.spinning:
        return "flyable"  # it started on the corridor
    return "straight" if uses_flyable else "flyable"
