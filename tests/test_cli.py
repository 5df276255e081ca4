"""``dmc plan`` and ``dmc reproduce`` as a user runs them (subprocesses)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from dmc.trajectory import COLUMNS

KEYS = (
    "case status solve_s iterations Sm Sr path_length_m final_position_error_m "
    "final_velocity_error_mps max_abs_tau_Nm max_base_attitude_deviation_rad csv "
    "min_clearance_m min_clearance_pair min_clearance_t_s"
).split()


def run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "dmc.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


def test_plan_defaults_to_paper_scenario(tmp_path):
    r = run("plan", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    for k in KEYS:
        assert k in out
    assert out["case"] == "C2" and out["status"] == "solved"
    assert out["final_position_error_m"] < 1e-3
    csv = (tmp_path / out["csv"]).read_text().splitlines()
    assert csv[0].split(",") == list(COLUMNS)
    assert len(csv) == 102
    side = json.loads((tmp_path / "plan.json").read_text())
    assert side["scenario"]["target"] == [1.8, -1.8, 1.7]
    assert side["scenario"]["v_final"] == [0.0031, 0.0033, -0.0025]


def test_plan_options(tmp_path):
    r = run(
        "plan", "--case", "C3", "--tau-max", "0.1", "--tf", "120", "--out", str(tmp_path / "c3.csv")
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["case"] == "C3" and out["max_abs_tau_Nm"] <= 0.1 * (1 + 1e-6)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("--tau-max", "-1"), "--tau-max"),
        (("--case", "C9"), "--case"),
        (("--target", "nan", "0", "1"), "--target"),
        (("--tf", "1"), "--tf"),
        (("--target", "1", "2"), "--target"),
        (("--samples", "50.5"), "--samples"),
    ],
)
def test_bad_input_exits_2(tmp_path, args, needle):
    r = run("plan", *args, "--out", str(tmp_path / "x.csv"))
    assert r.returncode == 2
    assert needle in r.stderr
    assert not (tmp_path / "x.csv").exists()


def test_an_output_that_cannot_be_written_exits_2_before_any_work(tmp_path, monkeypatch, capsys):
    """Every command's --out under a regular file (so not a folder) is refused, naming the
    option and the file, before solving, reading or starting a cluster; an output that fails
    while it is written (a full disk) exits 2 with the file and the reason, no traceback."""
    from dmc import cli

    (tmp_path / "afile").write_text("")
    spec = tmp_path / "spec.json"
    spec.write_text('{"base": {}, "grid": {"tau_max": [0.1]}}')
    for args in (
        ("plan", "--case", "C1", "--out", "afile/p.csv"),
        ("reproduce", "--out", "afile/rep"),
        ("sweep", str(spec), "--out", "afile/s.parquet"),
        ("replay", "nope.csv", "--out", "afile/r.html"),
    ):
        r = run(*args, cwd=tmp_path)
        assert r.returncode == 2, (args, r.stderr)
        assert "--out: cannot write in 'afile" in r.stderr and "'afile' is a file" in r.stderr
        assert "Traceback" not in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "spec.json"]

    def full_disk(path, *_):
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(cli, "save_plan", full_disk)
    out = tmp_path / "p.csv"
    assert cli.main(["plan", "--case", "C1", "--out", str(out)]) == 2
    assert f"dmc: error: {out}: No space left on device" in capsys.readouterr().err


def test_sweep_names_a_scheduler_it_cannot_reach(tmp_path):
    """--scheduler with no port, or with no scheduler there (Dask's connect timeout set to
    1 s the way a user sets it, in the environment), exits 2 naming the option and the
    address (no traceback), and writes nothing."""
    spec = tmp_path / "spec.json"
    spec.write_text('{"base": {"case": "C1"}, "grid": {"tau_max": [0.1]}}')
    env = {**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "1s"}
    for address, why in (("nowhere", "missing port number"), ("tcp://127.0.0.1:1", "after 1 s")):
        r = subprocess.run(
            [sys.executable, "-m", "dmc.cli", "sweep", "spec.json", "--scheduler", address],
            capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120,
        )  # fmt: skip
        assert r.returncode == 2, r.stderr
        assert f"--scheduler: cannot connect to the Dask scheduler {address!r}" in r.stderr
        assert why in r.stderr and "Traceback" not in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spec.json"]


def test_infeasible_exits_3_without_writing(tmp_path):
    """... not even the folder --out names."""
    r = run("plan", "--target", "4", "-4", "4", "--out", str(tmp_path / "new" / "x.csv"))
    assert r.returncode == 3
    assert "out of reach" in r.stderr and "m away" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_reproduce_writes_report(tmp_path):
    r = run("reproduce", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    html = (tmp_path / "report.html").read_text()
    assert "Table 2" in html and "14.85" in html and "84.1925" in html
    assert html.count("plotly-graph-div") >= 6
    for c in ("C1", "C2", "C3"):
        assert (tmp_path / f"paper_{c}.csv").exists()
    assert "above the chaser's top face" in html  # the package's own reasons


def test_reproduce_for_another_chaser_says_why_a_case_has_no_plan(tmp_path):
    """`dmc reproduce --urdf` on corner_mount at its own grasp point: C3's three joints do not
    reach it, so the report is written with the other five plans and C3's rows say why; its
    numbers are those of the CSVs it writes (the path length summed from the CSV's end-effector
    samples), and the package's chaser-specific explanation is left out."""
    from dmc.chaser_variants import write_variants

    urdf = write_variants(tmp_path / "urdf")[0]
    assert urdf.name == "corner_mount.urdf"
    out = tmp_path / "rep"
    target = ("3.2128", "-0.9290", "2.2680")
    r = run("reproduce", "--urdf", str(urdf), "--target", *target, "--out", str(out))
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["plans"] == 5 and sorted(summary["no_plan"]) == ["C3 blind", "C3 flyable"]
    assert "out of reach with only joints [1, 2, 3]" in summary["no_plan"]["C3 flyable"]
    assert (
        "dmc: no plan for C3 flyable: target [3.2128, -0.929, 2.268] m is out of reach" in r.stderr
    )
    html = (out / "report.html").read_text()
    assert "with corner_mount.urdf" in html and "the paper's, with another grasp point" in html
    assert html.count("<b>no plan</b>: target [3.2128, -0.929, 2.268] m is out of reach") == 2
    assert "above the chaser's top face" not in html
    assert html.count("not tested: C3 has no plan") == 4
    assert not (out / "paper_C3.csv").exists() and not (out / "blind_C3.csv").exists()
    for name in ("paper_C1", "paper_C2", "paper_C4", "blind_C1", "blind_C2"):
        rows = np.genfromtxt(out / f"{name}.csv", delimiter=",", names=True)
        ee = np.column_stack([rows["ee_x"], rows["ee_y"], rows["ee_z"]])
        assert np.linalg.norm(ee[-1] - np.array(target, float)) < 1e-3
        polyline = float(np.linalg.norm(np.diff(ee, axis=0), axis=1).sum())
        side = json.loads((out / f"{name}.json").read_text())
        length = side["metrics"]["path_length_m"]
        assert abs(polyline - length) < 2e-3 * length, name
        assert f"{length:.4f}" in html


