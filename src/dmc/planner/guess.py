"""Initial guesses: a reaching configuration (inverse kinematics under DMC) and a smooth joint
path to it. All cases start from the same guess, as in the paper's section 5."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from dmc.errors import InfeasiblePlanError
from dmc.model import ChaserModel
from dmc.momentum import dmc_kinematics

REACH_TOL = 1e-4  # [m] IK residual accepted as "reached"
LIMIT_MARGIN = np.radians(1.0)  # [rad] IK stays this far inside the joint limits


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


def reach_configuration(
    model: ChaserModel,
    q0_arm: NDArray,
    target: NDArray,
    joints: tuple[int, ...] = tuple(range(7)),
) -> Reach:
    """Arm angles near ``q0_arm`` whose DMC end-effector position is ``target``.

    Only ``joints`` move (C3 moves three). Bounded least squares within the joint limits.
    """
    q0_arm = np.asarray(q0_arm, dtype=float)
    target = np.asarray(target, dtype=float)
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

    def jac(z: NDArray) -> NDArray:
        return dmc_kinematics(model, full(z)).J_star[:, idx]

    z0 = np.clip(q0_arm[idx], lo, hi)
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


def check_reachable(model: ChaserModel, q0_arm: NDArray, target: NDArray, joints=None) -> Reach:
    """:func:`reach_configuration`, raising :class:`InfeasiblePlanError` ("reach") if the target
    lies outside the workspace by more than 1 mm."""
    joints = tuple(range(7)) if joints is None else tuple(joints)
    r = reach_configuration(model, q0_arm, target, joints)
    if r.residual > 1e-3:
        which = "" if len(joints) == 7 else f" with only joints {[j + 1 for j in joints]} moving"
        raise InfeasiblePlanError(
            "reach",
            r.residual,
            f"target {np.round(target, 4).tolist()} m is out of reach{which}: the closest the end "
            f"effector gets within the joint limits is {r.residual:.3f} m away, at "
            f"{np.round(r.closest, 3).tolist()} m",
        )
    return r


def smooth_step(tau: NDArray) -> tuple[NDArray, NDArray]:
    """s(τ) = 3τ² - 2τ³ on [0, 1] and its derivative: rest to rest."""
    return 3 * tau**2 - 2 * tau**3, 6 * tau * (1 - tau)
