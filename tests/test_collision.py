"""Collision geometry and signed distances, checked against brute force, finite differences and
an outside library (coal through Pinocchio, on the real meshes)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from conftest import end_effector_at_t_f, within_joint_limits
from dmc import PAPER_SCENARIO, InfeasiblePlanError, plan
from dmc._distance_kernels import seg_box_sd, seg_seg_sq
from dmc.collision import (
    collision_model,
    signed_distances,
    sphere_chain,
    sphere_distances,
)
from dmc.geometry import Primitive, box_signed_distance, primitive_trimesh
from dmc.model import ASSETS_DIR
from dmc.momentum import dmc_kinematics
from dmc.rotations import matrix_from_wxyz
from dmc.target import DEFAULT_TARGET_BODY, target_pose

S = np.linspace(0.0, 1.0, 4001)


def _random_segments(rng, n):
    for k in range(n):
        h = rng.uniform(0.1, 1.0, 3)
        a = rng.uniform(-2, 2, 3)
        b = a + rng.uniform(-0.3, 0.3, 3) if k % 3 == 0 else rng.uniform(-2, 2, 3)
        if k % 5 == 0:  # through or inside the box
            a, b = rng.uniform(-1, 1, 3) * h, rng.uniform(-1.5, 1.5, 3) * h
        yield h, a, b


def test_segment_box_signed_distance_is_the_minimum_over_the_segment(rng):
    """Inside, touching and apart: the kernel's value is the least box SDF along the segment
    (brute force on 4001 points: never above it, and within the sampling error below)."""
    kinds = {"inside": 0, "apart": 0}
    for h, a, b in _random_segments(rng, 600):
        brute = box_signed_distance(a + S[:, None] * (b - a), h).min()
        exact = seg_box_sd(a, b, h)
        step = np.linalg.norm(b - a) / (len(S) - 1)
        assert exact <= brute + 1e-12
        assert brute - exact <= step
        kinds["inside" if exact < 0 else "apart"] += 1
    assert min(kinds.values()) > 50
    # touching: a segment lying on a face
    h = np.array([0.5, 0.4, 0.3])
    assert seg_box_sd(np.array([-2.0, 0.0, 0.3]), np.array([2.0, 0.1, 0.3]), h) == pytest.approx(
        0.0, abs=1e-15
    )


def test_segment_segment_distance_against_brute_force(rng):
    s = S[::8]
    for _ in range(400):
        p1, q1, p2, q2 = rng.uniform(-1, 1, (4, 3))
        A = p1 + s[:, None] * (q1 - p1)
        B = p2 + s[:, None] * (q2 - p2)
        brute = np.sqrt(((A[:, None] - B[None]) ** 2).sum(-1)).min()
        exact = np.sqrt(seg_seg_sq(p1, q1, p2, q2))
        assert exact <= brute + 1e-12
        assert brute - exact <= 2 * np.sqrt(3) / (len(s) - 1)


def test_complex_step_derivatives_match_finite_differences(rng):
    for h, a, b in _random_segments(rng, 300):
        e = rng.normal(size=3)
        cs = seg_box_sd(a + 1e-30j * e, b + 0j, h).imag / 1e-30
        fd = (seg_box_sd(a + 1e-7 * e, b, h) - seg_box_sd(a - 1e-7 * e, b, h)) / 2e-7
        assert cs == pytest.approx(fd, abs=1e-6)


@pytest.fixture(scope="module")
def setting(model):
    R, p = target_pose(np.asarray(PAPER_SCENARIO.target))
    r_g0 = dmc_kinematics(model, np.asarray(PAPER_SCENARIO.q0_arm)).r_g_rel
    return R, p, r_g0


def test_sphere_distance_gradients_match_finite_differences(model, setting, rng):
    """The analytic gradients the optimizer uses (unit normal x relative point velocity,
    base recoil included) against central differences of the distances themselves."""
    R, p, r_g0 = setting
    cm = collision_model(model, DEFAULT_TARGET_BODY, chains=True)
    lo, hi = model.q_lower[model.arm], model.q_upper[model.arm]
    Q = rng.uniform(lo, hi, (12, 7))
    items = np.array([(i, j) for i in range(len(Q)) for j in range(cm.n_pairs)])
    D, G = sphere_distances(cm, model, Q, items, R, p, r_g0)
    np.testing.assert_allclose(D, signed_distances(cm, model, Q, R, p, r_g0).ravel(), atol=1e-12)
    fd = np.zeros_like(G)
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = 1e-6
        Dp = signed_distances(cm, model, Q + dq, R, p, r_g0).ravel()
        Dm = signed_distances(cm, model, Q - dq, R, p, r_g0).ravel()
        fd[:, j] = (Dp - Dm) / 2e-6
    np.testing.assert_allclose(G, fd, atol=2e-6)
    assert {g for g in cm.pair_group} == {"base", "self", "target"}


def test_sphere_chain_encloses_its_capsule(rng):
    for r, L in ((0.085, 1.0), (0.05, 0.3), (0.067, 0.14), (0.1, 0.0)):
        cyl = Primitive("cylinder", np.eye(3), np.zeros(3), (r, L)) if L else None
        prim = cyl or Primitive("sphere", np.eye(3), np.zeros(3), (r,))
        chain = sphere_chain(prim)
        centres = np.array([s.p for s in chain])
        radii = np.array([s.radius for s in chain])
        assert np.all(radii <= r + 0.005 + 1e-12)
        # random points of the capsule (axis along z, from -L/2 to L/2)
        u = rng.normal(size=(4000, 3))
        u *= (r * rng.uniform(0, 1, (4000, 1)) ** (1 / 3)) / np.linalg.norm(u, axis=1)[:, None]
        u[:, 2] += rng.uniform(-L / 2, L / 2, 4000)
        inside = (np.linalg.norm(u[:, None] - centres[None], axis=2) <= radii + 1e-12).any(1)
        assert inside.all()


def _primitive_sd(prim: Primitive, pts: np.ndarray) -> np.ndarray:
    local = (pts - prim.p) @ prim.R
    if prim.is_box:
        return box_signed_distance(local, prim.half_extents)
    a, b = prim.segment()
    a, b = prim.R.T @ (a - prim.p), prim.R.T @ (b - prim.p)
    d = b - a
    s = np.clip((local - a) @ d / max(d @ d, 1e-300), 0, 1)
    return np.linalg.norm(local - (a + s[:, None] * d), axis=1) - prim.radius


def test_collision_shapes_enclose_the_visual_meshes(model):
    """Every vertex of every link's mesh lies inside that link's collision shapes, and the
    target's mesh inside the target body's (one source of geometry)."""
    for b, rel in enumerate(model.visual_mesh):
        if not rel or model.body_names[b].startswith("rw"):
            continue
        v = trimesh.load(ASSETS_DIR / rel, force="mesh").vertices
        sd = np.min([_primitive_sd(p, v) for p in model.collision[b]], axis=0)
        assert sd.max() <= 1e-6, model.body_names[b]
    v = trimesh.load(ASSETS_DIR / "meshes" / "target.stl", force="mesh").vertices
    sd = np.min([_primitive_sd(p, v) for p in DEFAULT_TARGET_BODY.primitives], axis=0)
    assert sd.max() <= 1e-6


# ------------------------------------------------------------------ outside mesh check
pin = pytest.importorskip("pinocchio")
coal = pytest.importorskip("coal")

FIXTURE_EXEMPT = {"link7", "end_effector"}


class MeshCheck:
    """Pinocchio's forward kinematics and coal's distances on the project's STL meshes (or,
    ``collision``, on a description's own collision elements: a chaser without meshes),
    driven by the exported CSV only (no dmc kinematics or distance code)."""

    def __init__(self, urdf, target_body, collision: bool = False):
        self.pm = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
        self.pd = self.pm.createData()
        self.geom = pin.GeometryModel()
        kind = pin.GeometryType.COLLISION if collision else pin.GeometryType.VISUAL
        pin.buildGeomFromUrdf(self.pm, str(urdf), kind, self.geom, [str(Path(urdf).parent)])
        self.links: dict[str, list] = {}  # link name -> its geometry objects
        for o in self.geom.geometryObjects:
            name = self.pm.frames[o.parentFrame].name
            if not name.startswith("rw"):
                self.links.setdefault(name, []).append(o)
        self.target = []
        for prim in target_body.primitives:
            m = primitive_trimesh(prim)
            bvh = coal.BVHModelOBBRSS()
            bvh.beginModel(len(m.faces), len(m.vertices))
            bvh.addVertices(np.asarray(m.vertices, dtype=float))
            bvh.addTriangles(np.asarray(m.faces, dtype=np.int64))
            bvh.endModel()
            self.target.append((prim.name, target_body.is_fixture(prim), bvh))
        order = ["link1", "link2", "link3", "link4", "link5", "link6", "link7"]
        rigid = {n: k + 1 for k, n in enumerate(order)} | {"end_effector": 7}
        self.pairs = [("base", n) for n in rigid if rigid[n] >= 2]
        self.pairs += [(a, b) for a in rigid for b in rigid if rigid[b] >= rigid[a] + 2]

    def clearances(self, row: dict) -> dict[tuple[str, str], float]:
        x = np.zeros(self.pm.nq)
        x[:3] = [row["base_x"], row["base_y"], row["base_z"]]
        w, qx, qy, qz = row["base_qw"], row["base_qx"], row["base_qy"], row["base_qz"]
        x[3:7] = [qx, qy, qz, w]
        for k in range(1, 8):
            j = self.pm.joints[self.pm.getJointId(f"arm_joint{k}")]
            x[j.idx_q] = row[f"arm_q{k}"]
        for k in range(1, 4):
            j = self.pm.joints[self.pm.getJointId(f"rw_joint{k}")]
            x[j.idx_q : j.idx_q + 2] = [np.cos(row[f"rw_q{k}"]), np.sin(row[f"rw_q{k}"])]
        pin.forwardKinematics(self.pm, self.pd, x)
        placed = {}  # link name -> [(geometry, transform)]
        for name, objs in self.links.items():
            placed[name] = []
            for o in objs:
                M = self.pd.oMi[o.parentJoint] * o.placement  # placement: in the joint's frame
                placed[name].append((o.geometry, coal.Transform3s(M.rotation, M.translation)))
        out = {}
        for a, b in self.pairs:
            if a in placed and b in placed:
                out[(a, b)] = min(
                    self._dist(g1, t1, g2, t2) for g1, t1 in placed[a] for g2, t2 in placed[b]
                )
        tq = np.array([row["target_qw"], row["target_qx"], row["target_qy"], row["target_qz"]])
        Rt = pin.Quaternion(tq[0], tq[1], tq[2], tq[3]).toRotationMatrix()
        T = coal.Transform3s(Rt, np.array([row["target_x"], row["target_y"], row["target_z"]]))
        for name in self.links:
            if name == "base":
                continue
            for part, fixture, bvh in self.target:
                if fixture and name in FIXTURE_EXEMPT:
                    continue
                out[(name, f"target/{part}")] = min(
                    self._dist(g, tf, bvh, T) for g, tf in placed[name]
                )
        return out

    @staticmethod
    def _dist(g1, t1, g2, t2) -> float:
        if coal.collide(g1, t1, g2, t2, coal.CollisionRequest(), coal.CollisionResult()):
            return -1.0  # meshes intersect
        res = coal.DistanceResult()
        coal.distance(g1, t1, g2, t2, coal.DistanceRequest(), res)
        return float(res.min_distance)


def _rows(path):
    import csv

    with open(path) as fh:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def outside_min_clearance(path, scenario, every: int = 2, urdf=None):
    """(least distance [m], pair, t [s]) over every other row of the exported CSV ``path``:
    on the project's meshes, or on the collision elements of the description ``urdf``."""
    from dmc.model import DEFAULT_URDF

    check = MeshCheck(urdf or DEFAULT_URDF, scenario.target_body, collision=urdf is not None)
    best = (np.inf, None, None)
    for row in _rows(path)[::every]:
        for pair, d in check.clearances(row).items():
            if d < best[0]:
                best = (d, pair, row["t"])
    return best


