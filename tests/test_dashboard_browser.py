"""The dashboard in a real browser: headless Debian Chromium driven by Playwright.

Screenshots go to ``test-artifacts/``. The server runs in this process (port 0),
so the tests can compare what the page shows with the plan the server holds.
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import numpy as np
import pytest
from app.browser import CHROMIUM as CHROMIUM_PATH
from app.browser import CHROMIUM_ARGS, set_number, set_text

from conftest import wait_until
from dmc import PAPER_SCENARIO
from dmc.trajectory import COLUMNS, parse_trajectory_csv

playwright = pytest.importorskip("playwright.sync_api")
CHROMIUM = Path(CHROMIUM_PATH)
ARTIFACTS = Path(__file__).resolve().parents[1] / "test-artifacts"
pytestmark = pytest.mark.browser
REPLAY_DATA = re.compile(
    r'<script type="application/json" id="dmc-replay-data">(.*?)</script>', re.S
)


@pytest.fixture(scope="module")
def dash():
    from app.main import Dashboard

    # playback at 5 frames per second: at the default 30, software WebGL spends most of the
    # two cores on every playing tab (1.6 cores measured), and each test waits with it
    d = Dashboard(port=0, fps=5.0)
    assert d.default_plan(timeout=90) is not None
    yield d
    d.stop()


@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM.exists():
        pytest.fail("Debian's chromium is not installed (make test installs it)")
    with playwright.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield b
        b.close()


def _open(browser, dash):
    before = set(dash.sessions)
    page = browser.new_page(viewport={"width": 1500, "height": 1000}, accept_downloads=True)
    page.goto(dash.url)
    page.get_by_text("Solved C2").first.wait_for(timeout=60_000)
    end = time.monotonic() + 10
    while not set(dash.sessions) - before and time.monotonic() < end:
        time.sleep(0.05)
    (cid,) = set(dash.sessions) - before
    return page, dash.sessions[cid]


def _shot(page, name):
    ARTIFACTS.mkdir(exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / f"{name}.png"))


_wait = wait_until


def _until_set(done, act, what: str, tries: int = 3) -> None:
    """Do ``act`` until the server sees its effect (``done()``), at most ``tries`` times."""
    for _ in range(tries):
        act()
        end = time.monotonic() + 10
        while time.monotonic() < end:
            if done():
                return
            time.sleep(0.1)
    raise AssertionError(f"the server never saw {what}")


def _torque_band(page):
    """±τ_max lines of the torque chart as the browser's plotly holds them."""
    return page.evaluate(
        """() => { const g = [...document.querySelectorAll('.js-plotly-plot')]
              .find(e => e.layout && e.layout.yaxis && /wheel x/.test(e.layout.yaxis.title.text));
            return g ? (g.layout.shapes || []).filter(s => s.name !== 'cursor')
                         .map(s => s.y0) : null; }"""
    )


def test_loads_solved_and_plays(browser, dash):
    page, session = _open(browser, dash)
    assert session.result is not None and session.result["scenario"]["case"] == "C2"
    page.locator(".js-plotly-plot .main-svg").first.wait_for(timeout=30_000)
    t0 = session.t
    time.sleep(1.5)
    assert session.t != t0  # playing
    p_ee = session.scene.body_position("end_effector")
    assert np.all(np.isfinite(p_ee))
    band = _torque_band(page)
    assert band and max(band) == pytest.approx(0.2)
    _shot(page, "01_loaded")
    page.close()


def test_change_torque_limit_and_case_through_the_gui(browser, dash):
    page, session = _open(browser, dash)
    shown = session.plans_shown
    page.get_by_role("combobox", name="Case").click()
    page.get_by_role("option", name="C1").click()
    set_number(page, "torque limit", 0.1)
    _wait(
        lambda: (
            session.plans_shown > shown
            and session.result["scenario"]["case"] == "C1"
            and session.result["scenario"]["tau_max"] == 0.1
        ),
        what="the C1 plan at 0.1 N m",
    )
    page.get_by_text("Solved C1").first.wait_for(timeout=30_000)
    page.get_by_text("of 0.1 N m").first.wait_for(timeout=10_000)
    _wait(
        lambda: (_torque_band(page) or [0]) and max(_torque_band(page)) == pytest.approx(0.1),
        timeout=20,
        what="the torque chart's new limit band",
    )
    # the server's plan is the one the inputs ask for
    s = session.result["scenario"]
    assert s["target"] == [1.8, -1.8, 1.7] and s["v_final"] == [0.0031, 0.0033, -0.0025]
    assert session.result["metrics"]["max_abs_tau_Nm"] <= 0.1 + 1e-9
    _shot(page, "02_c1_tau_0.1")
    page.close()


