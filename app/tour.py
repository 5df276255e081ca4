"""Presentation: the guided tour of the paper's scenario (C1, then C2, then C3, what the plans
keep, a tumbling target), driving the camera, the presentation chart and a caption at every
step.

The tour runs on its own thread and takes commands from the presentation panel's buttons (and
so from the arrow keys, Space and Escape): "next", "back", "pause" (toggles) and "exit".
"""

from __future__ import annotations

import math
import queue
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import viser

from dmc import PAPER_SCENARIO

if TYPE_CHECKING:
    from app.session import Session

#: camera position and look-at point [m] of the opening view
HOME_VIEW = ((-1.2, -6.4, 3.6), (1.1, -1.3, 1.3))
VIEWS = (HOME_VIEW, ((-6.0, -3.0, 4.0), (1.2, -1.2, 1.5)), ((2.0, -7.5, 7.0), (1.4, -1.5, 1.6)))
TOUR_SPEED = 20.0


@dataclass(frozen=True)
class Step:
    """One tour step: the case to plan (None: keep the plan shown), the chart, the camera
    view and the caption."""

    case: str | None
    chart: str
    view: tuple
    title: str
    text: str
    changes: tuple = ()  # (field, value) pairs on top of the paper's scenario

    def scenario(self):
        """The scenario this step plans (None: keep the plan shown)."""
        if self.case is None:
            return None
        return PAPER_SCENARIO.with_(case=self.case, **dict(self.changes))


STEPS = (
    Step(
        "C1",
        "joint_rates",
        VIEWS[0],
        "C1: arm rates as variables",
        "The solver shapes all seven joint-rate profiles; the wheels follow eq. (4) and the "
        "base never turns.",
    ),
    Step(
        "C2",
        "torque",
        VIEWS[1],
        "C2: wheel rates, pseudoinverse",
        "The wheels are the input; the arm takes their momentum with the least joint motion "
        "(eq. 3). The torques stay inside the dashed limit.",
    ),
    Step(
        "C3",
        "joint_rates",
        VIEWS[2],
        "C3: wheel rates, QR basic solution",
        "Only three joints move; the rest of the arm rides along as one rigid link.",
    ),
    Step(
        None,
        "clearance",
        VIEWS[0],
        "Flyable",
        "No part of the arm comes closer than the clearance to the chaser's body or the "
        "target: the distances stay above the dashed margin.",
    ),
    Step(
        "C1",
        "capture",
        VIEWS[2],
        "A tumbling target",
        "The target spins at 2 deg/s. The gripper meets the turning handle aligned with it, "
        "turning with it, at the requested relative speed (violet: the handle's path).",
        (("target_spin", (0.0, 0.0, math.radians(2.0))), ("match_orientation", True)),
    ),
    Step(
        None,
        "attitude",
        VIEWS[1],
        "That is DMC",
        "The base attitude stays fixed: the arm absorbs the momentum the wheels give it.",
    ),
)


def fly_camera(client: viser.ClientHandle, view, seconds: float = 1.0) -> None:
    """Move the camera smoothly to ``view`` = (position, look_at) [m]."""
    p1, l1 = (np.asarray(v, dtype=float) for v in view)
    cam = client.camera
    p0, l0 = np.asarray(cam.position), np.asarray(cam.look_at)
    n = max(1, int(30 * seconds))
    for k in range(1, n + 1):
        a = 0.5 - 0.5 * math.cos(math.pi * k / n)
        with client.atomic():
            cam.position = tuple(p0 + a * (p1 - p0))
            cam.look_at = tuple(l0 + a * (l1 - l0))
        time.sleep(seconds / n)


class Tour:
    """The tour of one tab: a thread stepping through :data:`STEPS`, and its commands."""

    def __init__(self, session: Session) -> None:
        self.session = session
        self.index = 0
        self.paused = False
        self._commands: queue.Queue[str] = queue.Queue()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> None:
        self.thread.start()

    @property
    def running(self) -> bool:
        return self.thread.is_alive()

    def command(self, what: str) -> None:
        """ "next", "back", "pause" (pause / resume) or "exit"."""
        self._commands.put(what)

    def _run(self) -> None:
        s = self.session
        i = 0
        while 0 <= i < len(STEPS) and not s.closed:
            self.index = i
            step = STEPS[i]
            s.show_caption(f"Step {i + 1} of {len(STEPS)}: {step.title}", step.text)
            want = step.scenario()
            if (want is not None and s.scenario != want) or s.traj is None:
                n = s.plans_shown
                s.apply_scenario(want or PAPER_SCENARIO)
                if not s.wait_for_plan(n + 1, timeout=60):
                    s.show_caption("Tour stopped", "no plan arrived")
                    return
            s.show_tour_chart(step.chart)
            s.restart_playback(TOUR_SPEED)
            fly_camera(s.client, step.view)
            traj = s.traj
            seconds = (traj.t[-1] / TOUR_SPEED if traj is not None else 5.0) + 1.0
            what = self._wait(seconds)
            if what == "exit":
                return
            i = max(0, i - 1) if what == "back" else i + 1
        if not s.closed and i >= len(STEPS):
            s.show_caption("Tour done", "Back (←) replays a step; Escape leaves the presentation.")

    def _wait(self, seconds: float) -> str:
        """Wait out a step, obeying commands; returns "next", "back" or "exit"."""
        s = self.session
        left = seconds
        end = time.monotonic() + left
        while not s.closed:
            try:
                what = self._commands.get(timeout=0.1)
            except queue.Empty:
                if not self.paused and time.monotonic() >= end:
                    return "next"
                continue
            if what == "pause":
                paused = not self.paused
                if paused:
                    left = max(0.0, end - time.monotonic())
                else:
                    end = time.monotonic() + left
                # the playback first, then the flag: whoever sees the tour paused sees the
                # playback stopped too (a browser test read "paused" and "Playing" in between)
                s.set_tour_paused(paused)
                self.paused = paused
                continue
            if what in ("next", "back", "exit"):
                if self.paused:
                    s.set_tour_paused(False)
                    self.paused = False
                return what
        return "exit"
