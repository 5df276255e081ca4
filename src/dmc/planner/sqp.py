"""SLSQP's method with a dual active-set QP solver: the planner's optimizer.

The planner's problems have few variables (21 for C2, 49-70 for C1 and C4) and thousands of
constraint rows (the clearance at every sample of every pair that comes near, the wheel
torques at every sample), of which a few dozen are active. SLSQP (Kraft 1988, as in
``scipy.optimize.minimize(method="SLSQP")``) solves each QP subproblem as a least-squares
problem through NNLS over all the rows: measured on the paper's C2, 11-45 ms per iteration,
54 % of the solve. A dual active-set method (DAQP, Arnström, Bemporad and Axehill 2022)
starts from the unconstrained step and adds only the rows that bind: 0.3-1.4 ms on the same
subproblems.

Each QP is solved over a working set of its rows (``WORKING_ROWS``), grown by the rows its
step breaks: the QP's own solution, with DAQP's setup on a few hundred rows instead of
thousands. A run whose relaxed QPs stall (see below) restores feasibility first, by
Levenberg-Marquardt on the violation alone (``STALL_XI``), as filter SQP methods do
(Fletcher and Leyffer 2002), and so does a run whose consistent QPs creep, their steps cut
by the line search while the violation stays (``CREEP_STEPS``); a run ends when it stalls
again after its last restoration (locally infeasible: the planner tries its next start).

Three changes to B and its steps fit it to the planner's flat, curved valleys
(``SKIP_NEGATIVE_CURVATURE``, ``FRESH_WHEN_CONSISTENT``, ``STEP_MEMORY``). Everything else is
Kraft's algorithm, step for step (``slsqp_optmz.f``): the QP with the
damped-BFGS Hessian B of the Lagrangian, the augmented QP with one relaxation variable ξ when
the linearization is inconsistent (constraints c (1 - ξ) + A d, ξ's curvature 100, times 10
while it stays inconsistent), the L1 merit function f + Σ μ_j |c_j⁻| with μ_j = max(|λ_j|,
(μ_j + |λ_j|) / 2), the inexact line search (Armijo with 1/10, quadratic interpolation, step
factor >= 0.1, at most 10 trials; before it shortens a full step near the constraints, that
step with a second-order correction is tried: ``SECOND_ORDER``), the reset of B to the
identity on an ascent direction (at most 5 times), and the same convergence tests on
``ftol``. B is kept as a dense matrix, so it is read at the end and given at the start
directly (``hessian``, in SLSQP's packed LDLᵀ layout, which the sidecars keep:
:func:`pack_ldl`). A given B is trusted for the curvature it
learnt, not for the flatness: its eigenvalues below the identity's (1) are raised to 1
(:func:`floor_curvature`), so a warm start never steps further than a cold one would along a
direction the last run saw as flat (measured with SciPy's SLSQP, median of 8 moves of up to
2 cm: C1 on short_arm_tilted 0.127 s with the raw factor, 0.058 s floored; C2 on long_arm
0.113 / 0.085 s), and to at least 1/MAX_CONDITION of its largest. The path length does not
change when the same path is flown with another timing, so C2's wheel-rate variables have
directions that are nearly flat, while others are stiff: the paper's C2 plan leaves B with
eigenvalues from 1e-10 to 1e7. Floored only at 1, a warm start after a move of up to 2 cm
wanders down those directions (median of 15 moves: 28 iterations, 0.18 s, paths a median
32 mm shorter than a cold solve at the same grasp point); with the condition number capped
at 1e5, 22 iterations and 0.15 s, paths as long as the cold solve's (median -1 mm); at 1e4,
13 iterations, but 18 mm longer. C1, C3 and C4 leave B within five decades: unchanged.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import daqp
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

Array = NDArray[np.floating]

#: exit statuses, numbered as SLSQP's modes (``SolverReport.status``)
EXIT_MESSAGES = {
    0: "Optimization terminated successfully",
    3: "QP subproblem not solved",
    4: "Inequality constraints incompatible",
    8: "Positive directional derivative for linesearch",
    9: "Iteration limit reached",
}

INF = 1e30  # DAQP's infinity
ALPHA_MIN = 0.1  # smallest step factor of one line-search trial
MAX_TRIALS = 10  # line-search trials before a step is taken as it is
MAX_RESETS = 5  # resets of B to the identity (ascent directions) before giving up
XI_CURVATURE = 100.0  # curvature of the relaxation variable in the augmented QP
MAX_INCONSISTENT = 5  # times ξ's curvature is raised tenfold while the QP stays infeasible
_EQ, _INEQ = 5, 0  # DAQP's row senses
_OPTIMAL = (1, 2)  # DAQP exit flags of a solved QP
_INFEASIBLE = -1
#: DAQP iterations per QP subproblem. A QP over tens of variables binds at most a few dozen
#: rows: the paper's C2 median 32 iterations, at most ~50. With B's condition number near
#: 1e17 (C2's flat directions next to stiff ones) DAQP cycles: on short_arm_tilted's C2 four
#: subproblems took 5,000-10,000 iterations and 0.3-0.5 s each, 1.6 s of a 3.4 s solve. A
#: subproblem that needs more is treated as unsolved (B is reset to the identity, as SLSQP
#: does for a failed subproblem): that C2 took 2.0 s, 246 iterations, to a path 3 % shorter.
QP_ITER_LIMIT = 200
#: Feasibility restoration. SLSQP's relaxed QP scales its whole step by 1 - ξ when the
#: linearization is inconsistent; from a start deep in the constraints (C2's straight start
#: near the paper's grasp point: 800 clearance rows broken) it can take slivers of 1e-4 of
#: its step for 200 iterations and end with nothing. After STALL_STEPS iterations in a row
#: whose relaxed QP took less than STALL_XI of its step, the run first minimises the
#: violation alone by Levenberg-Marquardt (at most RESTORE_STEPS steps, stopping when the
#: linearization is consistent again or the violation stalls), then goes on from the identity,
#: at most MAX_RESTORATIONS times per run. Measured on C2 at 48 grasp points (each of the
#: four chasers' own and 11 up to 2 cm from it): 42 planned in 178 s without it, 46 in 58 s
#: with it (one fewer on corner_mount, three more on the package's, one more on
#: short_arm_tilted, whose median fell from 1.7 to 0.9 s); the paper's own C2 does not stall
#: and is unchanged (38 iterations). A run whose relaxed QPs stall again after its last
#: restoration ends there (status 4: the linearization stays inconsistent at what both
#: restorations found a local minimum of the violation; a filter method's "locally
#: infeasible"), and the planner tries its next start. Such runs had gone on taking slivers
#: to the iteration limit: on C2 at 96 grasp points (each chaser's own and 23 up to 2 cm
#: along each axis from it: ``bench_geometries.py --cases C2 --repeats 1 --nearby 23 --seed
#: 11``) every plan and its path are the same; the 92 nearby took 108-110 s instead of
#: 118-123 s (two runs each), the package's one "no plan" 13 s instead of 17 s (its starts'
#: runs end after 45-56 iterations instead of 200), short_arm_tilted's own grasp point
#: 2.7-2.9 s instead of 4.3-6.8 s.
STALL_XI = 0.02
STALL_STEPS = 5
MAX_RESTORATIONS = 2
RESTORE_STEPS = 60
RESTORE_WINDOW = 5
RESTORE_GAIN = 0.9
RESTORE_DAMPING, RESTORE_DAMPING_MIN, RESTORE_DAMPING_MAX = 1e-3, 1e-9, 1e8
#: A QP subproblem is solved over a working set of its rows: it starts with the equalities, the
#: violated rows and the WORKING_ROWS rows nearest their linearized boundary, and adds every
#: row its step breaks until the step keeps them all (the QP's own solution: it is convex).
#: DAQP's setup factors and transforms every row it is given (~0.5 ms for C2's ~3,000 rows,
#: more than its solve); a step binds a few dozen.
WORKING_ROWS = 100
STOPPED = -1  # the status of a run the callback ended (SLSQP's mode between iterations)
MAX_CONDITION = 1e5  # a carried B's eigenvalues are raised to at least its largest / this
#: A run's last B is handed on (``SqpResult.hessian``) as its Cholesky factor. C2's B can end
#: with its smallest eigenvalues a rounding error below zero (seen: -2.9e-10 next to 1.7e6),
#: and was then not handed on at all: 4 of 22 C2 plans on the four chasers (their own grasp
#: points and 5 within 2 cm), whose warm re-solves started from the identity (the package's,
#: 2 cm moves: 20-41 iterations, 0.13-0.23 s; handed on with its eigenvalues raised to this
#: fraction of its largest: 3-9 iterations, 0.04-0.07 s). The next run floors them far higher
#: anyway (``floor_curvature``).
PACK_FLOOR = 1e-12
#: When the line search would shorten the full step of a consistent QP that left the rows
#: more violated than it found them, from an iterate near them (violation < SOC_NEAR in row
#: units), it first tries that step with a second-order correction
#: (:func:`_second_order_correction`; Nocedal and Wright, section 15.6). C2's end-effector
#: position at t_f curves away from its linearization: a full step of a warm re-solve on the
#: paper's scenario put it 6 mm off where the QP had it on the grasp point, 0.5 mm at 0.3 of
#: the step (the error is quadratic: the Maratos effect). The L1 merit function rejected it,
#: the quadratic interpolation cut it to 0.1-0.2, and the run crept along the constraints,
#: then stopped early: a step cut tenfold shortens the path by less than ftol, which Kraft's
#: test takes for convergence. Measured on C2, 2 cm warm re-solves (20 on each of the four
#: chasers): median 0.187 -> 0.069 s (long_arm 0.42 -> 0.065 s); cold, the paper's C2 goes on
#: from 38 iterations to 101, to a path of 1.98 m instead of 2.10 m; at two draws of 11 and 12
#: grasp points within 2 cm of each chaser's own, medians 0.89 / 0.36 / 0.88 / 0.60 -> 0.83 /
#: 0.27 / 0.79 / 0.65 s and 0.92 / 0.31 / 0.79 / 0.78 -> 1.06 / 0.26 / 1.05 / 0.90 s (package /
#: corner_mount / short_arm_tilted / long_arm), 89 -> 88 of 92 planned, paths shorter
#: (long_arm's own grasp point 1.04 -> 0.78 m). Tried whenever a full step failed (an earlier
#: version), the correction also fired far from the constraints and cost cold runs (the
#: package's C2 0.73 -> 1.09 s median near its grasp point).
SECOND_ORDER = True
SOC_SHARE = 0.5  # a correction longer than this fraction of its step is not tried
SOC_NEAR = 1e-2  # ... nor one from an iterate whose violation (in row units) is this or more
#: Three changes to Kraft's quasi-Newton Hessian B and its steps, for the planner's flat,
#: curved valleys. Traced on the paper's C2 (cold, 101 iterations), B's curvature on the
#: null space of the binding rows was 1e2-5e4 where the Lagrangian's own (by finite
#: differences) was -4 to 7, most of it 1e-4 to 1e-2: steps 100-1000 times too short, 75
#: iterations of valley descent at 1e-3 m each. B had learnt it from steps of negative
#: curvature (sᵀy / sᵀBs down to -485, the clearance and torque rows' curvature times their
#: multipliers: the full-space Hessian has eigenvalues near -1e4): Powell's damping then
#: replaces y by θ y + (1 - θ) B s with θ ~ 1e-3, and θ y still puts curvature of order
#: |θ y|² / (0.2 sᵀBs) along y, across the valley as well.
#: SKIP_NEGATIVE_CURVATURE: a step of a consistent QP with sᵀy <= 0 leaves B as it is (the
#: other standard choice, Nocedal and Wright, section 18.3); 0 < sᵀy < 0.2 sᵀBs is damped as
#: before, and so is every step of a relaxed QP: skipped there too, B stayed too soft for the
#: relaxed steps, which the line search then cut to 1/100 for the rest of the run (C2 at 96
#: grasp points, the four chasers' own and 23 within 2 cm of each: 86 planned, against 92
#: with Kraft's B and 93 damped in relaxed phases).
#: FRESH_WHEN_CONSISTENT: the first consistent QP after relaxed ones is solved again from the
#: identity: B learnt the relaxed problem's curvature from steps scaled by 1 - ξ.
#: STEP_MEMORY: after the line search shortened a consistent QP's step, the next consistent
#: QP's step is kept within the step taken (an infinity-norm box in the scaled variables,
#: the QP solved again within it), doubled after each whole step that reaches it. With a
#: softer B, the paper's C2 took whole QP steps of |d| ~ 1 that the merit function cut to
#: 0.1 twenty times in a row (the rows curve: the violation rose from 4e-3 to 0.1-0.3): a QP
#: solved within the radius gives a better step than a cut of the unbounded one.
#: Measured with the three, C2 cold at those 96 grasp points (``plan``): 92 -> 93 planned,
#: median 0.765 -> 0.524 s (at the own grasp points of package / long_arm 101 -> 113 / 158 ->
#: 129 iterations, paths 1.98 -> 1.93 / 0.78 -> 0.76 m); C2 warm, 20 moves of up to 2 cm on
#: each chaser: median 0.072 -> 0.060 s (corner_mount 0.111 -> 0.088 s); C1, C3 and C4 within
#: an iteration or two.
SKIP_NEGATIVE_CURVATURE = True
FRESH_WHEN_CONSISTENT = True
STEP_MEMORY = True
RADIUS_MIN = 1e-3  # the step memory's smallest radius (scaled variables)
#: A run also restores feasibility first (as after STALL_STEPS relaxed QPs) when its consistent
#: QPs creep: CREEP_STEPS iterations in a row whose step the line search cut at least twice
#: (CREEP_TRIALS trials: to at most a tenth of the QP's, often a hundredth), from an iterate
#: further than CREEP_THETA from feasibility (in row units), and which lowered the violation
#: by less than 1 - CREEP_GAIN. There the rows curve away from their linearization within a
#: fraction of the step: the QP's step keeps paying for a violation it does not remove, and
#: the run climbs the objective without coming nearer to feasibility, which a filter method's
#: tiny trust region would hand to its restoration phase. Traced on short_arm_tilted's own C2
#: from the case's start: iterations 29-200 took steps of ~2e-3 at 4-5 trials each, the
#: violation 1.2 -> 0.93, the path 2.9 -> 4.1 m, and the run ended at the iteration limit
#: with no plan (the flyable C1 path's start then planned it, 2.6 s in all). With the
#: trigger it plans from the case's own start: 121 iterations, 0.9 s, 1.47 m (1.45 m from the
#: flyable start). Measured with ``bench_geometries.py``, back to back with the code before
#: (iterations of every run of every start, which it prints): C2 cold, ``--cases C2 --repeats
#: 1 --nearby 23 --seed 11``, 91 of 92 planned either way, 13,224 -> 11,902 iterations, 107 s
#: either way; C2 warm, ``--cases C2 --repeats 1 --warm-moves 20`` with ``--seed 1`` and
#: ``--seed 11``, 2,986 -> 2,322 and 2,873 -> 2,662 iterations (corner_mount's slowest move
#: 10.3 -> 4.7 s), the same moves planned; C1 and C4, ``--nearby 23 --seed 11``, the same
#: 2,214 and 2,943 iterations. On the 96 requests of the first with the four own grasp
#: points (a local count): five iterations in a row instead of three, 12,353 iterations
#: instead of 11,973; a single cut instead of two, 11,786, but 49 s instead of 40 s on
#: short_arm_tilted.
CREEP_STEPS = 3
CREEP_TRIALS = 3
CREEP_THETA = 1e-2
CREEP_GAIN = 0.9


def run_sqp(
    fun: Callable[[Array], float],
    grad: Callable[[Array], Array],
    eq: tuple[Callable[[Array], Array], Callable[[Array], Array]],
    ineq: tuple[Callable[[Array], Array], Callable[[Array], Array]],
    x0: Array,
    bounds: Sequence[tuple[float | None, float | None]],
    maxiter: int,
    ftol: float,
    callback: Callable[[Array], None] | None = None,
    hessian: Array | None = None,
    row_units: Array | None = None,
) -> SqpResult:
    """Minimise ``fun`` subject to eq(x) = 0 and ineq(x) >= 0 (each a pair of value and
    Jacobian functions) within ``bounds``, from ``x0`` and, if given and usable, the packed
    LDLᵀ Hessian factor ``hessian`` (its curvature floored at the identity's; else from the
    identity). ``callback(x)`` runs after each iteration with the accepted iterate; raising
    StopIteration there ends the run at that iterate (status ``STOPPED``).
    ``SqpResult.hessian`` is the packed factor at the end, for the next run. ``row_units``
    (m,), the equality rows then the inequality rows: each row's violation is measured in
    this unit in the convergence tests (default 1: every row converged to ``ftol``); the QP
    and the merit function see the rows as they are."""
    x: Array = np.array(x0, dtype=float)
    n = len(x)
    lo = np.array([-INF if a is None or not np.isfinite(a) else a for a, _ in bounds], float)
    hi = np.array([INF if b is None or not np.isfinite(b) else b for _, b in bounds], float)
    x = np.clip(x, lo, hi)
    acc, tol = abs(float(ftol)), 10.0 * abs(float(ftol))

    def values(x: Array) -> tuple[float, Array]:
        return float(fun(x)), np.concatenate([np.atleast_1d(eq[0](x)), np.atleast_1d(ineq[0](x))])

    def jacobians(x: Array) -> tuple[Array, Array]:
        g = np.asarray(grad(x), dtype=float)
        A = np.vstack([np.reshape(eq[1](x), (-1, n)), np.reshape(ineq[1](x), (-1, n))])
        return g, np.ascontiguousarray(A, dtype=float)

    meq = len(np.atleast_1d(eq[0](x)))
    f, c = values(x)
    g, A = jacobians(x)
    m = len(c)
    units = np.ones(m) if row_units is None else np.asarray(row_units, dtype=float)
    nfev = njev = 1
    B = _start_matrix(hessian, n)
    mu = np.zeros(m)
    resets, nit, status = 0, 0, 9
    stalled = restorations = creep = 0
    f0 = f
    relaxed = False  # a QP of this run has been relaxed since B was last reset
    radius = np.inf  # the step memory (see STEP_MEMORY)
    s: Array = np.zeros(n)
    while True:
        nit += 1
        if nit > maxiter:
            status = 9
            break
        first = _first_rows(A, c, meq)  # the QPs at this iterate start from the same rows
        step = _search_direction(B, g, A, c, meq, lo - x, hi - x, first)
        if isinstance(step, int):
            # the relaxed QP always has d = 0, ξ = 1: a failure is B's conditioning (its
            # curvatures can span 16 decades), so try again from the identity
            if resets < MAX_RESETS and not np.array_equal(B, np.eye(n)):
                resets += 1
                B = np.eye(n)
                continue
            status = step
            break
        s, lam, h4 = step
        if h4 < 1.0:
            relaxed = True
        elif relaxed and FRESH_WHEN_CONSISTENT:
            # the first consistent QP after relaxed ones: B learnt the relaxed problem's
            # curvature, with its steps scaled by 1 - ξ; start the consistent phase afresh
            relaxed, B = False, np.eye(n)
            step = _search_direction(B, g, A, c, meq, lo - x, hi - x, first)
            if isinstance(step, int):
                status = step
                break
            s, lam, h4 = step
        if h4 == 1.0 and float(np.abs(s).max()) > radius:
            # longer than the last step the line search took: the same QP within that radius
            boxed = _search_direction(
                B, g, A, c, meq, np.maximum(lo - x, -radius), np.minimum(hi - x, radius), first
            )
            if not isinstance(boxed, int) and boxed[2] == 1.0:
                s, lam, h4 = boxed
        stalled = stalled + 1 if h4 < STALL_XI else 0
        if stalled >= STALL_STEPS or creep >= CREEP_STEPS:
            # the relaxed QPs keep taking a sliver of their step, or the consistent ones creep
            # (CREEP_STEPS): restore feasibility first
            if restorations >= MAX_RESTORATIONS:
                status = 4  # stalled again after every restoration: locally infeasible
                break
            restorations += 1
            stalled = creep = 0
            point, steps, evals, go_on = _restore(
                values, jacobians, (x, f, c, g, A), meq, lo, hi, maxiter - nit, callback
            )
            x, f, c, g, A = point
            nit, nfev, njev = nit + steps, nfev + evals, njev + steps
            if not go_on:  # the callback ended the run at the restoration's last iterate
                status = STOPPED
                break
            B, mu, relaxed = np.eye(n), np.zeros(m), False
            continue
        v_old = g - A.T @ lam  # the Lagrangian's gradient, with this step's multipliers
        f0, x0_it = f, x.copy()
        gs = float(g @ s)
        viol = _violations(c, meq)
        theta0 = float((viol / units).sum())  # the violation at the iterate, in row units
        h1 = abs(gs) + float(np.abs(lam) @ np.abs(c))
        mu = np.maximum(np.abs(lam), 0.5 * (mu + np.abs(lam)))
        if h1 < acc and theta0 < acc:
            status = 0
            _call(callback, x)
            break
        merit0 = f + float(mu @ viol)
        h3 = gs - float(mu @ viol) * h4
        if h3 >= 0.0:  # not a descent direction of the merit function: B to the identity
            resets += 1
            if resets > MAX_RESETS:
                status = 0 if _relaxed_converged(f, f0, s, c, meq, tol, units) else 8
                break
            B = np.eye(n)
            continue
        trials = 0
        while True:  # inexact line search on the L1 merit function
            trials += 1
            x = x0_it + s
            f, c = values(x)
            nfev += 1
            viol = _violations(c, meq)
            dmerit = f + float(mu @ viol) - merit0
            if dmerit <= h3 / 10.0 or trials > MAX_TRIALS:
                break
            if (
                SECOND_ORDER
                and trials == 1
                and h4 == 1.0  # the QP was consistent
                and theta0 < SOC_NEAR
                and float((viol / units).sum()) > theta0
            ):
                # the full step broke curved rows to second order (the Maratos effect): try
                # it with their correction before shortening it
                corr = _second_order_correction(A, c, lam, meq, x, lo, hi)
                # a correction of the second order is small beside its step: else the rows
                # are not nearly linear here and it is no correction
                if corr is not None and np.linalg.norm(corr) <= SOC_SHARE * np.linalg.norm(s):
                    s2 = s + corr
                    x2 = x0_it + s2  # the iterate itself, to the last bit, if accepted
                    f2, c2 = values(x2)
                    nfev += 1
                    viol2 = _violations(c2, meq)
                    dm2 = f2 + float(mu @ viol2) - merit0
                    if dm2 <= h3 / 10.0:
                        s, x, f, c, viol = s2, x2, f2, c2, viol2
                        break
            alpha = max(h3 / (2.0 * (h3 - dmerit)), ALPHA_MIN)
            h3, s = alpha * h3, alpha * s
        theta1 = float((viol / units).sum())  # the violation at the new iterate, in row units
        creep = creep + 1 if _creeping(h4, trials, theta0, theta1) else 0
        if STEP_MEMORY and h4 == 1.0:
            reach = float(np.abs(s).max())
            if trials > 1:  # the line search shortened the step: remember how far it went
                radius = max(reach, RADIUS_MIN)
            elif reach >= 0.9 * radius:  # a whole step as long as the memory: let it grow
                radius *= 2.0
        if (abs(f - f0) < acc or np.linalg.norm(s) < acc) and theta1 < acc:
            status = 0
            _call(callback, x)
            break
        g, A = jacobians(x)
        njev += 1
        B_new = _bfgs(B, s, g - A.T @ lam - v_old, SKIP_NEGATIVE_CURVATURE and h4 == 1.0)
        B = np.eye(n) if B_new is None else B_new  # a failed update: from the identity
        if not _call(callback, x):
            status = STOPPED
            break
    message = EXIT_MESSAGES.get(status, "stopped by the callback")
    return SqpResult(x, f, min(nit, maxiter), nfev, njev, status, message, status == 0, _packed(B))


def run_scipy_slsqp(
    fun: Callable[[Array], float],
    grad: Callable[[Array], Array],
    eq: tuple[Callable[[Array], Array], Callable[[Array], Array]],
    ineq: tuple[Callable[[Array], Array], Callable[[Array], Array]],
    x0: Array,
    bounds: Sequence[tuple[float | None, float | None]],
    maxiter: int,
    ftol: float,
    callback: Callable[[Array], None] | None = None,
    hessian: Array | None = None,
    row_units: Array | None = None,
) -> SqpResult:
    """The same problem through ``scipy.optimize.minimize(method="SLSQP")`` (Kraft's own
    code, its QPs by NNLS), from the identity (``hessian`` and ``row_units`` are not used; no
    Hessian is returned): the planner's last try before it answers "no plan". The two take
    the same iterates on short runs; on C2's long ones they part ways, and each finds plans
    the other misses."""
    stopped = []

    def cb(xk: Array) -> None:
        if callback is not None:
            try:
                callback(np.asarray(xk))
            except StopIteration:
                stopped.append(np.array(xk, dtype=float))
                raise

    res = minimize(
        fun,
        np.asarray(x0, dtype=float),
        jac=grad,
        method="SLSQP",
        bounds=bounds,
        constraints=[
            {"type": "eq", "fun": eq[0], "jac": eq[1]},
            {"type": "ineq", "fun": ineq[0], "jac": ineq[1]},
        ],
        callback=cb,
        options={"maxiter": maxiter, "ftol": ftol},
    )
    status = STOPPED if stopped else int(res.status)
    return SqpResult(
        np.asarray(res.x, dtype=float), float(res.fun), int(res.nit), int(res.nfev),
        int(getattr(res, "njev", 0)), status, str(res.message), status == 0, None,
    )  # fmt: skip


def _restore(
    values: Callable[[Array], tuple[float, Array]],
    jacobians: Callable[[Array], tuple[Array, Array]],
    point: tuple[Array, float, Array, Array, Array],
    meq: int,
    lo: Array,
    hi: Array,
    budget: int,
    callback: Callable[[Array], None] | None,
) -> tuple[tuple[Array, float, Array, Array, Array], int, int, bool]:
    """Feasibility restoration: Levenberg-Marquardt steps on ½ |r(x)|², r the equality rows
    and the inequality rows' shortfalls min(c, 0), within the bounds, from ``point`` = (x, f,
    c, g, A), until the QP's linearization is consistent again, |r|² shrinks by less than
    1 - RESTORE_GAIN over RESTORE_WINDOW steps (a local minimum of the violation, or a creep
    towards one), or after RESTORE_STEPS (at most ``budget``) steps; the callback runs at each
    step's iterate. Returns (the point reached, steps taken, value evaluations, False if the
    callback ended the run there)."""
    x, f, c, g, A = point
    n = len(x)
    damping, steps, evals = RESTORE_DAMPING, 0, 0
    history: list[float] = []
    while steps < min(RESTORE_STEPS, budget):
        r = _shortfalls(c, meq)
        keep = r != 0.0
        keep[:meq] = True  # the equalities steer the step even where they hold
        r, J = r[keep], A[keep]
        phi = float(r @ r)
        history.append(phi)
        if len(history) > RESTORE_WINDOW and phi > RESTORE_GAIN * history[-1 - RESTORE_WINDOW]:
            break
        H, grad_phi = J.T @ J, J.T @ r
        scale = np.diag(H) + 1e-12
        while True:  # Levenberg-Marquardt: damp until the step lowers |r|²
            d = np.linalg.solve(H + damping * np.diag(scale), -grad_phi)
            x_new = np.clip(x + d, lo, hi)
            f_new, c_new = values(x_new)
            evals += 1
            r_new = _shortfalls(c_new, meq)
            if float(r_new @ r_new) < phi:
                damping = max(damping / 3.0, RESTORE_DAMPING_MIN)
                break
            damping *= 4.0
            if damping > RESTORE_DAMPING_MAX:
                return (x, f, c, g, A), steps, evals, True
        x, f, c = x_new, f_new, c_new
        g, A = jacobians(x)
        steps += 1
        if not _call(callback, x):
            return (x, f, c, g, A), steps, evals, False
        step = _search_direction(np.eye(n), g, A, c, meq, lo - x, hi - x)
        if not isinstance(step, int) and step[2] == 1.0:
            break  # consistent: the SQP can take whole steps again
    return (x, f, c, g, A), steps, evals, True


def _call(callback: Callable[[Array], None] | None, x: Array) -> bool:
    """Run the callback at x; False if it raised StopIteration (end the run there)."""
    if callback is not None:
        try:
            callback(np.copy(x))
        except StopIteration:
            return False
    return True


def _second_order_correction(
    A: Array, c_trial: Array, lam: Array, meq: int, x_trial: Array, lo: Array, hi: Array
) -> Array | None:
    """Fletcher's second-order correction of a full step that the merit function rejected:
    the least-norm step that zeroes, to first order, the values ``c_trial`` (m,) at the trial
    point ``x_trial`` of the rows the QP held (the equalities and the inequalities with
    λ_j > 0), with the Jacobian A (m, n) of the iterate, kept within the bounds; None if no
    row binds."""
    rows = np.concatenate([np.arange(meq), meq + np.flatnonzero(lam[meq:] > 0.0)])
    if not len(rows):
        return None
    d = np.linalg.lstsq(A[rows], -c_trial[rows], rcond=1e-10)[0]
    return np.clip(x_trial + d, lo, hi) - x_trial


def _creeping(h4: float, trials: int, theta0: float, theta1: float) -> bool:
    """Whether an iteration crept (``CREEP_STEPS``): a consistent QP (``h4`` = 1 - ξ = 1)
    whose step took ``trials`` >= CREEP_TRIALS line-search trials, from a violation
    ``theta0`` > CREEP_THETA to ``theta1`` > CREEP_GAIN theta0 (both in row units)."""
    far = theta0 > CREEP_THETA
    return h4 == 1.0 and trials >= CREEP_TRIALS and far and theta1 > CREEP_GAIN * theta0


def _shortfalls(c: Array, meq: int) -> Array:
    """(m,) each row's signed distance from holding: c for the equalities, min(c, 0) else."""
    out = np.minimum(c, 0.0)
    out[:meq] = c[:meq]
    return out