def test_download_csv_matches_contract(browser, dash):
    page, session = _open(browser, dash)
    page.get_by_text("Export").first.click()
    with page.expect_download(timeout=30_000) as dl:
        page.get_by_role("button", name="Download trajectory CSV").click()
    text = Path(dl.value.path()).read_text()
    assert text.splitlines()[0].split(",") == list(COLUMNS)
    tr = parse_trajectory_csv(text)
    np.testing.assert_array_equal(tr.table(), np.asarray(session.result["table"]))
    assert np.linalg.norm(tr.ee_pos[-1] - [1.8, -1.8, 1.7]) < 1e-3
    with page.expect_download(timeout=30_000) as dl:
        page.get_by_role("button", name="Download JSON sidecar").click()
    assert '"scenario"' in Path(dl.value.path()).read_text()
    with page.expect_download(timeout=60_000) as dl:
        page.get_by_role("button", name="Download replay (HTML)").click()
    page_html = Path(dl.value.path()).read_text()
    data = json.loads(REPLAY_DATA.search(page_html).group(1).replace("<\\/", "</"))
    ee = np.asarray(data["ee_path"])
    np.testing.assert_allclose(ee, tr.ee_pos, atol=2e-5)  # the plan on screen, in the file
    page.close()


def test_infeasible_target_keeps_last_good_plan(browser, dash):
    page, session = _open(browser, dash)
    good = session.result
    set_number(page, "grasp x", 4.0)
    page.get_by_text("No feasible plan").first.wait_for(timeout=60_000)
    page.get_by_text("out of reach").first.wait_for(timeout=5_000)
    page.get_by_text("Last good plan").first.wait_for(timeout=5_000)
    assert session.result is good  # the old solution stays
    assert session.traj is not None
    _shot(page, "03_infeasible")
    page.close()


def test_two_tabs_are_independent(browser, dash):
    page1, s1 = _open(browser, dash)
    page2, s2 = _open(browser, dash)
    assert s1 is not s2 and s1.worker is not s2.worker  # own lines to the shared pool
    page2.get_by_role("combobox", name="Case").click()
    page2.get_by_role("option", name="C3").click()
    _wait(lambda: s2.result["scenario"]["case"] == "C3", what="tab 2's C3 plan")
    page2.get_by_text("Solved C3").first.wait_for(timeout=30_000)
    assert s1.result["scenario"]["case"] == "C2"
    assert page1.get_by_text("Solved C2").first.is_visible()
    _shot(page2, "04_second_tab_c3")
    page1.close()
    page2.close()


