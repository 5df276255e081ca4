"""Dashboard logic that needs no browser: the solver worker (latest request wins, cancel,
replacement after a crash), debouncing, and the chart cursor."""

from __future__ import annotations

import json
import time

import pytest
from app.debounce import Debouncer
from app.figures import FigureJson
from app.worker import SolveWorker

from conftest import Inbox
from dmc import PAPER_SCENARIO

#: a hang guard, not a speed target: the worker loads the compiled kernels before it is ready
READY_S = 300


@pytest.fixture(scope="module")
def worker():
    inbox = Inbox()
    w = SolveWorker(inbox)
    assert w.ready.wait(READY_S)
    yield w, inbox
    w.close()


def test_solve_reports_progress_then_result(worker):
    w, inbox = worker
    rid = w.submit("solve", PAPER_SCENARIO.with_(case="C3").to_dict())
    first = inbox.wait({"progress", "done"})
    assert first["type"] == "progress" and first["id"] == rid
    done = inbox.wait({"done"})
    assert done["id"] == rid and done["scenario"]["case"] == "C3"
    assert done["metrics"]["final_position_error_m"] < 1e-3
    assert done["ghost"].shape == done["table"].shape  # the no-DMC contrast comes along
    figs = inbox.wait({"figures"})  # charts follow, so the animation need not wait for them
    assert figs["id"] == rid
    assert set(figs["figures"]) >= {"torque", "joint_rates", "position", "attitude", "momentum"}


def test_latest_request_wins(worker):
    w, inbox = worker
    first = w.submit("solve", PAPER_SCENARIO.with_(case="C4").to_dict())
    second = w.submit("solve", PAPER_SCENARIO.with_(case="C1", tau_max=0.15).to_dict())
    seen = {}
    while second not in seen or seen.get(second) != "done":
        msg = inbox.wait({"done", "cancelled"})
        seen[msg["id"]] = msg["type"]
        if msg["id"] == second:
            assert msg["type"] == "done" and msg["scenario"]["tau_max"] == 0.15
    assert seen.get(first) == "cancelled"


def test_cancel_stops_a_solve(worker):
    w, inbox = worker
    w.submit("solve", PAPER_SCENARIO.with_(case="C2", n_knots=12).to_dict())
    inbox.wait({"progress"})
    w.cancel()
    msg = inbox.wait({"cancelled", "done"})
    assert msg["type"] == "cancelled"


def test_infeasible_and_invalid_requests_are_reported(worker):
    w, inbox = worker
    w.submit("solve", PAPER_SCENARIO.with_(target=(4.0, -4.0, 4.0)).to_dict())
    msg = inbox.wait({"infeasible", "done"})
    assert msg["type"] == "infeasible" and msg["constraint"] == "reach"
    assert "out of reach" in msg["message"]
    bad = dict(PAPER_SCENARIO.to_dict(), tau_max=-1.0)
    w.submit("solve", bad)
    msg = inbox.wait({"invalid", "done"})
    assert msg["type"] == "invalid" and msg["field"] == "tau_max"


def test_dead_worker_is_replaced_and_owner_told(worker):
    w, inbox = worker
    pid = w.pid
    w.crash_for_test()
    msg = inbox.wait({"restarted"})
    assert "exited" in msg["reason"]
    assert w.pid != pid and w.ready.wait(READY_S)
    rid = w.submit("solve", PAPER_SCENARIO.with_(case="C3").to_dict())
    assert inbox.wait({"done"})["id"] == rid


def test_a_live_preview_that_fails_hands_back_its_last_iterate():
    """A live preview (dragged gizmo) that finds no plan returns the solver's last iterate, so
    that the next preview goes on from it rather than from the plan on screen; a full solve's
    refusal does not carry one (its starts were the planner's own)."""
    from app.worker import answer

    from dmc import ChaserModel, plan

    base = plan(ChaserModel.from_urdf(), PAPER_SCENARIO.with_(case="C1"))
    low = PAPER_SCENARIO.with_(case="C1", tau_max=1e-4).to_dict()  # no plan can meet it
    for live in (True, False):
        out: list = []
        req = {"type": "solve", "id": 7, "scenario": low, "warm": base.x.tolist(), "live": live}
        answer(req, out.append, lambda: True)
        (refusal,) = [m for m in out if m["type"] == "infeasible"]
        assert refusal["constraint"] == "wheel_torque"
        if live:
            assert len(refusal["x"]) == len(base.x)
        else:
            assert refusal["x"] is None