def assert_flyable_from_csv(model, res, path, urdf=None):
    """The plan ``res``, checked from its exported CSV ``path`` alone: coal on the project's
    meshes (or on the collision elements of the description ``urdf``), placed by Pinocchio,
    keeps the clearance (less 1 mm); the end effector at t_f from the joint angles and the
    fixed centre of mass is on the grasp point; the limits (7), (8) hold."""
    from dmc.export import save_plan

    s = res.scenario
    d, pair, t = outside_min_clearance(save_plan(path, res), s, urdf=urdf)
    assert d >= s.clearance - 1e-3, (d, pair, t)
    tr = res.trajectory
    assert np.linalg.norm(end_effector_at_t_f(model, tr) - np.asarray(s.target)) < 1e-3
    assert within_joint_limits(model, tr.q_arm)
    assert np.abs(tr.tau_rw).max() <= s.tau_max * (1 + 1e-6)


def test_plans_pass_an_outside_mesh_check(paper_plans, model, tmp_path):
    """The paper's scenario in C1-C4 with the default 5 cm clearance: coal on the meshes,
    placed by Pinocchio from the exported CSV, finds no contact and at least the margin
    (less 1 mm) between every pair that may not touch."""
    from dmc.export import save_plan

    for case, res in paper_plans.items():
        path = save_plan(tmp_path / f"{case}.csv", res)
        d, pair, t = outside_min_clearance(path, res.scenario)
        assert d >= res.scenario.clearance - 1e-3, (case, d, pair, t)
        # the planner's own reading (exact capsules) agrees that the margin is kept
        assert res.metrics.min_clearance_m >= res.scenario.clearance - 5e-4
        # and its per-sample column is the least distance over every pair at each sample
        tr = res.trajectory
        cm = collision_model(model, res.scenario.target_body)
        r_g0 = dmc_kinematics(model, np.asarray(res.scenario.q0_arm)).r_g_rel
        D = signed_distances(
            cm, model, tr.q_arm, matrix_from_wxyz(tr.target_wxyz), tr.target_pos, r_g0
        )
        np.testing.assert_allclose(tr.min_clearance, D.min(axis=1), atol=1e-12)