def test_scenario_json_round_trip_through_upload(browser, dash, tmp_path):
    page, session = _open(browser, dash)
    page.get_by_role("combobox", name="Case").click()
    page.get_by_role("option", name="C3").click()
    set_number(page, "final time t_f", 120)
    _wait(
        lambda: (
            session.result["scenario"]["case"] == "C3" and session.result["scenario"]["t_f"] == 120
        ),
        what="the C3 plan",
    )
    page.get_by_text("Export").first.click()
    with page.expect_download(timeout=30_000) as dl:
        page.get_by_role("button", name="Download scenario JSON").click()
    saved = tmp_path / "scenario.json"
    saved.write_text(Path(dl.value.path()).read_text())
    page2, s2 = _open(browser, dash)
    assert s2.result["scenario"]["case"] == "C2"
    page2.get_by_text("Export").first.click()
    page2.locator('input[type="file"]').first.set_input_files(str(saved))
    page2.get_by_text("Scenario loaded").first.wait_for(timeout=10_000)  # shown for 8 s
    _wait(lambda: s2.result["scenario"] == session.result["scenario"], what="the uploaded plan")
    a, b = np.asarray(s2.result["table"]), np.asarray(session.result["table"])
    np.testing.assert_allclose(a, b, atol=1e-9)  # the same plan
    side = json.loads(saved.read_text())  # the same scenario, from another chaser's plan
    side.update(urdf_name="corner_mount.urdf", urdf_sha256="ab" * 32)
    theirs = tmp_path / "theirs.json"
    theirs.write_text(json.dumps(side))
    page2.locator('input[type="file"]').first.set_input_files(str(theirs))
    page2.get_by_text("Scenario loaded for another chaser").first.wait_for(timeout=10_000)
    page2.get_by_text("planned for corner_mount.urdf (SHA-256 ababababab").first.wait_for()
    bad = tmp_path / "bad.json"
    bad.write_text('{"scenario": {"tau_max": "lots"}}')
    page2.locator('input[type="file"]').first.set_input_files(str(bad))
    page2.get_by_text("Scenario not loaded").first.wait_for(timeout=10_000)
    assert s2.result["scenario"] == session.result["scenario"]
    page.close()
    page2.close()


def test_compare_three_cases(browser, dash):
    page, session = _open(browser, dash)
    page.get_by_text("Compare C1 / C2 / C3").first.click()
    page.get_by_role("button", name="Solve all three cases").click()
    # three cold solves; software WebGL in the same two cores slows them to ~30-40 s
    page.get_by_text("Paths in the scene").first.wait_for(timeout=180_000)
    assert set(session.compare_rows) == {"C1", "C2", "C3"}
    assert set(session.scene.compare_paths) == {"C1", "C2", "C3"}
    _shot(page, "05_compare")
    page.close()


def _presentation_metrics(page):
    """Measured in the browser: the large chart's width, the smallest font of the visible text
    in the presentation panel and of the chart's text, and the window width [px]."""
    return page.evaluate(
        """() => {
          const cap = document.querySelector('.dmc-caption');
          if (!cap) return null;
          let panel = cap;  // the presentation panel: the caption's ancestor holding a chart
          while (panel && !panel.querySelector('.js-plotly-plot')) panel = panel.parentElement;
          const plot = panel.querySelector('.js-plotly-plot');
          const visible = e => { const r = e.getBoundingClientRect();
                                 return r.width > 0 && r.height > 0; };
          const size = e => parseFloat(getComputedStyle(e).fontSize);
          const texts = [...panel.querySelectorAll('p, h3, b, label, button, input')]
            .filter(e => !e.closest('.js-plotly-plot') && visible(e)
                         && (e.tagName === 'INPUT' || e.textContent.trim()));
          const chart = [...plot.querySelectorAll('text')]
            .filter(e => e.textContent.trim() && visible(e));
          return {chart_width: plot.getBoundingClientRect().width,
                  window_width: window.innerWidth,
                  min_text: Math.min(...texts.map(size)), n_text: texts.length,
                  min_chart_text: Math.min(...chart.map(size)), n_chart_text: chart.length,
                  caption: cap.textContent};
        }"""
    )


