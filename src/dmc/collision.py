"""Which bodies must stay apart, and their signed distances: pure functions of (model, state).

The pairs are chosen once, when a :class:`CollisionModel` is built from the chaser model and a
target body:

* **base**: every arm link and the end effector against the base, except ``link1`` (it is
  mounted on the base);
* **self**: arm links that are not adjacent (``link7`` and the end effector, fixed to it, are one
  rigid body);
* **target**: every arm link and the end effector against every part of the target, except
  that the grasping links (``link7``, ``end_effector``) may touch the grasp fixture
  (:mod:`dmc.target`).

Distances are signed (negative when two shapes overlap), in metres, between the primitives of
:mod:`dmc.geometry` (cylinders read as capsules). The chaser is placed as DMC moves it: base
attitude fixed, base translating so that the centre of mass stays at r_g(t_0).

Two models of the same shapes:

* the **exact** one (``chains=False``): capsules and boxes as the URDF gives them; the dense
  check after every solve and the reported clearances use it;
* the **optimizer's** one (``chains=True``): every capsule of the arm is covered by a chain of
  spheres whose union encloses it (radius inflated by at most ``CHAIN_INFLATION``). A sphere's
  distance to a box or to a capsule is continuously differentiable; a capsule's distance to a
  box face it lies parallel to is not (the closest point jumps from one end to the other),
  which stalls gradient-based solvers exactly where the clearance is active. The chain keeps
  the clearance for the capsule it covers, so the optimizer is conservative by at most the
  inflation.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from dmc import _distance_kernels, _helper_thread
from dmc.errors import ModelError
from dmc.geometry import Primitive, box_signed_distance
from dmc.model import EE_LINK, ROOT_LINK, ChaserModel
from dmc.momentum import kernel_constants
from dmc.target import GRASPING_LINKS, TargetBody

Array = NDArray
TARGET_FRAME = 8  # kernel frame index of the target (0 base, 1..7 arm links)
CHAIN_INFLATION = 0.002  # [m] how much a sphere chain may stand out of the capsule it covers
#: every ANCHOR_STRIDE-th sample of a motion, every pair is evaluated when screening what comes
#: near (``distances_below``, ``items_near``); between them only what the motion could bring near
ANCHOR_STRIDE = 10
GROUPS = ("base", "self", "target")
SHARED_ITEMS = 1024  # items of sphere_distances from which half go to the helper thread


@dataclass(frozen=True, eq=False)
class CollisionModel:
    """The chaser's and the target's primitives in the kernels' flat form, and the pairs.

    Attributes:
        cap_body: (C,) kernel frame of each capsule (0 base, 1..7 link1..7, 8 target).
        cap_a, cap_b: (C, 3) [m] end points of each capsule's axis in that frame.
        cap_r: (C,) [m] radii.
        box_body: (K,) frame of each box; box_R (K, 3, 3), box_c (K, 3) [m] its pose there;
            box_h: (K, 3) [m] half extents.
        cap_owner, box_owner: (C,), (K,) the body each primitive belongs to (link names,
            ``end_effector``, or ``target``); cap_part, box_part: the primitive names.
        pair_kind: (P,) 0 capsule-capsule, 1 capsule-box; pair_i: (P,) capsule index;
            pair_j: (P,) capsule or box index.
        pair_bodies: (P,) the two body names of each pair; pair_parts: (P,) the two part names.
        pair_group: (P,) "base", "self" or "target".
        pair_parent: (P,) the pair of the exact model each pair stands for (a sphere of a
            chain stands for the capsule it covers; in the exact model, the pair itself).
        ee_inner_radius: [m] the least distance from the grasp point to the surface of the end
            effector's own shapes (how close the grasp point itself can get to anything).
    """

    cap_body: NDArray[np.int64]
    cap_a: NDArray[np.floating]
    cap_b: NDArray[np.floating]
    cap_r: NDArray[np.floating]
    box_body: NDArray[np.int64]
    box_R: NDArray[np.floating]
    box_c: NDArray[np.floating]
    box_h: NDArray[np.floating]
    cap_owner: tuple[str, ...]
    box_owner: tuple[str, ...]
    cap_part: tuple[str, ...]
    box_part: tuple[str, ...]
    pair_kind: NDArray[np.int64]
    pair_i: NDArray[np.int64]
    pair_j: NDArray[np.int64]
    pair_bodies: tuple[tuple[str, str], ...]
    pair_parts: tuple[tuple[str, str], ...]
    pair_group: tuple[str, ...]
    pair_parent: NDArray[np.int64]
    ee_inner_radius: float

    @property
    def n_pairs(self) -> int:
        return len(self.pair_kind)

    def group_index(self, group: str) -> NDArray[np.int64]:
        """Indices of the pairs of one group ("base", "self", "target")."""
        return np.flatnonzero(np.asarray(self.pair_group) == group)


def collision_model(
    model: ChaserModel, target_body: TargetBody, chains: bool = False
) -> CollisionModel:
    """The pairs of the module docstring for this chaser and target body (cached); with
    ``chains`` the optimizer's model (arm capsules covered by sphere chains)."""
    return _collision_model(model, target_body, chains)


