"""Saving plans per the contract: ``NAME.csv`` plus a ``NAME.json`` sidecar that holds the
scenario (every input, defaults included), the solver report and the metrics, so that a run
can be repeated from it (:func:`scenario_from_sidecar`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from dmc import __version__
from dmc.capture import EE_APPROACH_AXIS, target_motion
from dmc.errors import InputError
from dmc.model import ChaserModel
from dmc.planner.scenario import Scenario
from dmc.planner.solve import PlanResult, WarmStart
from dmc.planner.sqp import packed_size, usable_hessian
from dmc.trajectory import write_trajectory


def sidecar(result: PlanResult, model: ChaserModel | None = None) -> dict[str, Any]:
    """The JSON sidecar of a plan (with ``model``: which robot description it is for, by file
    name and SHA-256 of its bytes)."""
    out: dict[str, Any] = {
        "format": "dmc-trajectory/1",
        "dmc_version": __version__,
        "scenario": result.scenario.to_dict(),
        "solver": result.report.to_dict(),
        "metrics": result.metrics.to_dict(),
        "target_body": result.scenario.target_body.to_list(),
        "c3_pivot_joints": None if result.pivots is None else [p + 1 for p in result.pivots],
        # the solver's start when it was warm-started (null: the default initial guess), and
        # the Hessian factor it started from (null: the identity); with them, solving the
        # scenario again gives this plan exactly
        "initial_guess": result.x0.tolist() if result.report.warm_started else None,
        "initial_hessian": (
            result.hessian0.tolist()
            if result.report.warm_started and result.hessian0 is not None
            else None
        ),
        "units": "SI: m, s, kg, rad, N m; inertial frame = base frame at t = 0",
        "capture": capture_block(result),
    }
    if model is not None:
        out["urdf_name"] = Path(model.urdf_path).name
        out["urdf_sha256"] = model.urdf_sha256
    return out


def other_robot(model: ChaserModel, side: dict[str, Any]) -> str | None:
    """The robot description the sidecar names when it is not ``model``'s ("NAME (SHA-256
    abc...)", by SHA-256), else None (the same, or a sidecar written before the robot was
    recorded)."""
    sha = side.get("urdf_sha256")
    if not sha or not model.urdf_sha256 or sha == model.urdf_sha256:
        return None
    return f"{side.get('urdf_name', 'another description')} (SHA-256 {str(sha)[:12]}...)"


def capture_block(result: PlanResult) -> dict[str, Any]:
    """The sidecar's ``capture`` block (contract, "Tumbling target"): the gripper's approach
    axis in its own frame, the fixture's approach direction at t_f (unit vectors, inertial
    frame), the spin, whether the orientation was matched, and how the capture went."""
    s, m = result.scenario, result.metrics
    motion = target_motion(s)
    return {
        "ee_axis_in_ee_frame": EE_APPROACH_AXIS.tolist(),
        "desired_axis_at_tf": motion.desired_axis.tolist(),
        "target_spin_radps": [float(w) for w in s.target_spin],
        "target_centre_m": motion.centre.tolist(),
        "match_orientation": s.match_orientation,
        "capture_rel_speed_mps": m.capture_rel_speed_mps,
        "capture_rel_angular_speed_radps": m.capture_rel_angular_speed_radps,
        "capture_axis_error_deg": m.capture_axis_error_deg,
    }


def save_plan(path: str | Path, result: PlanResult, model: ChaserModel | None = None) -> Path:
    """Write the trajectory CSV and its sidecar atomically; returns the CSV path."""
    return write_trajectory(path, result.trajectory, sidecar(result, model))


def initial_guess_from_sidecar(data: dict[str, Any]) -> np.ndarray | None:
    """The recorded solver start of a sidecar or scenario file (None: the default guess)."""
    return _finite_list(data, "initial_guess")


def warm_start_from_sidecar(data: dict[str, Any]) -> WarmStart | None:
    """The recorded solver start with its Hessian factor (``initial_hessian``, when it has
    one that fits x), or None: the default guess."""
    x0 = initial_guess_from_sidecar(data)
    if x0 is None:
        return None
    h = _finite_list(data, "initial_hessian")
    if h is not None and not usable_hessian(h, len(x0)):
        raise InputError(
            "initial_hessian",
            f"expected {packed_size(len(x0))} numbers (the packed LDLᵀ factor for "
            f"{len(x0)} variables, positive diagonal) or null, got {len(h)} numbers",
        )
    return WarmStart(x0, h)


def _finite_list(data: dict[str, Any], key: str) -> np.ndarray | None:
    v = data.get(key) if isinstance(data, dict) else None
    if v is None:
        return None
    try:
        a = np.asarray(v, dtype=float) if isinstance(v, list) else np.array([np.nan])
    except (TypeError, ValueError):
        a = np.array([np.nan])
    if a.ndim != 1 or not np.all(np.isfinite(a)):
        raise InputError(key, "expected a list of finite numbers or null")
    return a


def scenario_from_sidecar(data: dict[str, Any] | str) -> Scenario:
    """The scenario of a sidecar (a dict, JSON text, or a bare scenario object)."""
    if isinstance(data, str):
        try:
            data = json.loads(data)
        except json.JSONDecodeError as exc:
            raise InputError("scenario", f"malformed JSON: {exc}") from None
    if not isinstance(data, dict):
        raise InputError("scenario", "expected a JSON object")
    body = data.get("scenario", data)
    return Scenario.from_dict(body)
