"""The planning request: every input of a plan, validated where it enters.

All fields are SI: m, m/s, N m, s, rad. ``PAPER_SCENARIO`` is section 5 of the paper.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from dmc.errors import InputError
from dmc.model import ChaserModel
from dmc.target import DEFAULT_TARGET_BODY, TargetBody

CASES = ("C1", "C2", "C3", "C4")
CASE_DESCRIPTIONS = {
    "C1": "arm joint rates are the decision variables; wheels follow eq. (4)",
    "C2": "wheel rates are the decision variables; arm follows eq. (3), pseudoinverse",
    "C3": "wheel rates are the decision variables; arm follows eq. (3), QR basic solution",
    "C4": "C2 plus the null-space term P_RNS ζ̇ of section 4.2.2",
}

#: Allowed ranges, (low, high), inclusive; used by validation, the CLI and the dashboard.
LIMITS = {
    "target": (-6.0, 6.0),  # m, per component (reachability is checked by the planner)
    "v_final": (-0.05, 0.05),  # m/s, per component
    "tau_max": (1e-4, 5.0),  # N m
    "t_f": (10.0, 1000.0),  # s
    "n_samples": (11, 2001),
    "n_knots": (4, 24),
    "clearance": (0.0, 0.5),  # m
}

VECTOR_FIELDS = ("target", "v_final", "q0_arm", "q0_rw", "target_spin")
MAX_SPIN_DEG_S = 10.0  # [deg/s] |target_spin| (published capture planners handle up to this)

PAPER_Q0_DEG = (-10.0, 20.0, 25.0, -35.0, -160.0, 30.0, 20.0)


@dataclass(frozen=True)
class Scenario:
    """One planning request.

    Attributes:
        case: "C1", "C2", "C3" or "C4" (see ``CASE_DESCRIPTIONS``).
        target: (3,) [m] r_h^des(t_f), grasp point in the inertial frame (eq. 5).
        v_final: (3,) [m/s] v_h^des(t_f), end-effector velocity at t_f (eq. 6).
        tau_max: [N m] wheel torque limit, |τ_r| <= tau_max per wheel (eq. 8).
        t_f: [s] manoeuvre duration.
        n_samples: number of uniformly spaced samples from 0 to t_f (Δt = t_f / (n - 1)).
        n_knots: control points of each cubic-spline rate profile.
        q0_arm: (7,) [rad] φ_m(t_0); the chaser starts at rest.
        q0_rw: (3,) [rad] φ_r(t_0).
        clearance: [m] least distance kept between every pair of bodies that may not touch
            (``dmc.collision``), at every optimizer sample and checked 10x denser after.
        target_body: the target satellite's shape (``dmc.target``); its frame sits at the
            grasp point ``target``.
        avoid_collisions: keep the clearance (default). ``False`` plans as the paper does,
            blind to the bodies' shapes (the clearance is still measured and reported).
        target_spin: (3,) [rad/s] ω_t, the target's constant spin about its centre (inertial
            frame, |ω_t| <= 10 deg/s; ``dmc.capture``). ``target`` is then the grasp point at
            t_f and ``v_final`` the end-effector velocity relative to it.
        match_orientation: at t_f align the gripper's approach axis with the grasp fixture's
            and turn the end effector with the target (ω_h = ω_t).
    """

    case: str = "C2"
    target: tuple[float, float, float] = (1.8, -1.8, 1.7)
    v_final: tuple[float, float, float] = (0.0031, 0.0033, -0.0025)
    tau_max: float = 0.2
    t_f: float = 100.0
    n_samples: int = 101
    n_knots: int = 8
    q0_arm: tuple[float, ...] = field(default=tuple(math.radians(a) for a in PAPER_Q0_DEG))
    q0_rw: tuple[float, float, float] = (0.0, 0.0, 0.0)
    clearance: float = 0.05
    target_body: TargetBody = DEFAULT_TARGET_BODY
    avoid_collisions: bool = True
    target_spin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    match_orientation: bool = False

    @property
    def dt(self) -> float:
        """Δt [s], the sample spacing."""
        return self.t_f / (self.n_samples - 1)

    def with_(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (validated again by :func:`check_scenario`)."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (lists of floats)."""
        d = asdict(self)
        for k in VECTOR_FIELDS:
            d[k] = [float(x) for x in d[k]]
        d["target_body"] = self.target_body.to_list()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Scenario:
        """Inverse of :meth:`to_dict`; unknown keys are an error, missing ones take defaults."""
        if not isinstance(d, dict):
            raise InputError("scenario", f"expected a JSON object, got {type(d).__name__}")
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(d) - known)
        if unknown:
            raise InputError("scenario", f"unknown keys {unknown}; allowed: {sorted(known)}")
        kw: dict[str, Any] = {}
        for k, v in d.items():
            if k in VECTOR_FIELDS:
                if not isinstance(v, list | tuple):
                    raise InputError(k, f"expected a list of numbers, got {v!r}")
                kw[k] = tuple(_num(k, x) for x in v)
            elif k in ("n_samples", "n_knots"):
                if not isinstance(v, int) or isinstance(v, bool):
                    raise InputError(k, f"expected an integer, got {v!r}")
                kw[k] = v
            elif k == "case":
                kw[k] = str(v)
            elif k == "target_body":
                kw[k] = TargetBody.from_list(v)
            elif k in ("avoid_collisions", "match_orientation"):
                if not isinstance(v, bool):
                    raise InputError(k, f"expected true or false, got {v!r}")
                kw[k] = v
            else:
                kw[k] = _num(k, v)
        return cls(**kw)


