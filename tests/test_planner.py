"""Planned trajectories meet eqs. (5)-(8), keep the base still (momentum summed link by link
from finite-differenced poses), and the cases have their defining properties."""

from __future__ import annotations

import re

import numpy as np
import pytest

from conftest import end_effector_at_t_f, within_joint_limits
from dmc import (
    PAPER_SCENARIO,
    InfeasiblePlanError,
    InputError,
    build_problem,
    plan,
)
from dmc.kinematics import center_of_mass, link_poses
from dmc.momentum import base_velocity, dmc_kinematics, momentum_matrices
from dmc.rollout import rollout_wheel_rates
from dmc.rotations import log_so3

CASES = ("C1", "C2", "C3", "C4")


@pytest.mark.parametrize("case", CASES)
def test_constraints_met(paper_plans, model, case):
    res = paper_plans[case]
    tr, s = res.trajectory, res.scenario
    assert np.linalg.norm(tr.ee_pos[-1] - np.array(s.target)) < 1e-3  # eq. (5)
    assert np.linalg.norm(tr.ee_vel[-1] - np.array(s.v_final)) < 1e-4  # eq. (6)
    assert np.all(tr.q_arm >= model.q_lower[:7]) and np.all(tr.q_arm <= model.q_upper[:7])
    assert np.abs(tr.tau_rw).max() <= s.tau_max * (1 + 1e-9)  # eq. (8)
    np.testing.assert_array_equal(tr.dq_arm[0], 0)  # starts at rest
    np.testing.assert_array_equal(tr.tau_rw[0], 0)


def _finer(model, res):
    """The plan's motion (the same rate profiles x) sampled 4x finer than its output grid, so
    that differences and quadratures of it are accurate for brisk flyable plans too."""
    fine = build_problem(model, res.scenario.with_(n_samples=401), warm_start=res.x)
    return fine.trajectory(res.x)


@pytest.mark.parametrize("case", CASES)
def test_momentum_from_finite_differenced_link_poses_is_zero(paper_plans, model, case):
    """Σ m v and Σ I ω + m c × v over all links, velocities by central differences of the
    sampled link poses (wheels: base rotation plus the differenced wheel angle). The plan is
    sampled 4x finer than its output grid (the same rate profiles, x), so that the central
    differences are accurate for the brisk flyable plans too."""
    tr = _finer(model, paper_plans[case])
    q = np.hstack([tr.q_arm, np.zeros_like(tr.q_rw)])
    poses = link_poses(model, q, None, tr.base_pos)
    dt, mid = tr.dt, slice(1, -1)
    v = (poses.com[2:] - poses.com[:-2]) / (2 * dt)
    w = log_so3(poses.R[2:] @ np.swapaxes(poses.R[:-2], -1, -2)) / (2 * dt)
    spin = (tr.q_rw[2:] - tr.q_rw[:-2]) / (2 * dt)
    for k, b in enumerate(model.wheel_bodies):
        w[:, b] += poses.joint_axis[mid][:, 7 + k] * spin[:, k : k + 1]
    R = poses.R[mid]
    I_w = R @ model.inertia @ np.swapaxes(R, -1, -2)
    Lb = np.einsum("nbij,nbj->nbi", I_w, w) + model.mass[:, None] * np.cross(poses.com[mid], v)
    P = (model.mass[:, None] * v).sum(1)
    L = Lb.sum(1)
    L_wheels = Lb[:, list(model.wheel_bodies)].sum(1)
    scale = np.abs(L_wheels).max()
    assert scale > 0.5  # the wheels really hold momentum (N m s) ...
    assert np.abs(L).max() < 1e-3 * scale  # ... and the arm holds the opposite
    assert np.abs(P).max() < 1e-9


@pytest.mark.parametrize("case", CASES)
def test_centre_of_mass_fixed_and_base_level(paper_plans, model, case):
    res = paper_plans[case]
    tr = _finer(model, res)
    # base translation of eq. (1): integrate v_b (P = 0, ω_b = 0) and compare with the samples
    q = np.hstack([tr.q_arm, tr.q_rw])
    dq = np.hstack([tr.dq_arm, tr.dq_rw])
    v_b = base_velocity(momentum_matrices(model, q), np.zeros((tr.n, 3)), dq, model)
    integrated = np.concatenate(
        [np.zeros((1, 3)), np.cumsum(0.5 * (v_b[1:] + v_b[:-1]) * tr.dt, axis=0)]
    )
    np.testing.assert_allclose(tr.base_pos, integrated, atol=5e-5)
    com = center_of_mass(model, link_poses(model, q, None, tr.base_pos))
    np.testing.assert_allclose(com - com[0], 0, atol=1e-12)
    np.testing.assert_array_equal(tr.base_wxyz, np.tile([1.0, 0, 0, 0], (tr.n, 1)))
    assert res.metrics.max_base_attitude_deviation_rad < 1e-6


def test_c3_moves_exactly_three_joints(paper_plans):
    res = paper_plans["C3"]
    moving = np.abs(res.trajectory.dq_arm).max(axis=0) > 0
    assert moving.sum() == 3
    assert tuple(np.flatnonzero(moving)) == res.pivots


def test_c2_arm_rates_are_least_norm(paper_plans, model):
    tr = paper_plans["C2"].trajectory
    K = dmc_kinematics(model, tr.q_arm)
    for i in range(0, tr.n, 7):
        ref = np.linalg.lstsq(K.Ht_bm[i], -K.Ht_br[i] @ tr.dq_rw[i], rcond=None)[0]
        np.testing.assert_allclose(tr.dq_arm[i], ref, atol=1e-10)


def test_similar_path_lengths_near_the_straight_line(model):
    """Table 2 (planned as the paper does, blind to the shapes): the three cases' paths are
    within a few percent of each other, and no path is (beyond quadrature error) shorter than
    the straight segment from start to target."""
    blind = {
        c: plan(model, PAPER_SCENARIO.with_(case=c, avoid_collisions=False))
        for c in ("C1", "C2", "C3")
    }
    paths = [blind[c].metrics.path_length_m for c in ("C1", "C2", "C3")]
    assert (max(paths) - min(paths)) / min(paths) < 0.03
    tr = blind["C1"].trajectory
    straight = np.linalg.norm(tr.ee_pos[-1] - tr.ee_pos[0])
    assert min(paths) > straight * (1 - 1e-3)


