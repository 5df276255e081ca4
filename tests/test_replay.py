"""`dmc replay`: one self-contained HTML file that plays a plan offline.

The poses the file draws are checked against Pinocchio's placement of the URDF's visual meshes,
driven by the CSV's columns only; the page is opened from file:// in headless Chromium with
the network cut off, and must draw and move."""

from __future__ import annotations

import base64
import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest

from dmc.cli import main
from dmc.export import save_plan
from dmc.model import DEFAULT_URDF

pin = pytest.importorskip("pinocchio")

DATA = re.compile(r'<script type="application/json" id="dmc-replay-data">(.*?)</script>', re.S)


@pytest.fixture(scope="module")
def replay(paper_plans, tmp_path_factory):
    d = tmp_path_factory.mktemp("replay")
    csv_path = save_plan(d / "plan.csv", paper_plans["C1"])
    out = d / "replay.html"
    assert main(["replay", str(csv_path), "--out", str(out)]) == 0
    return csv_path, out


def _data(page_html: str) -> dict:
    m = DATA.search(page_html)
    assert m, "no data block in the page"
    return json.loads(m.group(1).replace("<\\/", "</"))


def _values(v) -> np.ndarray:
    """A plotly JSON array: a list, or plotly's typed-array form {"dtype", "bdata"}."""
    if isinstance(v, dict):
        return np.frombuffer(base64.b64decode(v["bdata"]), dtype=np.dtype(v["dtype"]))
    return np.asarray(v, dtype=float)


def _rows(path: Path) -> list[dict[str, float]]:
    with open(path) as fh:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def _configuration(pm, r: dict[str, float]) -> np.ndarray:
    """Pinocchio's configuration (free-flyer base, continuous wheels) of one CSV row."""
    x = np.zeros(pm.nq)
    x[:3] = [r["base_x"], r["base_y"], r["base_z"]]
    x[3:7] = [r["base_qx"], r["base_qy"], r["base_qz"], r["base_qw"]]
    for j in range(1, 8):
        x[pm.joints[pm.getJointId(f"arm_joint{j}")].idx_q] = r[f"arm_q{j}"]
    for j in range(1, 4):
        i = pm.joints[pm.getJointId(f"rw_joint{j}")].idx_q
        x[i : i + 2] = [np.cos(r[f"rw_q{j}"]), np.sin(r[f"rw_q{j}"])]
    return x


def test_file_is_self_contained_and_small(replay):
    _, out = replay
    text = out.read_text()
    assert out.stat().st_size < 10e6
    assert not re.search(r"<script[^>]*\bsrc=", text), "a script is loaded from elsewhere"
    assert not re.search(r"<link[^>]*\bhref=", text), "a stylesheet is loaded from elsewhere"
    assert "Plotly" in text  # plotly.js itself is inside


def test_drawn_poses_equal_the_csv(replay):
    """Every body's mesh pose in the file, at every 10th sample, equals where Pinocchio puts
    the URDF's visual mesh for the CSV's base pose and joint angles (5-digit rounding)."""
    csv_path, out = replay
    data = _data(out.read_text())
    rows = _rows(csv_path)
    pm = pin.buildModelFromUrdf(str(DEFAULT_URDF), pin.JointModelFreeFlyer())
    pd = pm.createData()
    geom = pin.GeometryModel()
    pin.buildGeomFromUrdf(
        pm, str(DEFAULT_URDF), pin.GeometryType.VISUAL, geom, [str(DEFAULT_URDF.parent)]
    )
    placed = {pm.frames[o.parentFrame].name: o for o in geom.geometryObjects}
    bodies = {b["name"]: b for b in data["bodies"]}
    assert set(placed) <= set(bodies)
    assert len(data["t"]) == len(rows)
    for k in range(0, len(rows), 10):
        r = rows[k]
        pin.forwardKinematics(pm, pd, _configuration(pm, r))
        for name, o in placed.items():
            M = pd.oMi[o.parentJoint] * o.placement
            np.testing.assert_allclose(bodies[name]["p"][k], M.translation, atol=2e-5)
            np.testing.assert_allclose(
                np.reshape(bodies[name]["R"][k], (3, 3)), M.rotation, atol=2e-5
            )
        np.testing.assert_allclose(data["ee_path"][k], [r["ee_x"], r["ee_y"], r["ee_z"]], atol=2e-5)
        np.testing.assert_allclose(
            data["target"]["p"][k], [r["target_x"], r["target_y"], r["target_z"]], atol=2e-5
        )
    # the charts plot the CSV's torques and joint rates
    tq = data["charts"]["torque"]["figure"]["data"]
    assert [d["name"] for d in tq[:3]] == ["wheel x", "wheel y", "wheel z"]
    np.testing.assert_allclose(_values(tq[1]["y"]), [r["rw_tau2"] for r in rows], atol=1e-12)
    jr = data["charts"]["joint_rates"]["figure"]["data"]
    assert jr[3]["name"] == "φ̇4"
    np.testing.assert_allclose(
        _values(jr[3]["y"]), [np.degrees(r["arm_dq4"]) for r in rows], atol=1e-9
    )


def _run(args: list[str], capsys) -> tuple[int, str]:
    code = main(args)
    return code, capsys.readouterr().err