def test_a_live_preview_stops_early_and_still_passes_the_outside_checks(
    model, paper_plans, tmp_path
):
    """The dashboard's live re-planning (``until_feasible``): a warm start a few mm away (the
    last plan's x and Hessian factor, as the dashboard's worker passes them) stops at the first
    iterate that keeps every constraint, before the full re-solve would, and what it returns
    is flyable: eqs. (5)-(8) from its trajectory, the meshes apart by the margin."""
    from dmc.export import save_plan
    from dmc.planner.solve import PREVIEW_MESSAGE

    base = paper_plans["C2"]
    s = base.scenario.with_(target=(1.803, -1.798, 1.698))
    warm = base.warm_start
    full = plan(model, s, warm_start=warm, fallback=False)
    prev = plan(model, s, warm_start=warm, fallback=False, maxiter=10, until_feasible=True)
    assert prev.report.message == PREVIEW_MESSAGE
    assert prev.report.iterations < full.report.iterations
    tr = prev.trajectory
    assert np.linalg.norm(tr.ee_pos[-1] - np.array(s.target)) < 1e-3
    assert np.linalg.norm(tr.ee_vel[-1] - np.array(s.v_final)) < 1e-4
    assert np.all(tr.q_arm >= model.q_lower[:7]) and np.all(tr.q_arm <= model.q_upper[:7])
    assert np.abs(tr.tau_rw).max() <= s.tau_max * (1 + 1e-9)
    d, pair, t = outside_min_clearance(save_plan(tmp_path / "preview.csv", prev), s)
    assert d >= s.clearance - 1e-3, (d, pair, t)


