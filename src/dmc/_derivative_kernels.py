"""Compiled exact derivatives of the DMC kinematics and of eq. (3) in the seven arm angles.

Analytic, from the geometry of a serial chain (no complex steps): turning joint j at unit rate
turns everything joint j carries about the axis k_j through p_j, so

    ∂k_k/∂φ_j = k_j x k_k,   ∂p_k/∂φ_j = k_j x (p_k - p_j)        (j < k; zero for j >= k)
    ∂r_h/∂φ_j = k_j x (r_h - p_j)

and the part of subtree S_k that moves, S_s with s = max(j, k), has its centre of mass g_s
move by k_j x (g_s - p_j) and its inertia about the base origin change by

    [k_j]x I_Gs - I_Gs [k_j]x + M_s (2 (g_s . ġ) E - ġ g_sᵀ - g_s ġᵀ)

(I_Gs about g_s). Differentiating H̃_bm[:, k] = I_Sk k_k + M_k (c_Sk - r_g) x (k_k x (c_Sk -
p_k)) and J*[:, k] = k_k x (r_h - p_k - (F_k - M_k p_k) / w) with these gives ∂H̃_bm/∂φ_j and
∂J*/∂φ_j. For a column k > j all of S_k turns rigidly with joint j, so the inertia terms
cancel and ∂H̃_bm[:, k]/∂φ_j = k_j x (I_Sk k_k) + M_k ((ċ_Sk - ṙ_g) x l_k + (c_Sk - r_g) x
(k_j x l_k)), l_k = k_k x (c_Sk - p_k); for k <= j the change of S_j's inertia about the
origin is one symmetric 3 x 3 matrix per j. Eq. (3) is then differentiated through its
3 x 3 inverse. The tests compare the kinematics' derivatives with complex steps of the numpy
reference (:func:`dmc.momentum.dmc_kinematics`), and every output with finite differences.

Derivative arrays put the angle index last: dHt[i, k, j] = ∂H̃_bm[i, k]/∂φ_j.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from dmc._kernels import _cross, arm_assemble, arm_parts, basic_solve, pinv_solve, wheel_rhs


@njit(cache=True, nogil=True)
def arm_state_jac(
    q,
    Rpj,
    ppj,
    axis,
    mass,
    com,
    inertia,
    p_ee_off,
    first_rest,
    w,
    Ht_bm,
    J_star,
    p_ee,
    r_g,
    dHt,
    dJs,
    dpe,
    drg,
    with_js,
    ws,
):
    """:func:`dmc._kernels.arm_state` of a real q (7,) plus its derivatives in the angles:
    dHt (3,7,7), dJs (3,7,7), dpe (3,7) [m/rad] (r_h rel.), drg (3,7) [m/rad] (r_g rel.);
    dJs is left as it is unless ``with_js`` (eq. (3)'s rollout needs dHt only). ``ws``: the
    scratch space of :func:`jac_workspace` (every entry is written before it is read)."""
    R, p, k_ax, c, Mj, Fj, Jj, g, IG, vecs, cols, D, Dsym = ws
    arm_parts(q, Rpj, ppj, axis, mass, com, inertia, p_ee_off, R, p, k_ax, c, Mj, Fj, Jj, p_ee)
    arm_assemble(p, k_ax, Mj, Fj, Jj, p_ee, first_rest, w, Ht_bm, J_star, r_g)
    # subtree centres of mass g_s and inertias about them I_Gs
    for s in range(7):
        for i in range(3):
            g[s, i] = Fj[s, i] / Mj[s]
        gg = g[s, 0] * g[s, 0] + g[s, 1] * g[s, 1] + g[s, 2] * g[s, 2]
        for i in range(3):
            for l in range(3):
                IG[s, i, l] = Jj[s, i, l] + Mj[s] * g[s, i] * g[s, l]
            IG[s, i, i] -= Mj[s] * gg
    v, dg, dc, b, dlever = vecs[0], vecs[1], vecs[2], vecs[3], vecs[4]
    a, e, de, dpe_j, drg_j = vecs[5], vecs[6], vecs[7], vecs[8], vecs[9]
    dk, dp, tmp = vecs[10], vecs[11], vecs[12]
    # per column k: I_Gk k_k, the lever k_k x (g_k - p_k), and g_k - r_g
    Ik, lev, rel = cols[0], cols[1], cols[2]
    for k in range(7):
        for i in range(3):
            acc = 0.0
            for l in range(3):
                acc += IG[k, i, l] * k_ax[k, l]
            Ik[k, i] = acc
            v[i] = g[k, i] - p[k, i]
            rel[k, i] = g[k, i] - r_g[i]
        _cross(k_ax[k], v, lev[k])
    for j in range(7):
        kj = k_ax[j]
        pj = p[j]
        for i in range(3):
            v[i] = p_ee[i] - pj[i]
        _cross(kj, v, dpe_j)
        for i in range(3):
            v[i] = g[j, i] - pj[i]
        _cross(kj, v, dg)  # ġ_j
        for i in range(3):
            drg_j[i] = Mj[j] * dg[i] / w
            dpe[i, j] = dpe_j[i]
            drg[i, j] = drg_j[i]
        # the change of S_j's inertia about the origin, less the parallel-axis part of its
        # own mass moving with g_j: D_j = [k_j]x I_Gj - I_Gj [k_j]x + M_j (2 (g_j . ġ_j) E -
        # ġ_j g_jᵀ - g_j ġ_jᵀ), symmetric ([k_j]x I_Gj = X, I_Gj [k_j]x = -Xᵀ)
        for l in range(3):
            for i in range(3):
                v[i] = IG[j, i, l]
            _cross(kj, v, b)
            for i in range(3):
                D[i, l] = b[i]
        gdg = g[j, 0] * dg[0] + g[j, 1] * dg[1] + g[j, 2] * dg[2]
        for i in range(3):
            for l in range(i, 3):
                val = D[i, l] + D[l, i] - Mj[j] * (dg[i] * g[j, l] + g[j, i] * dg[l])
                if i == l:
                    val += 2.0 * Mj[j] * gdg
                Dsym[i, l] = val
                Dsym[l, i] = val
        for k in range(j + 1):  # S_j turns inside S_k: k_k and p_k stay
            kk = k_ax[k]
            Mk = Mj[k]
            ratio = Mj[j] / Mk
            for i in range(3):
                dc[i] = ratio * dg[i]  # c_Sk moves with S_j's share of its mass
            c_dc = g[k, 0] * dc[0] + g[k, 1] * dc[1] + g[k, 2] * dc[2]
            c_k = g[k, 0] * kk[0] + g[k, 1] * kk[1] + g[k, 2] * kk[2]
            dc_k = dc[0] * kk[0] + dc[1] * kk[1] + dc[2] * kk[2]
            for i in range(3):  # d(I_Sk) k_k, I_Sk about c_Sk
                acc = Dsym[i, 0] * kk[0] + Dsym[i, 1] * kk[1] + Dsym[i, 2] * kk[2]
                a[i] = acc - Mk * (2.0 * c_dc * kk[i] - dc[i] * c_k - g[k, i] * dc_k)
            # M_k (c - r_g) x (k x (c - p_k)), differentiated
            _cross(kk, dc, dlever)
            for i in range(3):
                v[i] = dc[i] - drg_j[i]
            _cross(v, lev[k], b)
            _cross(rel[k], dlever, tmp)
            for i in range(3):
                dHt[i, k, j] = a[i] + Mk * (b[i] + tmp[i])
            if not with_js:
                continue
            # J*[:, k] = k_k x e, e = r_h - p_k - (F_k - M_k p_k) / w: only r_h and F_k move
            for i in range(3):
                de[i] = dpe_j[i] - drg_j[i]
            _cross(kk, de, b)
            for i in range(3):
                dJs[i, k, j] = b[i]
        for k in range(j + 1, 7):  # S_k turns rigidly about k_j through p_j
            Mk = Mj[k]
            for i in range(3):
                v[i] = g[k, i] - pj[i]
            _cross(kj, v, dc)  # ċ_Sk
            _cross(kj, Ik[k], a)  # I_Sk k_k turns with it
            for i in range(3):
                v[i] = dc[i] - drg_j[i]
            _cross(v, lev[k], b)
            _cross(kj, lev[k], dlever)  # so does the lever
            _cross(rel[k], dlever, tmp)
            for i in range(3):
                dHt[i, k, j] = a[i] + Mk * (b[i] + tmp[i])
            if not with_js:
                continue
            kk = k_ax[k]
            _cross(kj, kk, dk)
            for i in range(3):
                v[i] = p[k, i] - pj[i]
            _cross(kj, v, dp)
            for i in range(3):
                e[i] = p_ee[i] - p[k, i] - (Fj[k, i] - Mk * p[k, i]) / w
                de[i] = dpe_j[i] - dp[i] - Mk * (dc[i] - dp[i]) / w
            _cross(dk, e, a)
            _cross(kk, de, b)
            for i in range(3):
                dJs[i, k, j] = a[i] + b[i]


@njit(cache=True, nogil=True)
def jac_workspace():
    """Scratch space of :func:`arm_state_jac` (allocated once per batch or rollout): link
    frames, axes, centres of mass, subtree masses, moments, inertias, subtree centres and
    inertias about them, thirteen 3-vectors, three per-column (7, 3) vectors (I_Gk k_k, the
    levers, g_k - r_g) and two 3 x 3 matrices (S_j's inertia change, and it made symmetric)."""
    return (
        np.zeros((7, 3, 3)), np.zeros((7, 3)), np.zeros((7, 3)), np.zeros((7, 3)),
        np.zeros(7), np.zeros((7, 3)), np.zeros((7, 3, 3)), np.zeros((7, 3)),
        np.zeros((7, 3, 3)), np.zeros((13, 3)), np.zeros((3, 7, 3)), np.zeros((3, 3)),
        np.zeros((3, 3)),
    )  # fmt: skip


@njit(cache=True, nogil=True)
def rates_jac(Ht, dHt, Ht_br, u, z, mode, piv, out, Fq, Au, Nz):
    """Eq. (3) as :func:`dmc._kernels.arm_rates` (real) with its derivatives:
    Fq (7,7) = ∂φ̇_m/∂φ_m at fixed rates, Au (7,3) = ∂φ̇_m/∂φ̇_r, Nz (7,7) = ∂φ̇_m/∂ζ̇
    (P_RNS; zero for the basic solution, mode 1). z is (7,) or empty. No scratch arrays
    (this runs at every RK4 stage)."""
    b0, b1, b2 = wheel_rhs(Ht_br, u)
    if mode == 1:
        v, x0, x1, x2 = basic_solve(Ht, piv, b0, b1, b2, out)
        p0, p1, p2 = piv[0], piv[1], piv[2]
        for r in range(7):
            for j in range(7):
                Fq[r, j] = 0.0
                Nz[r, j] = 0.0
            for j in range(3):
                Au[r, j] = 0.0
        for jj in range(7):  # d(S^-1 rhs) = -S^-1 dS x
            d0 = 0.0 + dHt[0, p0, jj] * x0 + dHt[0, p1, jj] * x1 + dHt[0, p2, jj] * x2
            d1 = 0.0 + dHt[1, p0, jj] * x0 + dHt[1, p1, jj] * x1 + dHt[1, p2, jj] * x2
            d2 = 0.0 + dHt[2, p0, jj] * x0 + dHt[2, p1, jj] * x1 + dHt[2, p2, jj] * x2
            Fq[p0, jj] = 0.0 - v[0] * d0 - v[1] * d1 - v[2] * d2
            Fq[p1, jj] = 0.0 - v[3] * d0 - v[4] * d1 - v[5] * d2
            Fq[p2, jj] = 0.0 - v[6] * d0 - v[7] * d1 - v[8] * d2
        for j in range(3):
            Au[p0, j] = 0.0 - v[0] * Ht_br[0, j] - v[1] * Ht_br[1, j] - v[2] * Ht_br[2, j]
            Au[p1, j] = 0.0 - v[3] * Ht_br[0, j] - v[4] * Ht_br[1, j] - v[5] * Ht_br[2, j]
            Au[p2, j] = 0.0 - v[6] * Ht_br[0, j] - v[7] * Ht_br[1, j] - v[8] * Ht_br[2, j]
        return
    # φ̇_m = z + Aᵀ λ, λ = (A Aᵀ)⁻¹ (rhs - A z)
    v, l0, l1, l2 = pinv_solve(Ht, b0, b1, b2, z, out)
    # dλ = (A Aᵀ)⁻¹ (-dA φ̇_m - A dAᵀλ);  dφ̇_m = dAᵀ λ + Aᵀ dλ  (dAᵀλ kept in Fq[:, jj])
    for jj in range(7):
        for k in range(7):
            Fq[k, jj] = 0.0 + dHt[0, k, jj] * l0 + dHt[1, k, jj] * l1 + dHt[2, k, jj] * l2
        r0 = r1 = r2 = 0.0
        for k in range(7):  # dA z + dA Aᵀλ = dA φ̇_m
            r0 -= dHt[0, k, jj] * out[k] + Ht[0, k] * Fq[k, jj]
        for k in range(7):
            r1 -= dHt[1, k, jj] * out[k] + Ht[1, k] * Fq[k, jj]
        for k in range(7):
            r2 -= dHt[2, k, jj] * out[k] + Ht[2, k] * Fq[k, jj]
        e0 = 0.0 + v[0] * r0 + v[1] * r1 + v[2] * r2
        e1 = 0.0 + v[3] * r0 + v[4] * r1 + v[5] * r2
        e2 = 0.0 + v[6] * r0 + v[7] * r1 + v[8] * r2
        for k in range(7):
            Fq[k, jj] = Fq[k, jj] + Ht[0, k] * e0 + Ht[1, k] * e1 + Ht[2, k] * e2
    # Au = -Aᵀ (A Aᵀ)⁻¹ H̃_br, Nz = E - Aᵀ (A Aᵀ)⁻¹ A; row k of G = Aᵀ (A Aᵀ)⁻¹
    for k in range(7):
        g0 = 0.0 + Ht[0, k] * v[0] + Ht[1, k] * v[3] + Ht[2, k] * v[6]
        g1 = 0.0 + Ht[0, k] * v[1] + Ht[1, k] * v[4] + Ht[2, k] * v[7]
        g2 = 0.0 + Ht[0, k] * v[2] + Ht[1, k] * v[5] + Ht[2, k] * v[8]
        for j in range(3):
            Au[k, j] = 0.0 - g0 * Ht_br[0, j] - g1 * Ht_br[1, j] - g2 * Ht_br[2, j]
        for j in range(7):
            acc = 1.0 if k == j else 0.0
            Nz[k, j] = acc - g0 * Ht[0, j] - g1 * Ht[1, j] - g2 * Ht[2, j]


@njit(cache=True, nogil=True)
def _node_jac(
    q, Rpj, ppj, axis, mass, com, inertia, p_ee_off, first_rest, w,
    Ht, Js, dHt, dJs, rel, drel, pe, rg, dpe, drg, ws,
):  # fmt: skip
    """:func:`arm_state_jac` with J*'s derivative at q, and r_h - r_g rel. (3,) with its
    derivative (3, 7) (pe, rg, dpe, drg, ws: scratch)."""
    arm_state_jac(
        q, Rpj, ppj, axis, mass, com, inertia, p_ee_off, first_rest, w,
        Ht, Js, pe, rg, dHt, dJs, dpe, drg, True, ws,
    )  # fmt: skip
    for i in range(3):
        rel[i] = pe[i] - rg[i]
        for j in range(7):
            drel[i, j] = dpe[i, j] - drg[i, j]


@njit(cache=True, nogil=True)
def kinematics_jac_batch(Q, Rpj, ppj, axis, mass, com, inertia, p_ee_off, first_rest, w):
    """:func:`arm_state_jac` at each of the N configurations Q (N,7): H̃_bm (N,3,7), J*
    (N,3,7), their angle derivatives dHt, dJs (N,3,7,7), r_h - r_g rel. (N,3) [m] (the end
    effector from the centre of mass) and its derivative (N,3,7) [m/rad]."""
    N = Q.shape[0]
    Ht = np.zeros((N, 3, 7))
    Js = np.zeros((N, 3, 7))
    dHt = np.zeros((N, 3, 7, 7))
    dJs = np.zeros((N, 3, 7, 7))
    rel = np.zeros((N, 3))
    drel = np.zeros((N, 3, 7))
    pe = np.zeros(3)
    rg = np.zeros(3)
    dpe = np.zeros((3, 7))
    drg = np.zeros((3, 7))
    ws = jac_workspace()
    for n in range(N):
        _node_jac(
            Q[n], Rpj, ppj, axis, mass, com, inertia, p_ee_off, first_rest, w,
            Ht[n], Js[n], dHt[n], dJs[n], rel[n], drel[n], pe, rg, dpe, drg, ws,
        )  # fmt: skip
    return Ht, Js, dHt, dJs, rel, drel


@njit(cache=True, nogil=True)
def rates_jac_batch(Ht, dHt, Ht_br, U, Z, mode, piv):
    """:func:`rates_jac` at each of N samples (H̃_bm (N,3,7), dHt (N,3,7,7), wheel rates U
    (N,3), null-space rates Z (N,7) or (0,7)): φ̇_m (N,7), Fq (N,7,7), Au (N,7,3), Nz (N,7,7)."""
    N = Ht.shape[0]
    has_z = Z.shape[0] > 0
    dq = np.zeros((N, 7))
    Fq = np.zeros((N, 7, 7))
    Au = np.zeros((N, 7, 3))
    Nz = np.zeros((N, 7, 7))
    empty = np.zeros(0)
    for n in range(N):
        zz = Z[n] if has_z else empty
        rates_jac(Ht[n], dHt[n], Ht_br, U[n], zz, mode, piv, dq[n], Fq[n], Au[n], Nz[n])
    return dq, Fq, Au, Nz


@njit(cache=True, nogil=True)
def stage_jacobians(
    Ys, U, Z, lo, hi, mode, piv, Ht_br, Rpj, ppj, axis, mass, com, inertia, p_ee_off,
    first_rest, w, Fq, Au, Nz, Htn, Jsn, dHtn, dJsn, rel, drel,
):  # fmt: skip
    """Eq. (3)'s derivatives at the RK4 stage angles Ys[lo:hi] of a rollout (the rows of
    :func:`dmc._kernels.rollout_wheels`'s Ys (4N+1, 7): stage s of step k at row 4k+s), for
    :func:`stage_sensitivities`: at each stage i < 4N, Fq[i] (7,7) = ∂φ̇_m/∂φ_m, Au[i] (7,3)
    and Nz[i] (7,7) of :func:`rates_jac` with the stage's rates U[i] (3,), Z[i] (7,) (or Z
    (0, 7)). At each node (rows 4k, and 4N) also :func:`kinematics_jac_batch`'s H̃_bm, J*,
    dHt, dJs, r_h - r_g rel. and its derivative, into row k of Htn (N+1,3,7), Jsn, dHtn
    (N+1,3,7,7), dJsn, rel (N+1,3), drel (N+1,3,7).

    The stages are independent of each other, so two threads can share the rows (lo, hi).
    """
    has_z = Z.shape[0] > 0
    last = U.shape[0]
    Ht = np.zeros((3, 7))
    Js = np.zeros((3, 7))
    pe = np.zeros(3)
    rg = np.zeros(3)
    dHt = np.zeros((3, 7, 7))
    dJs = np.zeros((3, 7, 7))
    dpe = np.zeros((3, 7))
    drg = np.zeros((3, 7))
    dq = np.zeros(7)
    empty = np.zeros(0)
    ws = jac_workspace()
    for i in range(lo, hi):
        if i % 4 == 0:  # a node: everything kept
            n = i // 4
            _node_jac(
                Ys[i], Rpj, ppj, axis, mass, com, inertia, p_ee_off, first_rest, w,
                Htn[n], Jsn[n], dHtn[n], dJsn[n], rel[n], drel[n], pe, rg, dpe, drg, ws,
            )  # fmt: skip
            if i < last:
                zz = Z[i] if has_z else empty
                rates_jac(Htn[n], dHtn[n], Ht_br, U[i], zz, mode, piv, dq, Fq[i], Au[i], Nz[i])
        else:
            arm_state_jac(
                Ys[i], Rpj, ppj, axis, mass, com, inertia, p_ee_off, first_rest, w,
                Ht, Js, pe, rg, dHt, dJs, dpe, drg, False, ws,
            )  # fmt: skip
            zz = Z[i] if has_z else empty
            rates_jac(Ht, dHt, Ht_br, U[i], zz, mode, piv, dq, Fq[i], Au[i], Nz[i])


@njit(cache=True, nogil=True)
def stage_sensitivities(Fq, Au, Nz, Bst, su, sz, h, has_z):
    """The forward sensitivities S = dφ_m/dx (N+1, 7, nx) of eq. (3)'s RK4 rollout to the
    profiles' scaled control points x, from :func:`stage_jacobians`'s Fq, Au, Nz (4N, ...).

    The right-hand side f(φ_m, t) = A(φ_m) φ̇_r(t) + N(φ_m) ζ̇(t) is linear in the rates, which
    are linear in x (φ̇_r(t) = su B(t) C_r, ζ̇ likewise), so at every RK4 stage
    df/dx = (∂f/∂φ_m) S + [A ⊗ su B(t), N ⊗ sz B(t)]; the stages combine as RK4's do.
    Bst: (4N, M1) basis values at the stage times for the M1 free control points;
    x = [C_r (M1, 3) row-major, C_z (M1, 7) row-major if ``has_z``]; h: (N,) steps [s].
    """
    N = h.shape[0]
    M1 = Bst.shape[1]
    nx = M1 * 3 + (M1 * 7 if has_z else 0)
    S = np.zeros((N + 1, 7, nx))
    Sy = np.zeros((7, nx))
    Ss = np.zeros((7, nx))
    dk = np.zeros((4, 7, nx))
    for n in range(N):
        for s in range(4):
            idx = 4 * n + s
            if s == 0:
                Ss[:, :] = Sy
            else:
                fac = h[n] * (0.5 if s < 3 else 1.0)
                for j in range(7):
                    for c in range(nx):
                        Ss[j, c] = Sy[j, c] + fac * dk[s - 1, j, c]
            for r in range(7):
                for c in range(nx):
                    acc = 0.0
                    for j in range(7):
                        acc += Fq[idx, r, j] * Ss[j, c]
                    dk[s, r, c] = acc
                for m in range(M1):
                    b = Bst[idx, m]
                    if b == 0.0:
                        continue
                    for j in range(3):
                        dk[s, r, m * 3 + j] += Au[idx, r, j] * su * b
                    if has_z:
                        off = M1 * 3 + m * 7
                        for k in range(7):
                            dk[s, r, off + k] += Nz[idx, r, k] * sz * b
        for j in range(7):
            for c in range(nx):
                Sy[j, c] += (
                    h[n] / 6.0 * (dk[0, j, c] + 2.0 * dk[1, j, c] + 2.0 * dk[2, j, c] + dk[3, j, c])
                )
                S[n + 1, j, c] = Sy[j, c]
    return S


@njit(cache=True, nogil=True)
def sample_chain_rule(G, dqdx, samples):
    """Rows G[i] @ dqdx[samples[i]] (I, nx): the derivative by the decision variables of
    quantities with gradients G (I, 7) in the arm angles of the samples ``samples`` (I,),
    whose angles have derivatives dqdx (N, 7, nx) (without gathering an (I, 7, nx) copy)."""
    n_items, nx = G.shape[0], dqdx.shape[2]
    out = np.zeros((n_items, nx))
    for i in range(n_items):
        s = samples[i]
        for j in range(7):
            g = G[i, j]
            for k in range(nx):
                out[i, k] += g * dqdx[s, j, k]
    return out


@njit(cache=True, nogil=True)
def _path_terms(v, Js, Dvq, wt, eps, gJ, gD):
    """One sample's share of the path length Σ wt |v|_ε (|v|_ε = sqrt(|v|² + eps²)): returns
    wt |v|_ε and fills the weights of its gradient, gJ (7,) = (wt / |v|_ε) vᵀ J* (on dφ̇_m/dx)
    and gD (7,) = (wt / |v|_ε) vᵀ ∂v/∂φ_m (on dφ_m/dx), from the end-effector velocity v (3,),
    J* (3, 7) and ∂v/∂φ_m at fixed rates Dvq (3, 7)."""
    speed = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + eps * eps)
    w = wt / speed
    for j in range(7):
        g = 0.0
        h = 0.0
        for i in range(3):
            g += v[i] * Js[i, j]
            h += v[i] * Dvq[i, j]
        gJ[j] = w * g
        gD[j] = w * h
    return wt * speed


@njit(cache=True, nogil=True)
def _velocity_by_angles(dJs, dq, out):
    """out (3, 7) = ∂v/∂φ_m at fixed rates, (∂J*/∂φ_m) φ̇_m, of the end-effector velocity
    v = J* φ̇_m at one sample: dJs (3, 7, 7) [m/rad], dq (7,) [rad/s]."""
    for i in range(3):
        for l in range(7):
            acc = 0.0
            for j in range(7):
                acc += dJs[i, j, l] * dq[j]
            out[i, l] = acc


@njit(cache=True, nogil=True)
def wheel_chain_rule(Js, dJs, dq, Fq, Au, Nz, B1, S, wts, eps, scale_w, scale_z, has_z):
    """The chain rule of C2-C4's outputs at the N nodes of the optimizer's grid, in one pass
    (no (N, 3, nx) temporaries): with the angles' sensitivities S = dφ_m/dx (N, 7, nx), the
    arm rates φ̇_m (N, 7) and their derivatives Fq = ∂φ̇_m/∂φ_m (N, 7, 7), Au = ∂φ̇_m/∂φ̇_r
    (N, 7, 3), Nz = ∂φ̇_m/∂ζ̇ (N, 7, 7) (C4, ``has_z``), the spline basis B1 (N, M1) of the
    control points in x (x: the wheel rates' M1 x 3, knot by knot, times ``scale_w``, then
    C4's ζ̇ M1 x 7 times ``scale_z``), J* (N, 3, 7) and ∂J*/∂φ_m dJs (N, 3, 7, 7):
    Ddq = dφ̇_m/dx (N, 7, nx), the end-effector velocity v = J* φ̇_m (N, 3), the path length
    Σ wts |v|_ε (|v|_ε = sqrt(|v|² + eps²)) and its gradient (nx,), and dv/dx at the last node
    (3, nx)."""
    N, M1 = B1.shape
    nx = S.shape[2]
    Ddq = np.zeros((N, 7, nx))
    v = np.zeros((N, 3))
    d_obj = np.zeros(nx)
    Dv_last = np.zeros((3, nx))
    obj = 0.0
    Dvq = np.zeros((3, 7))  # ∂v/∂φ_m at fixed rates: (∂J*/∂φ_m) φ̇_m
    gv = np.zeros(7)  # the path length's weight times vᵀ J*, on Ddq
    hv = np.zeros(7)  # ... times vᵀ ∂v/∂φ_m, on S
    for n in range(N):
        for i in range(7):  # Ddq = Fq S + (the direct dependence on x at fixed angles)
            for k in range(nx):
                acc = 0.0
                for j in range(7):
                    acc += Fq[n, i, j] * S[n, j, k]
                Ddq[n, i, k] = acc
            for m in range(M1):
                b = B1[n, m]
                for j in range(3):
                    Ddq[n, i, 3 * m + j] += Au[n, i, j] * b * scale_w
                if has_z:
                    for j in range(7):
                        Ddq[n, i, 3 * M1 + 7 * m + j] += Nz[n, i, j] * b * scale_z
        for i in range(3):
            acc = 0.0
            for j in range(7):
                acc += Js[n, i, j] * dq[n, j]
            v[n, i] = acc
        _velocity_by_angles(dJs[n], dq[n], Dvq)
        obj += _path_terms(v[n], Js[n], Dvq, wts[n], eps, gv, hv)
        for j in range(7):
            for k in range(nx):
                d_obj[k] += gv[j] * Ddq[n, j, k] + hv[j] * S[n, j, k]
    n = N - 1
    for i in range(3):
        for k in range(nx):
            acc = 0.0
            for j in range(7):
                acc += Js[n, i, j] * Ddq[n, j, k] + Dvq[i, j] * S[n, j, k]
            Dv_last[i, k] = acc
    return Ddq, v, obj, d_obj, Dv_last


@njit(cache=True, nogil=True)
def c1_chain_rule(Ht, Js, dHt, dJs, dq, Hbr_inv, A1, B1, wts, eps, scale):
    """C1's outputs at its N samples and their derivatives by x, in one pass: the angles are
    φ_m(t_0) + A1 C and the rates B1 C (A1, B1 (N, M1): the spline's integral and value at
    the samples for the M1 free control points; x = C (M1, 7) row-major / ``scale``). From the
    kinematics at the samples (H̃_bm, J* (N, 3, 7) and their angle derivatives dHt, dJs (N, 3,
    7, 7)), the arm rates φ̇_m (N, 7) and H̃_br⁻¹ (3, 3): the wheel rates eq. (4) gives
    u = -H̃_br⁻¹ H̃_bm φ̇_m (N, 3) and du/dx (N, 3, nx), the end-effector velocity v = J* φ̇_m
    (N, 3), the path length Σ wts |v|_ε (|v|_ε = sqrt(|v|² + eps²)), its gradient (nx,) and
    dv/dx at the last sample (3, nx)."""
    N, M1 = A1.shape
    nx = M1 * 7
    u = np.zeros((N, 3))
    v = np.zeros((N, 3))
    Ju = np.zeros((N, 3, nx))
    d_obj = np.zeros(nx)
    Jv_last = np.zeros((3, nx))
    obj = 0.0
    Hq = np.zeros((3, 7))  # ∂(H̃_bm φ̇_m)/∂φ_m at fixed rates
    Duq = np.zeros((3, 7))
    Dudq = np.zeros((3, 7))
    Dvq = np.zeros((3, 7))
    ga = np.zeros(7)  # the path length's weight times vᵀ ∂v/∂φ_m (on A1)
    gb = np.zeros(7)  # ... times vᵀ J* (on B1)
    for n in range(N):
        for i in range(3):
            for l in range(7):
                acc = 0.0
                for k in range(7):
                    acc += dHt[n, i, k, l] * dq[n, k]
                Hq[i, l] = acc
        for a in range(3):
            acc_u = 0.0
            acc_v = 0.0
            for k in range(7):
                h = 0.0
                for i in range(3):
                    h += Hbr_inv[a, i] * Ht[n, i, k]
                Dudq[a, k] = -h
                acc_u -= h * dq[n, k]
                acc_v += Js[n, a, k] * dq[n, k]
            u[n, a] = acc_u
            v[n, a] = acc_v
            for l in range(7):
                h = 0.0
                for i in range(3):
                    h += Hbr_inv[a, i] * Hq[i, l]
                Duq[a, l] = -h
        _velocity_by_angles(dJs[n], dq[n], Dvq)
        for a in range(3):
            for m in range(M1):
                am = A1[n, m] * scale
                bm = B1[n, m] * scale
                for j in range(7):
                    Ju[n, a, 7 * m + j] = Duq[a, j] * am + Dudq[a, j] * bm
        obj += _path_terms(v[n], Js[n], Dvq, wts[n], eps, gb, ga)
        for m in range(M1):
            am = A1[n, m] * scale
            bm = B1[n, m] * scale
            for j in range(7):
                d_obj[7 * m + j] += ga[j] * am + gb[j] * bm
        if n == N - 1:
            for a in range(3):
                for m in range(M1):
                    am = A1[n, m] * scale
                    bm = B1[n, m] * scale
                    for j in range(7):
                        Jv_last[a, 7 * m + j] = Dvq[a, j] * am + Js[n, a, j] * bm
    return u, v, Ju, obj, d_obj, Jv_last


@njit(cache=True, nogil=True)
def c1_sample_rows(G, A1, samples, scale):
    """C1's rows (I, M1 7) for quantities with gradients G (I, 7) in the arm angles of the
    samples ``samples`` (I,): φ_m(t_n) = φ_m(t_0) + Σ_m A1[n, m] C_m is linear in the control
    points, so row i is the outer product A1[samples[i]] ⊗ G[i] times ``scale``."""
    n_items, M1 = G.shape[0], A1.shape[1]
    out = np.zeros((n_items, M1 * 7))
    for i in range(n_items):
        s = samples[i]
        for m in range(M1):
            a = A1[s, m] * scale
            if a == 0.0:
                continue
            for j in range(7):
                out[i, 7 * m + j] = a * G[i, j]
    return out
