"""The target satellite: its body as collision primitives and where it sits.

The target frame has its origin at the grasp point (the middle of the handle bar) and its
x axis pointing away from the chaser (horizontally, radially from the chaser's z axis through
the grasp point); z is the inertial z. The body, its two solar panels and the grasp fixture
(the handle bar and the two posts that hold it) are primitives in that frame. The same
primitives are what the planner avoids, what the dashboard draws and what
``assets/make_meshes.py`` turns into ``assets/meshes/target.stl``.

The grasp fixture is the approach corridor's end: the gripper (``end_effector``) and the last
link (``link7``) close on it, so they may touch the fixture; they keep the clearance from the
rest of the target, and every other link keeps it from the whole target (see docs/model.md).
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dmc.errors import InputError
from dmc.geometry import Primitive
from dmc.rotations import rpy_to_matrix

#: Links that may touch the grasp fixture (they close on it at t_f).
GRASPING_LINKS = ("link7", "end_effector")


def _prim(kind: str, size: tuple, xyz: tuple, rpy: tuple, name: str) -> Primitive:
    return Primitive(kind, rpy_to_matrix(np.asarray(rpy)), np.asarray(xyz, float), size, name)


@dataclass(frozen=True, eq=False)
class TargetBody:
    """The target satellite's shape in the target frame.

    Attributes:
        primitives: the parts, each a :class:`~dmc.geometry.Primitive` (poses in the target frame).
        fixture: names of the parts that form the grasp fixture.
    """

    primitives: tuple[Primitive, ...]
    fixture: tuple[str, ...]

    @functools.cached_property
    def _key(self) -> str:  # once per body: the planner's caches hash it on every request
        return json.dumps(self.to_list(), sort_keys=True)

    def __eq__(self, other: object) -> bool:  # by value: two scenarios with the same body agree
        return isinstance(other, TargetBody) and self._key == other._key

    def __hash__(self) -> int:
        return hash(self._key)

    def is_fixture(self, p: Primitive) -> bool:
        return p.name in self.fixture

    def to_list(self) -> list[dict[str, Any]]:
        """The sidecar's ``target_body`` (contract): one object per primitive."""
        return [dict(p.to_dict(), fixture=self.is_fixture(p)) for p in self.primitives]

    @classmethod
    def from_list(cls, items: Any) -> TargetBody:
        """Inverse of :meth:`to_list`; raises :class:`InputError` naming the bad entry."""
        if not isinstance(items, list | tuple) or not items:
            raise InputError(
                "target_body", f"expected a non-empty list of primitives, got {items!r}"
            )
        prims, fixture = [], []
        for i, d in enumerate(items):
            p = Primitive.from_dict(d, f"target_body[{i}]")
            if not p.name:
                p = Primitive(p.kind, p.R, p.p, p.size, f"part{i}")
            prims.append(p)
            fx = d.get("fixture", False)
            if not isinstance(fx, bool):
                raise InputError(f"target_body[{i}]", f"fixture must be true or false, got {fx!r}")
            if fx:
                fixture.append(p.name)
        names = [p.name for p in prims]
        if len(set(names)) != len(names):
            raise InputError("target_body", f"part names must be unique, got {names}")
        return cls(tuple(prims), tuple(fixture))


def _default_body() -> TargetBody:
    h = math.pi / 2
    return TargetBody(
        (
            _prim("box", (0.8, 0.8, 0.8), (0.55, 0.0, 0.0), (0, 0, 0), "bus"),
            _prim("box", (0.5, 1.1, 0.02), (0.55, 1.0, 0.0), (0, 0, 0), "panel_left"),
            _prim("box", (0.5, 1.1, 0.02), (0.55, -1.0, 0.0), (0, 0, 0), "panel_right"),
            _prim("cylinder", (0.025, 0.3), (0.0, 0.0, 0.0), (h, 0, 0), "handle"),
            _prim("cylinder", (0.018, 0.15), (0.075, 0.13, 0.0), (0, h, 0), "post_left"),
            _prim("cylinder", (0.018, 0.15), (0.075, -0.13, 0.0), (0, h, 0), "post_right"),
        ),
        ("handle", "post_left", "post_right"),
    )


#: The body, panels and handle the dashboard has always drawn.
DEFAULT_TARGET_BODY = _default_body()


def target_pose(grasp_point: NDArray) -> tuple[NDArray[np.floating], NDArray[np.floating]]:
    """(R_inertial_target (3, 3), p_inertial_target (3,) [m]) for a grasp point (3,) [m]:
    origin at the grasp point, x pointing away from the chaser's z axis."""
    g = np.asarray(grasp_point, dtype=float)
    yaw = math.atan2(g[1], g[0]) if abs(g[0]) + abs(g[1]) > 1e-12 else 0.0
    return rpy_to_matrix(np.array([0.0, 0.0, yaw])), g.copy()