def _violations(c: Array, meq: int) -> Array:
    """(m,) how far each row is from holding: |c| for the equalities, max(-c, 0) else (the
    shortfalls' size)."""
    return np.abs(_shortfalls(c, meq))


def _relaxed_converged(
    f: float, f0: float, s: Array, c: Array, meq: int, tol: float, units: Array
) -> bool:
    small = abs(f - f0) < tol or float(np.linalg.norm(s)) < tol
    return small and float((_violations(c, meq) / units).sum()) < tol


def _start_matrix(hessian: Array | None, n: int) -> Array:
    if hessian is not None and usable_hessian(hessian, n):
        h = floor_curvature(np.asarray(hessian, dtype=float), n)
        if h is not None:
            L, D = unpack_ldl(h, n)
            return (L * D) @ L.T
    return np.eye(n)


def _packed(B: Array) -> Array | None:
    """SLSQP's packed LDLᵀ factor of B; if B is not positive definite in floating point, of B
    with its eigenvalues raised to PACK_FLOOR of its largest (None if even that is not)."""
    c = _cholesky(B)
    if c is not None:
        d = np.diag(c)
        return pack_ldl(c / d, d**2)
    w, V = np.linalg.eigh(0.5 * (B + B.T))
    if not np.all(np.isfinite(w)) or w[-1] <= 0.0:
        return None
    return _packed_floored(w, V, float(w[-1]) * PACK_FLOOR)


