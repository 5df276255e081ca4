"""`dmc sweep`: a grid of scenarios on a Dask cluster, resumable Parquet results, maps.

Results are compared row by row with the library's own `plan` run serially in this process;
killed runs and killed workers must cost only the rows in flight."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from dmc import InfeasiblePlanError, plan
from dmc.cli import main
from dmc.errors import InputError
from dmc.sweep import SweepSpec, run_sweep
from dmc.sweep.engine import make_batches

pytest.importorskip("dask.distributed")

SPEC = {
    "base": {"case": "C1"},
    "grid": {"target_x": {"start": 1.75, "stop": 1.85, "num": 2}, "target_z": [1.65, 1.75]},
}


def _table(path) -> list[dict]:
    return pq.read_table(path).to_pylist()


@pytest.mark.parametrize(
    ("spec", "field", "text"),
    [
        ({"grid": {"target_w": [1.0]}}, "grid.target_w", "not a sweepable field"),
        ({"grid": {"tau_max": []}}, "grid.tau_max", "non-empty"),
        ({"grid": {"tau_max": {"start": 0.1, "stop": 0.2}}}, "grid.tau_max", "start"),
        ({"grid": {"tau_max": [0.1, 0.1]}}, "grid.tau_max", "repeat"),
        ({"grid": {"tau_max": ["a"]}}, "grid.tau_max", "finite number"),
        ({"grid": {"case": [1]}}, "grid.case", "strings"),
        ({"grid": {}}, "grid", "at least one field"),
        ({"base": {"tau": 1}, "grid": {"case": ["C1"]}}, "scenario", "unknown keys"),
        ({"grid": {"t_f": {"start": 1, "stop": 2, "num": 0}}}, "grid.t_f", "positive integer"),
    ],
)
def test_bad_specs_name_the_field(spec, field, text):
    with pytest.raises(InputError) as e:
        SweepSpec.from_dict(spec)
    assert e.value.field == field and text in str(e.value)


def test_grid_rows_and_batches():
    spec = SweepSpec.from_dict({"grid": {"tau_max": [0.1, 0.2, 0.3], "target_z": [1.6, 1.7]}})
    assert spec.n_rows == 6 and spec.point(3) == {"tau_max": 0.2, "target_z": 1.7}
    s = spec.scenario(spec.point(3))
    assert s.tau_max == 0.2 and s.target == (1.8, -1.8, 1.7)
    assert [spec.point(r) for r in range(6)] == spec.points()
    # batches never cross a grid line (warm starts follow the grid)
    assert make_batches(spec, [0, 1, 2, 3, 5], 4) == [[0, 1], [2, 3], [5]]
    lin = SweepSpec.from_dict({"grid": {"target_x": {"start": 1.7, "stop": 1.9, "num": 3}}})
    assert lin.axes[0][1] == (1.7, 1.8, 1.9)


def test_two_worker_cluster_equals_serial_plans(model, tmp_path):
    """One row per task (no warm starts): every row equals `plan` of its scenario, solved
    here, serially; a bad value in the grid is an "error" row naming the field."""
    spec = SweepSpec.from_dict({**SPEC, "grid": {**SPEC["grid"], "tau_max": [0.2, -1.0]}})
    out = tmp_path / "r.parquet"
    summary = run_sweep(spec, out, workers=2, batch=1)
    rows = _table(out)
    assert [r["row"] for r in rows] == list(range(spec.n_rows)) and summary.ran == spec.n_rows
    for r in rows:
        s = spec.scenario(spec.point(r["row"]))
        if r["tau_max"] < 0:
            assert r["status"] == "error" and r["constraint"] == "tau_max"
            assert "outside the allowed range" in r["message"]
            continue
        try:
            ref = plan(model, s)
        except InfeasiblePlanError as exc:
            assert (r["status"], r["constraint"]) == ("infeasible", exc.constraint)
            assert r["violation"] == pytest.approx(exc.violation, rel=1e-9)
            continue
        assert r["status"] == "solved"
        for k in ("path_length_m", "Sm", "Sr", "max_abs_tau_Nm", "min_clearance_m"):
            assert r[k] == pytest.approx(getattr(ref.metrics, k), rel=1e-9, abs=1e-12), k
    assert summary.solved + summary.infeasible + summary.errors == spec.n_rows
    assert summary.errors == spec.n_rows // 2
    meta = pq.read_schema(out).metadata
    assert json.loads(meta[b"dmc_sweep_spec"]) == spec.to_dict()


def test_resume_after_a_killed_run(tmp_path):
    """SIGKILL the whole `dmc sweep` (and its cluster) after its first finished task: the next
    run keeps those rows as they were and solves only the rest."""
    spec_path = tmp_path / "spec.json"
    spec = {"base": {"case": "C1"}, "grid": {"target_z": [1.6, 1.65, 1.7, 1.75, 1.8, 1.85]}}
    spec_path.write_text(json.dumps(spec))
    out = tmp_path / "r.parquet"
    parts = tmp_path / "r.parquet.parts"
    cmd = [sys.executable, "-m", "dmc.cli", "sweep", str(spec_path), "--out", str(out)]
    proc = subprocess.Popen(
        [*cmd, "--workers", "1", "--batch", "1"],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    end = time.monotonic() + 180
    while time.monotonic() < end and not list(parts.glob("*.parquet")):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    first = {}
    for f in parts.glob("*.parquet"):
        for r in pq.read_table(f).to_pylist():
            first[r["row"]] = r
    assert 1 <= len(first) < 6, "the kill should land mid-sweep"
    r = subprocess.run([*cmd, "--workers", "2"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["rows"] == 6 and summary["ran"] == 6 - len(first)
    rows = _table(out)
    assert [x["row"] for x in rows] == list(range(6))
    for x in rows:
        if x["row"] in first:
            assert x["solve_s"] == first[x["row"]]["solve_s"]  # kept, not solved again
    assert not parts.exists()
    # a third run has nothing left to do
    again = json.loads(
        subprocess.run(cmd, capture_output=True, text=True, timeout=300).stdout.splitlines()[-1]
    )
    assert again["ran"] == 0 and again["rows"] == 6


def test_a_worker_killed_mid_sweep_costs_only_its_rows(tmp_path):
    """On an existing cluster (`--scheduler`): one of two workers is killed after the first
    finished task; the sweep still completes, every row exactly once."""
    from dask.distributed import Client, LocalCluster

    spec = SweepSpec.from_dict(
        {"base": {"case": "C1"}, "grid": {"target_z": list(np.round(np.linspace(1.6, 1.85, 8), 4))}}
    )
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            pids = list(client.run(os.getpid).values())
            killed = []

            def kill_one(records):
                if not killed:
                    os.kill(pids[0], signal.SIGKILL)
                    killed.append(pids[0])

            out = tmp_path / "r.parquet"
            summary = run_sweep(
                spec, out, scheduler=cluster.scheduler_address, batch=1, on_rows=kill_one
            )
    assert killed
    rows = _table(out)
    assert [r["row"] for r in rows] == list(range(8))
    assert summary.solved + summary.infeasible == 8 and summary.errors == 0


def test_cli_sweep_summary_maps_and_refusals(tmp_path, capsys):
    spec_path = tmp_path / "spec.json"
    spec_path.write_text(json.dumps({"base": {"case": "C1"}, "grid": {"target_z": [1.7]}}))
    out, html = tmp_path / "r.parquet", tmp_path / "map.html"
    code = main(["sweep", str(spec_path), "--out", str(out), "--workers", "1", "--html", str(html)])
    assert code == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for k in ("rows", "solved", "infeasible", "errors", "wall_s", "plans_per_s"):
        assert k in summary
    assert summary["rows"] == 1 and summary["solved"] == 1
    page = html.read_text()
    assert "plan found?" in page and "Plotly" in page and html.stat().st_size < 10e6
    # another spec on the same results file is refused; bad options exit 2
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"base": {"case": "C1"}, "grid": {"target_z": [1.6]}}))
    assert main(["sweep", str(other), "--out", str(out)]) == 2
    assert "another sweep" in capsys.readouterr().err
    assert main(["sweep", str(tmp_path / "none.json"), "--out", str(out)]) == 2
    assert "cannot read" in capsys.readouterr().err
    assert main(["sweep", str(spec_path), "--out", str(tmp_path / "r.csv")]) == 2
    assert main(["sweep", str(spec_path), "--out", str(out), "--workers", "0"]) == 2
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    assert main(["sweep", str(bad), "--out", str(out)]) == 2
    assert "malformed JSON" in capsys.readouterr().err
    assert Path(out).exists()
    # a bad spec writes nothing
    fresh = tmp_path / "fresh.parquet"
    for grid, needle in (
        ({"target_w": [1]}, "grid.target_w"),
        ({"tau_max": []}, "grid.tau_max"),
        ({"t_f": {"start": 90, "stop": 100, "num": 0}}, "positive integer"),
        ({"tau_max": ["x"]}, "finite number"),
    ):
        bad.write_text(json.dumps({"grid": grid}))
        assert main(["sweep", str(bad), "--out", str(fresh)]) == 2
        assert needle in capsys.readouterr().err
        assert not fresh.exists() and not fresh.with_name(fresh.name + ".parts").exists()


def test_sweep_on_another_chaser(model, tmp_path, capsys):
    """--urdf: the workers plan for that description (its text travels with the tasks), the
    results record its SHA-256, and the same results file is refused for another chaser."""
    import hashlib

    from dmc import PAPER_SCENARIO, ChaserModel
    from dmc.model import DEFAULT_URDF

    text = DEFAULT_URDF.read_text().replace(
        '<origin xyz="1.0 0 0" rpy="0.0 0.0 0.0"/><axis xyz="0 1 0"/>',
        '<origin xyz="0.95 0 0" rpy="0.0 0.0 0.0"/><axis xyz="0 1 0"/>',
    )
    assert text != DEFAULT_URDF.read_text()
    mine = tmp_path / "shorter_upper_arm.urdf"  # meshes are not next to it: drawn from shapes
    mine.write_text(text)
    spec_path = tmp_path / "spec.json"
    spec_path.write_text(json.dumps({"base": {"case": "C1"}, "grid": {"target_z": [1.7]}}))
    out = tmp_path / "r.parquet"
    argv = ["sweep", str(spec_path), "--out", str(out), "--workers", "1"]
    assert main([*argv, "--urdf", str(mine)]) == 0
    capsys.readouterr()
    t = pq.read_table(out)
    sha = t.schema.metadata[b"dmc_sweep_urdf_sha256"].decode()
    assert sha == hashlib.sha256(mine.read_bytes()).hexdigest()
    (row,) = t.to_pylist()
    serial = plan(
        ChaserModel.from_urdf(mine), PAPER_SCENARIO.with_(case="C1", target=(1.8, -1.8, 1.7))
    )
    assert row["path_length_m"] == pytest.approx(serial.metrics.path_length_m, rel=1e-9)
    default = plan(model, PAPER_SCENARIO.with_(case="C1"))
    assert abs(row["path_length_m"] - default.metrics.path_length_m) > 1e-4  # another robot
    assert main(argv) == 2  # the same results file, the package's chaser
    assert "another chaser" in capsys.readouterr().err
    broken = tmp_path / "broken.urdf"
    broken.write_text(text.replace('ixx="1.22"', 'ixx="-1.22"'))
    assert main([*argv[:3], str(tmp_path / "b.parquet"), "--urdf", str(broken)]) == 2
    assert "link 'link1': inertia is not positive definite" in capsys.readouterr().err
    assert not (tmp_path / "b.parquet").exists()
