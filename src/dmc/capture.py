"""Capturing a tumbling target: its motion, what the gripper must match at t_f, and how well
a trajectory matched it. Pure functions of (scenario, state); SI units.

The target spins at a constant rate ω_t (3,) [rad/s] (inertial frame) about its centre c_t,
which does not move relative to the chaser (the paper's section 4 assumption). Its frame at
t_f is :func:`dmc.target.target_pose` of the grasp point ``scenario.target``; at time t it is
that pose turned by exp([ω_t] (t - t_f)) about c_t:

    R_t(t) = E(t) R_t(t_f),   r_grasp(t) = c_t + E(t) (r_h^des - c_t),   E(t) = exp([ω_t] (t - t_f))

so the grasp point moves at v_grasp(t) = ω_t × (r_grasp(t) - c_t). At t_f the end effector
must reach r_h^des with the velocity v_grasp(t_f) + v_final (``v_final`` is the velocity
relative to the grasp point; with zero spin it is the paper's v_h^des).

Orientation at capture (``match_orientation``): the gripper's approach axis
``EE_APPROACH_AXIS`` (+z of ``end_effector``, the direction its fingers point) is aligned with
the fixture's approach direction ``FIXTURE_APPROACH_AXIS`` (+x of the target frame: from the
chaser's side, through the handle, towards the target's bus), and the end effector's angular
velocity equals ω_t. Under DMC the base does not turn, so the gripper's attitude is a function
of the arm angles alone: ω_h = Σ_j k_j φ̇_j over the arm joints' axes k_j.

Zero spin is exact: the poses are the t_f pose repeated, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dmc import _kernels
from dmc.model import ChaserModel
from dmc.momentum import kernel_constants
from dmc.rotations import rotation_about_axis
from dmc.target import TargetBody, target_pose

Array = NDArray
#: the gripper's approach axis in the ``end_effector`` frame (its fingers point along +z)
EE_APPROACH_AXIS = np.array([0.0, 0.0, 1.0])
#: the fixture's approach direction in the target frame (+x: through the handle, to the bus)
FIXTURE_APPROACH_AXIS = np.array([1.0, 0.0, 0.0])
AXIS_TOL_DEG = 0.5  # a matched orientation is within this of the fixture's axis at t_f
ANG_RATE_TOL = 1e-4  # [rad/s] and turns with the target within this


@dataclass(frozen=True, eq=False)
class TargetMotion:
    """The target's pose over time.

    Attributes:
        R_f, p_f: (3, 3), (3,) [m] the target frame at t_f (origin at the grasp point).
        centre: (3,) [m] c_t, the fixed point it turns about (inertial frame).
        spin: (3,) [rad/s] ω_t, inertial frame.
        t_f: [s] the capture time.
    """

    R_f: Array
    p_f: Array
    centre: Array
    spin: Array
    t_f: float

    @property
    def spinning(self) -> bool:
        return bool(np.any(self.spin != 0.0))

    def turn(self, t: ArrayLike) -> Array:
        """(N, 3, 3) exp([ω_t] (t - t_f)) at times t (N,) [s]."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        rate = float(np.linalg.norm(self.spin))
        if rate == 0.0:
            return np.broadcast_to(np.eye(3), (len(t), 3, 3)).copy()
        return rotation_about_axis(self.spin / rate, rate * (t - self.t_f))

    def poses(self, t: ArrayLike) -> tuple[Array, Array]:
        """(R (N, 3, 3), p (N, 3) [m]): the target frame at times t (N,) [s]."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if not self.spinning:
            return np.tile(self.R_f, (len(t), 1, 1)), np.tile(self.p_f, (len(t), 1))
        E = self.turn(t)
        return E @ self.R_f, self.centre + E @ (self.p_f - self.centre)

    def grasp(self, t: ArrayLike) -> tuple[Array, Array]:
        """(r_grasp (N, 3) [m], v_grasp (N, 3) [m/s]) at times t (N,) [s]."""
        _, p = self.poses(t)
        if not self.spinning:
            return p, np.zeros_like(p)
        return p, np.cross(self.spin, p - self.centre)

    def capture_velocity(self, v_rel: ArrayLike) -> Array:
        """(3,) [m/s] the inertial end-effector velocity to reach at t_f: v_grasp(t_f) + v_rel
        (exactly v_rel when the target does not spin)."""
        v_rel = np.asarray(v_rel, dtype=float)
        if not self.spinning:
            return v_rel
        return np.cross(self.spin, self.p_f - self.centre) + v_rel

    @property
    def desired_axis(self) -> Array:
        """(3,) unit: the fixture's approach direction at t_f, inertial frame."""
        return self.R_f @ FIXTURE_APPROACH_AXIS


