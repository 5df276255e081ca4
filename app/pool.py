"""One bounded pool of solver processes shared by every browser tab.

Each tab talks to the pool through a :class:`PoolChannel` (``submit``, ``cancel``, ``close``).
The pool holds at most one waiting request per tab, the tab's newest: a newer request replaces
the waiting one (answered ``cancelled``, stale) and stops the tab's running solve (its progress
callback sees that it is no longer wanted). Idle processes take the waiting requests of the
tabs in turn (round robin), so one tab's burst of requests cannot starve another's; a tab has
one request running at a time (a live re-plan, which does not stop the running one, waits for
it rather than taking another process). A process
that dies, or that does not stop within ``KILL_AFTER_S`` of being asked to, is killed and
replaced, and the tab whose request it held is told (``restarted``). Memory is bounded by the
pool size, whatever the number of tabs.

The solver process itself is ``app.worker._serve``: it answers one request at a time, and
stops a solve when the shared ``latest`` value no longer holds that request's id.
"""

from __future__ import annotations

import itertools
import logging
import multiprocessing as mp
import threading
import time
from collections import deque
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

from app.worker import KILL_AFTER_S, Message, _serve

#: messages after which a process is free again (``done`` is followed by ``figures``, except
#: for a live re-plan's, which says ``"final": True``)
FINAL = frozenset(
    {"figures", "compared", "sweep_rows", "infeasible", "invalid", "error", "cancelled"}
)


def is_final(msg: Message) -> bool:
    return msg.get("type") in FINAL or (msg.get("type") == "done" and bool(msg.get("final")))


class _Slot:
    """One solver process of the pool, and what it is doing."""

    def __init__(self, pool: SolverPool, index: int) -> None:
        self.pool = pool
        self.index = index
        self.latest = pool._ctx.Value("q", 0)
        self.ready = False
        self.job: tuple[int, int] | None = None  # (channel id, request id) in flight
        self.crash_owner: int | None = None  # test hook: the channel that asked for a crash
        self.cancel_at: float | None = None
        self.proc: Any = None
        self.conn: Connection | None = None
        self.start()

    def start(self) -> None:
        parent, child = self.pool._ctx.Pipe()
        self.conn, self.ready, self.job = parent, False, None
        self.proc = self.pool._ctx.Process(target=_serve, args=(child, self.latest), daemon=True)
        self.proc.start()
        child.close()
        threading.Thread(target=self._read, args=(parent, self.proc), daemon=True).start()

    def _read(self, conn: Connection, proc: Any) -> None:
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                break
            self.pool._on_message(self, msg)
        self.pool._on_exit(self, proc)