def test_presentation_layout_on_a_projector_and_the_tour_keys(browser, dash):
    """At 1280 x 720: one chart over half the screen, body text >= 18 px, chart text >= 16 px,
    the controls minimized; the tour moves the chart and caption, and the arrow keys, Space
    and Escape step, pause and leave it."""
    before = set(dash.sessions)
    page = browser.new_page(viewport={"width": 1280, "height": 720})
    page.goto(dash.url)
    page.get_by_text("Solved C2").first.wait_for(timeout=60_000)
    _wait(lambda: set(dash.sessions) - before, what="the session")
    (cid,) = set(dash.sessions) - before
    session = dash.sessions[cid]
    page.get_by_text("Presentation", exact=True).first.click()
    page.get_by_role("button", name="Guided tour: C1, then C2, then C3").click()
    page.get_by_text("Step 1 of 6").first.wait_for(timeout=30_000)
    _wait(lambda: session.result["scenario"]["case"] == "C1", what="the tour's C1 plan")
    _wait(lambda: session.presentation.chart == "joint_rates", what="the tour's chart")
    # paused at once: a step lasts t_f / TOUR_SPEED + 1 = 6 s, which the layout checks below
    # can outlast on a loaded machine (the tour then moved on to step 2 by itself)
    page.keyboard.press("Space")
    _wait(lambda: session.tour.paused, what="the pause")
    assert session.tour.index == 0
    assert not session.ui.playing.value
    assert session.ui.present.value and not session.scene.gizmo.visible
    time.sleep(2)
    m = _presentation_metrics(page)
    assert m is not None, "no presentation panel"
    assert m["chart_width"] >= 0.5 * m["window_width"], m
    assert m["n_text"] >= 3 and m["min_text"] >= 18, m
    assert m["n_chart_text"] >= 10 and m["min_chart_text"] >= 16, m
    assert "Step 1 of 6" in m["caption"]
    _shot(page, "06_presentation")
    # the control panel is behind one button: its inputs are not on screen
    assert not page.get_by_text("grasp z").first.is_visible()
    assert session.tour.index == 0 and session.tour.paused  # still there
    page.keyboard.press("ArrowRight")  # next step: C2 and the torque chart
    page.get_by_text("Step 2 of 6").first.wait_for(timeout=30_000)
    _wait(lambda: session.result["scenario"]["case"] == "C2", timeout=90, what="C2 plan")
    _wait(lambda: session.presentation.chart == "torque", what="the torque chart")
    page.keyboard.press("ArrowLeft")  # back to step 1
    page.get_by_text("Step 1 of 6").first.wait_for(timeout=30_000)
    page.keyboard.press("Escape")  # leave the presentation
    _wait(lambda: session.presentation is None, what="leaving the presentation")
    _wait(lambda: not session.tour.running, what="the tour to stop")
    assert not session.ui.present.value
    page.get_by_text("grasp z").first.wait_for(state="visible", timeout=10_000)
    page.close()


def test_out_of_range_input_is_refused_with_a_message(browser, dash):
    page, session = _open(browser, dash)
    good = session.result
    set_number(page, "grasp z", 9)
    page.get_by_text("outside the allowed range [-4, 4] m").first.wait_for(timeout=10_000)
    time.sleep(0.5)
    assert session.result is good
    assert not [e for e in session.events if e[1] == "submit" and e[2]["target"][2] == 9]
    page.close()


def test_dragging_the_gizmo_replans_live(browser, dash):
    """The gizmo's drag events (as viser delivers them, 30 per second) re-plan while the hand
    moves: several warm-started plans arrive before release, each for a grasp point on the
    drag; release solves the final position (with charts) and the sliders follow."""
    from types import SimpleNamespace

    from dmc import PAPER_SCENARIO

    page, session = _open(browser, dash)
    n = session.plans_shown
    session.apply_scenario(PAPER_SCENARIO.with_(case="C1"))
    assert session.wait_for_plan(n + 1, timeout=60)
    time.sleep(2.0)
    n0, t0, k = session.plans_shown, time.perf_counter(), 0
    while time.perf_counter() - t0 < 4.0:
        x = 1.8 + 0.04 * (time.perf_counter() - t0) / 4.0
        pos = (x, -1.82, 1.71)
        session._on_gizmo(SimpleNamespace(target=SimpleNamespace(position=pos), phase="update"))
        k += 1
        time.sleep(max(0.0, t0 + k / 30.0 - time.perf_counter()))
    during = session.plans_shown - n0
    shown = session.result["scenario"]["target"]
    assert during >= 2, during  # plans arrived while dragging
    assert 1.8 < shown[0] <= x and shown[1:] == [-1.82, 1.71]
    assert float(session.ui.inputs["tx"].value) == pytest.approx(x, abs=0.01)  # follows the hand
    # while the hand moves, the preview holds still at the grasp (no animation to re-render)
    assert session.t == pytest.approx(float(session.traj.t[-1]))
    session._on_gizmo(SimpleNamespace(target=SimpleNamespace(position=pos), phase="end"))
    _wait(
        lambda: session.result["scenario"]["target"] == list(pos), timeout=60,
        what="the plan at the release point",
    )  # fmt: skip
    _wait(lambda: session._figs["torque"].fig.get("data"), what="its charts")
    _wait(lambda: 0.0 < session.t < float(session.traj.t[-1]), what="the playback resumed")
    page.close()


