"""What each body of a chaser looks like, for drawing: its URDF visual mesh, else its
collision primitives, else a simple generated shape (meshes are optional in a description).

Generated shapes: a rod from an arm link's frame to the next joint (radius ``ROD_RADIUS_M``),
a disc across a wheel's spin axis, a cube for a base without shapes. All in the body's own
frame, in metres.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import trimesh

from dmc.geometry import primitive_trimesh
from dmc.model import ChaserModel

ROD_RADIUS_M = 0.04
WHEEL_RADIUS_M, WHEEL_WIDTH_M = 0.15, 0.05
BASE_CUBE_M = 1.0


def body_mesh(model: ChaserModel, b: int) -> trimesh.Trimesh | None:
    """The body's shape in its frame (see the module docstring); None for a massless frame
    with nothing to draw."""
    return _body_mesh(model, b)


@lru_cache(maxsize=256)
def _body_mesh(model: ChaserModel, b: int) -> trimesh.Trimesh | None:
    path = model.mesh_file(b)
    if path is not None:
        m = trimesh.load(path, force="mesh")
        assert isinstance(m, trimesh.Trimesh)
        return m
    if model.collision[b]:
        return _concat([primitive_trimesh(p) for p in model.collision[b]])
    return generated_mesh(model, b)


def generated_mesh(model: ChaserModel, b: int) -> trimesh.Trimesh | None:
    """A simple stand-in shape for a body with no mesh and no collision primitives."""
    name = model.body_names[b]
    if b == 0:
        return trimesh.creation.box(extents=(BASE_CUBE_M,) * 3)
    if b in model.wheel_bodies:
        disc = trimesh.creation.cylinder(radius=WHEEL_RADIUS_M, height=WHEEL_WIDTH_M)
        disc.apply_transform(_align_z(model.axis[b]))
        return disc
    children = [c for c in range(model.nb) if model.parent[c] == b]
    if not children and name != model.body_names[model.ee_body]:
        return None
    tip = model.p_parent_joint[children[0]] if children else np.array([0.0, 0.0, 0.05])
    length = float(np.linalg.norm(tip))
    if length < 1e-6:
        return trimesh.creation.icosphere(subdivisions=1, radius=ROD_RADIUS_M)
    rod = trimesh.creation.capsule(height=length, radius=ROD_RADIUS_M)
    T = _align_z(tip / length)
    T[:3, 3] = tip / 2
    rod.apply_transform(T)
    return rod


def _align_z(direction: np.ndarray) -> np.ndarray:
    """(4, 4) a rotation taking +z to the unit ``direction``."""
    T = np.eye(4)
    T[:3, :3] = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], direction)[:3, :3]
    return T


def _concat(parts: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    m = trimesh.util.concatenate(parts)
    assert isinstance(m, trimesh.Trimesh)
    return m
