"""The SLSQP driver that carries the quasi-Newton Hessian (``dmc.planner.slsqp``): the same
iterates as SciPy's public ``minimize`` from the identity, the carried factor really used, and
the planner's warm starts built on it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from dmc.planner import slsqp


def _problem():
    """A small nonlinear programme: Rosenbrock in 4 variables on a ball, one equality."""

    def f(x):
        return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2))

    def g(x):
        d = np.zeros_like(x)
        d[:-1] = -400.0 * x[:-1] * (x[1:] - x[:-1] ** 2) - 2.0 * (1 - x[:-1])
        d[1:] += 200.0 * (x[1:] - x[:-1] ** 2)
        return d

    eq = (lambda x: np.array([x[0] + 2.0 * x[3] - 1.0]), lambda x: np.array([[1.0, 0, 0, 2.0]]))
    ineq = (lambda x: np.array([2.0 - x @ x]), lambda x: -2.0 * x[None, :])
    return f, g, eq, ineq


def test_the_carry_works_on_the_installed_scipy():
    """If this fails, SciPy's compiled SLSQP changed: the planner still works (through
    ``minimize``) but warm starts lose the Hessian; ``dmc.planner.slsqp`` needs updating."""
    assert slsqp.hessian_carry_works()


def test_same_iterates_as_scipy_minimize():
    f, g, eq, ineq = _problem()
    x0 = np.array([-0.5, 0.8, 0.3, 0.2])
    bounds = [(-1.5, 1.5), (None, 1.2), (None, None), (-1.0, None)]
    ours_path, ref_path = [], []
    ours = slsqp.run_slsqp(
        f, g, eq, ineq, x0, bounds, 200, 1e-10, callback=lambda x: ours_path.append(x)
    )
    ref = minimize(
        f,
        x0,
        jac=g,
        method="SLSQP",
        bounds=bounds,
        constraints=[
            {"type": "eq", "fun": eq[0], "jac": eq[1]},
            {"type": "ineq", "fun": ineq[0], "jac": ineq[1]},
        ],
        callback=lambda x: ref_path.append(np.copy(x)),
        options={"maxiter": 200, "ftol": 1e-10},
    )
    assert ours.success and ref.success
    assert ours.nit == ref.nit
    np.testing.assert_allclose(np.array(ours_path), np.array(ref_path), atol=1e-12)
    np.testing.assert_allclose(ours.x, ref.x, atol=1e-12)
    assert len(ours.hessian) == slsqp.packed_size(4)


def test_a_carried_hessian_is_used_and_kept_positive_definite():
    """Restarting at the solution with the run's own factor ends at once; the factor is
    positive definite and survives the neutral injection unchanged (to rounding)."""
    f, g, eq, ineq = _problem()
    x0 = np.array([-0.5, 0.8, 0.3, 0.2])
    bounds = [(None, None)] * 4
    first = slsqp.run_slsqp(f, g, eq, ineq, x0, bounds, 200, 1e-10)
    near = first.x + np.array([1e-3, -1e-3, 5e-4, 0.0])
    with_h = slsqp.run_slsqp(f, g, eq, ineq, near, bounds, 200, 1e-10, hessian=first.hessian)
    without = slsqp.run_slsqp(f, g, eq, ineq, near, bounds, 200, 1e-10)
    np.testing.assert_allclose(with_h.x, first.x, atol=1e-6)
    assert with_h.nit < without.nit
    L, D = slsqp.unpack_ldl(first.hessian, 4)
    assert np.all(D > 0)
    np.testing.assert_allclose(slsqp.pack_ldl(L, D), first.hessian)
    # one iteration from a given factor with maxiter=0 leaves it as it was given
    kept = slsqp.run_slsqp(f, g, eq, ineq, near, bounds, 0, 1e-10, hessian=first.hessian)
    np.testing.assert_allclose(kept.hessian, first.hessian, rtol=1e-9, atol=1e-12)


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
    assert slsqp.usable_hessian(h, 2) is ok


C1_FAR_M = 0.05


def test_a_warm_start_carries_the_hessian_through_the_planner(model, paper_plans):
    """The plan's factor is the one the next solve starts from, and that solve's plan is a
    full plan (every check of ``check_feasible`` passed) that records where it started."""
    import importlib

    from dmc import WarmStart, plan

    solve_mod = importlib.import_module("dmc.planner.solve")

    base = paper_plans["C2"]
    assert base.hessian is not None and base.hessian0 is None
    assert slsqp.usable_hessian(base.hessian, len(base.x))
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
    assert C1_FAR_M > solve_mod.CARRY_MAX_M
    res = plan(model, far.with_(case="C1"), warm_start=paper_plans["C1"].warm_start)
    assert res.report.warm_started and res.hessian0 is None


def test_floor_curvature_raises_only_the_flat_directions():
    """Eigenvalues below 1 become 1, the others and the eigenvectors stay (a random SPD
    matrix with a spread spectrum, checked by an independent eigendecomposition)."""
    rng = np.random.default_rng(3)
    Q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    lam = np.array([1e-6, 0.03, 0.5, 1.0, 40.0, 1e9])
    B = (Q * lam) @ Q.T
    c = np.linalg.cholesky(B)
    h = slsqp.pack_ldl(c / np.diag(c), np.diag(c) ** 2)
    L, D = slsqp.unpack_ldl(slsqp.floor_curvature(h, 6), 6)
    F = (L * D) @ L.T
    np.testing.assert_allclose(np.sort(np.linalg.eigvalsh(F)), np.maximum(np.sort(lam), 1.0),
                               rtol=1e-6)  # fmt: skip
    np.testing.assert_allclose(F @ Q[:, 4], 40.0 * Q[:, 4], rtol=1e-6, atol=1e-6)


def test_a_factor_too_ill_conditioned_to_floor_starts_from_the_identity():
    """A carried factor whose curvatures span ~600 decades (as a run that failed far from
    feasibility can leave) is positive definite as stored, but not once multiplied out: the
    floor gives up (None) and the run starts from the identity instead of raising a
    LinAlgError to the planner's caller."""
    n = 4
    L = np.eye(n)
    L[1:, 0] = [0.9, -0.7, 0.4]
    L[3, 2] = 0.8
    h = slsqp.pack_ldl(L, np.array([1e300, 1e-300, 1e200, 1.0]))
    assert slsqp.usable_hessian(h, n)
    B = (L * np.array([1e300, 1e-300, 1e200, 1.0])) @ L.T
    with pytest.raises(np.linalg.LinAlgError):  # what the floor used to do with it
        w, V = np.linalg.eigh(B)
        np.linalg.cholesky((V * np.maximum(w, 1.0)) @ V.T)
    assert slsqp.floor_curvature(h, n) is None
    f, g, eq, ineq = _problem()
    x0 = np.array([-0.5, 0.8, 0.3, 0.2])
    bounds = [(-1.5, 1.5), (None, 1.2), (None, None), (-1.0, None)]
    plain = slsqp.run_slsqp(f, g, eq, ineq, x0, bounds, 100, 1e-10)
    res = slsqp.run_slsqp(f, g, eq, ineq, x0, bounds, 100, 1e-10, hessian=h)
    assert res.success
    np.testing.assert_array_equal(res.x, plain.x)  # the identity's run, iterate for iterate
