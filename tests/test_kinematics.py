"""Analytic Jacobians against finite differences; momentum matrices against momentum summed link
by link from finite-differenced link poses; the compiled fast path against the reference."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import ROBOTS, random_arm
from dmc.kinematics import (
    center_of_mass,
    com_jacobians,
    end_effector_jacobian,
    end_effector_position,
    link_poses,
)
from dmc.momentum import (
    base_velocity,
    dmc_end_effector_jacobian,
    dmc_kinematics,
    momentum_matrices,
    system_momentum,
)
from dmc.planner.guess import dmc_position
from dmc.rotations import exp_so3, log_so3

EPS = 1e-6


@pytest.fixture(params=ROBOTS)
def model(request, variant_models):
    """Every physics check here runs on the package's chaser and the three generated ones."""
    return variant_models[request.param]


def _state(rng, model):
    q = np.concatenate([random_arm(rng, model), rng.uniform(-3, 3, 3)])
    return q, exp_so3(rng.normal(size=3)), rng.normal(size=3)


def test_end_effector_jacobian_vs_finite_differences(model, rng):
    for _ in range(5):
        q, R, p = _state(rng, model)
        J = end_effector_jacobian(model, link_poses(model, q, R, p))
        fd = np.empty_like(J)
        for j in range(model.n):
            e = np.zeros(model.n)
            e[j] = EPS
            fd[:, j] = (
                end_effector_position(model, q + e, R, p)
                - end_effector_position(model, q - e, R, p)
            ) / (2 * EPS)
        np.testing.assert_allclose(J, fd, atol=1e-8)


def test_com_and_angular_jacobians_vs_finite_differences(model, rng):
    q, R, p = _state(rng, model)
    poses = link_poses(model, q, R, p)
    J_T, J_R = com_jacobians(model, poses)
    for j in range(model.n):
        e = np.zeros(model.n)
        e[j] = EPS
        hi, lo = link_poses(model, q + e, R, p), link_poses(model, q - e, R, p)
        np.testing.assert_allclose(J_T[:, :, j], (hi.com - lo.com) / (2 * EPS), atol=1e-8)
        w = log_so3(hi.R @ np.swapaxes(lo.R, -1, -2)) / (2 * EPS)
        np.testing.assert_allclose(J_R[:, :, j], w, atol=1e-8)


def test_dmc_jacobian_is_derivative_of_dmc_position(model, rng):
    """J* = d r_h / d φ_m when the base recoils to keep the centre of mass (ω_b = 0)."""
    q0 = random_arm(rng, model)
    q = random_arm(rng, model)
    J = dmc_kinematics(model, q).J_star
    fd = np.empty((3, 7))
    for j in range(7):
        e = np.zeros(7)
        e[j] = EPS
        fd[:, j] = (dmc_position(model, q + e, q0) - dmc_position(model, q - e, q0)) / (2 * EPS)
    np.testing.assert_allclose(J, fd, atol=1e-8)


def _fd_momentum(model, qs, Rs, ps, dt):
    """P, L about the origin at the middle of three poses, link by link, by central differences.

    Each body: v = (c(+) - c(-)) / 2dt, ω = log(R(+) R(-)ᵀ) / 2dt; P = Σ m v,
    L = Σ I ω + m c × v. Uses only link poses, never the H matrices.
    """
    poses = [link_poses(model, q, R, p) for q, R, p in zip(qs, Rs, ps, strict=True)]
    v = (poses[2].com - poses[0].com) / (2 * dt)
    w = log_so3(poses[2].R @ np.swapaxes(poses[0].R, -1, -2)) / (2 * dt)
    mid = poses[1]
    I_w = mid.R @ model.inertia @ np.swapaxes(mid.R, -1, -2)
    P = (model.mass[:, None] * v).sum(0)
    L = (np.einsum("bij,bj->bi", I_w, w) + model.mass[:, None] * np.cross(mid.com, v)).sum(0)
    return P, L


