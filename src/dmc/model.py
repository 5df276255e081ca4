"""The chaser satellite, built once from ``assets/chaser.urdf`` and never mutated.

The model is a kinematic tree rooted at the free-floating link ``base``: the seven-joint arm
(``arm_joint1`` ... ``arm_joint7``, then the fixed ``end_effector``) and the three reaction wheels
(``rw_joint1`` ... ``rw_joint3``). Every number (masses, inertias, joint origins, limits) comes
from the URDF; nothing is copied into Python.

Joint coordinates are ordered ``q = [arm_q1..arm_q7, rw_q1..rw_q3]`` (n = 10): the paper's
φ = [φ_m; φ_r].
"""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from dmc.errors import ModelError
from dmc.geometry import Primitive
from dmc.rotations import rpy_to_matrix

ARM_JOINTS = tuple(f"arm_joint{k}" for k in range(1, 8))
WHEEL_JOINTS = tuple(f"rw_joint{k}" for k in range(1, 4))
ROOT_LINK = "base"
EE_LINK = "end_effector"

#: Where the packaged robot description lives (the repository's ``assets/``).
ASSETS_DIR = Path(__file__).resolve().parents[2] / "assets"
DEFAULT_URDF = ASSETS_DIR / "chaser.urdf"

_SUPPORTED = ("revolute", "continuous", "fixed")
AXIS_UNIT_TOL = 1e-6  # a joint axis must have norm 1 to this tolerance
WHEEL_AXES_MIN_DET = 0.1  # |det| of the three unit wheel axes (1 when orthogonal)


