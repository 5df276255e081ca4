"""Plotly figures as JSON dicts (built in the worker by ``dmc.charts``), with a time cursor.

viser's plotly handle serialises whatever it is given through ``to_json()``, so the dashboard
keeps the worker's JSON and only edits the cursor shape, never rebuilding the figure.
"""

from __future__ import annotations

import copy
import json
from typing import Any

CHART_TITLES = {
    "torque": "Wheel torques",
    "joint_rates": "Joint rates",
    "position": "End effector r_h",
    "velocity": "End effector v_h",
    "attitude": "Base attitude",
    "momentum": "Momentum split",
    "clearance": "Clearance",
    "capture": "Capture",
}


class FigureJson:
    """A plotly figure dict that viser can send (``to_json``), with a movable time cursor."""

    def __init__(self, fig: dict[str, Any], cursor_t: float | None = None) -> None:
        self.fig = fig
        self.cursor_t = cursor_t

    @classmethod
    def compact(cls, fig: dict[str, Any]) -> FigureJson:
        """The library's figure, laid out for the side panel: no title (the tab names it),
        tight margins, legend underneath."""
        layout = dict(fig.get("layout", {}))
        layout.pop("title", None)
        layout["margin"] = {"l": 50, "r": 8, "t": 8, "b": 40}
        layout["legend"] = {"orientation": "h", "y": -0.12, "x": 0, "font": {"size": 10}}
        layout["font"] = {"size": 9}
        for key, ax in list(layout.items()):  # short axis titles: the tab says what is plotted
            if key.startswith("yaxis") and isinstance(ax, dict) and "title" in ax:
                text = ax["title"].get("text", "") if isinstance(ax["title"], dict) else ""
                layout[key] = dict(ax, title={"text": text, "font": {"size": 9}, "standoff": 2})
        return cls(dict(fig, layout=layout))

    def with_cursor(self, t: float | None) -> FigureJson:
        return FigureJson(self.fig, t)

    def to_json(self) -> str:
        fig = self.fig
        if self.cursor_t is not None:
            fig = copy.copy(fig)
            layout = dict(fig.get("layout", {}))
            shapes = [s for s in layout.get("shapes", []) if s.get("name") != "cursor"]
            shapes.append(
                {
                    "type": "line",
                    "name": "cursor",
                    "xref": "x",
                    "yref": "paper",
                    "x0": self.cursor_t,
                    "x1": self.cursor_t,
                    "y0": 0,
                    "y1": 1,
                    "line": {"color": "rgba(255,140,40,0.9)", "width": 2},
                }
            )
            layout["shapes"] = shapes
            fig["layout"] = layout
        return json.dumps(fig)


def placeholder(title: str) -> FigureJson:
    return FigureJson(
        {"data": [], "layout": {"title": {"text": f"{title}: solving..."}, "height": 300}}
    )
