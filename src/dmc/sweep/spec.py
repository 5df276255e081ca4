"""What a sweep asks: a base scenario and a grid over scenario fields (``dmc sweep SPEC.json``).

SPEC is ``{"base": {scenario fields}, "grid": {FIELD: [v1, v2, ...] or {"start": a, "stop": b,
"num": n}, ...}}`` (``../shared/contract.md``). FIELD is a scalar field of
:class:`~dmc.planner.scenario.Scenario` (``case``, ``tau_max``, ``t_f``, ``clearance``,
``n_samples``, ``n_knots``, ``avoid_collisions``) or one component of a vector field:
``target_x|y|z`` [m], ``vfinal_x|y|z`` [m/s], ``q0_arm_1`` ... ``q0_arm_7`` [rad]. Every
combination of the grid is one row, numbered in row-major order of the grid as written (the
last field varies fastest, so consecutive rows are grid neighbours).
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dmc.errors import InputError
from dmc.planner.scenario import Scenario

#: component fields -> (scenario field, index)
COMPONENTS: dict[str, tuple[str, int]] = {
    **{f"target_{a}": ("target", i) for i, a in enumerate("xyz")},
    **{f"vfinal_{a}": ("v_final", i) for i, a in enumerate("xyz")},
    **{f"q0_arm_{k + 1}": ("q0_arm", k) for k in range(7)},
}
SCALARS = ("case", "tau_max", "t_f", "clearance", "n_samples", "n_knots", "avoid_collisions")
MAX_ROWS = 1_000_000

Value = float | int | str | bool


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep.

    Attributes:
        base: the scenario every row starts from.
        axes: (field, values) per swept field, in the order written.
    """

    base: Scenario
    axes: tuple[tuple[str, tuple[Value, ...]], ...]

    @classmethod
    def from_dict(cls, d: Any) -> SweepSpec:
        """Parse and check a spec; :class:`InputError` names the field that is wrong."""
        if not isinstance(d, dict):
            raise InputError("spec", f"expected a JSON object, got {type(d).__name__}")
        unknown = sorted(set(d) - {"base", "grid"})
        if unknown:
            raise InputError("spec", f"unknown keys {unknown}; allowed: ['base', 'grid']")
        base = Scenario.from_dict(d.get("base", {}))
        grid = d.get("grid")
        if not isinstance(grid, dict) or not grid:
            raise InputError(
                "grid", "expected an object of FIELD: [values] with at least one field"
            )
        axes = []
        for name, spec in grid.items():
            if name not in COMPONENTS and name not in SCALARS:
                raise InputError(
                    f"grid.{name}",
                    f"not a sweepable field; allowed: {list(SCALARS) + list(COMPONENTS)}",
                )
            axes.append((name, _values(name, spec)))
        n = int(np.prod([len(v) for _, v in axes]))
        if n > MAX_ROWS:
            raise InputError("grid", f"{n} combinations; at most {MAX_ROWS} per sweep")
        out = cls(base, tuple(axes))
        for point in (out.point(0), out.point(n - 1)):  # each value reaches a valid dict
            out.scenario(point)
        return out

    @classmethod
    def from_file(cls, path: str | Path) -> SweepSpec:
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise InputError("spec", f"{path}: cannot read: {exc.strerror}") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError("spec", f"{path}: malformed JSON: {exc}") from None
        return cls.from_dict(data)

    def to_dict(self) -> dict[str, Any]:
        return {"base": self.base.to_dict(), "grid": {k: list(v) for k, v in self.axes}}

    @property
    def digest(self) -> str:
        """SHA-256 of the spec's canonical JSON: which sweep a results file belongs to."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    @property
    def fields(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for _, v in self.axes)

    @property
    def n_rows(self) -> int:
        return int(np.prod(self.shape))

    def point(self, row: int) -> dict[str, Value]:
        """The swept values of row ``row`` (row-major over the grid)."""
        idx = np.unravel_index(row, self.shape)
        return {k: v[i] for (k, v), i in zip(self.axes, idx, strict=True)}

    def points(self) -> list[dict[str, Value]]:
        return [
            dict(zip(self.fields, c, strict=True))
            for c in itertools.product(*(v for _, v in self.axes))
        ]

    def scenario(self, point: dict[str, Value]) -> Scenario:
        """The base scenario with the swept values of one row (not yet range-checked: the
        planner does that and a bad row becomes an ``error`` row)."""
        d = self.base.to_dict()
        for k, v in point.items():
            if k in COMPONENTS:
                f, i = COMPONENTS[k]
                d[f] = list(d[f])
                d[f][i] = v
            else:
                d[k] = v
        return Scenario.from_dict(d)


def _values(name: str, spec: Any) -> tuple[Value, ...]:
    where = f"grid.{name}"
    if isinstance(spec, dict):
        extra = sorted(set(spec) - {"start", "stop", "num"})
        if extra or not {"start", "stop", "num"} <= set(spec):
            raise InputError(where, 'expected {"start": a, "stop": b, "num": n}')
        num = spec["num"]
        if not isinstance(num, int) or isinstance(num, bool) or num < 1:
            raise InputError(where, f"num must be a positive integer, got {num!r}")
        a, b = (_number(where, spec[k]) for k in ("start", "stop"))
        # rounded to 12 digits: 1.8, not 1.7999999999999998, in the results
        vals: list[Value] = [float(f"{x:.12g}") for x in np.linspace(a, b, num)]
    elif isinstance(spec, list) and spec:
        vals = list(spec)
    else:
        raise InputError(where, f"expected a non-empty list or a range object, got {spec!r}")
    if name == "case":
        if not all(isinstance(v, str) for v in vals):
            raise InputError(where, f"cases are strings, got {vals!r}")
    elif name == "avoid_collisions":
        if not all(isinstance(v, bool) for v in vals):
            raise InputError(where, f"expected true/false values, got {vals!r}")
    elif name in ("n_samples", "n_knots"):
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
            raise InputError(where, f"expected integers, got {vals!r}")
    else:
        vals = [_number(where, v) for v in vals]
    if len(set(vals)) != len(vals):
        raise InputError(where, f"values repeat: {vals!r}")
    return tuple(vals)


def _number(where: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
        raise InputError(where, f"expected a finite number, got {v!r}")
    return float(v)
