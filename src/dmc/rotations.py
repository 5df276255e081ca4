"""Rotation helpers on SO(3): pure numpy, batched over leading dimensions.

Conventions (as in viser and the CSV contract): quaternions are ``wxyz`` (scalar first);
``R_a_b`` maps vectors from frame b into frame a. The functions that sit on the planner's
derivative path (``skew``, ``rotation_about_axis``, ``rpy_to_matrix``) use only operations that
are analytic in their arguments, so they also accept complex arrays (complex-step derivatives).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.floating] | NDArray[np.complexfloating]


def skew(v: Array) -> Array:
    """Skew-symmetric matrix of ``v``: ``skew(v) @ u == cross(v, u)``.

    Args:
        v: (..., 3) vector.
    Returns:
        (..., 3, 3) matrix (the paper's hat operator, v̂).
    """
    z = np.zeros_like(v[..., 0])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], axis=-1),
            np.stack([v[..., 2], z, -v[..., 0]], axis=-1),
            np.stack([-v[..., 1], v[..., 0], z], axis=-1),
        ],
        axis=-2,
    )


def cross(a: NDArray, b: NDArray) -> NDArray:
    """a × b over the last axis (..., 3), broadcast: ``np.cross`` without its axis handling
    (several times faster on small batched arrays; analytic, so complex-step safe)."""
    a1, a2, a3 = a[..., 0], a[..., 1], a[..., 2]
    b1, b2, b3 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a2 * b3 - a3 * b2, a3 * b1 - a1 * b3, a1 * b2 - a2 * b1], axis=-1)


def rotation_about_axis(axis: NDArray[np.floating], angle: Array) -> Array:
    """Rodrigues' formula, batched.

    Args:
        axis: (..., 3) unit axis (real).
        angle: (...) angle [rad] (real or complex).
    Returns:
        (..., 3, 3) rotation matrix.
    """
    axis = np.asarray(axis, dtype=float)
    # one axis for every angle: K and K² once, (3, 3)
    K = skew(axis if axis.ndim == 1 else np.broadcast_to(axis, (*np.shape(angle), 3)))
    s = np.sin(angle)[..., None, None]
    c = np.cos(angle)[..., None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def rpy_to_matrix(rpy: NDArray[np.floating]) -> NDArray[np.floating]:
    """URDF roll-pitch-yaw [rad] (3,) to a rotation matrix ``Rz(y) @ Ry(p) @ Rx(r)`` (3, 3)."""
    r, p, y = (np.asarray(float(a)) for a in rpy)
    ex, ey, ez = np.eye(3)
    Rz, Ry, Rx = rotation_about_axis(ez, y), rotation_about_axis(ey, p), rotation_about_axis(ex, r)
    return np.asarray(Rz @ Ry @ Rx, dtype=float)


def exp_so3(omega: NDArray[np.floating]) -> NDArray[np.floating]:
    """Exponential map: rotation vector (..., 3) [rad] -> rotation matrix (..., 3, 3)."""
    omega = np.asarray(omega, dtype=float)
    theta = np.linalg.norm(omega, axis=-1)
    K = skew(omega)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)[..., None, None]
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)[..., None, None]
    return np.eye(3) + a * K + b * (K @ K)


def log_so3(R: NDArray[np.floating]) -> NDArray[np.floating]:
    """Logarithm map: rotation matrix (..., 3, 3) -> rotation vector (..., 3) [rad].

    Accurate for angles up to just below pi (enough for attitude deviations).
    """
    R = np.asarray(R, dtype=float)
    cos_t = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    theta = np.arccos(cos_t)
    w = np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]],
        axis=-1,
    )
    small = theta < 1e-6
    safe = np.where(small, 1.0, np.sin(theta))
    scale = np.where(small, 0.5 + theta**2 / 12.0, theta / (2.0 * safe))
    return scale[..., None] * w


def rotation_angle(R: NDArray[np.floating]) -> NDArray[np.floating]:
    """Angle [rad] of the rotation R (..., 3, 3), in [0, pi]; robust near 0."""
    return np.linalg.norm(log_so3(R), axis=-1)


def wxyz_from_matrix(R: NDArray[np.floating]) -> NDArray[np.floating]:
    """Unit quaternion ``wxyz`` (..., 4) with w >= 0 from a rotation matrix (..., 3, 3).

    Shepperd's method, batched: from the largest of w², x², y², z² (trace > 0: w)."""
    R = np.asarray(R, dtype=float)
    m = R.reshape(-1, 3, 3)
    tr = np.trace(m, axis1=1, axis2=2)
    cand = np.empty((4, m.shape[0], 4))  # the quaternion computed from each of the four cases
    s = 2.0 * np.sqrt(np.maximum(tr + 1.0, 1e-300))
    cand[0] = np.stack(
        [0.25 * s, (m[:, 2, 1] - m[:, 1, 2]) / s, (m[:, 0, 2] - m[:, 2, 0]) / s,
         (m[:, 1, 0] - m[:, 0, 1]) / s], axis=-1,
    )  # fmt: skip
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(np.maximum(1.0 + m[:, i, i] - m[:, j, j] - m[:, k, k], 1e-300))
        c = cand[1 + i]
        c[:, 0] = (m[:, k, j] - m[:, j, k]) / s
        c[:, 1 + i] = 0.25 * s
        c[:, 1 + j] = (m[:, j, i] + m[:, i, j]) / s
        c[:, 1 + k] = (m[:, k, i] + m[:, i, k]) / s
    which = np.where(tr > 0, 0, 1 + np.argmax(np.diagonal(m, axis1=1, axis2=2), axis=1))
    q = cand[which, np.arange(m.shape[0])]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q *= np.where(q[:, :1] >= 0, 1.0, -1.0)
    return q.reshape(*R.shape[:-2], 4)


def matrix_from_wxyz(q: NDArray[np.floating]) -> NDArray[np.floating]:
    """Rotation matrix (..., 3, 3) from a quaternion ``wxyz`` (..., 4) (normalised first)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )
