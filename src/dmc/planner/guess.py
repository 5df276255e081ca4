"""Initial guesses: a reaching configuration (inverse kinematics under DMC) and a smooth joint
path to it. All cases start from the same guess, as in the paper's section 5."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares, minimize

from dmc.capture import (
    EE_APPROACH_AXIS,
    angle_between,
    ee_rotation_and_axes,
    perpendicular_basis,
)
from dmc.errors import InfeasiblePlanError
from dmc.model import ChaserModel
from dmc.momentum import dmc_kinematics

REACH_TOL = 1e-4  # [m] IK residual accepted as "reached"
LIMIT_MARGIN = np.radians(1.0)  # [rad] IK stays this far inside the joint limits
AXIS_WEIGHT = 0.3  # [m/rad] an axis error of 1 rad counts like 0.3 m of position error
AXIS_TOL = np.radians(0.05)  # [rad] IK residual of the approach axis accepted as aligned
SPARE_ITERATIONS = 15  # SLSQP iterations a clear reach with room to spare may take
#: [m] a clear-reach try constrains the pairs whose distance is below its margin + this where
#: it starts (the others are checked after it, and a pair that broke the margin is added to
#: a further round from there, up to SCREEN_ROUNDS in all)
REACH_SCREEN_M = 0.1
SCREEN_ROUNDS = 3


def approach_axis(model: ChaserModel, q_arm: NDArray) -> tuple[NDArray, NDArray]:
    """The gripper's approach axis a (3,) at arm angles (7,) [rad] (base level, DMC) and its
    derivative (3, 7) by the arm angles: column j is k_j x a (joint j turns a about k_j)."""
    R_ee, k = ee_rotation_and_axes(model, np.asarray(q_arm, dtype=float))
    a = R_ee @ EE_APPROACH_AXIS
    return a, np.cross(k, a).T


class Reach(NamedTuple):
    """Result of :func:`reach_configuration`.

    Attributes:
        q_arm: (7,) [rad] arm angles that put the end effector on the target (or nearest).
        residual: [m] remaining distance to the target.
        closest: (3,) [m] where the end effector then is (inertial frame).
    """

    q_arm: NDArray[np.floating]
    residual: float
    closest: NDArray[np.floating]


def dmc_position(model: ChaserModel, q_arm: NDArray, q0_arm: NDArray) -> NDArray:
    """r_h (..., 3) [m] under DMC: the base stays level and recoils so r_g stays at r_g(t_0)."""
    return dmc_kinematics(model, q_arm).ee_position(dmc_kinematics(model, q0_arm).r_g_rel)


def _subspace(model: ChaserModel, q0_arm: NDArray, target: NDArray, joints: tuple[int, ...]):
    """(idx, lo, hi, full, res) for inverse kinematics over the moving ``joints``: their
    limits (with LIMIT_MARGIN), z -> full arm angles, and z -> DMC end-effector error [m]."""
    q0_arm = np.asarray(q0_arm, dtype=float)
    idx = list(joints)
    lo = model.q_lower[model.arm][idx] + LIMIT_MARGIN
    hi = model.q_upper[model.arm][idx] - LIMIT_MARGIN
    r_g0 = dmc_kinematics(model, q0_arm).r_g_rel

    def full(z: NDArray) -> NDArray:
        q = q0_arm.copy()
        q[idx] = z
        return q

    def res(z: NDArray) -> NDArray:
        return dmc_kinematics(model, full(z)).ee_position(r_g0) - target

    return idx, lo, hi, full, res


def reach_configuration(
    model: ChaserModel,
    q0_arm: NDArray,
    target: NDArray,
    joints: tuple[int, ...] = tuple(range(7)),
    axis: NDArray | None = None,
) -> Reach:
    """Arm angles near ``q0_arm`` whose DMC end-effector position is ``target`` (and, given
    ``axis`` (3,), whose gripper approach axis is ``axis``).

    Only ``joints`` move (C3 moves three). Bounded least squares within the joint limits.
    """
    target = np.asarray(target, dtype=float)
    if axis is not None:
        return _reach_with_axis(model, q0_arm, target, joints, np.asarray(axis, dtype=float))
    idx, lo, hi, full, res = _subspace(model, q0_arm, target, joints)

    def jac(z: NDArray) -> NDArray:
        return dmc_kinematics(model, full(z)).J_star[:, idx]

    z0 = np.clip(np.asarray(q0_arm, dtype=float)[idx], lo, hi)
    # damped least squares from q0 (fast, and stays near q0); bounded least squares if it stalls
    z = z0.copy()
    for _ in range(100):
        e = res(z)
        if np.linalg.norm(e) < 1e-10:
            break
        J = jac(z)
        step = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(3), -e)
        n = np.linalg.norm(step)
        z = np.clip(z + step * min(1.0, 0.3 / max(float(n), 1e-300)), lo, hi)
    if np.linalg.norm(res(z)) < REACH_TOL:
        return Reach(full(z), float(np.linalg.norm(res(z))), res(z) + target)
    best = (z, float(np.linalg.norm(res(z))))
    for start in (z0, 0.5 * (z0 + np.clip(np.zeros_like(z0), lo, hi))):
        sol = least_squares(res, start, jac=jac, bounds=(lo, hi), xtol=1e-12, ftol=1e-12)
        r = float(np.linalg.norm(sol.fun))
        if r < best[1]:
            best = (sol.x, r)
        if r < REACH_TOL:
            break
    q = full(best[0])
    return Reach(q, best[1], res(best[0]) + target)


def _reach_with_axis(model, q0_arm, target, joints, axis) -> Reach:
    """Position and approach axis together: bounded least squares on [r_h - target,
    AXIS_WEIGHT (a - axis)] from q0 and from a few spread starts; the residual reported is the
    position's (the axis error is checked by :func:`check_reachable`)."""
    idx, lo, hi, full, res = _subspace(model, q0_arm, target, joints)

    def f(z: NDArray) -> NDArray:
        a, _ = approach_axis(model, full(z))
        return np.concatenate([res(z), AXIS_WEIGHT * (a - axis)])

    def jac(z: NDArray) -> NDArray:
        _, Ja = approach_axis(model, full(z))
        return np.vstack([dmc_kinematics(model, full(z)).J_star[:, idx], AXIS_WEIGHT * Ja[:, idx]])

    z0 = np.clip(np.asarray(q0_arm, dtype=float)[idx], lo, hi)
    rng = np.random.default_rng(0)  # fixed: the same request gives the same guess
    best = None
    for start in (z0, *(rng.uniform(lo, hi) for _ in range(6))):
        sol = least_squares(f, start, jac=jac, bounds=(lo, hi), xtol=1e-12, ftol=1e-12)
        cost = float(np.linalg.norm(sol.fun))
        if best is None or cost < best[0]:
            best = (cost, sol.x)
        if cost < 1e-6:
            break
    assert best is not None
    z = best[1]
    return Reach(full(z), float(np.linalg.norm(res(z))), res(z) + target)


def axis_error(model: ChaserModel, q_arm: NDArray, axis: NDArray) -> float:
    """[rad] angle between the gripper's approach axis at q_arm (7,) and ``axis`` (3,)."""
    return angle_between(approach_axis(model, q_arm)[0], axis)


#: [m] how far inside the closest point a refused grasp point's suggestion lies, toward the
#: end effector's start: at the closest point itself the arm is stretched out (C2 found no plan
#: there for short_arm_tilted; 5 and 10 cm inside, C1, C2 and C4 all planned)
REACH_INSET_M = 0.10


def check_reachable(
    model: ChaserModel,
    q0_arm: NDArray,
    target: NDArray,
    joints=None,
    axis: NDArray | None = None,
    suggest: bool = True,
) -> Reach:
    """:func:`reach_configuration`, raising :class:`InfeasiblePlanError` ("reach") if the target
    lies outside the workspace by more than 1 mm, or ("orientation") if the gripper cannot
    point along ``axis`` there. A "reach" refusal names the closest point the end effector gets
    to and, when ``suggest``, a grasp point within reach (``suggested_target``): REACH_INSET_M
    from the closest point toward the end effector's start, if the same joints reach it."""
    joints = tuple(range(7)) if joints is None else tuple(joints)
    r = reach_configuration(model, q0_arm, target, joints, axis)
    if axis is not None and r.residual <= 1e-3:
        err = axis_error(model, r.q_arm, axis)
        if err > AXIS_TOL:
            raise InfeasiblePlanError(
                "orientation",
                float(np.degrees(err)),
                f"at the grasp point {np.round(target, 4).tolist()} m the gripper cannot point "
                f"along the fixture's approach axis {np.round(axis, 4).tolist()}: the closest "
                f"it comes within the joint limits is {np.degrees(err):.2f} deg off",
            )
    if r.residual > 1e-3:
        which = "" if len(joints) == 7 else f" with only joints {[j + 1 for j in joints]} moving"
        inside = _inside_reach(model, q0_arm, r.closest, joints, axis) if suggest else None
        hint = (
            ""
            if inside is None
            else f"; within reach {REACH_INSET_M:g} m from there toward the end effector's "
            f"start: {list(inside)} m"
        )
        exc = InfeasiblePlanError(
            "reach",
            r.residual,
            f"target {np.round(target, 4).tolist()} m is out of reach{which}: the closest the end "
            f"effector gets within the joint limits is {r.residual:.3f} m away, at "
            f"{np.round(r.closest, 3).tolist()} m{hint}",
        )
        exc.suggested_target = inside
        raise exc
    return r


def _inside_reach(
    model: ChaserModel, q0_arm: NDArray, closest: NDArray, joints: tuple[int, ...], axis
) -> tuple[float, float, float] | None:
    """The point REACH_INSET_M (at most half the way) from ``closest`` toward the end
    effector's start, rounded to 0.1 mm, if ``joints`` reach it (with ``axis``); else None."""
    q0 = np.asarray(q0_arm, dtype=float)
    d = dmc_position(model, q0, q0) - closest
    n = float(np.linalg.norm(d))
    if n == 0.0:
        return None
    p = np.round(closest + min(REACH_INSET_M, n / 2) * d / n, 4)
    try:
        check_reachable(model, q0, p, joints, axis, suggest=False)
    except InfeasiblePlanError:
        return None
    x, y, z = (float(v) for v in p)
    return x, y, z


def smooth_step(tau: NDArray) -> tuple[NDArray, NDArray]:
    """s(τ) = 3τ² - 2τ³ on [0, 1] and its derivative: rest to rest."""
    return 3 * tau**2 - 2 * tau**3, 6 * tau * (1 - tau)


def isolated_reaches(
    model: ChaserModel,
    q0_arm: NDArray,
    target: NDArray,
    joints: tuple[int, ...],
    starts: int = 8,
    admissible: Callable[[NDArray], bool] | None = None,
) -> list[NDArray]:
    """The configurations (7,) [rad] of at most three moving ``joints`` that put the end
    effector on ``target`` (3,) [m] within the joint limits (their solutions are isolated:
    elbow up or down), found by least squares from the plain inverse kinematics and from
    ``starts`` fixed spread-out starts, each once; ``admissible(q)``: a further test."""
    q0_arm = np.asarray(q0_arm, dtype=float)
    target = np.asarray(target, dtype=float)
    idx, lo, hi, full, pos_res = _subspace(model, q0_arm, target, joints)
    assert len(idx) <= 3, "isolated only for three joints or fewer"

    def jac(z: NDArray) -> NDArray:
        return dmc_kinematics(model, full(z)).J_star[:, idx]

    first = reach_configuration(model, q0_arm, target, joints).q_arm[idx]
    rng = np.random.default_rng(0)  # fixed: the same request gives the same answer
    found: list[NDArray] = []
    for z0 in [first, *(rng.uniform(lo, hi) for _ in range(starts))]:
        sol = least_squares(
            pos_res, np.clip(z0, lo, hi), jac=jac, bounds=(lo, hi), xtol=1e-12, ftol=1e-12
        )
        q = full(sol.x)
        if np.linalg.norm(pos_res(sol.x)) >= REACH_TOL:
            continue
        if admissible is not None and not admissible(q):
            continue
        if all(np.abs(q - other).max() > 1e-6 for other in found):
            found.append(q)
    return found


def _reach_rows(model: ChaserModel, q0_arm: NDArray, target: NDArray, joints, axis):
    """(idx, lo, hi, full, pos_res, res, jac, reached) of :func:`_subspace` with the reach's
    equality rows res (the position error [m], and with ``axis`` (3,) the approach axis's
    error across it, times AXIS_WEIGHT), their Jacobian jac, and the test that z reaches."""
    idx, lo, hi, full, pos_res = _subspace(model, q0_arm, target, joints)
    if axis is not None:
        b1, b2 = perpendicular_basis(axis)
        B = np.vstack([b1, b2])

    def res(z: NDArray) -> NDArray:
        if axis is None:
            return pos_res(z)
        return np.concatenate([pos_res(z), AXIS_WEIGHT * (B @ approach_axis(model, full(z))[0])])

    def jac(z: NDArray) -> NDArray:
        J = dmc_kinematics(model, full(z)).J_star[:, idx]
        if axis is None:
            return J
        return np.vstack([J, AXIS_WEIGHT * (B @ approach_axis(model, full(z))[1][:, idx])])

    def reached(z: NDArray) -> bool:
        ok = bool(np.linalg.norm(pos_res(z)) < REACH_TOL)
        return ok and (axis is None or axis_error(model, full(z), axis) < AXIS_TOL)

    return idx, lo, hi, full, pos_res, res, jac, reached


def clearest_reach(
    model: ChaserModel,
    q0_arm: NDArray,
    target: NDArray,
    joints: tuple[int, ...],
    distances: Callable[[NDArray, NDArray | None], tuple[NDArray, NDArray]],
    q_from: NDArray,
    axis: NDArray | None = None,
) -> NDArray | None:
    """The reaching configuration (7,) [rad] whose bodies come least near each other, near
    ``q_from`` (a reaching configuration): maximises the least of ``distances`` (as in
    :func:`clear_reach_configuration`) over the moving ``joints``, subject to the reach (and
    ``axis``) and the joint limits (SLSQP on (z, t): max t, distances >= t); None if it ends
    off the grasp point. What :func:`clear_reach_configuration` comes short of, when it
    finds nothing: how near the margin a reaching configuration can be found."""
    q0_arm = np.asarray(q0_arm, dtype=float)
    target = np.asarray(target, dtype=float)
    idx, lo, hi, full, _, res, jac, reached = _reach_rows(model, q0_arm, target, joints, axis)
    z0 = np.clip(np.asarray(q_from, dtype=float)[idx], lo, hi)
    n = len(idx)

    def margin_rows(y: NDArray) -> NDArray:
        return distances(full(y[:n]), None)[0] - y[n]

    def margin_jac(y: NDArray) -> NDArray:
        G = distances(full(y[:n]), None)[1][:, idx]
        return np.hstack([G, -np.ones((len(G), 1))])

    sol = minimize(
        lambda y: -y[n],
        np.append(z0, distances(full(z0), None)[0].min()),
        jac=lambda y: np.append(np.zeros(n), -1.0),
        method="SLSQP",
        bounds=[*zip(lo, hi, strict=True), (None, None)],
        constraints=[
            {"type": "eq", "fun": lambda y: res(y[:n]), "jac": lambda y: np.hstack(
                [jac(y[:n]), np.zeros((len(res(y[:n])), 1))])},
            {"type": "ineq", "fun": margin_rows, "jac": margin_jac},
        ],
        options={"maxiter": 100, "ftol": 1e-10},
    )  # fmt: skip
    z = np.clip(sol.x[:n], lo, hi)
    return full(z) if reached(z) else None


