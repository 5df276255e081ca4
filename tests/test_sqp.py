"""The planner's SQP (``dmc.planner.sqp``: SLSQP's method with DAQP for the QP subproblems):
the solutions of SciPy's SLSQP and the first-order optimality conditions checked on their
own, the relaxed QP of an inconsistent linearization, the quasi-Newton Hessian carried from
one run to the next, and the planner's warm starts built on it."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linprog, minimize

from dmc.planner import sqp


def _rosenbrock():
    """Rosenbrock's function in any number of variables and its gradient."""

    def f(x):
        return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2))

    def g(x):
        d = np.zeros_like(x)
        d[:-1] = -400.0 * x[:-1] * (x[1:] - x[:-1] ** 2) - 2.0 * (1 - x[:-1])
        d[1:] += 200.0 * (x[1:] - x[:-1] ** 2)
        return d

    return f, g


def _problem():
    """A small nonlinear programme: Rosenbrock in 4 variables on a ball, one equality."""
    f, g = _rosenbrock()
    eq = (lambda x: np.array([x[0] + 2.0 * x[3] - 1.0]), lambda x: np.array([[1.0, 0, 0, 2.0]]))
    ineq = (lambda x: np.array([2.0 - x @ x]), lambda x: -2.0 * x[None, :])
    return f, g, eq, ineq


def _scipy(f, g, eq, ineq, x0, bounds):
    return minimize(
        f,
        x0,
        jac=g,
        method="SLSQP",
        bounds=bounds,
        constraints=[
            {"type": "eq", "fun": eq[0], "jac": eq[1]},
            {"type": "ineq", "fun": ineq[0], "jac": ineq[1]},
        ],
        options={"maxiter": 200, "ftol": 1e-12},
    )


def _kkt_residual(g, eq, ineq, x, bounds, tol=1e-6):
    """The least |∇f - Σ λ ∇c| over multipliers with the signs KKT asks for (equalities
    free, binding inequalities and bounds >= 0), found by a linear programme of its own."""
    rows = [eq[1](x)]
    free = [True] * len(rows[0])
    c = ineq[0](x)
    rows.append(ineq[1](x)[np.abs(c) < tol])
    free += [False] * int(np.sum(np.abs(c) < tol))
    for j, (lo, hi) in enumerate(bounds):
        e = np.eye(len(x))[j]
        if lo is not None and abs(x[j] - lo) < tol:
            rows.append(e[None]), free.append(False)
        if hi is not None and abs(x[j] - hi) < tol:
            rows.append(-e[None]), free.append(False)
    G = np.vstack(rows).T  # (n, k): ∇f = G λ
    k, n = G.shape[1], len(x)
    # min Σ |r| with r = ∇f - G λ: variables λ (k), r+ (n), r- (n)
    cost = np.concatenate([np.zeros(k), np.ones(2 * n)])
    A_eq = np.hstack([G, np.eye(n), -np.eye(n)])
    lam_bounds = [(None, None) if fr else (0, None) for fr in free]
    lp = linprog(cost, A_eq=A_eq, b_eq=g(x), bounds=lam_bounds + [(0, None)] * (2 * n))
    assert lp.success
    return float(lp.fun)


def test_it_solves_what_scipys_slsqp_solves_and_meets_the_kkt_conditions():
    f, g, eq, ineq = _problem()
    x0 = np.array([-0.5, 0.8, 0.3, 0.2])
    bounds = [(-1.5, 1.5), (None, 1.2), (None, None), (-1.0, None)]
    path = []
    ours = sqp.run_sqp(f, g, eq, ineq, x0, bounds, 200, 1e-12, callback=path.append)
    ref = _scipy(f, g, eq, ineq, x0, bounds)
    assert ours.success and ref.success and ours.status == 0
    np.testing.assert_allclose(ours.x, ref.x, atol=1e-6)
    assert ours.nit == len(path) and ours.nit <= ref.nit + 5
    assert abs(float(eq[0](ours.x)[0])) < 1e-9 and float(ineq[0](ours.x)[0]) > -1e-9
    # first-order optimal to ~1e-5 of the gradient's size, as SciPy's own solution is
    scale = float(np.abs(g(ours.x)).sum())
    assert _kkt_residual(g, eq, ineq, ours.x, bounds) < 1e-5 * scale
    assert _kkt_residual(g, eq, ineq, ref.x, bounds) < 1e-5 * scale
    assert len(ours.hessian) == sqp.packed_size(4)