def test_clearance_option_and_collision_refusals(tmp_path):
    r = run("plan", "--case", "C1", "--clearance", "0.03", "--out", str(tmp_path / "c.csv"))
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["min_clearance_m"] >= 0.03 - 5e-4 and len(out["min_clearance_pair"]) == 2
    side = json.loads((tmp_path / "c.json").read_text())
    assert side["scenario"]["clearance"] == 0.03
    assert side["metrics"]["min_clearance_m"] == out["min_clearance_m"]
    assert {p["type"] for p in side["target_body"]} == {"box", "cylinder"}
    r = run("plan", "--target", "0.3", "-0.5", "0.9", "--out", str(tmp_path / "x.csv"))
    assert r.returncode == 3
    assert "collision" in r.stderr and "inside the chaser's body by 0.442 m" in r.stderr
    assert not (tmp_path / "x.csv").exists()
    r = run("plan", "--clearance", "0.7", "--out", str(tmp_path / "y.csv"))
    assert r.returncode == 2 and "--clearance" in r.stderr and "[0.0, 0.5]" in r.stderr


def test_every_number_python_writes_is_read_as_a_number():
    """Scripts write numbers with ``repr``: negative exponent notation must not be taken for an
    option (argparse's own rule misses "-1e-4"). Random values over 30 decades, all options."""
    from dmc.cli import _parser

    rng = np.random.default_rng(7)
    values = [-1e-4, -2.5e-07, -1.5e20, -0.0, 3e-9, -5.0, float("-inf")]
    values += [float(x) for x in -(10.0 ** rng.uniform(-15, 15, 40))]
    p = _parser()
    for i in range(0, len(values) - 2, 3):
        v = values[i : i + 3]
        a = p.parse_args(["plan", "--vfinal", *map(repr, v), "--target", *map(repr, v)])
        assert list(a.vfinal) == v and list(a.target) == v
    a = p.parse_args(["plan", "--tau-max", repr(-1e-4), "--tf", "-1E+2", "--clearance", "-.5e-3"])
    assert (a.tau_max, a.tf, a.clearance) == (-1e-4, -100.0, -5e-4)
    q = [repr(float(x)) for x in -(10.0 ** rng.uniform(-6, 1, 7))]
    assert p.parse_args(["plan", "--q0-deg", *q]).q0_deg == [float(x) for x in q]
    with pytest.raises(SystemExit):  # an unknown option is still an error
        p.parse_args(["plan", "-x"])
    # counts as a script writes them: an int, a whole float's repr, exponent notation
    for text, n in (("101", 101), (repr(101.0), 101), ("1e2", 100), ("2.01E+2", 201)):
        assert p.parse_args(["plan", "--samples", text, "--knots", text]).samples == n
    for bad in ("50.5", "1e-1", "nan", "ten"):
        with pytest.raises(SystemExit):
            p.parse_args(["plan", "--samples", bad])


