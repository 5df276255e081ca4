"""The URDF follows the contract and Table 1 of the paper; malformed files fail clearly."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from dmc import ChaserModel, ModelError
from dmc.model import ASSETS_DIR, DEFAULT_URDF

# Table 1 of the paper: (Ixx, Iyy, Izz) [kg m^2], mass [kg]
TABLE1 = {
    "base": (1200.00, 1200.00, 1200.00, 1000.00),
    "link1": (1.22, 0.51, 1.33, 35.01),
    "link2": (2.10, 1.38, 2.36, 30.00),
    "link3": (0.10, 3.38, 3.36, 22.69),
    "link4": (0.43, 2.27, 1.91, 21.38),
    "link5": (0.39, 0.40, 0.07, 16.75),
    "link6": (0.57, 0.60, 0.13, 26.17),
    "link7": (0.17, 0.24, 0.14, 18.07),
    "rw1": (0.10, 0.10, 0.10, 1.00),
    "rw2": (0.10, 0.10, 0.10, 1.00),
    "rw3": (0.10, 0.10, 0.10, 1.00),
}
PAPER_Q0 = np.radians([-10, 20, 25, -35, -160, 30, 20])


def test_table1_exactly(model):
    for name, (ixx, iyy, izz, m) in TABLE1.items():
        b = model.body(name)
        assert model.mass[b] == m
        np.testing.assert_array_equal(np.diag(model.inertia[b]), [ixx, iyy, izz])
        assert np.count_nonzero(model.inertia[b] - np.diag(np.diag(model.inertia[b]))) == 0


def test_contract_names_and_structure(model):
    assert model.body_names[0] == "base"
    arm = [model.joint_names[b] for b in model.arm_bodies]
    assert arm == [f"arm_joint{k}" for k in range(1, 8)]
    wheels = [model.body_names[b] for b in model.wheel_bodies]
    assert wheels == ["rw1", "rw2", "rw3"]
    for k, b in enumerate(model.wheel_bodies):
        assert model.parent[b] == 0
        axis_in_base = model.R_parent_joint[b] @ model.axis[b]
        np.testing.assert_allclose(axis_in_base, np.eye(3)[k], atol=1e-12)
    assert model.parent[model.ee_body] == model.arm_bodies[-1]


def test_joint_types_and_meshes_in_urdf_text():
    text = DEFAULT_URDF.read_text()
    for k in range(1, 8):
        assert re.search(rf'<joint name="arm_joint{k}" type="revolute">', text)
    for k in range(1, 4):
        assert re.search(rf'<joint name="rw_joint{k}" type="continuous">', text)
    assert "world" not in text  # the free flyer is implied
    meshes = re.findall(r'<mesh filename="([^"]+)"', text)
    links = re.findall(r'<link name="([^"]+)"', text)
    assert len(meshes) == len(links)  # every link has a visual mesh
    for m in meshes:
        assert (ASSETS_DIR / m).is_file(), m


def test_paper_initial_angles_inside_limits(model):
    lo, hi = model.q_lower[model.arm], model.q_upper[model.arm]
    assert np.all(PAPER_Q0 > lo) and np.all(PAPER_Q0 < hi)


def test_paper_scenario_geometry(model):
    """Start 0.6-0.7 m from the target, as the paper's ~0.70 m paths require."""
    from dmc.planner.guess import dmc_position, reach_configuration

    target = np.array([1.8, -1.8, 1.7])
    d = np.linalg.norm(dmc_position(model, PAPER_Q0, PAPER_Q0) - target)
    assert 0.6 <= d <= 0.7
    assert reach_configuration(model, PAPER_Q0, target).residual < 1e-6


def test_base_is_the_cube_its_inertia_implies():
    import trimesh

    mesh = trimesh.load(ASSETS_DIR / "meshes" / "base.stl")
    side = math.sqrt(6 * 1200 / 1000)
    assert mesh.extents[0] == pytest.approx(side, rel=1e-3)