def sphere_chain(prim: Primitive, inflation: float = CHAIN_INFLATION) -> list[Primitive]:
    """Spheres, evenly spaced on a capsule's axis, whose union encloses the capsule: with
    spacing δ the radius sqrt(r² + (δ/2)²) covers every point within r of the axis."""
    a, b = prim.segment()
    r, L = prim.radius, float(np.linalg.norm(b - a))
    if L == 0.0:
        return [prim]
    step = 2.0 * np.sqrt((r + inflation) ** 2 - r**2)
    n = int(np.ceil(L / step)) + 1
    R = float(np.sqrt(r**2 + (L / (n - 1) / 2) ** 2))
    return [
        Primitive("sphere", prim.R, a + (b - a) * k / (n - 1), (R,), prim.name) for k in range(n)
    ]


@lru_cache(maxsize=16)
def _collision_model(model: ChaserModel, target_body: TargetBody, chains: bool) -> CollisionModel:
    arm = list(model.arm_bodies)
    ee = model.ee_body
    for b in [*arm, ee]:
        if not model.collision[b]:
            raise ModelError(f"link {model.body_names[b]!r} has no <collision> element")
        if any(p.is_box for p in model.collision[b]):
            raise ModelError(
                f"link {model.body_names[b]!r}: arm links and the end effector need cylinder or "
                "sphere collision shapes (a box is only supported on the base)"
            )
    if not model.collision[0]:
        raise ModelError(f"link {ROOT_LINK!r} has no <collision> element")
    # shapes: (kernel frame, rigid group, owner, primitive in that frame); group 0 the base,
    # 1..7 the arm links (the end effector is fixed to link 7), -1 the target
    base = [(0, 0, ROOT_LINK, p) for p in model.collision[0]]
    links = [
        (k + 1, k + 1, model.body_names[b], p)
        for k, b in enumerate(arm)
        for p in model.collision[b]
    ]
    R_ee, p_ee = model.R_parent_joint[ee], model.p_parent_joint[ee]
    links += [(7, 7, EE_LINK, p.transformed(R_ee, p_ee)) for p in model.collision[ee]]
    target = [(TARGET_FRAME, -1, "target", p) for p in target_body.primitives]
    movers = [(f, g, o, sp) for f, g, o, p in links for sp in sphere_chain(p)] if chains else links
    mover_link = (
        [l for l, (_, _, _, p) in enumerate(links) for _ in sphere_chain(p)]
        if chains
        else list(range(len(links)))
    )
    shapes = base + movers + target + (links if chains else [])
    others = shapes[len(shapes) - len(links) :] if chains else movers
    off_m = len(base)
    off_o = len(shapes) - len(links) if chains else off_m

    caps: list[int] = []
    boxes: list[int] = []
    index: list[int] = []
    for n, (_, _, _, prim) in enumerate(shapes):
        index.append(len(boxes) if prim.is_box else len(caps))
        (boxes if prim.is_box else caps).append(n)

    kinds, pi, pj, bodies, parts, groups = [], [], [], [], [], []
    parent: list[int] = []

    def add(m: int, n: int, group: str) -> None:
        a, b = shapes[m], shapes[n]
        if a[3].is_box:
            a, b, m, n = b, a, n, m
        if a[3].is_box:
            raise ModelError(f"box-box pair {a[3].name}-{b[3].name} is not supported")
        kinds.append(1 if b[3].is_box else 0)
        pi.append(index[m])
        pj.append(index[n])
        bodies.append((a[2], b[2]))
        parts.append((a[3].name, b[3].name))
        groups.append(group)

    # a sphere of link primitive l pairs with the same shapes, in the same order, as l does in
    # the exact model, whose pairs of l start at offset[l]
    offset, prev, per_link = 0, -1, 0
    for m, (_, gm, own_m, _) in enumerate(movers, start=off_m):
        l_m = mover_link[m - off_m]
        if prev >= 0 and l_m != prev:
            offset += per_link
        prev = l_m
        first = len(kinds)
        if gm >= 2:
            for n in range(len(base)):
                add(m, n, "base")
        for n, (_, gn, _, _) in enumerate(others, start=off_o):
            if gn >= gm + 2:
                add(m, n, "self")
        for n, (_, _, _, prim_n) in enumerate(target, start=off_m + len(movers)):
            if not (own_m in GRASPING_LINKS and target_body.is_fixture(prim_n)):
                add(m, n, "target")
        per_link = len(kinds) - first
        parent.extend(range(offset, offset + per_link))

    def arr(rows, shape):
        return np.ascontiguousarray(np.array(rows, dtype=float).reshape(shape))

    cap_seg = [shapes[n][3].segment() for n in caps]
    ee_caps = [p for _, _, o, p in links if o == EE_LINK]
    inner = min(p.radius - _point_segment_distance(p_ee, *p.segment()) for p in ee_caps)
    return CollisionModel(
        cap_body=np.array([shapes[n][0] for n in caps], dtype=np.int64),
        cap_a=arr([s[0] for s in cap_seg], (-1, 3)),
        cap_b=arr([s[1] for s in cap_seg], (-1, 3)),
        cap_r=np.array([shapes[n][3].radius for n in caps]),
        box_body=np.array([shapes[n][0] for n in boxes], dtype=np.int64),
        box_R=arr([shapes[n][3].R for n in boxes], (-1, 3, 3)),
        box_c=arr([shapes[n][3].p for n in boxes], (-1, 3)),
        box_h=arr([shapes[n][3].half_extents for n in boxes], (-1, 3)),
        cap_owner=tuple(shapes[n][2] for n in caps),
        box_owner=tuple(shapes[n][2] for n in boxes),
        cap_part=tuple(shapes[n][3].name for n in caps),
        box_part=tuple(shapes[n][3].name for n in boxes),
        pair_kind=np.array(kinds, dtype=np.int64),
        pair_i=np.array(pi, dtype=np.int64),
        pair_j=np.array(pj, dtype=np.int64),
        pair_bodies=tuple(bodies),
        pair_parts=tuple(parts),
        pair_group=tuple(groups),
        pair_parent=np.array(parent, dtype=np.int64),
        ee_inner_radius=max(0.0, float(inner)),
    )