def test_blind_plan_cuts_through_the_base_and_the_flyable_one_goes_around(model, tmp_path):
    """The paper's own plan (shape-blind) sinks the arm into the chaser's body; the same
    request with the clearance is planned around it (outside mesh check on both)."""
    from dmc.export import save_plan

    s = PAPER_SCENARIO.with_(case="C1")
    blind = plan(model, s.with_(avoid_collisions=False))
    d_blind, pair, _ = outside_min_clearance(save_plan(tmp_path / "b.csv", blind), s)
    assert d_blind < 0 and "base" in pair
    assert blind.metrics.min_clearance_m < -0.03  # the planner measures it too
    flyable = plan(model, s)
    d, _, _ = outside_min_clearance(save_plan(tmp_path / "f.csv", flyable), s)
    assert d >= s.clearance - 1e-3


def test_grasp_point_inside_the_chaser_is_refused_before_solving(model):
    with pytest.raises(InfeasiblePlanError, match=r"inside the chaser's body by 0\.44") as e:
        plan(model, PAPER_SCENARIO.with_(target=(0.3, -0.5, 0.9)))
    assert e.value.constraint == "collision" and e.value.report is None
    with pytest.raises(InfeasiblePlanError, match="from the chaser's body") as e:
        plan(model, PAPER_SCENARIO.with_(target=(1.37, -0.5, 0.9)))
    assert e.value.constraint == "collision"


def test_start_inside_the_clearance_is_refused(model):
    with pytest.raises(InfeasiblePlanError, match=r"at t = 0 s .* already") as e:
        plan(model, PAPER_SCENARIO.with_(clearance=0.2))
    assert e.value.constraint == "collision"


def test_a_target_part_in_the_way_is_planned_around(model, tmp_path):
    """An antenna on the target, across the shape-blind route: the blind plan runs the gripper
    into it, the flyable plan goes around (outside mesh check)."""
    from dmc.export import save_plan
    from dmc.target import TargetBody

    antenna = {"type": "box", "size": [0.15, 0.15, 0.02], "xyz": [-0.007, -0.269, 0.144]}
    body = TargetBody.from_list([*DEFAULT_TARGET_BODY.to_list(), dict(antenna, name="antenna")])
    s = PAPER_SCENARIO.with_(case="C1", target_body=body)
    blind = plan(model, s.with_(avoid_collisions=False))
    d_blind, pair, _ = outside_min_clearance(save_plan(tmp_path / "b.csv", blind), s)
    assert d_blind < 0 and pair[1] == "target/antenna"
    res = plan(model, s)
    d, pair, t = outside_min_clearance(save_plan(tmp_path / "f.csv", res), s, every=1)
    assert d >= s.clearance - 1e-3, (d, pair, t)
    assert res.metrics.path_length_m > blind.metrics.path_length_m


def test_speed_limits_from_the_urdf_hold(model, tmp_path):
    """A chaser whose joints and wheels are slower (URDF <limit velocity>) than the default
    chaser's plan moves them: the plans keep every rate within its limit."""
    from dmc import ChaserModel
    from dmc.model import DEFAULT_URDF

    s = PAPER_SCENARIO.with_(tau_max=1.0, t_f=40.0)
    text = DEFAULT_URDF.read_text().replace('velocity="0.2"', 'velocity="0.011"')
    text = text.replace('velocity="600"', 'velocity="28"')
    path = tmp_path / "slow.urdf"
    path.write_text(text)  # its meshes are not next to it: drawn from the shapes
    slow = ChaserModel.from_urdf(path)
    assert np.all(slow.dq_max[slow.arm] == 0.011) and np.all(slow.dq_max[slow.wheels] == 28)
    fast = plan(model, s.with_(case="C1"))
    assert fast.metrics.max_abs_arm_rate_radps > 0.011  # both limits bind
    assert fast.metrics.max_abs_wheel_rate_radps > 30
    for case in ("C1", "C4"):
        res = plan(slow, s.with_(case=case))
        assert np.abs(res.trajectory.dq_arm).max() <= 0.011
        assert np.abs(res.trajectory.dq_rw).max() <= 28