def test_model_is_immutable(model):
    with pytest.raises(ValueError):
        model.mass[0] = 1.0
    with pytest.raises(AttributeError):
        model.urdf_path = "x"  # type: ignore[misc]


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "bad.urdf"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t[: len(t) // 2], "not well-formed XML"),
        (lambda t: t.replace('type="revolute"', 'type="prismatic"', 1), "supported types"),
        (lambda t: t.replace('<mass value="35.01"/>', '<mass value="-3"/>'), "must be > 0"),
        (lambda t: t.replace('name="arm_joint7"', 'name="wrist"'), "arm_joint7"),
        (lambda t: t.replace('ixx="1.22"', 'ixx="abc"'), "not numeric"),
        (lambda t: t.replace('<link name="base">', '<link name="bus">'), "root link 'base'"),
        # the list of issue 9: each refused with the element and the reason
        (
            lambda t: re.sub(
                r'<joint name="rw_joint3".*?</joint>|<link name="rw3">.*?</link>', "", t, flags=re.S
            ),
            r"contract joints missing: \['rw_joint3'\]",
        ),
        (
            lambda t: t.replace(
                '<origin xyz="0.45 0.6 0.0" rpy="0 0 0"/><axis xyz="1 0 0"/>',
                '<origin xyz="0.45 0.6 0.0" rpy="0 0 0"/><axis xyz="2 0 0"/>',
            ),
            r"joint 'rw_joint1' <axis xyz='2 0 0'>: not a unit vector \(norm 2\)",
        ),
        (
            lambda t: t.replace(
                '<axis xyz="0 0 1"/>\n    <limit effort="0.2"',
                '<axis xyz="1 0 0"/>\n    <limit effort="0.2"',
            ),
            "wheel axes .* are not three independent directions",
        ),
        (
            lambda t: t.replace('ixx="1.22"', 'ixx="-1.22"'),
            "link 'link1': inertia is not positive definite",
        ),
        (
            lambda t: t.replace(
                'lower="-2.094395" upper="2.094395"', 'lower="2.094395" upper="-2.094395"', 1
            ),
            "joint 'arm_joint2' <limit lower='2.094395' upper='-2.094395'>: lower must be below",
        ),
        (
            lambda t: t.replace('filename="meshes/link1.stl"', 'filename="../../etc/passwd"'),
            "link 'link1' <mesh filename='../../etc/passwd'>: the path leaves the URDF's folder",
        ),
        (
            lambda t: t.replace('filename="meshes/link1.stl"', 'filename="/etc/passwd"'),
            "link 'link1' .*leaves the URDF's folder",
        ),
        (
            lambda t: t.replace('filename="meshes/link1.stl"', 'filename="package://x/l1.stl"'),
            "link 'link1' <mesh .*URIs are not resolved",
        ),
    ],
)
def test_malformed_urdf_errors(tmp_path, edit, message):
    bad = _write(tmp_path, edit(DEFAULT_URDF.read_text()))
    with pytest.raises(ModelError, match=message):
        ChaserModel.from_urdf(bad)


def test_missing_urdf(tmp_path):
    with pytest.raises(ModelError, match="not found"):
        ChaserModel.from_urdf(tmp_path / "nope.urdf")


def test_every_refusal_case_really_edits_the_file():
    """Guard for the table above: each edit changes the packaged description."""
    text = DEFAULT_URDF.read_text()
    params = test_malformed_urdf_errors.pytestmark[0].args[1]
    for edit, message in params:
        assert edit(text) != text, message


def test_a_description_without_meshes_is_drawn_from_its_shapes(tmp_path):
    """Meshes are optional: without any <visual>, every body is drawn from its collision
    primitives (or a generated shape), and the model is the same for planning."""
    import re

    from dmc.body_meshes import body_mesh

    text = re.sub(r"<visual>.*?</visual>", "", DEFAULT_URDF.read_text(), flags=re.S)
    path = tmp_path / "bare.urdf"
    path.write_text(text)
    bare = ChaserModel.from_urdf(path)
    ref = ChaserModel.from_urdf()
    assert all(bare.mesh_file(b) is None for b in range(bare.nb))
    np.testing.assert_array_equal(bare.inertia, ref.inertia)
    for b in range(bare.nb):
        m = body_mesh(bare, b)
        assert m is not None and len(m.faces) > 0, bare.body_names[b]
    # a wheel has no collision shapes: it is drawn as a disc across its spin axis
    w = bare.wheel_bodies[0]
    extent = np.ptp(body_mesh(bare, w).vertices @ bare.axis[w])
    assert extent == pytest.approx(0.05, abs=1e-6)
    assert bare.urdf_sha256 != ref.urdf_sha256


def test_mesh_files_resolve_next_to_the_urdf(tmp_path):
    import shutil

    shutil.copytree(DEFAULT_URDF.parent, tmp_path / "copy")
    m = ChaserModel.from_urdf(tmp_path / "copy" / "chaser.urdf")
    assert m.mesh_file(0) == (tmp_path / "copy" / "meshes" / "base.stl").resolve()
    (tmp_path / "copy" / "meshes" / "base.stl").unlink()
    assert (
        ChaserModel.from_urdf_text(
            (tmp_path / "copy" / "chaser.urdf").read_bytes(), tmp_path / "copy" / "chaser.urdf"
        ).mesh_file(0)
        is None
    )  # a missing file: drawn from the primitives instead
