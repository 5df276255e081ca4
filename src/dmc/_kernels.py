"""Compiled inner loops of the planner (numba): the DMC kinematics of one arm configuration
and the RK4 rollout of eq. (3), for real or complex (complex-step) arguments.

These are the fast path of :func:`dmc.momentum.dmc_kinematics`; the link-by-link reference is
:func:`dmc.momentum.momentum_matrices` and the tests check that the two agree. The arithmetic
is the composite-rigid-body form documented in ``dmc_kinematics``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True, nogil=True)
def arm_frames(q, Rpj, ppj, axis, R, p):
    """Link frames of the serial arm relative to the base frame: R (7, 3, 3), p (7, 3).
    R_k = R_(k-1) Rpj_k rot(a_k, q_k), p_k = p_(k-1) + R_(k-1) ppj_k (R_(-1) = E, p_(-1) =
    0), written into R and p without scratch arrays (this runs at every RK4 stage)."""
    zero = 0.0 * q[0]
    for k in range(7):
        if k == 0:
            for i in range(3):
                p[0, i] = zero + ppj[0, i]
                for j in range(3):
                    R[0, i, j] = zero + Rpj[0, i, j]
        else:
            for i in range(3):
                acc = p[k - 1, i]
                for j in range(3):
                    acc += R[k - 1, i, j] * ppj[k, j]
                p[k, i] = acc
            for i in range(3):
                r0, r1, r2 = R[k - 1, i, 0], R[k - 1, i, 1], R[k - 1, i, 2]
                for j in range(3):
                    R[k, i, j] = zero + r0 * Rpj[k, 0, j] + r1 * Rpj[k, 1, j] + r2 * Rpj[k, 2, j]
        # R_k <- R_k rot(a_k, q_k), Rodrigues (axis real unit, angle real/complex)
        s = np.sin(q[k])
        c = np.cos(q[k])
        x, y, z = axis[k, 0], axis[k, 1], axis[k, 2]
        C = 1.0 - c
        m00, m01, m02 = c + x * x * C, x * y * C - z * s, x * z * C + y * s
        m10, m11, m12 = y * x * C + z * s, c + y * y * C, y * z * C - x * s
        m20, m21, m22 = z * x * C - y * s, z * y * C + x * s, c + z * z * C
        for i in range(3):
            r0, r1, r2 = R[k, i, 0], R[k, i, 1], R[k, i, 2]
            R[k, i, 0] = zero + r0 * m00 + r1 * m10 + r2 * m20
            R[k, i, 1] = zero + r0 * m01 + r1 * m11 + r2 * m21
            R[k, i, 2] = zero + r0 * m02 + r1 * m12 + r2 * m22


@njit(cache=True, nogil=True)
def arm_parts(q, Rpj, ppj, axis, mass, com, inertia, p_ee_off, R, p, k_ax, c, Mj, Fj, Jj, p_ee):
    """The pieces H̃_bm and J* are assembled from, for one configuration q (7,): link frames
    R (7,3,3), p (7,3), joint axes k_ax (7,3), link centres of mass c (7,3), end effector p_ee
    (3,), and over each subtree S_j = {j..6} its mass Mj (7,), first moment Fj (7,3) and
    inertia about the base origin Jj (7,3,3)."""
    zero = 0.0 * q[0]
    arm_frames(q, Rpj, ppj, axis, R, p)
    for k in range(7):  # the joint axis is fixed in the child frame: k = R_k a_k
        for i in range(3):
            acc = zero
            acc_c = p[k, i]
            for j in range(3):
                acc += R[k, i, j] * axis[k, j]
                acc_c += R[k, i, j] * com[k, j]
            k_ax[k, i] = acc
            c[k, i] = acc_c
    for i in range(3):
        acc = p[6, i]
        for j in range(3):
            acc += R[6, i, j] * p_ee_off[j]
        p_ee[i] = acc
    M = 0.0
    for k in range(6, -1, -1):  # S_k = {k} + S_(k+1): its sums, from the previous ones
        m = mass[k]
        M += m
        for i in range(3):
            Fj[k, i] = (zero if k == 6 else Fj[k + 1, i]) + m * c[k, i]
        cc = c[k, 0] * c[k, 0] + c[k, 1] * c[k, 1] + c[k, 2] * c[k, 2]
        for i in range(3):  # row i of R_k I_k, then of R_k I_k R_kᵀ
            a0 = zero + R[k, i, 0] * inertia[k, 0, 0] + R[k, i, 1] * inertia[k, 1, 0]
            a0 += R[k, i, 2] * inertia[k, 2, 0]
            a1 = zero + R[k, i, 0] * inertia[k, 0, 1] + R[k, i, 1] * inertia[k, 1, 1]
            a1 += R[k, i, 2] * inertia[k, 2, 1]
            a2 = zero + R[k, i, 0] * inertia[k, 0, 2] + R[k, i, 1] * inertia[k, 1, 2]
            a2 += R[k, i, 2] * inertia[k, 2, 2]
            for j in range(3):
                acc = zero + a0 * R[k, j, 0] + a1 * R[k, j, 1] + a2 * R[k, j, 2]
                prev = zero if k == 6 else Jj[k + 1, i, j]
                Jj[k, i, j] = prev + (acc - m * c[k, i] * c[k, j])
            Jj[k, i, i] += m * cc
        Mj[k] = M


@njit(cache=True, nogil=True)
def arm_assemble(p, k_ax, Mj, Fj, Jj, p_ee, first_rest, w, Ht_bm, J_star, r_g):
    """H̃_bm (3,7), J* (3,7) and r_g (3,) from the pieces of :func:`arm_parts`."""
    zero = 0.0 * p[0, 0]
    for i in range(3):
        r_g[i] = (first_rest[i] + Fj[0, i]) / w
    for k in range(7):
        Mk = Mj[k]
        k0, k1, k2 = k_ax[k, 0], k_ax[k, 1], k_ax[k, 2]
        s0, s1, s2 = Fj[k, 0] / Mk, Fj[k, 1] / Mk, Fj[k, 2] / Mk  # c_Sk
        ccS = s0 * s0 + s1 * s1 + s2 * s2
        # I_S k = J_S k - M (|c|^2 k - c (c.k))
        ck = s0 * k0 + s1 * k1 + s2 * k2
        for i in range(3):
            acc = zero + Jj[k, i, 0] * k0 + Jj[k, i, 1] * k1 + Jj[k, i, 2] * k2
            Ht_bm[i, k] = acc - Mk * (ccS * k_ax[k, i] - Fj[k, i] / Mk * ck)
        # + M (c - r_g) x (k x (c - p_k))
        d0, d1, d2 = s0 - p[k, 0], s1 - p[k, 1], s2 - p[k, 2]
        l0, l1, l2 = k1 * d2 - k2 * d1, k2 * d0 - k0 * d2, k0 * d1 - k1 * d0
        d0, d1, d2 = s0 - r_g[0], s1 - r_g[1], s2 - r_g[2]
        Ht_bm[0, k] += Mk * (d1 * l2 - d2 * l1)
        Ht_bm[1, k] += Mk * (d2 * l0 - d0 * l2)
        Ht_bm[2, k] += Mk * (d0 * l1 - d1 * l0)
        # J* = J_ee - J_P / w, J_P[:, k] = k x (F_S - M p_k)
        d0 = p_ee[0] - p[k, 0] - (Fj[k, 0] - Mk * p[k, 0]) / w
        d1 = p_ee[1] - p[k, 1] - (Fj[k, 1] - Mk * p[k, 1]) / w
        d2 = p_ee[2] - p[k, 2] - (Fj[k, 2] - Mk * p[k, 2]) / w
        J_star[0, k] = k1 * d2 - k2 * d1
        J_star[1, k] = k2 * d0 - k0 * d2
        J_star[2, k] = k0 * d1 - k1 * d0


@njit(cache=True, nogil=True)
def arm_state(
    q, Rpj, ppj, axis, mass, com, inertia, p_ee_off, first_rest, w, Ht_bm, J_star, p_ee, r_g
):
    """One configuration q (7,) -> H̃_bm (3,7), J* (3,7), r_h rel. (3,), r_g rel. (3,)."""
    arm_state_ws(
        q, Rpj, ppj, axis, mass, com, inertia, p_ee_off, first_rest, w, Ht_bm, J_star, p_ee, r_g,
        arm_workspace(q[0]),
    )  # fmt: skip


@njit(cache=True, nogil=True)
def arm_workspace(x):
    """Scratch space of :func:`arm_state_ws`, of x's dtype: link frames R (7,3,3), p (7,3),
    axes, centres of mass (7,3), subtree masses (7,), first moments (7,3), inertias (7,3,3)."""
    dt = np.asarray(x).dtype
    return (
        np.zeros((7, 3, 3), dt), np.zeros((7, 3), dt), np.zeros((7, 3), dt),
        np.zeros((7, 3), dt), np.zeros(7), np.zeros((7, 3), dt), np.zeros((7, 3, 3), dt),
    )  # fmt: skip


@njit(cache=True, nogil=True)
def arm_state_ws(
    q, Rpj, ppj, axis, mass, com, inertia, p_ee_off, first_rest, w, Ht_bm, J_star, p_ee, r_g, ws
):
    """:func:`arm_state` in the scratch space ``ws`` of :func:`arm_workspace`."""
    R, p, k_ax, c, Mj, Fj, Jj = ws
    arm_parts(q, Rpj, ppj, axis, mass, com, inertia, p_ee_off, R, p, k_ax, c, Mj, Fj, Jj, p_ee)
    arm_assemble(p, k_ax, Mj, Fj, Jj, p_ee, first_rest, w, Ht_bm, J_star, r_g)


@njit(cache=True, nogil=True)
def arm_state_batch(Q, Rpj, ppj, axis, mass, com, inertia, p_ee_off, first_rest, w):
    """Batch (B, 7) of :func:`arm_state`."""
    B = Q.shape[0]
    dt = Q.dtype
    Ht = np.zeros((B, 3, 7), dt)
    Js = np.zeros((B, 3, 7), dt)
    pe = np.zeros((B, 3), dt)
    rg = np.zeros((B, 3), dt)
    if B == 0:
        return Ht, Js, pe, rg
    ws = arm_workspace(Q[0, 0])
    for b in range(B):
        arm_state_ws(
            Q[b], Rpj, ppj, axis, mass, com, inertia, p_ee_off, first_rest, w,
            Ht[b], Js[b], pe[b], rg[b], ws,
        )  # fmt: skip
    return Ht, Js, pe, rg


@njit(cache=True, nogil=True)
def _inv3s(a, b, c, d, e, f, g, h, i):
    """The inverse of [[a, b, c], [d, e, f], [g, h, i]] by cofactors, row-major (9 scalars)."""
    c00 = e * i - f * h
    c01 = f * g - d * i
    c02 = d * h - e * g
    det = a * c00 + b * c01 + c * c02
    return (
        c00 / det, (c * h - b * i) / det, (b * f - c * e) / det,
        c01 / det, (a * i - c * g) / det, (c * d - a * f) / det,
        c02 / det, (b * g - a * h) / det, (a * e - b * d) / det,
    )  # fmt: skip


@njit(cache=True, nogil=True)
def wheel_rhs(Ht_br, u):
    """-H̃_br u (3 scalars): eq. (3)'s right-hand side for the wheel rates u (3,)."""
    zero = 0.0 * Ht_br[0, 0] * u[0]
    b0 = zero - Ht_br[0, 0] * u[0] - Ht_br[0, 1] * u[1] - Ht_br[0, 2] * u[2]
    b1 = zero - Ht_br[1, 0] * u[0] - Ht_br[1, 1] * u[1] - Ht_br[1, 2] * u[2]
    b2 = zero - Ht_br[2, 0] * u[0] - Ht_br[2, 1] * u[1] - Ht_br[2, 2] * u[2]
    return b0, b1, b2