def test_a_drag_through_a_refused_point_stays_quiet(browser, dash):
    """Previews refused mid-drag (the hand passes inside the chaser's body) raise no alarm: the
    status says so, no "No feasible plan" notification, the last plan stays; back outside,
    the drag re-plans again and the release is solved."""
    from types import SimpleNamespace

    from dmc import PAPER_SCENARIO

    page, session = _open(browser, dash)
    n = session.plans_shown
    session.apply_scenario(PAPER_SCENARIO.with_(case="C1"))
    assert session.wait_for_plan(n + 1, timeout=60)
    time.sleep(1.0)
    kept = session.result

    def drag(pos, phase="update"):
        session._on_gizmo(SimpleNamespace(target=SimpleNamespace(position=pos), phase=phase))

    for _ in range(3):  # inside the base: refused before solving
        session._last_live = 0.0
        drag((0.3, -0.5, 0.9))
        time.sleep(0.4)
    _wait(lambda: "Live preview" in session.ui.status.content, what="the quiet status")
    assert session.result is kept
    assert page.get_by_text("No feasible plan").count() == 0
    n1 = session.plans_shown
    end = (1.81, -1.8, 1.7)
    session._last_live = 0.0
    drag(end)
    drag(end, "end")
    _wait(lambda: session.result["scenario"]["target"] == list(end), timeout=60, what="release")
    # the plan is counted once it is drawn (the result is set first): wait for that too
    _wait(lambda: session.plans_shown > n1, timeout=30, what="the release's plan drawn")
    page.close()


def test_an_answer_faster_than_its_submit_is_not_overwritten(browser, dash):
    """A grasp point refused before solving is answered within milliseconds, on the solver
    process's reader thread, while the submitting thread is still writing "Solving...": the
    answer must land after that write (CI saw the status stuck at "Solving C1..." when it
    landed before). The gap is widened on purpose: the submit's log entry takes 0.3 s."""
    import threading

    page, session = _open(browser, dash)
    real, log = session.worker, session.events
    answered = threading.Event()

    class Instant:  # answers each request at once, from its own thread, like a refusal
        def __init__(self):
            self.rid = 10_000

        def submit(self, *args, **kwargs):
            self.rid += 1
            msg = {"type": "invalid", "id": self.rid, "message": "inside the chaser's body"}
            threading.Thread(target=lambda: (session._on_worker(msg), answered.set())).start()
            return self.rid

        def __getattr__(self, name):
            return getattr(real, name)

    class SlowLog(list):
        def append(self, item):
            if item[1] == "submit":
                time.sleep(0.3)
            super().append(item)

    session.worker, session.events = Instant(), SlowLog(log)
    try:
        session._submit(session.scenario.with_(target=(0.3, -0.5, 0.9)), live=True)
        assert answered.wait(10)
        assert "Live preview" in session.ui.status.content, session.ui.status.content
    finally:
        session.worker, session.events = real, log
    page.close()


def test_clearance_chart_and_links_tinted_on_contact(browser, dash, tmp_path):
    """The opening plan keeps the clearance (no tint, clearance chart above the margin line);
    a shape-blind plan of the paper's scenario (uploaded) sinks link 4 into the base: it is
    tinted red on contact during playback and the clearance chart goes below zero."""
    import json

    from app.scene import COLORS

    from dmc import PAPER_SCENARIO

    page, session = _open(browser, dash)
    m = session.result["metrics"]
    assert m["min_clearance_m"] >= 0.05 - 5e-4
    n = session.traj.n
    assert all(session.scene.tint(b, k) == "" for b in ("link3", "link4") for k in range(n))
    page.get_by_text("Clearance", exact=True).first.click()
    page.get_by_text("arm vs. chaser body").first.wait_for(timeout=20_000)  # its legend
    blind = dict(PAPER_SCENARIO.with_(case="C1", avoid_collisions=False).to_dict())
    path = tmp_path / "blind.json"
    path.write_text(json.dumps({"scenario": blind}))
    count = session.plans_shown
    page.get_by_text("Export").first.click()
    page.locator('input[type="file"]').first.set_input_files(str(path))
    assert session.wait_for_plan(count + 1, timeout=60)
    assert session.result["metrics"]["min_clearance_m"] < 0
    last = session.traj.n - 1
    assert session.scene.tint("link4", last) == "contact"
    session.ui.playing.value = False
    session.ui.time.value = float(session.traj.t[-1])  # scrub to the end
    link4 = session.scene._nodes[session.model.body("link4")]
    _wait(lambda: tuple(link4.color) == COLORS["contact"], what="link4 tinted red")
    assert session._figs["clearance"].fig.get("data")  # the chart arrived with the plan
    _shot(page, "08_contact_tint")
    page.close()


