"""Where the optimizer starts: the reaching configuration the guess heads to (kept clear of
the bodies), and the joint paths expressed in each case's variables: the straight joint path,
the flyable C1 plan's path (a detour C3 and C4 follow exactly), and the corridor that meets a
spinning target along its handle's approach axis."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from dmc.capture import FIXTURE_APPROACH_AXIS
from dmc.collision import CHAIN_INFLATION, sphere_distances
from dmc.dmc_maps import wheel_rates_from_arm
from dmc.errors import InfeasiblePlanError
from dmc.momentum import dmc_kinematics
from dmc.planner.acceptance import CLEARANCE_TOL, how_near
from dmc.planner.guess import (
    Reach,
    clear_reach_configuration,
    clearest_reach,
    isolated_reaches,
    smooth_step,
    track_path,
)

if TYPE_CHECKING:
    from dmc.planner.problem import Problem

Array = NDArray
GUESS_MARGIN_M = 0.02  # [m] the guess's reaching configuration keeps clearance + this
#: a spinning target is met along its fixture's approach axis: the guess follows the axis,
#: turning with the target, from CORRIDOR_BACK_M back, over the last CORRIDOR_FRACTION of t_f
#: or while the target turns CORRIDOR_TURN_RAD, whichever is shorter (a grasp point near the
#: edge of the workspace is within reach only near t_f)
CORRIDOR_FRACTION = 0.3
CORRIDOR_TURN_RAD = np.radians(15.0)
CORRIDOR_BACK_M = 0.25
#: the clear reach is searched from the plain inverse kinematics and this many spread-out starts
REACH_STARTS = 8


def clear_reach(prob: Problem) -> None:
    """Replace the guess's reaching configuration by one that keeps the clearance (with some
    room to spare if it can), when there is one. The search runs on the optimizer's sphere
    chains, which stand out of the capsules they cover by up to CHAIN_INFLATION: where none
    keeps the clearance on them, it searches again with that much less, and if it finds a
    configuration there, the problem keeps the clearance on the exact shapes only from the
    start (its spheres' margin lowered by CHAIN_INFLATION, as ``plan``'s fallback of that name
    does, and the dense check on the exact shapes decides): the spheres' own margin is then
    out of reach at the grasp point, so a run on it could only fail (``TIGHT_REACH``). Each
    search's last start is the configuration that keeps the bodies furthest apart near the
    plain reach (:func:`~dmc.planner.guess.clearest_reach`, found once); where nothing is
    found, the clearer of it and the plain reach is kept as ``Problem.q_clearest``."""
    s, model = prob.scenario, prob.model
    joints = _reach_joints(prob)
    at = _chain_distances(prob)
    q0 = np.asarray(s.q0_arm, dtype=float)
    # a spinning target is met along its fixture's axis even when that is not required
    aligned = (s.match_orientation or prob.motion.spinning) and len(joints) >= 5
    axis = prob.motion.desired_axis if aligned else None
    margins = (s.clearance + GUESS_MARGIN_M, s.clearance)
    target = np.asarray(s.target)
    ok = same_side(prob)
    q_plain = prob.q_reach
    clearest: list[Array | None] = []  # found once, for every search that needs it

    def clearest_start() -> Array | None:
        if not clearest:
            required = prob.motion.desired_axis if s.match_orientation else None
            clearest.append(clearest_reach(model, q0, target, joints, at, q_plain, required))
        return clearest[0]

    def search(margins: tuple[float, ...], starts: int = REACH_STARTS) -> Reach | None:
        kw: dict = dict(admissible=ok, last_start=clearest_start)
        clear = clear_reach_configuration(
            model, q0, target, joints, at, margins, starts, axis=axis, **kw
        )
        if clear is None and axis is not None and not s.match_orientation:
            clear = clear_reach_configuration(model, q0, target, joints, at, margins, starts, **kw)
        return clear

    clear = search(margins)
    if clear is None:  # none on the spheres: one on the exact shapes, near the plain reach?
        # (from the plain reach only: the spread-out starts were tried on the spheres, and
        # where this first try fails they fail too, at ~50 ms each)
        clear = search((s.clearance - CHAIN_INFLATION,), starts=0)
        if clear is not None:
            prob.keep_clear_on_exact_shapes()
    if clear is not None:
        prob.q_reach = clear.q_arm
        return
    # the optimizer starts from the plain reach and tries its best; the clearer of the two is
    # kept for the answer if it finds no plan
    found = [q for q in (q_plain, clearest_start()) if q is not None]
    least = [float(prob.distances(q, s.t_f)[0].min()) for q in found]
    prob.q_clearest = found[int(np.argmax(least))]


def _reach_joints(prob: Problem) -> tuple[int, ...]:
    """The joints a reaching configuration of ``prob`` may move (C3: its three pivots)."""
    if prob.pivots is not None:
        return prob.pivots
    return tuple(j for j in range(7) if j not in prob.frozen)


def _chain_distances(prob: Problem) -> Callable[[Array, Array | None], tuple[Array, Array]]:
    """(q, pairs) -> the signed distances (P,) [m] of the sphere-chain pairs ``pairs`` (None:
    all) at arm angles q (7,) at t_f, and their gradients (P, 7) [m/rad] (the last call kept:
    SLSQP asks for the values and then the Jacobian at the same q)."""
    model, chains = prob.model, prob.chains
    R_t, p_t, r_g0 = prob.target_R, prob.target_p, prob.r_g0
    all_pairs = np.column_stack([np.zeros(chains.n_pairs, np.int64), np.arange(chains.n_pairs)])
    last: dict[tuple[bytes, bytes | None], tuple[Array, Array]] = {}

    def at(q: Array, pairs: Array | None) -> tuple[Array, Array]:
        key = (np.asarray(q, dtype=float).tobytes(), None if pairs is None else pairs.tobytes())
        if key not in last:
            items = all_pairs if pairs is None else all_pairs[pairs]
            D, G = sphere_distances(chains, model, q[None], items, R_t, p_t, r_g0)
            assert G is not None  # asked for
            last.clear()
            last[key] = (D, G)
        return last[key]

    return at


def blocked_reach(prob: Problem) -> str:
    """Why ``prob``'s search found no reaching configuration that keeps the clearance
    (``Problem.q_clearest`` set), for a "no plan" answer: which bodies come how near each other
    at t_f (on the exact shapes) in the clearest reaching configuration it found."""
    s = prob.scenario
    assert prob.q_clearest is not None
    D = prob.distances(prob.q_clearest, s.t_f)[0]
    k = int(np.argmin(D))
    a, b = prob.collision.pair_bodies[k]
    how = how_near(float(D[k]))
    return (
        f"no arm configuration that reaches the grasp point and keeps the clearance was found "
        f"(searched from {REACH_STARTS + 1} starts): in the clearest one found, {a} and {b} {how} "
        f"(clearance {s.clearance:g} m); move the grasp point or lower the clearance"
    )


#: C3: a reaching configuration's basic-solution determinant, relative to t_0, must exceed this
SIDE_MARGIN = 0.01


def same_side(prob: Problem) -> Callable[[Array], bool] | None:
    """C3: a test that arm angles (7,) lie on the start's side of the basic solution's
    singular configurations (``Problem.basic_det_ratio`` positive, not near 0);
    None for the other cases."""
    if prob.pivots is None:
        return None

    def ok(q: Array) -> bool:
        return float(prob.basic_det_ratio(dmc_kinematics(prob.model, q).Ht_bm)) > SIDE_MARGIN

    return ok


def check_reach_side(prob: Problem) -> None:
    """C3: refuse before solving when the configuration the guess heads to lies across a
    singular configuration of the basic solution and no other one that reaches the grasp
    point (three joints: elbow up or down, isolated) lies on the start's side; else head for
    one that does."""
    ok = same_side(prob)
    if ok is None or ok(prob.q_reach):
        return
    s, joints = prob.scenario, prob.pivots
    assert joints is not None

    def no_distances(q: Array, pairs: Array | None) -> tuple[Array, Array]:
        n = 1 if pairs is None else len(pairs)
        return np.full(n, np.inf), np.zeros((n, 7))

    other = clear_reach_configuration(
        prob.model, np.asarray(s.q0_arm, dtype=float), np.asarray(s.target), joints,
        no_distances, (0.0,), admissible=ok,
    )  # fmt: skip
    if other is not None:
        prob.q_reach = other.q_arm
        return
    moving = [j + 1 for j in joints]
    raise InfeasiblePlanError(
        "singularity",
        float("nan"),  # refused before solving
        f"C3 moves only joints {moving}, and every configuration of theirs found to reach the "
        f"grasp point (from 9 starts: they are isolated, elbow up or down) lies across a "
        f"singular configuration of eq. (3)'s basic solution from the start (the determinant "
        f"of their columns of H̃_bm changes sign on the way, where the joints would turn "
        f"without bound): use C1, C2 or C4, or move the grasp point",
    )


def check_clear_grasp(prob: Problem) -> None:
    """C3: refuse before solving when none of the configurations of its three joints that reach
    the grasp point (isolated: elbow up or down; the motion must end at one of them) keeps the
    clearance there at t_f, measured on the exact shapes, as the plan's check measures it; else,
    if the guess's configuration does not keep it, head for the clearest one that does."""
    s, joints = prob.scenario, prob.pivots
    if joints is None or not s.avoid_collisions:
        return
    need = s.clearance - CLEARANCE_TOL
    if prob.distances(prob.q_reach, s.t_f).min() >= need:
        return
    found = isolated_reaches(
        prob.model, np.asarray(s.q0_arm, dtype=float), np.asarray(s.target), joints,
        admissible=same_side(prob),
    )  # fmt: skip
    if not found:
        return  # the reach and the singularity are checked elsewhere
    D = [prob.distances(q, s.t_f) for q in found]
    least = [float(d.min()) for d in D]
    k = int(np.argmax(least))
    if least[k] >= need:
        prob.q_reach = found[k]
        return
    a, b = prob.collision.pair_bodies[int(np.argmin(D[k]))]
    moving = [j + 1 for j in joints]
    how = how_near(least[k])
    raise InfeasiblePlanError(
        "collision",
        s.clearance - least[k],
        f"C3 moves only joints {moving}, and in every configuration of theirs found to reach "
        f"the grasp point ({len(found)} from 9 starts: they are isolated, elbow up or down) "
        f"bodies break the clearance at t = {s.t_f:g} s: at best {a} and {b} {how} (clearance "
        f"{s.clearance:g} m); use C1, C2 or C4, lower the clearance or move the grasp point",
    )