def _readonly(a: NDArray) -> NDArray:
    a = np.array(a)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class ChaserModel:
    """Immutable kinematic and inertial model of the chaser (base + arm + wheels).

    Bodies are indexed 0..nb-1 in topological order (0 is ``base``); each body b > 0 hangs from
    ``parent[b]`` by one joint. Joint coordinates q have n = 10 entries (arm, then wheels).

    Attributes:
        body_names: (nb,) link names.
        parent: (nb,) parent body index, -1 for the base.
        joint_names: (nb,) name of the joint above each body ("" for the base).
        q_index: (nb,) index into q of that joint, -1 for fixed joints and the base.
        R_parent_joint: (nb, 3, 3) joint frame orientation in the parent link frame.
        p_parent_joint: (nb, 3) [m] joint frame origin in the parent link frame.
        axis: (nb, 3) unit joint axis in the joint (= child link) frame.
        mass: (nb,) [kg] link masses (0 for massless frames).
        com: (nb, 3) [m] centre of mass in the link frame.
        inertia: (nb, 3, 3) [kg m^2] inertia about the centre of mass, in the link frame.
        moves: (nb, n) bool, ``moves[b, j]`` when joint j lies between the base and body b.
        q_lower, q_upper: (n,) [rad] joint limits (eq. 7); +-inf for continuous joints.
        dq_max: (n,) [rad/s] velocity limits from the URDF (inf when absent).
        visual_mesh: (nb,) mesh path relative to the URDF's folder ("" when none; see
            :meth:`mesh_file`).
        collision: (nb,) the ``<collision>`` primitives of each body, in its link frame
            (:mod:`dmc.geometry`; empty for bodies without any).
        urdf_path: the file the model was built from (or the name it was given).
        urdf_sha256: SHA-256 of the description's bytes (which robot a plan is for).
    """

    body_names: tuple[str, ...]
    parent: NDArray[np.int_]
    joint_names: tuple[str, ...]
    q_index: NDArray[np.int_]
    R_parent_joint: NDArray[np.floating]
    p_parent_joint: NDArray[np.floating]
    axis: NDArray[np.floating]
    mass: NDArray[np.floating]
    com: NDArray[np.floating]
    inertia: NDArray[np.floating]
    moves: NDArray[np.bool_]
    q_lower: NDArray[np.floating]
    q_upper: NDArray[np.floating]
    dq_max: NDArray[np.floating]
    visual_mesh: tuple[str, ...]
    collision: tuple[tuple[Primitive, ...], ...]
    urdf_path: str
    urdf_sha256: str = ""

    # -- sizes and index helpers ------------------------------------------------------------
    def mesh_file(self, b: int) -> Path | None:
        """The visual mesh file of body b (resolved next to the URDF), or None if it has
        none (then draw its collision primitives)."""
        rel = self.visual_mesh[b]
        if not rel:
            return None
        full = (Path(self.urdf_path).parent / rel).resolve()
        return full if full.is_file() else None

    @property
    def nb(self) -> int:
        """Number of bodies (links), base included."""
        return len(self.body_names)

    @property
    def n(self) -> int:
        """Number of joint coordinates (7 arm + 3 wheels)."""
        return len(ARM_JOINTS) + len(WHEEL_JOINTS)

    @property
    def arm(self) -> slice:
        """Slice of the arm joints in q (φ_m)."""
        return slice(0, len(ARM_JOINTS))

    @property
    def wheels(self) -> slice:
        """Slice of the wheel joints in q (φ_r)."""
        return slice(len(ARM_JOINTS), self.n)

    @cached_property
    def total_mass(self) -> float:
        """w [kg], the total mass of the chaser."""
        return float(self.mass.sum())

    @cached_property
    def ee_body(self) -> int:
        """Body index of ``end_effector`` (origin = grasp point r_h)."""
        return self.body_names.index(EE_LINK)

    def body(self, name: str) -> int:
        """Index of the link called ``name``."""
        try:
            return self.body_names.index(name)
        except ValueError:
            raise ModelError(f"no link {name!r}; links are {list(self.body_names)}") from None

    @cached_property
    def arm_bodies(self) -> tuple[int, ...]:
        """Body indices of ``link1`` ... ``link7`` (the bodies below arm_joint1 ... 7)."""
        return tuple(int(np.flatnonzero(self.q_index == k)[0]) for k in range(7))

    @cached_property
    def wheel_bodies(self) -> tuple[int, ...]:
        """Body indices of ``rw1`` ... ``rw3``."""
        return tuple(int(np.flatnonzero(self.q_index == k)[0]) for k in range(7, 10))

    @cached_property
    def wheel_spin_inertia(self) -> NDArray[np.floating]:
        """(3,) [kg m^2] inertia of each wheel about its own spin axis (read-only)."""
        out = np.array([self.axis[b] @ self.inertia[b] @ self.axis[b] for b in self.wheel_bodies])
        out.setflags(write=False)
        return out

    # -- construction ------------------------------------------------------------------------
    @classmethod
    def from_urdf(cls, path: str | Path = DEFAULT_URDF) -> ChaserModel:
        """Parse a URDF into a model; raise :class:`ModelError` on anything it cannot honour.
        The same file with the same content gives the same (cached) model."""
        p = str(Path(path).resolve())
        try:
            text = Path(p).read_bytes()
        except OSError as exc:
            raise ModelError(f"URDF not found or unreadable: {p} ({exc.strerror})") from None
        return _load(p, text)

    @classmethod
    def from_urdf_text(cls, text: bytes | str, path: str | Path = "chaser.urdf") -> ChaserModel:
        """Parse a URDF given as text (an upload, or shipped to a cluster worker); ``path``
        names it and places its meshes (missing mesh files are drawn from the primitives)."""
        data = text.encode("utf-8") if isinstance(text, str) else bytes(text)
        return _load(str(Path(path).resolve()), data)


