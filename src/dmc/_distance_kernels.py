"""Compiled signed distances (numba) between capsules and boxes, for real or complex
(complex-step) arguments.

Every branch is decided on real parts, and every quantity that follows (closest-point
parameters included) is computed in the argument's own arithmetic, so a complex step through
these functions gives the exact derivative of the distance wherever it is differentiable.

* :func:`seg_seg_sq`: squared distance between two segments (Ericson, *Real-Time Collision
  Detection*, 5.1.9).
* :func:`seg_box_sd`: the least signed distance from a segment to an axis-aligned box centred at
  the origin: outside, the exact minimum of the (piecewise quadratic) squared distance; when the
  segment enters the box, the minimum of the (piecewise linear) interior signed distance.
* :func:`clearances`: every requested pair for a batch of arm configurations.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from dmc._kernels import arm_frames

TINY = 1e-24  # [m^2] keeps sqrt differentiable where two axis segments cross


@njit(cache=True, nogil=True, inline="always")
def _clamp01(x):
    if x.real < 0.0:
        return 0.0 * x
    if x.real > 1.0:
        return 0.0 * x + 1.0
    return x


@njit(cache=True, nogil=True)
def seg_seg_sq(p1, q1, p2, q2):
    """Squared distance [m^2] between segments p1-q1 and p2-q2 (each (3,)); scalar
    arithmetic throughout (no temporary arrays: this runs for every pair at every sample)."""
    d1x, d1y, d1z = q1[0] - p1[0], q1[1] - p1[1], q1[2] - p1[2]
    d2x, d2y, d2z = q2[0] - p2[0], q2[1] - p2[1], q2[2] - p2[2]
    rx, ry, rz = p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    zero = 0.0 * a
    eps = 1e-14
    if a.real <= eps and e.real <= eps:
        s = zero
        t = zero
    elif a.real <= eps:
        s = zero
        t = _clamp01(f / e)
    else:
        c = d1x * rx + d1y * ry + d1z * rz
        if e.real <= eps:
            t = zero
            s = _clamp01(-c / a)
        else:
            b = d1x * d2x + d1y * d2y + d1z * d2z
            denom = a * e - b * b
            if denom.real > 1e-12 * a.real * e.real:
                s = _clamp01((b * f - c * e) / denom)
            else:
                s = zero
            t = (b * s + f) / e
            if t.real < 0.0:
                t = zero
                s = _clamp01(-c / a)
            elif t.real > 1.0:
                t = zero + 1.0
                s = _clamp01((b - c) / a)
    gx = rx + d1x * s - d2x * t
    gy = ry + d1y * s - d2y * t
    gz = rz + d1z * s - d2z * t
    return zero + gx * gx + gy * gy + gz * gz


@njit(cache=True, nogil=True)
def _outside_sq(a, d, h, s):
    """Squared distance from a + s d to the box [-h, h] (outside part only)."""
    acc = 0.0 * a[0]
    for i in range(3):
        p = a[i] + s * d[i]
        if p.real > h[i]:
            acc += (p - h[i]) * (p - h[i])
        elif p.real < -h[i]:
            acc += (p + h[i]) * (p + h[i])
    return acc


@njit(cache=True, nogil=True)
def _inside_sd(a, d, h, s):
    """Interior signed distance max_i(|p_i| - h_i) at p = a + s d."""
    best = a[0] * 0.0 - 1e300
    for i in range(3):
        p = a[i] + s * d[i]
        v = p - h[i] if p.real >= 0.0 else -p - h[i]
        if v.real > best.real:
            best = v
    return best


@njit(cache=True, nogil=True)
def seg_box_sd(a, b, h):
    """Least signed distance [m] from segment a-b (box frame, each (3,)) to the box with half
    extents h (3,) centred at the origin; negative when the segment enters the box."""
    return _seg_box_sd(a, b, h, np.empty(23, dtype=a.dtype))


@njit(cache=True, nogil=True)
def _seg_box_sd(a, b, h, work):
    """:func:`seg_box_sd` with its scratch space ``work`` (23,) of a's dtype given (the
    kernels run it for every pair at every sample: no allocation per call)."""
    d = work[0:3]
    for i in range(3):
        d[i] = b[i] - a[i]
    zero = 0.0 * a[0]
    # breakpoints of the piecewise quadratic outside distance: p_i(s) = +-h_i
    bp = work[3:11]
    nb = 0
    bp[nb] = zero
    nb += 1
    bp[nb] = zero + 1.0
    nb += 1
    for i in range(3):
        if abs(d[i].real) > 1e-15:
            for sg in (-1.0, 1.0):
                s = (sg * h[i] - a[i]) / d[i]
                if 0.0 < s.real < 1.0:
                    bp[nb] = s
                    nb += 1
    for i in range(1, nb):  # insertion sort on the real parts
        x = bp[i]
        j = i - 1
        while j >= 0 and bp[j].real > x.real:
            bp[j + 1] = bp[j]
            j -= 1
        bp[j + 1] = x
    best = zero + 1e300
    for k in range(nb - 1):
        s0, s1 = bp[k], bp[k + 1]
        if s1.real - s0.real <= 1e-15:
            continue
        mid = 0.5 * (s0.real + s1.real)
        num = zero
        den = zero
        for i in range(3):
            p = a[i].real + mid * d[i].real
            if p > h[i]:
                num += (a[i] - h[i]) * d[i]
                den += d[i] * d[i]
            elif p < -h[i]:
                num += (a[i] + h[i]) * d[i]
                den += d[i] * d[i]
        if den.real > 0.0:
            s = -num / den
            if s.real < s0.real:
                s = s0
            elif s.real > s1.real:
                s = s1
        else:
            s = s0
        v = _outside_sq(a, d, h, s)
        if v.real < best.real:
            best = v
    for s in (bp[0], bp[nb - 1]):
        v = _outside_sq(a, d, h, s)
        if v.real < best.real:
            best = v
    if best.real > 1e-30:
        return np.sqrt(best)
    # the segment touches or enters the box: minimise max of six affine functions of s
    al = work[11:17]
    be = work[17:23]
    for i in range(3):
        al[2 * i] = a[i] - h[i]
        be[2 * i] = d[i]
        al[2 * i + 1] = -a[i] - h[i]
        be[2 * i + 1] = -d[i]
    inside = _inside_sd(a, d, h, zero)
    v = _inside_sd(a, d, h, zero + 1.0)
    if v.real < inside.real:
        inside = v
    for j in range(6):
        for k in range(j + 1, 6):
            db = be[j] - be[k]
            if abs(db.real) > 1e-15:
                s = (al[k] - al[j]) / db
                if 0.0 <= s.real <= 1.0:
                    v = _inside_sd(a, d, h, s)
                    if v.real < inside.real:
                        inside = v
    return inside


@njit(cache=True, nogil=True)
def _frames(q, tRm, tpm, r_g0, arm, R, p):
    """Kernel frames relative to the base at arm angles q (7,): R (9, 3, 3), p (9, 3) (0 the
    base, 1..7 the links, 8 the target at pose (tRm, tpm) in the inertial frame, placed as DMC
    places the chaser: attitude fixed, centre of mass at r_g0)."""
    Rpj, ppj, axis, mass, com, first_rest, w = arm
    dt = q.dtype
    rg = np.zeros(3, dt)
    for i in range(3):
        for j in range(3):
            R[0, i, j] = 1.0 if i == j else 0.0
        p[0, i] = 0.0
    arm_frames(q, Rpj, ppj, axis, R[1:8], p[1:8])
    for i in range(3):
        rg[i] = first_rest[i]
    for k in range(7):
        for i in range(3):
            acc = p[k + 1, i]
            for j in range(3):
                acc += R[k + 1, i, j] * com[k, j]
            rg[i] += mass[k] * acc
    for i in range(3):  # target pose relative to the base: x_rel = x_world - r_b
        p[8, i] = tpm[i] - r_g0[i] + rg[i] / w
        for j in range(3):
            R[8, i, j] = tRm[i, j]


@njit(cache=True, nogil=True, inline="always")
def _point_row(R, p, bd, V, k, out, o):
    """out[o] = p[bd] + R[bd] V[k]: point k of V (n, 3), in kernel frame bd, in the base
    frame (rows by index: views cost ~15 % in the all-pairs kernel)."""
    for i in range(3):
        acc = p[bd, i]
        for j in range(3):
            acc += R[bd, i, j] * V[k, j]
        out[o, i] = acc


@njit(cache=True, nogil=True, inline="always")
def _box_pose(R, p, bd, box_R, box_c, k, BR, Bo, o):
    """BR[o] = R[bd] box_R[k], Bo[o] = p[bd] + R[bd] box_c[k]: box k, of kernel frame bd,
    placed in the base frame."""
    _point_row(R, p, bd, box_c, k, Bo, o)
    for i in range(3):
        for j in range(3):
            acc = 0.0 * R[0, 0, 0]
            for l in range(3):
                acc += R[bd, i, l] * box_R[k, l, j]
            BR[o, i, j] = acc


@njit(cache=True, nogil=True)
def _place(R, p, shapes, A, Bc, BR, Bo):
    """Capsule end points A, Bc (C, 3) and box poses BR (K, 3, 3), Bo (K, 3) in the base frame."""
    cap_body, cap_a, cap_b, _, box_body, box_R, box_c = shapes[:7]
    for c in range(cap_body.shape[0]):
        _point_row(R, p, cap_body[c], cap_a, c, A, c)
        _point_row(R, p, cap_body[c], cap_b, c, Bc, c)
    for k in range(box_body.shape[0]):
        _box_pose(R, p, box_body[k], box_R, box_c, k, BR, Bo, k)


@njit(cache=True, nogil=True)
def _pair_distance(n, shapes, A, Bc, BR, Bo, a_l, b_l, work):
    """Signed distance [m] of pair n from the placed primitives (a_l, b_l (3,), work (23,):
    scratch space)."""
    cap_r, box_h = shapes[3], shapes[7]
    pair_kind, pair_i, pair_j = shapes[8], shapes[9], shapes[10]
    i = pair_i[n]
    j = pair_j[n]
    if pair_kind[n] == 0:
        d2 = seg_seg_sq(A[i], Bc[i], A[j], Bc[j])
        return np.sqrt(d2 + TINY) - cap_r[i] - cap_r[j]
    for r in range(3):  # end points in the box frame
        acc_a = 0.0 * A[0, 0]
        acc_b = 0.0 * A[0, 0]
        for l in range(3):
            acc_a += BR[j, l, r] * (A[i, l] - Bo[j, l])
            acc_b += BR[j, l, r] * (Bc[i, l] - Bo[j, l])
        a_l[r] = acc_a
        b_l[r] = acc_b
    return _seg_box_sd(a_l, b_l, box_h[j], work) - cap_r[i]


@njit(cache=True, nogil=True)
def clearances(Q, tR, tp, r_g0, arm, shapes):
    """Signed distances D (M, P) [m] of the P pairs at M arm configurations Q (M, 7).

    Bodies: 0 the base, 1..7 the arm links (end-effector shapes are given in link 7's frame),
    8 the target, whose pose in the inertial frame is (tR (M, 3, 3), tp (M, 3)). The chaser is
    placed as DMC places it: attitude fixed, centre of mass at r_g0 (3,). Pair kind 0 is
    capsule i - capsule j, kind 1 capsule i - box j. ``arm``: (R_pj, p_pj, axis, mass, com,
    Σ m c of base and wheels, w) of the arm; ``shapes``: the flat arrays of
    ``dmc.collision.CollisionModel`` (capsules, boxes, then the pairs).
    """
    M = Q.shape[0]
    P = shapes[8].shape[0]
    C = shapes[0].shape[0]
    K = shapes[4].shape[0]
    dt = Q.dtype
    D = np.zeros((M, P), dt)
    R = np.zeros((9, 3, 3), dt)
    p = np.zeros((9, 3), dt)
    A = np.zeros((C, 3), dt)
    Bc = np.zeros((C, 3), dt)
    BR = np.zeros((K, 3, 3), dt)
    Bo = np.zeros((K, 3), dt)
    a_l = np.zeros(3, dt)
    b_l = np.zeros(3, dt)
    work = np.zeros(23, dt)
    for m in range(M):
        _frames(Q[m], tR[m], tp[m], r_g0, arm, R, p)
        _place(R, p, shapes, A, Bc, BR, Bo)
        for n in range(P):
            D[m, n] = _pair_distance(n, shapes, A, Bc, BR, Bo, a_l, b_l, work)
    return D


@njit(cache=True, nogil=True)
def _all_frames(Q, tR, tp, r_g0, arm):
    """:func:`_frames` at each of the M real configurations Q (M, 7): Rs (M, 9, 3, 3), ps
    (M, 9, 3)."""
    M = Q.shape[0]
    Rs = np.zeros((M, 9, 3, 3))
    ps = np.zeros((M, 9, 3))
    for m in range(M):
        _frames(Q[m], tR[m], tp[m], r_g0, arm, Rs[m], ps[m])
    return Rs, ps


@njit(cache=True, nogil=True)
def _scratch(shapes):
    """Scratch space of :func:`_place` and :func:`_pair_distance` (real): A, Bc (C, 3), BR
    (K, 3, 3), Bo (K, 3), a_l, b_l (3,), work (23,)."""
    C = shapes[0].shape[0]
    K = shapes[4].shape[0]
    return (
        np.zeros((C, 3)), np.zeros((C, 3)), np.zeros((K, 3, 3)), np.zeros((K, 3)),
        np.zeros(3), np.zeros(3), np.zeros(23),
    )  # fmt: skip


@njit(cache=True, nogil=True)
def _interval_motion(Rs, ps, m0, m1, rho, delta):
    """delta (2, 9) [m]: how far each frame's primitives move at the configurations strictly
    between m0 and m1 from their place at m0 (row 0) and at m1 (row 1): the frame origin's
    displacement plus 2 sin(θ/2) ρ_f for its rotation θ (frames Rs (M, 9, 3, 3), ps (M, 9, 3);
    ρ (9,) the farthest point of each frame's primitives from its origin)."""
    for e in range(2):
        ma = m0 if e == 0 else m1
        for f in range(9):
            worst = 0.0
            for m in range(m0 + 1, m1):
                dp = 0.0
                tr = 0.0  # trace of R(m) R(ma)^T
                for i in range(3):
                    dp += (ps[m, f, i] - ps[ma, f, i]) ** 2
                    for j in range(3):
                        tr += Rs[m, f, i, j] * Rs[ma, f, i, j]
                chord = np.sqrt(max(0.0, 3.0 - tr))  # |R - R_a| = 2 sin(θ/2)
                v = np.sqrt(dp) + chord * rho[f]
                if v > worst:
                    worst = v
            delta[e, f] = worst


@njit(cache=True, nogil=True)
def _pair_frames(shapes):
    """The kernel frames (P,), (P,) of each pair's two primitives."""
    cap_body, box_body = shapes[0], shapes[4]
    pair_kind, pair_i, pair_j = shapes[8], shapes[9], shapes[10]
    P = pair_kind.shape[0]
    fi = np.zeros(P, np.int64)
    fj = np.zeros(P, np.int64)
    for n in range(P):
        fi[n] = cap_body[pair_i[n]]
        fj[n] = cap_body[pair_j[n]] if pair_kind[n] == 0 else box_body[pair_j[n]]
    return fi, fj


@njit(cache=True, nogil=True)
def clearances_below(Q, tR, tp, r_g0, arm, shapes, stride, rho, thr):
    """:func:`clearances` (M, P) [m] where a distance may be below ``thr`` [m]; +inf where it
    is sure not to be (real Q only). Every pair is evaluated at every ``stride``-th
    configuration and at the last (the anchors); between two anchors a pair is evaluated only
    if its distance at either of them, less how far its two frames can have moved from there
    (the bound of :func:`least_clearance_dense`), is at most ``thr``."""
    M = Q.shape[0]
    P = shapes[8].shape[0]
    Rs, ps = _all_frames(Q, tR, tp, r_g0, arm)
    A, Bc, BR, Bo, a_l, b_l, work = _scratch(shapes)
    D = np.full((M, P), np.inf)
    n_anchor = (M - 2) // stride + 2  # 0, stride, 2 stride, ... and M - 1
    anchors = np.zeros(n_anchor, np.int64)
    for k in range(n_anchor - 1):
        anchors[k] = k * stride
    anchors[n_anchor - 1] = M - 1
    for k in range(n_anchor):
        m = anchors[k]
        _place(Rs[m], ps[m], shapes, A, Bc, BR, Bo)
        for n in range(P):
            D[m, n] = _pair_distance(n, shapes, A, Bc, BR, Bo, a_l, b_l, work)
    fi, fj = _pair_frames(shapes)
    delta = np.zeros((2, 9))
    cand = np.zeros(P, np.int64)
    for k in range(n_anchor - 1):
        m0, m1 = anchors[k], anchors[k + 1]
        if m1 - m0 < 2:
            continue
        _interval_motion(Rs, ps, m0, m1, rho, delta)
        n_cand = 0
        for n in range(P):
            lb0 = D[m0, n] - delta[0, fi[n]] - delta[0, fj[n]]
            lb1 = D[m1, n] - delta[1, fi[n]] - delta[1, fj[n]]
            if max(lb0, lb1) <= thr:
                cand[n_cand] = n
                n_cand += 1
        for m in range(m0 + 1, m1):
            if n_cand == 0:
                break
            _place(Rs[m], ps[m], shapes, A, Bc, BR, Bo)
            for c in range(n_cand):
                n = cand[c]
                D[m, n] = _pair_distance(n, shapes, A, Bc, BR, Bo, a_l, b_l, work)
    return D


@njit(cache=True, nogil=True)
def least_clearance_dense(Q, tR, tp, r_g0, arm, shapes, stride, rho):
    """The least signed distance over every pair at M real configurations Q (M, 7) (target
    poses tR (M, 3, 3), tp (M, 3)), the same as ``clearances(...).min()`` but without
    evaluating the (interval, pair) combinations that cannot hold it.

    Every ``stride``-th configuration is an anchor (M - 1 divisible by stride); all pairs are
    evaluated there. Between two anchors, frame f moves its primitives by at most
    δ_f = max |p_f - p_f(anchor)| + 2 sin(θ/2) ρ_f (θ its rotation from the anchor, ``rho``
    (9,) [m] the farthest point of its primitives from its origin), and a signed distance of
    two convex shapes changes by at most the sum of their displacements. So a pair whose
    distance at either anchor, less the two frames' δ, exceeds the least distance found at
    the anchors cannot hold the minimum inside the interval and is skipped there.
    Returns (least distance [m], its pair, its configuration index, the least distance at
    each anchor (M // stride + 1,) [m]).
    """
    M = Q.shape[0]
    P = shapes[8].shape[0]
    Rs, ps = _all_frames(Q, tR, tp, r_g0, arm)
    A, Bc, BR, Bo, a_l, b_l, work = _scratch(shapes)
    n_anchor = (M - 1) // stride + 1
    Da = np.zeros((n_anchor, P))
    at_anchor = np.full(n_anchor, np.inf)
    best = np.inf
    best_n = 0
    best_m = 0
    for k in range(n_anchor):
        m = k * stride
        _place(Rs[m], ps[m], shapes, A, Bc, BR, Bo)
        for n in range(P):
            d = _pair_distance(n, shapes, A, Bc, BR, Bo, a_l, b_l, work)
            Da[k, n] = d
            if d < at_anchor[k]:
                at_anchor[k] = d
            if d < best:
                best, best_n, best_m = d, n, m
    fi, fj = _pair_frames(shapes)
    delta = np.zeros((2, 9))
    cand = np.zeros(P, np.int64)
    for k in range(n_anchor - 1):
        m0 = k * stride
        _interval_motion(Rs, ps, m0, m0 + stride, rho, delta)
        n_cand = 0
        for n in range(P):
            lb0 = Da[k, n] - delta[0, fi[n]] - delta[0, fj[n]]
            lb1 = Da[k + 1, n] - delta[1, fi[n]] - delta[1, fj[n]]
            if max(lb0, lb1) <= best:
                cand[n_cand] = n
                n_cand += 1
        if n_cand == 0:
            continue
        for m in range(m0 + 1, m0 + stride):
            _place(Rs[m], ps[m], shapes, A, Bc, BR, Bo)
            for c in range(n_cand):
                n = cand[c]
                d = _pair_distance(n, shapes, A, Bc, BR, Bo, a_l, b_l, work)
                if d < best:
                    best, best_n, best_m = d, n, m
    return best, best_n, best_m, at_anchor


@njit(cache=True, nogil=True)
def _arm_jacobian_data(q, Rpj, ppj, axis, mass, com, first_rest, w, R, p, k_ax, JG):
    """Frames (R (9, 3, 3), p (9, 3): base, links 1..7; slot 8 is the target's), joint axes
    k_ax (7, 3) and the centre-of-mass Jacobian JG (3, 7) = d r_g / d q; returns r_g (3,)."""
    for i in range(3):
        for j in range(3):
            R[0, i, j] = 1.0 if i == j else 0.0
        p[0, i] = 0.0
    arm_frames(q, Rpj, ppj, axis, R[1:8], p[1:8])
    c = np.zeros((7, 3))
    for k in range(7):
        for i in range(3):
            acc = 0.0
            acc_c = p[k + 1, i]
            for j in range(3):
                acc += R[k + 1, i, j] * axis[k, j]
                acc_c += R[k + 1, i, j] * com[k, j]
            k_ax[k, i] = acc
            c[k, i] = acc_c
    F = np.zeros(3)
    M = 0.0
    rg = np.zeros(3)
    for i in range(3):
        rg[i] = first_rest[i]
    for k in range(6, -1, -1):
        M += mass[k]
        for i in range(3):
            F[i] += mass[k] * c[k, i]
        d = F - M * p[k + 1]
        JG[0, k] = (k_ax[k, 1] * d[2] - k_ax[k, 2] * d[1]) / w
        JG[1, k] = (k_ax[k, 2] * d[0] - k_ax[k, 0] * d[2]) / w
        JG[2, k] = (k_ax[k, 0] * d[1] - k_ax[k, 1] * d[0]) / w
    for i in range(3):
        rg[i] += F[i]
        rg[i] /= w
    return rg


@njit(cache=True, nogil=True)
def _point_jacobian(frame, x, p, k_ax, JG, sign, G):
    """G += sign * d x / d q (7,) contracted later: fills G (3, 7) for a point x fixed to a
    kernel frame (0 base: still; 1..7 link k: joints 1..k; 8 target: moves with r_g)."""
    if frame == 8:
        for i in range(3):
            for j in range(7):
                G[i, j] += sign * JG[i, j]
        return
    for j in range(frame):
        a = k_ax[j]
        d0 = x[0] - p[j + 1, 0]
        d1 = x[1] - p[j + 1, 1]
        d2 = x[2] - p[j + 1, 2]
        G[0, j] += sign * (a[1] * d2 - a[2] * d1)
        G[1, j] += sign * (a[2] * d0 - a[0] * d2)
        G[2, j] += sign * (a[0] * d1 - a[1] * d0)


@njit(cache=True, nogil=True)
def sphere_clearances(Q, items_m, items_p, tR, tp, r_g0, arm, shapes, gradient):
    """Signed distances D (I,) [m] and (if ``gradient``, else zeros) their gradients G (I, 7)
    [m/rad] for the items (configuration items_m[k] of Q (M, 7), pair items_p[k]) of a
    sphere-chain model (every pair's first shape is a sphere on an arm link). Items must be
    sorted by configuration.

    The distances (sphere to box, sphere to capsule) are continuously differentiable where the
    sphere's centre lies outside the other shape's core; their gradient is the unit normal at
    the closest points times the relative velocity of those points (both held fixed to their
    bodies), exact there (the envelope theorem). ``arm``, ``shapes``: as in :func:`clearances`.
    """
    Rpj, ppj, axis, mass, com, first_rest, w = arm
    cap_body, cap_a, cap_b, cap_r, box_body, box_R, box_c, box_h = shapes[:8]
    pair_kind, pair_i, pair_j = shapes[8], shapes[9], shapes[10]
    n_items = items_m.shape[0]
    D = np.zeros(n_items)
    Gout = np.zeros((n_items, 7))
    R = np.zeros((9, 3, 3))
    p = np.zeros((9, 3))
    k_ax = np.zeros((7, 3))
    JG = np.zeros((3, 7))
    G = np.zeros((3, 7))
    pts = np.zeros((3, 3))  # rows: the sphere's centre c, a capsule's end points a0, a1
    c, a0, a1 = pts[0], pts[1], pts[2]
    x = np.zeros(3)
    nrm = np.zeros(3)
    loc = np.zeros(3)
    nl = np.zeros(3)
    BRw1 = np.zeros((1, 3, 3))  # a box's pose: rotation BRw, centre bo
    bo1 = np.zeros((1, 3))
    BRw, bo = BRw1[0], bo1[0]
    last = -1
    for it in range(n_items):
        m = items_m[it]
        if m != last:
            rg = _arm_jacobian_data(Q[m], Rpj, ppj, axis, mass, com, first_rest, w, R, p, k_ax, JG)
            for i in range(3):
                p[8, i] = tp[m, i] - r_g0[i] + rg[i]
                for j in range(3):
                    R[8, i, j] = tR[m, i, j]
            last = m
        n = items_p[it]
        ci = pair_i[n]
        fa = cap_body[ci]
        _point_row(R, p, fa, cap_a, ci, pts, 0)
        cj = pair_j[n]
        if pair_kind[n] == 0:  # sphere - capsule (point - segment)
            fb = cap_body[cj]
            _point_row(R, p, fb, cap_a, cj, pts, 1)
            _point_row(R, p, fb, cap_b, cj, pts, 2)
            dd0, dd1, dd2 = a1[0] - a0[0], a1[1] - a0[1], a1[2] - a0[2]
            L2 = dd0 * dd0 + dd1 * dd1 + dd2 * dd2
            t = 0.0
            if L2 > 1e-18:
                t = ((c[0] - a0[0]) * dd0 + (c[1] - a0[1]) * dd1 + (c[2] - a0[2]) * dd2) / L2
                t = min(1.0, max(0.0, t))
            x[0] = a0[0] + t * dd0
            x[1] = a0[1] + t * dd1
            x[2] = a0[2] + t * dd2
            for i in range(3):
                nrm[i] = c[i] - x[i]
            dist = np.sqrt(nrm[0] * nrm[0] + nrm[1] * nrm[1] + nrm[2] * nrm[2] + TINY)
            for i in range(3):
                nrm[i] /= dist
            D[it] = dist - cap_r[ci] - cap_r[cj]
        else:  # sphere - box
            fb = box_body[cj]
            _box_pose(R, p, fb, box_R, box_c, cj, BRw1, bo1, 0)
            for r in range(3):
                acc = 0.0
                for l in range(3):
                    acc += BRw[l, r] * (c[l] - bo[l])
                loc[r] = acc
            h = box_h[cj]
            out2 = 0.0
            for i in range(3):
                e = abs(loc[i]) - h[i]
                if e > 0.0:
                    out2 += e * e
            nl[:] = 0.0
            if out2 > 0.0:
                sd = np.sqrt(out2)
                for i in range(3):
                    e = abs(loc[i]) - h[i]
                    if e > 0.0:
                        nl[i] = (e if loc[i] >= 0.0 else -e) / sd
            else:
                best = -1e300
                kb = 0
                for i in range(3):
                    e = abs(loc[i]) - h[i]
                    if e > best:
                        best = e
                        kb = i
                sd = best
                nl[kb] = 1.0 if loc[kb] >= 0.0 else -1.0
            for i in range(3):
                acc = 0.0
                for l in range(3):
                    acc += BRw[i, l] * nl[l]
                nrm[i] = acc
                x[i] = c[i] - nrm[i] * sd  # the closest point on the box (witness)
            D[it] = sd - cap_r[ci]
        if not gradient:
            continue
        for i in range(3):
            for j in range(7):
                G[i, j] = 0.0
        _point_jacobian(fa, c, p, k_ax, JG, 1.0, G)
        _point_jacobian(fb, x, p, k_ax, JG, -1.0, G)
        for j in range(7):
            Gout[it, j] = nrm[0] * G[0, j] + nrm[1] * G[1, j] + nrm[2] * G[2, j]
    return D, Gout


@njit(cache=True, nogil=True)
def near_items(
    Q, tR, tp, r_g0, arm, shapes, stride, rho, chain_shapes, parent_ptr, children, thr,
    inflation, widen, taken,
):  # fmt: skip
    """(K, 2) the (configuration, chain pair) items, sorted, whose sphere-chain distance is
    below ``thr`` [m] at a configuration within ``widen`` of theirs, the first configuration
    excepted, and not ``taken`` (M, P) bool.

    A chain's sphere stands out of the capsule it covers by at most ``inflation`` [m], so only
    the pairs whose exact pair (``shapes``, the exact model's) is below thr + inflation
    (:func:`clearances_below`) are worth a sphere distance: the children ``children[
    parent_ptr[e]:parent_ptr[e + 1]]`` of exact pair e. Q (M, 7) real; the rest as in
    :func:`clearances_below` and :func:`sphere_clearances` (``chain_shapes``)."""
    M = Q.shape[0]
    P = taken.shape[1]
    cut = thr + inflation
    De = clearances_below(Q, tR, tp, r_g0, arm, shapes, stride, rho, cut)
    E = De.shape[1]
    count = 0
    for m in range(M):
        for e in range(E):
            if De[m, e] < cut:
                count += parent_ptr[e + 1] - parent_ptr[e]
    cand_m = np.empty(count, np.int64)
    cand_p = np.empty(count, np.int64)
    k = 0
    for m in range(M):
        for e in range(E):
            if De[m, e] < cut:
                for c in range(parent_ptr[e], parent_ptr[e + 1]):
                    cand_m[k] = m
                    cand_p[k] = children[c]
                    k += 1
    D = sphere_clearances(Q, cand_m, cand_p, tR, tp, r_g0, arm, chain_shapes, False)[0]
    wide = np.zeros((M, P), np.bool_)
    for i in range(count):
        if D[i] < thr:
            m = cand_m[i]
            for j in range(max(m - widen, 1), min(m + widen, M - 1) + 1):
                wide[j, cand_p[i]] = True
    n_out = 0
    for m in range(M):
        for p in range(P):
            if wide[m, p] and not taken[m, p]:
                n_out += 1
    out = np.empty((n_out, 2), np.int64)
    k = 0
    for m in range(M):
        for p in range(P):
            if wide[m, p] and not taken[m, p]:
                out[k, 0] = m
                out[k, 1] = p
                k += 1
    return out
