"""Dashboard latency on this machine, measured in headless Chromium (Debian's /usr/bin/chromium).

* page load -> first solved frame: from ``page.goto`` until the browser shows the solved plan;
* input change -> first frame of the new animation: the torque limit is typed into its box and
  Enter pressed; measured on the server (input event -> frame 0 of the new plan sent, debounce
  included) and in the browser (Enter -> the new "Solved" status rendered).

* live re-planning while the grasp point is dragged (``--drag``): the gizmo's drag events
  (30 per second, as viser sends them) move the grasp point 4 cm over 4 s in C1 and in C2; the
  number of new plans shown during the drag, per second.

    python benchmarks/bench_dashboard.py [--trials 10] [--drag]
"""

from __future__ import annotations

import argparse
import statistics
import time

from app.browser import CHROMIUM, CHROMIUM_ARGS, number_box
from playwright.sync_api import sync_playwright


def _stats(xs: list[float]) -> str:
    return (
        f"median {statistics.median(xs):.3f} s  min {min(xs):.3f}  max {max(xs):.3f}  (n={len(xs)})"
    )


def main() -> None:
    from app.main import Dashboard

    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--drag", action="store_true", help="only the live re-planning drag")
    a = ap.parse_args()
    if a.drag:
        return drag()
    dash = Dashboard(port=0)
    dash.default_plan(timeout=120)
    loads, server_lat, browser_lat = [], [], []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        for _ in range(3):
            page = browser.new_page(viewport={"width": 1500, "height": 1000})
            t0 = time.perf_counter()
            page.goto(dash.url)
            page.get_by_text("Solved C2").first.wait_for(timeout=60_000)
            page.locator(".js-plotly-plot .main-svg").first.wait_for(timeout=60_000)
            loads.append(time.perf_counter() - t0)
            page.close()
        page = browser.new_page(viewport={"width": 1500, "height": 1000})
        page.goto(dash.url)
        page.get_by_text("Solved C2").first.wait_for(timeout=60_000)
        time.sleep(2.0)
        session = next(iter(dash.sessions.values()))
        box = number_box(page, "torque limit")
        for k in range(a.trials):
            value = 0.2 - 0.005 * (k + 1)
            n = session.plans_shown
            box.click()
            box.fill(f"{value:.3f}")
            t0 = time.perf_counter()
            box.press("Enter")
            assert session.wait_for_plan(n + 1, timeout=60)
            page.get_by_text(f"of {value:.3g} N m").first.wait_for(timeout=30_000)
            browser_lat.append(time.perf_counter() - t0)
            server_lat.append(session.latencies[-1])
            time.sleep(0.5)
        browser.close()
    dash.stop()
    print(f"page load -> first solved frame:        {_stats(loads)}")
    print(f"input -> first new frame (server side): {_stats(server_lat)}")
    print(f"input -> new plan rendered (browser):   {_stats(browser_lat)}")
    print("(C2, paper scenario, warm-started; debounce 0.25 s included)")


def drag(seconds: float = 4.0, rate_hz: float = 30.0) -> None:
    """Plans per second shown during a drag of the gizmo (see the module docstring), first
    with a bare websocket client (viser's protocol, nothing rendered: the server's own rate),
    then with headless Chromium rendering the scene on the same two cores."""
    _drag("websocket client", seconds, rate_hz, browser=False)
    _drag("headless Chromium", seconds, rate_hz, browser=True)


def _drag(label: str, seconds: float, rate_hz: float, browser: bool) -> None:
    import threading
    from types import SimpleNamespace

    import numpy as np
    from app.browser import websocket_tab
    from app.main import Dashboard

    from dmc import PAPER_SCENARIO

    dash = Dashboard(port=0)
    dash.default_plan(timeout=120)
    stop = threading.Event()
    with sync_playwright() as p:
        if browser:
            chromium = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = chromium.new_page(viewport={"width": 1500, "height": 1000})
            page.goto(dash.url)
            page.get_by_text("Solved C2").first.wait_for(timeout=60_000)
        else:
            url = dash.url.replace("http://", "ws://")
            threading.Thread(target=websocket_tab, args=(url, stop), daemon=True).start()
        end = time.monotonic() + 60
        while not dash.sessions and time.monotonic() < end:
            time.sleep(0.1)
        time.sleep(2.0)
        session = next(iter(dash.sessions.values()))
        for case in ("C1", "C2"):
            n = session.plans_shown
            session.apply_scenario(PAPER_SCENARIO.with_(case=case))
            assert session.wait_for_plan(n + 1, timeout=120)
            time.sleep(3.0)  # its charts
            start = np.array(PAPER_SCENARIO.target)
            n0, t0 = session.plans_shown, time.perf_counter()
            k = 0
            while time.perf_counter() - t0 < seconds:
                a = (time.perf_counter() - t0) / seconds
                pos = tuple(float(x) for x in start + a * np.array([0.04, 0.0, 0.0]))
                session._on_gizmo(
                    SimpleNamespace(target=SimpleNamespace(position=pos), phase="update")
                )
                k += 1
                time.sleep(max(0.0, t0 + k / rate_hz - time.perf_counter()))
            shown = session.plans_shown - n0
            elapsed = time.perf_counter() - t0
            end = SimpleNamespace(target=SimpleNamespace(position=pos), phase="end")
            session._on_gizmo(end)
            if not session.wait_for_plan(session.plans_shown + 1, timeout=60):
                print(f"{label}, {case}: no plan arrived after the release", flush=True)
            print(
                f"{label}, {case}: {shown} plans shown during a {elapsed:.1f} s drag = "
                f"{shown / elapsed:.2f} plans/s ({k} drag events)",
                flush=True,
            )
        if browser:
            chromium.close()
    stop.set()
    dash.stop()


if __name__ == "__main__":
    main()