@lru_cache(maxsize=8)
def _load(path: str, text: bytes) -> ChaserModel:
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"URDF {path} is not well-formed XML: {exc}") from None
    if root.tag != "robot":
        raise ModelError(f"URDF {path}: root element is <{root.tag}>, expected <robot>")

    links: dict[str, ET.Element] = {}
    for el in root.findall("link"):
        name = el.get("name")
        if not name:
            raise ModelError(f"URDF {path}: a <link> has no name")
        links[name] = el
    if ROOT_LINK not in links:
        raise ModelError(f"URDF {path}: no root link {ROOT_LINK!r}")

    children: dict[str, list[ET.Element]] = {}
    child_of: dict[str, str] = {}
    for j in root.findall("joint"):
        jname, jtype = j.get("name", ""), j.get("type", "")
        if jtype not in _SUPPORTED:
            raise ModelError(
                f"URDF {path}: joint {jname!r} has type {jtype!r}; supported types are "
                f"{list(_SUPPORTED)} (a free-floating root is implied, not written)"
            )
        par, chi = j.find("parent"), j.find("child")
        if par is None or chi is None:
            raise ModelError(f"URDF {path}: joint {jname!r} lacks <parent> or <child>")
        p, c = par.get("link", ""), chi.get("link", "")
        if p not in links or c not in links:
            raise ModelError(f"URDF {path}: joint {jname!r} joins unknown links {p!r}->{c!r}")
        if c in child_of:
            raise ModelError(f"URDF {path}: link {c!r} has two parent joints")
        child_of[c] = jname
        children.setdefault(p, []).append(j)
    if ROOT_LINK in child_of:
        raise ModelError(f"URDF {path}: {ROOT_LINK!r} must be the root (it has a parent joint)")

    order: list[tuple[str, ET.Element | None, int]] = [(ROOT_LINK, None, -1)]
    i = 0
    while i < len(order):
        for j in children.get(order[i][0], []):
            child = j.find("child")
            assert child is not None
            order.append((child.get("link", ""), j, i))
        i += 1
    if len(order) != len(links):
        unreached = sorted(set(links) - {o[0] for o in order})
        raise ModelError(f"URDF {path}: links not connected to {ROOT_LINK!r}: {unreached}")

    qnames = ARM_JOINTS + WHEEL_JOINTS
    nb, n = len(order), len(qnames)
    parent = np.full(nb, -1)
    q_index = np.full(nb, -1)
    Rpj = np.tile(np.eye(3), (nb, 1, 1))
    ppj = np.zeros((nb, 3))
    axis = np.zeros((nb, 3))
    mass = np.zeros(nb)
    com = np.zeros((nb, 3))
    inertia = np.zeros((nb, 3, 3))
    lower, upper = np.full(n, -np.inf), np.full(n, np.inf)
    dq_max = np.full(n, np.inf)
    jnames: list[str] = []
    meshes: list[str] = []
    collision: list[tuple[Primitive, ...]] = []

    for b, (lname, j_el, par_b) in enumerate(order):
        parent[b] = par_b
        lel = links[lname]
        mass[b], com[b], inertia[b] = _inertial(path, lname, lel)
        meshes.append(_mesh(path, lname, lel))
        collision.append(_collision(path, lname, lel))
        if j_el is None:
            jnames.append("")
            continue
        j = j_el
        jname, jtype = j.get("name", ""), j.get("type", "")
        jnames.append(jname)
        Rpj[b], ppj[b] = _origin(path, jname, j.find("origin"))
        if jtype == "fixed":
            continue
        if jname not in qnames:
            raise ModelError(
                f"URDF {path}: movable joint {jname!r} is not one of the contract's joints "
                f"{list(qnames)}"
            )
        k = qnames.index(jname)
        q_index[b] = k
        ax_el = j.find("axis")
        ax = _floats(path, jname, "axis xyz", ax_el.get("xyz") if ax_el is not None else "1 0 0", 3)
        if abs(float(np.linalg.norm(ax)) - 1.0) > AXIS_UNIT_TOL:
            raise ModelError(
                f"URDF {path}: joint {jname!r} <axis xyz={ax_el.get('xyz')!r}>: not a unit "
                f"vector (norm {np.linalg.norm(ax):.6g}); URDF axes must have norm 1"
                if ax_el is not None
                else f"URDF {path}: joint {jname!r}: no <axis>"
            )
        axis[b] = ax / np.linalg.norm(ax)
        lim = j.find("limit")
        if jtype == "revolute":
            if lim is None or lim.get("lower") is None or lim.get("upper") is None:
                raise ModelError(f"URDF {path}: revolute joint {jname!r} needs <limit lower upper>")
            lower[k] = _floats(path, jname, "limit lower", lim.get("lower"), 1)[0]
            upper[k] = _floats(path, jname, "limit upper", lim.get("upper"), 1)[0]
            if not lower[k] < upper[k]:
                raise ModelError(
                    f"URDF {path}: joint {jname!r} <limit lower={lim.get('lower')!r} "
                    f"upper={lim.get('upper')!r}>: lower must be below upper"
                )
        if lim is not None and lim.get("velocity") is not None:
            dq_max[k] = _floats(path, jname, "limit velocity", lim.get("velocity"), 1)[0]

    missing = [q for q in qnames if q not in jnames]
    if missing:
        raise ModelError(f"URDF {path}: contract joints missing: {missing}")
    names = [o[0] for o in order]
    if EE_LINK not in names:
        raise ModelError(f"URDF {path}: no link {EE_LINK!r}")
    for k, wname in enumerate(WHEEL_JOINTS):
        b = jnames.index(wname)
        if names[parent[b]] != ROOT_LINK:
            raise ModelError(f"URDF {path}: wheel joint {wname!r} must have parent {ROOT_LINK!r}")
        if order[b][1] is not None and order[b][1].get("type") != "continuous":  # type: ignore[union-attr]
            raise ModelError(f"URDF {path}: wheel joint {wname!r} must be continuous")
        del k
    for aname in ARM_JOINTS:
        b = jnames.index(aname)
        if order[b][1].get("type") != "revolute":  # type: ignore[union-attr]
            raise ModelError(f"URDF {path}: arm joint {aname!r} must be revolute")

    arm_b = [jnames.index(a) for a in ARM_JOINTS]
    for k, b in enumerate(arm_b):
        want = 0 if k == 0 else arm_b[k - 1]
        if parent[b] != want:
            raise ModelError(
                f"URDF {path}: {ARM_JOINTS[k]!r} must follow "
                f"{'the base' if k == 0 else ARM_JOINTS[k - 1]!r} in a serial chain"
            )
    if parent[names.index(EE_LINK)] != arm_b[-1]:
        raise ModelError(f"URDF {path}: {EE_LINK!r} must be fixed to the last arm link")
    for b in range(1, nb):
        if b not in arm_b and b != names.index(EE_LINK) and parent[b] != 0:
            raise ModelError(
                f"URDF {path}: link {names[b]!r} hangs below the arm or a wheel; "
                "only the serial arm, its end effector and the wheels are modelled"
            )
    wheel_axes = np.array(
        [Rpj[jnames.index(w)] @ axis[jnames.index(w)] for w in WHEEL_JOINTS]
    )  # in the base frame (their parent)
    if abs(np.linalg.det(wheel_axes)) < WHEEL_AXES_MIN_DET:
        raise ModelError(
            f"URDF {path}: the wheel axes {np.round(wheel_axes, 4).tolist()} (base frame) are not "
            "three independent directions: the wheels could not hold the base in every axis"
        )
    for w in WHEEL_JOINTS:
        b = jnames.index(w)
        ax = axis[b]
        if (
            np.linalg.norm(com[b]) > 1e-12
            or not np.allclose(inertia[b] @ ax, (ax @ inertia[b] @ ax) * ax, atol=1e-12)
            or not np.allclose(
                inertia[b] - (ax @ inertia[b] @ ax) * np.outer(ax, ax),
                (np.trace(inertia[b]) - ax @ inertia[b] @ ax) / 2 * (np.eye(3) - np.outer(ax, ax)),
                atol=1e-12,
            )
        ):
            raise ModelError(
                f"URDF {path}: wheel {names[b]!r} must be axisymmetric about its spin axis with "
                "its centre of mass on the axis"
            )

    moves = np.zeros((nb, n), dtype=bool)
    for b in range(1, nb):
        moves[b] = moves[parent[b]]
        if q_index[b] >= 0:
            moves[b, q_index[b]] = True

    return ChaserModel(
        body_names=tuple(names),
        parent=_readonly(parent),
        joint_names=tuple(jnames),
        q_index=_readonly(q_index),
        R_parent_joint=_readonly(Rpj),
        p_parent_joint=_readonly(ppj),
        axis=_readonly(axis),
        mass=_readonly(mass),
        com=_readonly(com),
        inertia=_readonly(inertia),
        moves=_readonly(moves),
        q_lower=_readonly(lower),
        q_upper=_readonly(upper),
        dq_max=_readonly(dq_max),
        visual_mesh=tuple(meshes),
        collision=tuple(collision),
        urdf_path=path,
        urdf_sha256=hashlib.sha256(text).hexdigest(),
    )


