"""Solve a built :class:`~dmc.planner.problem.Problem` with SLSQP and check the result.

A solution is accepted only if its rollout on the output samples meets every constraint:
final position within 1 mm (eq. 5), final velocity within 1e-4 m/s (eq. 6), joints inside their
limits (eq. 7) and |τ_r| <= τ_max (eq. 8). Otherwise :class:`InfeasiblePlanError` says which
constraint failed and by how much, and carries the solver report.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

from dmc.errors import CancelledError, InfeasiblePlanError
from dmc.metrics import Metrics, plan_metrics
from dmc.planner.problem import Problem
from dmc.planner.scenario import Scenario
from dmc.trajectory import Trajectory

POS_TOL = 1e-3  # [m] eq. (5)
VEL_TOL = 1e-4  # [m/s] eq. (6)
TAU_RTOL = 1e-6  # relative slack on eq. (8)
JOINT_TOL = 1e-6  # [rad] eq. (7)
#: SLSQP stops when an iteration shortens the path by less than this [m]. Path length is
#: invariant to re-timing, so the optimum is a flat valley; a tighter tolerance only trades
#: torque margin for sub-millimetre gains that are artefacts of the quadrature of eq. (9).
FTOL = 1e-6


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
        iterations, n_evaluations, n_gradients: counts.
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
        it: a warm-started plan is repeated exactly only from the same x0 (the sidecar keeps it).
    """

    scenario: Scenario
    trajectory: Trajectory
    metrics: Metrics
    report: SolverReport
    x: NDArray[np.floating]
    pivots: tuple[int, int, int] | None
    x0: NDArray[np.floating]


def _violation(eq: NDArray, ineq: NDArray) -> float:
    return float(max(np.max(np.abs(eq)), -min(0.0, float(np.min(ineq)))))


def solve(
    problem: Problem,
    progress: Callable[[Progress], bool | None] | None = None,
    maxiter: int = 200,
    warm_started: bool = False,
    t_start: float | None = None,
) -> PlanResult:
    """Run SLSQP with exact gradients from ``problem.x0``; verify; return the plan.

    Args:
        progress: called after every iteration; returning ``False`` cancels the solve
            (raises :class:`CancelledError`).
        maxiter: iteration limit.
        warm_started: recorded in the report.
        t_start: ``time.perf_counter()`` when the request started (defaults to now).
    Raises:
        InfeasiblePlanError: no plan meets the constraints (see module docstring).
        CancelledError: the progress callback asked to stop.
    """
    t0 = time.perf_counter() if t_start is None else t_start
    it = [0]

    def cb(xk: NDArray) -> None:
        it[0] += 1
        if progress is not None:
            ev = problem.evaluate(xk)
            go = progress(
                Progress(it[0], ev.objective, _violation(ev.eq, ev.ineq), time.perf_counter() - t0)
            )
            if go is False:
                raise CancelledError("solve cancelled")

    def fun(x: NDArray) -> float:
        return problem.evaluate(x).objective

    def grad(x: NDArray) -> NDArray:
        d = problem.evaluate(x, True).d_objective
        assert d is not None
        return d

    cons = [
        {
            "type": "eq",
            "fun": lambda x: problem.evaluate(x).eq,
            "jac": lambda x: problem.evaluate(x, True).d_eq,
        },
        {
            "type": "ineq",
            "fun": lambda x: problem.evaluate(x).ineq,
            "jac": lambda x: problem.evaluate(x, True).d_ineq,
        },
    ]
    res = minimize(
        fun,
        problem.x0,
        jac=grad,
        method="SLSQP",
        constraints=cons,
        callback=cb,
        options={"maxiter": maxiter, "ftol": FTOL},
    )
    x = np.asarray(res.x)
    ev = problem.evaluate(x)
    traj = problem.trajectory(x)
    elapsed = time.perf_counter() - t0
    report = SolverReport(
        bool(res.success),
        int(res.status),
        str(res.message),
        int(res.nit),
        int(res.nfev),
        int(getattr(res, "njev", 0)),
        elapsed,
        ev.objective,
        _violation(ev.eq, ev.ineq),
        warm_started,
    )
    metrics = plan_metrics(problem.model, problem.scenario, traj)
    check_feasible(problem, traj, metrics, report)
    return PlanResult(problem.scenario, traj, metrics, report, x, problem.pivots, problem.x0)


def check_feasible(problem: Problem, traj: Trajectory, m: Metrics, report: SolverReport) -> None:
    """Raise :class:`InfeasiblePlanError` naming the first constraint the trajectory breaks."""
    s, model = problem.scenario, problem.model
    lo, hi = model.q_lower[model.arm], model.q_upper[model.arm]
    over = np.maximum(traj.q_arm - hi, lo - traj.q_arm)  # > 0 outside
    k = int(np.argmax(over.max(axis=0)))
    joint_excess = float(over[:, k].max())
    tau_excess = m.max_abs_tau_Nm - s.tau_max
    hint = "" if report.success else f" (solver: {report.message.strip()})"
    if tau_excess > TAU_RTOL * s.tau_max:
        raise InfeasiblePlanError(
            "wheel_torque",
            tau_excess,
            f"wheel torque limit {s.tau_max:g} N m is too low for t_f = {s.t_f:g} s: the closest "
            f"plan found needs {m.max_abs_tau_Nm:.4g} N m (over by {tau_excess:.3g} N m); raise "
            f"the limit or the final time{hint}",
            report,
        )
    if joint_excess > JOINT_TOL:
        raise InfeasiblePlanError(
            "joint_limits",
            joint_excess,
            f"arm_joint{k + 1} leaves its limits [{np.degrees(lo[k]):.1f}, {np.degrees(hi[k]):.1f}]"
            f" deg by {np.degrees(joint_excess):.3g} deg{hint}",
            report,
        )
    if m.final_position_error_m > POS_TOL:
        raise InfeasiblePlanError(
            "reach",
            m.final_position_error_m,
            f"the end effector ends {m.final_position_error_m * 1e3:.3g} mm from the target "
            f"(tolerance {POS_TOL * 1e3:g} mm){hint}",
            report,
        )
    if m.final_velocity_error_mps > VEL_TOL:
        raise InfeasiblePlanError(
            "final_velocity",
            m.final_velocity_error_mps,
            f"the final end-effector velocity misses the requested one by "
            f"{m.final_velocity_error_mps:.3g} m/s (tolerance {VEL_TOL:g} m/s){hint}",
            report,
        )


def plan(model, scenario: Scenario, warm_start: NDArray | None = None, **kw) -> PlanResult:
    """Build and solve in one call (``build_problem`` then :func:`solve`)."""
    from dmc.planner.problem import build_problem

    t0 = time.perf_counter()
    prob = build_problem(model, scenario, warm_start)
    return solve(
        prob, warm_started=warm_start is not None and prob.x0 is not None, t_start=t0, **kw
    )