def test_a_convex_qp_from_its_exact_hessian_ends_in_one_step():
    """min ½ xᵀQx + pᵀx with random linear rows: started from Q's own factor, the first QP
    step is the solution (the KKT conditions, checked independently, hold after it)."""
    rng = np.random.default_rng(7)
    n = 6
    M = rng.normal(size=(n, n))
    Q = M @ M.T + n * np.eye(n)
    p = rng.normal(size=n)
    A_in, b_in = rng.normal(size=(12, n)), rng.uniform(0.1, 1.0, 12)  # A x + b >= 0 holds at 0
    f = lambda x: 0.5 * x @ Q @ x + p @ x  # noqa: E731
    g = lambda x: Q @ x + p  # noqa: E731
    eq = (lambda x: np.array([x.sum() - 0.5]), lambda x: np.ones((1, n)))
    ineq = (lambda x: A_in @ x + b_in, lambda x: A_in)
    bounds = [(-2.0, 2.0)] * n
    c = np.linalg.cholesky(Q)
    exact = sqp.pack_ldl(c / np.diag(c), np.diag(c) ** 2)
    ours = sqp.run_sqp(f, g, eq, ineq, np.zeros(n), bounds, 50, 1e-12, hessian=exact)
    plain = sqp.run_sqp(f, g, eq, ineq, np.zeros(n), bounds, 50, 1e-12)
    ref = _scipy(f, g, eq, ineq, np.zeros(n), bounds)
    assert ours.success and ours.nit <= 2 < plain.nit
    np.testing.assert_allclose(ours.x, ref.x, atol=1e-6)
    np.testing.assert_allclose(plain.x, ref.x, atol=1e-6)
    assert _kkt_residual(g, eq, ineq, ours.x, bounds) < 1e-6


def _circle_problem():
    """min |x - (2, 1)|² on the circle |x|² = 1 (with x_1 >= -5, never binding): the solution
    is (2, 1) / √5."""
    f = lambda x: float((x[0] - 2.0) ** 2 + (x[1] - 1.0) ** 2)  # noqa: E731
    g = lambda x: np.array([2 * (x[0] - 2.0), 2 * (x[1] - 1.0)])  # noqa: E731
    eq = (lambda x: np.array([x @ x - 1.0]), lambda x: 2.0 * x[None, :])
    ineq = (lambda x: np.array([x[0] + 5.0]), lambda x: np.array([[1.0, 0.0]]))
    return f, g, eq, ineq


def test_an_inconsistent_linearization_is_relaxed_and_the_run_goes_on():
    """At the origin the linearized circle x² + y² = 1 reads -1 = 0 (its gradient vanishes):
    no step satisfies it. The relaxed QP steps anyway, and the run ends on the circle's point
    nearest (2, 1), (2, 1) / √5, where SciPy's SLSQP ends too."""
    f, g, eq, ineq = _circle_problem()
    res = sqp.run_sqp(f, g, eq, ineq, np.zeros(2), [(None, None)] * 2, 100, 1e-12)
    assert res.success
    np.testing.assert_allclose(res.x, np.array([2.0, 1.0]) / np.sqrt(5.0), atol=1e-7)


def test_an_infeasible_problem_ends_without_success_and_says_why():
    """x within [0, 1] and x² = 4: no point meets both."""
    f = lambda x: float(x[0] ** 2)  # noqa: E731
    g = lambda x: np.array([2 * x[0]])  # noqa: E731
    eq = (lambda x: np.array([x[0] ** 2 - 4.0]), lambda x: np.array([[2 * x[0]]]))
    ineq = (lambda x: np.zeros(0), lambda x: np.zeros((0, 1)))
    res = sqp.run_sqp(f, g, eq, ineq, np.array([0.5]), [(0.0, 1.0)], 30, 1e-10)
    assert not res.success and res.status in (4, 8, 9)
    assert res.message == sqp.EXIT_MESSAGES[res.status]
    assert 0.0 <= res.x[0] <= 1.0


def test_the_callback_ends_a_run_at_its_iterate():
    f, g, eq, ineq = _problem()
    seen = []

    def stop_at_third(x):
        seen.append(x)
        if len(seen) == 3:
            raise StopIteration

    res = sqp.run_sqp(f, g, eq, ineq, np.array([-0.5, 0.8, 0.3, 0.2]), [(None, None)] * 4,
                      200, 1e-12, callback=stop_at_third)  # fmt: skip
    assert res.status == sqp.STOPPED and not res.success and res.nit == 3
    np.testing.assert_array_equal(res.x, seen[-1])


def test_a_carried_hessian_is_used_and_kept_positive_definite():
    """Restarting near the solution with the run's own factor ends sooner; the factor is
    positive definite, and a run with no iteration gives back the factor it was given."""
    f, g, eq, ineq = _problem()
    x0 = np.array([-0.5, 0.8, 0.3, 0.2])
    bounds = [(None, None)] * 4
    first = sqp.run_sqp(f, g, eq, ineq, x0, bounds, 200, 1e-10)
    near = first.x + np.array([1e-3, -1e-3, 5e-4, 0.0])
    with_h = sqp.run_sqp(f, g, eq, ineq, near, bounds, 200, 1e-10, hessian=first.hessian)
    without = sqp.run_sqp(f, g, eq, ineq, near, bounds, 200, 1e-10)
    np.testing.assert_allclose(with_h.x, first.x, atol=1e-6)
    assert with_h.nit < without.nit
    L, D = sqp.unpack_ldl(first.hessian, 4)
    assert np.all(D > 0)
    np.testing.assert_allclose(sqp.pack_ldl(L, D), first.hessian)
    kept = sqp.run_sqp(f, g, eq, ineq, near, bounds, 0, 1e-10, hessian=first.hessian)
    floored = sqp.floor_curvature(first.hessian, 4)
    np.testing.assert_allclose(kept.hessian, floored, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    "h, ok",
    [
        (np.array([1.0, 0.0, 2.0]), True),
        (np.array([1.0, 5.0, 1e-9]), True),
        (np.array([1.0, 0.0, 0.0]), False),
        (np.array([-1.0, 0.0, 1.0]), False),
        (np.array([1.0, np.nan, 1.0]), False),
        (np.array([1.0, 0.0]), False),
        (None, False),
    ],
)
def test_usable_hessian(h, ok):
    assert sqp.usable_hessian(h, 2) is ok