def target_centre(body: TargetBody) -> Array:
    """(3,) [m] the centre the target turns about, in the target frame: the middle of the
    bounding box of its parts other than the grasp fixture (the bus centre, by default)."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    parts = [p for p in body.primitives if not body.is_fixture(p)] or list(body.primitives)
    for prim in parts:
        if prim.is_box:
            h = np.asarray(prim.half_extents)
            corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
            pts = prim.p + (corners * h) @ prim.R.T
        else:
            a, b = prim.segment()
            pts = np.vstack([a - prim.radius, a + prim.radius, b - prim.radius, b + prim.radius])
        lo, hi = np.minimum(lo, pts.min(axis=0)), np.maximum(hi, pts.max(axis=0))
    return (lo + hi) / 2


def target_motion(scenario) -> TargetMotion:
    """The :class:`TargetMotion` of a scenario (grasp point, target body, spin, t_f)."""
    R_f, p_f = target_pose(np.asarray(scenario.target, dtype=float))
    centre = p_f + R_f @ target_centre(scenario.target_body)
    spin = np.asarray(getattr(scenario, "target_spin", (0.0, 0.0, 0.0)), dtype=float)
    return TargetMotion(R_f, p_f, centre, spin, float(scenario.t_f))


def perpendicular_basis(d: Array) -> tuple[Array, Array]:
    """Two unit vectors (3,), (3,) that with the unit vector d (3,) form an orthonormal frame."""
    d = np.asarray(d, dtype=float)
    helper = np.eye(3)[int(np.argmin(np.abs(d)))]
    b1 = np.cross(d, helper)
    b1 /= np.linalg.norm(b1)
    return b1, np.cross(d, b1)


def ee_axis_and_rate(model: ChaserModel, q_arm: Array, dq_arm: Array) -> tuple[Array, Array]:
    """The gripper's approach axis a (..., 3) and the end effector's angular velocity ω_h
    (..., 3) [rad/s] at arm angles q_arm (..., 7) [rad] and rates dq_arm (..., 7) [rad/s],
    base attitude fixed at the identity (DMC): ω_h = Σ_j k_j φ̇_j. Analytic in q_arm: complex
    arguments give complex-step derivatives."""
    R_ee, k = ee_rotation_and_axes(model, q_arm)
    a = np.einsum("...ij,j->...i", R_ee, EE_APPROACH_AXIS)
    w = np.einsum("...ji,...j->...i", k, np.asarray(dq_arm))
    return a, w


def ee_rotation_and_axes(model: ChaserModel, q_arm: Array) -> tuple[Array, Array]:
    """(R_inertial_ee (..., 3, 3), arm joint axes k (..., 7, 3)) at arm angles (..., 7) [rad]
    with the base level (DMC), by the compiled forward kinematics (real or complex)."""
    q_arm = np.asarray(q_arm)
    batch = q_arm.shape[:-1]
    dtype = np.complex128 if np.iscomplexobj(q_arm) else np.float64
    Q = np.ascontiguousarray(q_arm.reshape(-1, 7), dtype=dtype)
    consts = kernel_constants(model)
    Rpj, ppj, axis = consts[1], consts[2], consts[3]
    R = np.zeros((len(Q), 7, 3, 3), dtype)
    p = np.zeros((len(Q), 7, 3), dtype)
    for m in range(len(Q)):
        _kernels.arm_frames(Q[m], Rpj, ppj, axis, R[m], p[m])
    R_ee = R[:, 6] @ model.R_parent_joint[model.ee_body]
    k = np.einsum("mjab,jb->mja", R, axis)
    return R_ee.reshape(*batch, 3, 3), k.reshape(*batch, 7, 3)


class CaptureErrors(NamedTuple):
    """How the gripper met the grasp point at t_f.

    Attributes:
        rel_speed_mps: |v_h(t_f) - v_grasp(t_f)| [m/s], the speed relative to the handle.
        rel_angular_speed_radps: |ω_h(t_f) - ω_t| [rad/s].
        axis_error_deg: angle between the gripper's approach axis and the fixture's [deg].
        ee_axis: (3,) the gripper's approach axis at t_f (inertial frame).
    """

    rel_speed_mps: float
    rel_angular_speed_radps: float
    axis_error_deg: float
    ee_axis: Array


def capture_errors(model: ChaserModel, scenario, q_arm: Array, dq_arm: Array, ee_vel: Array):
    """:class:`CaptureErrors` from the final sample's arm angles (7,) [rad], rates (7,)
    [rad/s] and end-effector velocity (3,) [m/s]."""
    motion = target_motion(scenario)
    _, v_g = motion.grasp(np.array([motion.t_f]))
    a, w = ee_axis_and_rate(model, np.asarray(q_arm, float), np.asarray(dq_arm, float))
    return CaptureErrors(
        float(np.linalg.norm(np.asarray(ee_vel) - v_g[0])),
        float(np.linalg.norm(w - motion.spin)),
        math.degrees(angle_between(a, motion.desired_axis)),
        a,
    )


def angle_between(a: Array, b: Array) -> float:
    """[rad] the angle between two vectors (3,), accurate near 0 and π (atan2 form)."""
    return float(np.arctan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b)))