def test_pruned_dense_check_finds_the_brute_force_minimum(model, rng):
    """The dense check skips (interval, pair) combinations by a bound on how far each body can
    have moved; on random motions (apart, grazing and through the bodies, the target spinning
    or still) its least distance, pair and time equal the minimum over every pair at every
    sample; its least distance at each anchor (the output samples, which the trajectory's
    clearance column takes) equals the minimum over every pair there."""
    from conftest import random_arm
    from dmc.collision import dense_least_clearance, least_clearance
    from dmc.rotations import exp_so3

    cm = collision_model(model, DEFAULT_TARGET_BODY)
    r_g0 = dmc_kinematics(model, np.asarray(PAPER_SCENARIO.q0_arm)).r_g_rel
    R0, p0 = target_pose(np.asarray(PAPER_SCENARIO.target))
    t = np.linspace(0.0, 20.0, 201)
    kinds = set()
    for k in range(12):
        # a smooth random motion through four configurations: anywhere (mostly through some
        # body), or near the clear start (apart, grazing)
        knots = random_arm(rng, model, 4)
        if k % 2 == 0:
            knots = np.asarray(PAPER_SCENARIO.q0_arm) + rng.uniform(-0.15, 0.15, (4, 7)) * (k / 6)
        tau = np.linspace(0.0, 3.0, len(t))
        i = np.minimum(tau.astype(int), 2)
        s = (tau - i) ** 2 * (3 - 2 * (tau - i))
        q = knots[i] + s[:, None] * (knots[i + 1] - knots[i])
        spin = rng.normal(size=3) * (0.02 if k % 2 else 0.0)
        R_t = np.stack([exp_so3(spin * tk) @ R0 for tk in t])
        p_t = np.broadcast_to(p0, (len(t), 3)) + (rng.normal(size=3) * 0.3 if k % 3 == 0 else 0)
        D = signed_distances(cm, model, q, R_t, p_t, r_g0)
        full = least_clearance(cm, t, D)
        fast = dense_least_clearance(cm, model, t, q, R_t, p_t, r_g0, 10)
        assert fast.min_m == full.min_m
        np.testing.assert_array_equal(fast.at_anchors, D[::10].min(axis=1))
        assert (fast.pair, fast.t_s) == (full.pair, full.t_s)
        kinds.add("through" if full.min_m < 0 else "apart")
    assert kinds == {"through", "apart"}


def test_distances_below_a_threshold_match_brute_force(model, rng):
    """``distances_below`` skips (sample, pair) combinations that the bodies' motion since the
    nearest anchor cannot bring below the threshold: on random motions (apart, grazing and
    through the bodies) every distance below the threshold is there, exactly, and every one
    it leaves out (+inf) is above it."""
    from conftest import random_arm
    from dmc.collision import distances_below

    cm = collision_model(model, DEFAULT_TARGET_BODY)
    r_g0 = dmc_kinematics(model, np.asarray(PAPER_SCENARIO.q0_arm)).r_g_rel
    R0, p0 = target_pose(np.asarray(PAPER_SCENARIO.target))
    t = np.linspace(0.0, 20.0, 103)  # 102 intervals: the last stride is shorter
    skipped = 0
    for k in range(8):
        knots = random_arm(rng, model, 4)
        if k % 2 == 0:
            knots = np.asarray(PAPER_SCENARIO.q0_arm) + rng.uniform(-0.2, 0.2, (4, 7))
        tau = np.linspace(0.0, 3.0, len(t))
        i = np.minimum(tau.astype(int), 2)
        s = (tau - i) ** 2 * (3 - 2 * (tau - i))
        q = knots[i] + s[:, None] * (knots[i + 1] - knots[i])
        R_t, p_t = np.broadcast_to(R0, (len(t), 3, 3)), np.broadcast_to(p0, (len(t), 3))
        full = signed_distances(cm, model, q, R_t, p_t, r_g0)
        for thr, stride in ((0.1, 10), (0.3, 4), (-0.01, 7)):
            D = distances_below(cm, model, q, R_t, p_t, r_g0, thr, stride)
            kept = np.isfinite(D)
            np.testing.assert_array_equal(D[kept], full[kept])
            assert np.all(full[~kept] > thr)
            skipped += int((~kept).sum())
    assert skipped > 0