def test_a_scrub_during_a_playback_frame_keeps_its_time(browser, dash):
    """A scrub that lands while the playback loop draws a frame (slowed here to 0.3 s, as on
    a loaded machine) waits for that frame, then shows its own time: the loop does not write
    its time over the scrub's (CI once saw the scrub to t_f end at t = 0.6 s, link 4 untinted)."""
    import threading

    page, session = _open(browser, dash)
    scene = session.scene
    real = scene.show_frame
    in_frame = threading.Event()

    def slow(t: float) -> None:  # the playback loop's frames only (the test is the main thread)
        if threading.current_thread() is not threading.main_thread():
            in_frame.set()
            time.sleep(0.3)
        real(t)

    scene.show_frame = slow  # type: ignore[method-assign]
    try:
        session.ui.loop.value = True
        session.ui.playing.value = True
        in_frame.clear()
        assert in_frame.wait(10), "no playback frame"
        session.ui.playing.value = False
        t_end = float(session.traj.t[-1])
        session.ui.time.value = t_end  # while that frame is drawn
        time.sleep(0.5)  # later frames, if any, would come now
        assert session.t == t_end and scene._t == t_end
        assert session.ui.time.value == t_end
    finally:
        scene.show_frame = real  # type: ignore[method-assign]
    page.close()


def test_sweep_panel_fills_a_map_on_the_pool_and_loads_a_cell(browser, dash):
    page, session = _open(browser, dash)
    session.apply_scenario(PAPER_SCENARIO.with_(case="C1"))
    _wait(lambda: session.result["scenario"]["case"] == "C1", what="the C1 plan")
    sw = session.sweep
    sw.inputs["x"]["num"].value = 2
    sw.inputs["y"]["num"].value = 2
    page.get_by_text("Sweep", exact=True).first.click()
    page.get_by_role("button", name="Run sweep on the solver pool").click()
    _wait(lambda: len(sw.records) == 4, timeout=120, what="the sweep's 4 cells")
    page.get_by_text("4 of 4 cells").first.wait_for(timeout=30_000)
    heat = page.evaluate(
        """() => [...document.querySelectorAll('.js-plotly-plot')]
              .filter(e => e.data && e.data.some(t => t.type === 'heatmap')).length"""
    )
    assert heat >= 1
    _shot(page, "09_sweep")
    # click the map's cell (x index 1, y index 1) with the mouse: its scenario is loaded
    rec = sw.records[3]
    assert rec["status"] in ("solved", "infeasible")
    (_, xv), (_, yv) = sw.spec.axes
    page.wait_for_timeout(1500)  # the click handler attaches within 0.5 s
    px, py = page.evaluate(
        """([x, y]) => { const el = [...document.querySelectorAll('.js-plotly-plot')]
              .find(e => e.layout && e.layout.updatemenus);
            el.scrollIntoView({block: "center"});
            const xa = el._fullLayout.xaxis, ya = el._fullLayout.yaxis;
            const r = el.getBoundingClientRect();
            return [r.left + xa._offset + xa.l2p(x), r.top + ya._offset + ya.l2p(y)]; }""",
        [xv[1], yv[1]],
    )
    n = session.plans_shown
    page.mouse.click(px, py)
    _wait(lambda: session.scenario.target[0] == xv[1] and session.scenario.target[2] == yv[1],
          what="the clicked cell's scenario")  # fmt: skip
    assert sw.cell.value.replace(" ", "") == "1,1"
    if rec["status"] == "solved":
        assert session.wait_for_plan(n + 1, timeout=60)
        assert session.result["metrics"]["path_length_m"] == pytest.approx(
            rec["path_length_m"], rel=0.05
        )
    page.close()


