"""Momentum of the free-floating chaser: eqs. (1) and (2) of the paper.

Eq. (1), about the base centroid r_b (the paper adds r_b x P to refer L to the inertial origin):

    [P; L_b] = H_b [v_b; ω_b] + H_ac φ̇,      H_b = [[w E, w r̂_bgᵀ], [w r̂_bg, H_ω]]

Eliminating v_b with P = 0 gives eq. (2), the reduced angular momentum

    L = H̃_b ω_b + H̃_bm φ̇_m + H̃_br φ̇_r,   H̃_b = H_ω - w r̂_bg r̂_bgᵀ,
                                            [H̃_bm H̃_br] = H_Lφ - r̂_bg J_P

where (J_P; H_Lφ) are the two block rows of H_ac. All matrices are in the inertial frame.
Every function is analytic in q (complex-step safe).
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dmc import _kernels
from dmc.kinematics import LinkPoses, com_jacobians, end_effector_jacobian, link_poses
from dmc.model import ChaserModel
from dmc.rotations import skew

Array = NDArray


class MomentumMatrices(NamedTuple):
    """The inertia matrices of eqs. (1)-(2) at one (or a batch of) configuration(s).

    Attributes:
        H_b: (..., 6, 6) base inertia H_b [kg, kg m, kg m^2].
        H_ac: (..., 6, n) coupling inertia [H_bm H_br] of eq. (1).
        Ht_b: (..., 3, 3) [kg m^2] H̃_b: the locked inertia about the system centre of mass.
        Ht_bm: (..., 3, 7) [kg m^2] H̃_bm, coupling base-arm of eq. (2).
        Ht_br: (..., 3, 3) [kg m^2] H̃_br, coupling base-wheels of eq. (2).
        J_P: (..., 3, n) [kg m] linear-momentum coupling (upper block of H_ac).
        r_g: (..., 3) [m] centre of mass of the chaser.
    """

    H_b: Array
    H_ac: Array
    Ht_b: Array
    Ht_bm: Array
    Ht_br: Array
    J_P: Array
    r_g: Array


def momentum_matrices(
    model: ChaserModel,
    q: Array,
    R_inertial_base: Array | None = None,
    p_inertial_base: Array | None = None,
    poses: LinkPoses | None = None,
) -> MomentumMatrices:
    """H_b, H_ac (eq. 1) and H̃_b, H̃_bm, H̃_br (eq. 2) at the state (q, base pose).

    Args:
        q: (..., n) [rad] joint coordinates.
        R_inertial_base: (..., 3, 3) base attitude (identity by default).
        p_inertial_base: (..., 3) [m] base centroid (origin by default).
        poses: precomputed :func:`dmc.kinematics.link_poses` of the same state (optional).
    """
    if poses is None:
        poses = link_poses(model, q, R_inertial_base, p_inertial_base)
    m = model.mass
    w = model.total_mass
    r_b = poses.p[..., 0, :]
    J_T, J_R = com_jacobians(model, poses)
    I_world = poses.R @ model.inertia @ np.swapaxes(poses.R, -1, -2)  # (..., nb, 3, 3)
    rel_b = poses.com - r_b[..., None, :]  # c_i - r_b
    r_g = np.einsum("b,...bi->...i", m, poses.com) / w
    r_bg = r_g - r_b
    S = skew(rel_b)  # (..., nb, 3, 3)
    mS = m[:, None, None] * S  # m_i Ŝ_i
    # (sums over the bodies of batched matrix products: several times faster than einsum's)
    H_w = (I_world + np.swapaxes(mS, -1, -2) @ S).sum(axis=-3)  # Σ I_i + m_i Ŝᵀ Ŝ
    J_P = np.einsum("b,...bin->...in", m, J_T)
    H_Lphi = (I_world @ J_R + mS @ J_T).sum(axis=-3)
    Rbg = skew(r_bg)
    eye = np.broadcast_to(np.eye(3), Rbg.shape)
    H_b = np.concatenate(
        [
            np.concatenate([w * eye, w * np.swapaxes(Rbg, -1, -2)], axis=-1),
            np.concatenate([w * Rbg, H_w], axis=-1),
        ],
        axis=-2,
    )
    H_ac = np.concatenate([J_P, H_Lphi], axis=-2)
    Ht_b = H_w - w * Rbg @ np.swapaxes(Rbg, -1, -2)
    Ht = H_Lphi - Rbg @ J_P
    return MomentumMatrices(
        H_b, H_ac, Ht_b, Ht[..., :, model.arm], Ht[..., :, model.wheels], J_P, r_g
    )


def base_velocity(mm: MomentumMatrices, omega_b: Array, dq: Array, model: ChaserModel) -> Array:
    """v_b [m/s] (..., 3) that keeps P = 0 (first block row of eq. 1 solved for v_b).

    Args:
        mm: momentum matrices at the state.
        omega_b: (..., 3) [rad/s] base angular velocity.
        dq: (..., n) [rad/s] joint rates φ̇.
    """
    w = model.total_mass
    upper = mm.H_b[..., 0:3, 3:6]  # w r̂_bgᵀ
    return (
        -(np.einsum("...ij,...j->...i", upper, omega_b) + np.einsum("...ij,...j->...i", mm.J_P, dq))
        / w
    )


def system_momentum(
    mm: MomentumMatrices, p_inertial_base: Array, v_b: Array, omega_b: Array, dq: Array
) -> tuple[Array, Array]:
    """Eq. (1): linear P [kg m/s] and angular L [kg m^2/s] momentum about the inertial origin.

    Args:
        mm: momentum matrices at the state.
        p_inertial_base: (..., 3) [m] r_b.
        v_b, omega_b: (..., 3) base velocities [m/s], [rad/s].
        dq: (..., n) [rad/s] joint rates.
    Returns:
        (P, L), each (..., 3).
    """
    x = np.concatenate([v_b, omega_b], axis=-1)
    h = np.einsum("...ij,...j->...i", mm.H_b, x) + np.einsum("...ij,...j->...i", mm.H_ac, dq)
    P, L_b = h[..., :3], h[..., 3:]
    return P, L_b + np.cross(p_inertial_base, P)


def dmc_end_effector_jacobian(model: ChaserModel, poses: LinkPoses, mm: MomentumMatrices) -> Array:
    """(..., 3, 7) [m/rad] J*: end-effector velocity per arm rate when ω_b = 0 and P = 0.

    v_h = J_h φ̇ + v_b with v_b = -J_P φ̇ / w (the base recoils so the centre of mass stays).
    """
    J = end_effector_jacobian(model, poses) - mm.J_P / model.total_mass
    return J[..., :, model.arm]


class DmcKinematics(NamedTuple):
    """What the planner needs at arm configurations when ω_b = 0 and R_inertial_base = E.

    Positions are relative to the base centroid (base placed at the origin); under DMC the
    base translates so that the centre of mass stays put: r_b = r_g(t_0) - r_g_rel(φ_m).

    Attributes:
        Ht_bm: (..., 3, 7) [kg m^2] H̃_bm.
        Ht_br: (..., 3, 3) [kg m^2] H̃_br.
        J_star: (..., 3, 7) [m/rad] end-effector velocity per arm rate (base recoil included).
        p_ee_rel: (..., 3) [m] end effector relative to the base centroid.
        r_g_rel: (..., 3) [m] centre of mass relative to the base centroid.
    """

    Ht_bm: Array
    Ht_br: Array
    J_star: Array
    p_ee_rel: Array
    r_g_rel: Array

    def ee_position(self, r_g0: Array) -> Array:
        """r_h (..., 3) [m] in the inertial frame when the centre of mass stays at ``r_g0``
        (3,): the base sits at r_g0 - r_g_rel."""
        return self.p_ee_rel - self.r_g_rel + r_g0


def dmc_kinematics(model: ChaserModel, q_arm: Array) -> DmcKinematics:
    """:class:`DmcKinematics` at arm angles ``q_arm`` (..., 7) [rad].

    The planner's fast path: composite-rigid-body sums over the serial arm instead of the
    link-by-link sums of :func:`momentum_matrices` (the tests check they agree). Column j of
    H̃_bm is the angular momentum about the system centre of mass r_g of the subtree S_j that
    joint j moves, spinning at unit rate about its axis k_j through p_j:

        H̃_bm[:, j] = I_Sj k_j + M_j (c_Sj - r_g) x (k_j x (c_Sj - p_j))

    with M_j, c_Sj, I_Sj the subtree's mass, centre of mass and inertia about c_Sj. Wheel
    angles do not enter: each wheel is axisymmetric with its centre of mass on its axis (the
    model checks this), so its inertia does not change as it spins.
    """
    q_arm = np.asarray(q_arm)
    batch = q_arm.shape[:-1]
    dtype = np.complex128 if np.iscomplexobj(q_arm) else np.float64
    Q = np.ascontiguousarray(q_arm.reshape(-1, 7), dtype=dtype)
    consts = kernel_constants(model)
    Ht_bm, J_star, p_ee, r_g = _kernels.arm_state_batch(Q, *consts[1:])
    Ht_br = np.broadcast_to(consts[0], (*batch, 3, 3))
    return DmcKinematics(
        Ht_bm.reshape(*batch, 3, 7),
        Ht_br,
        J_star.reshape(*batch, 3, 7),
        p_ee.reshape(*batch, 3),
        r_g.reshape(*batch, 3),
    )


@lru_cache(maxsize=8)
def kernel_constants(model: ChaserModel) -> tuple:
    """The model's arm data in the flat form the compiled kernels take:
    (H̃_br, R_pj, p_pj, axis, mass, com, inertia, p_ee offset, Σ m c of base + wheels, w)."""
    arm = list(model.arm_bodies)
    ee = model.ee_body
    rest = [b for b in range(model.nb) if b not in arm and b != ee]  # base + wheels
    c_rest = model.p_parent_joint[rest] * (np.asarray(rest) > 0)[:, None]
    c_rest = c_rest + np.einsum("bij,bj->bi", model.R_parent_joint[rest], model.com[rest])
    first_rest = np.einsum("b,bi->i", model.mass[rest], c_rest)
    wb = list(model.wheel_bodies)
    a_w = np.einsum("bij,bj->bi", model.R_parent_joint[wb], model.axis[wb])
    Ht_br = np.ascontiguousarray((model.wheel_spin_inertia[:, None] * a_w).T)
    f = np.ascontiguousarray
    return (
        Ht_br,
        f(model.R_parent_joint[arm]),
        f(model.p_parent_joint[arm]),
        f(model.axis[arm]),
        f(model.mass[arm]),
        f(model.com[arm]),
        f(model.inertia[arm]),
        f(model.p_parent_joint[ee]),
        first_rest,
        model.total_mass,
    )