def _packed_floored(w: Array, V: Array, floor: float) -> Array | None:
    """The packed factor of V diag(max(w, floor)) Vᵀ (eigenvalues w (n,), eigenvectors V
    (n, n)); None if that is not positive definite in floating point."""
    c = _cholesky((V * np.maximum(w, floor)) @ V.T)
    if c is None:
        return None
    d = np.diag(c)
    return pack_ldl(c / d, d**2)


def _bfgs(B: Array, s: Array, y: Array, skip_negative: bool) -> Array | None:
    """Powell's damped BFGS update of B for the step s and the Lagrangian's gradient change y
    (None: the update is singular); with ``skip_negative``, B itself after a step of no
    positive curvature, sᵀy <= 0 (``SKIP_NEGATIVE_CURVATURE``)."""
    Bs = B @ s
    sy, sBs = float(s @ y), float(s @ Bs)
    if sy <= 0.0 and skip_negative:
        return B
    if sy < 0.2 * sBs:
        theta = 0.8 * sBs / (sBs - sy)
        y = theta * y + (1.0 - theta) * Bs
        sy = 0.2 * sBs
    if sy == 0.0 or sBs == 0.0:
        return None
    B = B + np.outer(y, y) / sy - np.outer(Bs, Bs) / sBs
    return 0.5 * (B + B.T)


