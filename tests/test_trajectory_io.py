"""The contract's CSV: exact header, full-precision round trip, clear errors on bad files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dmc import InputError, TrajectoryFileError, read_trajectory
from dmc.export import save_plan, scenario_from_sidecar
from dmc.rotations import matrix_from_wxyz, wxyz_from_matrix
from dmc.trajectory import COLUMNS, Trajectory, parse_trajectory_csv

CONTRACT_HEADER = (
    "t,base_x,base_y,base_z,base_qw,base_qx,base_qy,base_qz,"
    + ",".join(f"arm_q{k}" for k in range(1, 8))
    + ","
    + ",".join(f"arm_dq{k}" for k in range(1, 8))
    + ","
    + "rw_q1,rw_q2,rw_q3,rw_dq1,rw_dq2,rw_dq3,rw_tau1,rw_tau2,rw_tau3,"
    + "ee_x,ee_y,ee_z,ee_vx,ee_vy,ee_vz,"
    + "target_x,target_y,target_z,target_qw,target_qx,target_qy,target_qz,"
    + "grasp_x,grasp_y,grasp_z,grasp_vx,grasp_vy,grasp_vz,"
    + "ee_qw,ee_qx,ee_qy,ee_qz,min_clearance_m"
)

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False, width=64)


def _traj(n: int, body: np.ndarray, quats: np.ndarray) -> Trajectory:
    t = np.linspace(0.0, 10.0, n)
    table = np.column_stack([t, body[:, :3], quats, body[:, 3:]])
    return Trajectory.from_table(table)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    st.integers(2, 12).flatmap(
        lambda n: st.tuples(
            st.just(n),
            arrays(np.float64, (n, len(COLUMNS) - 5), elements=finite),
            arrays(np.float64, (n, 4), elements=st.floats(-1, 1, allow_nan=False)),
        )
    )
)
def test_csv_round_trip_is_exact(args):
    n, body, q = args
    q = q + np.array([2.0, 0, 0, 0])  # keep away from zero norm
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    tr = _traj(n, body, q)
    text = tr.to_csv_text()
    assert text.splitlines()[0] == CONTRACT_HEADER
    back = parse_trajectory_csv(text)
    np.testing.assert_array_equal(back.table(), tr.table())


@settings(max_examples=40, deadline=None, derandomize=True)
@given(arrays(np.float64, (3,), elements=st.floats(-3, 3, allow_nan=False)))
def test_quaternions_unit_and_round_trip(rv):
    from dmc.rotations import exp_so3

    R = exp_so3(rv)
    q = wxyz_from_matrix(R)
    assert abs(np.linalg.norm(q) - 1) < 1e-12 and q[0] >= 0
    np.testing.assert_allclose(matrix_from_wxyz(q), R, atol=1e-12)


def test_saved_plan_round_trips_with_sidecar(tmp_path, paper_plans):
    res = paper_plans["C2"]
    path = save_plan(tmp_path / "run.csv", res)
    tr, side = read_trajectory(path)
    np.testing.assert_array_equal(tr.table(), res.trajectory.table())
    assert side["scenario"] == res.scenario.to_dict()
    assert scenario_from_sidecar(side) == res.scenario
    assert side["metrics"]["Sm"] == res.metrics.Sm
    assert side["solver"]["iterations"] == res.report.iterations
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda L: [L[0].replace("arm_q1", "q1"), *L[1:]], "header does not match"),
        (lambda L: L[:1], "at least 2 samples"),
        (lambda L: [L[0], L[1].replace("0.0", "abc", 1), *L[2:]], "is not a number"),
        (lambda L: [L[0], L[1].rsplit(",", 1)[0], *L[2:]], "fields, expected"),
        (lambda L: [L[0], L[1].replace("0.0", "nan", 1), *L[2:]], "not finite"),
        (lambda L: [L[0], L[2], L[1], *L[3:]], "uniformly spaced"),
    ],
)
def test_malformed_csv(paper_plans, mutate, message):
    lines = paper_plans["C2"].trajectory.to_csv_text().splitlines()
    with pytest.raises(TrajectoryFileError, match=message):
        parse_trajectory_csv("\n".join(mutate(lines)) + "\n")


def test_malformed_sidecar(tmp_path, paper_plans):
    path = save_plan(tmp_path / "a.csv", paper_plans["C1"])
    path.with_suffix(".json").write_text("{not json")
    with pytest.raises(TrajectoryFileError, match="malformed JSON"):
        read_trajectory(path)


def test_scenario_json_errors():
    from dmc import InputError

    with pytest.raises(InputError, match="unknown keys"):
        scenario_from_sidecar(json.dumps({"scenario": {"tarrget": [1, 2, 3]}}))
    with pytest.raises(InputError, match="malformed JSON"):
        scenario_from_sidecar("{")
    with pytest.raises(InputError, match="expected a number"):
        scenario_from_sidecar({"tau_max": "high"})


@pytest.mark.parametrize("case", ["C1", "C2"])
def test_sidecar_repeats_a_warm_started_plan_exactly(model, paper_plans, case):
    """A run can be repeated from its sidecar, warm-started ones (from x and SLSQP's Hessian
    factor) included."""
    from dmc import plan
    from dmc.export import sidecar, warm_start_from_sidecar

    base = paper_plans[case]
    moved = base.scenario.with_(target=tuple(np.add(base.scenario.target, [0.01, 0.0, 0.01])))
    first = plan(model, moved, warm_start=base.warm_start)
    side = json.loads(json.dumps(sidecar(first)))
    assert side["initial_guess"] is not None
    if base.hessian is not None:
        np.testing.assert_array_equal(side["initial_hessian"], base.hessian)
    again = plan(model, scenario_from_sidecar(side), warm_start=warm_start_from_sidecar(side))
    np.testing.assert_array_equal(again.trajectory.table(), first.trajectory.table())
    cold = sidecar(base)
    assert cold["initial_guess"] is None and cold["initial_hessian"] is None
    again = plan(model, scenario_from_sidecar(cold), warm_start=warm_start_from_sidecar(cold))
    np.testing.assert_array_equal(again.trajectory.table(), base.trajectory.table())


def test_a_malformed_recorded_hessian_is_refused_by_name():
    from dmc.export import warm_start_from_sidecar

    x0 = [0.1, 0.2, 0.3]
    ok = warm_start_from_sidecar({"initial_guess": x0, "initial_hessian": [1, 0, 0, 1, 0, 1]})
    assert ok is not None and ok.hessian is not None
    assert warm_start_from_sidecar({"initial_guess": x0}).hessian is None
    for bad, why in (
        ([1.0, 0.0, 1.0], "expected 6 numbers"),
        ([1, 0, 0, -1, 0, 1], "positive diagonal"),
        ([1, 0, 0, "a", 0, 1], "finite numbers"),
        ([1, 0, 0, float("nan"), 0, 1], "finite numbers"),
    ):
        with pytest.raises(InputError, match=f"initial_hessian.*{why}"):
            warm_start_from_sidecar({"initial_guess": x0, "initial_hessian": bad})


def test_a_write_that_fails_leaves_the_old_file_and_no_partial_one(tmp_path, monkeypatch):
    """Every file the commands write goes through ``dmc.files.atomic_write``: when it fails
    (here the final rename, as on a full disk), the file keeps its old text and no temporary
    file is left beside it."""
    import dmc.files as io_mod

    page = tmp_path / "replay.html"
    page.write_text("old")

    def full_disk(*_):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(io_mod.os, "replace", full_disk)
    with pytest.raises(OSError, match="No space left"):
        io_mod.atomic_write(page, "new φ̇ " * 1000)
    assert page.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["replay.html"]
    monkeypatch.undo()
    io_mod.atomic_write(page, "new φ̇")
    assert page.read_text(encoding="utf-8") == "new φ̇"
