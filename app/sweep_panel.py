"""The dashboard's "Sweep" folder: a what-if map over two scenario fields, solved on the
dashboard's solver pool, filling in as rows arrive.

The tab's current scenario is the base; two fields (grasp point components, final velocity
components, torque limit, final time, clearance) get a range each. The sweep goes to the pool
one task at a time on its own channel (so other tabs' solves are served in between, and a
newer sweep replaces a running one); each task is a line of neighbouring grid points solved
with warm starts (``dmc.sweep.rows.solve_batch``). The map is ``dmc.sweep.maps``'s. "Load
cell": a click on a cell of the map (or its indices typed in) puts that cell's scenario in the
tab and solves it.
"""

from __future__ import annotations

import json
import threading
from typing import TYPE_CHECKING, Any

import pyarrow as pa

from app.figures import FigureJson
from dmc.errors import InputError
from dmc.sweep.engine import make_batches
from dmc.sweep.maps import sweep_figure
from dmc.sweep.spec import SweepSpec
from dmc.sweep.store import schema

if TYPE_CHECKING:
    import viser

    from app.session import Session

#: sweepable from the panel: field -> (label, unit, default start, default stop)
FIELDS = {
    "target_x": ("grasp x", "m", 1.7, 1.9),
    "target_y": ("grasp y", "m", -1.9, -1.7),
    "target_z": ("grasp z", "m", 1.6, 1.8),
    "vfinal_x": ("v_final x", "m/s", -0.005, 0.005),
    "vfinal_y": ("v_final y", "m/s", -0.005, 0.005),
    "vfinal_z": ("v_final z", "m/s", -0.005, 0.005),
    "tau_max": ("torque limit", "N m", 0.05, 0.3),
    "t_f": ("final time", "s", 60.0, 140.0),
    "clearance": ("clearance", "m", 0.0, 0.1),
}
MAX_CELLS = 400
CELL_LABEL = "Load cell"
#: a click on a cell of the sweep map writes "x index, y index" into the cell box (viser has no
#: plotly click events: an <img> whose load error installs the handler, as React inserts HTML
#: without running <script> tags; the server sees an ordinary text input update)
_CLICKS = (
    '<img alt="" style="display:none" src="data:," onerror="'
    "if(!window.__dmcSweepClicks){window.__dmcSweepClicks=1;setInterval(function(){"
    "document.querySelectorAll('.js-plotly-plot').forEach(function(el){"
    "var m=el.layout&&el.layout.updatemenus;"
    "if(el.__dmcSweep||!m||!m[0]||!m[0].buttons||m[0].buttons[0].label!=='plan?')return;"
    "el.__dmcSweep=1;el.on('plotly_click',function(d){var p=d.points[0];"
    "var lab=Array.from(document.querySelectorAll('label')).find(function(l){"
    f"return l.textContent.trim()==='{CELL_LABEL}';}});if(!lab)return;"
    "var box=lab.closest('div').parentElement.querySelector('input,textarea');if(!box)return;"
    "var proto=box.tagName==='TEXTAREA'?HTMLTextAreaElement.prototype:HTMLInputElement.prototype;"
    "var set=Object.getOwnPropertyDescriptor(proto,'value').set;"
    "set.call(box,p.pointIndex[1]+', '+p.pointIndex[0]);"
    "box.dispatchEvent(new Event('input',{bubbles:true}));});});},500);}"
    '">'
)


