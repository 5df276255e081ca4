"""An independent rigid-body library (Pinocchio, free-flyer root) reads our URDF and agrees."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import ROBOTS
from dmc.kinematics import center_of_mass, link_poses
from dmc.momentum import base_velocity, momentum_matrices

pin = pytest.importorskip("pinocchio")


@pytest.fixture(params=ROBOTS)
def robot(request):
    return request.param


@pytest.fixture
def model(robot, variant_models):
    """Every check here runs on the package's chaser and the three generated ones."""
    return variant_models[robot]


@pytest.fixture
def pmodel(model):
    return pin.buildModelFromUrdf(str(model.urdf_path), pin.JointModelFreeFlyer())


def _pin_q(pm, model, p_base, R_base, q):
    """Pinocchio configuration from ours (continuous joints are (cos, sin) there)."""
    x = np.zeros(pm.nq)
    x[:3] = p_base
    quat = pin.Quaternion(R_base)
    x[3:7] = [quat.x, quat.y, quat.z, quat.w]
    names = [f"arm_joint{k}" for k in range(1, 8)] + [f"rw_joint{k}" for k in range(1, 4)]
    for k, name in enumerate(names):
        j = pm.joints[pm.getJointId(name)]
        if j.nq == 1:
            x[j.idx_q] = q[k]
        else:
            x[j.idx_q : j.idx_q + 2] = [np.cos(q[k]), np.sin(q[k])]
    return x


def _pin_v(pm, v_b_local, w_b_local, dq):
    v = np.zeros(pm.nv)
    v[:3], v[3:6] = v_b_local, w_b_local
    names = [f"arm_joint{k}" for k in range(1, 8)] + [f"rw_joint{k}" for k in range(1, 4)]
    for k, name in enumerate(names):
        v[pm.joints[pm.getJointId(name)].idx_v] = dq[k]
    return v


def test_names_masses_inertias(pmodel, model):
    names = list(pmodel.names)
    for k in range(1, 8):
        assert f"arm_joint{k}" in names
    for k in range(1, 4):
        assert f"rw_joint{k}" in names
    assert sum(i.mass for i in pmodel.inertias) == pytest.approx(model.total_mass, abs=1e-9)
    for b, name in enumerate(model.body_names):
        if model.mass[b] == 0:
            continue
        jid = pmodel.frames[pmodel.getFrameId(name)].parentJoint
        inertia = pmodel.inertias[jid]
        if name == "base":
            assert inertia.mass == pytest.approx(1000.0)
            np.testing.assert_allclose(inertia.inertia, np.eye(3) * 1200.0)
        elif name.startswith("link"):
            assert inertia.mass == pytest.approx(model.mass[b])
            np.testing.assert_allclose(inertia.inertia, model.inertia[b], atol=1e-12)


def test_forward_kinematics_and_com_agree(pmodel, model, rng):
    data = pmodel.createData()
    from conftest import random_arm

    for _ in range(5):
        q = np.concatenate([random_arm(rng, model), rng.uniform(-3, 3, 3)])
        R = pin.exp3(rng.normal(size=3))
        p = rng.normal(size=3)
        x = _pin_q(pmodel, model, p, R, q)
        pin.forwardKinematics(pmodel, data, x)
        pin.updateFramePlacements(pmodel, data)
        poses = link_poses(model, q, R, p)
        for b, name in enumerate(model.body_names):
            f = data.oMf[pmodel.getFrameId(name)]
            np.testing.assert_allclose(f.translation, poses.p[b], atol=1e-12)
            np.testing.assert_allclose(f.rotation, poses.R[b], atol=1e-12)
        np.testing.assert_allclose(
            pin.centerOfMass(pmodel, data, x), center_of_mass(model, poses), atol=1e-12
        )


def test_momentum_matrices_against_pinocchio(pmodel, model, rng):
    """Eq. (1): our H_b, H_ac give Pinocchio's momentum for random velocities."""
    data = pmodel.createData()
    from conftest import random_arm

    for _ in range(5):
        q = np.concatenate([random_arm(rng, model), rng.uniform(-3, 3, 3)])
        R = pin.exp3(rng.normal(size=3))
        p = rng.normal(size=3)
        v_b, w_b, dq = rng.normal(size=3), rng.normal(size=3), rng.normal(size=10)
        mm = momentum_matrices(model, q, R, p)
        h = mm.H_b @ np.concatenate([v_b, w_b]) + mm.H_ac @ dq  # about the base centroid
        x = _pin_q(pmodel, model, p, R, q)
        v = _pin_v(pmodel, R.T @ v_b, R.T @ w_b, dq)
        pin.computeCentroidalMomentum(pmodel, data, x, v)
        P, L_g = data.hg.linear, data.hg.angular  # about the centre of mass, world frame
        np.testing.assert_allclose(h[:3], P, rtol=1e-10, atol=1e-9)
        L_b = L_g + np.cross(mm.r_g - p, P)  # refer to the base centroid
        np.testing.assert_allclose(h[3:], L_b, rtol=1e-10, atol=1e-9)


def test_planned_motion_has_zero_momentum_in_pinocchio(pmodel, model, robot, robot_plans):
    """Along every plan (C1 and C4 on each robot's paper's-like scenario), the rates with the
    base velocity of eq. (1) carry no momentum, and the base attitude stays put."""
    data = pmodel.createData()
    for case, res in robot_plans[robot].items():
        assert res.metrics.max_base_attitude_deviation_rad < 1e-9, (robot, case)
        tr = res.trajectory
        worst, scale = 0.0, 0.0
        for i in range(0, tr.n, 5):
            q = np.concatenate([tr.q_arm[i], tr.q_rw[i]])
            dq = np.concatenate([tr.dq_arm[i], tr.dq_rw[i]])
            mm = momentum_matrices(model, q, None, tr.base_pos[i])
            v_b = base_velocity(mm, np.zeros(3), dq, model)
            x = _pin_q(pmodel, model, tr.base_pos[i], np.eye(3), q)
            pin.computeCentroidalMomentum(pmodel, data, x, _pin_v(pmodel, v_b, np.zeros(3), dq))
            worst = max(worst, np.abs(data.hg.angular).max(), np.abs(data.hg.linear).max())
            scale = max(scale, np.abs(mm.Ht_br @ tr.dq_rw[i]).max())
        assert scale > 0.1, case  # the wheels do hold momentum
        assert worst < 1e-9 * scale, (case, worst, scale)