def clear_reach_configuration(
    model: ChaserModel,
    q0_arm: NDArray,
    target: NDArray,
    joints: tuple[int, ...],
    distances: Callable[[NDArray, NDArray | None], tuple[NDArray, NDArray]],
    margins: tuple[float, ...],
    starts: int = 8,
    axis: NDArray | None = None,
    admissible: Callable[[NDArray], bool] | None = None,
    last_start: Callable[[], NDArray | None] | None = None,
) -> Reach | None:
    """A reaching configuration whose bodies keep a margin [m] apart, nearest to q0.

    ``distances(q, pairs)`` maps arm angles (7,) to the signed distances (P,) of the pairs
    ``pairs`` (P,) (int indices; None: every pair) and their gradients (P, 7).
    Minimises |q - q0|² over the moving ``joints`` subject to eq. (5) at the DMC end-effector
    position, distances >= margin and the joint limits (SLSQP, exact gradients; each try
    constrains the pairs within REACH_SCREEN_M of its margin where it starts, and checks
    every pair where it ends). Tries each margin in turn (largest first), starting from the
    plain inverse kinematics and then from a fixed set of spread-out starts (the reaching
    configurations of three joints are isolated: elbow up or down) at the smallest margin;
    returns the first configuration that satisfies everything, or ``None``. With ``axis``
    (3,) the gripper's approach axis must also point along it (two more equalities, and
    a · axis >= 0). ``admissible(q)``: three joints only, a further test a configuration must
    pass (C3: on the start's side of the basic solution's singular configurations).
    ``last_start()``: called only when every try fails, a reaching configuration (7,) [rad]
    (or None) tried last (:func:`clearest_reach`: the tries head for q0 and can stall between
    pairs that each need the arm elsewhere): if it keeps the margin, the nearest to q0 from
    there, or itself.
    """
    q0_arm = np.asarray(q0_arm, dtype=float)
    target = np.asarray(target, dtype=float)
    idx, lo, hi, full, pos_res, res, jac, reached = _reach_rows(model, q0_arm, target, joints, axis)
    z_ref = q0_arm[idx]

    if len(idx) <= 3:  # isolated solutions: find them, keep the nearest clear one
        best: tuple[float, NDArray] | None = None
        for q in isolated_reaches(model, q0_arm, target, joints, starts, admissible):
            if axis is not None and axis_error(model, q, axis) >= AXIS_TOL:
                continue
            if distances(q, None)[0].min() >= margins[-1]:
                d = float(np.sum((q[idx] - z_ref) ** 2))
                if best is None or d < best[0]:
                    best = (d, q)
        if best is None:
            return None
        r = pos_res(best[1][idx])
        return Reach(best[1], float(np.linalg.norm(r)), r + target)

    def attempt(z0: NDArray, pairs: NDArray, margin: float, maxiter: int) -> NDArray:
        # SLSQP from z0, the distances of ``pairs`` kept >= margin: its last iterate
        cons: list[dict] = [{"type": "eq", "fun": res, "jac": jac}]
        if len(pairs):
            cons.append(
                {
                    "type": "ineq",
                    "fun": lambda z: distances(full(z), pairs)[0] - margin,
                    "jac": lambda z: distances(full(z), pairs)[1][:, idx],
                }
            )
        if axis is not None:  # the gripper points at the fixture, not away from it
            cons.append(
                {
                    "type": "ineq",
                    "fun": lambda z: np.array([approach_axis(model, full(z))[0] @ axis]),
                    "jac": lambda z: (axis @ approach_axis(model, full(z))[1])[None, idx],
                }
            )
        sol = minimize(
            lambda z: float(np.sum((z - z_ref) ** 2)),
            z0,
            jac=lambda z: 2 * (z - z_ref),
            method="SLSQP",
            bounds=list(zip(lo, hi, strict=True)),
            constraints=cons,
            options={"maxiter": maxiter, "ftol": 1e-12},
        )
        return np.clip(sol.x, lo, hi)

    first = reach_configuration(model, q0_arm, target, joints, axis).q_arm[idx]
    rng = np.random.default_rng(0)  # fixed: the same request gives the same guess
    candidates = [first, *(rng.uniform(lo, hi) for _ in range(starts))]
    tries = [(mg, first) for mg in margins] + [(margins[-1], z0) for z0 in candidates[1:]]

    def from_start(margin: float, z0: NDArray) -> Reach | None:
        # the room to spare is often not there: a short try, then the margin itself
        maxiter = 60 if margin == margins[-1] else SPARE_ITERATIONS
        z = np.clip(z0, lo, hi)
        D = distances(full(z), None)[0]
        near = D < margin + REACH_SCREEN_M
        for _ in range(SCREEN_ROUNDS):
            z = attempt(z, np.flatnonzero(near), margin, maxiter)
            D = distances(full(z), None)[0]
            if D.min() >= margin - 1e-6 or D[near].min(initial=np.inf) < margin - 1e-6:
                break  # clear, or the screened pairs themselves broke it: no further round
            near |= D < margin + REACH_SCREEN_M  # with the pairs that broke it
        r = pos_res(z)
        if reached(z) and D.min() >= margin - 1e-6:
            return Reach(full(z), float(np.linalg.norm(r)), r + target)
        return None

    for margin, z0 in tries:
        found = from_start(margin, z0)
        if found is not None:
            return found
    clearest = None if last_start is None else last_start()
    if clearest is None or distances(clearest, None)[0].min() < margins[-1] - 1e-6:
        return None
    found = from_start(margins[-1], clearest[idx])
    if found is not None:
        return found
    r = pos_res(clearest[idx])
    return Reach(clearest, float(np.linalg.norm(r)), r + target)


