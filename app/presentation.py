"""Presentation layout of one tab: the scene and one large chart, for a projector.

Turning presentation mode on docks a "Presentation" panel on the left (56 % of the window,
at least 640 px) holding the caption (22 px), one chart chosen from the chart tabs (fonts of
18 px) and the tour's buttons, and minimizes the control panel to its bar (one click brings
the controls back). Text is sized for a 1280 x 720 projector: body text >= 18 px, chart text
>= 16 px. Arrow keys step the tour back and forth, Space pauses it, Escape leaves the
presentation (viser has no key events: a small script in the panel turns the keys into clicks
on the panel's own buttons, so the server sees ordinary button events).
"""

from __future__ import annotations

import copy
import html
import json
import re
from collections.abc import Callable
from typing import TYPE_CHECKING

import plotly.graph_objects as go
import viser

from app.figures import CHART_TITLES, FigureJson
from dmc import Scenario, Trajectory, charts

if TYPE_CHECKING:
    from app.session import Session

#: charts of one curve per axis, redrawn with every curve on the same axes
OVERLAID: dict[str, Callable[[dict[str, Trajectory], Scenario], go.Figure]] = {
    "torque": lambda p, s: charts.wheel_torques(p, s, overlay=True),
    "joint_rates": lambda p, s: charts.joint_rates(p, overlay=True),
    "position": lambda p, s: charts.end_effector_position(p, s, overlay=True),
    "velocity": lambda p, s: charts.end_effector_velocity(p, s, overlay=True),
}

WIDTH_FRACTION = 0.56
MIN_WIDTH_PX = 640
BUTTONS = ("◀ Back", "Pause", "Next ▶", "Exit")
#: body text of the whole page while presenting (the caption is larger still)
STYLE = (
    "<style>body, .mantine-Text-root, .mantine-InputWrapper-label, .mantine-Select-input, "
    "button, input { font-size: 18px !important; } .dmc-caption { font-size: 22px; "
    "line-height: 1.35; } .dmc-caption h3 { font-size: 26px; margin: 0 0 6px; }</style>"
)
#: Arrow keys, Space and Escape -> clicks on the panel's buttons (an <img> whose load error
#: installs one keydown listener: React inserts HTML without running <script> tags).
_KEYS = (
    '<img alt="" style="display:none" src="data:," onerror="'
    "if(!window.__dmcKeys){window.__dmcKeys=1;"
    "document.addEventListener('keydown',function(e){"
    "var t=e.target&&e.target.tagName;if(t==='INPUT'||t==='TEXTAREA')return;"
    "var m={ArrowRight:['Next ▶'],ArrowLeft:['◀ Back'],Escape:['Exit'],"
    "' ':['Pause','Resume']}[e.key];if(!m)return;"
    "var b=Array.from(document.querySelectorAll('button')).find("
    "function(x){return m.indexOf(x.textContent.trim())>=0;});"
    "if(b){e.preventDefault();b.click();}"
    '});}">'
)


def large(fig: FigureJson) -> FigureJson:
    """A chart laid out for the projector: 18 px text, 22 px title, legend underneath."""
    f = copy.deepcopy(fig.fig)
    layout = f.setdefault("layout", {})
    layout["font"] = {"size": 18}
    layout["margin"] = {"l": 80, "r": 20, "t": 60, "b": 100}
    layout["legend"] = {"orientation": "h", "y": -0.22, "x": 0, "font": {"size": 16}}
    title = layout.get("title")
    if isinstance(title, dict):
        layout["title"] = dict(title, font={"size": 22})
    for key, ax in list(layout.items()):
        if key.startswith(("xaxis", "yaxis")) and isinstance(ax, dict):
            ax = dict(ax, tickfont={"size": 16})
            if isinstance(ax.get("title"), dict):
                ax["title"] = dict(ax["title"], font={"size": 16})
            layout[key] = ax
    for a in layout.get("annotations", []) or []:
        if isinstance(a, dict):
            a["font"] = dict(a.get("font", {}), size=16)
    return FigureJson(f, fig.cursor_t)


class Presentation:
    """The presentation panel of one tab (created when presentation mode turns on)."""

    def __init__(self, session: Session) -> None:
        self.session = session
        gui = session.client.gui
        self.chart = "torque"
        self._cache: tuple[tuple[int, str], FigureJson] | None = None
        self.panel = gui.add_panel()
        with self.panel.add_tab("Presentation", viser.Icon.PRESENTATION):
            self.caption = gui.add_html(self._caption_html("Presentation", ""))
            self.buttons = gui.add_button_group("Tour", BUTTONS)
            self.select = gui.add_dropdown(
                "Chart", tuple(CHART_TITLES.values()), initial_value=CHART_TITLES[self.chart]
            )
            # viser draws the plot height = aspect x width (its docstring says width/height)
            self.plot = gui.add_plotly(self._figure(), aspect=0.62)  # type: ignore[arg-type]
            # the page style and the keys live here: the minimized control panel unmounts its
            # own content
            self.keys = gui.add_html(STYLE + _KEYS)
        self.select.on_update(lambda ev: self._on_select())
        self.buttons.on_click(lambda ev: session.on_tour_button(str(ev.target.value)))
        width = session.client.camera.image_width
        self.width = max(MIN_WIDTH_PX, int(WIDTH_FRACTION * width)) if width else 720
        self.panel.dock_left()
        self.panel.set_width(self.width)
        gui.main_panel.minimize()

    @staticmethod
    def _caption_html(title: str, text: str) -> str:
        body = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", html.escape(text))
        return f'<div class="dmc-caption"><h3>{html.escape(title)}</h3><p>{body}</p></div>'

    def show_caption(self, title: str, text: str) -> None:
        self.caption.content = self._caption_html(title, text)

    def _figure(self) -> FigureJson:
        s = self.session
        key = (id(s.traj), self.chart)
        if self._cache is None or self._cache[0] != key:
            self._cache = (key, self._build())
        return large(self._cache[1].with_cursor(s.t))

    def _build(self) -> FigureJson:
        """The chart for the plan shown: the per-axis charts redrawn on one axes (readable
        from the back of a room), the others as the control panel has them."""
        s = self.session
        build = OVERLAID.get(self.chart)
        if build is None or s.traj is None or s.result is None:
            return s.figure(self.chart)
        scenario = Scenario.from_dict(s.result["scenario"])
        fig = build({scenario.case: s.traj}, scenario)
        return FigureJson(json.loads(fig.to_json()))

    def _on_select(self) -> None:
        key = next(k for k, v in CHART_TITLES.items() if v == self.select.value)
        if key != self.chart:
            self.chart = key
            self.refresh()

    def show_chart(self, key: str) -> None:
        """Show chart ``key`` (the tour's choice; the dropdown follows)."""
        self.chart = key
        self.select.value = CHART_TITLES[key]
        self.refresh()

    def refresh(self) -> None:
        """Re-send the chart (a new plan, or the time cursor moved)."""
        self.plot.figure = self._figure()  # type: ignore[assignment]

    def set_paused(self, paused: bool) -> None:
        """The pause button says what it does next."""
        self.buttons.options = tuple("Resume" if b == "Pause" and paused else b for b in BUTTONS)

    def close(self) -> None:
        self.panel.remove()
        self.session.client.gui.main_panel.expand()
