"""Capturing a tumbling target, checked from the exported CSV by outside means: finite
differences of the exported positions, scipy's rotations of the exported attitudes, and
Pinocchio's Jacobian for the end effector's angular velocity."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from dmc.capture import target_motion
from dmc.errors import InfeasiblePlanError, InputError
from dmc.export import save_plan
from dmc.model import DEFAULT_URDF
from dmc.planner import PAPER_SCENARIO, Scenario, plan
from dmc.planner.problem import build_problem

pin = pytest.importorskip("pinocchio")

SPIN = (0.0, 0.0, math.radians(2.0))  # [rad/s] 2 deg/s about the inertial z axis


def _columns(path) -> dict[str, np.ndarray]:
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def _xyz(c: dict, prefix: str, suffix: tuple[str, str, str] = ("x", "y", "z")) -> np.ndarray:
    return np.column_stack([c[f"{prefix}{a}"] for a in suffix])


def _wxyz(c: dict, prefix: str) -> np.ndarray:
    return np.column_stack([c[f"{prefix}q{a}"] for a in "wxyz"])


def _backward_derivative(y: np.ndarray, dt: float) -> np.ndarray:
    """dy/dt at the last sample, fourth-order backward difference (5 samples)."""
    w = np.array([3.0, -16.0, 36.0, -48.0, 25.0]) / 12.0
    return np.einsum("k,k...->...", w, y[-5:]) / dt


@pytest.fixture(scope="module")
def spin_plans(model, tmp_path_factory):
    """C1 and C4 capture of the paper's grasp point on a target spinning at 2 deg/s, the
    orientation matched; saved as CSV + sidecar."""
    out = {}
    d = tmp_path_factory.mktemp("spin")
    for case in ("C1", "C4"):
        s = PAPER_SCENARIO.with_(case=case, target_spin=SPIN, match_orientation=True)
        res = plan(model, s)
        out[case] = (res, save_plan(d / f"{case}.csv", res, model))
    return out


def test_relative_velocity_at_capture_from_exported_positions(spin_plans):
    """v_ee - v_grasp at t_f, by finite differences of the exported positions, is v_final;
    the exported grasp velocity is the derivative of the exported grasp positions."""
    for case, (res, path) in spin_plans.items():
        c = _columns(path)
        dt = float(c["t"][1] - c["t"][0])
        v_ee = _backward_derivative(_xyz(c, "ee_"), dt)
        v_g = _backward_derivative(_xyz(c, "grasp_"), dt)
        rel = v_ee - v_g
        np.testing.assert_allclose(rel, res.scenario.v_final, atol=2e-4, err_msg=case)
        np.testing.assert_allclose(_xyz(c, "grasp_v")[-1], v_g, atol=1e-5, err_msg=case)
        assert np.linalg.norm(v_g) > 0.01  # the handle really moves (|ω × r| ≈ 1.9 cm/s)
        assert res.metrics.capture_rel_speed_mps == pytest.approx(np.linalg.norm(rel), abs=2e-4)


def test_target_turns_at_the_requested_rate(spin_plans):
    """The exported target attitudes differ from the one at t_f by exp(ω_t (t - t_f)), and
    the grasp points keep their distance from one fixed centre (they turn about it)."""
    _, path = spin_plans["C1"]
    c = _columns(path)
    t, q = c["t"], _wxyz(c, "target_")
    R = Rotation.from_quat(q[:, [1, 2, 3, 0]])
    expected = Rotation.from_rotvec(np.outer(t - t[-1], SPIN))  # 200 deg over 100 s
    assert (expected.inv() * (R * R[-1].inv())).magnitude().max() < 1e-9
    # the fixed point: grasp(t) - centre turns with the target, so R(t)^T (grasp(t) - c) is
    # the same vector at every t; solve for c by least squares and check the fit
    g = _xyz(c, "grasp_")
    A = np.vstack([Rk.T - R[-1].as_matrix().T for Rk in R.as_matrix()])
    b = np.concatenate(
        [Rk.T @ gk - R[-1].as_matrix().T @ g[-1] for Rk, gk in zip(R.as_matrix(), g, strict=True)]
    )
    centre = np.linalg.lstsq(A, b, rcond=None)[0]
    assert np.abs(A @ centre - b).max() < 1e-9
    radius = np.linalg.norm(g - centre, axis=1)
    np.testing.assert_allclose(radius, radius[0], atol=1e-9)


def test_approach_axis_error_from_exported_attitudes(spin_plans):
    """The gripper's +z axis (exported attitude of end_effector) meets the fixture's +x axis
    (exported attitude of the target) within 0.5 deg at t_f."""
    for case, (res, path) in spin_plans.items():
        c = _columns(path)
        ee = Rotation.from_quat(_wxyz(c, "ee_")[-1, [1, 2, 3, 0]]).apply([0.0, 0.0, 1.0])
        fx = Rotation.from_quat(_wxyz(c, "target_")[-1, [1, 2, 3, 0]]).apply([1.0, 0.0, 0.0])
        err = math.degrees(math.atan2(np.linalg.norm(np.cross(ee, fx)), ee @ fx))
        assert err < 0.5, (case, err)
        assert res.metrics.capture_axis_error_deg == pytest.approx(err, abs=1e-6)
        side = json.loads(path.with_suffix(".json").read_text())
        np.testing.assert_allclose(side["capture"]["desired_axis_at_tf"], fx, atol=1e-12)
        assert side["capture"]["ee_axis_in_ee_frame"] == [0.0, 0.0, 1.0]


def _pinocchio_ee_angular_velocity(c: dict, k: int) -> np.ndarray:
    """ω of frame end_effector at sample k from the CSV's joint angles and rates, by
    Pinocchio (free-flyer root; the base's own angular velocity from its exported attitudes,
    which DMC keeps still)."""
    pm = pin.buildModelFromUrdf(str(DEFAULT_URDF), pin.JointModelFreeFlyer())
    pd = pm.createData()
    x = np.zeros(pm.nq)
    x[:3] = [c["base_x"][k], c["base_y"][k], c["base_z"][k]]
    x[3:7] = [c["base_qx"][k], c["base_qy"][k], c["base_qz"][k], c["base_qw"][k]]
    v = np.zeros(pm.nv)
    Rb = Rotation.from_quat(_wxyz(c, "base_")[:, [1, 2, 3, 0]])
    dt = float(c["t"][1] - c["t"][0])
    v[3:6] = (Rb[k - 1].inv() * Rb[k]).as_rotvec() / dt  # base angular velocity (local)
    for j in range(1, 8):
        jm = pm.joints[pm.getJointId(f"arm_joint{j}")]
        x[jm.idx_q] = c[f"arm_q{j}"][k]
        v[jm.idx_v] = c[f"arm_dq{j}"][k]
    for j in range(1, 4):
        jm = pm.joints[pm.getJointId(f"rw_joint{j}")]
        a = c[f"rw_q{j}"][k]
        x[jm.idx_q : jm.idx_q + 2] = [math.cos(a), math.sin(a)]
        v[jm.idx_v] = c[f"rw_dq{j}"][k]
    pin.forwardKinematics(pm, pd, x, v)
    pin.updateFramePlacements(pm, pd)
    fid = pm.getFrameId("end_effector")
    return pin.getFrameVelocity(pm, pd, fid, pin.LOCAL_WORLD_ALIGNED).angular.copy()


def test_end_effector_turns_with_the_target_by_pinocchio(spin_plans):
    for case, (res, path) in spin_plans.items():
        c = _columns(path)
        w = _pinocchio_ee_angular_velocity(c, len(c["t"]) - 1)
        np.testing.assert_allclose(w, SPIN, atol=1e-4, err_msg=case)
        assert res.metrics.capture_rel_angular_speed_radps < 1e-4


def test_spinning_plans_pass_an_outside_mesh_check(spin_plans):
    """coal on the meshes, with the target where the CSV says it is at each sample."""
    from test_collision import outside_min_clearance

    for case, (res, path) in spin_plans.items():
        d, pair, t = outside_min_clearance(path, res.scenario)
        assert d >= res.scenario.clearance - 1e-3, (case, d, pair, t)


def test_spin_about_the_grasp_line_keeps_the_grasp_point_still(model, tmp_path):
    """Spinning about the line through the grasp point and the target's centre, the handle
    turns in place: the grasp point does not move and the gripper rolls with it."""
    s0 = PAPER_SCENARIO.with_(case="C1", match_orientation=True)
    axis = target_motion(s0).desired_axis  # from the grasp point towards the centre
    spin = tuple(float(w) for w in math.radians(4.0) * axis)
    res = plan(model, s0.with_(target_spin=spin))
    path = save_plan(tmp_path / "roll.csv", res, model)
    c = _columns(path)
    g = _xyz(c, "grasp_")
    np.testing.assert_allclose(g, np.broadcast_to(s0.target, g.shape), atol=1e-12)
    np.testing.assert_allclose(_xyz(c, "grasp_v"), 0.0, atol=1e-12)
    w = _pinocchio_ee_angular_velocity(c, len(c["t"]) - 1)
    np.testing.assert_allclose(w, spin, atol=1e-4)
    v_ee = _backward_derivative(_xyz(c, "ee_"), float(c["t"][1] - c["t"][0]))
    np.testing.assert_allclose(v_ee, s0.v_final, atol=2e-4)


def test_zero_spin_is_the_still_target(model, paper_plans):
    """Zero spin means exactly the paper's request: the same plan to the last digit as a
    scenario that never mentions spin, the target still, eq. (6) against v_final itself."""
    res = paper_plans["C1"]
    again = plan(model, Scenario.from_dict(dict(res.scenario.to_dict(), target_spin=[0, 0, 0])))
    for name in ("q_arm", "dq_arm", "q_rw", "dq_rw", "tau_rw", "ee_pos", "target_pos"):
        assert np.array_equal(getattr(again.trajectory, name), getattr(res.trajectory, name))
    tr = res.trajectory
    assert np.all(tr.target_pos == tr.target_pos[0]) and np.all(tr.grasp_vel == 0.0)
    assert np.all(tr.target_wxyz == tr.target_wxyz[0])
    prob = build_problem(model, res.scenario)
    assert prob.v_capture is res.scenario.v_final or np.array_equal(
        prob.v_capture, res.scenario.v_final
    )
    assert len(prob.evaluate(prob.x0).eq) == 6


@pytest.mark.parametrize(
    "args, words",
    [
        (["--target-spin", "0", "0", "100"], ["--target-spin", "100", "[0, 10] deg/s"]),
        (["--target-spin", "0", "nan", "1"], ["--target-spin", "finite", "nan"]),
        (["--target-spin", "0", "1"], ["--target-spin", "expected 3 arguments"]),
    ],
)
def test_bad_spin_is_refused_on_the_command_line(args, words, tmp_path):
    out = tmp_path / "p.csv"
    r = subprocess.run(
        [sys.executable, "-m", "dmc.cli", "plan", *args, "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2, r.stderr
    for w in words:
        assert w in r.stderr, (w, r.stderr)
    assert not out.exists()


def test_bad_spin_is_refused_in_a_scenario(model):
    for value, words in (
        ([0.0, 1.0], ["target_spin", "3 numbers"]),
        ([0.0, float("nan"), 0.0], ["target_spin", "finite"]),
        ([0.0, 0.0, math.radians(100.0)], ["target_spin", "100", "[0, 10] deg/s"]),
    ):
        with pytest.raises(InputError) as e:
            build_problem(model, Scenario.from_dict({"target_spin": value}))
        for w in words:
            assert w in str(e.value), (w, str(e.value))


def test_c3_refuses_to_match_the_orientation_before_solving(model):
    s = PAPER_SCENARIO.with_(case="C3", target_spin=SPIN, match_orientation=True)
    with pytest.raises(InfeasiblePlanError) as e:
        build_problem(model, s)
    assert e.value.constraint == "orientation" and e.value.report is None
    assert "only joints" in str(e.value) and "C1" in str(e.value)


def test_c2_refusal_is_true(model):
    """C2 refuses to match the orientation of a moving handle. Outside check of the reason:
    over final configurations that reach the grasp point with the axis aligned, and every
    wheel-rate vector, the pseudoinverse's arm rates never give the handle's twist (least
    squares from several starts stays far from zero)."""
    from dmc.capture import ee_axis_and_rate
    from dmc.momentum import dmc_kinematics

    s = PAPER_SCENARIO.with_(case="C2", target_spin=SPIN, match_orientation=True)
    with pytest.raises(InfeasiblePlanError) as e:
        build_problem(model, s)
    assert e.value.constraint == "orientation" and "C4" in str(e.value)
    motion = target_motion(s)
    twist = np.concatenate([motion.capture_velocity(s.v_final), motion.spin])
    q0 = np.asarray(s.q0_arm)
    r_g0 = dmc_kinematics(model, q0).r_g_rel
    d = motion.desired_axis

    from dmc.capture import perpendicular_basis

    B = np.vstack(perpendicular_basis(d))

    def twist_miss(q):  # least-squares over the wheel rates: linear in u for a given q
        K = dmc_kinematics(model, q)
        A = -np.linalg.pinv(K.Ht_bm) @ K.Ht_br  # arm rates per wheel rate (7, 3)
        _, W = ee_axis_and_rate(model, np.broadcast_to(q, (7, 7)), np.eye(7))
        M = np.vstack([K.J_star, W.T]) @ A  # (6, 3)
        u = np.linalg.lstsq(M, twist, rcond=None)[0]
        return float(np.sum((M @ u - twist) ** 2))

    def pose(q):
        a, _ = ee_axis_and_rate(model, q, np.zeros(7))
        p = dmc_kinematics(model, q).ee_position(r_g0) - np.asarray(s.target)
        return np.concatenate([p, B @ a])

    prob = build_problem(model, s.with_(case="C1"))
    rng = np.random.default_rng(3)
    best = np.inf
    for k in range(6):
        q_start = prob.q_reach + rng.normal(scale=0.3 * (k > 0), size=7)
        sol = minimize(
            lambda q: twist_miss(q) / float(twist @ twist),
            q_start,
            method="SLSQP",
            constraints=[{"type": "eq", "fun": pose}],
            options={"maxiter": 300, "ftol": 1e-14},
        )
        if np.abs(pose(sol.x)).max() < 1e-6:  # on the grasp point with the axis aligned
            best = min(best, math.sqrt(twist_miss(sol.x)))
    assert np.isfinite(best) and best > 0.1 * np.linalg.norm(twist), best
