"""Solve a built :class:`~dmc.planner.problem.Problem` with SLSQP and check the result.

A solution is accepted only if its converged motion (``Problem.fine_motion``: eq. (3)
integrated with at least 10 RK4 steps per optimizer step, sampled at the output times) meets
every constraint, C3's basic solution keeps clear of its singular configurations (where eq. (3)
turns the joints without bound: a coarse integration steps over them), the arm's speed limits
hold between the samples too, and: final position within 1 mm (eq. 5), final velocity within
1e-4 m/s (eq. 6; relative to a spinning target's grasp point), with ``match_orientation`` the
gripper's axis within 0.5 deg of the fixture's and its angular velocity within 1e-4 rad/s of
the target's, joints inside their limits (eq. 7), |τ_r| <= τ_max (eq. 8), joint and wheel
speeds within the URDF's limits, and, on that grid (ten times denser than the optimizer's
samples), the clearance between every pair of bodies (within 0.5 mm). A run that keeps every
constraint at its own samples while its converged motion breaks one is solved again: with its
final-state rows corrected by the converged motion's difference (``Problem.eq_bias``) when
only the final state misses and the grid is nearly right, else on a finer RK4 grid.
Otherwise :class:`InfeasiblePlanError` says which constraint failed and by how much, and
carries the solver report.

The clearance is constrained at the samples for the pairs that come near (``screen_items``);
when the dense check finds a pair that was screened out, or a dip between samples, the solve
adds the pair (or raises the margin at the samples by the dip) and continues from where it was,
up to ``MAX_ROUNDS`` times; a run that failed at its own samples (``UNCONVERGED``) is not
re-run. A run whose last iterate fails the checks returns instead the shortest earlier
iterate that kept every sampled row, if that one passes them. ``plan`` and ``solve`` run
BLAS on one thread (``one_blas_thread``).

SLSQP's method runs through ``dmc.planner.sqp`` (Kraft's algorithm with a dual active-set
QP solver, DAQP, for its subproblems), which keeps its quasi-Newton Hessian: every run after
the first of a solve goes on from the last one's, and a warm start (``PlanResult.warm_start``)
from the plan it came from.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any, NamedTuple, TypeVar

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import ThreadpoolController

from dmc.capture import ANG_RATE_TOL, AXIS_TOL_DEG
from dmc.collision import CHAIN_INFLATION, Clearance, dense_least_clearance
from dmc.errors import CancelledError, InfeasiblePlanError
from dmc.metrics import Metrics, plan_metrics
from dmc.planner.problem import CLEARANCE_PAD, Evaluation, Problem
from dmc.planner.scenario import Scenario
from dmc.planner.screening import SCREEN_M, limit_thresholds, screen_items, screen_limits
from dmc.planner.sqp import run_scipy_slsqp, run_sqp
from dmc.planner.starts import regridded
from dmc.trajectory import Trajectory

POS_TOL = 1e-3  # [m] eq. (5)
VEL_TOL = 1e-4  # [m/s] eq. (6)
TAU_RTOL = 1e-6  # relative slack on eq. (8)
#: a plan that ends short of the grasp point with the wheels at TAU_BINDING of their torque
#: limit at TAU_BINDING_SHARE of its samples or more is answered with the limit's remedy (the
#: paper's C2 at a hundredth of its limit: 52 % of the samples, 579 mm short)
TAU_BINDING, TAU_BINDING_SHARE = 0.99, 0.25
JOINT_TOL = 1e-6  # [rad] eq. (7)
#: SLSQP stops when an iteration shortens the path by less than this [m] (0.1 mm). Path length
#: is invariant to re-timing, so the optimum is a flat valley; with the clearance active along
#: a face, SLSQP creeps down it by fractions of a millimetre per iteration for dozens of
#: iterations (measured: 10 iterations and a path 0.5 % longer instead of 85 iterations, C1).
FTOL = 1e-4
RATE_RTOL = 1e-6  # relative slack on the speed limits
CLEARANCE_TOL = 5e-4  # [m] the dense check may find the clearance short by this much
#: SLSQP iterations a warm start gets before the default guess is tried. SLSQP starts each run
#: with an identity Hessian, so even a small move costs C2 a new descent of its flat valley:
#: re-solves after a move of up to 2 cm took 46-85 iterations (paper scenario), and a leash
#: of 60 turned one of five into "no plan" (the cold starts then failed too).
WARM_MAXITER = 100
#: a run whose sampled constraints are still this far off (m, cm/s, fraction of a limit) did
#: not converge: it is not run again with more clearance pairs (measured: such re-runs of a
#: C2 request took 16 s and ended no nearer)
UNCONVERGED = 1e-2
#: [rad] a plan that fails the checks only in the converged motion, while the optimizer's arm
#: angles differ from it by more than this, is re-solved on a grid fine enough for this error
MODEL_TOL = 1e-5
#: [m] a warm start's Hessian factor is used only if the start ends this close to the new
#: grasp point (on the optimizer's grid). For moves of up to 2 cm it cuts C2's re-solves
#: several-fold; beyond, it can slow them: the paper's C2 after 5 cm moves took a median
#: 1.35 s with it and 0.84 s without, and a C2 sweep with neighbours 3.3-5 cm apart took
#: 220 s with it and 128 s without (49 rows, 1 worker; 35 and 39 of them solved)
CARRY_MAX_M = 0.03
#: checks of the final state (eqs. (5), (6), the capture orientation) that a run may meet on
#: its own grid and miss in the converged motion; corrected up to MAX_CORRECTIONS times
#: before the grid is refined (measured on the paper's C2 after 2 cm moves: 3 of 10 warm
#: re-solves missed the grasp point by 1.0-2.7 mm, and each re-solve on 400 RK4 steps took
#: 0.4-3.3 s)
FINAL_STATE = ("reach", "final_velocity", "orientation")
MAX_CORRECTIONS = 2
#: [rad] ... while the optimizer's arm angles are within this of the converged ones: the
#: grid is then fine enough for its sensitivities to steer the corrected rows (C2 on 50 RK4
#: steps, 0.15 rad off and 69 mm from the grasp point, corrected, went elsewhere)
CORRECTABLE_RAD = 1e-2
MAX_OPT_REFINED = 800  # RK4 steps: the finest optimizer grid tried
#: C3's basic-solution determinant (relative to t_0) must stay above this along the motion
SINGULAR_TOL = 1e-3
MAX_ROUNDS = 4  # SLSQP runs: the first, and re-runs after the dense check adds pairs or margin
#: a preview (``until_feasible``) stops at the first iterate whose every sampled row, screened
#: or not, is kept within this (m, cm/s, rad, fraction of a limit): well inside the acceptance
#: tolerances above (the rows carry JOINT_MARGIN, INNER and the clearance pad besides)
PREVIEW_TOL = 1e-4
PREVIEW_MESSAGE = "stopped at the first feasible iterate (a preview: not yet the shortest path)"
#: a run whose last iterate fails the checks while an earlier one kept every sampled row
#: (within PREVIEW_TOL) returns the shortest such earlier iterate, if it passes them: SLSQP
#: can leave the constraints on its way down a flat valley and end off them at its iteration
#: limit (seen: a C2 preview was feasible at its 2nd iteration and 3e-3 off at its 10th)
FALLBACK_MESSAGE = "returned the shortest earlier iterate that kept every constraint"


_F = TypeVar("_F", bound=Callable)
_BLAS = ThreadpoolController()


def one_blas_thread(fn: _F) -> _F:
    """Run ``fn`` with BLAS/LAPACK on one thread. SLSQP's subproblems are small (tens of
    variables, thousands of rows): OpenBLAS's threads cost more than they give, and next to
    another busy process (the dashboard's server, a sweep's other workers) they spin against
    it (measured on this 2-core machine: SLSQP's own time in a C4 solve 0.31 s on one thread,
    5.95 s on two beside one busy process)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with _BLAS.limit(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


class Progress(NamedTuple):
    """Reported to the progress callback after each SLSQP iteration.

    Attributes:
        iteration: 1, 2, ...
        objective: current Υ_ε [m].
        violation: largest constraint violation (eq. residual in m or cm/s, ineq shortfall).
        elapsed_s: [s] since the solve started.
    """

    iteration: int
    objective: float
    violation: float
    elapsed_s: float


class SolverReport(NamedTuple):
    """What SLSQP did.

    Attributes:
        success: SLSQP's own verdict.
        status: its exit code; message: its text.
        iterations, n_evaluations, n_gradients: counts, over every run of the solve (its
            re-runs and corrections included).
        solve_s: [s] wall time of build + solve.
        objective: final Υ_ε [m]; max_violation: as in :class:`Progress`.
        warm_started: whether x0 came from a previous solution.
    """

    success: bool
    status: int
    message: str
    iterations: int
    n_evaluations: int
    n_gradients: int
    solve_s: float
    objective: float
    max_violation: float
    warm_started: bool

    def to_dict(self) -> dict:
        return self._asdict()


class PlanResult(NamedTuple):
    """A feasible plan.

    Attributes:
        scenario: the request; trajectory: the samples; metrics: Table 2 and the checks;
        report: the solver report; x: the solution (warm start for the next solve);
        pivots: joints that move in C3 (0-based), else None;
        x0: where the solver started. The path-length optimum is flat, so the plan depends on
        it: a warm-started plan is repeated exactly only from the same x0 and hessian0 (the
        sidecar keeps both).
        hessian: SLSQP's quasi-Newton Hessian of the Lagrangian at x, as its packed LDLᵀ
            factor (``dmc.planner.sqp``; eigenvalues a rounding error short of positive
            raised to ``PACK_FLOOR`` of the largest; None if it had no positive curvature,
            or from SciPy's SLSQP): with x, the start of the next solve (:attr:`warm_start`).
        hessian0: the factor the solver started from (None: the identity).
    """

    scenario: Scenario
    trajectory: Trajectory
    metrics: Metrics
    report: SolverReport
    x: NDArray[np.floating]
    pivots: tuple[int, int, int] | None
    x0: NDArray[np.floating]
    hessian: NDArray[np.floating] | None = None
    hessian0: NDArray[np.floating] | None = None

    @property
    def warm_start(self) -> WarmStart:
        """This plan as the start of a re-solve after a small change of the request."""
        return WarmStart(self.x, self.hessian)


class WarmStart(NamedTuple):
    """Where a re-solve starts: a previous solution's x and, if known, SLSQP's Hessian factor
    there (``PlanResult.hessian``). Without the Hessian SLSQP starts from the identity and
    learns the curvature again (measured on the paper's C2 after a 2 cm move of the grasp
    point: 46-85 iterations, against 11-40 with it)."""

    x: NDArray[np.floating]
    hessian: NDArray[np.floating] | None = None


def _violation(eq: NDArray, ineq: NDArray) -> float:
    return float(max(np.max(np.abs(eq)), -min(0.0, float(np.min(ineq)))))


def _sampled_violation(ev: Evaluation) -> float:
    """The largest violation at the samples of the rows SLSQP sees and of the limit rows
    screened out of them (``Evaluation.limits``)."""
    worst = _violation(ev.eq, ev.ineq)
    if ev.limits is not None and len(ev.limits):
        worst = max(worst, float(-ev.limits.min()))
    return worst


@one_blas_thread
def solve(
    problem: Problem,
    progress: Callable[[Progress], bool | None] | None = None,
    maxiter: int = 200,
    warm_started: bool = False,
    t_start: float | None = None,
    until_feasible: bool = False,
    hessian: NDArray | None = None,
    optimizer: str = "sqp",
) -> PlanResult:
    """Run SLSQP with exact gradients from ``problem.x0``; verify; return the plan.

    The checks are made on the converged motion (``Problem.fine_motion``). When a run keeps
    every constraint at its own samples but that motion breaks one, the optimizer's RK4 grid
    was too coarse (C2-C4: eq. (3) changes fast near configurations where H̃_bm is nearly
    singular): the problem is built again on a grid 2, 4 or 8 times as fine (as RK4's h⁴
    error asks for, up to ``MAX_OPT_REFINED`` steps) and solved from the run's x, or from
    the run's own start if x's motion on the finer grid is another one.

    Args:
        progress: called after every iteration; returning ``False`` cancels the solve
            (raises :class:`CancelledError`).
        maxiter: iteration limit.
        warm_started: recorded in the report.
        t_start: ``time.perf_counter()`` when the request started (defaults to now).
        until_feasible: a preview (the dashboard's live re-planning): stop at the first
            iterate that keeps every sampled constraint (within ``PREVIEW_TOL``) instead of
            going on to shorten the path; the checks below are the same.
        hessian: SLSQP's packed Hessian factor to start from (``PlanResult.hessian`` of the
            solve x0 came from; None or unusable: the identity). Every further run of this
            solve (the re-runs after the dense check, a finer grid) goes on from the last
            run's factor.
        optimizer: ``"sqp"`` (``dmc.planner.sqp.run_sqp``: SLSQP's method with DAQP) or
            ``"scipy-slsqp"`` (SciPy's own SLSQP; no Hessian carried).
    Raises:
        InfeasiblePlanError: no plan meets the constraints (see module docstring).
        CancelledError: the progress callback asked to stop.
    """
    from dmc.planner.problem import build_problem

    t0 = time.perf_counter() if t_start is None else t_start
    prob, notes, hessian0, corrected = problem, [], hessian, 0
    warm0, spent = warm_started, np.zeros(3, dtype=int)  # the runs' counts before the last
    while True:
        try:
            res = _solve_on_grid(
                prob, progress, maxiter, warm_started, t0, until_feasible, hessian, optimizer
            )
        except InfeasiblePlanError as exc:
            x, steps = exc.x, len(prob.t_opt) - 1
            if exc.report is not None:
                r = exc.report
                spent += (r.iterations, r.n_evaluations, r.n_gradients)
            if (
                x is None
                or prob.case == "C1"
                or exc.constraint == "singularity"  # a finer grid would step over it too
                or steps >= MAX_OPT_REFINED
                or _sampled_violation(prob.evaluate(x)) > PREVIEW_TOL
            ):
                raise
            err = prob.model_error(x)
            if err <= MODEL_TOL:
                raise
            if (
                all(b in FINAL_STATE for b in exc.broken)
                and corrected < MAX_CORRECTIONS
                and err <= CORRECTABLE_RAD
            ):
                # only the final state misses in the converged motion: the optimizer's rows,
                # corrected by the difference at x, are solved again from x (a defect
                # correction; the difference changes little over the small move that follows)
                raw = prob.evaluate(x).eq - (0.0 if prob.eq_bias is None else prob.eq_bias)
                bias = prob.converged_eq(x) - raw
                corrected += 1
                off_mm = 1e3 * float(np.linalg.norm(bias[:3]))
                notes.append(f"final state corrected by the converged motion's ({off_mm:.2g} mm)")
                prob = replace(prob, x0=np.array(x, dtype=float), eq_bias=bias, _memo={})
                hessian, warm_started = exc.hessian, True
                continue
            # feasible on the optimizer's grid, not in the converged motion: a finer grid, as
            # fine as RK4's error (~ h^4) says it needs to be
            factor = 2 ** int(np.clip(np.round(np.log2((err / MODEL_TOL) ** 0.25)), 1, 3))
            finer = min(factor * steps, MAX_OPT_REFINED)
            notes.append(
                f"re-solved on {finer} RK4 steps (on {steps} the arm angles were off by "
                f"{err:.2g} rad)"
            )
            grid: dict[str, Any] = dict(
                reach_hint=prob.q_reach, opt_steps=finer, screen_m=prob.screen_m
            )
            again = build_problem(prob.model, prob.scenario, x, **grid)
            hessian = exc.hessian  # the variables are the same
            if _sampled_violation(again.evaluate(x)) > UNCONVERGED:
                # x's motion on the finer grid is another one (it went past a configuration
                # where eq. (3) is singular): start where this solve started
                again = build_problem(prob.model, prob.scenario, prob.x0, **grid)
                hessian = None
            prob, warm_started = again, True
            continue
        if not notes:
            return res
        r = res.report
        report = r._replace(
            message="; ".join([r.message.strip(), *notes]),
            iterations=r.iterations + int(spent[0]),
            n_evaluations=r.n_evaluations + int(spent[1]),
            n_gradients=r.n_gradients + int(spent[2]),
            warm_started=warm0,
        )
        # the start recorded is this solve's own (the sidecar repeats the plan from it)
        return res._replace(report=report, x0=problem.x0, hessian0=hessian0)


def _solve_on_grid(
    problem: Problem,
    progress: Callable[[Progress], bool | None] | None,
    maxiter: int,
    warm_started: bool,
    t0: float,
    until_feasible: bool,
    hessian: NDArray | None,
    optimizer: str = "sqp",
) -> PlanResult:
    """One solve on the problem's own grid (see :func:`solve`)."""
    if optimizer not in OPTIMIZERS:
        raise ValueError(f"optimizer {optimizer!r} is not one of {list(OPTIMIZERS)}")
    run = run_sqp if optimizer == "sqp" else run_scipy_slsqp  # looked up now (tests swap it)
    it = [0]
    stopped = [False]

    best: list = [None, np.inf]  # the shortest iterate of this run that kept every row

    def cb(xk: NDArray) -> None:
        it[0] += 1
        ev = problem.evaluate(xk)
        if progress is not None:
            go = progress(
                Progress(it[0], ev.objective, _violation(ev.eq, ev.ineq), time.perf_counter() - t0)
            )
            if go is False:
                raise CancelledError("solve cancelled")
        if _sampled_violation(ev) <= PREVIEW_TOL:
            if ev.objective < best[1]:
                best[:] = [np.array(xk, dtype=float), ev.objective]
            if until_feasible:
                stopped[0] = True
                raise StopIteration  # SLSQP returns xk

    def fun(x: NDArray) -> float:
        return problem.evaluate(x).objective

    def derivative(name: str) -> Callable[[NDArray], NDArray]:
        """x -> the exact derivative ``name`` of the evaluation at x."""

        def at(x: NDArray) -> NDArray:
            d = getattr(problem.evaluate(x, True), name)
            assert d is not None
            return d

        return at

    grad = derivative("d_objective")
    eq = (lambda x: problem.evaluate(x).eq, derivative("d_eq"))
    ineq = (lambda x: problem.evaluate(x).ineq, derivative("d_ineq"))
    x = np.asarray(problem.x0, dtype=float)
    hessian0, h = hessian, hessian
    nit = nfev = njev = 0
    for _ in range(MAX_ROUNDS):
        stopped[0] = False
        best[:] = [None, np.inf]
        ev0 = problem.evaluate(x)
        units = problem.row_units(len(ev0.eq), len(ev0.ineq))
        res = run(
            fun, grad, eq, ineq, x, problem.bounds(), maxiter, FTOL, callback=cb, hessian=h,
            row_units=units,
        )  # fmt: skip
        x, h = res.x, res.hessian  # a re-run goes on with the curvature learnt so far
        nit, nfev, njev = nit + res.nit, nfev + res.nfev, njev + res.njev
        dense = dense_clearance(problem, x)
        ev_x = problem.evaluate(x)
        if _violation(ev_x.eq, ev_x.ineq) > UNCONVERGED:
            break  # the run failed at its own samples: more pairs or margin would not help
        if not _refine(problem, x, dense):
            break
    message = PREVIEW_MESSAGE if stopped[0] else str(res.message)
    counts = (nit, nfev, njev)
    hessians = (h, hessian0)
    try:
        return _checked(
            problem, x, dense, res, message, counts, t0, warm_started, stopped[0], hessians
        )
    except InfeasiblePlanError as exc:
        exc.hessian = h
        earlier = best[0]
        if earlier is None or np.array_equal(earlier, x):
            raise
        last_error = exc
    # SLSQP left the constraints on its way down and ended off them: the earlier iterate
    message = f"{str(res.message).strip()}; {FALLBACK_MESSAGE}"
    try:
        return _checked(
            problem, earlier, dense_clearance(problem, earlier), res, message, counts, t0,
            warm_started, False, hessians,
        )  # fmt: skip
    except InfeasiblePlanError:
        raise last_error from None  # what the last iterate breaks (and it, to go on from)


def _checked(
    problem: Problem,
    x: NDArray,
    dense: Clearance,
    res,
    message: str,
    counts: tuple[int, int, int],
    t0: float,
    warm_started: bool,
    stopped: bool,
    hessians: tuple[NDArray | None, NDArray | None],
) -> PlanResult:
    """The plan of x with its report, if it passes :func:`check_feasible` (which raises).
    ``hessians``: SLSQP's last factor and the one it started from."""
    ev = problem.evaluate(x)
    traj = problem.trajectory(x, dense.at_anchors)  # the dense check's anchors: the samples
    report = SolverReport(
        bool(res.success) or stopped,
        int(res.status),
        message,
        *counts,
        time.perf_counter() - t0,
        ev.objective,
        _violation(ev.eq, ev.ineq),
        warm_started,
    )
    metrics = plan_metrics(problem.model, problem.scenario, traj, dense)
    try:
        check_feasible(problem, traj, metrics, report, x)
    except InfeasiblePlanError as exc:
        exc.x = np.array(x, dtype=float)
        raise
    return PlanResult(
        problem.scenario, traj, metrics, report, x, problem.pivots, problem.x0, *hessians
    )


def dense_clearance(problem: Problem, x: NDArray) -> Clearance:
    """The least clearance of x's converged motion (``Problem.fine_motion``: at least DENSE
    samples per optimizer step), every pair evaluated at the output samples."""
    t, q = problem.fine_motion(x)
    R_t, p_t = problem.target_poses(t)
    return dense_least_clearance(
        problem.collision, problem.model, t, q, R_t, p_t, problem.r_g0, problem.substeps
    )


def _refine(problem: Problem, x: NDArray, dense: Clearance) -> bool:
    """After a run: if the dense check found the clearance short, add what the samples missed
    (pairs screened out, or margin for a dip between samples) and say whether to run again."""
    limits = problem.evaluate(x).limits
    if problem.limit_rows is not None and limits is not None:
        near = limits < limit_thresholds(problem, len(limits)) / 2
        if np.any(near & ~problem.limit_rows):  # a screened-out limit came near: constrain it
            problem.limit_rows = screen_limits(problem, limits, problem.limit_rows)
            problem.reset()
            return True
    c = problem.scenario.clearance
    if not problem.scenario.avoid_collisions or dense.min_m >= c - CLEARANCE_TOL:
        return False
    before = len(problem.active_items)
    items = screen_items(problem, x, problem.active_items)
    if len(items) > before:
        problem.active_items = items
        problem.reset()
        return True
    at_samples = problem.clearance_rows(problem.q_opt(x))[0]
    if at_samples.size and at_samples.min() >= -1e-6:  # kept at the samples: dips between them
        problem.clearance_pad += (c - dense.min_m) + 1e-3
        problem.reset()
        return True
    return False


def check_feasible(
    problem: Problem,
    traj: Trajectory,
    m: Metrics,
    report: SolverReport,
    x: NDArray | None = None,
) -> None:
    """Raise :class:`InfeasiblePlanError` naming every constraint the trajectory breaks
    (``m.min_clearance_*`` from the dense check). Given the plan's ``x``, also along its
    converged motion (``Problem.fine_motion``, which includes the samples): the arm's speed
    limits between the samples, and C3's basic solution clear of its singular
    configurations.

    The error's ``constraint`` and ``violation`` are the first broken constraint's, in the
    order of ``InfeasiblePlanError.broken``. One broken constraint is named with its remedy;
    several (a run that ended before converging, say) are listed each with its own, none
    said to be enough: a remedy for one alone (raise the torque limit, say) may give no plan."""
    broken = _broken(problem, traj, m, x)
    if not broken:
        return
    hint = "" if report.success else f" (solver: {report.message.strip()})"
    first = broken[0]
    if len(broken) == 1:
        message = f"{first.what}; {first.remedy}" if first.remedy else first.what
    else:
        message = f"the closest plan found breaks {len(broken)} constraints: " + "; ".join(
            (b.what if b.listed is None else b.listed) + (f" ({b.remedy})" if b.remedy else "")
            for b in broken
        )
    raise InfeasiblePlanError(
        first.constraint,
        first.violation,
        message + hint,
        report,
        broken=tuple(b.constraint for b in broken),
    )


class _Broken(NamedTuple):
    """One constraint a trajectory breaks (see :func:`_broken`)."""

    constraint: str
    violation: float  # in the constraint's SI unit
    what: str  # what is broken
    remedy: str = ""  # none: ''
    listed: str | None = None  # how it reads among others (None: as ``what``)


def _broken(problem: Problem, traj: Trajectory, m: Metrics, x: NDArray | None) -> list[_Broken]:
    """Every constraint the trajectory breaks, in the order :func:`check_feasible` checks
    them."""
    s, model = problem.scenario, problem.model
    out: list[_Broken] = []
    lo, hi = model.q_lower[model.arm], model.q_upper[model.arm]
    over = np.maximum(traj.q_arm - hi, lo - traj.q_arm)  # > 0 outside
    k = int(np.argmax(over.max(axis=0)))
    joint_excess = float(over[:, k].max())
    tau_excess = m.max_abs_tau_Nm - s.tau_max
    if tau_excess > TAU_RTOL * s.tau_max:
        out.append(_Broken(
            "wheel_torque",
            tau_excess,
            f"wheel torque limit {s.tau_max:g} N m is too low for t_f = {s.t_f:g} s: the closest "
            f"plan found needs {m.max_abs_tau_Nm:.4g} N m (over by {tau_excess:.3g} N m)",
            "raise the limit or the final time",
            f"the wheel torque reaches {m.max_abs_tau_Nm:.4g} N m, over its limit by "
            f"{tau_excess:.3g} N m",
        ))  # fmt: skip
    if joint_excess > JOINT_TOL:
        out.append(_Broken(
            "joint_limits",
            joint_excess,
            f"arm_joint{k + 1} leaves its limits [{np.degrees(lo[k]):.1f}, {np.degrees(hi[k]):.1f}]"
            f" deg by {np.degrees(joint_excess):.3g} deg",
        ))  # fmt: skip
    if problem.pivots is not None and x is not None:
        t, ratio = problem.pivot_determinants(x)
        k = int(np.argmin(ratio))
        if ratio[k] < SINGULAR_TOL:
            joints = [j + 1 for j in problem.pivots]
            across = (
                " (the grasp configuration lies across such a configuration from the start)"
                if ratio[-1] <= 0
                else ""
            )
            out.append(_Broken(
                "singularity",
                float(SINGULAR_TOL - ratio[k]),
                f"near t = {t[k]:.1f} s the three moving joints {joints} can no longer take the "
                f"wheels' momentum: the determinant of their columns of H̃_bm "
                f"{'changes sign' if ratio[k] <= 0 else 'falls to ' + f'{ratio[k]:.2g}'} "
                f"(relative to t_0), and eq. (3)'s basic solution turns them without bound "
                f"there{across}",
                "move the grasp point or use C1, C2 or C4",
            ))  # fmt: skip
    fine = traj.dq_arm if x is None else problem.fine_arm_rates(x)
    for what, rates, limit in (
        ("arm_joint", fine, model.dq_max[model.arm]),
        ("rw_joint", traj.dq_rw, model.dq_max[model.wheels]),
    ):
        ratio = np.abs(rates).max(axis=0) / limit
        k = int(np.argmax(ratio))
        if ratio[k] > 1.0 + RATE_RTOL:
            excess = float(np.abs(rates[:, k]).max() - limit[k])
            at_samples = what == "arm_joint" and np.abs(traj.dq_arm[:, k]).max() <= limit[k] * (
                1.0 + RATE_RTOL
            )
            advice = (
                "between the samples: the motion passes near a configuration where eq. (3) "
                "is singular (the arm cannot take the wheels' momentum there); move the grasp "
                "point or try another case"
                if at_samples
                else "raise the final time"
            )
            out.append(_Broken(
                "joint_velocity" if what == "arm_joint" else "wheel_speed",
                excess,
                f"{what}{k + 1} turns at {np.abs(rates[:, k]).max():.4g} rad/s, over its speed "
                f"limit {limit[k]:g} rad/s by {excess:.3g} rad/s",
                advice,
            ))  # fmt: skip
    if s.avoid_collisions and m.min_clearance_m < s.clearance - CLEARANCE_TOL:
        a, b = m.min_clearance_pair
        short = s.clearance - m.min_clearance_m
        how = (
            f"pass through each other by {-m.min_clearance_m:.3f} m"
            if m.min_clearance_m < 0
            else f"come within {m.min_clearance_m:.3f} m of each other"
        )
        out.append(_Broken(
            "collision",
            short,
            f"{a} and {b} {how} at t = {m.min_clearance_t_s:.1f} s (clearance "
            f"{s.clearance:g} m, short by {short:.3f} m)",
            "move the grasp point, lower the clearance or try another case",
        ))  # fmt: skip
    if m.final_position_error_m > POS_TOL:
        # short of the grasp point with the wheels held at their torque limit: the limit binds
        at_limit = float(np.mean(np.abs(traj.tau_rw).max(axis=1) >= TAU_BINDING * s.tau_max))
        binds = at_limit >= TAU_BINDING_SHARE and all(b.constraint != "wheel_torque" for b in out)
        out.append(_Broken(
            "reach",
            m.final_position_error_m,
            f"the end effector ends {m.final_position_error_m * 1e3:.3g} mm from the target "
            f"(tolerance {POS_TOL * 1e3:g} mm)",
            f"the wheels are at their torque limit for {at_limit:.0%} of the motion: raise the "
            f"limit or the final time"
            if binds
            else "",
        ))  # fmt: skip
    if m.final_velocity_error_mps > VEL_TOL:
        out.append(_Broken(
            "final_velocity",
            m.final_velocity_error_mps,
            f"the final end-effector velocity misses the requested one by "
            f"{m.final_velocity_error_mps:.3g} m/s (tolerance {VEL_TOL:g} m/s)",
        ))  # fmt: skip
    if s.match_orientation and (
        m.capture_axis_error_deg > AXIS_TOL_DEG or m.capture_rel_angular_speed_radps > ANG_RATE_TOL
    ):
        out.append(_Broken(
            "orientation",
            m.capture_axis_error_deg,
            f"at t_f the gripper's approach axis is {m.capture_axis_error_deg:.3g} deg from the "
            f"fixture's (tolerance {AXIS_TOL_DEG:g} deg) and it turns "
            f"{m.capture_rel_angular_speed_radps:.3g} rad/s relative to the target (tolerance "
            f"{ANG_RATE_TOL:g} rad/s)",
        ))  # fmt: skip
    return out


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
    tried. Requests refused before solving (out of reach, inside the body, a case that cannot
    match the orientation) are refused at once.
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
        alt = None if other == prob.guess else build_problem(model, scenario, start=other)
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
                    build_problem(model, scenario, x0, reach_hint=prob.q_reach), t_start=t0, **kw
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
        # (SciPy's SLSQP from the case's start came last until 2026-12-21: see OPTIMIZERS.)
        draws = np.random.default_rng(0).normal(size=(PERTURBED_STARTS, len(prob.x0)))
        # (each: how a plan from it is noted, what the answer lists if it finds none (None:
        # not on its own), its start (None: the closest iterate so far), screen, optimizer and
        # clearance margin (None: the problem's own))
        n = PERTURBED_STARTS
        attempts: list[tuple[str, str | None, NDArray | None, float, str, float | None]] = []
        if scenario.avoid_collisions:  # else WIDE and TIGHT have nothing to change
            attempts.append((WIDE, WIDE, prob.x0, SCREEN_WIDE_M, "sqp", None))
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
            again = build_problem(
                model, scenario, x_from, reach_hint=prob.q_reach, screen_m=screen_m
            )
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
    raise InfeasiblePlanError(
        closest.constraint,
        closest.violation,
        f"{closest} (starts tried: {', '.join(tried)}{where})",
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


#: SciPy's SLSQP from the case's initial guess was the last try before "no plan" until
#: 2026-12-21 (on 2026-12-16, of 7 grasp points near the paper's, it had planned 4, one of them
#: only it). Measured since: it planned none of 276 requests (C1, C2 and C4 at each chaser's own
#: grasp point and 23 within 2 cm, seed 11) nor of 120 random ones (the fuzz, seeds 5 and 6),
#: while it took 92 s of the fuzz's 171 s: its NNLS runs over every row (a "no plan" for C4 on
#: corner_mount, 57 s, spent 47 s in it). ``solve(optimizer="scipy-slsqp")`` still runs it.
OPTIMIZERS = ("sqp", "scipy-slsqp")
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
        end = build_problem(model, s, mid.x, reach_hint=prob.q_reach)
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