@njit(cache=True, nogil=True)
def pinv_solve(A, b0, b1, b2, z, out):
    """out (7,) = z + Aᵀ (A Aᵀ)⁻¹ (b - A z) for A = H̃_bm (3, 7), b (3 scalars), z (7,) or
    empty (then Aᵀ (A Aᵀ)⁻¹ b: the pseudoinverse). Returns ((A Aᵀ)⁻¹ as 9 scalars, row-major;
    λ = (A Aᵀ)⁻¹ (b - A z) as 3 scalars)."""
    zero = 0.0 * A[0, 0]
    a00 = a01 = a02 = a11 = a12 = a22 = zero  # A Aᵀ (symmetric)
    for k in range(7):
        h0, h1, h2 = A[0, k], A[1, k], A[2, k]
        a00 += h0 * h0
        a01 += h0 * h1
        a02 += h0 * h2
        a11 += h1 * h1
        a12 += h1 * h2
        a22 += h2 * h2
    v = _inv3s(a00, a01, a02, a01, a11, a12, a02, a12, a22)
    has_z = z.shape[0] == 7
    if has_z:
        for k in range(7):
            b0 -= A[0, k] * z[k]
        for k in range(7):
            b1 -= A[1, k] * z[k]
        for k in range(7):
            b2 -= A[2, k] * z[k]
    l0 = zero + v[0] * b0 + v[1] * b1 + v[2] * b2
    l1 = zero + v[3] * b0 + v[4] * b1 + v[5] * b2
    l2 = zero + v[6] * b0 + v[7] * b1 + v[8] * b2
    for k in range(7):
        acc = z[k] if has_z else zero
        out[k] = acc + A[0, k] * l0 + A[1, k] * l1 + A[2, k] * l2
    return v, l0, l1, l2


