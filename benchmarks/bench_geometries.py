"""Planner speed on four chaser geometries: the package's (the paper's scenario) and the three
of ``dmc.chaser_variants`` (mount point and orientation, link lengths 0.7-1.3x, joint axes),
each on its own grasp point about 0.7 m from where its end effector starts. Cold solves of
C1-C4 and warm re-solves of C1 and C2 after moving the grasp point by up to 2 cm along each
axis (uniform in a 4 cm cube: up to 3.5 cm away); medians. With ``--nearby N``, also cold
solves at N other grasp points within 2 cm along each axis of each chaser's (the same N
offsets, drawn with ``--seed``, for every chaser and case): how many are planned, the median
and slowest time, the time and the optimizer iterations all took (every run of every start),
and which of ``plan``'s starts planned them.
With ``--c3-targets``, also C3 cold at a grasp point of each chaser's that its three joints
reach: the first, 0.7 m from the start, in 32 fixed directions, that C3 plans. With
``--warm-moves N``, also C1 and C2 warm re-solves after N moves (drawn with ``--seed``) from
the cold plan at each chaser's own grasp point. With ``--blind``, all of it without the
collision constraints (the paper's problem: the same grasp points, chosen as those C1 plans
with the clearance kept). With ``--random N``, also N chasers drawn by
``dmc.chaser_variants.random_variant`` (``--random-seed``), each from a start it is clear at,
on a grasp point 0.7 m away that its C1 plans (``--only-random``: those alone).

    python benchmarks/bench_geometries.py [--repeats 3] [--cases C1 C2 C3 C4] [--nearby 0]
                                          [--seed 1] [--c3-targets] [--warm-moves 0]
                                          [--blind] [--random 0] [--random-seed 7]
                                          [--only-random]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, NamedTuple

import numpy as np
from machine_speed import line as machine_speed

from dmc import PAPER_SCENARIO, ChaserModel, DmcError, plan
from dmc.chaser_variants import (
    MORE_DIRECTIONS,
    VARIANTS,
    clear_start,
    random_variant,
    variant_scenario,
    write_variants,
)


def _median(xs: list[float]) -> str:
    return f"{statistics.median(xs):6.3f}" if xs else "   -  "


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cases", nargs="*", default=["C1", "C2", "C3", "C4"])
    ap.add_argument("--nearby", type=int, default=0, help="cold solves at N nearby grasp points")
    ap.add_argument("--seed", type=int, default=1, help="the nearby grasp points' random draw")
    ap.add_argument("--c3-targets", action="store_true", help="C3 at grasp points it reaches")
    ap.add_argument("--warm-moves", type=int, default=0, help="C1/C2 warm re-solves, N moves")
    ap.add_argument("--blind", action="store_true", help="without the collision constraints")
    ap.add_argument("--random", type=int, default=0, help="N more chasers, generated")
    ap.add_argument("--random-seed", type=int, default=7, help="the generated chasers' draw")
    ap.add_argument("--only-random", action="store_true", help="the generated chasers alone")
    a = ap.parse_args()
    folder = tempfile.mkdtemp(prefix="dmc-variants-")
    robots = [("package (paper scenario)", ChaserModel.from_urdf(), PAPER_SCENARIO)]
    for v, path in zip(VARIANTS, write_variants(folder), strict=True):
        m = ChaserModel.from_urdf(path)
        robots.append((v.name, m, variant_scenario(m, v.q0_deg)))
    if a.random:
        generated = _generated(folder, a.random, a.random_seed)
        robots = generated if a.only_random else robots + generated
    if a.blind:
        robots = [(name, m, s.with_(avoid_collisions=False)) for name, m, s in robots]
    plan(ChaserModel.from_urdf(), PAPER_SCENARIO)  # load the compiled kernels once
    print(machine_speed("before"), flush=True)
    rng = np.random.default_rng(0)
    print(
        "cold / warm medians [s] (iterations); '-': no feasible plan (reason below)"
        + ("; shape-blind (no clearance)" if a.blind else "")
    )
    print(f"{'chaser':26s} {'target [m]':28s} " + " ".join(f"{c:>16s}" for c in a.cases))
    notes = []
    for name, model, s in robots:
        cells = []
        for case in a.cases:
            sc = s.with_(case=case)
            cold, warm, its = [], [], []
            for _ in range(a.repeats):
                c = _timed_plan(model, sc)
                if c.res is None:
                    notes.append(f"{name} {case} cold: {c.error}")
                    break
                cold.append(c.seconds)
                its.append(c.res.report.iterations)
                if case not in ("C1", "C2"):
                    continue
                moved = _moved(sc, rng.uniform(-0.02, 0.02, 3))
                w = _timed_plan(model, sc.with_(target=moved), c.res.warm_start)
                if w.res is None:
                    notes.append(f"{name} {case} warm: {w.error}")
                else:
                    warm.append(w.seconds)
            it = f"({statistics.median(its):.0f})" if its else ""
            cells.append(
                f"{_median(cold)}/{_median(warm) if case in ('C1', 'C2') else '  -  '}{it}"
            )
        target = "[" + ", ".join(f"{x:.3f}" for x in s.target) + "]"
        print(f"{name:26s} {target:28s} " + " ".join(f"{c:>16s}" for c in cells), flush=True)
    for n in notes:
        print("note:", n)
    if a.nearby:
        _nearby(robots, a.cases, a.nearby, a.seed)
    if a.c3_targets:
        _c3_targets(robots[1:], a.repeats)
    if a.warm_moves:
        _warm_moves(robots, [c for c in a.cases if c in ("C1", "C2")], a.warm_moves, a.seed)
    print(machine_speed("after"))


def _moved(s, offset) -> tuple[float, float, float]:
    """Scenario ``s``'s grasp point moved by ``offset`` (3,) [m]."""
    x, y, z = (float(v) for v in np.array(s.target) + offset)
    return x, y, z