def test_momentum_equation_vs_link_by_link_sum(model, rng):
    """Eq. (1) against Σ (m v, I ω + m c × v) of finite-differenced link poses."""
    dt = 1e-5
    for _ in range(5):
        q, R, p = _state(rng, model)
        v_b, w_b, dq = rng.normal(size=3) * 0.1, rng.normal(size=3) * 0.1, rng.normal(size=10)
        qs = [q - dq * dt, q, q + dq * dt]
        Rs = [R @ exp_so3(-(R.T @ w_b) * dt), R, R @ exp_so3((R.T @ w_b) * dt)]
        ps = [p - v_b * dt, p, p + v_b * dt]
        P_fd, L_fd = _fd_momentum(model, qs, Rs, ps, dt)
        mm = momentum_matrices(model, q, R, p)
        P, L = system_momentum(mm, p, v_b, w_b, dq)
        np.testing.assert_allclose(P, P_fd, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(L, L_fd, rtol=1e-6, atol=1e-5)


def test_reduced_inertia_is_locked_inertia_about_com(model, rng):
    """H̃_b is the whole chaser's inertia about its centre of mass (an independent sum)."""
    q, R, p = _state(rng, model)
    poses = link_poses(model, q, R, p)
    r_g = center_of_mass(model, poses)
    I = np.zeros((3, 3))
    for b in range(model.nb):
        d = poses.com[b] - r_g
        I += poses.R[b] @ model.inertia[b] @ poses.R[b].T
        I += model.mass[b] * (d @ d * np.eye(3) - np.outer(d, d))
    np.testing.assert_allclose(momentum_matrices(model, q, R, p).Ht_b, I, rtol=1e-12)


def test_reduced_equation_with_zero_linear_momentum(model, rng):
    """Eq. (2): with v_b from P = 0, eq. (1)'s L equals H̃_b ω_b + H̃_bm φ̇_m + H̃_br φ̇_r."""
    q, R, p = _state(rng, model)
    w_b, dq = rng.normal(size=3), rng.normal(size=10)
    mm = momentum_matrices(model, q, R, p)
    v_b = base_velocity(mm, w_b, dq, model)
    P, L = system_momentum(mm, p, v_b, w_b, dq)
    np.testing.assert_allclose(P, 0, atol=1e-9)
    L2 = mm.Ht_b @ w_b + mm.Ht_bm @ dq[:7] + mm.Ht_br @ dq[7:]
    np.testing.assert_allclose(L, L2, rtol=1e-10, atol=1e-9)


def test_compiled_fast_path_matches_reference(model, rng):
    q = random_arm(rng, model, 20)
    K = dmc_kinematics(model, q)
    qf = np.concatenate([q, np.zeros((20, 3))], axis=1)
    poses = link_poses(model, qf)
    mm = momentum_matrices(model, qf, poses=poses)
    np.testing.assert_allclose(K.Ht_bm, mm.Ht_bm, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(K.Ht_br, mm.Ht_br, atol=1e-14)
    np.testing.assert_allclose(K.J_star, dmc_end_effector_jacobian(model, poses, mm), atol=1e-12)
    np.testing.assert_allclose(K.p_ee_rel, poses.p[:, model.ee_body], atol=1e-12)
    np.testing.assert_allclose(K.r_g_rel, mm.r_g, atol=1e-12)


def test_complex_step_equals_finite_difference(model, rng):
    """The planner's derivative trick: Im f(q + ih e)/h is the derivative."""
    q = random_arm(rng, model)
    e = np.zeros(7)
    e[2] = 1.0
    cs = dmc_kinematics(model, q + 1e-30j * e).Ht_bm.imag / 1e-30
    fd = (dmc_kinematics(model, q + EPS * e).Ht_bm - dmc_kinematics(model, q - EPS * e).Ht_bm) / (
        2 * EPS
    )
    np.testing.assert_allclose(cs, fd, rtol=1e-6, atol=1e-6)