C1_FAR_M = 0.05


def test_a_warm_start_carries_the_hessian_through_the_planner(model, paper_plans):
    """The plan's factor is the one the next solve starts from, and that solve's plan is a
    full plan (every check of ``check_feasible`` passed) that records where it started."""
    import importlib

    from dmc import WarmStart, plan

    chain_mod = importlib.import_module("dmc.planner.chain")

    base = paper_plans["C2"]
    assert base.hessian is not None and base.hessian0 is None
    assert sqp.usable_hessian(base.hessian, len(base.x))
    moved = base.scenario.with_(target=tuple(np.add(base.scenario.target, [0.0, 0.01, 0.0])))
    warm = plan(model, moved, warm_start=base.warm_start)
    assert warm.report.warm_started
    np.testing.assert_array_equal(warm.hessian0, base.hessian)
    np.testing.assert_allclose(warm.trajectory.ee_pos[-1], moved.target, atol=1e-3)
    # a bare x still warm-starts, from the identity
    bare = plan(model, moved, warm_start=base.x)
    assert bare.report.warm_started and bare.hessian0 is None
    assert isinstance(base.warm_start, WarmStart)
    # a move further than CARRY_MAX_M: the plan's x, not its curvature
    far = base.scenario.with_(target=tuple(np.add(base.scenario.target, [0.0, 0.0, C1_FAR_M])))
    assert C1_FAR_M > chain_mod.CARRY_MAX_M
    res = plan(model, far.with_(case="C1"), warm_start=paper_plans["C1"].warm_start)
    assert res.report.warm_started and res.hessian0 is None


def test_floor_curvature_raises_only_the_flat_directions():
    """Eigenvalues below 1 become 1, the others and the eigenvectors stay (a random SPD
    matrix with a spread spectrum, checked by an independent eigendecomposition); those below
    the largest / max_condition are raised to that."""
    rng = np.random.default_rng(3)
    Q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    lam = np.array([1e-6, 0.03, 0.5, 1.0, 40.0, 1e4])
    B = (Q * lam) @ Q.T
    c = np.linalg.cholesky(B)
    h = sqp.pack_ldl(c / np.diag(c), np.diag(c) ** 2)
    L, D = sqp.unpack_ldl(sqp.floor_curvature(h, 6), 6)
    F = (L * D) @ L.T
    np.testing.assert_allclose(np.sort(np.linalg.eigvalsh(F)), np.maximum(np.sort(lam), 1.0),
                               rtol=1e-6)  # fmt: skip
    np.testing.assert_allclose(F @ Q[:, 4], 40.0 * Q[:, 4], rtol=1e-6, atol=1e-6)
    # a stiffer spectrum (as C2's: 1e-10 to 1e7): the condition number is capped
    lam = np.array([1e-4, 1e-3, 0.5, 50.0, 3e4, 1e8])
    B = (Q * lam) @ Q.T
    c = np.linalg.cholesky(B)
    h = sqp.pack_ldl(c / np.diag(c), np.diag(c) ** 2)
    L, D = sqp.unpack_ldl(sqp.floor_curvature(h, 6, max_condition=1e5), 6)
    F = (L * D) @ L.T
    np.testing.assert_allclose(np.sort(np.linalg.eigvalsh(F)), [1e3, 1e3, 1e3, 1e3, 3e4, 1e8],
                               rtol=1e-6)  # fmt: skip


def test_a_last_hessian_a_rounding_error_short_of_positive_definite_is_handed_on():
    """A run's last B whose smallest eigenvalue is a rounding error below zero (as C2's ends:
    -2.9e-10 next to 1.7e6) is handed on with that eigenvalue raised to PACK_FLOOR of the
    largest; the rest of its spectrum and its eigenvectors are kept (an independent
    eigendecomposition of the unpacked factor), and the next run can start from it."""
    rng = np.random.default_rng(5)
    Q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    lam = np.array([-2.9e-10, 3e-4, 0.7, 20.0, 4e3, 1.7e6])
    B = (Q * lam) @ Q.T
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(B)
    h = sqp._packed(B)
    assert h is not None and sqp.usable_hessian(h, 6)
    L, D = sqp.unpack_ldl(h, 6)
    F = (L * D) @ L.T
    w = np.linalg.eigvalsh(F)
    np.testing.assert_allclose(w[1:], lam[1:], rtol=1e-6, atol=1e-8)
    assert 0.5 * sqp.PACK_FLOOR * lam[-1] < w[0] < 2 * sqp.PACK_FLOOR * lam[-1]
    np.testing.assert_allclose(F @ Q[:, 3], 20.0 * Q[:, 3], rtol=1e-6, atol=1e-6)
    assert sqp.floor_curvature(h, 6) is not None
    # a B with no positive curvature at all is not handed on
    assert sqp._packed(-np.eye(3)) is None