def initial_guess(prob: Problem, path: tuple[Array, Array] | None = None) -> Array:
    """A joint path expressed in the case's variables: arm rates (C1), the wheel rates eq. (4)
    gives for it (C2, C3), and those plus ζ̇ = the path's own rates (C4, which then reproduces
    the path exactly). The path: ``(q, dq)`` on the output samples, or by default the smooth
    rest-to-rest joint path from φ_m(t_0) to the reaching configuration."""
    s = prob.scenario
    t = prob.t
    if path is None:
        step, ds = smooth_step(t / s.t_f)
        delta = prob.q_reach - np.asarray(s.q0_arm)
        q, dq = np.asarray(s.q0_arm) + np.outer(step, delta), np.outer(ds / s.t_f, delta)
    else:
        q, dq = path
    if prob.case == "C1":
        return prob.pack([prob.basis.fit(t, dq)])
    K = dmc_kinematics(prob.model, q)
    u = wheel_rates_from_arm(K.Ht_bm, K.Ht_br, dq)
    blocks = [prob.basis.fit(t, u)]
    if prob.case == "C4":
        blocks.append(prob.basis.fit(t, dq))
    return prob.pack(blocks)


def flyable_path(prob: Problem) -> tuple[Array, Array] | None:
    """The joint path (q, dq) of the C1 plan of the same request, moving only the joints the
    case moves (C3: its three pivots), or None if C1 finds none. C1 plans without integrating
    anything, so this is a cheap, clear, smooth start for the wheel-rate cases: C4 and C3
    follow such a path exactly (C3's basic solution returns the pivots' rates of eq. (4)), C2
    as closely as the pseudoinverse lets it."""
    from dmc.planner.problem import build_problem
    from dmc.planner.solve import solve

    s = prob.scenario
    try:
        sub = build_problem(
            prob.model, s.with_(case="C1"), frozen=_frozen(prob), **prob.same_reach()
        )
        res = solve(sub)
    except InfeasiblePlanError:
        return None
    return res.trajectory.q_arm, res.trajectory.dq_arm


