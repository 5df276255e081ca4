"""Planner speed on four chaser geometries: the package's (the paper's scenario) and the three
of ``dmc.chaser_variants`` (mount point and orientation, link lengths 0.7-1.3x, joint axes),
each on its own grasp point about 0.7 m from where its end effector starts. Cold solves of
C1-C4 and warm re-solves of C1 and C2 after moving the grasp point by up to 2 cm; medians.

    python benchmarks/bench_geometries.py [--repeats 3] [--cases C1 C2 C3 C4]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import numpy as np

from dmc import PAPER_SCENARIO, ChaserModel, DmcError, plan
from dmc.chaser_variants import VARIANTS, variant_scenario, write_variants


def _median(xs: list[float]) -> str:
    return f"{statistics.median(xs):6.3f}" if xs else "   -  "


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cases", nargs="*", default=["C1", "C2", "C3", "C4"])
    a = ap.parse_args()
    folder = tempfile.mkdtemp(prefix="dmc-variants-")
    robots = [("package (paper scenario)", ChaserModel.from_urdf(), PAPER_SCENARIO)]
    for v, path in zip(VARIANTS, write_variants(folder), strict=True):
        m = ChaserModel.from_urdf(path)
        robots.append((v.name, m, variant_scenario(m, v.q0_deg)))
    plan(robots[0][1], PAPER_SCENARIO)  # load the compiled kernels once
    rng = np.random.default_rng(0)
    print("cold / warm medians [s] (iterations); '-': no feasible plan (reason below)")
    print(f"{'chaser':26s} {'target [m]':28s} " + " ".join(f"{c:>16s}" for c in a.cases))
    notes = []
    for name, model, s in robots:
        cells = []
        for case in a.cases:
            sc = s.with_(case=case)
            cold, warm, its = [], [], []
            for _ in range(a.repeats):
                t0 = time.perf_counter()
                try:
                    res = plan(model, sc)
                except DmcError as exc:
                    notes.append(f"{name} {case} cold: {exc}")
                    break
                cold.append(time.perf_counter() - t0)
                its.append(res.report.iterations)
                if case not in ("C1", "C2"):
                    continue
                moved = tuple(float(x) for x in np.array(sc.target) + rng.uniform(-0.02, 0.02, 3))
                t0 = time.perf_counter()
                try:
                    plan(model, sc.with_(target=moved), warm_start=res.warm_start)
                    warm.append(time.perf_counter() - t0)
                except DmcError as exc:
                    notes.append(f"{name} {case} warm: {exc}")
            it = f"({statistics.median(its):.0f})" if its else ""
            cells.append(
                f"{_median(cold)}/{_median(warm) if case in ('C1', 'C2') else '  -  '}{it}"
            )
        target = "[" + ", ".join(f"{x:.3f}" for x in s.target) + "]"
        print(f"{name:26s} {target:28s} " + " ".join(f"{c:>16s}" for c in cells), flush=True)
    for n in notes:
        print("note:", n)


if __name__ == "__main__":
    main()
