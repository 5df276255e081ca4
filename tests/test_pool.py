"""The dashboard's one solver pool: bounded processes for any number of tabs, the newest
request of each tab wins, tabs are served in turn, dead processes are replaced."""

from __future__ import annotations

import threading
import time

import pytest
from app.pool import SolverPool

from conftest import Inbox
from dmc import PAPER_SCENARIO


class Tab(Inbox):
    """What a browser tab's session sees of the pool."""

    def __init__(self, pool: SolverPool) -> None:
        super().__init__()
        self.ch = pool.channel(self)

    def wait(self, kinds, timeout=120.0):
        return super().wait(kinds, timeout)


@pytest.fixture(scope="module")
def pool():
    p = SolverPool(2)
    assert p.ready.wait(120)
    yield p
    p.close()


def _scenario(k: int) -> dict:
    return PAPER_SCENARIO.with_(case="C1", target=(1.8, -1.8, 1.62 + 0.01 * k)).to_dict()


def test_twenty_tabs_share_two_processes_and_all_get_their_plan(pool):
    pids = set(pool.pids)
    tabs = [Tab(pool) for _ in range(20)]
    rids = [t.ch.submit("solve", _scenario(k % 10)) for k, t in enumerate(tabs)]
    for k, (t, rid) in enumerate(zip(tabs, rids, strict=True)):
        done = t.wait({"done"})
        assert done["id"] == rid
        assert done["scenario"]["target"][2] == pytest.approx(1.62 + 0.01 * (k % 10))
        assert t.wait({"figures"})["id"] == rid
        assert len(pool.pids) == 2
    assert set(pool.pids) == pids and pool.restarts == 0  # no process more, none replaced
    for t, rid in zip(tabs, rids, strict=True):  # no cross-talk: a tab hears only its own
        while not t.q.empty():
            assert t.q.get()["id"] == rid
        t.ch.close()


def test_newest_request_of_a_tab_wins_and_a_flood_does_not_starve_others(pool):
    a, b = Tab(pool), Tab(pool)
    stop = threading.Event()
    sent: list[int] = []

    def flood():  # tab A changes its input every 50 ms, like a dragged slider
        k = 0
        while not stop.is_set():
            sent.append(a.ch.submit("solve", _scenario(k % 10)))
            k += 1
            time.sleep(0.05)

    th = threading.Thread(target=flood)
    th.start()
    time.sleep(0.3)
    rid_b = b.ch.submit("solve", PAPER_SCENARIO.with_(case="C1").to_dict())
    done_b = b.wait({"done"}, timeout=60)
    stop.set()
    th.join()
    assert done_b["id"] == rid_b
    last = sent[-1]
    seen = {}
    while seen.get(last) not in ("done",):
        msg = a.wait({"done", "cancelled"})
        seen[msg["id"]] = msg["type"]
    # every older request of A was answered "cancelled" (stale), none solved after the last
    assert all(seen.get(r) in ("cancelled", "done", None) for r in sent)
    assert sum(v == "cancelled" for v in seen.values()) >= len(sent) // 2
    a.ch.close()
    b.ch.close()


def test_a_tabs_live_re_plans_run_one_after_another(pool):
    """A live re-plan (dragged gizmo) does not stop the one running, and does not take the
    other, idle process either: it starts when the one before it has answered."""
    from app.pool import is_final

    t = Tab(pool)
    first = t.ch.submit("solve", _scenario(1), None, {"live": True}, interrupt=False)
    end = time.monotonic() + 120
    while not any(s.job and s.job[1] == first for s in pool._slots):
        assert time.monotonic() < end, "no process took the request"
        time.sleep(0.01)
    second = t.ch.submit("solve", _scenario(2), None, {"live": True}, interrupt=False)
    seen: list[tuple[int, str]] = []
    while not any(i == second and is_final(m) for i, m in seen):
        msg = t.q.get(timeout=120)
        seen.append((msg["id"], msg))
    ids = [i for i, _ in seen]
    assert first in ids and second in ids
    assert max(k for k, i in enumerate(ids) if i == first) < ids.index(second)
    assert any(i == first and m["type"] == "done" for i, m in seen)  # not cancelled
    t.ch.close()


def test_a_tab_that_fails_on_a_message_still_gets_the_next(pool):
    """A bug in a tab's handler is logged; the process's reader goes on delivering (before,
    the reader thread died and that process's answers were lost to every tab)."""

    class Flaky(Tab):
        failed = False

        def __call__(self, msg):
            if not self.failed:
                self.failed = True
                raise RuntimeError("a bug in the tab")
            super().__call__(msg)

    t = Flaky(pool)
    rid = t.ch.submit("solve", _scenario(3))
    assert t.wait({"done"})["id"] == rid and t.failed
    t.ch.close()


def test_a_dead_process_is_replaced_and_its_tab_told(pool):
    t = Tab(pool)
    t.ch.submit("solve", _scenario(3))
    t.wait({"progress", "done"})
    t.ch.crash_for_test()
    msg = t.wait({"restarted"})
    assert "exited" in msg["reason"]
    rid = t.ch.submit("solve", _scenario(4))
    assert t.wait({"done"})["id"] == rid
    assert len(pool.pids) == 2
    t.ch.close()


def test_a_hung_solve_is_killed_and_replaced(pool):
    """A solve that never looks at its stop flag: a newer request asks it to stop, the pool
    kills its process after KILL_AFTER_S, tells the tab, and solves the newer request."""
    from app.worker import KILL_AFTER_S

    t = Tab(pool)
    hang = t.ch.submit("hang", {})
    end = time.monotonic() + 120  # until a process has taken it (they may still be starting)
    while not any(s.job and s.job[1] == hang for s in pool._slots):
        assert time.monotonic() < end, "no process took the request"
        time.sleep(0.05)
    t0 = time.monotonic()
    rid = t.ch.submit("solve", _scenario(5))
    got = {}
    while len(got) < 2:  # in either order: the other process may solve it before the kill
        msg = t.wait({"restarted", "done"}, timeout=60)
        got[msg["type"]] = (msg, time.monotonic())
    assert "did not stop" in got["restarted"][0]["reason"]
    assert got["restarted"][1] - t0 >= KILL_AFTER_S - 0.5
    assert got["done"][0]["id"] == rid
    assert len(pool.pids) == 2
    t.ch.close()
