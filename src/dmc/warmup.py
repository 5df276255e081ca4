"""Compile the planner's kernels ahead of the first request.

Numba compiles the kernels on first use (about 45 s on a 2-core machine) and caches them
beside their sources, so a process that starts later loads them in about a second. The
install step (``make``) and the test session run this once, so the dashboard's first plan
and the solver processes do not pay for it. ``python -m dmc.warmup`` prints the time taken.
"""

from __future__ import annotations

import time

from dmc.errors import DmcError
from dmc.model import ChaserModel
from dmc.planner.chain import plan
from dmc.planner.scenario import CASES, PAPER_SCENARIO


def warm_up(model: ChaserModel | None = None, cases: tuple[str, ...] = tuple(CASES)) -> float:
    """Plan the paper's scenario once per case of ``cases`` on ``model`` (the package's chaser
    by default), which compiles (or loads) every kernel those cases use; returns the seconds
    it took. A case with no plan on ``model`` still compiles its kernels."""
    t0 = time.perf_counter()
    m = ChaserModel.from_urdf() if model is None else model
    for case in cases:
        try:
            plan(m, PAPER_SCENARIO.with_(case=case))
        except DmcError:
            pass
    return time.perf_counter() - t0


def main() -> None:
    print("dmc: compiling the planner's kernels (once; about a minute on a fresh checkout)")
    print(f"dmc: kernels ready in {warm_up():.1f} s")


if __name__ == "__main__":
    main()