@pytest.mark.parametrize("case", ("C1", "C4"))
def test_screening_prefilter_keeps_every_near_item(model, case, rng):
    """The optimizer's clearance items are picked with the exact model as a prefilter (a sphere
    stands out of its capsule by at most CHAIN_INFLATION); they equal those of every sphere
    pair evaluated at every sample, on the guess and on perturbed motions. Each sphere pair's
    parent is the exact pair of the capsule it covers."""
    from dmc.planner.problem import build_problem
    from dmc.planner.screening import SCREEN_M, SCREEN_SAMPLES, screen_items

    prob = build_problem(model, PAPER_SCENARIO.with_(case=case))
    ch, ex = prob.chains, prob.collision
    for k in range(ch.n_pairs):
        assert ex.pair_bodies[ch.pair_parent[k]] == ch.pair_bodies[k]
        assert ex.pair_parts[ch.pair_parent[k]] == ch.pair_parts[k]
    for x in (prob.x0, prob.x0 + 0.05 * rng.normal(size=prob.x0.shape)):
        D = prob.chain_distances(prob.q_opt(x), prob.t_opt)
        near = D < prob.scenario.clearance + SCREEN_M
        wide = near.copy()
        for s in range(1, SCREEN_SAMPLES + 1):
            wide[s:] |= near[:-s]
            wide[:-s] |= near[s:]
        wide[0] = False
        assert np.array_equal(screen_items(prob, x), np.argwhere(wide))


def test_a_motion_that_runs_into_an_unconstrained_pair_is_screened_again(model):
    """``items_run_into``: the paper's C2 start passes through the chaser's body. Computed
    here from every sphere pair at every sample: the items within the screen (widened), and
    those short of the clearance. With half of the near items constrained, and none of those
    short of it, the items returned are every near item; with every near item constrained
    there is nothing to add (None)."""
    from dmc.planner.problem import build_problem
    from dmc.planner.screening import SCREEN_SAMPLES, items_run_into

    prob = build_problem(model, PAPER_SCENARIO.with_(case="C2"))
    x = prob.x0
    D = prob.chain_distances(prob.q_opt(x), prob.t_opt)  # (samples, pairs), every pair
    near = D < prob.scenario.clearance + prob.screen_m
    wide = near.copy()
    for s in range(1, SCREEN_SAMPLES + 1):
        wide[s:] |= near[:-s]
        wide[:-s] |= near[s:]
    wide[0] = False
    every = np.argwhere(wide)
    assert np.array_equal(prob.active_items, every)  # the start's own screen
    into = np.argwhere(D < prob.scenario.clearance)
    assert len(into)  # the straight start runs into the body
    held = every[::2]  # half of them, and not one of those it runs into
    held = held[~(held[:, None, :] == into[None, :, :]).all(-1).any(1)]
    prob.active_items = np.ascontiguousarray(held)
    items = items_run_into(prob, x)
    assert items is not None and np.array_equal(items, every)
    prob.active_items = every
    assert items_run_into(prob, x) is None


def test_a_cold_run_that_runs_into_a_pair_goes_on_with_it_constrained(variant_models, monkeypatch):
    """short_arm_tilted's own C2 from the straight start: near feasibility its motion runs
    into pairs the start's screen did not hold; the run goes on from that iterate with them
    constrained (SCREEN_AT) instead of converging through them and climbing out in a second
    run (measured: 36 iterations instead of 34 + 36, the same 1.43 m path). The plan keeps
    the clearance, checked by the exact shapes at the converged motion's dense samples."""
    import importlib

    from dmc.chaser_variants import VARIANTS, variant_scenario

    solve_module = importlib.import_module("dmc.planner.solve")
    found: list = []
    real = solve_module.items_run_into

    def spy(prob, x):
        out = real(prob, x)
        found.append(out is not None)
        return out

    monkeypatch.setattr(solve_module, "items_run_into", spy)
    v = next(v for v in VARIANTS if v.name == "short_arm_tilted")
    model = variant_models[v.name]
    res = plan(model, variant_scenario(model, v.q0_deg).with_(case="C2"))
    assert True in found  # a run screened near feasibility ran into pairs there
    assert res.metrics.min_clearance_m >= res.scenario.clearance - 5e-4
    assert res.metrics.final_position_error_m < 1e-3


@pytest.mark.parametrize("screen_m", (0.1, 0.0))
def test_the_clear_reach_search_keeps_every_pair_apart(model, screen_m, monkeypatch):
    """The reaching configuration the guess heads to keeps the clearance on every pair, by the
    exact shapes (the search constrains the sphere chains, and each try only the pairs near
    where it starts): at the paper's grasp point, whose plain inverse kinematics puts link4
    in the base, and with no room to spare (a screen of 0 m: each try starts by constraining
    only the pairs already below the margin, and the pairs it then brings below are added in
    further rounds). Checked on the exact capsules and boxes, and the end effector at the
    grasp point from the joint angles and the fixed centre of mass."""
    from types import SimpleNamespace

    import dmc.planner.guess as guess
    from dmc.planner.problem import build_problem

    monkeypatch.setattr(guess, "REACH_SCREEN_M", screen_m)
    s = PAPER_SCENARIO.with_(case="C1")
    prob = build_problem(model, s)
    plain = guess.reach_configuration(
        model, np.asarray(s.q0_arm), np.asarray(s.target), tuple(range(7))
    ).q_arm
    R_t, p_t = prob.target_R, prob.target_p
    cm = collision_model(model, s.target_body)
    assert signed_distances(cm, model, plain, R_t, p_t, prob.r_g0).min() < 0  # in the base
    q = prob.q_reach
    assert signed_distances(cm, model, q, R_t, p_t, prob.r_g0).min() >= s.clearance - 1e-6
    ends = SimpleNamespace(q_arm=np.vstack([s.q0_arm, q]), q_rw=np.zeros((2, 3)))
    assert np.linalg.norm(end_effector_at_t_f(model, ends) - np.asarray(s.target)) < 1e-4