PAPER_SCENARIO = Scenario()


def _num(name: str, x: Any) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float):
        raise InputError(name, f"expected a number, got {x!r}")
    return float(x)


def _vec(name: str, v: Any, n: int, lo: float | None = None, hi: float | None = None) -> None:
    a = np.asarray(v, dtype=float)
    if a.shape != (n,):
        raise InputError(name, f"expected {n} numbers, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(name, f"must be finite, got {a.tolist()}")
    if lo is not None and hi is not None and (np.any(a < lo) or np.any(a > hi)):
        raise InputError(name, f"{a.tolist()} is outside the allowed range [{lo}, {hi}] per axis")


def check_spin(spin: Any) -> None:
    """Refuse a spin that is not three finite numbers of magnitude <= MAX_SPIN_DEG_S."""
    a = np.asarray(spin, dtype=float) if _all_numbers(spin) else None
    if a is None or a.shape != (3,):
        raise InputError("target_spin", f"expected 3 numbers [rad/s], got {spin!r}")
    deg = np.degrees(a)
    if not np.all(np.isfinite(a)):
        raise InputError("target_spin", f"must be finite, got {deg.tolist()} deg/s")
    rate = float(np.linalg.norm(deg))
    if rate > MAX_SPIN_DEG_S * (1 + 1e-12):
        raise InputError(
            "target_spin",
            f"{np.round(deg, 4).tolist()} deg/s turns at {rate:.4g} deg/s, outside the allowed "
            f"range [0, {MAX_SPIN_DEG_S:g}] deg/s",
        )


def _all_numbers(v: Any) -> bool:
    try:
        return all(isinstance(x, int | float | np.floating) and not isinstance(x, bool) for x in v)
    except TypeError:
        return False


def check_scenario(s: Scenario, model: ChaserModel) -> Scenario:
    """Validate every field; raise :class:`InputError` naming the field, value and range."""
    if s.case not in CASES:
        raise InputError("case", f"{s.case!r} is not one of {list(CASES)}")
    _vec("target", s.target, 3, *LIMITS["target"])
    _vec("v_final", s.v_final, 3, *LIMITS["v_final"])
    for name in ("tau_max", "t_f", "clearance"):
        val = getattr(s, name)
        lo, hi = LIMITS[name]
        if not (isinstance(val, int | float) and math.isfinite(val)):
            raise InputError(name, f"must be a finite number, got {val!r}")
        if not lo <= val <= hi:
            raise InputError(name, f"{val} is outside the allowed range [{lo}, {hi}]")
    for name in ("n_samples", "n_knots"):
        val = getattr(s, name)
        lo, hi = LIMITS[name]
        if not isinstance(val, int) or not lo <= val <= hi:
            raise InputError(name, f"{val!r} must be an integer in [{lo}, {hi}]")
    for name in ("avoid_collisions", "match_orientation"):
        if not isinstance(getattr(s, name), bool):
            raise InputError(name, f"expected True or False, got {getattr(s, name)!r}")
    check_spin(s.target_spin)
    if not isinstance(s.target_body, TargetBody):
        raise InputError(
            "target_body", f"expected a TargetBody, got {type(s.target_body).__name__}"
        )
    _vec("q0_arm", s.q0_arm, 7)
    _vec("q0_rw", s.q0_rw, 3)
    q0 = np.asarray(s.q0_arm, dtype=float)
    qlo, qhi = model.q_lower[model.arm], model.q_upper[model.arm]
    bad = np.flatnonzero((q0 < qlo) | (q0 > qhi))
    if bad.size:
        k = int(bad[0])
        raise InputError(
            "q0_arm",
            f"arm_joint{k + 1} = {math.degrees(q0[k]):.2f} deg is outside its limits "
            f"[{math.degrees(qlo[k]):.1f}, {math.degrees(qhi[k]):.1f}] deg",
        )
    return s