def test_a_factor_too_ill_conditioned_to_floor_starts_from_the_identity():
    """A carried factor whose curvatures span ~600 decades (as a run that failed far from
    feasibility can leave) is positive definite as stored, but not once multiplied out: the
    floor gives up (None) and the run starts from the identity instead of raising a
    LinAlgError to the planner's caller."""
    n = 4
    L = np.eye(n)
    L[1:, 0] = [0.9, -0.7, 0.4]
    L[3, 2] = 0.8
    h = sqp.pack_ldl(L, np.array([1e300, 1e-300, 1e200, 1.0]))
    assert sqp.usable_hessian(h, n)
    B = (L * np.array([1e300, 1e-300, 1e200, 1.0])) @ L.T
    with pytest.raises(np.linalg.LinAlgError):  # what the floor used to do with it
        w, V = np.linalg.eigh(B)
        np.linalg.cholesky((V * np.maximum(w, 1.0)) @ V.T)
    assert sqp.floor_curvature(h, n) is None
    f, g, eq, ineq = _problem()
    x0 = np.array([-0.5, 0.8, 0.3, 0.2])
    bounds = [(-1.5, 1.5), (None, 1.2), (None, None), (-1.0, None)]
    plain = sqp.run_sqp(f, g, eq, ineq, x0, bounds, 100, 1e-10)
    res = sqp.run_sqp(f, g, eq, ineq, x0, bounds, 100, 1e-10, hessian=h)
    assert res.success
    np.testing.assert_array_equal(res.x, plain.x)  # the identity's run, iterate for iterate


def test_a_qp_that_fails_on_an_ill_conditioned_hessian_is_solved_again_from_the_identity(
    monkeypatch,
):
    """The relaxed QP always has a solution (d = 0, ξ = 1), so a failed one means B (whose
    curvatures can span 16 decades) defeated the QP solver: the iteration is repeated from
    the identity and the run still ends at the solution. Here the QP solver is made to
    fail (DAQP's "cycling" flag) on the first subproblem with a B other than the identity."""
    f, g, eq, ineq = _problem()
    x0 = np.array([-0.5, 0.8, 0.3, 0.2])
    bounds = [(-1.5, 1.5), (None, 1.2), (None, None), (-1.0, None)]
    real = sqp.daqp.solve
    failed = []

    def flaky(H, *args, **kw):
        if not failed and not np.allclose(H, np.eye(len(H))):
            failed.append(H)
            return np.zeros(len(H)), 0.0, -2, {"lam": np.zeros(len(args[2]))}
        return real(H, *args, **kw)

    monkeypatch.setattr(sqp.daqp, "solve", flaky)
    res = sqp.run_sqp(f, g, eq, ineq, x0, bounds, 200, 1e-12)
    assert failed and res.success
    np.testing.assert_allclose(res.x, _scipy(f, g, eq, ineq, x0, bounds).x, atol=1e-6)


def test_a_qp_subproblem_that_needs_more_than_the_iteration_limit_counts_as_unsolved(
    monkeypatch,
):
    """DAQP cycles on a B near singular (thousands of iterations, 0.3-0.5 s each, on C2):
    a subproblem is given QP_ITER_LIMIT iterations and otherwise reported unsolved (3), the
    status on which run_sqp starts again from the identity. Here three bounds must bind, so
    DAQP needs at least three iterations: solved with the real limit, not with a limit of 1."""
    n = 3
    B, g = np.eye(n), -np.ones(n)  # unconstrained step (1, 1, 1)
    A = np.eye(n)
    c = np.full(n, 0.5)  # rows c + A d >= 0, inactive
    lo, hi = np.full(n, -1.0), np.full(n, 0.25)  # the bounds on d that bind
    step = sqp._search_direction(B, g, A, c, 0, lo, hi)
    assert not isinstance(step, int)
    np.testing.assert_allclose(step[0], np.full(n, 0.25), atol=1e-12)
    assert step[2] == 1.0  # consistent: not relaxed
    monkeypatch.setattr(sqp, "QP_ITER_LIMIT", 1)
    assert sqp._search_direction(B, g, A, c, 0, lo, hi) == 3