def _floats(path: str, where: str, what: str, text: str | None, count: int) -> NDArray:
    try:
        vals = np.array([float(t) for t in (text or "").split()])
    except ValueError:
        raise ModelError(f"URDF {path}: {where}: {what}={text!r} is not numeric") from None
    if vals.shape != (count,) or not np.all(np.isfinite(vals)):
        raise ModelError(f"URDF {path}: {where}: {what}={text!r} needs {count} finite numbers")
    return vals


def _origin(path: str, where: str, el: ET.Element | None) -> tuple[NDArray, NDArray]:
    if el is None:
        return np.eye(3), np.zeros(3)
    xyz = _floats(path, where, "origin xyz", el.get("xyz", "0 0 0"), 3)
    rpy = _floats(path, where, "origin rpy", el.get("rpy", "0 0 0"), 3)
    return rpy_to_matrix(rpy), xyz


def _inertial(path: str, lname: str, el: ET.Element) -> tuple[float, NDArray, NDArray]:
    ine = el.find("inertial")
    if ine is None:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    m_el, i_el = ine.find("mass"), ine.find("inertia")
    if m_el is None or i_el is None:
        raise ModelError(f"URDF {path}: link {lname!r}: <inertial> needs <mass> and <inertia>")
    m = _floats(path, lname, "mass value", m_el.get("value"), 1)[0]
    if not m > 0:
        raise ModelError(f"URDF {path}: link {lname!r}: mass {m} must be > 0")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    ii = {k: _floats(path, lname, f"inertia {k}", i_el.get(k, "0"), 1)[0] for k in keys}
    I_local = np.array(
        [
            [ii["ixx"], ii["ixy"], ii["ixz"]],
            [ii["ixy"], ii["iyy"], ii["iyz"]],
            [ii["ixz"], ii["iyz"], ii["izz"]],
        ]
    )
    R, c = _origin(path, lname, ine.find("origin"))
    I_link = R @ I_local @ R.T
    if np.any(np.linalg.eigvalsh(I_link) <= 0):
        raise ModelError(f"URDF {path}: link {lname!r}: inertia is not positive definite")
    return float(m), c, I_link