def test_c4_plans_near_the_limit_of_the_clearance_where_it_answered_no_plan(model, tmp_path):
    """C4 near the paper's grasp point, (1.8189, -1.7341, 1.6678) m, final velocity (6.9, 7.3,
    -1.2) mm/s, 6.5 cm clearance: every start had ended 1.6-3.5 mm short of the grasp point
    with link6 near the target, and the answer was "no plan" (22.8 s; C1 likewise, 14.5 s),
    though with 6.4 cm C1 plans a motion that keeps 6.83 cm on the exact shapes: the
    optimizer's sphere chains ask up to CHAIN_INFLATION more than the shapes need. With the
    clearance kept on the exact shapes only, C4 plans; checked from the CSV with coal on the
    meshes."""
    from dmc.planner.chain import TIGHT

    s = PAPER_SCENARIO.with_(
        case="C4", target=(1.8189, -1.7341, 1.6678), v_final=(6.9e-3, 7.3e-3, -1.2e-3),
        clearance=0.065,
    )  # fmt: skip
    res = plan(model, s)
    assert f"by {TIGHT}" in res.report.message
    assert_flyable_from_csv(model, res, tmp_path / "c4.csv")


def test_a_request_the_spheres_leave_without_a_plan_is_planned_on_the_exact_shapes(
    variant_models, tmp_path
):
    """corner_mount's C2 2.0 cm from its own grasp point: from the case's initial guess, the
    flyable C1 plan's path and the guess with the wider screen the runs end with no plan.
    With the clearance kept on the exact shapes only (the optimizer's sphere chains, which
    stand out of them by up to CHAIN_INFLATION, given that much less), from the closest
    iterate so far, it plans (measured: 2.2 s in all). Such requests move when the planner
    changes (this one is a draw of ``bench_geometries.py --nearby 11 --seed 11``, its
    coordinates to the last bit: rounded to 1e-6 m, the flyable path's start plans it): the
    paper's C2 at (1.7851, -1.7904, 1.6878) was one until the sphere chains were made tighter
    (2 mm instead of 5 mm), short_arm_tilted's (0.5197, -1.2745, 2.1693) until a cold run's
    motion was screened again near feasibility. The plan, checked from the exported CSV
    alone: coal on the description's own collision elements, placed by Pinocchio, keeps the
    margin (less 1 mm); the end effector at t_f from the joint angles and the fixed centre
    of mass; the limits (7), (8)."""
    from dmc.chaser_variants import VARIANTS, variant_scenario
    from dmc.planner.chain import TIGHT

    v = next(v for v in VARIANTS if v.name == "corner_mount")
    model = variant_models[v.name]
    target = (3.22432158378016, -0.9221855766359007, 2.2684952925393262)
    s = variant_scenario(model, v.q0_deg).with_(case="C2", target=target)
    res = plan(model, s)
    assert f"by {TIGHT}, from the closest plan so far (none found from the case's initial" in (
        res.report.message
    )
    assert_flyable_from_csv(model, res, tmp_path / "exact_shapes.csv", urdf=model.urdf_path)


def test_a_request_on_another_grid_is_planned_from_the_default_grids_plan(model, tmp_path):
    """The paper's C2 with 24 knots instead of 8: from the case's initial guess and the flyable
    C1 plan's path the runs end with no plan (measured: "no plan" after every start, 52 s); the
    8-knot plan of the same request, its wheel-rate profiles refit onto the 24 knots, starts
    0.1 mm from the grasp point and plans it (28 iterations; 1.87 m against the 8-knot plan's
    1.93 m). The plan, checked from the exported CSV alone: coal on the project's meshes,
    placed by Pinocchio, keeps the margin (less 1 mm); the end effector at t_f from the joint
    angles and the fixed centre of mass; the limits (7), (8)."""
    from dmc.planner.chain import DEFAULT_GRID

    s = PAPER_SCENARIO.with_(case="C2", n_knots=24)
    res = plan(model, s)
    assert f"by {DEFAULT_GRID} (none found from the case's initial guess" in res.report.message
    assert_flyable_from_csv(model, res, tmp_path / "knots24.csv")