def test_row_units_change_only_when_a_run_counts_itself_converged():
    """``row_units`` measures each row's violation in its own unit in the convergence tests
    only. On a nearly flat objective (as the path length is under retiming) with a nonlinear
    equality: with its unit 1 the run is the default one, iterate for iterate; with a unit of
    100 the run takes the same iterates and stops earlier, as soon as the row is within
    100 ftol."""
    ftol = 1e-4

    def f(x):
        return float(1e-6 * x[0])

    def g(x):
        return np.array([1e-6, 0.0])

    eq = (
        lambda x: np.array([np.exp(x[0]) + x[1] ** 3 - 3.0]),
        lambda x: np.array([[np.exp(x[0]), 3.0 * x[1] ** 2]]),
    )
    ineq = (lambda x: np.zeros(0), lambda x: np.zeros((0, 2)))

    def run(units):
        seen = []
        res = sqp.run_sqp(
            f, g, eq, ineq, np.array([3.0, 3.0]), [(None, None)] * 2, 200, ftol,
            callback=seen.append, row_units=units,
        )  # fmt: skip
        return res, seen

    plain, plain_seen = run(None)
    ones, ones_seen = run(np.ones(1))
    np.testing.assert_array_equal(ones.x, plain.x)
    assert len(ones_seen) == len(plain_seen)
    assert plain.success and abs(eq[0](plain.x)[0]) < ftol
    loose, loose_seen = run(np.array([100.0]))
    assert loose.success and len(loose_seen) < len(plain_seen)
    for a, b in zip(loose_seen, plain_seen[: len(loose_seen)], strict=True):
        np.testing.assert_array_equal(a, b)
    assert ftol <= abs(eq[0](loose.x)[0]) < 100 * ftol


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_working_set_qp_is_the_qp_over_all_rows(monkeypatch, seed):
    """A subproblem is solved over a working set of rows, grown by the rows its step breaks:
    the step and the multipliers are those of DAQP given every row at once, also when the
    first working set (here 5 rows of 400) misses rows that bind, and when the linearization
    is inconsistent (the relaxed QP)."""
    rng = np.random.default_rng(seed)
    n, m, meq = 8, 400, 2
    Q = rng.standard_normal((n, n))
    B = Q @ Q.T + 0.1 * np.eye(n)
    g = rng.standard_normal(n)
    A = rng.standard_normal((m, n))
    c = rng.uniform(0.5, 3.0, m)  # d = 0 keeps them: the linearization is consistent
    c[:meq] = rng.standard_normal(meq) * 0.01
    lo, hi = np.full(n, -2.0), np.full(n, 2.0)
    monkeypatch.setattr(sqp, "WORKING_ROWS", 5)
    for inconsistent in (False, True):
        cc = c.copy()
        if inconsistent:  # two rows that cannot both hold within the bounds
            A[10], A[11], cc[10], cc[11] = A[12], -A[12], -50.0, -50.0
        step = sqp._search_direction(B, g, A, cc, meq, lo, hi)
        assert not isinstance(step, int)
        monkeypatch.setattr(sqp, "WORKING_ROWS", 10_000)  # every row at once
        ref = sqp._search_direction(B, g, A, cc, meq, lo, hi)
        monkeypatch.setattr(sqp, "WORKING_ROWS", 5)
        assert not isinstance(ref, int)
        assert (step[2] < 1.0) == inconsistent
        np.testing.assert_allclose(step[0], ref[0], atol=1e-9)
        np.testing.assert_allclose(step[1], ref[1], atol=1e-8)
        assert step[2] == pytest.approx(ref[2], abs=1e-9)
        assert np.count_nonzero(ref[1][meq:]) > 0  # some inequality binds


def _stalling_problem():
    """min x0 + 2 x1 with sin(3 x0) + x1³ = 2.5 and x0 - x1² + 1 >= 0 in the box |x| <= 1.5:
    from (0.05, -0.02) or (-1, 0.3) its linearization stays inconsistent."""

    def f(x):
        return float(x[0] + 2.0 * x[1])

    def g(x):
        return np.array([1.0, 2.0])

    eq = (
        lambda x: np.array([np.sin(3.0 * x[0]) + x[1] ** 3 - 2.5]),
        lambda x: np.array([[3.0 * np.cos(3.0 * x[0]), 3.0 * x[1] ** 2]]),
    )
    ineq = (lambda x: np.array([x[0] - x[1] ** 2 + 1.0]), lambda x: np.array([[1.0, -2.0 * x[1]]]))
    return f, g, eq, ineq, [(-1.5, 1.5)] * 2


def _count_restorations(monkeypatch, note):
    """A list that gets ``note()`` each time the SQP starts a feasibility restoration."""
    restored = []
    real = sqp._restore

    def counting(*args, **kw):
        restored.append(note())
        return real(*args, **kw)

    monkeypatch.setattr(sqp, "_restore", counting)
    return restored


