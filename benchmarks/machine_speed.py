"""The machine's speed right now, for reading the benchmarks' times across hours.

This 2-core machine's speed drifts by up to 2x between runs minutes apart, at the same
arithmetic. The benchmarks print this reference before and after their runs: a fixed compiled
workload of the kind that dominates a plan's time (a serial chain's frames and inertias at
1,000 configurations, as the RK4 rollout of eq. (3) computes them at its stages), written out
here so that it is the same whatever version of dmc is being measured. Dividing a plan's
seconds by it compares runs of different hours. The same workload on the calling thread and
on the planner's helper thread side by side (``dmc._helper_thread.both``) shows the second
core's share: when the two cores contend, the pair takes up to 2x as long as one.

    python benchmarks/machine_speed.py
"""

from __future__ import annotations

import statistics
import time

import numpy as np
from numba import njit

from dmc import _helper_thread

CONFIGURATIONS = 1000
REPEATS = 200


@njit(cache=True, nogil=True)
def _chain_work(Q, axes, inertia):  # pragma: no cover - compiled
    """For each configuration (7 angles): the 7 link rotations (Rodrigues, chained) and the
    sum of R I Rᵀ over the links; returns a checksum."""
    total = 0.0
    R = np.empty((3, 3))
    T = np.empty((3, 3))
    for n in range(Q.shape[0]):
        for i in range(3):
            for j in range(3):
                R[i, j] = 1.0 if i == j else 0.0
        for k in range(7):
            s, c = np.sin(Q[n, k]), np.cos(Q[n, k])
            x, y, z = axes[k, 0], axes[k, 1], axes[k, 2]
            C = 1.0 - c
            m = (
                (c + x * x * C, x * y * C - z * s, x * z * C + y * s),
                (y * x * C + z * s, c + y * y * C, y * z * C - x * s),
                (z * x * C - y * s, z * y * C + x * s, c + z * z * C),
            )
            for i in range(3):
                for j in range(3):
                    T[i, j] = R[i, 0] * m[0][j] + R[i, 1] * m[1][j] + R[i, 2] * m[2][j]
            for i in range(3):
                for j in range(3):
                    R[i, j] = T[i, j]
            for i in range(3):
                for j in range(3):
                    acc = 0.0
                    for a in range(3):
                        for b in range(3):
                            acc += R[i, a] * inertia[k, a, b] * R[j, b]
                    total += acc
    return total


def work_ms(repeats: int = REPEATS, pair: bool = False) -> float:
    """Median time [ms] of the fixed workload (with ``pair``, of two: one here, one on the
    helper thread, side by side)."""
    rng = np.random.default_rng(0)
    Q = rng.uniform(-3.0, 3.0, size=(CONFIGURATIONS, 7))
    axes = rng.normal(size=(7, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    inertia = np.array([np.diag(rng.uniform(0.1, 2.0, 3)) for _ in range(7)])

    def one() -> float:
        return float(_chain_work(Q, axes, inertia))

    one()  # compiled before timing
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        _helper_thread.both(one, one) if pair else one()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def line(when: str) -> str:
    """The reference as the benchmarks print it."""
    return (
        f"machine speed {when}: the reference workload takes {work_ms():.3f} ms, two side by "
        f"side on the two threads {work_ms(pair=True):.3f} ms"
    )


if __name__ == "__main__":
    print(line("now"))