def _search_direction(
    B: Array,
    g: Array,
    A: Array,
    c: Array,
    meq: int,
    d_lo: Array,
    d_hi: Array,
    first: NDArray[np.intp] | None = None,
) -> tuple[Array, Array, float] | int:
    """The QP step: (d (n,), the rows' multipliers λ (m,), 1 - ξ), with B d + g = Aᵀ λ
    over the rows and bounds that bind and λ_j >= 0 for the inequalities (SLSQP's signs);
    or the exit status when there is none: 4 if even the relaxed QP is infeasible, 3 if DAQP
    stopped for another reason. ``first``: :func:`_first_rows` of (A, c, meq), if known.
    The relaxed QP starts from the rows the consistent one ended with (they include every
    row whose linearization it found inconsistent), each retry from the last one's."""
    n, m = len(g), len(c)
    sense = np.full(n + m, _INEQ, dtype=np.int32)
    sense[n : n + meq] = _EQ
    upper = np.concatenate([d_hi, -c])
    upper[n + meq :] = INF
    lower = np.concatenate([d_lo, -c])
    if first is None:
        first = _first_rows(A, c, meq)
    d, flag, lam, rows = _working_set_qp(B, np.ascontiguousarray(g), A, upper, lower, sense, first)
    if flag in _OPTIMAL:
        return d, -lam, 1.0
    if flag != _INFEASIBLE:
        return 3
    # inconsistent linearization: relax the equalities and the violated inequalities by ξ
    col = np.where(np.arange(m) < meq, -c, np.maximum(-c, 0.0))
    Aa = np.ascontiguousarray(np.column_stack([A, col]))
    ga = np.append(g, 0.0)
    upper_a = np.concatenate([np.append(d_hi, 1.0), upper[n:]])
    lower_a = np.concatenate([np.append(d_lo, 0.0), lower[n:]])
    sense_a = np.concatenate([np.full(n + 1, _INEQ, dtype=np.int32), sense[n:]])
    Ba = np.zeros((n + 1, n + 1))
    Ba[:n, :n] = B
    curv = XI_CURVATURE
    for _ in range(MAX_INCONSISTENT + 1):
        Ba[n, n] = curv
        da, flag, lam, rows = _working_set_qp(Ba, ga, Aa, upper_a, lower_a, sense_a, rows)
        if flag in _OPTIMAL:
            return da[:n], -lam, 1.0 - float(da[n])
        if flag != _INFEASIBLE:
            return 3
        curv *= 10.0
    return 4


