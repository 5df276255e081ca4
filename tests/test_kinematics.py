"""Analytic Jacobians against finite differences; momentum matrices against momentum summed link
by link from finite-differenced link poses; the compiled fast path against the reference."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import ROBOTS, random_arm
from dmc._derivative_kernels import kinematics_jac_batch, rates_jac_batch
from dmc.dmc_maps import arm_rates_from_wheels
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
    kernel_constants,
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


def test_analytic_angle_derivatives_vs_finite_differences(model, rng):
    """The planner's analytic ∂H̃_bm/∂φ_m, ∂J*/∂φ_m, ∂(r_h - r_g)/∂φ_m (serial-chain geometry)
    and ∂φ̇_m/∂φ_m, ∂φ̇_m/∂φ̇_r, ∂φ̇_m/∂ζ̇ of eq. (3) (pseudoinverse, with and without ζ̇, and the
    basic solution) against central differences of the numpy reference maps."""
    Q = random_arm(rng, model, 4)
    consts = kernel_constants(model)
    Ht, Js, dHt, dJs, rel, drel = kinematics_jac_batch(np.ascontiguousarray(Q), *consts[1:])
    K = dmc_kinematics(model, Q)
    np.testing.assert_allclose(Ht, K.Ht_bm, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Js, K.J_star, atol=1e-12)
    np.testing.assert_allclose(rel, K.p_ee_rel - K.r_g_rel, atol=1e-12)
    U, Z = rng.normal(size=(4, 3)), rng.normal(size=(4, 7))
    piv = (0, 2, 5)

    def rates(q, u, z, inverse):
        Kq = dmc_kinematics(model, q)
        return arm_rates_from_wheels(Kq.Ht_bm, Kq.Ht_br, u, inverse, z, piv)

    none, p3 = np.zeros((0, 7)), np.array(piv)
    jac = {
        "pinv": rates_jac_batch(Ht, dHt, consts[0], U, none, 0, p3),
        "pinv_z": rates_jac_batch(Ht, dHt, consts[0], U, Z, 0, p3),
        "basic": rates_jac_batch(Ht, dHt, consts[0], U, none, 1, p3),
    }
    cases = (("pinv", "pinv", None), ("pinv_z", "pinv", Z), ("basic", "basic", None))
    for j in range(7):
        e = np.zeros(7)
        e[j] = EPS
        hi, lo = dmc_kinematics(model, Q + e), dmc_kinematics(model, Q - e)
        fd = lambda a, b: (a - b) / (2 * EPS)  # noqa: E731
        np.testing.assert_allclose(dHt[..., j], fd(hi.Ht_bm, lo.Ht_bm), rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(dJs[..., j], fd(hi.J_star, lo.J_star), atol=1e-8)
        d_rel = fd(hi.p_ee_rel - hi.r_g_rel, lo.p_ee_rel - lo.r_g_rel)
        np.testing.assert_allclose(drel[..., j], d_rel, atol=1e-8)
        for key, inv, z in cases:
            dq, Fq, _, _ = jac[key]
            np.testing.assert_allclose(dq, rates(Q, U, z, inv), rtol=1e-10, atol=1e-12)
            ref = fd(rates(Q + e, U, z, inv), rates(Q - e, U, z, inv))
            # central differences through a 3 x 3 inverse: to ~1e-6 of the rates themselves
            tol = 1e-5 * max(np.abs(ref).max(), np.abs(dq).max())
            np.testing.assert_allclose(Fq[..., j], ref, rtol=1e-5, atol=tol, err_msg=key)
    for key, inv, z in cases:
        _, _, Au, Nz = jac[key]
        for j in range(3):  # linear in the wheel rates
            e = np.eye(3)[j]
            ref = rates(Q, U + e, z, inv) - rates(Q, U, z, inv)
            np.testing.assert_allclose(Au[..., j], ref, rtol=1e-9, atol=1e-10)
        if z is not None:
            for k in range(7):
                ref = rates(Q, U, Z + np.eye(7)[k], inv) - rates(Q, U, Z, inv)
                np.testing.assert_allclose(Nz[..., k], ref, rtol=1e-9, atol=1e-10)


def test_analytic_angle_derivatives_vs_complex_steps(model, rng):
    """The compiled ∂H̃_bm/∂φ_m, ∂J*/∂φ_m and ∂(r_h - r_g)/∂φ_m to rounding error: against
    complex-step derivatives (exact to ~1e-16, no truncation) of the numpy reference maps,
    over the whole joint range (the serial-chain formulas split the columns a joint carries
    rigidly from those it turns inside; both kinds are in every configuration)."""
    Q = rng.uniform(-np.pi, np.pi, size=(6, 7))
    _, _, dHt, dJs, _, drel = kinematics_jac_batch(Q, *kernel_constants(model)[1:])
    for j in range(7):
        K = dmc_kinematics(model, Q + 1e-30j * np.eye(7)[j])
        scale = lambda a: max(1.0, np.abs(a.real).max())  # noqa: E731
        for got, ref in (
            (dHt[..., j], K.Ht_bm),
            (dJs[..., j], K.J_star),
            (drel[..., j], K.p_ee_rel - K.r_g_rel),
        ):
            np.testing.assert_allclose(got, ref.imag / 1e-30, rtol=0, atol=1e-12 * scale(ref))