@pytest.mark.parametrize("x0", [(0.05, -0.02), (-1.0, 0.3)])
def test_a_run_whose_relaxed_qps_stall_restores_feasibility_first(monkeypatch, x0):
    """From these starts the linearization of sin(3 x0) + x1³ = 2.5 with x0 - x1² + 1 >= 0
    in the box |x| <= 1.5 stays inconsistent and the relaxed QPs take slivers of their steps
    (SLSQP's method alone ends on an ascent direction; without restorations the run ends
    unsolved); with the restoration phase
    (Levenberg-Marquardt on the violation) the run reaches the optimum: feasible, and the
    KKT conditions hold (checked by a linear programme of its own)."""

    f, g, eq, ineq, bounds = _stalling_problem()
    restored = _count_restorations(monkeypatch, lambda: 1)
    res = sqp.run_sqp(f, g, eq, ineq, np.array(x0), bounds, 200, 1e-10)
    assert restored and res.success
    assert abs(eq[0](res.x)[0]) < 1e-8 and ineq[0](res.x)[0] > -1e-8
    assert _kkt_residual(g, eq, ineq, res.x, bounds) < 1e-6
    monkeypatch.setattr(sqp, "MAX_RESTORATIONS", 0)
    assert not sqp.run_sqp(f, g, eq, ineq, np.array(x0), bounds, 200, 1e-10).success


def test_a_run_whose_consistent_qps_creep_restores_feasibility_first(monkeypatch):
    """min 0.185 x0 + x0²/2 - 3.273 x1 on 0.353 x0 + 2.277 sin(4.95 x1) + 1.305 x1² = -1.868
    in |x| <= 3, from (-0.229, -1.808): the row curves within a fraction of each QP step
    (its x1-slope changes sign every 0.63), so the line search cuts three consistent steps in
    a row to a few percent while the violation stays near 2.7 (CREEP_STEPS). Without the
    trigger the run goes on to the bound x0 = -3, where no x1 is feasible, and ends there
    locally infeasible (status 4) after its restorations; with it, the restoration after
    those three steps finds the row, and the run converges to a point that is feasible and
    meets the KKT conditions (checked by a linear programme of its own)."""
    a, b, w, d, e, p, q = 0.353, 2.277, 4.95, 1.305, -1.868, 0.185, -3.273
    f = lambda x: float(p * x[0] + 0.5 * x[0] ** 2 + q * x[1])  # noqa: E731
    g = lambda x: np.array([p + x[0], q])  # noqa: E731
    eq = (
        lambda x: np.array([a * x[0] + b * np.sin(w * x[1]) + d * x[1] ** 2 - e]),
        lambda x: np.array([[a, b * w * np.cos(w * x[1]) + 2.0 * d * x[1]]]),
    )
    ineq = (lambda x: np.zeros(0), lambda x: np.zeros((0, 2)))
    x0, bounds = np.array([-0.229, -1.808]), [(-3.0, 3.0)] * 2
    crept: list = []
    real = sqp._creeping

    def spy(h4, trials, theta0, theta1):
        crept.append(real(h4, trials, theta0, theta1))
        return crept[-1]

    monkeypatch.setattr(sqp, "_creeping", spy)
    restored = _count_restorations(monkeypatch, lambda: len(crept))
    res = sqp.run_sqp(f, g, eq, ineq, x0, bounds, 200, 1e-12)
    assert res.success and abs(eq[0](res.x)[0]) < 1e-8
    assert _kkt_residual(g, eq, ineq, res.x, bounds) < 1e-6
    # the first restoration came after CREEP_STEPS creeping iterations in a row
    first = restored[0]
    assert first >= sqp.CREEP_STEPS and all(crept[first - sqp.CREEP_STEPS : first])
    monkeypatch.setattr(sqp, "CREEP_STEPS", 10**9)
    bare = sqp.run_sqp(f, g, eq, ineq, x0, bounds, 200, 1e-12)
    assert bare.status == 4 and not bare.success
    assert bare.x[0] == pytest.approx(-3.0) and abs(eq[0](bare.x)[0]) > 1.0


def test_a_run_that_stalls_after_every_restoration_ends_there_locally_infeasible(monkeypatch):
    """min -x1 with x0 >= 1 and x0 <= 0: no point is feasible, every linearization is
    inconsistent, and the relaxed QPs step along x1 only (the merit function falls with f).
    Each restoration (Levenberg-Marquardt on the shortfalls) ends at x0 = 1/2, the least
    violation (|x0 - 1|² + |x0|² is least there). When the relaxed QPs stall again after the
    last one, the run ends at once (status 4; without that end it went on for 98 iterations,
    x1 out to 2e9, until a QP failed)."""
    restored = _count_restorations(monkeypatch, lambda: 1)
    res = sqp.run_sqp(
        lambda x: float(-x[1]),
        lambda x: np.array([0.0, -1.0]),
        (lambda x: np.zeros(0), lambda x: np.zeros((0, 2))),
        (lambda x: np.array([x[0] - 1.0, -x[0]]), lambda x: np.array([[1.0, 0.0], [-1.0, 0.0]])),
        np.array([3.0, 1.0]), [(None, None)] * 2, 200, 1e-10,
    )  # fmt: skip
    assert res.status == 4 and not res.success
    assert len(restored) == sqp.MAX_RESTORATIONS
    assert res.nit < 30
    assert res.x[0] == pytest.approx(0.5, abs=1e-6)


