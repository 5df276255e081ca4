"""Make the visual meshes under assets/meshes/ from the kinematics in assets/chaser.urdf.

Reproducible: run ``python assets/make_meshes.py`` (the repository's tests check that the
committed meshes exist and match the URDF's link lengths). Sizes come from the URDF: each arm
link is a tapered tube from its joint to the next one, the base a cube of the side that its mass
and inertia imply (I = m s² / 6), each wheel a disc across its spin axis with a stripe, so that
its spin is visible. The target satellite has its grasp fixture at its own origin.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import trimesh

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from dmc.model import ChaserModel  # noqa: E402

OUT = ROOT / "assets" / "meshes"


def _segment(a: np.ndarray, b: np.ndarray, radius: float) -> trimesh.Trimesh:
    """A capsule-like tube from a to b."""
    v = b - a
    length = float(np.linalg.norm(v))
    tube = trimesh.creation.cylinder(radius=radius, height=length, sections=24)
    tube.apply_translation([0, 0, length / 2])
    z = np.array([0.0, 0.0, 1.0])
    R = trimesh.geometry.align_vectors(z, v / length)
    tube.apply_transform(R)
    tube.apply_translation(a)
    caps = [trimesh.creation.icosphere(subdivisions=2, radius=radius * 1.15) for _ in range(2)]
    caps[0].apply_translation(a)
    caps[1].apply_translation(b)
    return trimesh.util.concatenate([tube, *caps])


def base_mesh(model: ChaserModel) -> trimesh.Trimesh:
    b = model.body("base")
    side = float(np.sqrt(6.0 * model.inertia[b][0, 0] / model.mass[b]))
    box = trimesh.creation.box(extents=[side] * 3)
    ring = trimesh.creation.annulus(r_min=0.12, r_max=0.22, height=0.04)  # arm mount plate
    arm1 = model.body("link1")
    ring.apply_translation(model.p_parent_joint[arm1] + [0, 0, 0.02])
    return trimesh.util.concatenate([box, ring])


def link_mesh(model: ChaserModel, b: int) -> trimesh.Trimesh:
    child = [c for c in range(model.nb) if model.parent[c] == b]
    end = model.p_parent_joint[child[0]] if child else np.zeros(3)
    k = model.arm_bodies.index(b)
    radius = 0.09 - 0.008 * k
    parts = [_segment(np.zeros(3), end, radius)]
    joint = trimesh.creation.cylinder(radius=radius * 1.35, height=radius * 2.2, sections=24)
    joint.apply_transform(trimesh.geometry.align_vectors([0, 0, 1], model.axis[b]))
    parts.append(joint)
    return trimesh.util.concatenate(parts)


def wheel_mesh(model: ChaserModel, b: int) -> trimesh.Trimesh:
    disc = trimesh.creation.cylinder(radius=0.22, height=0.06, sections=32)
    stripe = trimesh.creation.box(extents=[0.2, 0.05, 0.075])
    stripe.apply_translation([0.11, 0.0, 0.0])
    hub = trimesh.creation.cylinder(radius=0.04, height=0.12, sections=16)
    wheel = trimesh.util.concatenate([disc, stripe, hub])
    wheel.apply_transform(trimesh.geometry.align_vectors([0, 0, 1], model.axis[b]))
    return wheel


def end_effector_mesh() -> trimesh.Trimesh:
    palm = trimesh.creation.box(extents=[0.16, 0.05, 0.04])
    palm.apply_translation([0, 0, -0.06])
    fingers = []
    for s in (-1, 1):
        f = trimesh.creation.box(extents=[0.025, 0.04, 0.09])
        f.apply_translation([s * 0.07, 0, -0.005])
        fingers.append(f)
    return trimesh.util.concatenate([palm, *fingers])


def target_mesh() -> trimesh.Trimesh:
    """Target satellite; its grasp fixture (a handle bar) is at the origin, the body along +x."""
    body = trimesh.creation.box(extents=[0.8, 0.8, 0.8])
    body.apply_translation([0.55, 0, 0])
    panels = []
    for s in (-1, 1):
        p = trimesh.creation.box(extents=[0.5, 1.1, 0.02])
        p.apply_translation([0.55, s * 1.0, 0.0])
        panels.append(p)
    handle = trimesh.creation.cylinder(radius=0.025, height=0.3, sections=16)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    posts = []
    for s in (-1, 1):
        post = trimesh.creation.box(extents=[0.15, 0.03, 0.03])
        post.apply_translation([0.075, s * 0.13, 0])
        posts.append(post)
    return trimesh.util.concatenate([body, *panels, handle, *posts])


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    model = ChaserModel.from_urdf()
    meshes = {"base.stl": base_mesh(model), "end_effector.stl": end_effector_mesh(),
              "target.stl": target_mesh()}  # fmt: skip
    for b in model.arm_bodies:
        meshes[f"{model.body_names[b]}.stl"] = link_mesh(model, b)
    for b in model.wheel_bodies:
        meshes[f"{model.body_names[b]}.stl"] = wheel_mesh(model, b)
    for name, mesh in meshes.items():
        mesh.export(OUT / name)
        print(f"{name}: {len(mesh.faces)} faces, extents {np.round(mesh.extents, 3).tolist()} m")


if __name__ == "__main__":
    main()
