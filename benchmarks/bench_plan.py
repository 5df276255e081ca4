"""Planner speed on this machine: cold solves of C1-C4 on the paper's scenario and warm-started
re-solves after a small target change (up to 2 cm along each axis, uniform: up to 3.5 cm
away), flyable (5 cm clearance, speed limits: the default) and shape-blind as in the paper
(``--blind``), or capturing a tumbling target (``--spin DEG_S`` about the inertial z axis,
``--match-orientation``). Prints median and spread per case, and how many requests found no
feasible plan.

    python benchmarks/bench_plan.py [--repeats 7] [--blind]
    python benchmarks/bench_plan.py --spin 2 --match-orientation --cases C1 C2 C4
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np
from machine_speed import line as machine_speed

from dmc import PAPER_SCENARIO, ChaserModel, InfeasiblePlanError, plan


def _stats(xs: list[float]) -> str:
    if not xs:
        return "no feasible plan"
    return (
        f"median {statistics.median(xs):6.3f} s   min {min(xs):6.3f}   max {max(xs):6.3f}"
        f"   (n={len(xs)})"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--cases", nargs="*", default=["C1", "C2", "C3", "C4"])
    ap.add_argument("--blind", action="store_true", help="without the collision constraints")
    ap.add_argument("--spin", type=float, default=0.0, help="target spin about z [deg/s]")
    ap.add_argument("--match-orientation", action="store_true")
    a = ap.parse_args()
    extra = {
        "target_spin": (0.0, 0.0, math.radians(a.spin)),
        "match_orientation": a.match_orientation,
    }
    model = ChaserModel.from_urdf()
    plan(model, PAPER_SCENARIO)  # compile / load the numba kernels once
    print(machine_speed("before"), flush=True)
    rng = np.random.default_rng(0)
    print(
        f"paper scenario, t_f = {PAPER_SCENARIO.t_f:g} s, {PAPER_SCENARIO.n_samples} samples, "
        f"{PAPER_SCENARIO.n_knots} knots per profile, "
        + ("shape-blind (no clearance)" if a.blind else f"clearance {PAPER_SCENARIO.clearance} m")
        + (f", target spinning {a.spin:g} deg/s about z" if a.spin else "")
        + (", orientation matched at capture" if a.match_orientation else "")
    )
    for case in a.cases:
        s = PAPER_SCENARIO.with_(case=case, avoid_collisions=not a.blind, **extra)
        cold, warm, iters, witers, failed = [], [], [0], [0], 0
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            try:
                res = plan(model, s)
            except InfeasiblePlanError as e:
                print(f"{case} cold : no feasible plan ({e.constraint}): {e}")
                break
            cold.append(time.perf_counter() - t0)
            iters.append(res.report.iterations)
            target = tuple(np.array(s.target) + rng.uniform(-0.02, 0.02, 3))
            t0 = time.perf_counter()
            try:
                w = plan(model, s.with_(target=target), warm_start=res.warm_start)
            except InfeasiblePlanError:
                failed += 1
                continue
            warm.append(time.perf_counter() - t0)
            witers.append(w.report.iterations)
        if not cold:
            continue
        print(f"{case} cold : {_stats(cold)}   iterations {statistics.median(iters[1:]):.0f}")
        print(
            f"{case} warm : {_stats(warm)}   iterations {statistics.median(witers[1:] or [0]):.0f}"
            f"   (target moved by up to 2 cm along each axis; {failed} of {a.repeats} found no "
            "feasible plan)"
        )
    print(machine_speed("after"))


if __name__ == "__main__":
    main()