def _first_rows(A: Array, c: Array, meq: int) -> NDArray[np.intp]:
    """The rows a QP subproblem starts its working set with (sorted indices): the equalities,
    the violated inequalities, and the WORKING_ROWS inequalities nearest their linearized
    boundary (c_j / |∇c_j|); all rows when there are not many more."""
    m = len(c)
    if m <= 2 * WORKING_ROWS + meq:
        return np.arange(m)
    Ai = A[meq:]
    dist = c[meq:] / np.maximum(np.sqrt(np.einsum("ij,ij->i", Ai, Ai)), 1e-300)
    near = np.argpartition(dist, WORKING_ROWS)[:WORKING_ROWS]
    keep = np.zeros(m - meq, dtype=bool)
    keep[near] = True
    keep |= c[meq:] < 0.0
    return np.concatenate([np.arange(meq), meq + np.flatnonzero(keep)])


def _working_set_qp(
    H: Array,
    f: Array,
    A: Array,
    upper: Array,
    lower: Array,
    sense: NDArray[np.int32],
    rows: NDArray[np.intp],
) -> tuple[Array, int, Array, NDArray[np.intp]]:
    """DAQP on min ½ dᵀ H d + fᵀ d, lower <= (d, A d) <= upper (the first len(f) entries of
    the bounds are d's own), solved over a working set of A's rows: first ``rows``, then
    every row the step breaks added, until the step keeps them all. The QP is convex, so a
    step that keeps the rows left out is the QP's own solution (their multipliers 0), and a
    working set with no solution means the QP has none. Returns (d, DAQP's exit flag, the
    multipliers of A's rows in DAQP's signs (m,), the working set's rows at the end)."""
    n, m = len(f), A.shape[0]
    lam = np.zeros(m)
    while True:
        full = len(rows) == m
        sub = np.concatenate([np.arange(n), n + rows])
        A_w = A if full else np.ascontiguousarray(A[rows])
        d, _, flag, info = daqp.solve(
            H, f, A_w, upper[sub], lower[sub], sense[sub], iter_limit=QP_ITER_LIMIT
        )
        d = np.asarray(d)
        broken = np.zeros(m, dtype=bool)
        if flag in _OPTIMAL and not full:  # the rows left out: does the step keep them?
            Ad = A @ d
            broken = (Ad > upper[n:]) | (Ad < lower[n:])
            broken[rows] = False
        if not broken.any():
            lam[rows] = np.asarray(info["lam"])[n:]
            return d, int(flag), lam, rows
        rows = np.union1d(rows, np.flatnonzero(broken))