def _reference_rollout(model, res, substeps: int):
    """The plain-Python RK4 of dmc.rollout (section 4.1) for a plan's wheel-rate profile, with
    ``substeps`` steps per output interval, at the output samples."""
    prob = build_problem(model, res.scenario)
    (u_fn,) = prob.rate_functions(res.x)
    t = res.trajectory.t
    fine = np.linspace(t[0], t[-1], (len(t) - 1) * substeps + 1)
    ref = rollout_wheel_rates(
        model,
        fine,
        np.array(res.scenario.q0_arm),
        np.zeros(3),
        u_fn,
        "basic" if res.scenario.case == "C3" else "pinv",
        None,
        res.pivots,
    )
    return ref.q_arm[::substeps], ref.ee_pos[::substeps]


def test_compiled_rollout_matches_section_4_1_reference(paper_plans, model):
    """The planner's trajectory equals the plain-Python RK4 of dmc.rollout for the same
    wheel-rate profile (the same steps per output interval as the planner's decoding)."""
    for case in ("C2", "C3"):
        res = paper_plans[case]
        q, ee = _reference_rollout(model, res, build_problem(model, res.scenario).substeps)
        np.testing.assert_allclose(res.trajectory.q_arm, q, atol=1e-12)
        np.testing.assert_allclose(res.trajectory.ee_pos, ee, atol=1e-12)


def test_the_exported_motion_is_converged(paper_plans, model):
    """The trajectory a plan exports is the motion eq. (3) gives its wheel rates, not an
    artefact of the integration: a 4x finer independent RK4 agrees to 1e-5 rad and 0.01 mm,
    and the grasp point is reached within the tolerance in that motion too. (The optimizer's
    own grid is coarser: on the paper's C2 its 100 steps are 3e-4 rad off.)"""
    for case in ("C2", "C3"):
        res = paper_plans[case]
        q, ee = _reference_rollout(model, res, 40)
        assert np.abs(res.trajectory.q_arm - q).max() < 1e-5
        assert np.linalg.norm(res.trajectory.ee_pos - ee, axis=1).max() < 1e-5
        assert np.linalg.norm(ee[-1] - np.asarray(res.scenario.target)) < 1e-3