def test_a_callback_that_ends_the_run_during_restoration_gets_its_iterate_back(monkeypatch):
    """A preview's callback ends the run at the first iterate it accepts (StopIteration); when
    that iterate is one of the feasibility restoration's, the run returns it (status
    STOPPED), not the point the restoration started from."""
    f, g, eq, ineq, bounds = _stalling_problem()
    seen: list = []
    restored = _count_restorations(monkeypatch, lambda: len(seen))

    def stop_in_restoration(x):
        seen.append(np.array(x))
        if restored:
            raise StopIteration

    x0 = np.array([0.05, -0.02])
    res = sqp.run_sqp(f, g, eq, ineq, x0, bounds, 200, 1e-10, callback=stop_in_restoration)
    assert restored and res.status == sqp.STOPPED
    np.testing.assert_array_equal(res.x, seen[-1])
    assert len(seen) == restored[0] + 1  # it stopped at the restoration's first step


def _maratos(x0, monkeypatch, second_order: bool):
    """Nocedal and Wright's example 15.4 (Maratos's): min 2 (|x|² - 1) - x_1 on |x|² = 1, from
    a point of the circle; the solution is (1, 0), where the Lagrangian's Hessian is the
    identity, the run's own first B: near it the QP steps are Newton's. Without the
    correction, Kraft's own line search (no step memory either)."""
    monkeypatch.setattr(sqp, "SECOND_ORDER", second_order)
    monkeypatch.setattr(sqp, "STEP_MEMORY", second_order)
    iterates: list = []
    res = sqp.run_sqp(
        lambda x: 2.0 * (x @ x - 1.0) - x[0],
        lambda x: 4.0 * x - np.array([1.0, 0.0]),
        (lambda x: np.array([x @ x - 1.0]), lambda x: 2.0 * x[None, :]),
        (lambda x: np.zeros(0), lambda x: np.zeros((0, 2))),
        x0, [(None, None)] * 2, 100, 1e-10, callback=lambda x: iterates.append(x.copy()),
    )  # fmt: skip
    return res, [abs(float(x @ x) - 1.0) for x in iterates]


def test_a_full_step_the_merit_function_rejects_is_taken_with_its_second_order_correction(
    monkeypatch,
):
    x0 = np.array([np.cos(0.3), np.sin(0.3)])
    res, off = _maratos(x0, monkeypatch, True)
    bare, bare_off = _maratos(x0, monkeypatch, False)
    for r in (res, bare):
        assert r.success
        np.testing.assert_allclose(r.x, [1.0, 0.0], atol=1e-8)
    # the Newton step moves off the circle by |d|² (Maratos): without the correction the L1
    # merit function cuts it, and the run creeps along the circle
    assert bare.nit >= 2 * res.nit
    assert bare_off[1] > bare_off[0]  # each cut step leaves the circle further
    # with it, the steps are whole and the run converges quadratically
    assert res.nit <= 5
    assert off[1] < 1e-2 * off[0] and off[2] < 1e-2 * off[1]