def test_negative_exponent_on_the_command_line(tmp_path):
    r = run(
        "plan",
        "--case",
        "C1",
        "--vfinal",
        "0.001",
        "0.002",
        "-1e-4",
        "--out",
        str(tmp_path / "n.csv"),
    )
    assert r.returncode == 0, r.stderr
    side = json.loads((tmp_path / "n.json").read_text())
    assert side["scenario"]["v_final"] == [0.001, 0.002, -1e-4]


def test_urdf_option_records_the_robot_and_refuses_a_broken_one(tmp_path):
    import hashlib
    import shutil

    from dmc.model import DEFAULT_URDF

    mine = tmp_path / "my_chaser.urdf"
    shutil.copy(DEFAULT_URDF, mine)
    out = tmp_path / "p.csv"
    r = run("plan", "--case", "C1", "--urdf", str(mine), "--out", str(out))
    assert r.returncode == 0, r.stderr
    side = json.loads(out.with_suffix(".json").read_text())
    assert side["urdf_name"] == "my_chaser.urdf"
    assert side["urdf_sha256"] == hashlib.sha256(mine.read_bytes()).hexdigest()
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='base'>")
    r = run("plan", "--urdf", str(broken), "--out", str(tmp_path / "b.csv"))
    assert r.returncode == 2 and "not well-formed XML" in r.stderr
    assert not (tmp_path / "b.csv").exists()


def test_reproduce_for_another_description_without_meshes(tmp_path):
    """dmc reproduce --urdf: the report says which chaser it is for; a description with no
    meshes at all plans the same (its bodies are drawn from their shapes)."""
    import hashlib
    import re

    from dmc.model import DEFAULT_URDF

    bare = tmp_path / "bare.urdf"
    bare.write_text(re.sub(r"<visual>.*?</visual>", "", DEFAULT_URDF.read_text(), flags=re.S))
    r = run("reproduce", "--urdf", str(bare), "--out", str(tmp_path / "rep"))
    assert r.returncode == 0, r.stderr
    page = (tmp_path / "rep" / "report.html").read_text()
    assert "bare.urdf" in page and hashlib.sha256(bare.read_bytes()).hexdigest()[:16] in page
    side = json.loads((tmp_path / "rep" / "paper_C2.json").read_text())
    assert side["urdf_name"] == "bare.urdf"
    r = run("replay", str(tmp_path / "rep" / "paper_C1.csv"), "--out", str(tmp_path / "r.html"))
    assert r.returncode == 0, r.stderr  # the same kinematics: drawn on the package's chaser
    assert "the plan is for bare.urdf" in r.stderr and "kinematics agree" in r.stderr
    r = run("reproduce", "--urdf", str(tmp_path / "nope.urdf"), "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "not found" in r.stderr