def _point_segment_distance(x: Array, a: Array, b: Array) -> float:
    d = b - a
    s = float(np.clip((x - a) @ d / max(float(d @ d), 1e-300), 0.0, 1.0))
    return float(np.linalg.norm(x - (a + s * d)))


def signed_distances(
    cm: CollisionModel,
    model: ChaserModel,
    q_arm: Array,
    R_inertial_target: Array,
    p_inertial_target: Array,
    r_g0: Array,
    pairs: Array | None = None,
) -> Array:
    """Signed distance [m] of each pair at arm angles ``q_arm`` (..., 7) [rad].

    Args:
        R_inertial_target, p_inertial_target: target pose, (3, 3) and (3,) [m], or one per
            configuration ((..., 3, 3), (..., 3)).
        r_g0: (3,) [m] the chaser's centre of mass (it stays put under DMC).
        pairs: indices of the pairs to evaluate (default all).
    Returns:
        (..., P) [m]; complex when ``q_arm`` is (complex-step derivatives).
    """
    q_arm = np.asarray(q_arm)
    batch = q_arm.shape[:-1]
    dtype = np.complex128 if np.iscomplexobj(q_arm) else np.float64
    Q = np.ascontiguousarray(q_arm.reshape(-1, 7), dtype=dtype)
    M = Q.shape[0]
    tR = np.ascontiguousarray(
        np.broadcast_to(R_inertial_target, (*batch, 3, 3)).reshape(M, 3, 3), dtype=float
    )
    tp = np.ascontiguousarray(
        np.broadcast_to(p_inertial_target, (*batch, 3)).reshape(M, 3), dtype=float
    )
    sel = np.arange(cm.n_pairs) if pairs is None else np.asarray(pairs, dtype=np.int64)
    D = _distance_kernels.clearances(
        Q, tR, tp, np.asarray(r_g0, dtype=float), *_shapes(cm, model, sel)
    )
    return D.reshape(*batch, len(sel))


