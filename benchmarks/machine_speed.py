"""The machine's speed right now, for reading the benchmarks' times across hours.

This 2-core machine's speed drifts by up to 2x between runs minutes apart, at the same
arithmetic. The benchmarks print this reference before and after their runs: a fixed compiled
workload that dominates a plan's time, the RK4 rollout of eq. (3) over 100 steps on the
package's chaser (C2's pseudoinverse, fixed wheel rates). Its time scales like a plan's:
dividing a plan's seconds by it compares runs of different hours. The same rollout on the
calling thread and on the planner's helper thread side by side (``dmc._helper_thread.both``)
shows the second core's share of that: the helper is woken for each call, and in some hours
its half of a split loop has taken 1.5x as long.

    python benchmarks/machine_speed.py
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from dmc import ChaserModel, _helper_thread
from dmc._kernels import rollout_wheels
from dmc.momentum import kernel_constants

STEPS = 100
REPEATS = 200


def rollout_ms(repeats: int = REPEATS, pair: bool = False) -> float:
    """Median time [ms] of one 100-step RK4 rollout of eq. (3) on the package's chaser (with
    ``pair``, of two: one here, one on the helper thread, side by side)."""
    model = ChaserModel.from_urdf()
    consts = kernel_constants(model)
    rng = np.random.default_rng(0)
    U = 0.5 * rng.normal(size=(1, 4 * STEPS, 3))
    Z = np.zeros((1, 0, 0))
    h = np.full(STEPS, 0.01)
    q0, piv = np.zeros(7), np.array([0, 1, 2])

    def one() -> object:
        return rollout_wheels(q0, U, Z, h, 0, piv, *consts)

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
        f"machine speed {when}: a 100-step RK4 rollout takes {rollout_ms():.3f} ms, two side by "
        f"side on the two threads {rollout_ms(pair=True):.3f} ms"
    )


if __name__ == "__main__":
    print(line("now"))
