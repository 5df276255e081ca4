"""Smooth rate profiles: clamped cubic B-splines on [0, t_f] that start at rest.

A profile ``f(t) = B(t) @ C`` has control points C (M, d), with C[0] = 0 so that f(0) = 0
(the chaser starts at rest). Its integral ``F(t) = A(t) @ C`` is exact. Design matrices are
precomputed for the times the planner needs.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import BSpline

DEGREE = 3
#: design matrices (B(t), A(t)) kept for this many (knots, t) grids, shared by every
#: problem on them: a warm re-solve builds a new problem each time, and computing them again
#: took ~4 ms of its ~60 ms (the optimizer's RK4 stages, the output samples, the fine grid)
DESIGN_CACHE = 16
_designs: OrderedDict[tuple, tuple[NDArray[np.floating], NDArray[np.floating]]] = OrderedDict()
_designs_lock = threading.Lock()


@dataclass(frozen=True, eq=False)
class RateBasis:
    """Cubic B-spline basis with ``n_knots`` control points on [0, t_f].

    Attributes:
        t_f: [s] duration.
        n_knots: M, control points per profile (the first is pinned to 0).
        knots: (M + 4,) clamped knot vector [s].
    """

    t_f: float
    n_knots: int
    knots: NDArray[np.floating]

    @classmethod
    def make(cls, t_f: float, n_knots: int) -> RateBasis:
        inner = np.linspace(0.0, t_f, n_knots - DEGREE + 1)
        knots = np.concatenate([[0.0] * DEGREE, inner, [t_f] * DEGREE])
        return cls(float(t_f), int(n_knots), knots)

    def values(self, t: NDArray[np.floating]) -> NDArray[np.floating]:
        """(len(t), M) basis values B(t); f(t) = B(t) @ C."""
        spl = BSpline(self.knots, np.eye(self.n_knots), DEGREE, extrapolate=False)
        return np.nan_to_num(spl(np.clip(t, 0.0, self.t_f)))

    def integrals(self, t: NDArray[np.floating]) -> NDArray[np.floating]:
        """(len(t), M) integrals A(t) = ∫_0^t B; F(t) = A(t) @ C."""
        spl = BSpline(self.knots, np.eye(self.n_knots), DEGREE).antiderivative()
        t = np.clip(t, 0.0, self.t_f)
        return spl(t) - spl(np.zeros(1))

    def design(self, t: NDArray[np.floating]) -> tuple[NDArray[np.floating], NDArray[np.floating]]:
        """(B(t), A(t)), each (len(t), M): :meth:`values` and :meth:`integrals` at times t,
        computed once per grid and basis (the last DESIGN_CACHE of them are kept, read-only)."""
        t = np.asarray(t, dtype=float)
        key = (self.knots.tobytes(), t.shape, t.tobytes())
        with _designs_lock:
            hit = _designs.get(key)
            if hit is not None:
                _designs.move_to_end(key)
                return hit
        B, A = self.values(t), self.integrals(t)
        B.flags.writeable = A.flags.writeable = False
        with _designs_lock:
            _designs[key] = (B, A)
            while len(_designs) > DESIGN_CACHE:
                _designs.popitem(last=False)
        return B, A

    def fit(self, t: NDArray[np.floating], f: NDArray[np.floating]) -> NDArray[np.floating]:
        """Least-squares control points (M, d) with C[0] = 0 for samples f (len(t), d)."""
        B = self.design(t)[0][:, 1:]
        C = np.linalg.lstsq(B, f, rcond=None)[0]
        return np.vstack([np.zeros((1, f.shape[1])), C])
