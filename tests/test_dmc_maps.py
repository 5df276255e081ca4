"""DMC identities over random configurations (hypothesis): eqs. (3), (4) and P_RNS."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dmc import ChaserModel
from dmc.dmc_maps import (
    arm_rates_from_wheels,
    null_space_projector,
    pseudoinverse,
    qr_pivots,
    wheel_rates_from_arm,
    wheel_torques,
)
from dmc.momentum import dmc_kinematics

MODEL = ChaserModel.from_urdf()
LO, HI = MODEL.q_lower[:7], MODEL.q_upper[:7]

unit = st.floats(0.0, 1.0, allow_nan=False)
configs = st.lists(unit, min_size=7, max_size=7).map(lambda u: LO + np.array(u) * (HI - LO))
vec3 = st.lists(st.floats(-20, 20, allow_nan=False), min_size=3, max_size=3).map(np.array)
vec7 = st.lists(st.floats(-1, 1, allow_nan=False), min_size=7, max_size=7).map(np.array)


def _cond_ok(A):
    s = np.linalg.svd(A, compute_uv=False)
    return s[-1] > 1e-3 * s[0]


@settings(max_examples=60, deadline=None, derandomize=True)
@given(configs, vec3, vec7)
def test_eq3_keeps_base_still_and_pinv_is_least_norm(q, u, z):
    K = dmc_kinematics(MODEL, q)
    if not _cond_ok(K.Ht_bm):
        return
    dq = arm_rates_from_wheels(K.Ht_bm, K.Ht_br, u, "pinv")
    np.testing.assert_allclose(K.Ht_bm @ dq + K.Ht_br @ u, 0, atol=1e-9 * (1 + np.abs(u).max()))
    # adding any null-space motion keeps the base still but never shortens dq
    dz = arm_rates_from_wheels(K.Ht_bm, K.Ht_br, u, "pinv", zeta_dot=z)
    np.testing.assert_allclose(K.Ht_bm @ dz + K.Ht_br @ u, 0, atol=1e-8 * (1 + np.abs(u).max()))
    assert np.linalg.norm(dq) <= np.linalg.norm(dz) + 1e-12
    # least norm against an independent solver
    ref = np.linalg.lstsq(K.Ht_bm, -K.Ht_br @ u, rcond=None)[0]
    np.testing.assert_allclose(dq, ref, rtol=1e-7, atol=1e-9)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(configs, vec3)
def test_basic_solution_moves_three_joints(q, u):
    K = dmc_kinematics(MODEL, q)
    piv = qr_pivots(K.Ht_bm)
    sub = K.Ht_bm[:, list(piv)]
    if not _cond_ok(sub):
        return
    dq = arm_rates_from_wheels(K.Ht_bm, K.Ht_br, u, "basic", pivots=piv)
    assert np.count_nonzero(dq) <= 3
    assert set(np.flatnonzero(dq)) <= set(piv)
    np.testing.assert_allclose(K.Ht_bm @ dq + K.Ht_br @ u, 0, atol=1e-8 * (1 + np.abs(u).max()))


@settings(max_examples=60, deadline=None, derandomize=True)
@given(configs, vec7)
def test_null_space_projector(q, z):
    K = dmc_kinematics(MODEL, q)
    if not _cond_ok(K.Ht_bm):
        return
    P = null_space_projector(K.Ht_bm)
    np.testing.assert_allclose(P @ P, P, atol=1e-10)
    np.testing.assert_allclose(P, P.T, atol=1e-10)
    # the pseudoinverse goes through H H^T: rounding grows with cond(H)^2 |H|
    tol = 1e-15 * np.linalg.cond(K.Ht_bm) ** 2 * np.abs(K.Ht_bm).max() * (1 + np.abs(z).max())
    np.testing.assert_allclose(K.Ht_bm @ (P @ z), 0, atol=max(1e-9, tol))
    np.testing.assert_allclose(pseudoinverse(K.Ht_bm), np.linalg.pinv(K.Ht_bm), atol=1e-10)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(configs, vec7)
def test_eq4_inverts_eq3(q, dq_arm):
    K = dmc_kinematics(MODEL, q)
    u = wheel_rates_from_arm(K.Ht_bm, K.Ht_br, dq_arm)
    np.testing.assert_allclose(K.Ht_bm @ dq_arm + K.Ht_br @ u, 0, atol=1e-9)
    if _cond_ok(K.Ht_bm):
        back = arm_rates_from_wheels(K.Ht_bm, K.Ht_br, u, "pinv")
        # the pseudoinverse recovers the row-space part of dq_arm
        P = null_space_projector(K.Ht_bm)
        np.testing.assert_allclose(back, dq_arm - P @ dq_arm, atol=1e-8)


def test_wheel_torques_eq10_hand_calculation():
    rates = np.array([[0.0, 0.0, 0.0], [1.0, -2.0, 0.5], [1.5, -2.0, 0.0]])
    tau = wheel_torques(np.array([0.1, 0.1, 0.1]), rates, 0.5)
    np.testing.assert_allclose(tau, [[0, 0, 0], [0.2, -0.4, 0.1], [0.1, 0.0, -0.1]])


def test_wheel_torques_equal_eq10_with_Ht_br(model):
    """Per-wheel I_spin Δφ̇/Δt is eq. (10)'s H̃_br Δφ̇/Δt (base frame, level base)."""
    K = dmc_kinematics(model, np.zeros(7))
    rates = np.random.default_rng(0).normal(size=(5, 3))
    tau = wheel_torques(model.wheel_spin_inertia, rates, 2.0)
    np.testing.assert_allclose(tau[1:], np.diff(rates, axis=0) @ K.Ht_br.T / 2.0, atol=1e-15)
