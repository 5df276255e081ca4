"""Distributed Momentum Control: the maps between arm and wheel rates that keep ω_b = 0.

With L = 0 and ω_b = 0, eq. (2) reads H̃_bm φ̇_m + H̃_br φ̇_r = 0. Solved either way:

* eq. (4): φ̇_r = -H̃_br⁻¹ H̃_bm φ̇_m                       (:func:`wheel_rates_from_arm`)
* eq. (3): φ̇_m = -H̃_bm^# H̃_br φ̇_r + P_RNS ζ̇             (:func:`arm_rates_from_wheels`)

with the generalized inverse ``#`` either the Moore-Penrose pseudoinverse (least-norm φ̇_m,
case C2) or the QR "left matrix division" basic solution (at most rank(H̃_bm) = 3 non-zero
joint rates, case C3). All maps are batched over leading dimensions and analytic in their
inputs (complex-step safe): the pseudoinverse of the full-row-rank 3 x 7 H̃_bm is written
H̃_bmᵀ (H̃_bm H̃_bmᵀ)⁻¹.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from dmc.errors import InputError
from dmc.linalg3 import inv3, mm, mv, solve3

Array = NDArray

INVERSES = ("pinv", "basic")


def wheel_rates_from_arm(Ht_bm: Array, Ht_br: Array, dq_arm: Array) -> Array:
    """Eq. (4): φ̇_r (..., 3) [rad/s] from φ̇_m (..., 7) [rad/s]."""
    return -solve3(Ht_br, mv(Ht_bm, dq_arm))


def pseudoinverse(Ht_bm: Array) -> Array:
    """H̃_bm^+ (..., 7, 3) for a full-row-rank H̃_bm (..., 3, 7)."""
    At = np.swapaxes(Ht_bm, -1, -2)
    return mm(At, inv3(mm(Ht_bm, At)))


def null_space_projector(Ht_bm: Array) -> Array:
    """P_RNS = E_n - H̃_bm^+ H̃_bm (..., 7, 7): projector onto the null space of H̃_bm."""
    return np.eye(Ht_bm.shape[-1]) - mm(pseudoinverse(Ht_bm), Ht_bm)


def qr_pivots(Ht_bm: NDArray[np.floating]) -> tuple[int, int, int]:
    """The three joints of the basic solution: QR with column pivoting of H̃_bm (3, 7).

    This is how MATLAB's left matrix division ``A\\b`` picks the non-zero entries of the
    solution of an underdetermined system (columns of largest remaining norm first).
    """
    _, _, piv = scipy.linalg.qr(np.asarray(Ht_bm, dtype=float), pivoting=True, mode="economic")
    return tuple(int(p) for p in np.sort(piv[:3]))  # type: ignore[return-value]


def basic_determinant(Ht_bm: Array, pivots: tuple[int, ...]) -> Array:
    """det of the basic solution's 3 x 3 matrix, H̃_bm's columns of the three ``pivots``
    (..., 3, 7) -> (...,). Eq. (3)'s basic solution divides by it: where it vanishes the three
    joints cannot take the wheels' momentum, and a motion cannot pass where it changes sign."""
    return np.linalg.det(np.asarray(Ht_bm)[..., list(pivots)])


def arm_rates_from_wheels(
    Ht_bm: Array,
    Ht_br: Array,
    dq_rw: Array,
    inverse: str = "pinv",
    zeta_dot: Array | None = None,
    pivots: tuple[int, ...] | None = None,
) -> Array:
    """Eq. (3): φ̇_m (..., 7) [rad/s] that absorbs the wheels' momentum (ω_b stays 0).

    Args:
        Ht_bm: (..., 3, 7) H̃_bm.
        Ht_br: (..., 3, 3) H̃_br.
        dq_rw: (..., 3) [rad/s] wheel rates φ̇_r.
        inverse: ``"pinv"`` (Moore-Penrose, least-norm) or ``"basic"`` (QR left division).
        zeta_dot: (..., 7) [rad/s] arbitrary vector ζ̇ of the null-space term P_RNS ζ̇
            (only with ``"pinv"``).
        pivots: for ``"basic"``, the three joints that move; by default chosen by
            :func:`qr_pivots` (then ``Ht_bm`` must be a single real (3, 7) matrix).
    """
    rhs = -mv(Ht_br, dq_rw)
    if inverse == "pinv":
        dq = mv(pseudoinverse(Ht_bm), rhs)
        if zeta_dot is not None:
            dq = dq + mv(null_space_projector(Ht_bm), zeta_dot)
        return dq
    if inverse == "basic":
        if zeta_dot is not None:
            raise InputError("zeta_dot", "the null-space term goes with the pseudoinverse only")
        piv = list(qr_pivots(Ht_bm) if pivots is None else pivots)
        sub = solve3(Ht_bm[..., :, piv], rhs)
        dq = np.zeros((*sub.shape[:-1], Ht_bm.shape[-1]), dtype=sub.dtype)
        dq[..., piv] = sub
        return dq
    raise InputError("inverse", f"{inverse!r} is not one of {list(INVERSES)}")


def wheel_torques(spin_inertia: Array, dq_rw: Array, dt: float) -> Array:
    """Eq. (10): wheel motor torques τ_r (N, 3) [N m] from sampled wheel rates (N, 3) [rad/s].

    τ_r^i = H̃_br (φ̇_r^i - φ̇_r^(i-1)) / Δt, expressed per wheel: with ω_b = 0 the torque on
    wheel k is its spin inertia times its rate change. Row 0 is 0 (no interval ends there).

    Args:
        spin_inertia: (3,) [kg m^2] each wheel's inertia about its axis.
        dq_rw: (N, 3) [rad/s] wheel rates at uniformly spaced samples.
        dt: [s] sample spacing Δt.
    """
    tau = np.zeros_like(dq_rw)
    tau[1:] = spin_inertia * np.diff(dq_rw, axis=0) / dt
    return tau