def _table_head(title: str, cases: list[str], width: int) -> None:
    """A table's title after a blank line, and its header: the chaser, then each case."""
    print(f"\n{title}")
    print(f"{'chaser':26s} " + " ".join(f"{c:>{width}s}" for c in cases))


def _warm_moves(robots, cases: list[str], n: int, seed: int) -> None:
    """Warm re-solves after n moves of the grasp point, each up to 2 cm along each axis from
    the chaser's own and each from the cold plan there (as the dashboard re-plans after a
    small change): the median and slowest time, the median iterations, how many planned."""
    _table_head(
        f"warm after {n} moves of up to 2 cm along each axis (seed {seed}): median [s] "
        "(median iterations), slowest [s], planned",
        cases,
        26,
    )
    offsets = np.random.default_rng(seed).uniform(-0.02, 0.02, (n, 3))  # for every chaser, case
    every_run = dict.fromkeys(cases, 0)  # iterations of every run of every start
    for name, model, s in robots:
        cells = []
        for case in cases:
            sc = s.with_(case=case)
            start = plan(model, sc).warm_start
            runs = [_timed_plan(model, sc.with_(target=_moved(sc, off)), start) for off in offsets]
            times = [r.seconds for r in runs]
            its = [r.res.report.iterations for r in runs if r.res is not None]
            every_run[case] += sum(r.iterations for r in runs)
            it = f"({statistics.median(its):.0f})" if its else "(-)"
            cells.append(f"{_median(times)} {it:>5s} {max(times):6.2f} {len(its):3d}")
        print(f"{name:26s} " + " ".join(f"{c:>26s}" for c in cells), flush=True)
    for case, total in every_run.items():
        print(f"{case}: {total} iterations in all (every run of every start)")


def _c3_targets(robots, repeats: int) -> None:
    """C3 cold at the first grasp point of each chaser's, 0.7 m from its start in one of
    MORE_DIRECTIONS, that C3 plans (the search itself not timed)."""
    print("\nC3 at a grasp point its three joints reach: cold median [s] (iterations)")
    for name, model, s in robots:
        t0 = time.perf_counter()
        q0_deg = np.degrees(s.q0_arm)
        try:
            sc = variant_scenario(model, q0_deg, case="C3", directions=MORE_DIRECTIONS)
            sc = sc.with_(avoid_collisions=s.avoid_collisions)
        except DmcError:
            took = time.perf_counter() - t0
            print(f"{name:26s} none of {len(MORE_DIRECTIONS)} directions ({took:.1f} s)")
            continue
        times, its = [], []
        for _ in range(repeats):
            t1 = time.perf_counter()
            res = plan(model, sc)
            times.append(time.perf_counter() - t1)
            its.append(res.report.iterations)
        target = "[" + ", ".join(f"{x:.3f}" for x in sc.target) + "]"
        it = statistics.median(its)
        print(f"{name:26s} {target:28s} {_median(times)} ({it:.0f})", flush=True)