class SqpResult(NamedTuple):
    """One run of :func:`run_sqp`.

    Attributes:
        x: (n,) the last iterate.
        fun: the objective there.
        nit, nfev, njev: iterations, function and gradient evaluations.
        status: the exit status (0: converged; see ``EXIT_MESSAGES``; -1: the callback ended
            the run); message: its text.
        success: status == 0.
        hessian: (n (n + 1) / 2,) the packed LDLᵀ factor of the quasi-Newton Hessian at x:
            pass it to the next run.
    """

    x: Array
    fun: float
    nit: int
    nfev: int
    njev: int
    status: int
    message: str
    success: bool
    hessian: Array | None


def packed_size(n: int) -> int:
    """Length of the packed LDLᵀ factor of an n x n matrix."""
    return n * (n + 1) // 2


def unpack_ldl(h: Array, n: int) -> tuple[Array, Array]:
    """(L (n, n) unit lower triangular, D (n,)) of a packed factor ``h`` (column by column:
    D_jj, then L[j + 1 :, j]; SLSQP's layout, which the sidecars keep)."""
    L, D, k = np.eye(n), np.zeros(n), 0
    for j in range(n):
        D[j] = h[k]
        L[j + 1 :, j] = h[k + 1 : k + n - j]
        k += n - j
    return L, D