def test_bad_files_are_refused_with_the_reason(replay, tmp_path, capsys):
    csv_path, _ = replay
    out = str(tmp_path / "r.html")
    code, err = _run(["replay", str(tmp_path / "nope.csv"), "--out", out], capsys)
    assert code == 2 and "cannot read" in err
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x\n0,1\n")
    code, err = _run(["replay", str(bad), "--out", out], capsys)
    assert code == 2 and "header does not match" in err
    lonely = tmp_path / "lonely.csv"
    lonely.write_text(Path(csv_path).read_text())
    code, err = _run(["replay", str(lonely), "--out", out], capsys)
    assert code == 2 and "missing sidecar" in err
    lonely.with_suffix(".json").write_text("{not json")
    code, err = _run(["replay", str(lonely), "--out", out], capsys)
    assert code == 2 and "malformed JSON" in err
    side = json.loads(Path(csv_path).with_suffix(".json").read_text())
    side["scenario"]["tau_max"] = -1.0
    lonely.with_suffix(".json").write_text(json.dumps(side))
    code, err = _run(["replay", str(lonely), "--out", out], capsys)
    assert code == 2 and "tau_max" in err
    code, err = _run(["replay", str(csv_path), "--out", str(tmp_path / "r.png")], capsys)
    assert code == 2 and "--out" in err
    assert not (tmp_path / "r.html").exists()


def test_a_plan_is_replayed_only_on_the_robot_it_is_for(
    robot_plans, variant_models, tmp_path, capsys
):
    """A plan for another chaser is refused on the package's: its end effector is not where
    the package's kinematics put it for the CSV's angles (the message names the description
    the sidecar names, and --urdf); with --urdf it plays, its end effector drawn where
    Pinocchio puts that description's. A sidecar without the robot's name (older files) is
    refused the same way. A truncated CSV and a sidecar without a scenario are refused."""
    model = variant_models["corner_mount"]
    csv_path = save_plan(tmp_path / "corner.csv", robot_plans["corner_mount"]["C1"], model)
    out = tmp_path / "r.html"
    code, err = _run(["replay", str(csv_path), "--out", str(out)], capsys)
    assert code == 2 and "m from where chaser.urdf puts it" in err
    assert "the plan is for corner_mount.urdf (SHA-256" in err and "--urdf" in err
    assert not out.exists()
    on_it = ["--urdf", model.urdf_path, "--out", str(out)]
    code, _ = _run(["replay", str(csv_path), *on_it], capsys)
    assert code == 0
    data, rows = _data(out.read_text()), _rows(csv_path)
    pm = pin.buildModelFromUrdf(model.urdf_path, pin.JointModelFreeFlyer())
    pd, ee = pm.createData(), pm.getFrameId("end_effector")
    drawn = {b["name"]: b for b in data["bodies"]}["end_effector"]
    for k in (0, 50, 100):
        r = rows[k]
        pin.framesForwardKinematics(pm, pd, _configuration(pm, r))
        p = pd.oMf[ee].translation
        np.testing.assert_allclose(p, [r["ee_x"], r["ee_y"], r["ee_z"]], atol=1e-9)
        np.testing.assert_allclose(drawn["p"][k], p, atol=2e-5)
    side_path = csv_path.with_suffix(".json")
    side = json.loads(side_path.read_text())
    del side["urdf_name"], side["urdf_sha256"]
    side_path.write_text(json.dumps(side))
    code, err = _run(["replay", str(csv_path), "--out", str(tmp_path / "l.html")], capsys)
    assert code == 2 and "m from where chaser.urdf puts it" in err
    assert "another robot description" in err
    lines = csv_path.read_text().splitlines(keepends=True)
    csv_path.write_text("".join(lines[:5]))
    code, err = _run(["replay", str(csv_path), *on_it], capsys)
    assert code == 2 and "4 samples from 0 to 3 s" in err and "101" in err
    csv_path.write_text("".join(lines))
    side_path.write_text("{}")
    code, err = _run(["replay", str(csv_path), *on_it], capsys)
    assert code == 2 and "no 'scenario'" in err


def test_plays_offline_in_chromium(replay):
    """Opened from file:// with the network cut off: the scene and both charts draw, and
    moving the slider moves the arm (two screenshots differ) and the charts' cursors."""
    playwright = pytest.importorskip("playwright.sync_api")
    from app.browser import CHROMIUM, CHROMIUM_ARGS

    if not Path(CHROMIUM).exists():
        pytest.fail("Debian's chromium is not installed (make test installs it)")
    _, out = replay
    requests: list[str] = []
    with playwright.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        ctx = b.new_context(viewport={"width": 1280, "height": 720}, offline=True)
        page = ctx.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("request", lambda r: requests.append(r.url))
        page.goto(out.as_uri())
        page.wait_for_function("document.body.dataset.ready === '1'", timeout=60_000)
        assert page.locator("#view3d canvas").count() >= 1
        for chart in ("torque", "joint_rates"):
            assert page.locator(f"#{chart} .main-svg").count() >= 1
        page.wait_for_timeout(1500)
        scene = page.locator("#view3d")
        before = scene.screenshot()
        slider = page.locator("#slider")
        slider.fill("80")
        slider.dispatch_event("input")
        page.wait_for_function("document.body.dataset.sample === '80'")
        page.wait_for_timeout(1500)
        after = scene.screenshot()
        cursor = page.evaluate(
            "(() => { const el = document.getElementById('torque');"
            " const s = el.layout.shapes; return s[s.length - 1].x0; })()"
        )
        label = page.locator("#time").inner_text()
        b.close()
    assert not errors, errors
    assert all(u.startswith(("file:", "data:", "blob:")) for u in requests), requests
    assert before != after, "the scene did not move with the slider"
    assert cursor == pytest.approx(80.0)
    assert label == "t = 80.0 s"
