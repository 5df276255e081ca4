"""Requests refused before any solving: a grasp point in or too near the chaser's body, and a
start that already breaks the clearance."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from dmc.collision import collision_model, depth_in_base
from dmc.errors import InfeasiblePlanError
from dmc.model import ChaserModel
from dmc.planner.scenario import Scenario

if TYPE_CHECKING:
    from dmc.planner.problem import Problem


def check_grasp_point(model: ChaserModel, s: Scenario) -> None:
    """Refuse a grasp point inside the chaser's body, or so close to it that the gripper
    around the grasp point cannot keep the clearance (before any solving)."""
    cm = collision_model(model, s.target_body)
    d = depth_in_base(model, np.asarray(s.target))
    where = np.round(np.asarray(s.target, dtype=float), 4).tolist()
    if d < 0:
        raise InfeasiblePlanError(
            "collision",
            -d,
            f"the grasp point {where} m is inside the chaser's body by {-d:.3f} m",
        )
    need = s.clearance + cm.ee_inner_radius
    if d < need:
        raise InfeasiblePlanError(
            "collision",
            need - d,
            f"the grasp point {where} m is {d:.3f} m from the chaser's body: the gripper around "
            f"it ({cm.ee_inner_radius:.3f} m) and the clearance ({s.clearance:g} m) need "
            f"{need:.3f} m",
        )


def check_start_clearance(prob: Problem) -> None:
    """The start (t = 0) cannot move: refuse a start that already breaks the clearance."""
    s = prob.scenario
    D = prob.distances(np.asarray(s.q0_arm, dtype=float), 0.0)[0]
    k = int(np.argmin(D))
    if D[k] < s.clearance:
        a, b = prob.collision.pair_bodies[k]
        raise InfeasiblePlanError(
            "collision",
            s.clearance - float(D[k]),
            f"at t = 0 s {a} and {b} are already {D[k]:.3f} m apart, inside the clearance "
            f"{s.clearance:g} m: change the initial arm angles, the grasp point or the clearance",
        )