def _mesh(path: str, lname: str, el: ET.Element) -> str:
    """The visual mesh's file name relative to the URDF's folder ("" if the link has none);
    refused if it points outside that folder or is a URI (package://...)."""
    m = el.find("visual/geometry/mesh")
    if m is None:
        return ""
    name = m.get("filename", "")
    where = f"URDF {path}: link {lname!r} <mesh filename={name!r}>"
    if not name:
        raise ModelError(f"{where}: empty file name")
    if "://" in name:
        raise ModelError(
            f"{where}: URIs are not resolved; give a path relative to the URDF's folder"
        )
    folder = Path(path).parent.resolve()
    full = (folder / name).resolve()
    if Path(name).is_absolute() or not full.is_relative_to(folder):
        raise ModelError(f"{where}: the path leaves the URDF's folder {folder}")
    return name  # a file that is not there is drawn from the primitives (see mesh_file)


def _collision(path: str, lname: str, el: ET.Element) -> tuple[Primitive, ...]:
    """The link's ``<collision>`` elements as primitives in the link frame."""
    out = []
    for i, c in enumerate(el.findall("collision")):
        where = f"link {lname!r} <collision> {c.get('name') or i}"
        R, p = _origin(path, where, c.find("origin"))
        g = c.find("geometry")
        shapes = [] if g is None else list(g)
        if len(shapes) != 1:
            raise ModelError(f"URDF {path}: {where}: <geometry> needs exactly one shape")
        shape = shapes[0]
        if shape.tag == "box":
            size = tuple(_floats(path, where, "box size", shape.get("size"), 3))
        elif shape.tag == "cylinder":
            size = (
                _floats(path, where, "cylinder radius", shape.get("radius"), 1)[0],
                _floats(path, where, "cylinder length", shape.get("length"), 1)[0],
            )
        elif shape.tag == "sphere":
            size = tuple(_floats(path, where, "sphere radius", shape.get("radius"), 1))
        else:
            raise ModelError(
                f"URDF {path}: {where}: <{shape.tag}> is not supported; collision shapes are "
                "box, cylinder (read as a capsule) and sphere"
            )
        if not all(v > 0 for v in size):
            raise ModelError(f"URDF {path}: {where}: sizes must be > 0, got {list(size)}")
        name = c.get("name") or f"{lname}_{i}"
        out.append(Primitive(shape.tag, R, p, tuple(float(v) for v in size), name))
    return tuple(out)