def test_a_solve_request_carries_the_plans_hessian_both_ways():
    """The worker answers with SLSQP's Hessian factor beside x, and a request that sends both
    back starts from them (the plan records the factor it started from); a bare x still
    warm-starts, from the identity."""
    import numpy as np
    from app.worker import answer

    from dmc import ChaserModel, plan

    model = ChaserModel.from_urdf()
    base = plan(model, PAPER_SCENARIO.with_(case="C2"))
    moved = PAPER_SCENARIO.with_(case="C2", target=(1.81, -1.8, 1.7)).to_dict()
    starts = {
        "dict": {"x": base.x.tolist(), "hessian": base.hessian.tolist()},
        "list": base.x.tolist(),
    }
    for kind, warm in starts.items():
        out: list = []
        answer(
            {"type": "solve", "id": 3, "scenario": moved, "warm": warm}, out.append, lambda: True
        )
        (done,) = [m for m in out if m["type"] == "done"]
        assert done["report"]["warm_started"]
        assert len(done["hessian"]) == len(base.x) * (len(base.x) + 1) // 2
        recorded = done["sidecar"]["initial_hessian"]
        if kind == "dict":
            np.testing.assert_array_equal(recorded, base.hessian)
        else:
            assert recorded is None


def test_debouncer_coalesces_bursts():
    calls = []
    d = Debouncer(0.1, lambda: calls.append(time.monotonic()))
    for _ in range(10):
        d.trigger()
        time.sleep(0.02)
    assert d.pending
    time.sleep(0.25)
    assert len(calls) == 1 and not d.pending
    d.trigger()
    d.flush()
    assert len(calls) == 2
    d.trigger()
    d.cancel()
    time.sleep(0.2)
    assert len(calls) == 2


def test_figure_cursor_does_not_touch_the_data():
    fig = {"data": [{"x": [0, 1], "y": [2, 3]}], "layout": {"shapes": [{"name": "band"}]}}
    out = json.loads(FigureJson(fig).with_cursor(42.0).to_json())
    assert out["data"] == fig["data"]
    names = [s.get("name") for s in out["layout"]["shapes"]]
    assert names == ["band", "cursor"] and out["layout"]["shapes"][1]["x0"] == 42.0
    assert fig["layout"]["shapes"] == [{"name": "band"}]
    again = json.loads(FigureJson(out).with_cursor(7.0).to_json())
    assert [s["name"] for s in again["layout"]["shapes"]] == ["band", "cursor"]


def test_results_and_compare_markdown():
    from app.panels import compare_markdown, results_markdown

    assert results_markdown(None, None) == "No plan yet."
    metrics = {
        "path_length_m": 0.6753, "Sm": 0.335, "Sm_deg": 19.2, "Sr": 2.96,
        "max_abs_tau_Nm": 0.0528, "final_position_error_m": 2e-8,
        "final_velocity_error_mps": 7e-11, "max_base_attitude_deviation_rad": 3e-15,
        "moving_joints": [1, 2, 4], "sample_dt_s": 1.0, "min_clearance_m": 0.0512,
        "min_clearance_pair": ["link4", "base"], "min_clearance_t_s": 81.0,
        "max_abs_arm_rate_radps": 0.021, "max_abs_wheel_rate_radps": 3.1,
    }  # fmt: skip
    result = {"metrics": metrics, "scenario": PAPER_SCENARIO.with_(case="C3").to_dict(),
              "pivots": [0, 1, 3]}  # fmt: skip
    md = results_markdown(result, None)
    assert "| C3 | value |" in md and "0.6753 m" in md and "1, 2, 4 (QR pivots)" in md
    assert "of 0.2 N m" in md and "Last good plan" not in md
    assert "0.051 m (link4 / base at 81.0 s; kept: 0.05 m)" in md
    assert results_markdown(result, "target out of reach").startswith("**⚠ Last good plan**")
    rows = {c: {"metrics": metrics, "report": {"solve_s": 0.1}} for c in ("C1", "C2", "C3")}
    table = compare_markdown(rows)
    assert table.count("| 19.20 |") == 3 and "C1 blue" in table
    rows["C3"] = {"infeasible": "link4 and base ...", "constraint": "collision"}
    assert "| C3 | no feasible plan (collision) |" in compare_markdown(rows)