def test_a_request_the_other_starts_miss_is_planned_with_a_wider_screen(variant_models, tmp_path):
    """short_arm_tilted's C2 4.0 cm from its own grasp point: from the case's initial guess and
    from the flyable C1 plan's path the run ends with no plan; constraining from the start
    every pair that comes within 10 cm plans it (1.2 s in all, measured; the request of this
    test moves when the optimizer changes: (0.515, -1.315, 2.153) was one until the sphere
    chains were made tighter, (0.5066, -1.2970, 2.1682) until the Hessian's changes for flat
    valleys, where the other starts had wandered into pairs they were not constraining,
    (0.5165, -1.2604, 2.1712) until a cold run's motion was screened again near feasibility). The
    plan, checked from the exported CSV alone: coal on the description's own collision
    elements, placed by Pinocchio, keeps the margin (less 1 mm); the end effector at t_f from
    the joint angles and the fixed centre of mass; the limits (7), (8)."""
    from dmc.chaser_variants import VARIANTS, variant_scenario
    from dmc.planner.chain import WIDE

    v = next(v for v in VARIANTS if v.name == "short_arm_tilted")
    model = variant_models[v.name]
    s = variant_scenario(model, v.q0_deg).with_(case="C2", target=(0.5044, -1.3158, 2.2084))
    res = plan(model, s)
    assert f"by {WIDE} (none found from the case's initial guess" in res.report.message
    assert_flyable_from_csv(model, res, tmp_path / "wide.csv", urdf=model.urdf_path)


def test_an_attempt_that_breaks_several_constraints_is_refused_naming_each(model, tmp_path):
    """The answer for an attempt that breaks several constraints names every one, each with
    its own remedy, none said to be enough (a remedy for one alone, "raise the torque limit",
    may give no plan). The attempt: the paper's C4 initial guess with its rates multiplied by
    the first of 3-6 that takes a joint past its limit (the guess follows the flyable C1
    plan's path, which moves with the planner: tripled was enough until the sphere chains
    were made tighter). What it breaks is found from the exported CSV alone: the wheel torque
    from the wheel rates' differences, the joint limits, coal on the project's meshes placed
    by Pinocchio, the end effector at t_f from the joint angles and the fixed centre of mass,
    the CSV's final end-effector velocity."""
    from dmc.export import save_plan
    from dmc.metrics import plan_metrics
    from dmc.planner.acceptance import check_feasible, dense_clearance
    from dmc.planner.problem import build_problem
    from dmc.planner.solve import PlanResult, SolverReport

    s = PAPER_SCENARIO.with_(case="C4")
    prob = build_problem(model, s)
    for factor in (3.0, 4.0, 5.0, 6.0):
        x = factor * prob.x0
        dense = dense_clearance(prob, x)
        traj = prob.trajectory(x, dense.at_anchors)
        if not within_joint_limits(model, traj.q_arm, tol=1e-3):
            break
    metrics = plan_metrics(model, s, traj, dense)
    report = SolverReport(False, 9, "Iteration limit reached", 1, 1, 1, 0.0, 0.0, 0.0, False)
    with pytest.raises(InfeasiblePlanError) as exc:
        check_feasible(prob, traj, metrics, report, x)
    err = exc.value

    attempt = PlanResult(s, traj, metrics, report, x, prob.pivots, prob.x0, None, None)
    rows = _rows(save_plan(tmp_path / "attempt.csv", attempt))
    t = np.array([r["t"] for r in rows])
    dq_rw = np.array([[r[f"rw_dq{i}"] for i in (1, 2, 3)] for r in rows])
    q_arm = np.array([[r[f"arm_q{i}"] for i in range(1, 8)] for r in rows])
    tau = np.abs(model.wheel_spin_inertia * np.diff(dq_rw, axis=0) / np.diff(t)[:, None]).max()
    d, _, _ = outside_min_clearance(tmp_path / "attempt.csv", s)
    miss = float(np.linalg.norm(end_effector_at_t_f(model, traj) - np.asarray(s.target)))
    v_miss = float(
        np.linalg.norm([rows[-1][f"ee_v{a}"] - v for a, v in zip("xyz", s.v_final, strict=True)])
    )
    outside = {  # broken by the outside checks, each well beyond its tolerance
        "wheel_torque": tau > 1.01 * s.tau_max,
        "joint_limits": not within_joint_limits(model, q_arm, tol=1e-3),
        "collision": d < s.clearance - 1e-2,
        "reach": miss > 1e-2,
        "final_velocity": v_miss > 1e-3,
    }
    assert all(outside.values()), outside
    assert err.broken == tuple(outside)  # all, in the order of the checks
    assert err.constraint == "wheel_torque"  # the first of them
    text = str(err)
    assert text.startswith("the closest plan found breaks 5 constraints: the wheel torque")
    assert "(raise the limit or the final time)" in text and "too low" not in text
    assert "(move the grasp point, lower the clearance or try another case)" in text
    assert "mm from the target" in text and "misses the requested one" in text