def distances_below(
    cm: CollisionModel,
    model: ChaserModel,
    q_arm: Array,
    R_inertial_target: Array,
    p_inertial_target: Array,
    r_g0: Array,
    threshold: float,
    stride: int = ANCHOR_STRIDE,
) -> Array:
    """:func:`signed_distances` (N, P) [m] along a motion (arm angles (N, 7) [rad], target
    poses (N, 3, 3), (N, 3) [m]) wherever a distance may be below ``threshold`` [m], and +inf
    where it is sure not to be: every pair at every ``stride``-th sample and the last, and
    between those only the pairs that the motion since the nearest of them could have brought
    down to the threshold (``_distance_kernels.clearances_below``; the bound of
    :func:`dense_least_clearance`). For picking what comes near, at a fraction of the cost."""
    motion = _motion(cm, model, q_arm, R_inertial_target, p_inertial_target, r_g0)
    return _distance_kernels.clearances_below(  # type: ignore[call-arg]  # numba's stub
        *motion, int(stride), frame_radii(cm), float(threshold)
    )


def items_near(
    chains: CollisionModel,
    exact: CollisionModel,
    model: ChaserModel,
    q_arm: Array,
    R_inertial_target: Array,
    p_inertial_target: Array,
    r_g0: Array,
    threshold: float,
    widen: int,
    taken: Array | None = None,
) -> Array:
    """(K, 2) sorted (configuration, pair) items of the sphere-chain model ``chains`` whose
    distance is below ``threshold`` [m] at a configuration within ``widen`` of theirs (the
    first configuration excepted) along a motion (arm angles (N, 7) [rad], target poses (N, 3,
    3), (N, 3) [m]), leaving out the items ``taken`` (I, 2) (configuration, pair), if given.
    The exact model ``exact``, of
    which ``chains`` covers the capsules, picks the pairs worth a sphere distance
    (``_distance_kernels.near_items``)."""
    motion = _motion(exact, model, q_arm, R_inertial_target, p_inertial_target, r_g0)
    chain_shapes = _shapes(chains, model)[1]
    order = np.argsort(chains.pair_parent, kind="stable")
    ptr = np.zeros(exact.n_pairs + 1, dtype=np.int64)
    np.cumsum(np.bincount(chains.pair_parent, minlength=exact.n_pairs), out=ptr[1:])
    mask = np.zeros((len(motion[0]), chains.n_pairs), dtype=bool)
    if taken is not None and len(taken):
        mask[taken[:, 0], taken[:, 1]] = True
    return _distance_kernels.near_items(  # type: ignore[call-arg]  # numba's stub
        *motion, ANCHOR_STRIDE, frame_radii(exact), chain_shapes, ptr, order.astype(np.int64),
        float(threshold), CHAIN_INFLATION, int(widen), mask,
    )  # fmt: skip


def _motion(
    cm: CollisionModel, model: ChaserModel, q_arm: Array, R_t: Array, p_t: Array, r_g0: Array
) -> tuple:
    """The motion kernels' first arguments: (Q (N, 7), target poses (N, 3, 3), (N, 3), r_g0,
    the arm's constants, the shapes), real and contiguous."""
    f = np.ascontiguousarray
    arm, shapes = _shapes(cm, model)
    return (
        f(q_arm, dtype=float), f(R_t, dtype=float), f(p_t, dtype=float),
        np.asarray(r_g0, dtype=float), arm, shapes,
    )  # fmt: skip


