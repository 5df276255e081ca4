"""The helper thread that shares the planner's compiled loops: the same numbers as one
thread, and never a wait on a busy helper."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from dmc import PAPER_SCENARIO, _helper_thread
from dmc.planner.problem import build_problem


def _evaluations(prob, x):
    prob.reset()
    values = prob.evaluate(x)
    prob.reset()
    return values, prob.evaluate(x, jacobian=True)


@pytest.mark.parametrize("case", ("C1", "C2", "C4"))
def test_shared_evaluations_are_bitwise_those_of_one_thread(model, case, monkeypatch):
    """Eq. (3)'s stage derivatives and the clearance distances split over two threads give
    exactly the numbers of one thread (the same arithmetic on the same items)."""
    prob = build_problem(model, PAPER_SCENARIO.with_(case=case))
    x = prob.x0 + 0.01 * np.random.default_rng(4).normal(size=prob.nx)
    monkeypatch.setattr(_helper_thread, "_SHARED", True)
    shared = _evaluations(prob, x)
    monkeypatch.setattr(_helper_thread, "_SHARED", False)
    alone = _evaluations(prob, x)
    for a, b in zip(shared, alone, strict=True):
        for name in ("objective", "eq", "ineq", "d_objective", "d_eq", "d_ineq"):
            u, v = getattr(a, name), getattr(b, name)
            if u is not None or v is not None:
                np.testing.assert_array_equal(u, v, err_msg=name)
    assert len(shared[1].ineq) > 1000  # the clearance rows were many enough to be shared


def test_both_runs_the_second_half_on_the_helper_when_it_is_free(monkeypatch):
    monkeypatch.setattr(_helper_thread, "_SHARED", True)
    here = threading.get_ident()
    a, b = _helper_thread.both(threading.get_ident, threading.get_ident)
    assert a == here and b != here


def test_a_busy_helper_or_a_serial_block_runs_both_halves_here(monkeypatch):
    monkeypatch.setattr(_helper_thread, "_SHARED", True)
    here = threading.get_ident()
    with _helper_thread.serial():
        assert _helper_thread.both(threading.get_ident, threading.get_ident) == (here, here)
    assert _helper_thread.both(threading.get_ident, threading.get_ident)[1] != here
    lock = _helper_thread._LOCK
    assert lock.acquire(blocking=False)  # another solve holds the helper
    try:
        assert _helper_thread.both(threading.get_ident, threading.get_ident) == (here, here)
    finally:
        lock.release()


def test_a_failing_half_waits_for_the_other_and_frees_the_helper(monkeypatch):
    monkeypatch.setattr(_helper_thread, "_SHARED", True)
    done = threading.Event()

    def first():
        raise ValueError("first half")

    def second():
        done.wait(0.05)
        done.set()
        return 2

    with pytest.raises(ValueError, match="first half"):
        _helper_thread.both(first, second)
    assert done.is_set()  # the helper's half had finished before the error came out
    assert not _helper_thread._LOCK.locked()


def test_split_covers_the_range_in_order_and_gives_a_slower_helper_less(monkeypatch):
    """``split`` hands [0, k) to this thread and [k, n) to the helper, in order; when the
    helper takes longer per item, its share of the next calls shrinks (within SHARE_RANGE)
    until the two finish together."""
    monkeypatch.setattr(_helper_thread, "_SHARED", True)
    monkeypatch.setattr(_helper_thread, "_SHARE", {})
    here = threading.get_ident()

    def work(lo, hi):  # 0.1 ms per item here, 0.3 ms on the helper
        time.sleep((hi - lo) * (1e-4 if threading.get_ident() == here else 3e-4))
        return list(range(lo, hi))

    shares = []
    for _ in range(6):
        pieces = _helper_thread.split("test", 40, work)
        assert pieces[0] + pieces[1] == list(range(40)) and len(pieces[0]) >= 1
        shares.append(_helper_thread._SHARE["test"])
    lo, hi = _helper_thread.SHARE_RANGE
    assert all(lo <= s <= hi for s in shares)
    assert shares[-1] < 0.35  # a quarter of the items would balance the two exactly
    assert _helper_thread.split("test", 1, work) == [[0]]
    with _helper_thread.serial():  # one thread: both pieces here, nothing learnt
        before = _helper_thread._SHARE["test"]
        first, second = _helper_thread.split("test", 40, work)
        assert first + second == list(range(40))
        assert _helper_thread._SHARE["test"] == before
