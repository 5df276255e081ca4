"""Feasibility maps of a sweep (``dmc sweep ... --html MAP.html``): plotly heatmaps over two
swept fields (the first two with more than one value), the other swept fields on a slider.

Four maps per slider position: whether a plan exists (and which constraint failed where it
does not), the torque the plan needs, its path length, and its least clearance (where known).
Hovering a cell shows the row's values and message. The page is self-contained (plotly.js is
inside).
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import plotly.graph_objects as go
import pyarrow.parquet as pq
from plotly.subplots import make_subplots

from dmc.errors import InputError
from dmc.files import atomic_write
from dmc.sweep.spec import SweepSpec

#: status map categories, in colour order
CATEGORIES = (
    "solved",
    "collision",
    "wheel_torque",
    "joint_limits",
    "joint_velocity",
    "wheel_speed",
    "reach",
    "final_velocity",
    "other",
    "error",
)
_COLORS = (
    "#2ca02c", "#d62728", "#ff7f0e", "#9467bd", "#8c564b",
    "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#000000",
)  # fmt: skip
VALUE_MAPS = (
    ("max_abs_tau_Nm", "required torque max |τ_r| [N m]"),
    ("path_length_m", "path length Υ [m]"),
    ("min_clearance_m", "least clearance [m]"),
)


def _category(status: str, constraint: str) -> int:
    if status == "solved":
        return 0
    if status == "error":
        return CATEGORIES.index("error")
    return CATEGORIES.index(constraint) if constraint in CATEGORIES else CATEGORIES.index("other")


def _discrete_scale() -> list[list[Any]]:
    n = len(CATEGORIES)
    scale: list[list[Any]] = []
    for i, c in enumerate(_COLORS):
        scale += [[i / n, c], [(i + 1) / n, c]]
    return scale


def sweep_figure(table: Any, spec: SweepSpec, compact: bool = False) -> go.Figure:
    """The maps of a results table (pyarrow) for its spec; ``compact``: one map at a time on
    one axes, chosen with buttons (for a side panel; the first slider position only)."""
    rows = {r["row"]: r for r in table.to_pylist()}
    axes = [(k, v) for k, v in spec.axes if len(v) > 1] or list(spec.axes[:1])
    xk, xv = axes[0]
    yk, yv = axes[1] if len(axes) > 1 else ("", ("",))
    others = [(k, v) for k, v in spec.axes if k not in (xk, yk)]
    combos = list(itertools.product(*(v for _, v in others))) or [()]
    if compact:
        combos = combos[:1]
        fig = go.Figure()
    else:
        fig = make_subplots(
            rows=2, cols=2, subplot_titles=["plan found? (else: the failing constraint)"]
            + [t for _, t in VALUE_MAPS], horizontal_spacing=0.3, vertical_spacing=0.14,
        )  # fmt: skip
    cells: list[Any] = [{}] * 4 if compact else [
        {"row": r, "col": c} for r, c in ((1, 1), (1, 2), (2, 1), (2, 2))
    ]  # fmt: skip
    n_traces = 4
    for ci, combo in enumerate(combos):
        fixed = dict(zip([k for k, _ in others], combo, strict=True))
        Z = np.full((len(yv), len(xv)), np.nan)
        V = {k: np.full((len(yv), len(xv)), np.nan) for k, _ in VALUE_MAPS}
        text = np.full((len(yv), len(xv)), "not solved yet", dtype=object)
        for iy, y in enumerate(yv):
            for ix, x in enumerate(xv):
                point = {**fixed, xk: x, **({yk: y} if yk else {})}
                row = _row_of(spec, point)
                r = rows.get(row)
                if r is None:
                    continue
                Z[iy, ix] = _category(r["status"], r["constraint"] or "")
                for k, _ in VALUE_MAPS:
                    V[k][iy, ix] = r[k] if r[k] is not None else np.nan
                text[iy, ix] = (
                    f"row {row}: {r['status']}"
                    + (f" ({r['constraint']}, by {r['violation']:.3g})" if r["constraint"] else "")
                    + "<br>" + (r["message"] or "")[:160]
                )  # fmt: skip
        visible = ci == 0
        fig.add_trace(
            go.Heatmap(
                x=list(xv), y=list(yv), z=Z, text=text, hoverinfo="x+y+text",
                zmin=-0.5, zmax=len(CATEGORIES) - 0.5, colorscale=_discrete_scale(),
                colorbar={"x": 1.0 if compact else 0.37, "y": 0.5 if compact else 0.79,
                          "len": 1.0 if compact else 0.45, "ticktext": list(CATEGORIES),
                          "tickvals": list(range(len(CATEGORIES)))},
                visible=visible, name="status",
            ),
            **cells[0],
        )  # fmt: skip
        for (k, label), cell, cb in zip(
            VALUE_MAPS, cells[1:], ((1.0, 0.79), (0.37, 0.21), (1.0, 0.21)), strict=True
        ):
            fig.add_trace(
                go.Heatmap(
                    x=list(xv), y=list(yv), z=V[k], text=text, hoverinfo="x+y+z+text",
                    colorscale="Viridis", visible=visible and not compact, name=label,
                    colorbar={"x": 1.0, "y": 0.5, "len": 1.0} if compact
                    else {"x": cb[0], "y": cb[1], "len": 0.45},
                ),
                **cell,
            )  # fmt: skip
    for cell in cells:
        fig.update_xaxes(title_text=xk, **cell)
        fig.update_yaxes(title_text=yk, **cell)
    if compact:
        names = ["plan?", "torque", "path", "clearance"]
        buttons = [
            {"label": n, "method": "update",
             "args": [{"visible": [j == i for j in range(n_traces)]}]}
            for i, n in enumerate(names)
        ]  # fmt: skip
        fig.update_layout(
            updatemenus=[{"type": "buttons", "direction": "right", "buttons": buttons,
                          "x": 0, "y": 1.12, "xanchor": "left", "yanchor": "bottom"}],
            template="plotly_white", margin={"l": 60, "r": 10, "t": 40, "b": 40},
        )  # fmt: skip
        return fig
    if len(combos) > 1:
        steps = []
        for ci, combo in enumerate(combos):
            vis = [False] * (n_traces * len(combos))
            vis[ci * n_traces : (ci + 1) * n_traces] = [True] * n_traces
            label = ", ".join(f"{k}={v}" for (k, _), v in zip(others, combo, strict=True))
            steps.append({"method": "update", "args": [{"visible": vis}], "label": label})
        fig.update_layout(sliders=[{"steps": steps, "currentvalue": {"prefix": "other fields: "}}])
    fig.update_layout(
        title=f"dmc sweep: {spec.n_rows} rows over {', '.join(spec.fields)}",
        height=900, template="plotly_white",
    )  # fmt: skip
    return fig


def _row_of(spec: SweepSpec, point: dict[str, Any]) -> int:
    idx = [list(v).index(point[k]) for k, v in spec.axes]
    return int(np.ravel_multi_index(idx, spec.shape))


def read_results(path: str | Path) -> tuple[Any, SweepSpec]:
    """A RESULTS.parquet and the spec stored in its metadata."""
    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as exc:
        raise InputError("results", f"{path}: not a readable Parquet file ({exc})") from None
    meta = table.schema.metadata or {}
    if b"dmc_sweep_spec" not in meta:
        raise InputError("results", f"{path}: no dmc sweep spec in its metadata")
    return table, SweepSpec.from_dict(json.loads(meta[b"dmc_sweep_spec"]))


def write_maps(results: str | Path, out: str | Path) -> Path:
    """Write the maps of RESULTS.parquet to a self-contained HTML page."""
    table, spec = read_results(results)
    out = Path(out)
    atomic_write(out, sweep_figure(table, spec).to_html(include_plotlyjs=True, full_html=True))
    return out
