"""What a plan must keep, checked on its converged motion, and what it broke.

A solution is accepted only if its converged motion (``Problem.fine_motion``: eq. (3)
integrated with at least 10 RK4 steps per optimizer step, sampled at the output times) meets
every constraint, C3's basic solution keeps clear of its singular configurations (where eq. (3)
turns the joints without bound: a coarse integration steps over them), the arm's speed limits
hold between the samples too, and: final position within 1 mm (eq. 5), final velocity within
1e-4 m/s (eq. 6; relative to a spinning target's grasp point), with ``match_orientation`` the
gripper's axis within 0.5 deg of the fixture's and its angular velocity within 1e-4 rad/s of
the target's, joints inside their limits (eq. 7), |τ_r| <= τ_max (eq. 8), joint and wheel
speeds within the URDF's limits, and, on that grid (ten times denser than the optimizer's
samples), the clearance between every pair of bodies (within 0.5 mm). Otherwise
:func:`check_feasible` raises :class:`InfeasiblePlanError` naming every constraint broken, by
how much, with its remedy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import NDArray

from dmc.capture import ANG_RATE_TOL, AXIS_TOL_DEG
from dmc.collision import Clearance, dense_least_clearance
from dmc.errors import InfeasiblePlanError

if TYPE_CHECKING:
    from dmc.metrics import Metrics
    from dmc.planner.problem import Problem
    from dmc.planner.solve import SolverReport
    from dmc.trajectory import Trajectory

POS_TOL = 1e-3  # [m] eq. (5)
VEL_TOL = 1e-4  # [m/s] eq. (6)
TAU_RTOL = 1e-6  # relative slack on eq. (8)
#: a plan that ends short of the grasp point with the wheels at TAU_BINDING of their torque
#: limit at TAU_BINDING_SHARE of its samples or more is answered with the limit's remedy (the
#: paper's C2 at a hundredth of its limit: 52 % of the samples, 579 mm short)
TAU_BINDING, TAU_BINDING_SHARE = 0.99, 0.25
JOINT_TOL = 1e-6  # [rad] eq. (7)
RATE_RTOL = 1e-6  # relative slack on the speed limits
CLEARANCE_TOL = 5e-4  # [m] the dense check may find the clearance short by this much
#: C3's basic-solution determinant (relative to t_0) must stay above this along the motion
SINGULAR_TOL = 1e-3


def how_near(d: float) -> str:
    """How two bodies a signed distance d [m] apart stand, for a message ("pass through each
    other by 0.017 m", "come within 0.045 m of each other")."""
    if d < 0:
        return f"pass through each other by {-d:.3f} m"
    return f"come within {d:.3f} m of each other"


def dense_clearance(problem: Problem, x: NDArray) -> Clearance:
    """The least clearance of x's converged motion (``Problem.fine_motion``: at least DENSE
    samples per optimizer step), every pair evaluated at the output samples."""
    return motion_clearance(problem, *problem.fine_motion(x))


def motion_clearance(problem: Problem, t: NDArray, q: NDArray) -> Clearance:
    """:func:`dense_clearance` of a decoded motion: times t (M,) [s] and arm angles q (M, 7)
    [rad] on the fine grid. It changes nothing of the problem once its target poses at t are
    cached (``Problem.target_poses``), so another thread may run it."""
    R_t, p_t = problem.target_poses(t)
    return dense_least_clearance(
        problem.collision, problem.model, t, q, R_t, p_t, problem.r_g0, problem.substeps
    )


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
        how = how_near(m.min_clearance_m)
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