def test_tumbling_target_through_the_gui(browser, dash):
    """Spin inputs and the orientation toggle plan a capture of the turning handle: the
    target turns during playback, the grasp point's path is drawn, the Capture chart and
    the Results say how the gripper met the handle."""
    import math

    page, session = _open(browser, dash)
    ui = session.ui
    # each input is confirmed on the server before the next (a click that lands while the
    # panel re-lays out after a solve is done again)
    _until_set(lambda: ui.case.value == "C1", lambda: (
        page.get_by_role("combobox", name="Case").click(),
        page.get_by_role("option", name="C1").click(),
    ), "the case C1")  # fmt: skip
    _until_set(
        lambda: ui.match.value is True,
        lambda: page.get_by_text("Match orientation at capture").first.click(),
        "the orientation toggle",
    )
    _until_set(
        lambda: ui.spin_rate.value == pytest.approx(2.0),
        lambda: set_number(page, "target spin", 2),
        "the spin rate",
    )
    _wait(
        lambda: (
            session.result["scenario"]["case"] == "C1"
            and session.result["scenario"]["match_orientation"]
            and session.result["scenario"]["target_spin"][2] == pytest.approx(math.radians(2))
        ),
        timeout=120,
        what="the C1 capture of a target spinning at 2 deg/s",
    )
    m = session.result["metrics"]
    assert m["capture_axis_error_deg"] < 0.5 and m["capture_rel_angular_speed_radps"] < 1e-4
    page.get_by_text("target spinning 2 deg/s").first.wait_for(timeout=20_000)
    assert session.scene.grasp_path is not None
    session.ui.playing.value = False
    time.sleep(0.5)  # the playback thread sees it and stops moving the scene
    poses = []
    for t in (0.0, 50.0):
        session.ui.time.value = t
        _wait(lambda tt=t: abs(session.t - tt) < 1e-9, what=f"the scrub to {t} s")
        time.sleep(0.3)
        poses.append(tuple(session.scene.target.wxyz))
    angle = 2 * math.degrees(
        math.acos(min(1.0, abs(float(np.dot(np.asarray(poses[0]), np.asarray(poses[1]))))))
    )
    assert angle == pytest.approx(100.0, abs=1.5)  # 2 deg/s for 50 s
    page.get_by_text("Capture", exact=True).first.click()
    page.get_by_text("distance gripper-handle").first.wait_for(timeout=20_000)
    _shot(page, "10_tumbling_capture")
    page.close()


def test_load_another_chaser_urdf(browser, dash, tmp_path):
    """ "Load chaser URDF": a description with another upper arm (and no meshes) is drawn
    from its shapes and planned for; the plan's sidecar names it; a broken description is
    refused with the element and the reason, and the tab keeps its robot."""
    import hashlib

    from dmc.model import DEFAULT_URDF

    page, session = _open(browser, dash)
    text = DEFAULT_URDF.read_text().replace(
        '<origin xyz="1.0 0 0" rpy="0.0 0.0 0.0"/><axis xyz="0 1 0"/>',
        '<origin xyz="0.95 0 0" rpy="0.0 0.0 0.0"/><axis xyz="0 1 0"/>',
    )
    mine = tmp_path / "short_arm.urdf"
    mine.write_text(text)
    count = session.plans_shown
    page.get_by_text("Export").first.click()
    page.locator('input[type="file"]').nth(1).set_input_files(str(mine))
    assert session.wait_for_plan(count + 1, timeout=120)
    side = session.result["sidecar"]
    assert side["urdf_name"] == "short_arm.urdf"
    assert side["urdf_sha256"] == hashlib.sha256(mine.read_bytes()).hexdigest()
    assert session.model.urdf_sha256 == side["urdf_sha256"]
    assert session.scene.model is session.model
    page.get_by_text("Chaser: short_arm.urdf").first.wait_for(timeout=20_000)
    session.ui.playing.value = False
    time.sleep(0.5)  # the playback thread sees it and stops moving the scene
    session.ui.time.value = 0.0  # the scene shows the new robot's own start
    _wait(lambda: session.t == 0.0, what="the scrub to 0 s")
    time.sleep(0.5)
    np.testing.assert_allclose(
        session.scene.body_position("end_effector"), session.traj.ee_pos[0], atol=1e-6
    )
    time.sleep(2.0)  # software WebGL: let the browser draw it
    _shot(page, "11_other_chaser")
    broken = tmp_path / "broken.urdf"
    broken.write_text(text.replace('ixx="1.22"', 'ixx="-1.22"'))
    page.locator('input[type="file"]').nth(1).set_input_files(str(broken))
    page.get_by_text("inertia is not positive definite").first.wait_for(timeout=20_000)
    assert session.model.urdf_sha256 == side["urdf_sha256"]  # the robot it had
    page.close()


