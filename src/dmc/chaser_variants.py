"""Chaser descriptions that differ from the package's, generated from it: for benchmarks and
tests that must hold on more than one robot geometry.

A :class:`Variant` moves and turns the arm's mount on the base, scales each arm link's length
(its child joint's offset, its centre of mass and collision shapes along it), and turns some
joint axes; the masses and inertias stay those of Table 1 and the joint names those of the
contract. The written descriptions have no meshes: their bodies are drawn from their shapes.
:func:`variant_scenario` finds, for a variant, a grasp point about 0.7 m from where its end
effector starts that its C1 plan reaches with the clearance kept.
"""

from __future__ import annotations

import itertools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dmc.errors import DmcError
from dmc.model import DEFAULT_URDF, ChaserModel

if TYPE_CHECKING:
    from dmc.planner.scenario import Scenario

ARM_LINKS = tuple(f"link{k}" for k in range(1, 8))


@dataclass(frozen=True)
class Variant:
    """How a chaser differs from the package's.

    Attributes:
        name: file stem of the written description.
        mount_xyz, mount_rpy: [m], [rad] arm_joint1's origin on the base.
        scale: (7,) length factor of link1 ... link7 (0.7 ... 1.3).
        axes: joint name -> its new unit axis.
        q0_deg: (7,) [deg] a start the arm is clear at.
    """

    name: str
    mount_xyz: tuple[float, float, float]
    mount_rpy: tuple[float, float, float]
    scale: tuple[float, ...]
    axes: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    q0_deg: tuple[float, ...] = (-10.0, 20.0, 25.0, -35.0, -160.0, 30.0, 20.0)


#: Three chasers unlike the package's (its mount is (-0.2, -0.2, 1.3415), yaw -30 deg).
VARIANTS = (
    Variant(
        "corner_mount",
        (0.6, -0.6, 1.3415),
        (0.0, 0.0, math.radians(20.0)),
        (1.0, 1.2, 1.25, 0.75, 1.0, 1.1, 1.0),
        {"arm_joint6": (1.0, 0.0, 0.0)},
    ),
    Variant(
        "short_arm_tilted",
        (-0.4, 0.2, 1.3415),
        (math.radians(8.0), 0.0, math.radians(-60.0)),
        (0.9, 1.0, 0.7, 0.75, 0.8, 0.9, 1.0),
        {"arm_joint6": (1.0, 0.0, 0.0)},
    ),
    Variant(
        "long_arm",
        (0.0, -0.3, 1.3415),
        (0.0, 0.0, math.radians(-100.0)),
        (1.2, 1.3, 1.3, 1.3, 1.2, 1.0, 1.3),
        {"arm_joint2": (1.0, 0.0, 0.0), "arm_joint7": (0.0, 1.0, 0.0)},
    ),
)


def _f(v) -> str:
    return " ".join(repr(float(x)) for x in v)


def _scaled(text: str | None, s: float) -> str:
    return _f(np.array([float(x) for x in (text or "0 0 0").split()]) * s)


def variant_urdf(v: Variant, template: str | Path = DEFAULT_URDF) -> str:
    """The URDF text of variant ``v`` (see the module docstring)."""
    root = ET.fromstring(Path(template).read_text())
    root.set("name", v.name)
    joints = {j.get("name"): j for j in root.findall("joint")}
    links = {lk.get("name"): lk for lk in root.findall("link")}
    for lk in links.values():  # no meshes: drawn from the shapes
        for vis in lk.findall("visual"):
            lk.remove(vis)
    j1 = joints["arm_joint1"].find("origin")
    assert j1 is not None
    j1.set("xyz", _f(v.mount_xyz))
    j1.set("rpy", _f(v.mount_rpy))
    children = [f"arm_joint{k}" for k in range(2, 8)] + ["ee_fixed"]
    for lname, child, s in zip(ARM_LINKS, children, v.scale, strict=True):
        o = joints[child].find("origin")
        assert o is not None
        o.set("xyz", _scaled(o.get("xyz"), s))
        lk = links[lname]
        io = lk.find("inertial/origin")
        if io is not None:
            io.set("xyz", _scaled(io.get("xyz"), s))
        for c in lk.findall("collision"):
            co = c.find("origin")
            if co is not None:
                co.set("xyz", _scaled(co.get("xyz"), s))
            cyl = c.find("geometry/cylinder")
            if cyl is not None and (c.get("name") or "").endswith("_tube"):
                cyl.set("length", repr(float(cyl.get("length", "0")) * s))
    for jname, ax in v.axes.items():
        a = joints[jname].find("axis")
        assert a is not None
        a.set("xyz", _f(np.asarray(ax) / np.linalg.norm(ax)))
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode")


