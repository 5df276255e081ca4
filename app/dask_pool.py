"""The dashboard's solves on an existing Dask cluster (``dmc-dashboard --scheduler ADDRESS``).

Same interface as :class:`app.pool.SolverPool`: one channel per tab. A request becomes one Dask
task (``app.worker.answer`` on a worker, the model loaded once per worker process); its
progress and answer come back through a ``distributed.Queue`` of the tab, read on a thread. The
tab's newest request id lives in a ``distributed.Variable``: a running solve checks it (at most
every 0.2 s) and stops when a newer request or a cancel replaced it, and a task that starts
after it went stale answers ``cancelled`` at once. A worker that dies mid-task is Dask's to
recover: the scheduler re-runs the task on another worker. Tabs' tasks share the cluster in
the scheduler's order.
"""

from __future__ import annotations

import itertools
import threading
import time
import uuid
from collections.abc import Callable
from typing import Any

from app.worker import Message, answer

CHECK_EVERY_S = 0.2


def run_request(msg: Message, queue_name: str, flag_name: str) -> None:
    """A dashboard request on a Dask worker (see the module docstring)."""
    from distributed import Queue, Variable

    out, flag = Queue(queue_name), Variable(flag_name)
    rid = msg["id"]
    state = {"at": 0.0, "wanted": flag.get(timeout=10) == rid}
    if not state["wanted"]:
        out.put({"type": "cancelled", "id": rid, "stale": True})
        return

    def wanted() -> bool:
        now = time.monotonic()
        if now - state["at"] > CHECK_EVERY_S:
            state["at"], state["wanted"] = now, flag.get(timeout=10) == rid
        return bool(state["wanted"])

    answer(msg, out.put, wanted)


class DaskPool:
    """Every tab's solves on the Dask cluster at ``address``."""

    def __init__(self, address: str) -> None:
        from dmc.sweep import connect_scheduler
        from dmc.sweep.rows import warm_up

        self.client = connect_scheduler(address)  # InputError naming it if none answers
        self.client.run(warm_up)  # model and compiled kernels, once per worker
        self._ids = itertools.count(1)
        self._tag = uuid.uuid4().hex[:8]
        self.restarts = 0
        self.ready = threading.Event()
        self.ready.set()
        self._closed = False

    @property
    def size(self) -> int:
        return len(self.client.scheduler_info().get("workers", {}))

    @property
    def pids(self) -> list[int]:
        return list(self.client.run(_pid).values())

    def channel(self, on_message: Callable[[Message], None]) -> DaskChannel:
        return DaskChannel(self, next(self._ids), on_message)

    def close(self) -> None:
        self._closed = True
        self.client.close()


def _pid() -> int:
    import os

    return os.getpid()


class DaskChannel:
    """One tab's line to a :class:`DaskPool` (the interface of ``app.pool.PoolChannel``)."""

    def __init__(self, pool: DaskPool, cid: int, on_message: Callable[[Message], None]):
        from distributed import Queue, Variable

        self.pool = pool
        self.id = cid
        self.restarts = 0
        self.ready = pool.ready
        self._on_message = on_message
        name = f"dmc-dashboard-{pool._tag}-{cid}"
        self._queue_name, self._flag_name = f"{name}-out", f"{name}-latest"
        self._queue = Queue(self._queue_name, client=pool.client)
        self._flag = Variable(self._flag_name, client=pool.client)
        self._flag.set(0)
        self._futures: dict[int, Any] = {}
        self._closed = False
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        while not self._closed and not self.pool._closed:
            try:
                msg = self._queue.get(timeout=0.5)
            except Exception:  # TimeoutError when idle; a closed client at shutdown
                continue
            if msg.get("type") not in ("progress", "done") or msg.get("final"):
                self._futures.pop(msg.get("id"), None)
            self._on_message(msg)

    def submit(
        self,
        kind: str,
        scenario: dict,
        warm: list | dict | None = None,
        extra: dict | None = None,
        interrupt: bool = True,  # on a cluster every newer request stops the running one
    ) -> int:
        rid = next(self.pool._ids)
        self._flag.set(rid)
        msg = dict({"type": kind, "id": rid, "scenario": scenario, "warm": warm}, **(extra or {}))
        self._futures[rid] = self.pool.client.submit(
            run_request, msg, self._queue_name, self._flag_name, pure=False, retries=1
        )
        return rid

    def cancel(self) -> None:
        self._flag.set(-1)

    def crash_for_test(self) -> None:  # the cluster's workers are not ours to kill
        pass

    @property
    def pid(self) -> int | None:
        return None

    def close(self) -> None:
        self._closed = True
        try:
            self._flag.set(-1)
        except Exception:
            pass
