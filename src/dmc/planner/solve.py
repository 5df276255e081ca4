"""Solve a built :class:`~dmc.planner.problem.Problem` with SLSQP, and accept the result only
if its converged motion passes the checks of :mod:`dmc.planner.acceptance`.

A run that keeps every constraint at its own samples while its converged motion breaks one is
solved again: with its final-state rows corrected by the converged motion's difference
(``Problem.eq_bias``) when only the final state misses and the grid is nearly right, else on a
finer RK4 grid. Otherwise :class:`InfeasiblePlanError` says which constraint failed and by how
much, and carries the solver report.

The clearance is constrained at the samples for the pairs that come near (``screen_items``);
when the dense check finds a pair that was screened out, or a dip between samples, the solve
adds the pair (or raises the margin at the samples by the dip) and continues from where it was,
up to ``MAX_ROUNDS`` times; a run that failed at its own samples (``UNCONVERGED``) is not
re-run. A run whose last iterate fails the checks returns instead the shortest earlier
iterate that kept every sampled row, if that one passes them. ``solve`` (and
:func:`dmc.planner.chain.plan`, which builds a request and tries the other starts when a
solve finds no plan) run BLAS on one thread (``one_blas_thread``).

SLSQP's method runs through ``dmc.planner.sqp`` (Kraft's algorithm with a dual active-set
QP solver, DAQP, for its subproblems), which keeps its quasi-Newton Hessian: every run after
the first of a solve goes on from the last one's, and a warm start (``PlanResult.warm_start``)
from the plan it came from.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any, NamedTuple, TypeVar

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import ThreadpoolController

from dmc import _helper_thread
from dmc.collision import Clearance
from dmc.errors import CancelledError, InfeasiblePlanError
from dmc.metrics import Metrics, plan_metrics
from dmc.planner.acceptance import CLEARANCE_TOL, check_feasible, motion_clearance
from dmc.planner.problem import Evaluation, Problem
from dmc.planner.scenario import Scenario
from dmc.planner.screening import items_run_into, limit_thresholds, screen_items, screen_limits
from dmc.planner.sqp import run_scipy_slsqp, run_sqp
from dmc.trajectory import Trajectory

#: SLSQP stops when an iteration shortens the path by less than this [m] (0.1 mm). Path length
#: is invariant to re-timing, so the optimum is a flat valley; with the clearance active along
#: a face, SLSQP creeps down it by fractions of a millimetre per iteration for dozens of
#: iterations (measured: 10 iterations and a path 0.5 % longer instead of 85 iterations, C1).
FTOL = 1e-4
#: a run whose sampled constraints are still this far off (m, cm/s, fraction of a limit) did
#: not converge: it is not run again with more clearance pairs (measured: such re-runs of a
#: C2 request took 16 s and ended no nearer)
UNCONVERGED = 1e-2
#: [rad] a plan that fails the checks only in the converged motion, while the optimizer's arm
#: angles differ from it by more than this, is re-solved on a grid fine enough for this error
MODEL_TOL = 1e-5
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
#: a request whose grasp point no reaching configuration reaches with the clearance kept on
#: the spheres, while one keeps it on the exact shapes, is planned that way from the start
#: (``Problem.tight_reach``, ``dmc.planner.starts.clear_reach``), and its answer says so.
#: Measured on 135 grasp points of C1 (each chaser's own and 6 within 5 cm, on the four
#: chasers and 15 generated ones): the search found none on the spheres for 15 (0.3-0.85 s
#: each); C1 planned 11 of them, 8 only from TIGHT after the case's start and WIDE had
#: failed. On the spheres' margin less CHAIN_INFLATION, from the plain reach, it finds one
#: for 3 (random8_7's, 11 iterations): C1 and C4 plan them from their own start (C4 0.99 /
#: 1.47 / 1.13 s, 1.8-2.0 s before)
TIGHT_REACH = (
    "with the clearance kept on the exact shapes only (no configuration that reaches the "
    "grasp point keeps it on the optimizer's sphere chains)"
)
#: SciPy's SLSQP from the case's initial guess was the last try before "no plan" until
#: 2026-12-21 (on 2026-12-16, of 7 grasp points near the paper's, it had planned 4, one of them
#: only it). Measured since: it planned none of 276 requests (C1, C2 and C4 at each chaser's own
#: grasp point and 23 within 2 cm, seed 11) nor of 120 random ones (the fuzz, seeds 5 and 6),
#: while it took 92 s of the fuzz's 171 s: its NNLS runs over every row (a "no plan" for C4 on
#: corner_mount, 57 s, spent 47 s in it). ``solve(optimizer="scipy-slsqp")`` still runs it.
OPTIMIZERS = ("sqp", "scipy-slsqp")
#: A cold run that starts further off than UNCONVERGED (C2-C4's straight start passes through
#: the chaser's body) ends far from the motion its clearance items were screened on (the
#: items' distances change by a median of 0.36 m over the paper's C2). At its first iterate
#: within SCREEN_AT of every sampled row, the motion is screened again
#: (:func:`dmc.planner.screening.items_run_into`); if it runs into a pair at a sample that no
#: row holds, the run stops there and goes on from that iterate, with its Hessian, with the
#: pairs it came near constrained: once per solve, and not in warm re-solves (they start near
#: their plan) nor previews. Before, such a run converged through the pair, the dense check
#: found it, and a second run climbed out of it: short_arm_tilted's own C2 took 34
#: iterations to a 0.82 m path through link and body, then 36 more to 1.43 m; it now takes 36
#: in all (screened at its 10th iterate), to 1.43 m. A screen costs ~1.5 ms; runs that meet no
#: such pair are unchanged. Measured on C2 at the four chasers' own grasp points and 11 within
#: 2 cm of each (``bench_geometries.py --cases C2 --repeats 1 --nearby 11``, back to back):
#: 5,997 -> 5,207 iterations with ``--seed 5``, 5,064 -> 3,899 with ``--seed 11``, 44 of 44
#: planned either way. An earlier form (whose restart counted as one of MAX_ROUNDS; the run
#: that goes on now does not) took 5,184 at 3e-3, 5,580 at 1e-2 and 5,424 at 3e-2 with seed 5.
#: Stopping wherever the screen adds items (near ones too, not only those run into) also
#: restarted runs that had no need: long_arm's own 94 -> 107 iterations.
SCREEN_AT = 3e-3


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
                opt_steps=finer, screen_m=prob.screen_m, **prob.same_reach()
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
    rescreen = [  # screen the run's motion again once it comes near feasibility (SCREEN_AT)
        problem.scenario.avoid_collisions
        and not (warm_started or until_feasible)
        and _sampled_violation(problem.evaluate(problem.x0)) > UNCONVERGED
    ]
    rescreened = [False]

    def cb(xk: NDArray) -> None:
        it[0] += 1
        ev = problem.evaluate(xk)
        if progress is not None:
            go = progress(
                Progress(it[0], ev.objective, _violation(ev.eq, ev.ineq), time.perf_counter() - t0)
            )
            if go is False:
                raise CancelledError("solve cancelled")
        if rescreen[0] and _sampled_violation(ev) <= SCREEN_AT:
            rescreen[0] = False
            items = items_run_into(problem, xk)
            if items is not None:  # go on from xk with the pairs it runs into constrained
                problem.active_items = items
                problem.reset()
                rescreened[0] = True
                raise StopIteration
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
    rounds = 0
    while rounds < MAX_ROUNDS:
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
        if rescreened[0]:  # the run stopped for the pairs it ran into: on, from where it was
            rescreened[0] = False
            continue
        rounds += 1
        dense, traj = _checked_motion(problem, x)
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
            problem, x, dense, traj, res, message, counts, t0, warm_started, stopped[0],
            hessians,
        )  # fmt: skip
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
            problem, earlier, *_checked_motion(problem, earlier), res, message, counts, t0,
            warm_started, False, hessians,
        )  # fmt: skip
    except InfeasiblePlanError:
        raise last_error from None  # what the last iterate breaks (and it, to go on from)


def _checked_motion(problem: Problem, x: NDArray) -> tuple[Clearance, Trajectory]:
    """The dense clearance check of x's converged motion and its trajectory on the output
    samples, with the check's least clearance at each. Both read the converged motion,
    decoded first; the check (a compiled loop, which releases the GIL) then runs on this
    thread while the helper thread builds the trajectory (numpy, which holds it)."""
    t, q = problem.fine_motion(x)
    problem.target_poses(t)  # cached here: the check only reads the problem
    dense, traj = _helper_thread.both(
        lambda: motion_clearance(problem, t, q),
        lambda: problem.trajectory(x, np.zeros(len(problem.t))),
    )
    return dense, replace(traj, min_clearance=np.asarray(dense.at_anchors, dtype=float))


def _checked(
    problem: Problem,
    x: NDArray,
    dense: Clearance,
    traj: Trajectory,
    res,
    message: str,
    counts: tuple[int, int, int],
    t0: float,
    warm_started: bool,
    stopped: bool,
    hessians: tuple[NDArray | None, NDArray | None],
) -> PlanResult:
    """The plan of x with its report, if it passes :func:`check_feasible` (which raises).
    ``dense``, ``traj``: x's dense check and trajectory (:func:`_checked_motion`);
    ``hessians``: SLSQP's last factor and the one it started from."""
    ev = problem.evaluate(x)
    if problem.tight_reach:
        message = f"{message.strip()}; {TIGHT_REACH}"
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
