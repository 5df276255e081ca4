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
def _rot(axis, angle, out):  # Rodrigues, axis real unit (3,), angle real/complex
    s = np.sin(angle)
    c = np.cos(angle)
    x, y, z = axis[0], axis[1], axis[2]
    C = 1.0 - c
    out[0, 0] = c + x * x * C
    out[0, 1] = x * y * C - z * s
    out[0, 2] = x * z * C + y * s
    out[1, 0] = y * x * C + z * s
    out[1, 1] = c + y * y * C
    out[1, 2] = y * z * C - x * s
    out[2, 0] = z * x * C - y * s
    out[2, 1] = z * y * C + x * s
    out[2, 2] = c + z * z * C


@njit(cache=True, nogil=True)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True, nogil=True)
def arm_frames(q, Rpj, ppj, axis, R, p):
    """Link frames of the serial arm relative to the base frame: R (7, 3, 3), p (7, 3)."""
    dt = q.dtype
    Rprev = np.zeros((3, 3), dt)
    for i in range(3):
        Rprev[i, i] = 1.0
    pprev = np.zeros(3, dt)
    rot = np.zeros((3, 3), dt)
    Rj = np.zeros((3, 3), dt)
    for k in range(7):
        for i in range(3):
            acc = pprev[i]
            for j in range(3):
                acc += Rprev[i, j] * ppj[k, j]
            p[k, i] = acc
        for i in range(3):
            for j in range(3):
                acc = 0.0 * Rprev[0, 0]
                for m in range(3):
                    acc += Rprev[i, m] * Rpj[k, m, j]
                Rj[i, j] = acc
        _rot(axis[k], q[k], rot)
        for i in range(3):
            for j in range(3):
                acc = 0.0 * Rprev[0, 0]
                for m in range(3):
                    acc += Rj[i, m] * rot[m, j]
                R[k, i, j] = acc
        Rprev[:, :] = R[k]
        pprev[:] = p[k]


@njit(cache=True, nogil=True)
def arm_parts(q, Rpj, ppj, axis, mass, com, inertia, p_ee_off, R, p, k_ax, c, Mj, Fj, Jj, p_ee):
    """The pieces H̃_bm and J* are assembled from, for one configuration q (7,): link frames
    R (7,3,3), p (7,3), joint axes k_ax (7,3), link centres of mass c (7,3), end effector p_ee
    (3,), and over each subtree S_j = {j..6} its mass Mj (7,), first moment Fj (7,3) and
    inertia about the base origin Jj (7,3,3)."""
    dt = q.dtype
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
    F = np.zeros(3, dt)
    J = np.zeros((3, 3), dt)
    M = 0.0
    RI = np.zeros((3, 3), dt)
    for k in range(6, -1, -1):
        m = mass[k]
        M += m
        for i in range(3):
            F[i] += m * c[k, i]
        for i in range(3):
            for j in range(3):
                acc = zero
                for l in range(3):
                    acc += R[k, i, l] * inertia[k, l, j]
                RI[i, j] = acc
        cc = c[k, 0] * c[k, 0] + c[k, 1] * c[k, 1] + c[k, 2] * c[k, 2]
        for i in range(3):
            for j in range(3):
                acc = zero
                for l in range(3):
                    acc += RI[i, l] * R[k, j, l]
                J[i, j] += acc - m * c[k, i] * c[k, j]
            J[i, i] += m * cc
        Mj[k] = M
        Fj[k] = F
        Jj[k] = J


