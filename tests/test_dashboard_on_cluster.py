"""`dmc-dashboard --scheduler`: every tab's solves and sweeps run on an existing Dask cluster.

Tabs are bare websocket clients (``app.browser.websocket_tab``); the plans must come from
the cluster's worker processes, the newest request of a tab must win, and a sweep from the
panel must fill in."""

from __future__ import annotations

import os
import threading
import time

import pytest
from app.browser import websocket_tab

from conftest import wait_until
from dmc import PAPER_SCENARIO

pytest.importorskip("dask.distributed")


_wait = wait_until


@pytest.fixture(scope="module")
def cluster_dash():
    from app.main import Dashboard
    from dask.distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            pids = set(client.run(os.getpid).values())
            dash = Dashboard(port=0, scheduler=cluster.scheduler_address)
            stop = threading.Event()
            yield dash, pids, stop
            stop.set()
            dash.stop()


def _tab(dash, stop):
    before = set(dash.sessions)
    threading.Thread(
        target=websocket_tab, args=(dash.url.replace("http", "ws"), stop), daemon=True
    ).start()
    _wait(lambda: set(dash.sessions) - before, 60, "the tab's session")
    (cid,) = set(dash.sessions) - before
    return dash.sessions[cid]


def test_solves_run_on_the_cluster_and_the_newest_request_wins(cluster_dash):
    dash, pids, stop = cluster_dash
    default = dash.default_plan(timeout=180)
    assert default is not None and default["pid"] in pids  # solved by a cluster worker
    s = _tab(dash, stop)
    n = s.plans_shown
    s.apply_scenario(PAPER_SCENARIO.with_(case="C2", tau_max=0.25))  # ~2 s: replaced mid-solve
    time.sleep(0.3)
    s.apply_scenario(PAPER_SCENARIO.with_(case="C1", target=(1.8, -1.8, 1.66)))
    assert s.wait_for_plan(n + 1, timeout=120)
    _wait(lambda: s.result["scenario"]["target"][2] == 1.66, 60, "the newest plan")
    assert s.result["scenario"]["case"] == "C1" and s.result["pid"] in pids
    kinds = [k for _, k, d in s.events]
    assert "cancelled" in kinds  # the C2 solve was stopped on its worker


def test_a_sweep_from_the_panel_fills_in_on_the_cluster(cluster_dash):
    dash, _pids, stop = cluster_dash
    s = _tab(dash, stop)
    s.apply_scenario(PAPER_SCENARIO.with_(case="C1"))
    sw = s.sweep
    sw.inputs["x"]["num"].value = 2
    sw.inputs["y"]["num"].value = 2
    sw.start()
    _wait(lambda: len(sw.records) == 4, 180, "the sweep's 4 cells")
    assert {r["status"] for r in sw.records.values()} <= {"solved", "infeasible"}


def test_a_scheduler_that_is_not_there_is_refused_before_serving():
    """`dmc-dashboard --scheduler` with an address no scheduler answers at (here one with no
    port) exits 2 naming it, before it listens."""
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-m", "app.main", "--port", "0", "--scheduler", "nowhere"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    assert "error: --scheduler: cannot connect to the Dask scheduler 'nowhere'" in r.stderr
    assert "missing port" in r.stderr and "Traceback" not in r.stderr