def _shapes(cm: CollisionModel, model: ChaserModel, sel: Array | None = None) -> tuple:
    """The kernels' (arm constants, shapes and pairs) tuples (``sel``: a subset of the pairs)."""
    k = kernel_constants(model)

    def pick(a: Array) -> Array:
        return a if sel is None else np.ascontiguousarray(a[sel])

    shapes = (cm.cap_body, cm.cap_a, cm.cap_b, cm.cap_r, cm.box_body, cm.box_R, cm.box_c, cm.box_h)
    pairs = (pick(cm.pair_kind), pick(cm.pair_i), pick(cm.pair_j))
    return (*k[1:6], k[8], float(k[9])), (*shapes, *pairs)


def sphere_distances(
    cm: CollisionModel,
    model: ChaserModel,
    q_arm: Array,
    items: Array,
    R_inertial_target: Array,
    p_inertial_target: Array,
    r_g0: Array,
    gradient: bool = True,
) -> tuple[Array, Array | None]:
    """Distances and their exact gradients for chosen (configuration, pair) items of a
    sphere-chain model (``collision_model(..., chains=True)``).

    Args:
        q_arm: (M, 7) [rad] arm configurations.
        items: (I, 2) int rows (configuration index, pair index), sorted by configuration.
        R_inertial_target, p_inertial_target: (3, 3), (3,) [m] target pose, or (M, 3, 3),
            (M, 3) one per configuration.
        r_g0: (3,) [m] the chaser's centre of mass.
        gradient: whether to compute G.
    Returns:
        D (I,) [m] signed distances; G (I, 7) [m/rad] their derivatives by the arm angles
        (None without ``gradient``).
    """
    Q = np.ascontiguousarray(q_arm, dtype=float)
    M = Q.shape[0]
    tR = np.ascontiguousarray(np.broadcast_to(R_inertial_target, (M, 3, 3)), dtype=float)
    tp = np.ascontiguousarray(np.broadcast_to(p_inertial_target, (M, 3)), dtype=float)
    items = np.asarray(items, dtype=np.int64).reshape(-1, 2)
    fixed = (tR, tp, np.asarray(r_g0, dtype=float), *_shapes(cm, model), bool(gradient))

    def part(lo: int, hi: int) -> tuple[Array, Array]:
        return _distance_kernels.sphere_clearances(  # type: ignore[call-arg]  # numba's stub
            Q, np.ascontiguousarray(items[lo:hi, 0]), np.ascontiguousarray(items[lo:hi, 1]),
            *fixed,
        )  # fmt: skip

    n = len(items)
    if n < SHARED_ITEMS:
        D, G = part(0, n)
    else:  # the items are independent: a share of them on the helper thread
        (D1, G1), (D2, G2) = _helper_thread.split(
            "clearances with gradients" if gradient else "clearances", n, part
        )
        D, G = np.concatenate([D1, D2]), np.vstack([G1, G2])
    return D, G if gradient else None


class Clearance(NamedTuple):
    """The least clearance of a motion.

    Attributes:
        min_m: [m] least signed distance over every pair and time.
        pair: the two body names; parts: the two primitive names.
        t_s: [s] when.
        at_anchors: (K,) [m] the least distance over every pair at each ``stride``-th time,
            when :func:`dense_least_clearance` computed it (else None).
    """

    min_m: float
    pair: tuple[str, str]
    parts: tuple[str, str]
    t_s: float
    at_anchors: Array | None = None


def least_clearance(cm: CollisionModel, t: Array, D: Array) -> Clearance:
    """Summarise distances D (N, P) [m] at times t (N,) [s]."""
    n, p = np.unravel_index(int(np.argmin(D)), D.shape)
    return Clearance(float(D[n, p]), cm.pair_bodies[p], cm.pair_parts[p], float(t[n]))


