"""One helper thread that shares the planner's compiled loops with the calling thread.

The derivative of eq. (3)'s rollout and the clearance distances are loops over independent
items (RK4 stages, (sample, pair) items) in numba kernels that release the GIL. On a machine
with two or more cores, :func:`both` runs one half of such a loop on a helper thread while
the calling thread runs the other: the same arithmetic on the same items, so the results are
bitwise those of one thread.

There is one helper for the whole process. A call that finds it busy (another thread's solve
is using it) runs both halves itself rather than wait, and so does a thread inside
:func:`serial`: a sweep's workers already fill every core with one solve each, and a second
thread per solve would only contend with them. ``DMC_ONE_THREAD=1`` in the environment turns
the helper off for the whole process (and the processes it starts).

:func:`split` shares a loop's range between the two threads in the proportion that makes them
finish together. Measured here, the helper's share of eq. (3)'s stage derivatives took up to
1.5x as long as the same number of stages on the calling thread (its core is woken from idle
for each call, ~60-130 us late), and the calling thread waited for it 30-46 ms in a cold C2
plan: the split follows each call site's measured times.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from typing import TypeVar

__all__ = ["both", "serial", "split"]

_A = TypeVar("_A")
_B = TypeVar("_B")

_LOCK = threading.Lock()  # held while the helper runs a half
_STATE = threading.local()  # .serial: this thread runs everything itself
_POOL: list[ThreadPoolExecutor] = []
#: the helper's share of each :func:`split` call site's range, learnt from its timings
_SHARE: dict[str, float] = {}
SHARE_RANGE = (0.2, 0.6)  # the helper's share is kept within these bounds


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


#: DMC_ONE_THREAD=1 in the environment keeps every solve of the process on its own thread
_SHARED = _cores() >= 2 and os.environ.get("DMC_ONE_THREAD", "") != "1"


def _helper() -> ThreadPoolExecutor:
    if not _POOL:
        _POOL.append(ThreadPoolExecutor(max_workers=1, thread_name_prefix="dmc-helper"))
    return _POOL[0]


def _after_fork() -> None:
    """A forked child has no helper thread (only the forking thread survives a fork): it
    starts its own, with a fresh lock (the parent's may have been held)."""
    global _LOCK
    _POOL.clear()
    _LOCK = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork)


@contextmanager
def serial() -> Iterator[None]:
    """Within this block, the calling thread runs both halves of every :func:`both` itself."""
    before = getattr(_STATE, "serial", False)
    _STATE.serial = True
    try:
        yield
    finally:
        _STATE.serial = before


def both(first: Callable[[], _A], second: Callable[[], _B]) -> tuple[_A, _B]:
    """(first(), second()), ``second`` on the helper thread when it is free and this thread
    may use it, else here after ``first``. Both must be thread-safe (numba kernels that write
    only their own outputs)."""
    if not _SHARED or getattr(_STATE, "serial", False) or not _LOCK.acquire(blocking=False):
        return first(), second()
    try:
        pending = _helper().submit(second)
        try:
            a = first()
        finally:
            b = pending.result()  # wait for the helper even when ``first`` raised
        return a, b
    finally:
        _LOCK.release()


def split(key: str, n: int, work: Callable[[int, int], _A]) -> list[_A]:
    """[work(0, k), work(k, n)]: the range [0, n) in two pieces, in order, [0, k) on this
    thread and [k, n) on the helper when it is free (as :func:`both`; else both here), or
    [work(0, n)] for n < 2. ``key`` names the call site: its k follows the times of its last
    calls (an item's time on each thread, the helper's counted from the hand-over), so that
    the two finish together. ``work`` must be thread-safe and give each item the same result
    wherever it runs (then the pieces are bitwise those of one call)."""
    if n < 2:
        return [work(0, n)]
    share = _SHARE.get(key, 0.5)
    k = min(max(round(n * (1.0 - share)), 1), n - 1)
    ends: dict[str, float] = {}

    def part(lo: int, hi: int, who: str) -> _A:
        out = work(lo, hi)
        ends[who] = time.perf_counter()
        return out

    t0 = time.perf_counter()
    here = threading.get_ident()
    ran_on: list[int] = []

    def theirs() -> _A:
        ran_on.append(threading.get_ident())
        return part(k, n, "helper")

    mine, other = both(lambda: part(0, k, "here"), theirs)
    if ran_on and ran_on[0] != here:  # shared: learn the proportion from the two times
        here_rate = max(ends["here"] - t0, 1e-9) / k  # per item
        helper_rate = max(ends["helper"] - t0, 1e-9) / (n - k)
        target = here_rate / (here_rate + helper_rate)
        lo, hi = SHARE_RANGE
        _SHARE[key] = min(max(0.5 * share + 0.5 * target, lo), hi)
    return [mine, other]