@njit(cache=True, nogil=True)
def basic_solve(A, piv, b0, b1, b2, out):
    """out (7,) = the basic solution of A x = b on the joints ``piv`` (3,): S⁻¹ b there, S =
    A[:, piv], zero elsewhere. Returns (S⁻¹ as 9 scalars, row-major; S⁻¹ b as 3 scalars)."""
    zero = 0.0 * A[0, 0]
    p0, p1, p2 = piv[0], piv[1], piv[2]
    v = _inv3s(
        A[0, p0], A[0, p1], A[0, p2], A[1, p0], A[1, p1], A[1, p2], A[2, p0], A[2, p1], A[2, p2]
    )
    for j in range(7):
        out[j] = 0.0
    x0 = zero + v[0] * b0 + v[1] * b1 + v[2] * b2
    x1 = zero + v[3] * b0 + v[4] * b1 + v[5] * b2
    x2 = zero + v[6] * b0 + v[7] * b1 + v[8] * b2
    out[p0], out[p1], out[p2] = x0, x1, x2
    return v, x0, x1, x2


@njit(cache=True, nogil=True)
def arm_rates(Ht_bm, Ht_br, u, z, mode, piv, out):
    """Eq. (3) for one configuration. mode 0: pseudoinverse (+ P_RNS z if z is non-empty),
    mode 1: basic solution on joints ``piv``; result in ``out`` (7,). No scratch arrays (this
    runs at every RK4 stage)."""
    b0, b1, b2 = wheel_rhs(Ht_br, u)
    if mode == 1:
        basic_solve(Ht_bm, piv, b0, b1, b2, out)
    else:
        pinv_solve(Ht_bm, b0, b1, b2, z, out)


