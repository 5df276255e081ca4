"""Dashboard latency on this machine, measured in headless Chromium (Debian's /usr/bin/chromium).

* page load -> first solved frame: from ``page.goto`` until the browser shows the solved plan;
* input change -> first frame of the new animation: the torque limit is typed into its box and
  Enter pressed; measured on the server (input event -> frame 0 of the new plan sent, debounce
  included) and in the browser (Enter -> the new "Solved" status rendered).

    python benchmarks/bench_dashboard.py [--trials 10]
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
    a = ap.parse_args()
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


if __name__ == "__main__":
    main()