def write_variants(folder: str | Path, variants: tuple[Variant, ...] = VARIANTS) -> list[Path]:
    """Write the descriptions of ``variants`` (default every one of :data:`VARIANTS`) into
    ``folder``, each as ``NAME.urdf``; returns the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for v in variants:
        p = folder / f"{v.name}.urdf"
        p.write_text(variant_urdf(v))
        out.append(p)
    return out


def random_variant(rng: np.random.Generator, name: str) -> Variant:
    """A chaser unlike the package's, drawn from ``rng``: arm_joint1's origin anywhere in
    x -0.5..0.6 m, y -0.6..0.4 m on the base's top, yawed -120..40 deg and tilted by up to
    10 deg; each arm link 0.7-1.3 times as long; two joints turning about one of the base's
    axes instead of their own. Its start ``q0_deg`` is the default one; see
    :func:`clear_start` for one its bodies are clear at."""
    mount = (float(rng.uniform(-0.5, 0.6)), float(rng.uniform(-0.6, 0.4)), 1.3415)
    rpy = (math.radians(rng.uniform(-10, 10)), 0.0, math.radians(rng.uniform(-120, 40)))
    scale = tuple(float(x) for x in np.round(rng.uniform(0.7, 1.3, 7), 2))
    base_axes = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    axes = {f"arm_joint{j + 1}": base_axes[rng.integers(3)] for j in rng.choice(7, 2, False)}
    return Variant(name, mount, rpy, scale, axes)


def clear_start(
    model: ChaserModel, v: Variant, rng: np.random.Generator, tries: int = 25, case: str = "C1"
) -> tuple[tuple[float, ...], Scenario] | None:
    """``(q0_deg, scenario)``: a start for chaser ``model`` (of variant ``v``) and its
    :func:`variant_scenario`, trying the variant's own start and then ``tries`` - 1 others
    drawn around it (normal, 40 deg, 5 deg inside the joint limits); None if none has a grasp
    point ``case`` plans (its bodies too near at the start, or no grasp point planned)."""
    lo = np.degrees(model.q_lower[model.arm]) + 5.0
    hi = np.degrees(model.q_upper[model.arm]) - 5.0
    for k in range(tries):
        q0 = np.asarray(v.q0_deg, dtype=float)
        if k:
            q0 = np.round(np.clip(q0 + rng.normal(0.0, 40.0, 7), lo, hi))
        try:
            return tuple(float(a) for a in q0), variant_scenario(model, q0, case=case)
        except DmcError:
            continue
    return None


#: directions tried, in order, for a variant's grasp point (from its end effector's start)
_DIRECTIONS = tuple(
    np.array(d) / np.linalg.norm(d)
    for d in ((1, -1, 0.5), (1, 0, 0.5), (0, -1, 0.5), (1, -1, -0.3), (-1, -1, 0.5), (1, 1, 0.5))
)
#: ... and after those, for a case that reaches few points (C3 moves three joints): the 26
#: directions to a cube's corners, edges and faces
MORE_DIRECTIONS = _DIRECTIONS + tuple(
    np.array(d) / np.linalg.norm(d) for d in itertools.product((-1, 0, 1), repeat=3) if any(d)
)


def variant_scenario(
    model: ChaserModel, q0_deg, distance_m: float = 0.7, case: str = "C1", directions=None
):
    """The paper's scenario moved to this chaser: start ``q0_deg``, and the first grasp point
    ``distance_m`` from the end effector's start (in ``directions``, by default a fixed list
    of six) that ``case`` plans with the clearance kept. Raises :class:`DmcError` if none
    does."""
    from dmc.planner import PAPER_SCENARIO, plan
    from dmc.planner.guess import dmc_position

    q0 = np.radians(np.asarray(q0_deg, dtype=float))
    p0 = dmc_position(model, q0, q0)
    base = PAPER_SCENARIO.with_(q0_arm=tuple(float(a) for a in q0), case=case)
    last = None
    for d in _DIRECTIONS if directions is None else directions:
        s = base.with_(target=tuple(float(x) for x in np.round(p0 + distance_m * d, 4)))
        try:
            plan(model, s)
            return s
        except DmcError as exc:
            last = exc
    raise DmcError(
        f"no grasp point {distance_m} m from the start of {model.urdf_path} that {case} plans: "
        f"{last}"
    )
