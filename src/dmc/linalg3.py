"""Small dense linear algebra on stacks of 3-vectors and 3 x 3 matrices.

Written out element by element: for stacks of tiny matrices this is several times faster than
``np.matmul`` (which is especially slow on complex stacks), and it is analytic, so complex-step
derivatives pass through it. Shapes broadcast over leading dimensions.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray


def mm(A: Array, B: Array) -> Array:
    """A @ B for (..., i, k) @ (..., k, j), k small (unrolled over k)."""
    out = A[..., :, 0, None] * B[..., None, 0, :]
    for k in range(1, A.shape[-1]):
        out = out + A[..., :, k, None] * B[..., None, k, :]
    return out


def mv(A: Array, x: Array) -> Array:
    """A @ x for (..., i, k) and (..., k) (unrolled over k)."""
    out = A[..., :, 0] * x[..., 0, None]
    for k in range(1, A.shape[-1]):
        out = out + A[..., :, k] * x[..., k, None]
    return out


def cross(a: Array, b: Array) -> Array:
    """a x b for (..., 3) vectors."""
    return np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


def inv3(A: Array) -> Array:
    """Inverse of (..., 3, 3) matrices by the adjugate (analytic; no pivoting)."""
    c0 = cross(A[..., 1, :], A[..., 2, :])
    c1 = cross(A[..., 2, :], A[..., 0, :])
    c2 = cross(A[..., 0, :], A[..., 1, :])
    det = np.sum(A[..., 0, :] * c0, axis=-1)
    return np.stack([c0, c1, c2], axis=-1) / det[..., None, None]


def solve3(A: Array, b: Array) -> Array:
    """x with A x = b for (..., 3, 3) A and (..., 3) b."""
    return mv(inv3(A), b)