def test_dashboard_refuses_a_taken_port():
    import socket
    import subprocess
    import sys

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = subprocess.run(
            [sys.executable, "-m", "app.main", "--port", str(port)],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    assert r.returncode == 2
    assert f"port {port} on 127.0.0.1 is already in use" in r.stderr


@pytest.mark.parametrize("fps", ("0", "61", "nan"))
def test_dashboard_refuses_a_playback_rate_outside_its_range(fps, capsys):
    """``--fps`` names itself and its range, before any port is taken or solve started."""
    from app.main import main

    assert main(["--fps", fps, "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert f"--fps: {float(fps)} is outside 1..60 frames per second" in err


def test_ctrl_c_stops_the_dashboard_and_its_solvers_without_a_traceback():
    """Ctrl-C in a terminal reaches the whole process group, the solver processes too: they
    leave it to the dashboard, which stops them and exits 0."""
    import os
    import signal
    import subprocess
    import sys

    p = subprocess.Popen(
        [sys.executable, "-m", "app.main", "--port", "0", "--workers", "1"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    try:
        assert p.stdout is not None
        seen = []  # viser's banner, then the dashboard's line once the paper's plan is ready
        while not (seen and seen[-1].startswith("dmc dashboard: http://")):
            line = p.stdout.readline()
            assert line, f"the dashboard exited before serving: {seen}"
            seen.append(line)
        os.killpg(p.pid, signal.SIGINT)
        err = p.communicate(timeout=60)[1]
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 0
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err


def test_dashboard_listens_on_loopback_by_default():
    import inspect

    from app.main import Dashboard

    assert inspect.signature(Dashboard).parameters["host"].default == "127.0.0.1"


def test_the_sessions_own_writes_are_quiet_only_in_the_thread_that_makes_them():
    """The playback loop writes the time slider inside ``QuietWrites``; a user's scrub that
    viser delivers on another thread meanwhile must still be handled (it was dropped, and the
    scene stayed at the loop's frame)."""
    import threading

    from app.session import QuietWrites

    quiet = QuietWrites()
    assert not quiet
    inside, seen_elsewhere, release = threading.Event(), [], threading.Event()

    def loop():
        with quiet():
            with quiet():  # nested writes
                assert quiet
            assert quiet
            inside.set()
            release.wait(5)
        assert not quiet

    t = threading.Thread(target=loop)
    t.start()
    assert inside.wait(5)
    seen_elsewhere.append(bool(quiet))  # the scrub's thread, while the loop writes
    release.set()
    t.join(5)
    assert seen_elsewhere == [False] and not quiet


def test_start_angles_text_reads_back_and_refuses_by_name():
    """The start angles input: the scenario's angles as text in degrees, read back to within
    the text's 6 digits; commas or spaces separate them; anything but 7 finite numbers is
    refused naming the input."""
    import math

    from app.panels import start_angles_from_text, start_angles_text

    from dmc import InputError

    s = PAPER_SCENARIO.with_(q0_arm=(0.1, -0.2, 0.3, -1.0, 2.5, 0.0, 1e-3))
    text = start_angles_text(s)
    back = start_angles_from_text(text)
    for a, b in zip(back, s.q0_arm, strict=True):  # 6 significant digits of the degrees
        assert abs(a - b) <= 5e-6 * abs(b) + 1e-15
    assert start_angles_from_text("1 2 3 4 5 6 7") == tuple(math.radians(v) for v in range(1, 8))
    for bad in ("1, 2, 3", "1, 2, 3, 4, 5, 6, x", "1 2 3 4 5 6 nan", ""):
        with pytest.raises(InputError, match="start angles"):
            start_angles_from_text(bad)


def test_a_chaser_with_no_plan_for_the_paper_scenario_starts_at_once(tmp_path):
    """dmc-dashboard --urdf with a chaser that does not reach the paper's grasp point: the
    start-up solve's refusal ends the wait for a default plan (tabs were blank for 20 s,
    waiting for a plan that could not come) and says why."""
    from app.main import Dashboard

    from dmc.chaser_variants import VARIANTS, write_variants

    paths = dict(zip((v.name for v in VARIANTS), write_variants(tmp_path), strict=True))
    d = Dashboard(port=0, workers=1, urdf=str(paths["short_arm_tilted"]))
    try:
        assert d.default_plan(timeout=READY_S) is None
        assert d.default_refusal is not None and "out of reach" in d.default_refusal
    finally:
        d.stop()
