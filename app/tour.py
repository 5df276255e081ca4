"""Presentation: the guided tour of the paper's scenario (C1, then C2, then C3) with a
caption per step and a camera flight."""

from __future__ import annotations

import math
import time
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

STEPS = (
    (
        "C1",
        "**C1 — arm rates as variables.** The solver shapes all seven joint-rate "
        "profiles; the wheels follow eq. (4) and the base never turns.",
    ),
    (
        "C2",
        "**C2 — wheel rates, pseudoinverse.** The wheels are the input; the arm takes "
        "their momentum with the least joint motion (eq. 3).",
    ),
    (
        "C3",
        "**C3 — wheel rates, QR basic solution.** Only three joints move; the rest of "
        "the arm rides along as one rigid link.",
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


def run_tour(session: Session) -> None:
    """Play the three cases in presentation mode (runs on its own thread)."""
    ui = session.ui
    ui.present.value = True
    ui.playing.value = True
    ui.speed.value = f"×{TOUR_SPEED:g}"
    ui.loop.value = False
    for i, (case, text) in enumerate(STEPS):
        if session.closed:
            return
        session.show_caption(f"Step {i + 1} of {len(STEPS)}", text)
        n = session.plans_shown
        session.apply_scenario(PAPER_SCENARIO.with_(case=case))
        if not session.wait_for_plan(n + 1, timeout=60):
            session.show_caption("Tour stopped", "no plan arrived")
            return
        fly_camera(session.client, VIEWS[i % len(VIEWS)])
        traj = session.traj
        end = time.monotonic() + (traj.t[-1] / TOUR_SPEED if traj is not None else 5.0) + 1.0
        while time.monotonic() < end and not session.closed:
            time.sleep(0.1)
    session.show_caption(
        "Tour done", "The base attitude stayed fixed in all three cases: that is DMC."
    )
