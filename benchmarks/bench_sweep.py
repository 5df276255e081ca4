"""Sweep throughput on this machine: a C2 grid of 200 grasp points (flyable, the default) on a
local Dask cluster of 1 and of 2 workers, plans per second, the speed-up, and the scheduling
overhead per plan (wall time x workers - time spent solving, per row).

    python benchmarks/bench_sweep.py [--rows 200] [--case C2] [--batch N]
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from dmc.sweep import SweepSpec, run_sweep


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rows", type=int, default=200)
    ap.add_argument("--case", default="C2")
    ap.add_argument("--batch", type=int, default=None)
    ap.add_argument("--workers", type=int, nargs="*", default=[1, 2])
    a = ap.parse_args()
    nx = max(1, round(math.sqrt(a.rows)))
    ny = max(1, a.rows // nx)
    spec = SweepSpec.from_dict(
        {
            "base": {"case": a.case},
            "grid": {
                "target_x": [float(x) for x in np.round(np.linspace(1.75, 1.95, nx), 4)],
                "target_z": [float(z) for z in np.round(np.linspace(1.55, 1.85, ny), 4)],
            },
        }
    )
    print(f"{spec.n_rows} rows ({nx} x {ny} grasp points), case {a.case}, flyable")
    rate = {}
    for w in a.workers:
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "r.parquet"
            t0 = time.perf_counter()
            s = run_sweep(spec, out, workers=w, batch=a.batch)
            wall = time.perf_counter() - t0
            solve = float(np.nansum(pq.read_table(out).column("solve_s").to_numpy()))
        rate[w] = s.ran / wall
        overhead = (wall * w - solve) / s.ran
        print(
            f"{w} worker(s): {wall:6.1f} s wall, {rate[w]:.2f} plans/s, solving {solve:.1f} s, "
            f"{s.solved} solved / {s.infeasible} infeasible / {s.errors} errors; "
            f"overhead per plan {overhead * 1e3:.0f} ms ({100 * overhead / (solve / s.ran):.1f} %"
            " of a solve, cluster start included)"
        )
    if 1 in rate and 2 in rate:
        print(f"speed-up 2 workers / 1: {rate[2] / rate[1]:.2f}x")


if __name__ == "__main__":
    main()
