"""Section 4.1, steps 1-6: a rate profile in, a full state trajectory out.

Step 1 computes the inertia matrices at the current state; step 2 maps the given rates to the
others through DMC (eq. 4 for arm rates, eq. 3 for wheel rates), so ω_b = 0; step 3 finds the
base translation from eq. (1) with P = 0; step 4 integrates (classical RK4 on the sample grid);
step 5 evaluates end-effector position, velocity and the wheel torques of eq. (10).

With ω_b = 0 and P = 0 the chaser's centre of mass never moves, so step 3's integral of v_b has
the closed form r_b = r_g(t_0) - r_g_rel(φ_m) (tested against the integrated v_b).

:func:`free_floating_attitude` is the general case (ω_b free, L = 0): it integrates the base
attitude that momentum conservation produces for given joint rates, on SO(3). Fed the wheels-idle
version of a plan it gives the "no DMC" contrast; fed the plan itself, the attitude residual.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dmc.dmc_maps import arm_rates_from_wheels, wheel_rates_from_arm, wheel_torques
from dmc.kinematics import center_of_mass, end_effector_jacobian, link_poses
from dmc.model import ChaserModel
from dmc.momentum import base_velocity, dmc_kinematics, momentum_matrices
from dmc.rotations import exp_so3, wxyz_from_matrix
from dmc.trajectory import Trajectory

Array = NDArray
RateFn = Callable[[float], Array]


def rk4(rhs: Callable[[int, float, Array], Array], t: Array, y0: Array) -> Array:
    """Classical Runge-Kutta on the grid t (N,). ``rhs(stage_index, time, y)``; batched y.

    The stage index (0..3 for t_k, t_k+h/2, t_k+h/2, t_k+h) lets callers precompute inputs.
    Returns y at every node, (N, *y0.shape).
    """
    ys = [y0]
    y = y0
    for k in range(len(t) - 1):
        h = t[k + 1] - t[k]
        k1 = rhs(4 * k, t[k], y)
        k2 = rhs(4 * k + 1, t[k] + h / 2, y + h / 2 * k1)
        k3 = rhs(4 * k + 2, t[k] + h / 2, y + h / 2 * k2)
        k4 = rhs(4 * k + 3, t[k + 1], y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        ys.append(y)
    return np.stack(ys)


def dmc_trajectory(
    model: ChaserModel, t: Array, q_arm: Array, dq_arm: Array, q_rw: Array, dq_rw: Array
) -> Trajectory:
    """Steps 3 and 5: base translation, end effector and eq. (10) torques of a DMC motion.

    Args:
        t: (N,) [s] uniform sample times; q_arm, dq_arm: (N, 7); q_rw, dq_rw: (N, 3).
    """
    K = dmc_kinematics(model, q_arm)
    r_g0 = K.r_g_rel[0]  # base at the origin at t = 0 (contract)
    base_pos = r_g0 - K.r_g_rel
    ee_pos = K.ee_position(r_g0)
    ee_vel = np.einsum("nij,nj->ni", K.J_star, dq_arm)
    tau = wheel_torques(model.wheel_spin_inertia, dq_rw, float(t[1] - t[0]))
    wxyz = np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 1))
    return Trajectory(t, base_pos, wxyz, q_arm, dq_arm, q_rw, dq_rw, tau, ee_pos, ee_vel)


def rollout_arm_rates(
    model: ChaserModel, t: Array, q0_arm: Array, q0_rw: Array, dq_arm_fn: RateFn
) -> Trajectory:
    """Case C1 rollout: arm rates φ̇_m(t) given, wheel rates from eq. (4)."""

    def rhs(_: int, tk: float, y: Array) -> Array:
        dq = dq_arm_fn(tk)
        K = dmc_kinematics(model, y[:7])
        return np.concatenate([dq, wheel_rates_from_arm(K.Ht_bm, K.Ht_br, dq)])

    ys = rk4(rhs, t, np.concatenate([q0_arm, q0_rw]))
    dq_arm = np.stack([dq_arm_fn(tk) for tk in t])
    K = dmc_kinematics(model, ys[:, :7])
    dq_rw = wheel_rates_from_arm(K.Ht_bm, K.Ht_br, dq_arm)
    return dmc_trajectory(model, t, ys[:, :7], dq_arm, ys[:, 7:], dq_rw)


def rollout_wheel_rates(
    model: ChaserModel,
    t: Array,
    q0_arm: Array,
    q0_rw: Array,
    dq_rw_fn: RateFn,
    inverse: str = "pinv",
    zeta_fn: RateFn | None = None,
    pivots: tuple[int, ...] | None = None,
) -> Trajectory:
    """Cases C2-C4 rollout: wheel rates φ̇_r(t) given, arm rates from eq. (3)."""

    def arm_rates(y: Array, tk: float) -> Array:
        K = dmc_kinematics(model, y[..., :7])
        z = None if zeta_fn is None else zeta_fn(tk)
        return arm_rates_from_wheels(K.Ht_bm, K.Ht_br, dq_rw_fn(tk), inverse, z, pivots)

    def rhs(_: int, tk: float, y: Array) -> Array:
        return np.concatenate([arm_rates(y, tk), dq_rw_fn(tk)])

    ys = rk4(rhs, t, np.concatenate([q0_arm, q0_rw]))
    dq_arm = np.stack([arm_rates(y, tk) for y, tk in zip(ys, t, strict=True)])
    dq_rw = np.stack([dq_rw_fn(tk) for tk in t])
    return dmc_trajectory(model, t, ys[:, :7], dq_arm, ys[:, 7:], dq_rw)


def base_angular_velocity(model: ChaserModel, q: Array, dq: Array) -> Array:
    """ω_b in the base frame (..., 3) [rad/s] from eq. (2) with L = 0, at joint state (q, dq).

    ω_b = -H̃_b⁻¹ (H̃_bm φ̇_m + H̃_br φ̇_r); evaluated with the base frame as reference, so the
    result is the body-frame angular velocity for any base attitude.
    """
    mm = momentum_matrices(model, q)
    h = np.einsum("...ij,...j->...i", mm.Ht_bm, dq[..., model.arm]) + np.einsum(
        "...ij,...j->...i", mm.Ht_br, dq[..., model.wheels]
    )
    return -np.linalg.solve(mm.Ht_b, h[..., None])[..., 0]


class FreeFloatingBase(NamedTuple):
    """Base motion that momentum conservation produces (:func:`free_floating_attitude`).

    Attributes:
        R: (N, 3, 3) R_inertial_base; p: (N, 3) [m] base centroid;
        omega: (N, 3) [rad/s] base angular velocity in the base frame.
    """

    R: Array
    p: Array
    omega: Array


def base_attitude(t: Array, omega: Array) -> Array:
    """R_inertial_base (N, 3, 3) from the identity at t[0] for base angular velocities omega
    (N, 3) [rad/s] (base frame) at times t (N,) [s]: R_{k+1} = R_k Exp(Δt (ω_k + ω_{k+1}) / 2)."""
    step = exp_so3(np.diff(t)[:, None] * 0.5 * (omega[:-1] + omega[1:]))  # (N - 1, 3, 3)
    R = np.empty((len(t), 3, 3))
    R[0] = np.eye(3)
    for k in range(len(t) - 1):
        R[k + 1] = R[k] @ step[k]
    return R


def free_floating_attitude(model: ChaserModel, t: Array, q: Array, dq: Array) -> FreeFloatingBase:
    """Base attitude and position that L = 0, P = 0 produce for sampled joint motion.

    Integrates Ṙ = R ω̂_b on SO(3) (R_{k+1} = R_k Exp(Δt (ω_k + ω_{k+1}) / 2)).

    Args:
        t: (N,) [s]; q, dq: (N, n) joint angles and rates (arm and wheels).
    """
    omega = base_angular_velocity(model, q, dq)
    R = base_attitude(t, omega)
    c_rel = center_of_mass(model, link_poses(model, q))  # in base frame, base at origin
    p = c_rel[0] - np.einsum("nij,nj->ni", R, c_rel)
    return FreeFloatingBase(R, p, omega)


def joint_state(traj: Trajectory) -> tuple[Array, Array]:
    """(q, dq), each (N, 10): arm then wheels."""
    return np.hstack([traj.q_arm, traj.q_rw]), np.hstack([traj.dq_arm, traj.dq_rw])


def without_wheels(model: ChaserModel, traj: Trajectory) -> Trajectory:
    """The same arm joint path flown with the wheels idle: the base turns (no DMC).

    Base attitude from :func:`free_floating_attitude`; end effector by forward kinematics.
    """
    q, dq = joint_state(traj)
    q[:, model.wheels] = traj.q_rw[0]
    dq[:, model.wheels] = 0.0
    R, p, omega = free_floating_attitude(model, traj.t, q, dq)
    poses = link_poses(model, q, R, p)
    ee = poses.p[:, model.ee_body]
    mm = momentum_matrices(model, q, R, p, poses=poses)
    omega_w = np.einsum("nij,nj->ni", R, omega)
    v_b = base_velocity(mm, omega_w, dq, model)
    v_ee = (
        v_b
        + np.cross(omega_w, ee - p)
        + np.einsum("nij,nj->ni", end_effector_jacobian(model, poses), dq)
    )
    zeros = np.zeros_like(traj.dq_rw)
    return Trajectory(
        traj.t,
        p,
        wxyz_from_matrix(R),
        traj.q_arm,
        traj.dq_arm,
        q[:, model.wheels],
        zeros,
        zeros,
        ee,
        v_ee,
    )
