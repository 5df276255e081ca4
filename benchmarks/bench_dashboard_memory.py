"""Memory of the dashboard with 1, 5 and 20 open tabs, all sharing one solver pool.

Tabs are websocket clients that speak viser's protocol (no browser: what is measured is the
server, and 20 software-WebGL Chromium tabs would measure the browser). Each tab asks for its
own plan (C1 at its own grasp point); the script waits until every tab has it, then sums the
resident memory of the server process and all its child processes (/proc).

    python benchmarks/bench_dashboard_memory.py [--workers 2] [--tabs 1 5 20]
"""

from __future__ import annotations

import argparse
import os
import threading
import time
from pathlib import Path

from app.browser import websocket_tab

from dmc import PAPER_SCENARIO


def _tree_rss_mb(root: int) -> tuple[float, int]:
    """(resident MB, processes) of ``root`` and every descendant."""
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d.name))
    total, n, todo = 0.0, 0, [root]
    while todo:
        pid = todo.pop()
        try:
            for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1]) / 1024
                    n += 1
        except OSError:
            continue
        todo += children.get(pid, [])
    return total, n


def main() -> None:
    from app.main import Dashboard

    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tabs", type=int, nargs="*", default=[1, 5, 20])
    a = ap.parse_args()
    dash = Dashboard(port=0, workers=a.workers)
    assert dash.default_plan(timeout=120) is not None
    url = dash.url.replace("http", "ws")
    stop = threading.Event()
    opened = 0
    print(f"dashboard with a pool of {a.workers} solver processes")
    for n in a.tabs:
        while opened < n:
            threading.Thread(target=websocket_tab, args=(url, stop), daemon=True).start()
            opened += 1
        end = time.monotonic() + 60
        while len(dash.sessions) < n and time.monotonic() < end:
            time.sleep(0.1)
        sessions = list(dash.sessions.values())
        t0 = time.perf_counter()
        counts = {id(s): s.plans_shown for s in sessions}
        for k, s in enumerate(sessions):
            target = (1.8, -1.8, 1.62 + 0.01 * (k % 20))
            s.apply_scenario(PAPER_SCENARIO.with_(case="C1", target=target))
        for s in sessions:
            s.wait_for_plan(counts[id(s)] + 1, timeout=300)
        wall = time.perf_counter() - t0
        got = sum(s.plans_shown > counts[id(s)] for s in sessions)
        rss, procs = _tree_rss_mb(os.getpid())
        print(
            f"{n:3d} tabs: {got}/{len(sessions)} got their plan in {wall:5.1f} s; server + pool "
            f"{procs} processes, {rss:6.0f} MB resident"
        )
    stop.set()
    dash.stop()


if __name__ == "__main__":
    main()