def frame_radii(cm: CollisionModel) -> Array:
    """(9,) [m] per kernel frame (0 base, 1..7 links, 8 target): the farthest point of its
    primitives from the frame's origin (capsule end + radius, box centre + half diagonal)."""
    rho = np.zeros(9)
    for c in range(len(cm.cap_body)):
        r = max(np.linalg.norm(cm.cap_a[c]), np.linalg.norm(cm.cap_b[c])) + cm.cap_r[c]
        rho[cm.cap_body[c]] = max(rho[cm.cap_body[c]], r)
    for k in range(len(cm.box_body)):
        r = np.linalg.norm(cm.box_c[k]) + np.linalg.norm(cm.box_h[k])
        rho[cm.box_body[k]] = max(rho[cm.box_body[k]], r)
    return rho


def dense_least_clearance(
    cm: CollisionModel,
    model: ChaserModel,
    t: Array,
    q_arm: Array,
    R_inertial_target: Array,
    p_inertial_target: Array,
    r_g0: Array,
    stride: int,
) -> Clearance:
    """:func:`least_clearance` of :func:`signed_distances` at times t (N,) [s] (arm angles
    (N, 7) [rad], target poses (N, 3, 3), (N, 3) [m]), computed only where the minimum can be:
    every pair at every ``stride``-th sample, and between those only the pairs that the
    motion since the nearest of them could have brought down to the least distance found
    (``_distance_kernels.least_clearance_dense``; the same value, far fewer evaluations)."""
    if (len(q_arm) - 1) % stride:
        raise ValueError(f"{len(q_arm)} samples are not a whole number of intervals of {stride}")
    motion = _motion(cm, model, q_arm, R_inertial_target, p_inertial_target, r_g0)
    d, p, n, at_anchors = _distance_kernels.least_clearance_dense(  # type: ignore[call-arg]
        *motion, stride, frame_radii(cm)
    )  # numba's stub counts no arguments
    return Clearance(float(d), cm.pair_bodies[p], cm.pair_parts[p], float(t[n]), at_anchors)


def clearance_by(cm: CollisionModel, D: Array, key: str = "group") -> dict[str, Array]:
    """Least distance (..., ) [m] over the pairs of each group ("base", "self", "target") or,
    with ``key="body"``, over the pairs each body takes part in; D is (..., P)."""
    out: dict[str, Array] = {}
    if key == "group":
        for g in GROUPS:
            idx = cm.group_index(g)
            if len(idx):
                out[g] = D[..., idx].min(axis=-1)
        return out
    names = sorted({n for pair in cm.pair_bodies for n in pair})
    for name in names:
        sel = [k for k, pair in enumerate(cm.pair_bodies) if name in pair]
        out[name] = D[..., sel].min(axis=-1)
    return out


def trajectory_distances(
    model: ChaserModel, scenario: Any, q_arm: Array, t: Array | None = None
) -> Array:
    """Exact signed distances (N, P) of every pair along arm angles q_arm (N, 7) at times t
    (N,) [s] (default: uniform from 0 to t_f) planned for ``scenario`` (its target body, grasp
    point and spin; the centre of mass at its t = 0 value)."""
    from dmc.capture import target_motion
    from dmc.momentum import dmc_kinematics

    cm = collision_model(model, scenario.target_body)
    q_arm = np.asarray(q_arm)
    t = np.linspace(0.0, scenario.t_f, len(q_arm)) if t is None else np.asarray(t, dtype=float)
    R_t, p_t = target_motion(scenario).poses(t)
    r_g0 = dmc_kinematics(model, q_arm[0]).r_g_rel
    return signed_distances(cm, model, q_arm, R_t, p_t, r_g0)


def depth_in_base(model: ChaserModel, point: Array) -> float:
    """Signed distance [m] of a point (3,) in the base frame to the base's collision shapes
    (< 0 inside the chaser's body)."""
    best = np.inf
    x = np.asarray(point, dtype=float)
    for prim in model.collision[0]:
        local = prim.R.T @ (x - prim.p)
        if prim.is_box:
            d = float(box_signed_distance(local, prim.half_extents))
        else:
            a, b = prim.segment()
            d = _point_segment_distance(x, a, b) - prim.radius
        best = min(best, d)
    return best
