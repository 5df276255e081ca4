"""SLSQP whose quasi-Newton Hessian carries over from one solve to the next.

SLSQP (Kraft 1988, as in ``scipy.optimize.minimize(method="SLSQP")``) approximates the
Hessian of the Lagrangian by damped BFGS updates, and starts every run from the identity. A
re-solve after a small change of the request (a warm start: the dashboard's drag, a sweep's
neighbour, the solve's own re-runs after the dense check adds clearance pairs) then learns the
curvature again from scratch: measured on the paper's C2, 46-85 iterations after a 2 cm move
of the grasp point, against 11-40 (median 29 of 15 moves) when the last run's Hessian comes
along. For larger moves it can hinder (``dmc.planner.solve.CARRY_MAX_M``).

SciPy does not expose that matrix, so this module drives the same compiled SLSQP step that
``minimize`` drives (``scipy.optimize._slsqplib.slsqp``, SciPy >= 1.16), with the same
reverse-communication loop, and reads the matrix from its work buffer at the end: the packed
LDLᵀ factor of B (n (n + 1) / 2 numbers, column by column: D_jj, then L[j + 1 :, j]). A
given factor is put in at the start through one neutral BFGS update (``_inject``): the routine
is entered as if returning from a gradient evaluation, with a step s and a gradient change u
chosen so that u = B s, whose update B + u uᵀ / sᵀu - B s sᵀ B / sᵀ B s is B again. A self-test
on a small quadratic (``hessian_carry_works``) checks, once per process, that this round trip
holds for the installed SciPy; where it does not, or the compiled step is missing, the solve
runs through ``minimize`` and starts from the identity as before.

A carried factor is trusted for the curvature it learnt, not for the flatness: its
eigenvalues below the identity's (1) are raised to 1 (``floor_curvature``), so a warm start
never steps further than a cold one would along a direction the last run saw as flat.
Measured (median of 8 moves of up to 2 cm, warm re-solve time): C1 on short_arm_tilted
0.127 s with the raw factor (12-18 iterations; its smallest eigenvalue 2e-4), 0.058 s
floored, 0.054 s from the identity; C2 on long_arm 0.113 / 0.085 / 0.629 s, on
corner_mount 0.545 / 0.174 / 0.206 s, on the package's chaser 0.277 / 0.293 / 0.387 s.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

try:  # SciPy >= 1.16: the compiled step behind minimize(method="SLSQP")
    from scipy.optimize._slsqplib import slsqp as _slsqp_step
except ImportError:  # pragma: no cover - older or rearranged SciPy: no carry
    _slsqp_step = None

Array = NDArray[np.floating]

EXIT_MESSAGES = {
    0: "Optimization terminated successfully",
    2: "More equality constraints than independent variables",
    3: "More than 3*n iterations in LSQ subproblem",
    4: "Inequality constraints incompatible",
    5: "Singular matrix E in LSQ subproblem",
    6: "Singular matrix C in LSQ subproblem",
    7: "Rank-deficient equality constraint subproblem HFTI",
    8: "Positive directional derivative for linesearch",
    9: "Iteration limit reached",
}


class SlsqpResult(NamedTuple):
    """One SLSQP run.

    Attributes:
        x: (n,) the last iterate.
        fun: the objective there.
        nit, nfev, njev: iterations, function and gradient evaluations.
        status: SLSQP's exit mode (0: converged; see ``EXIT_MESSAGES``); message: its text.
        success: status == 0.
        hessian: (n (n + 1) / 2,) the packed LDLᵀ factor of the quasi-Newton Hessian at x
            (None when the run went through ``minimize``): pass it to the next run.
    """

    x: Array
    fun: float
    nit: int
    nfev: int
    njev: int
    status: int
    message: str
    success: bool
    hessian: Array | None


def packed_size(n: int) -> int:
    """Length of the packed LDLᵀ factor of an n x n matrix."""
    return n * (n + 1) // 2


def unpack_ldl(h: Array, n: int) -> tuple[Array, Array]:
    """(L (n, n) unit lower triangular, D (n,)) of a packed factor ``h``."""
    L, D, k = np.eye(n), np.zeros(n), 0
    for j in range(n):
        D[j] = h[k]
        L[j + 1 :, j] = h[k + 1 : k + n - j]
        k += n - j
    return L, D


def pack_ldl(L: Array, D: Array) -> Array:
    """The packed factor of B = L diag(D) Lᵀ (inverse of :func:`unpack_ldl`)."""
    n = len(D)
    return np.concatenate([np.concatenate([[D[j]], L[j + 1 :, j]]) for j in range(n)])


def floor_curvature(h: Array, n: int, floor: float = 1.0) -> Array | None:
    """The packed factor of B with its eigenvalues below ``floor`` raised to it (B from the
    packed factor h, n variables); None when B's curvatures span so many decades that the
    floored matrix is not positive definite in floating point (start from the identity)."""
    L, D = unpack_ldl(h, n)
    w, V = np.linalg.eigh((L * D) @ L.T)
    B = (V * np.maximum(w, floor)) @ V.T
    try:
        c = np.linalg.cholesky(0.5 * (B + B.T))
    except np.linalg.LinAlgError:
        return None
    d = np.diag(c)
    if not np.all(np.isfinite(c)) or np.any(d <= 0.0):
        return None
    return pack_ldl(c / d, d**2)


def usable_hessian(h: Array | None, n: int) -> bool:
    """Whether ``h`` is a packed factor SLSQP can start from for n variables: the right
    length, finite, and positive definite (every D_jj > 0)."""
    if h is None:
        return False
    h = np.asarray(h, dtype=float)
    if h.ndim != 1 or len(h) != packed_size(n) or not np.all(np.isfinite(h)):
        return False
    return bool(np.all(unpack_ldl(h, n)[1] > 0))


def run_slsqp(
    fun: Callable[[Array], float],
    grad: Callable[[Array], Array],
    eq: tuple[Callable[[Array], Array], Callable[[Array], Array]],
    ineq: tuple[Callable[[Array], Array], Callable[[Array], Array]],
    x0: Array,
    bounds: Sequence[tuple[float | None, float | None]],
    maxiter: int,
    ftol: float,
    callback: Callable[[Array], None] | None = None,
    hessian: Array | None = None,
) -> SlsqpResult:
    """Minimise ``fun`` subject to eq(x) = 0 and ineq(x) >= 0 (each a pair of value and
    Jacobian functions) within ``bounds``, from ``x0`` and, if given and usable, the packed
    Hessian factor ``hessian`` (its curvature floored at the identity's, module docstring).
    ``callback(x)`` runs after each iteration; raising
    StopIteration there ends the run at that iterate. Same iterates as ``minimize``'s SLSQP
    from the same start (the self-test checks this too)."""
    x = np.array(x0, dtype=float)
    if _slsqp_step is None or not hessian_carry_works():
        return _via_minimize(fun, grad, eq, ineq, x, bounds, maxiter, ftol, callback)
    return _run(fun, grad, eq, ineq, x, bounds, maxiter, ftol, callback, hessian)


def _run(fun, grad, eq, ineq, x0, bounds, maxiter, ftol, callback, hessian) -> SlsqpResult:
    x = np.array(x0, dtype=float)  # the compiled step updates its iterate in place
    n = len(x)
    b = np.array([(np.nan if a is None else a, np.nan if z is None else z) for a, z in bounds])
    b[~np.isfinite(b)] = np.nan  # the compiled step reads NaN as "no bound"
    xl, xu = b[:, 0].copy(), b[:, 1].copy()
    lo, hi = np.nan_to_num(xl, nan=-np.inf), np.nan_to_num(xu, nan=np.inf)

    def at(x: Array) -> Array:  # SLSQP may step past a bound by an ulp: never evaluate there
        return np.clip(x, lo, hi)

    meq = len(np.atleast_1d(eq[0](at(x))))
    m = meq + len(np.atleast_1d(ineq[0](at(x))))

    state = {
        "acc": float(ftol), "alpha": 0.0, "f0": 0.0, "gs": 0.0, "h1": 0.0, "h2": 0.0,
        "h3": 0.0, "h4": 0.0, "t": 0.0, "t0": 0.0, "tol": 10.0 * ftol, "exact": 0,
        "inconsistent": 0, "reset": 0, "iter": 0, "itermax": int(maxiter), "line": 0,
        "m": m, "meq": meq, "mode": 0, "n": n,
    }  # fmt: skip
    # the work buffer as SciPy sizes it (worst case over SLSQP, LSQ, LSEI, LDP and NNLS)
    size = (
        n * (n + 1) // 2 + 3 * m * n - (m + 5 * n + 7) * meq + 9 * m + 8 * n * n + 35 * n
        + meq * meq + 28 + (2 * n * (n + 1) if m == meq else 0)
    )  # fmt: skip
    buf = np.zeros(max(size, 1))
    indices = np.zeros(max(m + 2 * n + 2, 1), dtype=np.int32)
    mult = np.zeros(max(1, m + 2 * n + 2))
    C = np.zeros((max(1, m), n), order="F")
    d = np.zeros(max(1, m))

    def constraints(x: Array) -> None:
        d[:meq], d[meq:m] = eq[0](at(x)), ineq[0](at(x))

    def normals(x: Array) -> None:
        C[:meq], C[meq:m] = eq[1](at(x)), ineq[1](at(x))

    fx, g = float(fun(at(x))), np.asarray(grad(at(x)), dtype=float)
    constraints(x)  # evaluated above already: the planner's evaluations are memoized
    normals(x)
    nfev = njev = 1
    start = floor_curvature(np.asarray(hessian, float), n) if usable_hessian(hessian, n) else None
    if start is not None:
        _inject(state, buf, start, g, n, m)
    it_prev = 0
    while True:
        _slsqp_step(state, fx, g, C, d, x, mult, xl, xu, buf, indices)
        if state["mode"] == 1:  # objective and constraints at the trial point
            fx = float(fun(at(x)))
            constraints(x)
            nfev += 1
        if state["mode"] == -1:  # gradients at the accepted point
            g = np.asarray(grad(at(x)), dtype=float)
            normals(x)
            njev += 1
        if state["iter"] > it_prev and callback is not None:
            try:
                callback(np.copy(x))
            except StopIteration:
                break
        if abs(state["mode"]) != 1:
            break
        it_prev = state["iter"]
    status = int(state["mode"])
    return SlsqpResult(
        x, fx, int(state["iter"]), nfev, njev, status, EXIT_MESSAGES.get(status, str(status)),
        status == 0, buf[: packed_size(n)].copy(),
    )  # fmt: skip


def _inject(state: dict, buf: Array, h: Array, g: Array, n: int, m: int) -> None:
    """Enter SLSQP as if after a gradient evaluation whose BFGS update leaves the packed
    factor h as it is (module docstring): s = e_0, the stored Lagrangian gradient v = g - B s
    (no multipliers yet), so that the update's u = g - v = B s."""
    n2, n1 = packed_size(n), n + 1
    buf[:n2] = h
    L, D = unpack_ldl(h, n)
    s = np.zeros(n)
    s[0] = 1.0
    Bs = L @ (D * (L.T @ s))
    o_s = n2 + n + m  # the buffer's layout: bfgs, x0, mu (m), s, u, v (n + 1 each)
    buf[o_s : o_s + n] = s
    buf[o_s + 2 * n1 : o_s + 2 * n1 + n] = g - Bs
    state.update(mode=-1, reset=1, iter=0)


def _via_minimize(fun, grad, eq, ineq, x, bounds, maxiter, ftol, callback) -> SlsqpResult:
    def cb(xk):
        if callback is not None:
            callback(np.asarray(xk))

    res = minimize(
        fun,
        x,
        jac=grad,
        method="SLSQP",
        bounds=bounds,
        constraints=[
            {"type": "eq", "fun": eq[0], "jac": eq[1]},
            {"type": "ineq", "fun": ineq[0], "jac": ineq[1]},
        ],
        callback=cb,
        options={"maxiter": maxiter, "ftol": ftol},
    )
    return SlsqpResult(
        np.asarray(res.x), float(res.fun), int(res.nit), int(res.nfev),
        int(getattr(res, "njev", 0)), int(res.status), str(res.message), bool(res.success), None,
    )  # fmt: skip


@functools.cache
def hessian_carry_works() -> bool:
    """Self-test of the carry on min ½ xᵀAx - bᵀx s.t. x_0 + x_1 = 1, x_2 >= -10: this
    module's run from the identity takes the same iterates as ``minimize``'s, and a run
    started from the exact Hessian's factor (A itself) converges in one step (from the
    identity it takes several)."""
    if _slsqp_step is None:
        return False
    A = np.array([[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]])
    bv = np.array([1.0, -2.0, 0.5])
    f = lambda x: 0.5 * x @ A @ x - bv @ x  # noqa: E731
    gf = lambda x: A @ x - bv  # noqa: E731
    eq = (lambda x: np.array([x[0] + x[1] - 1.0]), lambda x: np.array([[1.0, 1.0, 0.0]]))
    ineq = (lambda x: np.array([x[2] + 10.0]), lambda x: np.array([[0.0, 0.0, 1.0]]))
    x0, bnds = np.array([2.0, 2.0, 2.0]), [(None, None)] * 3
    try:
        ours = _run(f, gf, eq, ineq, x0, bnds, 50, 1e-10, None, None)
        ref = _via_minimize(f, gf, eq, ineq, x0, bnds, 50, 1e-10, None)
        # A = L D Lᵀ by Cholesky: L D^½ = chol(A)
        c = np.linalg.cholesky(A)
        L, D = c / np.diag(c), np.diag(c) ** 2
        exact = _run(f, gf, eq, ineq, x0, bnds, 50, 1e-10, None, pack_ldl(L, D))
    except Exception:  # any failure means: do not rely on the internals
        return False
    return bool(
        ours.success
        and np.allclose(ours.x, ref.x, atol=1e-9)
        and ours.nit == ref.nit
        and exact.success
        and exact.nit < ours.nit
        and exact.nit <= 2
        and np.allclose(exact.x, ref.x, atol=1e-8)
    )