def track_path(
    model: ChaserModel,
    q_start: NDArray,
    q0_arm: NDArray,
    positions: NDArray,
    axes: NDArray | None,
    joints: tuple[int, ...] = tuple(range(7)),
    iterations: int = 3,
) -> NDArray:
    """Arm angles (N, 7) [rad] that follow end-effector positions (N, 3) [m] (and, given
    ``axes`` (N, 3), gripper approach axes) under DMC, sample by sample from ``q_start``
    (7,): a few damped Gauss-Newton steps per sample over the moving ``joints``, within the
    joint limits. ``q0_arm`` (7,) fixes the centre of mass (the chaser's start)."""
    idx = list(joints)
    lo = model.q_lower[model.arm][idx] + LIMIT_MARGIN
    hi = model.q_upper[model.arm][idx] - LIMIT_MARGIN
    r_g0 = dmc_kinematics(model, np.asarray(q0_arm, dtype=float)).r_g_rel
    q = np.asarray(q_start, dtype=float).copy()
    out = np.zeros((len(positions), 7))
    for k in range(len(positions)):
        for _ in range(iterations):
            K = dmc_kinematics(model, q)
            e = K.ee_position(r_g0) - positions[k]
            J = K.J_star[:, idx]
            if axes is not None:
                a, Ja = approach_axis(model, q)
                e = np.concatenate([e, AXIS_WEIGHT * (a - axes[k])])
                J = np.vstack([J, AXIS_WEIGHT * Ja[:, idx]])
            step = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(len(e)), -e)
            q[idx] = np.clip(q[idx] + step, lo, hi)
        out[k] = q
    return out