@pytest.mark.parametrize("case", ("C1", "C2", "C3", "C4"))
def test_problem_is_inspectable_and_gradients_exact(model, case):
    prob = build_problem(model, PAPER_SCENARIO.with_(case=case, n_knots=5))
    x = prob.x0 + 0.01 * np.random.default_rng(1).normal(size=prob.nx)
    ev = prob.evaluate(x, jacobian=True)
    assert ev.eq.shape == (6,)
    assert ev.d_eq.shape == (6, prob.nx) and ev.d_ineq.shape == (len(ev.ineq), prob.nx)
    _check_gradients(prob, x, ev, max(1, prob.nx // 5), ineq=True)


def _check_gradients(prob, x, ev, stride: int, ineq: bool) -> None:
    """``ev``'s derivatives (of the objective, the equality rows and, with ``ineq``, the
    inequality rows) at x against central differences in every ``stride``-th entry of x."""
    h = 1e-6
    for k in range(0, prob.nx, stride):
        e = np.zeros(prob.nx)
        e[k] = h
        hi, lo = prob.evaluate(x + e), prob.evaluate(x - e)
        fd_obj = (hi.objective - lo.objective) / (2 * h)
        assert ev.d_objective[k] == pytest.approx(fd_obj, rel=1e-5, abs=1e-9)
        np.testing.assert_allclose(ev.d_eq[:, k], (hi.eq - lo.eq) / (2 * h), rtol=1e-5, atol=1e-7)
        if ineq:
            np.testing.assert_allclose(
                ev.d_ineq[:, k], (hi.ineq - lo.ineq) / (2 * h), rtol=1e-5, atol=1e-7
            )


@pytest.mark.parametrize("case", ("C1", "C4"))
def test_capture_rows_gradients_are_exact(model, case):
    """With a spinning target and the orientation matched, the rows of the gripper's axis and
    rate at t_f join eq. (5), (6): their derivatives (for C4 through the rollout's
    sensitivities and the arm rates' chain rule at t_f) against central differences."""
    s = PAPER_SCENARIO.with_(
        case=case, n_knots=5, target_spin=(0.0, 0.01, 0.03), match_orientation=True
    )
    prob = build_problem(model, s)
    x = prob.x0 + 0.01 * np.random.default_rng(3).normal(size=prob.nx)
    ev = prob.evaluate(x, jacobian=True)
    assert len(ev.eq) > 6
    _check_gradients(prob, x, ev, max(1, prob.nx // 7), ineq=False)


@pytest.mark.parametrize("case", ("C2", "C3", "C4"))
def test_rollout_sensitivities_match_finite_differences(model, case):
    """The RK4 sensitivities dφ_m/dx that the wheel cases' gradients are built from, against
    central differences of the plain rollout (angles at every sample, every 4th entry of x).
    The kinematics both rollouts keep from their nodes are those of the angles there."""
    from dmc._derivative_kernels import kinematics_jac_batch
    from dmc.dmc_maps import arm_rates_from_wheels
    from dmc.momentum import dmc_kinematics, kernel_constants

    prob = build_problem(model, PAPER_SCENARIO.with_(case=case, n_knots=5))
    x = prob.x0 + 0.01 * np.random.default_rng(2).normal(size=prob.nx)
    q, S, *at_nodes = prob._rollout_sens(prob.full(x), prob._blocks(prob.full(x)))
    np.testing.assert_allclose(q, prob.q_opt(x), atol=1e-12)
    ref = kinematics_jac_batch(np.ascontiguousarray(q), *kernel_constants(model)[1:])
    for got, want in zip(at_nodes, ref, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)
    q_plain, K, dq_plain, stages = prob._rollout([C[None] for C in prob._blocks(x)], prob.t_opt)
    K_ref = dmc_kinematics(model, q_plain[0])
    # the stage angles it keeps (where eq. (3) is differentiated) include the nodes'
    np.testing.assert_array_equal(stages[0, ::4], q_plain[0])
    for got, want in zip(K, K_ref, strict=True):
        np.testing.assert_allclose(got[0], want, rtol=1e-12, atol=1e-14)
    # the arm rates it keeps from its nodes (the last one included) are eq. (3) there
    blocks, B_t = prob._blocks(x), prob._basis_at(prob.t_opt)[0]
    z = B_t @ blocks[1] if case == "C4" else None
    rates = arm_rates_from_wheels(
        K_ref.Ht_bm, K_ref.Ht_br, B_t @ blocks[0], prob.inverse, z, prob.pivots
    )
    np.testing.assert_allclose(dq_plain[0], rates, rtol=1e-10, atol=1e-14)
    # ... and each step's second stage is RK4's: φ_k + h/2 φ̇_m(t_k)
    half = np.diff(prob.t_opt)[:, None] / 2
    np.testing.assert_allclose(stages[0, 1::4], q_plain[0][:-1] + half * rates[:-1], atol=1e-12)
    h = 1e-6
    for k in range(0, prob.nx, 4):
        e = np.zeros(prob.nx)
        e[k] = h
        fd = (prob.q_opt(x + e) - prob.q_opt(x - e)) / (2 * h)
        np.testing.assert_allclose(S[:, :, k], fd, rtol=1e-5, atol=1e-8)


def test_warm_start_resolves_a_nearby_target(model, paper_plans):
    """A 2.8 cm move of the paper's C2: from the last plan's x and quasi-Newton Hessian (what
    the dashboard, the sweep and the benchmarks pass) the re-solve takes no more iterations
    than the cold solve; from its x alone (the identity's first steps are as long as a cold
    start's, measured 63-100 iterations) it still lands on the moved grasp point."""
    base = paper_plans["C2"]
    moved = base.scenario.with_(target=(1.82, -1.79, 1.69))
    res = plan(model, moved, warm_start=base.warm_start)
    assert res.report.warm_started and res.hessian0 is not None
    assert res.metrics.final_position_error_m < 1e-3
    assert res.report.iterations <= base.report.iterations + 5
    bare = plan(model, moved, warm_start=base.x)
    assert bare.report.warm_started and bare.hessian0 is None
    assert bare.metrics.final_position_error_m < 1e-3


def test_a_run_that_leaves_the_constraints_returns_its_best_feasible_iterate(
    model, paper_plans, monkeypatch
):
    """SLSQP can pass a feasible iterate and end, at its iteration limit, off the constraints
    (seen with C2 after a small move): the plan is the shortest feasible iterate, not "no
    plan". Here SLSQP is replaced by a stand-in that visits the paper's C1 optimum and then
    returns a point far off the target."""
    import importlib

    from dmc.planner.sqp import SqpResult

    solve_mod = importlib.import_module("dmc.planner.solve")  # the module, not the function

    good = paper_plans["C1"]

    def stand_in(fun, grad, eq, ineq, x0, bounds, maxiter, ftol, callback=None, **_):
        callback(good.x.copy())  # an iterate that keeps every constraint
        bad = good.x * 0.5  # stops halfway: the end effector far from the grasp point
        callback(bad)
        return SqpResult(bad, fun(bad), 2, 2, 2, 9, "Iteration limit reached", False, None)

    monkeypatch.setattr(solve_mod, "run_sqp", stand_in)
    prob = build_problem(model, good.scenario)
    res = solve_mod.solve(prob)
    np.testing.assert_array_equal(res.x, good.x)
    assert solve_mod.FALLBACK_MESSAGE in res.report.message
    assert np.linalg.norm(res.trajectory.ee_pos[-1] - np.array(good.scenario.target)) < 1e-3


def test_unreachable_target(model):
    with pytest.raises(InfeasiblePlanError, match="out of reach") as exc:
        plan(model, PAPER_SCENARIO.with_(target=(5.0, -5.0, 5.0)))
    assert exc.value.constraint == "reach"
    assert exc.value.violation > 3.0


def test_a_grasp_point_out_of_reach_comes_with_one_within_reach(variant_models):
    """short_arm_tilted does not reach the paper's grasp point: the refusal names the closest
    point and a grasp point 0.1 m from it toward the end effector's start, where C1 plans
    (checked on the plan's end effector, from its joint angles by forward kinematics)."""
    from dmc.planner.guess import REACH_INSET_M

    model = variant_models["short_arm_tilted"]
    with pytest.raises(InfeasiblePlanError, match="out of reach") as exc:
        plan(model, PAPER_SCENARIO.with_(case="C1"))
    sug = exc.value.suggested_target
    assert sug is not None and str(list(sug)) in str(exc.value)
    closest = np.array(
        [float(v) for v in str(exc.value).split(", at [")[1].split("]")[0].split(",")]
    )  # as the message names it, to 1 mm
    assert np.linalg.norm(np.array(sug) - closest) == pytest.approx(REACH_INSET_M, abs=2e-3)
    res = plan(model, PAPER_SCENARIO.with_(case="C1", target=sug))
    assert np.linalg.norm(end_effector_at_t_f(model, res.trajectory) - np.array(sug)) < 1e-3
    with pytest.raises(InfeasiblePlanError) as inside:  # not a reach refusal: no suggestion
        plan(variant_models["package"], PAPER_SCENARIO.with_(target=(0.3, -0.5, 0.9)))
    assert inside.value.constraint == "collision" and inside.value.suggested_target is None


def test_torque_limit_too_low(model):
    """A hundredth of the paper's torque limit: the closest plan found keeps the wheels at
    (or just over) the limit and still ends far from the grasp point; the answer names the
    torque limit with its remedy, whichever start came closest, and lists the rest it
    breaks."""
    with pytest.raises(InfeasiblePlanError) as exc:
        plan(model, PAPER_SCENARIO.with_(tau_max=0.002))
    assert "reach" in exc.value.broken
    text = str(exc.value)
    assert re.search(
        r"the wheel torque reaches \S+ N m, over its limit|the wheels are at their torque "
        r"limit for \d+% of the motion",
        text,
    )
    assert "raise the limit or the final time" in text
    assert exc.value.report is not None and exc.value.report.iterations > 0


@pytest.mark.parametrize(
    ("changes", "field", "text"),
    [
        ({"target": (float("nan"), 0.0, 1.0)}, "target", "finite"),
        ({"target": (1.0, 2.0)}, "target", "expected 3 numbers"),
        ({"v_final": (0.5, 0.0, 0.0)}, "v_final", "allowed range"),
        ({"tau_max": -0.1}, "tau_max", r"allowed range \[0.0001, 5.0\]"),
        ({"t_f": float("inf")}, "t_f", "finite"),
        ({"case": "C7"}, "case", "not one of"),
        ({"n_samples": 3}, "n_samples", "integer in"),
        ({"q0_arm": (0.0,) * 4 + (3.1,) + (0.0,) * 2}, "q0_arm", "arm_joint5"),
    ],
)
def test_bad_inputs_name_the_field(model, changes, field, text):
    with pytest.raises(InputError, match=text) as exc:
        build_problem(model, PAPER_SCENARIO.with_(**changes))
    assert exc.value.field == field


def test_a_detour_finds_the_plan_the_straight_route_misses(variant_models):
    """C2 on long_arm 1.3 cm from its own grasp point: from the straight joint path the run
    ends with no plan; before calling the request infeasible, ``plan`` tries the joint path of
    the flyable C1 plan, which detours, and finds a plan that keeps every limit. (Measured
    with one BLAS thread, as ``plan`` runs: C2's long runs are sensitive to the last bits of
    their start. Such requests move when the optimizer changes: short_arm_tilted's (0.5187,
    -1.3009, 2.1588) was one until the sphere chains were made tighter, with which the
    straight start plans it; short_arm_tilted's own grasp point until runs whose consistent
    QPs creep restored feasibility; corner_mount's (3.225, -0.959, 2.268) until the Hessian's
    changes for flat valleys, with which no start plans it; long_arm's own grasp point until
    the line search's second-order correction let the straight start plan it; the paper's
    chaser had one 19 cm from its grasp point until feasibility restoration.)"""
    from dmc import InfeasiblePlanError
    from dmc.chaser_variants import VARIANTS, variant_scenario
    from dmc.planner.problem import build_problem
    from dmc.planner.solve import one_blas_thread, solve

    v = next(v for v in VARIANTS if v.name == "long_arm")
    model = variant_models[v.name]
    s = variant_scenario(model, v.q0_deg).with_(case="C2", target=(-1.5227, -2.9386, 2.7423))
    with pytest.raises(InfeasiblePlanError):
        one_blas_thread(lambda: solve(build_problem(model, s, start="straight")))()
    res = plan(model, s)
    flyable = one_blas_thread(lambda: build_problem(model, s, start="flyable").x0)()
    np.testing.assert_allclose(res.x0, flyable, rtol=1e-9, atol=1e-12)  # planned on the detour
    m = res.metrics
    assert m.final_position_error_m < 1e-3 and m.max_abs_tau_Nm <= s.tau_max * (1 + 1e-6)
    assert m.final_velocity_error_mps < 1e-4
    assert m.min_clearance_m >= s.clearance - 5e-4
    assert m.max_base_attitude_deviation_rad < 1e-9
    assert within_joint_limits(model, res.trajectory.q_arm)


@pytest.mark.parametrize("case", ("C2", "C4"))
def test_a_start_that_falls_back_to_the_straight_path_is_solved_once(model, case, monkeypatch):
    """When C1's run from its own start finds no plan, the flyable C1 plan's path is not there
    and its start falls back to the straight joint path: C4's own start (C3's too), or C2's
    other one. ``plan`` then solves that path once, not twice, and its answer says that C1
    found no path to follow. (Seen: C4 near the paper's grasp point, (1.8189, -1.7341, 1.6678)
    m with a final velocity of (6.9, 7.3, -1.2) mm/s, where C1 plans only from a perturbed
    start, solved the straight path twice before "no plan".) Every run here fails, so that
    ``plan`` goes through all its starts; each must differ from the others in its x0, its
    clearance screen, its clearance margin or its optimizer."""
    import sys

    from dmc.planner.chain import NO_FLYABLE
    from dmc.planner.solve import SolverReport, one_blas_thread

    problem_module = sys.modules["dmc.planner.problem"]
    chain_module = sys.modules["dmc.planner.chain"]
    monkeypatch.setattr(problem_module, "flyable_path", lambda prob: None)  # C1 finds none
    runs = []
    report = SolverReport(
        False, 4, "Inequality constraints incompatible", 1, 1, 1, 0.0, 1.0, 0.01, False
    )

    def failing(prob, t_start=None, optimizer="sqp", **kw):
        runs.append((prob.x0.tobytes(), prob.screen_m, prob.clearance_pad, optimizer))
        raise InfeasiblePlanError("reach", 0.01, "the end effector ends 10 mm from it", report)

    monkeypatch.setattr(chain_module, "solve", failing)
    with pytest.raises(InfeasiblePlanError) as err:
        plan(model, PAPER_SCENARIO.with_(case=case))
    assert len(runs) == len(set(runs)), "a start was solved twice"
    assert NO_FLYABLE in str(err.value)
    s = PAPER_SCENARIO.with_(case=case)
    straight = one_blas_thread(lambda: build_problem(model, s, start="straight").x0)()
    assert runs[0][0] == straight.tobytes()  # the case's start, or its fallback
    # that one, the wider screen, the exact shapes' margin (from the case's start: these
    # failures carry no iterate), four perturbed draws
    assert len(runs) == 7


def test_no_plan_names_what_the_closest_start_breaks(model, monkeypatch):
    """When every start fails, the answer is that of the start whose last iterate came closest
    to a plan: the fewest constraints broken, then the smallest violation of its rows, not the
    first start's. (Seen: C4 on corner_mount, 8.6 cm clearance, whose first start ended with
    joint 7 307 deg past its limit and four more constraints broken, while the others ended
    ~2 cm from the grasp point, as C1's and C2's every start did.) Here the runs are replaced:
    the case's start breaks three constraints, the second perturbed draw one, by 2 mm, the
    other starts two; the answer names the second draw's, carries its x, and lists every
    start tried."""
    import sys

    from dmc.planner.chain import PERTURBED
    from dmc.planner.solve import SolverReport

    chain_module = sys.modules["dmc.planner.chain"]
    runs = []

    def report(violation):
        return SolverReport(False, 4, "Inequality constraints", 9, 9, 9, 0.0, 1.0, violation, False)

    def failing(prob, t_start=None, optimizer="sqp", **kw):
        k = len(runs)
        runs.append(prob.x0.copy())
        if k == 0:  # the case's own start: far off
            broken, v, what = (
                ("joint_limits", "joint_velocity", "reach"),
                5.4,
                "joint 7 off by 307 deg",
            )
        elif k == 6:  # the second perturbed draw (after C1's run, the wider screen, the two
            # on the exact shapes' margin and the first draw)
            broken, v, what = ("reach",), 0.002, "the end effector ends 2.0 mm from the target"
        else:
            broken, v, what = ("reach", "final_velocity"), 0.02, "ends 20 mm off, too fast"
        raise InfeasiblePlanError(broken[0], v, what, report(v), prob.x0.copy(), broken)

    monkeypatch.setattr(chain_module, "solve", failing)
    with pytest.raises(InfeasiblePlanError) as err:
        plan(model, PAPER_SCENARIO.with_(case="C2"))
    e = err.value
    # the case's start, C1's for the flyable path, wide, the exact shapes' margin from the
    # closest iterate (the case's start's own, the closest so far) and from the case's start,
    # 4 draws
    assert len(runs) == 9
    assert e.constraint == "reach" and e.broken == ("reach",) and e.violation == 0.002
    assert str(e).startswith("the end effector ends 2.0 mm from the target (starts tried: ")
    assert f"the closest plan is from {PERTURBED} (draw 2 of 4)" in str(e)
    assert "the case's initial guess perturbed (4 draws)" in str(e)
    np.testing.assert_array_equal(e.x, runs[6])
    assert e.report.max_violation == 0.002


@pytest.mark.parametrize("case", ("C1", "C4"))
def test_a_solution_regridded_keeps_its_rate_profiles(model, case, rng):
    """``regridded``: onto the same knots (another number of samples) x is unchanged; onto
    three times as many knots every rate profile is the same to within the fit, at 4x the
    output samples too, not only at those it was fit on."""
    from dmc.planner.starts import regridded

    s = PAPER_SCENARIO.with_(case=case)
    src = build_problem(model, s)
    x = src.x0 + 0.3 * rng.normal(size=src.nx) * np.abs(src.x0).max()
    same = build_problem(model, s.with_(n_samples=151), start="straight")
    np.testing.assert_allclose(regridded(src, x, same), x, rtol=1e-9, atol=1e-12)
    fine = build_problem(model, s.with_(n_knots=24), start="straight")
    y = regridded(src, x, fine)
    t = np.linspace(0.0, s.t_f, 401)
    for f, g in zip(src.rate_functions(x), fine.rate_functions(y), strict=True):
        a, b = np.array([f(tk) for tk in t]), np.array([g(tk) for tk in t])
        assert np.abs(a - b).max() <= 2e-3 * np.abs(a).max()  # measured: 5e-4 to 8e-4


def test_a_warm_start_that_leads_nowhere_is_continued_through_the_halfway_point(variant_models):
    """corner_mount, shape-blind C2: from the plan at its own grasp point (0.94 m), the grasp
    point moved by 1.9 cm crosses a crease past which that plan's kind of motion stops
    reaching it. The warm start alone finds no plan in the iterations ``plan`` gives it (it
    ends 10 mm off; measured: the cold starts plan a 3.85 m path); ``plan`` then, before the
    cold starts, goes through the grasp point halfway from where the previous plan ends, and
    plans the request from there (converged, 2.81 m): a plan that keeps every constraint."""
    from dmc import InfeasiblePlanError
    from dmc.chaser_variants import VARIANTS, variant_scenario
    from dmc.planner.chain import WARM_MAXITER

    v = next(v for v in VARIANTS if v.name == "corner_mount")
    model = variant_models[v.name]
    s = variant_scenario(model, v.q0_deg).with_(case="C2", avoid_collisions=False)
    first = plan(model, s)
    moved = s.with_(target=(3.2297778226637246, -0.9357203017458706, 2.2743917891703807))
    with pytest.raises(InfeasiblePlanError):
        plan(model, moved, warm_start=first.warm_start, fallback=False, maxiter=WARM_MAXITER)
    res = plan(model, moved, warm_start=first.warm_start)
    assert "halfway" in res.report.message
    m = res.metrics
    assert m.final_position_error_m < 1e-3 and m.final_velocity_error_mps < 1e-4
    assert m.max_abs_tau_Nm <= s.tau_max * (1 + 1e-6)
    assert m.max_base_attitude_deviation_rad < 1e-9
    assert within_joint_limits(model, res.trajectory.q_arm)
    p_ee = end_effector_at_t_f(model, res.trajectory)
    assert np.linalg.norm(p_ee - np.asarray(moved.target)) < 1e-3


def test_a_no_plan_answer_says_how_near_the_clearest_reach_comes(model, monkeypatch):
    """The paper's grasp point with 7 cm clearance (the start keeps 7.2 cm): no configuration
    that reaches it keeps the clearance in the search, and the optimizer starts from the
    plain inverse kinematics (measured: every start of C1 then ends 3.5 mm short, 9.6 s). The
    "no plan" answer says how near the clearest reaching configuration found comes, and
    that number means what it says: with the clearance a millimetre below it, the search
    finds a configuration that reaches the grasp point and keeps it on the exact shapes."""
    import sys

    from dmc import InfeasiblePlanError
    from dmc.planner.guess import dmc_position

    s = PAPER_SCENARIO.with_(case="C1", clearance=0.07)
    assert not build_problem(model, PAPER_SCENARIO.with_(case="C1")).reach_blocked
    assert build_problem(model, s).reach_blocked

    def failing(prob, t_start=None, **kw):  # every start: no plan, without solving
        raise InfeasiblePlanError("reach", 0.0035, "the end effector ends 3.5 mm from the target")

    monkeypatch.setattr(sys.modules["dmc.planner.chain"], "solve", failing)
    with pytest.raises(InfeasiblePlanError) as err:
        plan(model, s)
    found = re.search(
        r"; no arm configuration that reaches the grasp point and keeps the clearance was found "
        r"\(searched from 9 starts\): in the clearest one found, (\S+) and (\S+) come within "
        r"([0-9.]+) m of each other \(clearance 0.07 m\); move the grasp point or lower the "
        r"clearance \(starts tried: ",
        str(err.value),
    )
    assert found is not None, str(err.value)
    least = float(found.group(3))
    assert 0.05 < least < 0.07  # measured: link6 and target, 0.068 m
    lower = s.with_(clearance=least - 1e-3)
    prob = build_problem(model, lower)
    assert not prob.reach_blocked
    q0 = np.asarray(s.q0_arm)
    assert np.linalg.norm(dmc_position(model, prob.q_reach, q0) - np.asarray(s.target)) < 1e-4
    assert prob.distances(prob.q_reach, s.t_f).min() >= lower.clearance - 1e-6


def test_an_infeasible_answer_says_which_starts_were_tried(model):
    s = PAPER_SCENARIO.with_(case="C2", target=(1.767, -1.563, 1.899))
    from dmc import InfeasiblePlanError

    with pytest.raises(
        InfeasiblePlanError,
        match="starts tried: the case's initial guess, the joint path of the flyable C1 plan, "
        "the case's initial guess with the clearance screened 10 cm wide, "
        "the clearance kept on the exact shapes only, "
        r"the case's initial guess perturbed \(4 draws\); the closest plan is from",
    ):
        plan(model, s)


def test_scipys_slsqp_plans_through_solve(model):
    """``solve(optimizer="scipy-slsqp")``: the same problem through SciPy's own SLSQP (no longer
    one of ``plan``'s starts: see ``OPTIMIZERS``) plans the paper's C1, and its plan passes
    every check; SciPy gives no Hessian to carry."""
    from dmc.planner.solve import solve

    s = PAPER_SCENARIO.with_(case="C1")
    res = solve(build_problem(model, s), optimizer="scipy-slsqp")
    assert res.metrics.final_position_error_m < 1e-3
    assert res.metrics.min_clearance_m >= s.clearance - 5e-4
    assert res.metrics.max_base_attitude_deviation_rad < 1e-9
    assert res.hessian is None


def _pivot_reaches(m, s, piv):
    """Arm angles (7,) that put the end effector on s.target with only the joints ``piv``
    moving from s.q0_arm: least squares from a 3 x 3 x 3 grid of starts within the limits."""
    import itertools

    from scipy.optimize import least_squares

    q0 = np.asarray(s.q0_arm)
    r_g0 = dmc_kinematics(m, q0).r_g_rel
    lo, hi = m.q_lower[m.arm][piv], m.q_upper[m.arm][piv]

    def full(z):
        q = q0.copy()
        q[piv] = z
        return q

    def res(z):
        return dmc_kinematics(m, full(z)).ee_position(r_g0) - np.asarray(s.target)

    out = []
    for frac in itertools.product((0.1, 0.5, 0.9), repeat=3):
        sol = least_squares(res, lo + np.array(frac) * (hi - lo), bounds=(lo, hi), xtol=1e-14)
        if np.linalg.norm(sol.fun) < 1e-6:
            out.append(full(sol.x))
    return out


def test_c3_across_a_singular_configuration_is_refused(variant_models):
    """On the short tilted arm, every configuration of C3's three joints that reaches its
    grasp point has the determinant of their columns of H̃_bm (eq. 3's basic solution) of the
    other sign than at the start, so no motion of those joints gets there without passing a
    configuration where the basic solution turns them without bound (earlier versions
    returned a plan whose coarse RK4 stepped over it). Checked independently: the reaching
    configurations found by least squares from a grid of starts, and the determinant from the
    link-by-link momentum matrices. The planner refuses at once and names the cause; C4, one
    of the cases it points to, plans the same request."""
    from dmc.chaser_variants import VARIANTS, variant_scenario

    v = next(v for v in VARIANTS if v.name == "short_arm_tilted")
    m = variant_models[v.name]
    s = variant_scenario(m, v.q0_deg)
    with pytest.raises(InfeasiblePlanError) as info:
        plan(m, s.with_(case="C3"))
    assert info.value.constraint == "singularity" and "use C1, C2 or C4" in str(info.value)

    q0 = np.asarray(s.q0_arm)
    H0 = momentum_matrices(m, np.concatenate([q0, np.zeros(3)])).Ht_bm
    piv = [0, 1, 2]  # the QR pivots of H̃_bm(q0) on this arm (the message names joints 1-3)
    assert "joints [1, 2, 3]" in str(info.value)
    signs = []
    for q in _pivot_reaches(m, s, piv):
        H = momentum_matrices(m, np.concatenate([q, np.zeros(3)])).Ht_bm
        signs.append(np.sign(np.linalg.det(H[:, piv]) * np.linalg.det(H0[:, piv])))
    assert signs and all(sg < 0 for sg in signs), signs
    assert plan(m, s.with_(case="C4")).metrics.final_position_error_m < 1e-3


def test_c3_whose_every_grasp_configuration_breaks_the_clearance_is_refused(variant_models):
    """On the long arm, C3 moves joints 1, 2 and 4; every configuration of theirs that reaches
    its grasp point brings the gripper within 3.5 cm of the target's body at t_f, and a motion
    of those joints must end in one of them (isolated solutions), so no plan keeps the 5 cm.
    The planner refuses before solving (it used to search for 7 s and answer "iteration limit
    reached"), naming the bodies; checked independently: the reaching configurations found by
    least squares from a grid of 27 starts, and the exact shapes' distances there. C4, one of
    the cases it points to, plans the same request."""
    from dmc.chaser_variants import VARIANTS, variant_scenario
    from dmc.collision import collision_model, signed_distances
    from dmc.target import target_pose

    v = next(v for v in VARIANTS if v.name == "long_arm")
    m = variant_models[v.name]
    s = variant_scenario(m, v.q0_deg).with_(case="C3")
    with pytest.raises(InfeasiblePlanError) as info:
        plan(m, s)
    e = info.value
    assert e.constraint == "collision" and e.report is None  # refused before solving
    assert "joints [1, 2, 4]" in str(e) and "end_effector and target" in str(e)
    assert "use C1, C2 or C4" in str(e)

    cm = collision_model(m, s.target_body)
    R_t, p_t = target_pose(np.asarray(s.target))
    r_g0 = dmc_kinematics(m, np.asarray(s.q0_arm)).r_g_rel
    least = [
        float(signed_distances(cm, m, q, R_t, p_t, r_g0).min())
        for q in _pivot_reaches(m, s, [0, 1, 3])
    ]
    assert least and max(least) < s.clearance - 0.01, least
    assert plan(m, s.with_(case="C4")).metrics.min_clearance_m >= s.clearance - 5e-4


@pytest.mark.parametrize(
    "case, n_samples, target, remedy",
    [
        ("C3", 11, (1.787, -1.827, 1.693), "final state corrected by the converged motion"),
        ("C2", 26, PAPER_SCENARIO.target, "re-solved on 200 RK4 steps"),
    ],
)
def test_a_plan_on_too_coarse_a_grid_is_solved_again(model, case, n_samples, target, remedy):
    """On a coarse optimizer grid (n_samples - 1 RK4 steps) a plan can keep every constraint
    on that grid but not in the motion eq. (3) really gives its wheel rates. C3 on 10 steps,
    3 cm from the paper's grasp point, misses it by 1.2 mm in that motion, with the arm
    angles close to it: the optimizer's final-state rows are corrected by the difference and
    solved again (the paper's own grasp point was such a request until the Hessian's changes
    for flat valleys, ``dmc.planner.sqp.SKIP_NEGATIVE_CURVATURE``, let C3 converge on its
    coarse grid). C2 on 25 steps is off: it is solved again on a finer grid. Either way, what
    comes back is the converged motion: an independent RK4 (dmc.rollout) on 4000 steps agrees
    to 1e-6 rad and reaches the grasp point within 1 mm, inside the joint limits and the
    speed limits."""
    s = PAPER_SCENARIO.with_(case=case, n_samples=n_samples, target=target)
    res = plan(model, s)
    assert remedy in res.report.message
    prob = build_problem(model, s)
    (u_fn,) = prob.rate_functions(res.x)
    k = 4000 // (n_samples - 1)  # 4000 RK4 steps in all: 20 per step of the finest grid tried
    t = np.linspace(0.0, s.t_f, (n_samples - 1) * k + 1)
    inverse = "basic" if case == "C3" else "pinv"
    ref = rollout_wheel_rates(
        model, t, np.array(s.q0_arm), np.zeros(3), u_fn, inverse, None, res.pivots
    )
    assert np.abs(res.trajectory.q_arm - ref.q_arm[::k]).max() < 1e-6
    assert np.linalg.norm(ref.ee_pos[-1] - np.asarray(s.target)) < 1e-3
    assert within_joint_limits(model, ref.q_arm, tol=1e-9)
    assert np.abs(ref.dq_arm).max() <= model.dq_max[model.arm].max() * (1 + 1e-5)


def test_c3_keeps_clear_of_a_singular_configuration_on_its_way(variant_models):
    """On the corner-mounted arm, C3's grasp point at (2.958, 0.577, 1.607) m is reached by its
    three joints on the start's side of the basic solution's singular configurations, but
    earlier versions' plan came within 0.1 % of one or crossed it (its determinant, relative
    to the start, in the converged motion). With the determinant constrained at the
    optimizer's samples the plan goes around: an independent 4x finer RK4 (dmc.rollout)
    agrees with it to 1e-6 rad and reaches the grasp point within 1 mm, the determinant from
    the link-by-link momentum matrices keeps its sign all the way, and the joints keep their
    speed limits."""
    from dmc.chaser_variants import VARIANTS

    v = next(v for v in VARIANTS if v.name == "corner_mount")
    m = variant_models[v.name]
    q0 = np.radians(np.asarray(v.q0_deg, dtype=float))
    s = PAPER_SCENARIO.with_(
        case="C3", q0_arm=tuple(float(a) for a in q0), target=(2.958, 0.5774, 1.6069)
    )
    res = plan(m, s)
    (u_fn,) = build_problem(m, s).rate_functions(res.x)
    t = np.linspace(0.0, s.t_f, 4001)  # 40 steps per output interval
    ref = rollout_wheel_rates(m, t, q0, np.zeros(3), u_fn, "basic", None, res.pivots)
    assert np.abs(res.trajectory.q_arm - ref.q_arm[::40]).max() < 1e-6
    assert np.linalg.norm(ref.ee_pos[-1] - np.asarray(s.target)) < 1e-3
    piv = list(res.pivots)
    Q = np.hstack([ref.q_arm, np.zeros((len(t), 3))])
    det = np.linalg.det(momentum_matrices(m, Q).Ht_bm[:, :, piv])
    assert np.all(det / det[0] > 0)
    assert np.abs(ref.dq_arm).max() <= m.dq_max[m.arm].max() * (1 + 1e-5)


def test_the_optimizer_counts_each_final_state_row_converged_at_a_tenth_of_its_tolerance(model):
    """``Problem.row_units`` times ftol, in SI units, is a tenth of the acceptance tolerance
    of each final-state row: eq. (5)'s position, eq. (6)'s velocity and, when the orientation
    is matched, the gripper's turn rate (its axis rows are unitless); the other rows keep 1."""
    from dmc.capture import ANG_RATE_TOL
    from dmc.planner.acceptance import POS_TOL, VEL_TOL
    from dmc.planner.problem import ANG_SCALE, VEL_SCALE
    from dmc.planner.solve import FTOL

    for s in (
        PAPER_SCENARIO.with_(case="C2"),
        PAPER_SCENARIO.with_(case="C1", match_orientation=True),
    ):
        prob = build_problem(model, s)
        ev = prob.evaluate(prob.x0)
        units = prob.row_units(len(ev.eq), len(ev.ineq))
        n_eq = len(ev.eq)
        assert units.shape == (n_eq + len(ev.ineq),)
        np.testing.assert_allclose(units[:3] * FTOL, POS_TOL / 10)
        np.testing.assert_allclose(units[3:6] * FTOL / VEL_SCALE, VEL_TOL / 10)
        if s.match_orientation:
            assert n_eq == 11
            np.testing.assert_array_equal(units[6:8], 1.0)
            np.testing.assert_allclose(units[8:11] * FTOL / ANG_SCALE, ANG_RATE_TOL / 10)
        else:
            assert n_eq == 6
        np.testing.assert_array_equal(units[n_eq:], 1.0)


def test_a_variant_scenario_for_a_case_is_one_that_case_plans(variant_models):
    """``variant_scenario(..., case=...)`` gives the first grasp point 0.7 m from the start
    that the case plans: C3's three joints reach one on corner_mount (its plan keeps the
    clearance and reaches the grasp point, measured on the plan), none on long_arm (refused
    with the case named)."""
    from dmc import DmcError
    from dmc.chaser_variants import MORE_DIRECTIONS, VARIANTS, variant_scenario
    from dmc.planner.guess import dmc_position

    v = {v.name: v for v in VARIANTS}
    m = variant_models["corner_mount"]
    s = variant_scenario(m, v["corner_mount"].q0_deg, case="C3", directions=MORE_DIRECTIONS)
    q0 = np.asarray(s.q0_arm)
    assert np.linalg.norm(np.asarray(s.target) - dmc_position(m, q0, q0)) == pytest.approx(
        0.7, abs=1e-3
    )
    res = plan(m, s)
    assert res.pivots is not None and len(res.pivots) == 3
    assert res.metrics.final_position_error_m < 1e-3
    assert res.metrics.min_clearance_m >= s.clearance - 5e-4
    with pytest.raises(DmcError, match="that C3 plans"):
        variant_scenario(
            variant_models["long_arm"], v["long_arm"].q0_deg, case="C3", directions=MORE_DIRECTIONS
        )


def test_a_generated_chaser_follows_the_contract_and_plans_from_its_clear_start():
    """``random_variant`` draws a chaser unlike the package's (what ``bench_geometries.py
    --random`` benchmarks): its description follows the contract (read by ``ChaserModel``), its
    arm is mounted where the draw says, and ``clear_start`` gives a start whose exact shapes
    keep the clearance and a grasp point 0.7 m away that C1 plans. The plan: the end effector
    at t_f from the joint angles and the fixed centre of mass, and the centre of mass of every
    link, placed by the plan's base positions, still."""
    from dmc import ChaserModel
    from dmc.chaser_variants import clear_start, random_variant, variant_urdf
    from dmc.collision import collision_model, signed_distances
    from dmc.planner.guess import dmc_position
    from dmc.target import target_pose

    rng = np.random.default_rng(3)
    v = random_variant(rng, "generated")
    assert -0.5 <= v.mount_xyz[0] <= 0.6 and -0.6 <= v.mount_xyz[1] <= 0.4
    assert all(0.7 <= k <= 1.3 for k in v.scale) and len(v.axes) == 2
    m = ChaserModel.from_urdf_text(variant_urdf(v), "generated.urdf")
    j1 = m.joint_names.index("arm_joint1")
    np.testing.assert_allclose(m.p_parent_joint[j1], v.mount_xyz, atol=1e-12)
    found = clear_start(m, v, rng, tries=3)
    assert found is not None
    q0_deg, s = found
    q0 = np.radians(q0_deg)
    np.testing.assert_allclose(s.q0_arm, q0)
    assert np.linalg.norm(np.asarray(s.target) - dmc_position(m, q0, q0)) == pytest.approx(
        0.7, abs=1e-3
    )
    R_t, p_t = target_pose(np.asarray(s.target))
    r_g0 = dmc_kinematics(m, q0).r_g_rel
    cm = collision_model(m, s.target_body)
    assert signed_distances(cm, m, q0, R_t, p_t, r_g0).min() >= s.clearance
    res = plan(m, s)
    p_ee = end_effector_at_t_f(m, res.trajectory)
    assert np.linalg.norm(p_ee - np.asarray(s.target)) < 1e-3
    traj = res.trajectory
    com = center_of_mass(m, link_poses(m, np.hstack([traj.q_arm, traj.q_rw]), None, traj.base_pos))
    assert np.abs(com - com[0]).max() < 1e-9


def test_spline_design_matrices_are_the_basis_and_its_integral_for_each_knot_vector():
    """RateBasis.design (kept across problems): B(t) sums to 1 (a clamped B-spline basis),
    A(t) is B's integral (trapezoid on a grid 100x finer), and two bases with the same t_f and
    number of knots but other knot vectors get their own matrices, read-only."""
    from dmc.planner.profiles import RateBasis

    a = RateBasis.make(100.0, 8)
    b = RateBasis(100.0, 8, np.concatenate([[0.0] * 3, [0, 10, 20, 50, 70, 100], [100.0] * 3]))
    t = np.linspace(0.0, 100.0, 101)
    fine = np.linspace(0.0, 100.0, 10_001)
    for basis in (a, b):
        B, A = basis.design(t)
        np.testing.assert_allclose(B.sum(axis=1), 1.0, atol=1e-12)
        Bf = basis.design(fine)[0]
        integral = np.concatenate(
            [np.zeros((1, 8)), np.cumsum((Bf[1:] + Bf[:-1]) / 2 * np.diff(fine)[:, None], axis=0)]
        )
        np.testing.assert_allclose(A, integral[::100], atol=1e-5)
        assert not B.flags.writeable and not A.flags.writeable
        assert basis.design(t)[0] is B  # kept
    assert np.abs(a.design(t)[0] - b.design(t)[0]).max() > 0.1
