"""Solving sweep rows: the work one task does, on whatever process runs it.

A task is a batch of consecutive rows of one grid line (neighbours along the last swept
field); each row after the first starts from the last solved neighbour's solution (a warm
start; ``plan`` falls back to the default guess when it leads nowhere). The model and the
compiled kernels are loaded once per process.
"""

from __future__ import annotations

import math
import time
from contextlib import nullcontext
from functools import lru_cache
from typing import Any

from dmc._helper_thread import serial
from dmc.errors import DmcError, InfeasiblePlanError, InputError
from dmc.model import ChaserModel
from dmc.planner.chain import plan
from dmc.sweep.spec import SweepSpec
from dmc.warmup import warm_up as compile_kernels

#: metric columns of every row (NaN when there is no plan)
METRICS = ("path_length_m", "Sm", "Sr", "max_abs_tau_Nm", "min_clearance_m")
STATUS = ("solved", "infeasible", "error")


_SPECS: dict[str, SweepSpec] = {}  # this process's parsed specs, by digest


def _spec(digest: str, spec_json: dict) -> SweepSpec:
    if digest not in _SPECS:
        _SPECS.clear()
        _SPECS[digest] = SweepSpec.from_dict(spec_json)
    return _SPECS[digest]


@lru_cache(maxsize=4)
def worker_model(urdf: str | None = None, name: str = "chaser.urdf") -> ChaserModel:
    """The chaser model of this process (loaded once): the package's, or the description
    given as URDF text ``urdf`` (shipped with the task, so a worker on another machine needs
    no copy of the file; ``name`` names it)."""
    return ChaserModel.from_urdf() if urdf is None else ChaserModel.from_urdf_text(urdf, name)


def warm_up(urdf: str | None = None, name: str = "chaser.urdf") -> float:
    """Load the model and the compiled kernels in this process; returns the seconds it took."""
    t0 = time.perf_counter()
    compile_kernels(worker_model(urdf, name), ("C1",))
    return time.perf_counter() - t0


def solve_row(model: ChaserModel, spec: SweepSpec, row: int, warm: Any = None) -> tuple[dict, Any]:
    """One row: (its record, its plan's ``WarmStart`` (x and SLSQP's Hessian factor) to
    warm-start a neighbour, or None)."""
    point = spec.point(row)
    rec: dict[str, Any] = {"row": row, **point}
    rec.update(
        case=None, status="error", constraint="", violation=math.nan, message="",
        iterations=0, warm_started=False, solve_s=math.nan,
    )  # fmt: skip
    rec.update({k: math.nan for k in METRICS})
    t0 = time.perf_counter()
    x = None
    try:
        scenario = spec.scenario(point)
        rec["case"] = scenario.case
        res = plan(model, scenario, warm_start=warm)
    except InfeasiblePlanError as exc:
        rec.update(status="infeasible", constraint=exc.constraint, violation=float(exc.violation))
        rec["message"] = str(exc)
    except InputError as exc:
        rec.update(status="error", constraint=exc.field, message=str(exc))
    except DmcError as exc:
        rec.update(status="error", message=str(exc))
    except Exception as exc:  # a bug must not stop the sweep: the row says what happened
        rec.update(status="error", message=f"{type(exc).__name__}: {exc}")
    else:
        m = res.metrics
        rec.update(status="solved", iterations=res.report.iterations)
        rec["warm_started"] = bool(res.report.warm_started)
        rec.update({k: float(getattr(m, k)) for k in METRICS})
        x = res.warm_start
    rec["solve_s"] = time.perf_counter() - t0
    return rec, x


def solve_batch(
    spec_json: dict,
    digest: str,
    rows: list[int],
    urdf: str | None = None,
    name: str = "chaser.urdf",
    helper: bool = False,
) -> list[dict]:
    """Solve ``rows`` (consecutive neighbours) in order, each warm-started from the last solved
    one, for the chaser of URDF text ``urdf`` (default the package's); returns one record per
    row. ``helper``: the solves may share their loops with the helper thread
    (``dmc._helper_thread``), for a sweep whose workers leave cores free; by default each
    solve keeps to its own thread, as when the workers fill the cores."""
    spec = _spec(digest, spec_json)
    model = worker_model(urdf, name)
    out, warm = [], None
    with nullcontext() if helper else serial():
        for r in rows:
            rec, x = solve_row(model, spec, r, warm)
            out.append(rec)
            if x is not None:
                warm = x
    return out