def _nearby(robots, cases: list[str], n: int, seed: int) -> None:
    """Cold solves at n grasp points within 2 cm along each axis of each chaser's own (one draw
    for all; for n = 11 and seed 1, 1.4-2.5 cm away, median 2.0 cm; for n = 23 and seed 11,
    0.7-2.9 cm, median 2.1 cm), and the time all of them took, per case."""
    offsets = np.random.default_rng(seed).uniform(-0.02, 0.02, (n, 3))
    seconds = dict.fromkeys(cases, 0.0)  # every request, per case
    iterations = dict.fromkeys(cases, 0)  # of every run of every start
    planned = dict.fromkeys(cases, 0)
    starts: dict[str, Counter[str]] = {c: Counter() for c in cases}  # which start planned
    _table_head(
        f"cold at {n} grasp points within 2 cm along each axis: planned / {n}, "
        "median [s] (all), slowest [s]",
        cases,
        20,
    )
    for name, model, s in robots:
        cells = []
        for case in cases:
            runs = [
                _timed_plan(model, s.with_(case=case, target=_moved(s, off))) for off in offsets
            ]
            times = [r.seconds for r in runs]
            found = [r.res for r in runs if r.res is not None]
            starts[case].update(_start_of(res.report.message) for res in found)
            cells.append(f"{len(found):2d} {statistics.median(times):6.3f} {max(times):7.2f}")
            seconds[case] += sum(times)
            planned[case] += len(found)
            iterations[case] += sum(r.iterations for r in runs)
        print(f"{name:26s} " + " ".join(f"{c:>20s}" for c in cells), flush=True)
    for case in cases:
        print(
            f"{case}: {planned[case]} of {len(robots) * n} planned, {seconds[case]:.1f} s in "
            f"all, {iterations[case]} iterations (every run of every start)"
        )
        for how, count in starts[case].most_common():
            print(f"  {count:3d} by {how}")


class _Timed(NamedTuple):
    """One request planned by :func:`_timed_plan`."""

    res: Any  # the PlanResult, or None
    error: DmcError | None
    seconds: float
    iterations: int  # of every optimizer run of every start


def _generated(folder: str, n: int, seed: int) -> list[tuple[str, Any, Any]]:
    """N chasers drawn by ``random_variant`` (seed ``seed``), each with a start its bodies
    are clear at and a grasp point its C1 plans (``clear_start``); the draws that have none
    are skipped, and said so."""
    rng = np.random.default_rng(seed)
    out: list[tuple[str, Any, Any]] = []
    for k in range(n):
        v = random_variant(rng, f"random{seed}_{k}")
        m = ChaserModel.from_urdf(write_variants(folder, (v,))[0])
        found = clear_start(m, v, rng)
        if found is None:
            print(f"{v.name}: no clear start with a grasp point C1 plans (skipped)", flush=True)
            continue
        q0, s = found
        axes = ", ".join(f"{j[-1]}: {ax}" for j, ax in v.axes.items())
        print(
            f"{v.name}: mount {np.round(v.mount_xyz[:2], 2).tolist()} m, yaw "
            f"{np.degrees(v.mount_rpy[2]):.0f} deg, tilt {np.degrees(v.mount_rpy[0]):.0f} deg, "
            f"links x{list(v.scale)}, axes {{{axes}}}, q0 {list(q0)} deg",
            flush=True,
        )
        out.append((v.name, m, s))
    return out


def _timed_plan(model, scenario, warm_start=None) -> _Timed:
    """``plan(model, scenario, warm_start)``, timed, with the iterations of every run it made
    and the error it raised instead of its result if it found no plan."""
    t0 = time.perf_counter()
    res, error = None, None
    with _iterations_counted() as count:
        try:
            res = plan(model, scenario, warm_start=warm_start)
        except DmcError as exc:
            error = exc
    return _Timed(res, error, time.perf_counter() - t0, count[0])


@contextmanager
def _iterations_counted() -> Iterator[list[int]]:
    """Within it, [the iterations of every optimizer run ``plan`` makes] (every start, also
    those that find no plan, which a plan's report does not count): the solve module's two
    optimizers wrapped while it lasts."""
    solve_mod = sys.modules["dmc.planner.solve"]  # ``dmc.planner.solve`` is also the function
    count = [0]
    real = {k: getattr(solve_mod, k) for k in ("run_sqp", "run_scipy_slsqp")}

    def counted(run):
        def wrapper(*args, **kw):
            res = run(*args, **kw)
            count[0] += res.nit
            return res

        return wrapper

    for k, run in real.items():
        setattr(solve_mod, k, counted(run))
    try:
        yield count
    finally:
        for k, run in real.items():
            setattr(solve_mod, k, run)


def _start_of(message: str) -> str:
    """Which start a plan's report says it came from (``plan`` notes every start but the
    case's own after the message: '...; by HOW (none found from ...)')."""
    _, by, rest = message.rpartition("; by ")
    return rest.split(" (none found from", 1)[0] if by else "the case's initial guess"


if __name__ == "__main__":
    main()