def test_a_chaser_that_does_not_reach_the_grasp_point_is_offered_one_it_reaches(
    browser, dash, tmp_path
):
    """short_arm_tilted (a generated description) does not reach the paper's grasp point: the
    refusal offers a button that moves the grasp point within its reach, and a plan lands
    there; the button goes once a request is made."""
    from dmc.chaser_variants import VARIANTS, write_variants
    from dmc.planner.guess import dmc_position

    paths = dict(zip((v.name for v in VARIANTS), write_variants(tmp_path), strict=True))
    page, session = _open(browser, dash)
    page.get_by_text("Export").first.click()
    page.locator('input[type="file"]').nth(1).set_input_files(str(paths["short_arm_tilted"]))
    page.get_by_text("is out of reach").first.wait_for(timeout=60_000)
    _wait(lambda: session.suggested_target is not None, what="the suggested grasp point")
    target = session.suggested_target
    # with no plan yet the scene shows the new chaser at rest in its start configuration
    q0 = np.asarray(session.scenario.q0_arm)
    np.testing.assert_allclose(
        session.scene.body_position("end_effector"),
        dmc_position(session.model, q0, q0),
        atol=1e-9,
    )
    assert session.ui.reach_btn.visible
    count = session.plans_shown
    page.get_by_role("button", name="Move the grasp point within reach").click()
    assert session.wait_for_plan(count + 1, timeout=120)
    assert session.result["scenario"]["target"] == list(target)
    assert session.result["sidecar"]["urdf_name"] == "short_arm_tilted.urdf"
    assert np.linalg.norm(session.traj.ee_pos[-1] - np.array(target)) < 1e-3
    assert not session.ui.reach_btn.visible
    time.sleep(2.0)  # software WebGL: let the browser draw it
    _shot(page, "12_within_reach")
    page.close()


def test_the_start_angles_are_an_input(browser, dash):
    """The arm's angles at t_0 (any chaser's start) are typed in degrees: the plan starts
    there; angles outside a joint's limits, or not 7 numbers, are refused by name."""
    page, session = _open(browser, dash)
    q0 = [-10, 20, 25, -35, -160, 30, 40]  # the paper's, arm_joint7 turned by 20 deg
    count = session.plans_shown
    set_text(page, "start angles", ", ".join(map(str, q0)))
    assert session.wait_for_plan(count + 1, timeout=120)
    assert session.result["scenario"]["q0_arm"] == pytest.approx(np.radians(q0), abs=1e-12)
    np.testing.assert_allclose(session.traj.q_arm[0], np.radians(q0), atol=1e-9)
    _shot(page, "13_start_angles")
    set_text(page, "start angles", "-10, 20, 25, -35, -190, 30, 40")
    page.get_by_text("arm_joint5 = -190.00 deg is outside its limits").first.wait_for(
        timeout=60_000
    )
    set_text(page, "start angles", "-10, 20, twenty-five")
    page.get_by_text("is not 7 numbers [deg]").first.wait_for(timeout=20_000)
    assert session.result["scenario"]["q0_arm"] == pytest.approx(np.radians(q0), abs=1e-12)
    page.close()