def test_the_bfgs_update_meets_the_secant_condition_and_skips_steps_of_no_positive_curvature():
    """Powell's damped BFGS: B+ s = y when sᵀy >= 0.2 sᵀBs; below that y is replaced by a
    mix with B s that keeps sᵀB+ s = 0.2 sᵀBs; B+ stays symmetric positive definite. A step
    with sᵀy <= 0 leaves B as it is: damped, its y (here with a large component across s,
    as the clearance rows' curvature gives) would make B stiff across s."""
    rng = np.random.default_rng(3)
    n = 5
    M = rng.normal(size=(n, n))
    B = M @ M.T + np.eye(n)
    s = rng.normal(size=n)
    y = B @ s + 0.1 * rng.normal(size=n)
    assert s @ y >= 0.2 * s @ B @ s
    B1 = sqp._bfgs(B, s, y, skip_negative=True)
    np.testing.assert_allclose(B1 @ s, y, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(B1, B1.T)
    assert np.linalg.eigvalsh(B1).min() > 0
    y_low = 0.05 * (B @ s)  # sᵀy = 0.05 sᵀBs
    B2 = sqp._bfgs(B, s, y_low, skip_negative=True)
    assert s @ B2 @ s == pytest.approx(0.2 * s @ B @ s, rel=1e-10)
    assert np.linalg.eigvalsh(B2).min() > 0
    # no positive curvature along s, and much across it
    across = np.linalg.svd(s[None, :])[2][1]  # a unit vector orthogonal to s
    y_neg = -0.5 * (B @ s) + 1e3 * across
    assert s @ y_neg < 0
    assert sqp._bfgs(B, s, y_neg, skip_negative=True) is B
    damped = sqp._bfgs(B, s, y_neg, skip_negative=False)  # Kraft's, as in relaxed phases
    assert across @ damped @ across > 10 * (across @ B @ across)


def test_the_first_consistent_qp_after_relaxed_ones_is_solved_from_the_identity(monkeypatch):
    """The circle x² + y² = 1 in the box |x|, |y| <= 1.5, from (0.05, 0.02): its linearization
    asks for a step the box does not hold (2 x·d = 1 - |x|², 2 x·d <= 0.21), so the QP is
    relaxed. The B of that phase (here the carried diag(5, 2)) belongs to the relaxed
    problem; the first consistent QP is solved again from the identity, and the run ends on
    the circle's point nearest (2, 1)."""
    f, g, eq, ineq = _circle_problem()
    calls: list = []
    real = sqp._search_direction

    def recording(B, *args):
        step = real(B, *args)
        calls.append((B.copy(), None if isinstance(step, int) else step[2]))
        return step

    monkeypatch.setattr(sqp, "_search_direction", recording)
    carried = sqp.pack_ldl(np.eye(2), np.array([5.0, 2.0]))
    x0 = np.array([0.05, 0.02])
    res = sqp.run_sqp(f, g, eq, ineq, x0, [(-1.5, 1.5)] * 2, 100, 1e-12, hessian=carried)
    assert res.success
    np.testing.assert_allclose(res.x, np.array([2.0, 1.0]) / np.sqrt(5.0), atol=1e-7)
    assert calls[0][1] < 1.0  # relaxed, with the carried B
    np.testing.assert_allclose(calls[0][0], np.diag([5.0, 2.0]))
    first = next(k for k, (_, h4) in enumerate(calls) if h4 == 1.0)
    assert not np.allclose(calls[first][0], np.eye(2))
    np.testing.assert_array_equal(calls[first + 1][0], np.eye(2))  # solved again from I
    assert calls[first + 1][1] == 1.0
    monkeypatch.setattr(sqp, "FRESH_WHEN_CONSISTENT", False)
    calls.clear()
    sqp.run_sqp(f, g, eq, ineq, x0, [(-1.5, 1.5)] * 2, 100, 1e-12, hessian=carried)
    assert not any(np.allclose(B, np.eye(2)) for B, _ in calls)  # without: B goes on


@pytest.mark.parametrize("memory", [True, False])
def test_after_the_line_search_shortens_a_step_the_next_step_is_no_longer(monkeypatch, memory):
    """Rosenbrock's valley in 6 variables, unconstrained, from (-1.2, 1, ...): Kraft's line
    search cuts a step and the next QP step is long again (4 times on this run); with the
    step memory, the step after a cut one stays within it (the QP solved in that box)."""
    monkeypatch.setattr(sqp, "STEP_MEMORY", memory)
    f, g = _rosenbrock()
    n = 6
    none = (lambda x: np.zeros(0), lambda x: np.zeros((0, n)))
    calls = [0]

    def counted(x):
        calls[0] += 1
        return f(x)

    xs = [np.array([-1.2, 1.0] * 3)]
    evals: list = []

    def cb(x):
        xs.append(np.array(x))
        evals.append(calls[0])

    res = sqp.run_sqp(counted, g, none, none, xs[0], [(None, None)] * n, 300, 1e-10, callback=cb)
    assert res.success
    steps = [float(np.abs(b - a).max()) for a, b in itertools.pairwise(xs)]
    cut = np.diff([1, *evals]) > 1  # the line search took more than one trial
    assert cut.sum() >= 3
    longer = [k for k in range(len(steps) - 1) if cut[k] and steps[k + 1] > steps[k] * (1 + 1e-9)]
    if memory:
        assert not longer
        np.testing.assert_allclose(res.x, np.ones(n), atol=1e-5)  # the global minimum
    else:
        assert len(longer) >= 2


def test_the_papers_c2_goes_further_down_its_valley_than_with_kraft_s_hessian_and_steps(
    model, paper_plans, monkeypatch
):
    """The paper's C2 with Kraft's damped BFGS everywhere, its B carried from the relaxed QPs
    into the consistent ones and no step memory takes steps far shorter than the valley's
    curvature allows and stops on a longer path (measured: 1.98 m in 101 iterations); with
    the three changes, a shorter path (1.93 m, 113 iterations) that keeps every
    constraint."""
    from dmc import PAPER_SCENARIO, plan

    ours = paper_plans["C2"]
    for flag in ("SKIP_NEGATIVE_CURVATURE", "FRESH_WHEN_CONSISTENT", "STEP_MEMORY"):
        monkeypatch.setattr(sqp, flag, False)
    kraft = plan(model, PAPER_SCENARIO.with_(case="C2"))
    assert ours.metrics.path_length_m < kraft.metrics.path_length_m - 0.02
    s, m = PAPER_SCENARIO, ours.metrics
    assert m.final_position_error_m < 1e-3 and m.max_abs_tau_Nm <= s.tau_max * (1 + 1e-6)
    assert m.min_clearance_m >= s.clearance - 5e-4