class SweepPanel:
    """The Sweep folder of one tab."""

    def __init__(self, gui: viser.GuiApi, session: Session) -> None:
        self.session = session
        labels = {k: v[0] for k, v in FIELDS.items()}
        self._by_label = {v: k for k, v in labels.items()}
        with gui.add_folder("Sweep", expand_by_default=False):
            self.inputs: dict[str, dict[str, Any]] = {}
            for axis, key in (("x", "target_x"), ("y", "target_z")):
                _, _unit, lo, hi = FIELDS[key]
                self.inputs[axis] = {
                    "field": gui.add_dropdown(
                        f"{axis} field", tuple(labels.values()), initial_value=labels[key]
                    ),
                    "start": gui.add_number(f"{axis} from", lo, step=1e-4),
                    "stop": gui.add_number(f"{axis} to", hi, step=1e-4),
                    "num": gui.add_number(f"{axis} points", 5, min=1, max=20, step=1),
                }
            self.run = gui.add_button("Run sweep on the solver pool")
            self.status = gui.add_markdown("")
            self.plot = gui.add_plotly(_empty(), aspect=1.1)  # type: ignore[arg-type]
            self.cell = gui.add_text(
                CELL_LABEL, "", hint="click a cell of the map, or type 'x index, y index'"
            )
            self.clicks = gui.add_html(_CLICKS)
        self.run.on_click(lambda ev: self.start())
        self.cell.on_update(lambda ev: self.load_cell())
        self.spec: SweepSpec | None = None
        self.records: dict[int, dict] = {}
        self._todo: list[list[int]] = []
        self._rid: int | None = None
        self._lock = threading.RLock()
        self.channel = session.dash.pool.channel(self._on_message)

    def make_spec(self) -> SweepSpec:
        """The sweep the inputs describe, over the tab's current scenario."""
        grid = {}
        for w in self.inputs.values():
            key = self._by_label[str(w["field"].value)]
            if key in grid:
                raise InputError("sweep", "choose two different fields")
            grid[key] = {
                "start": float(w["start"].value),
                "stop": float(w["stop"].value),
                "num": int(w["num"].value),
            }
        spec = SweepSpec.from_dict({"base": self.session.scenario.to_dict(), "grid": grid})
        if spec.n_rows > MAX_CELLS:
            raise InputError("sweep", f"{spec.n_rows} cells; at most {MAX_CELLS} from here")
        return spec

    def start(self) -> None:
        try:
            spec = self.make_spec()
        except InputError as exc:
            self.status.content = f"**Sweep not started**: {exc}"
            return
        with self._lock:
            self.spec, self.records = spec, {}
            self._todo = make_batches(spec, list(range(spec.n_rows)), spec.shape[-1])
        self.status.content = f"Sweeping {spec.n_rows} cells on the solver pool..."
        self._redraw()
        self._next()

    def _next(self) -> None:
        with self._lock:
            if self.spec is None or not self._todo:
                self._rid = None
                return
            rows = self._todo.pop(0)
            spec = self.spec
            # the id is set before the answer can be read (it comes on another thread)
            self._rid = self.channel.submit(
                "sweep",
                {"spec": spec.to_dict(), "digest": spec.digest, "rows": rows},
                extra=self.session.robot,
            )

    def _on_message(self, msg: dict[str, Any]) -> None:
        with self._lock:
            stale = msg.get("id") != self._rid
        if self.session.closed or stale:
            return
        if msg["type"] == "sweep_rows":
            with self._lock:
                for r in msg["records"]:
                    self.records[r["row"]] = r
                n, total = len(self.records), self.spec.n_rows if self.spec else 0
            solved = sum(r["status"] == "solved" for r in self.records.values())
            self.status.content = f"{n} of {total} cells: {solved} with a plan"
            self._redraw()
            self._next()
        elif msg["type"] == "restarted":
            self._next()  # the pool replaced the process; go on with the next line

    def _redraw(self) -> None:
        spec = self.spec
        if spec is None:
            return
        with self._lock:
            table = pa.Table.from_pylist(list(self.records.values()), schema=schema(spec))
        fig = sweep_figure(table, spec, compact=True)
        self.plot.figure = FigureJson(json.loads(fig.to_json()))  # type: ignore[assignment]

    def load_cell(self) -> None:
        """Put the scenario of the cell named in the cell box ("x index, y index") in the tab
        and solve it."""
        text = str(self.cell.value).strip()
        spec = self.spec
        if not text:
            return
        if spec is None:
            self.status.content = "Run a sweep first, then click a cell."
            return
        try:
            ix, iy = (int(v) for v in text.replace(" ", "").split(","))
        except ValueError:
            self.status.content = f"cell {text!r}: expected 'x index, y index', e.g. '2, 0'"
            return
        (xk, xv), (yk, yv) = spec.axes
        if not (0 <= ix < len(xv) and 0 <= iy < len(yv)):
            self.status.content = f"cell ({ix}, {iy}) is outside the {len(xv)} x {len(yv)} map"
            return
        self.status.content = f"Loaded the cell {xk} = {xv[ix]:g}, {yk} = {yv[iy]:g}"
        self.session.apply_scenario(spec.scenario({xk: xv[ix], yk: yv[iy]}))

    def close(self) -> None:
        self.channel.close()


def _empty() -> FigureJson:
    return FigureJson({"data": [], "layout": {"title": {"text": "no sweep yet"}, "height": 300}})
