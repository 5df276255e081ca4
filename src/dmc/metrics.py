"""Table 2 of the paper and the checks a planner wants, computed from a trajectory.

Sm = Σ_i |φ̇_m(t_i)| and Sr = Σ_i |τ_r(t_i)| over the output samples (the paper sums over
i = 0 ... t_f, i.e. 1 s samples for its scenario); Υ = ∫ |v_h| dt (eq. 9, trapezoid rule).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from dmc.capture import capture_errors, target_motion
from dmc.collision import Clearance, collision_model, least_clearance, trajectory_distances
from dmc.model import ChaserModel
from dmc.planner.scenario import Scenario
from dmc.rollout import base_angular_velocity, base_attitude, joint_state
from dmc.rotations import rotation_angle
from dmc.trajectory import Trajectory


class Metrics(NamedTuple):
    """Attributes (SI):
    Sm: [rad/s] Σ |φ̇_m| over samples; Sm_deg: the same in deg/s; Sr: [N m] Σ |τ_r|;
    path_length_m: Υ [m]; final_position_error_m: |r_h(t_f) - r_h^des| [m];
    final_velocity_error_mps: |v_h(t_f) - v_h^des| [m/s] (v_h^des: the grasp point's velocity
    plus v_final); max_abs_tau_Nm: max |τ_r,k| [N m];
    max_base_attitude_deviation_rad: the largest base rotation that L = 0 implies for the
    planned joint rates, integrated on SO(3) [rad]; sample_dt_s: Δt of the sums [s];
    moving_joints: arm joints (1-based) whose rate ever exceeds 1e-9 rad/s;
    capture_rel_speed_mps: |v_h - v_grasp| at t_f [m/s]; capture_rel_angular_speed_radps:
    |ω_h - ω_t| at t_f [rad/s]; capture_axis_error_deg: angle between the gripper's approach
    axis and the fixture's at t_f [deg] (``dmc.capture``).
    """

    Sm: float
    Sm_deg: float
    Sr: float
    path_length_m: float
    final_position_error_m: float
    final_velocity_error_mps: float
    max_abs_tau_Nm: float
    max_base_attitude_deviation_rad: float
    sample_dt_s: float
    moving_joints: tuple[int, ...]
    max_abs_arm_rate_radps: float
    max_abs_wheel_rate_radps: float
    min_clearance_m: float
    min_clearance_pair: tuple[str, str]
    min_clearance_t_s: float
    capture_rel_speed_mps: float
    capture_rel_angular_speed_radps: float
    capture_axis_error_deg: float

    def to_dict(self) -> dict:
        d = self._asdict()
        d["moving_joints"] = list(self.moving_joints)
        d["min_clearance_pair"] = list(self.min_clearance_pair)
        return d


def base_attitude_deviation(model: ChaserModel, traj: Trajectory) -> np.ndarray:
    """(N,) [rad] rotation angle of the base implied by momentum conservation (L = 0)."""
    q, dq = joint_state(traj)
    return rotation_angle(base_attitude(traj.t, base_angular_velocity(model, q, dq)))


def sample_clearance(model: ChaserModel, scenario: Scenario, traj: Trajectory) -> Clearance:
    """The least clearance over the trajectory's samples (every pair of ``dmc.collision``)."""
    cm = collision_model(model, scenario.target_body)
    return least_clearance(cm, traj.t, trajectory_distances(model, scenario, traj.q_arm, traj.t))


def plan_metrics(
    model: ChaserModel, scenario: Scenario, traj: Trajectory, clearance: Clearance | None = None
) -> Metrics:
    """All metrics of a trajectory planned for ``scenario``; ``clearance`` from a denser check
    than the samples, if there was one."""
    c = sample_clearance(model, scenario, traj) if clearance is None else clearance
    speed = np.linalg.norm(traj.ee_vel, axis=1)
    Sm = float(np.linalg.norm(traj.dq_arm, axis=1).sum())
    moving = tuple(int(k) + 1 for k in np.flatnonzero(np.abs(traj.dq_arm).max(axis=0) > 1e-9))
    v_capture = target_motion(scenario).capture_velocity(scenario.v_final)
    cap = capture_errors(model, scenario, traj.q_arm[-1], traj.dq_arm[-1], traj.ee_vel[-1])
    return Metrics(
        Sm=Sm,
        Sm_deg=float(np.degrees(Sm)),
        Sr=float(np.linalg.norm(traj.tau_rw, axis=1).sum()),
        path_length_m=float(np.trapezoid(speed, traj.t)),
        final_position_error_m=float(np.linalg.norm(traj.ee_pos[-1] - np.asarray(scenario.target))),
        final_velocity_error_mps=float(np.linalg.norm(traj.ee_vel[-1] - v_capture)),
        max_abs_tau_Nm=float(np.abs(traj.tau_rw).max()),
        max_base_attitude_deviation_rad=float(base_attitude_deviation(model, traj).max()),
        sample_dt_s=traj.dt,
        moving_joints=moving,
        max_abs_arm_rate_radps=float(np.abs(traj.dq_arm).max()),
        max_abs_wheel_rate_radps=float(np.abs(traj.dq_rw).max()),
        min_clearance_m=c.min_m,
        min_clearance_pair=c.pair,
        min_clearance_t_s=c.t_s,
        capture_rel_speed_mps=cap.rel_speed_mps,
        capture_rel_angular_speed_radps=cap.rel_angular_speed_radps,
        capture_axis_error_deg=cap.axis_error_deg,
    )