@njit(cache=True, nogil=True)
def rollout_wheels(
    q0, U, Z, h, mode, piv, Ht_br, Rpj, ppj, axis, mass, com, inertia, p_ee_off, first_rest, w
):
    """RK4 of φ̇_m = eq. (3)(φ_m, φ̇_r(t), ζ̇(t)) for B copies.

    U: (B, 4N, 3) wheel rates at the RK4 stage times (t_k, t_k+h/2, t_k+h/2, t_k+h) of each
    step k; Z: (B, 4N, 7) or (B, 0, 0) null-space rates; h: (N,) steps [s].
    Returns Q (B, N+1, 7), :func:`arm_state` at the N+1 nodes (each step's first stage
    evaluates it there): H̃_bm (B, N+1, 3, 7), J* (B, N+1, 3, 7), r_h rel. and r_g rel.
    (B, N+1, 3), the arm rates φ̇_m there (B, N+1, 7): the first stage's, and at the last
    node eq. (3) with the last stage's rates (its time is t_N), and the angles at every stage
    Ys (B, 4N+1, 7) [rad] (stage s of step k at row 4k+s, the last node at row 4N), where
    :func:`dmc._derivative_kernels.stage_jacobians` differentiates eq. (3).
    """
    B = U.shape[0]
    N = h.shape[0]
    dt = U.dtype
    Q = np.zeros((B, N + 1, 7), dt)
    Htn = np.zeros((B, N + 1, 3, 7), dt)
    Jsn = np.zeros((B, N + 1, 3, 7), dt)
    pen = np.zeros((B, N + 1, 3), dt)
    rgn = np.zeros((B, N + 1, 3), dt)
    DQn = np.zeros((B, N + 1, 7), dt)
    Ys = np.zeros((B, 4 * N + 1, 7), dt)
    for b in range(B):
        Ht = np.zeros((3, 7), dt)
        Js = np.zeros((3, 7), dt)
        pe = np.zeros(3, dt)
        rg = np.zeros(3, dt)
        y = np.zeros(7, dt)
        ys = np.zeros(7, dt)
        kk = np.zeros((4, 7), dt)
        empty = np.zeros(0, dt)
        ws = arm_workspace(U[b, 0, 0])
        for j in range(7):
            y[j] = q0[j]
            Q[b, 0, j] = q0[j]
        for n in range(N):
            for s in range(4):
                if s == 0:
                    ys[:] = y
                else:
                    fac = h[n] * (0.5 if s < 3 else 1.0)
                    for j in range(7):
                        ys[j] = y[j] + fac * kk[s - 1, j]
                Ys[b, 4 * n + s] = ys
                zz = Z[b, 4 * n + s] if Z.shape[1] > 0 else empty
                if s == 0:  # at the node: kept
                    arm_state_ws(
                        ys, Rpj, ppj, axis, mass, com, inertia, p_ee_off, first_rest, w,
                        Htn[b, n], Jsn[b, n], pen[b, n], rgn[b, n], ws,
                    )  # fmt: skip
                    arm_rates(Htn[b, n], Ht_br, U[b, 4 * n], zz, mode, piv, kk[s])
                    for j in range(7):
                        DQn[b, n, j] = kk[s, j]
                    continue
                arm_state_ws(
                    ys, Rpj, ppj, axis, mass, com, inertia, p_ee_off, first_rest, w,
                    Ht, Js, pe, rg, ws,
                )  # fmt: skip
                arm_rates(Ht, Ht_br, U[b, 4 * n + s], zz, mode, piv, kk[s])
            for j in range(7):
                y[j] += h[n] / 6.0 * (kk[0, j] + 2.0 * kk[1, j] + 2.0 * kk[2, j] + kk[3, j])
                Q[b, n + 1, j] = y[j]
        Ys[b, 4 * N] = y
        arm_state_ws(
            y, Rpj, ppj, axis, mass, com, inertia, p_ee_off, first_rest, w,
            Htn[b, N], Jsn[b, N], pen[b, N], rgn[b, N], ws,
        )  # fmt: skip
        zz = Z[b, 4 * N - 1] if Z.shape[1] > 0 else empty
        arm_rates(Htn[b, N], Ht_br, U[b, 4 * N - 1], zz, mode, piv, DQn[b, N])
    return Q, Htn, Jsn, pen, rgn, DQn, Ys