@njit(cache=True, nogil=True)
def arm_assemble(p, k_ax, Mj, Fj, Jj, p_ee, first_rest, w, Ht_bm, J_star, r_g):
    """H̃_bm (3,7), J* (3,7) and r_g (3,) from the pieces of :func:`arm_parts`."""
    dt = p.dtype
    zero = 0.0 * p[0, 0]
    for i in range(3):
        r_g[i] = (first_rest[i] + Fj[0, i]) / w
    cS = np.zeros(3, dt)
    d = np.zeros(3, dt)
    lever = np.zeros(3, dt)
    tmp = np.zeros(3, dt)
    for k in range(7):
        Mk = Mj[k]
        for i in range(3):
            cS[i] = Fj[k, i] / Mk
        ccS = cS[0] * cS[0] + cS[1] * cS[1] + cS[2] * cS[2]
        # I_S k = J_S k - M (|c|^2 k - c (c.k))
        ck = cS[0] * k_ax[k, 0] + cS[1] * k_ax[k, 1] + cS[2] * k_ax[k, 2]
        for i in range(3):
            acc = zero
            for j in range(3):
                acc += Jj[k, i, j] * k_ax[k, j]
            Ht_bm[i, k] = acc - Mk * (ccS * k_ax[k, i] - cS[i] * ck)
        for i in range(3):
            d[i] = cS[i] - p[k, i]
        _cross(k_ax[k], d, lever)
        for i in range(3):
            d[i] = cS[i] - r_g[i]
        _cross(d, lever, tmp)
        for i in range(3):
            Ht_bm[i, k] += Mk * tmp[i]
        # J* = J_ee - J_P / w, J_P[:, k] = k x (F_S - M p_k)
        for i in range(3):
            d[i] = p_ee[i] - p[k, i] - (Fj[k, i] - Mk * p[k, i]) / w
        _cross(k_ax[k], d, tmp)
        for i in range(3):
            J_star[i, k] = tmp[i]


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
def _inv3(A, out):
    a, b, c = A[0, 0], A[0, 1], A[0, 2]
    d, e, f = A[1, 0], A[1, 1], A[1, 2]
    g, h, i = A[2, 0], A[2, 1], A[2, 2]
    c00 = e * i - f * h
    c01 = f * g - d * i
    c02 = d * h - e * g
    det = a * c00 + b * c01 + c * c02
    out[0, 0] = c00 / det
    out[1, 0] = c01 / det
    out[2, 0] = c02 / det
    out[0, 1] = (c * h - b * i) / det
    out[1, 1] = (a * i - c * g) / det
    out[2, 1] = (b * g - a * h) / det
    out[0, 2] = (b * f - c * e) / det
    out[1, 2] = (c * d - a * f) / det
    out[2, 2] = (a * e - b * d) / det


@njit(cache=True, nogil=True)
def arm_rates(Ht_bm, Ht_br, u, z, mode, piv, out):
    """Eq. (3) for one configuration. mode 0: pseudoinverse (+ P_RNS z if z is non-empty),
    mode 1: basic solution on joints ``piv``; result in ``out`` (7,)."""
    dt = Ht_bm.dtype
    rhs = np.zeros(3, dt)
    for i in range(3):
        acc = 0.0 * Ht_bm[0, 0]
        for j in range(3):
            acc -= Ht_br[i, j] * u[j]
        rhs[i] = acc
    inv = np.zeros((3, 3), dt)
    if mode == 1:
        S = np.zeros((3, 3), dt)
        for i in range(3):
            for j in range(3):
                S[i, j] = Ht_bm[i, piv[j]]
        _inv3(S, inv)
        for j in range(7):
            out[j] = 0.0
        for j in range(3):
            acc = 0.0 * Ht_bm[0, 0]
            for i in range(3):
                acc += inv[j, i] * rhs[i]
            out[piv[j]] = acc
        return
    AAt = np.zeros((3, 3), dt)
    for i in range(3):
        for j in range(3):
            acc = 0.0 * Ht_bm[0, 0]
            for k in range(7):
                acc += Ht_bm[i, k] * Ht_bm[j, k]
            AAt[i, j] = acc
    _inv3(AAt, inv)
    lam = np.zeros(3, dt)
    if z.shape[0] == 7:  # dq = A^+ rhs + z - A^+ A z = z + A^T inv (rhs - A z)
        for i in range(3):
            acc = rhs[i]
            for k in range(7):
                acc -= Ht_bm[i, k] * z[k]
            rhs[i] = acc
    for i in range(3):
        acc = 0.0 * Ht_bm[0, 0]
        for j in range(3):
            acc += inv[i, j] * rhs[j]
        lam[i] = acc
    for k in range(7):
        acc = z[k] if z.shape[0] == 7 else 0.0 * Ht_bm[0, 0]
        for i in range(3):
            acc += Ht_bm[i, k] * lam[i]
        out[k] = acc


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
