"""Running a sweep on Dask (``dask.distributed``): a local cluster by default, or an existing
one by address.

Rows are grouped into tasks of up to ``batch`` consecutive neighbours (never across grid
lines, so that warm starts follow the grid); a task costs the scheduler about a millisecond
and solves for tenths of a second or more, so scheduling stays a few percent of the work
(``benchmarks/bench_sweep.py`` measures it). Dask re-runs the tasks of a worker that dies on
the others; finished tasks are written as they arrive (``dmc.sweep.store``), so a killed sweep
loses only the tasks in flight and the next run resumes.
"""

from __future__ import annotations

import logging
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from dmc.errors import InputError
from dmc.model import ChaserModel
from dmc.sweep.rows import solve_batch, warm_up
from dmc.sweep.spec import SweepSpec
from dmc.sweep.store import ResultStore

CONSOLIDATE_S = 30.0  # [s] RESULTS.parquet is brought up to date at least this often
#: a task whose finished result could not be fetched (its worker died holding it) is submitted
#: again, at most this many times (the rows' own errors are records, not exceptions)
RESUBMITS = 2

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SweepSummary:
    """What a run did. Attributes: rows (in the grid), solved, infeasible, errors (all rows
    in the results), ran (rows solved by this run), wall_s, plans_per_s (this run), workers."""

    rows: int
    solved: int
    infeasible: int
    errors: int
    ran: int
    wall_s: float
    plans_per_s: float
    workers: int

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def make_batches(spec: SweepSpec, todo: list[int], batch: int) -> list[list[int]]:
    """Split the rows to solve into runs of consecutive rows on one grid line, at most
    ``batch`` long."""
    line = spec.shape[-1]
    out: list[list[int]] = []
    cur: list[int] = []
    for r in sorted(todo):
        if cur and (r != cur[-1] + 1 or r // line != cur[-1] // line or len(cur) >= batch):
            out.append(cur)
            cur = []
        cur.append(r)
    if cur:
        out.append(cur)
    return out


def default_batch(n_rows: int, workers: int) -> int:
    """Enough tasks to keep every worker busy to the end (about 4 per worker), at most 16
    rows each."""
    return max(1, min(16, math.ceil(n_rows / max(1, 4 * workers))))


class Progress:
    """A one-line progress bar with rate and ETA on a terminal; silent otherwise."""

    def __init__(self, total: int, stream: TextIO | None = None) -> None:
        self.total, self.done, self.t0 = total, 0, time.perf_counter()
        self.stream = stream if stream is not None else sys.stderr
        self.on = bool(getattr(self.stream, "isatty", lambda: False)())

    def add(self, n: int) -> None:
        self.done += n
        if not self.on:
            return
        el = time.perf_counter() - self.t0
        rate = self.done / el if el > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        width = 30
        fill = int(width * self.done / max(1, self.total))
        eta_s = f"{eta:5.0f} s" if math.isfinite(eta) else "    ?"
        self.stream.write(
            f"\r[{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} rows "
            f"{rate:5.2f} plans/s  ETA {eta_s}"
        )
        self.stream.flush()

    def close(self) -> None:
        if self.on:
            self.stream.write("\n")
            self.stream.flush()


def connect_scheduler(scheduler: str):
    """A Dask client of the existing scheduler at ``scheduler`` (``tcp://host:port``), waiting
    for it as long as Dask's own setting says (``distributed.comm.timeouts.connect``: 30 s
    by default; ``DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT=5s`` in the environment, say).

    Raises:
        InputError: (field "scheduler") the address is malformed, or no scheduler answers
            there within that time.
    """
    import dask
    from dask.distributed import Client

    try:
        return Client(scheduler, timeout=dask.config.get("distributed.comm.timeouts.connect"))
    except (OSError, ValueError, TimeoutError) as exc:  # no scheduler there, or no address
        raise InputError(
            "scheduler",
            f"cannot connect to the Dask scheduler {scheduler!r} (tcp://host:port): {exc}",
        ) from None


def _client(scheduler: str | None, workers: int):
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return connect_scheduler(scheduler), None
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    return Client(cluster), cluster


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    scheduler: str | None = None,
    workers: int | None = None,
    batch: int | None = None,
    urdf: str | None = None,
    on_rows: Callable[[list[dict]], None] | None = None,
    progress: TextIO | None = None,
) -> SweepSummary:
    """Solve every row of ``spec`` not yet in ``out`` and write RESULTS.parquet.

    Args:
        scheduler: address of an existing Dask scheduler (``tcp://host:port``); None starts
            (and stops) a local cluster of ``workers`` processes (default: the cores).
        batch: rows per task (default :func:`default_batch`).
        urdf: the chaser's description (default the package's); its text goes to the workers
            with the tasks, and its SHA-256 into the results' metadata.
        on_rows: called with each finished task's records (the dashboard's live map).
        progress: stream for the progress bar (default stderr; shown only on a terminal).
    Raises:
        InputError: ``out`` holds the results of another sweep (or of another chaser), or
            no Dask scheduler answers at ``scheduler`` (:func:`connect_scheduler`).
        ModelError: the description cannot be read or does not follow the contract.
    """
    t0 = time.perf_counter()
    model = ChaserModel.from_urdf() if urdf is None else ChaserModel.from_urdf(urdf)
    text = None if urdf is None else Path(urdf).read_text()
    name = Path(model.urdf_path).name
    store = ResultStore(out, spec, model.urdf_sha256)
    done = store.done_rows()
    todo = [r for r in range(spec.n_rows) if r not in done]
    n_workers = workers or os.cpu_count() or 1
    ran = 0
    if todo:
        client, cluster = _client(scheduler, n_workers)
        try:
            from dask.distributed import as_completed

            n_workers = max(1, len(client.scheduler_info().get("workers", {})) or n_workers)
            client.run(warm_up, text, name)  # model and compiled kernels, once per worker
            batches = make_batches(spec, todo, batch or default_batch(len(todo), n_workers))
            # a local cluster with fewer workers than cores: each solve may use a second one
            helper = scheduler is None and n_workers < (os.cpu_count() or 1)
            spec_json, digest = spec.to_dict(), spec.digest

            def submit(b: list[int]) -> Any:
                return client.submit(
                    solve_batch, spec_json, digest, b, text, name, helper, pure=False, retries=1
                )

            futures = [submit(b) for b in batches]
            batch_of = {f.key: (b, 0) for f, b in zip(futures, batches, strict=True)}
            bar = Progress(len(todo), progress)
            last = time.monotonic()
            pending = as_completed(futures)
            for fut in pending:
                try:
                    records = fut.result()
                except Exception:
                    # a worker killed after it finished this task takes the result with it
                    # (seen: Dask's client then fails to fetch it); the rows are solved again
                    b, tries = batch_of.pop(fut.key)
                    if tries >= RESUBMITS:
                        raise
                    log.warning("a sweep task's result was lost; submitting its rows again")
                    again = submit(b)
                    batch_of[again.key] = (b, tries + 1)
                    pending.add(again)
                    continue
                store.add(records)
                ran += len(records)
                bar.add(len(records))
                if on_rows is not None:
                    on_rows(records)
                if time.monotonic() - last > CONSOLIDATE_S:
                    store.consolidate()
                    last = time.monotonic()
            bar.close()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    table = store.consolidate()
    status = table.column("status").to_pylist()
    wall = time.perf_counter() - t0
    return SweepSummary(
        rows=spec.n_rows,
        solved=status.count("solved"),
        infeasible=status.count("infeasible"),
        errors=status.count("error"),
        ran=ran,
        wall_s=wall,
        plans_per_s=ran / wall if wall > 0 else 0.0,
        workers=n_workers,
    )
