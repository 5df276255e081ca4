"""The one exception family of dmc.

Every error the library raises on purpose derives from :class:`DmcError`, so a caller (the CLI,
the dashboard) can catch the family and show the message. Messages name the field, the value
and what is allowed.
"""

from __future__ import annotations

from typing import Any


class DmcError(Exception):
    """Base class of every dmc error."""


class ModelError(DmcError):
    """The robot description (URDF) is missing, malformed, or breaks the interface contract."""


class InputError(DmcError, ValueError):
    """A user input is out of its allowed range, of the wrong shape, or not finite.

    Attributes:
        field: name of the offending input (as the user typed it, e.g. ``"--tau-max"``).
    """

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


class TrajectoryFileError(DmcError):
    """A trajectory CSV or its JSON sidecar does not follow the contract."""


class PlanningError(DmcError):
    """The optimizer could not produce a plan. Carries the solver's report."""

    def __init__(self, message: str, report: Any = None) -> None:
        super().__init__(message)
        self.report = report


class InfeasiblePlanError(PlanningError):
    """No plan satisfies the constraints.

    Attributes:
        constraint: which constraint failed: ``"reach"`` (target out of reach, eq. 5),
            ``"final_velocity"`` (eq. 6), ``"joint_limits"`` (eq. 7), ``"wheel_torque"`` (eq. 8),
            ``"joint_velocity"``, ``"wheel_speed"``, ``"collision"`` (depth or shortfall, m),
            ``"orientation"`` (gripper axis at capture, deg) or ``"convergence"``.
        violation: by how much, in the constraint's SI unit (m, m/s, rad, N m).
        report: the solver report of the best attempt (or ``None`` if decided before solving).
        x: the solver's last iterate (its scaled control points), or ``None``: a start for a
            next attempt at a nearby request (the dashboard's live re-planning uses it).
        hessian: the optimizer's packed Hessian factor at x (``dmc.planner.sqp``), or
            ``None``.
        suggested_target: for ``"reach"``, a grasp point (3,) [m] the arm does reach, near
            the closest point it gets to (``dmc.planner.guess.check_reachable``), or ``None``.
        broken: every constraint the best attempt breaks, in the order the planner checks
            them (torque, joint limits, singularity, joint and wheel speeds, collision, reach,
            final velocity, orientation); ``constraint`` and ``violation`` are the first's,
            and the message lists them all, each with its own remedy.
    """

    def __init__(
        self,
        constraint: str,
        violation: float,
        message: str,
        report: Any = None,
        x: Any = None,
        broken: tuple[str, ...] | None = None,
    ):
        super().__init__(message, report)
        self.constraint = constraint
        self.violation = float(violation)
        self.x = x
        self.hessian: Any = None
        self.suggested_target: tuple[float, float, float] | None = None
        self.broken: tuple[str, ...] = broken or (constraint,)


class CancelledError(DmcError):
    """A solve was cancelled by its caller (the progress callback returned ``False``)."""