def regridded(source: Problem, x: Array, target: Problem) -> Array:
    """``x``, a solution of ``source``, as an x of ``target``, the same request on another grid:
    each of its rate profiles (B-splines on ``source``'s knots) fit by least squares onto
    ``target``'s knots at ``target``'s output samples. The motion is then the same to within
    that fit (the paper's C2 planned with 8 knots, refit onto 24: 0.1 mm from the grasp point,
    the rows 5e-4 off at most)."""
    t = target.t
    B = source.basis.design(t)[0]
    blocks = source.control_points(source.full(np.asarray(x, dtype=float))[None, :])
    return target.pack([target.basis.fit(t, B @ C[0]) for C in blocks])


def corridor_path(prob: Problem) -> tuple[Array, Array]:
    """A joint path (q, dq) on the output samples that meets a spinning target as a pilot
    would: a smooth joint motion to a point CORRIDOR_BACK_M back along the fixture's approach
    axis shortly before t_f, then along that axis as it turns with the target, the
    gripper pointing along it, to the grasp point at t_f (tracked by differential inverse
    kinematics under DMC; see CORRIDOR_TURN_RAD)."""
    s, model, t = prob.scenario, prob.model, prob.t
    joints = (
        prob.pivots
        if prob.pivots is not None
        else tuple(j for j in range(7) if j not in prob.frozen)
    )
    q0 = np.asarray(s.q0_arm, dtype=float)
    R, p = prob.target_poses(t)
    D = R @ FIXTURE_APPROACH_AXIS  # (N, 3)
    rate = float(np.linalg.norm(prob.motion.spin))
    span = min(CORRIDOR_FRACTION * s.t_f, CORRIDOR_TURN_RAD / rate if rate > 0 else np.inf)
    k_c = min(int(np.searchsorted(t, s.t_f - span)), len(t) - 2)
    tau = np.clip((t - t[k_c]) / (s.t_f - t[k_c]), 0.0, 1.0)
    back = CORRIDOR_BACK_M * (1.0 - smooth_step(tau)[0])
    pos = p - back[:, None] * D
    axes = D if len(joints) >= 5 else None
    # the corridor is tracked backwards from the clear reaching configuration at t_f, so the
    # two phases meet on its branch of the inverse kinematics
    back_axes = None if axes is None else axes[k_c:][::-1]
    q = np.empty((len(t), 7))
    q[k_c:] = track_path(model, prob.q_reach, q0, pos[k_c:][::-1], back_axes, joints)[::-1]
    step, _ = smooth_step(np.clip(t[: k_c + 1] / t[k_c], 0.0, 1.0))
    q[: k_c + 1] = q0 + np.outer(step, q[k_c] - q0)
    return q, np.asarray(np.gradient(q, t, axis=0))


def _frozen(prob: Problem) -> tuple[int, ...]:
    return () if prob.pivots is None else tuple(j for j in range(7) if j not in prob.pivots)