class SolverPool:
    """``size`` solver processes for every tab (see the module docstring)."""

    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError(f"a solver pool needs at least 1 process, got {size}")
        self._ctx = mp.get_context("spawn")
        self._cv = threading.Condition()
        self._closed = False
        self._ids = itertools.count(1)
        self._channels: dict[int, PoolChannel] = {}
        self._pending: dict[int, Message] = {}  # channel id -> its newest waiting request
        self._turn: deque[int] = deque()  # channels with a waiting request, in serving order
        self.restarts = 0
        self.ready = threading.Event()
        self._slots = [_Slot(self, i) for i in range(size)]
        threading.Thread(target=self._dispatch, daemon=True).start()
        threading.Thread(target=self._watchdog, daemon=True).start()

    @property
    def size(self) -> int:
        return len(self._slots)

    @property
    def pids(self) -> list[int]:
        return [s.proc.pid for s in self._slots]

    def channel(self, on_message: Callable[[Message], None]) -> PoolChannel:
        """A new tab's line to the pool; ``on_message`` gets that tab's messages only."""
        with self._cv:
            ch = PoolChannel(self, next(self._ids), on_message)
            self._channels[ch.id] = ch
            return ch

    # -- requests -----------------------------------------------------------------------
    def _submit(
        self,
        ch: PoolChannel,
        kind: str,
        scenario: dict,
        warm: Any,
        extra: dict | None = None,
        interrupt: bool = True,
    ) -> int:
        rid = next(self._ids)
        stale = None
        with self._cv:
            if self._closed:
                raise RuntimeError("the solver pool is closed")
            old = self._pending.get(ch.id)
            if old is not None:
                stale = old["id"]
            if interrupt:
                self._stop_running(ch.id)
            msg = {"type": kind, "id": rid, "scenario": scenario, "warm": warm}
            self._pending[ch.id] = dict(msg, **(extra or {}))
            if ch.id not in self._turn:
                self._turn.append(ch.id)
            ch.last_id = rid
            self._cv.notify_all()
        if stale is not None:
            ch.deliver({"type": "cancelled", "id": stale, "stale": True})
        return rid

    def _cancel(self, ch: PoolChannel) -> None:
        with self._cv:
            old = self._pending.pop(ch.id, None)
            if ch.id in self._turn:
                self._turn.remove(ch.id)
            self._stop_running(ch.id)
        if old is not None:
            ch.deliver({"type": "cancelled", "id": old["id"], "stale": False})

    def _stop_running(self, cid: int) -> None:
        """Ask the process running channel ``cid``'s request to stop (lock held)."""
        for s in self._slots:
            if s.job is not None and s.job[0] == cid:
                s.latest.value = -1
                if s.cancel_at is None:
                    s.cancel_at = time.monotonic()

    def _dispatch(self) -> None:
        while True:
            with self._cv:
                while not self._closed and not (self._idle() and self._next() is not None):
                    self._cv.wait()
                if self._closed:
                    return
                slot, cid = self._idle(), self._next()
                assert slot is not None and slot.conn is not None and cid is not None
                self._turn.remove(cid)
                req = self._pending.pop(cid)
                slot.job = (cid, req["id"])
                slot.cancel_at = None
                slot.latest.value = req["id"]
                try:
                    slot.conn.send(req)
                except (BrokenPipeError, OSError):  # the reader replaces it; retry the request
                    slot.job = None
                    self._pending.setdefault(cid, req)
                    self._turn.appendleft(cid)
                    slot.ready = False

    def _next(self) -> int | None:
        """The first channel in turn whose own earlier request is not still running (one
        request per tab at a time: a live re-plan waits for the one before it, whose plan it
        would only overtake, rather than take the other core; a request that interrupted
        the running one goes at once)."""
        busy = {s.job[0] for s in self._slots if s.job is not None and s.cancel_at is None}
        return next((c for c in self._turn if c not in busy), None)

    def _idle(self) -> _Slot | None:
        for s in self._slots:
            if s.ready and s.job is None:
                return s
        return None

    # -- messages from the processes --------------------------------------------------------
    def _on_message(self, slot: _Slot, msg: Message) -> None:
        if msg.get("type") == "ready":
            with self._cv:
                slot.ready = True
                self.ready.set()
                self._cv.notify_all()
            return
        with self._cv:
            job = slot.job
            ch = self._channels.get(job[0]) if job is not None else None
            if job is not None and msg.get("id") == job[1] and is_final(msg):
                slot.job, slot.cancel_at = None, None
                self._cv.notify_all()
        if ch is not None:
            ch.deliver(msg)

    def _on_exit(self, slot: _Slot, proc: Any) -> None:
        with self._cv:
            if self._closed or proc is not slot.proc:
                return
            job = slot.job
            reason = (
                "the solve did not stop when asked"
                if slot.cancel_at is not None
                else f"the solver process exited (code {proc.exitcode})"
            )
            self.restarts += 1
            slot.start()
            owner = job[0] if job is not None else slot.crash_owner
            slot.crash_owner = None
            ch = self._channels.get(owner) if owner is not None else None
            if ch is not None:
                ch.restarts += 1
            self._cv.notify_all()
        if ch is not None:
            ch.deliver({"type": "restarted", "reason": reason})

    def _watchdog(self) -> None:
        """Kill a process that ignores a stop request for KILL_AFTER_S (its reader then
        replaces it)."""
        while not self._closed:
            time.sleep(0.25)
            with self._cv:
                for s in self._slots:
                    if s.cancel_at is not None and time.monotonic() - s.cancel_at > KILL_AFTER_S:
                        if s.proc.is_alive():
                            s.proc.kill()

    def _crash(self, ch: PoolChannel) -> None:
        """Test hook: the process serving ``ch`` (or the first) dies like a segfault would."""
        with self._cv:
            slot = next((s for s in self._slots if s.job and s.job[0] == ch.id), self._slots[0])
            ch.last_slot = slot.index
            slot.crash_owner = ch.id
            assert slot.conn is not None
            slot.conn.send({"type": "crash"})

    def _forget(self, ch: PoolChannel) -> None:
        with self._cv:
            self._pending.pop(ch.id, None)
            if ch.id in self._turn:
                self._turn.remove(ch.id)
            self._stop_running(ch.id)
            self._channels.pop(ch.id, None)

    def close(self) -> None:
        with self._cv:
            self._closed = True
            self._cv.notify_all()
            slots = list(self._slots)
        for s in slots:
            try:
                assert s.conn is not None
                s.conn.send({"type": "stop"})
            except (BrokenPipeError, OSError, AssertionError):
                pass
        for s in slots:
            s.proc.join(timeout=1)
            if s.proc.is_alive():
                s.proc.kill()


class PoolChannel:
    """One tab's line to a :class:`SolverPool`, with the interface of a private worker."""

    def __init__(self, pool: SolverPool, cid: int, on_message: Callable[[Message], None]):
        self.pool = pool
        self.id = cid
        self._on_message = on_message
        self.last_id = 0
        self.last_slot = 0
        self.restarts = 0
        self.ready = pool.ready

    def deliver(self, msg: Message) -> None:
        """Hand a message to the tab; a tab that fails on it is logged, and the reader thread
        (which serves every later message of that process) goes on."""
        try:
            self._on_message(msg)
        except Exception:
            logging.getLogger(__name__).exception("a tab failed on a %s message", msg.get("type"))

    def submit(
        self,
        kind: str,
        scenario: dict,
        warm: list | dict | None = None,
        extra: dict | None = None,
        interrupt: bool = True,
    ) -> int:
        """Queue a ``solve``, ``compare`` or ``sweep`` request; returns its id. A waiting
        older one goes stale; a running one is stopped unless ``interrupt`` is false (live
        re-planning: it finishes and its plan is shown, and the newer one runs after it; a
        tab has one request running at a time, so its previews do not take the other core
        only to be overtaken). ``extra``: more fields of the request: the chaser's
        description (``urdf`` text, ``urdf_name``) to plan for another than the package's,
        ``live`` (skip the charts)."""
        return self.pool._submit(self, kind, scenario, warm, extra, interrupt)

    def cancel(self) -> None:
        """Drop the waiting request and stop the running one (killed if it does not stop)."""
        self.pool._cancel(self)

    def crash_for_test(self) -> None:
        self.pool._crash(self)

    @property
    def pid(self) -> int | None:
        """The process that served (or serves) this tab's latest request."""
        with self.pool._cv:
            for s in self.pool._slots:
                if s.job is not None and s.job[0] == self.id:
                    self.last_slot = s.index
            return self.pool._slots[self.last_slot].proc.pid

    def close(self) -> None:
        self.pool._forget(self)