def pack_ldl(L: Array, D: Array) -> Array:
    """The packed factor of B = L diag(D) Lᵀ (inverse of :func:`unpack_ldl`)."""
    n = len(D)
    return np.concatenate([np.concatenate([[D[j]], L[j + 1 :, j]]) for j in range(n)])


def floor_curvature(
    h: Array, n: int, floor: float = 1.0, max_condition: float = MAX_CONDITION
) -> Array | None:
    """The packed factor of B with its eigenvalues raised to at least ``floor`` and to at
    least its largest / ``max_condition`` (B from the packed factor h, n variables); None when
    B's curvatures span so many decades that B floored at ``floor`` alone is not positive
    definite in floating point (start from the identity)."""
    L, D = unpack_ldl(h, n)
    w, V = np.linalg.eigh((L * D) @ L.T)
    if _cholesky((V * np.maximum(w, floor)) @ V.T) is None:
        return None
    return _packed_floored(w, V, max(floor, float(w[-1]) / max_condition))


def _cholesky(B: Array) -> Array | None:
    """The Cholesky factor of the symmetric part of B; None if B is not positive definite in
    floating point."""
    try:
        c = np.linalg.cholesky(0.5 * (B + B.T))
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(c)) or np.any(np.diag(c) <= 0.0):
        return None
    return c


def usable_hessian(h: Array | None, n: int) -> bool:
    """Whether ``h`` is a packed factor a run can start from for n variables: the right
    length, finite, and positive definite (every D_jj > 0)."""
    if h is None:
        return False
    h = np.asarray(h, dtype=float)
    if h.ndim != 1 or len(h) != packed_size(n) or not np.all(np.isfinite(h)):
        return False
    return bool(np.all(unpack_ldl(h, n)[1] > 0))
