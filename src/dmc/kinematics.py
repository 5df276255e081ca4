"""Link poses, end-effector position and Jacobians: pure functions of (model, state).

State: joint coordinates ``q`` (..., n) [rad], base attitude ``R_inertial_base`` (..., 3, 3) and
base position ``p_inertial_base`` (..., 3) [m]. Leading dimensions batch. Every function here is
analytic in ``q`` (sin, cos, products), so complex ``q`` gives complex-step derivatives.

Jacobians are taken with respect to the joint rates φ̇ with the base held still; the base's own
motion enters through the momentum equations (``dmc.momentum``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dmc.model import ChaserModel
from dmc.rotations import cross, rotation_about_axis

Array = NDArray


class LinkPoses(NamedTuple):
    """World (inertial-frame) poses of every body.

    Attributes:
        R: (..., nb, 3, 3) ``R_inertial_link`` of each body.
        p: (..., nb, 3) [m] origin of each link frame (= its joint's position).
        com: (..., nb, 3) [m] centre of mass of each body.
        joint_axis: (..., n, 3) unit axis of joint coordinate k, inertial frame.
        joint_pos: (..., n, 3) [m] a point on that axis (the joint frame origin).
    """

    R: Array
    p: Array
    com: Array
    joint_axis: Array
    joint_pos: Array


def _base_pose(q: Array, R_ib: Array | None, p_ib: Array | None) -> tuple[Array, Array]:
    batch = q.shape[:-1]
    R = np.broadcast_to(np.eye(3), (*batch, 3, 3)) if R_ib is None else np.asarray(R_ib)
    p = np.zeros((*batch, 3)) if p_ib is None else np.asarray(p_ib)
    return np.broadcast_to(R, (*batch, 3, 3)), np.broadcast_to(p, (*batch, 3))


def link_poses(
    model: ChaserModel,
    q: Array,
    R_inertial_base: Array | None = None,
    p_inertial_base: Array | None = None,
) -> LinkPoses:
    """Forward kinematics of the whole tree.

    Args:
        model: the chaser.
        q: (..., n) [rad] joint coordinates (arm, then wheels).
        R_inertial_base: (..., 3, 3) base attitude; identity when omitted.
        p_inertial_base: (..., 3) [m] base centroid position; origin when omitted.
    Returns:
        :class:`LinkPoses` for every body.
    """
    q = np.asarray(q)
    assert q.shape[-1] == model.n, f"q has shape {q.shape}, expected (..., {model.n})"
    R0, p0 = _base_pose(q, R_inertial_base, p_inertial_base)
    dtype = np.result_type(q.dtype, R0.dtype, p0.dtype, float)
    Rs: list[Array] = [R0.astype(dtype)]
    ps: list[Array] = [p0.astype(dtype)]
    batch = q.shape[:-1]
    jax = np.zeros((*batch, model.n, 3), dtype=dtype)
    jpos = np.zeros((*batch, model.n, 3), dtype=dtype)
    for b in range(1, model.nb):
        Rp, pp = Rs[model.parent[b]], ps[model.parent[b]]
        R_joint = Rp @ model.R_parent_joint[b]
        p = pp + Rp @ model.p_parent_joint[b]
        k = model.q_index[b]
        if k >= 0:
            a_world = R_joint @ model.axis[b]
            jax[..., k, :] = a_world
            jpos[..., k, :] = p
            R = R_joint @ rotation_about_axis(model.axis[b], q[..., k])
        else:
            R = np.broadcast_to(R_joint, (*batch, 3, 3))
        Rs.append(R)
        ps.append(p)
    R_all = np.stack(Rs, axis=-3)
    p_all = np.stack(ps, axis=-2)
    com = p_all + (R_all @ model.com[..., None])[..., 0]
    return LinkPoses(R_all, p_all, com, jax, jpos)


def point_jacobian(model: ChaserModel, poses: LinkPoses, body: int, point: Array) -> Array:
    """Linear-velocity Jacobian of a point fixed to ``body`` (base held still).

    Args:
        poses: from :func:`link_poses`.
        body: body index.
        point: (..., 3) [m] the point, inertial frame.
    Returns:
        (..., 3, n) [m/rad]: ``v = J @ dq``.
    """
    cols = cross(poses.joint_axis, point[..., None, :] - poses.joint_pos)  # (..., n, 3)
    cols = cols * model.moves[body][:, None]
    return np.swapaxes(cols, -1, -2)


def com_jacobians(model: ChaserModel, poses: LinkPoses) -> tuple[Array, Array]:
    """Per-body Jacobians of the centre-of-mass velocity and the angular velocity.

    Returns:
        J_T: (..., nb, 3, n) [m/rad], ``v_com_b = J_T[b] @ dq``.
        J_R: (..., nb, 3, n) [1], ``omega_b = J_R[b] @ dq``.
    """
    rel = poses.com[..., :, None, :] - poses.joint_pos[..., None, :, :]  # (..., nb, n, 3)
    mask = model.moves[..., None]  # (nb, n, 1)
    J_T = cross(poses.joint_axis[..., None, :, :], rel) * mask
    J_R = np.broadcast_to(poses.joint_axis[..., None, :, :], rel.shape) * mask
    return np.swapaxes(J_T, -1, -2), np.swapaxes(J_R, -1, -2)


def end_effector_position(
    model: ChaserModel,
    q: Array,
    R_inertial_base: Array | None = None,
    p_inertial_base: Array | None = None,
) -> Array:
    """r_h: (..., 3) [m] position of link ``end_effector`` in the inertial frame."""
    return link_poses(model, q, R_inertial_base, p_inertial_base).p[..., model.ee_body, :]


def end_effector_jacobian(model: ChaserModel, poses: LinkPoses) -> Array:
    """(..., 3, n) [m/rad] Jacobian of r_h with respect to φ̇, base held still."""
    return point_jacobian(model, poses, model.ee_body, poses.p[..., model.ee_body, :])


def center_of_mass(model: ChaserModel, poses: LinkPoses) -> Array:
    """r_g: (..., 3) [m] centre of mass of the whole chaser."""
    return np.einsum("b,...bi->...i", model.mass, poses.com) / model.total_mass
