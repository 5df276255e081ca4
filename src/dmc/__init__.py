"""dmc: reactionless approach trajectories for a space manipulator (Distributed Momentum Control).

Public API (everything the CLI and the dashboard use)::

    from dmc import ChaserModel, Scenario, PAPER_SCENARIO, plan
    model = ChaserModel.from_urdf()
    result = plan(model, PAPER_SCENARIO.with_(case="C1"))
    result.metrics.Sm, result.trajectory.ee_pos[-1]
"""

__version__ = "0.1.0"

from dmc.errors import (
    CancelledError,
    DmcError,
    InfeasiblePlanError,
    InputError,
    ModelError,
    PlanningError,
    TrajectoryFileError,
)
from dmc.model import ChaserModel
from dmc.planner import (
    CASES,
    LIMITS,
    PAPER_SCENARIO,
    PlanResult,
    Progress,
    Scenario,
    WarmStart,
    build_problem,
    plan,
    solve,
)
from dmc.trajectory import Trajectory, read_trajectory

__all__ = [
    "CASES",
    "LIMITS",
    "PAPER_SCENARIO",
    "CancelledError",
    "ChaserModel",
    "DmcError",
    "InfeasiblePlanError",
    "InputError",
    "ModelError",
    "PlanResult",
    "PlanningError",
    "Progress",
    "Scenario",
    "Trajectory",
    "TrajectoryFileError",
    "WarmStart",
    "__version__",
    "build_problem",
    "plan",
    "read_trajectory",
    "solve",
]
