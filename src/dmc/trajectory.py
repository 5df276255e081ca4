"""The planned trajectory and the contract's CSV / JSON sidecar reader and writer.

CSV columns (``../shared/contract.md``): t, base pose (xyz, wxyz), arm angles and rates, wheel
angles, rates and torques, end-effector position and velocity; then the added columns: target
pose, grasp point position and velocity, end-effector attitude and the least clearance at the
sample. All SI, inertial frame. Files with only the first 37 columns (written before the added
columns existed) are still read.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dmc.errors import TrajectoryFileError
from dmc.files import atomic_write

#: The columns of the paper's state (the first 37 of every CSV).
LEGACY_COLUMNS: tuple[str, ...] = (
    "t",
    "base_x",
    "base_y",
    "base_z",
    "base_qw",
    "base_qx",
    "base_qy",
    "base_qz",
    *(f"arm_q{k}" for k in range(1, 8)),
    *(f"arm_dq{k}" for k in range(1, 8)),
    "rw_q1",
    "rw_q2",
    "rw_q3",
    "rw_dq1",
    "rw_dq2",
    "rw_dq3",
    "rw_tau1",
    "rw_tau2",
    "rw_tau3",
    "ee_x",
    "ee_y",
    "ee_z",
    "ee_vx",
    "ee_vy",
    "ee_vz",
)
#: The contract's added columns, after :data:`LEGACY_COLUMNS`, in this order.
ADDED_COLUMNS: tuple[str, ...] = (
    "target_x",
    "target_y",
    "target_z",
    "target_qw",
    "target_qx",
    "target_qy",
    "target_qz",
    "grasp_x",
    "grasp_y",
    "grasp_z",
    "grasp_vx",
    "grasp_vy",
    "grasp_vz",
    "ee_qw",
    "ee_qx",
    "ee_qy",
    "ee_qz",
    "min_clearance_m",
)
COLUMNS: tuple[str, ...] = LEGACY_COLUMNS + ADDED_COLUMNS

_WIDTHS = {
    "t": 1,
    "base_pos": 3,
    "base_wxyz": 4,
    "q_arm": 7,
    "dq_arm": 7,
    "q_rw": 3,
    "dq_rw": 3,
    "tau_rw": 3,
    "ee_pos": 3,
    "ee_vel": 3,
    "target_pos": 3,
    "target_wxyz": 4,
    "grasp_pos": 3,
    "grasp_vel": 3,
    "ee_wxyz": 4,
    "min_clearance": 1,
}
_IDENTITY = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Uniformly sampled state history, N samples from t = 0 to t_f.

    Attributes:
        t: (N,) [s] sample times.
        base_pos: (N, 3) [m] base centroid r_b.
        base_wxyz: (N, 4) base attitude quaternion (scalar first).
        q_arm, dq_arm: (N, 7) [rad], [rad/s] φ_m and φ̇_m.
        q_rw, dq_rw: (N, 3) [rad], [rad/s] φ_r and φ̇_r.
        tau_rw: (N, 3) [N m] τ_r of eq. (10), over the interval ending at each sample (row 0: 0).
        ee_pos, ee_vel: (N, 3) [m], [m/s] r_h and v_h.
        target_pos, target_wxyz: (N, 3) [m], (N, 4) pose of the target frame.
        grasp_pos, grasp_vel: (N, 3) [m], [m/s] the grasp point and its velocity.
        ee_wxyz: (N, 4) attitude of link ``end_effector``.
        min_clearance: (N,) [m] least signed distance over all pairs (``dmc.collision``).
        The added fields default to "unknown" (NaN; identity attitudes) when not given.
    """

    t: NDArray[np.floating]
    base_pos: NDArray[np.floating]
    base_wxyz: NDArray[np.floating]
    q_arm: NDArray[np.floating]
    dq_arm: NDArray[np.floating]
    q_rw: NDArray[np.floating]
    dq_rw: NDArray[np.floating]
    tau_rw: NDArray[np.floating]
    ee_pos: NDArray[np.floating]
    ee_vel: NDArray[np.floating]
    target_pos: NDArray[np.floating] | None = None
    target_wxyz: NDArray[np.floating] | None = None
    grasp_pos: NDArray[np.floating] | None = None
    grasp_vel: NDArray[np.floating] | None = None
    ee_wxyz: NDArray[np.floating] | None = None
    min_clearance: NDArray[np.floating] | None = None

    def __post_init__(self) -> None:
        n = len(self.t)
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None:
                fill = _IDENTITY if f.name.endswith("wxyz") else (np.nan,) * _WIDTHS[f.name]
                v = np.tile(fill, (n, 1))
            a = np.asarray(v, dtype=float)
            if f.name == "min_clearance":
                a = a.reshape(n)
            want = (n,) if f.name in ("t", "min_clearance") else (n, _WIDTHS[f.name])
            assert a.shape == want, f"{f.name}: shape {a.shape}, expected {want}"
            a.flags.writeable = False
            object.__setattr__(self, f.name, a)

    @property
    def n(self) -> int:
        return len(self.t)

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    def table(self) -> NDArray[np.floating]:
        """(N, len(COLUMNS)) array in contract column order."""
        return np.column_stack([getattr(self, f.name) for f in fields(self)])

    @classmethod
    def from_table(cls, a: NDArray[np.floating]) -> Trajectory:
        """From an (N, len(COLUMNS)) table, or a legacy (N, 37) one (added fields unknown)."""
        kw: dict[str, Any] = {}
        i = 0
        for f in fields(cls):
            if i >= a.shape[1]:
                break
            w = _WIDTHS[f.name]
            kw[f.name] = a[:, i] if f.name in ("t", "min_clearance") else a[:, i : i + w]
            i += w
        return cls(**kw)

    def to_csv_text(self) -> str:
        buf = io.StringIO()
        buf.write(",".join(COLUMNS) + "\n")
        for row in self.table():
            buf.write(",".join(repr(float(x)) for x in row) + "\n")
        return buf.getvalue()


def sidecar_path(csv_path: str | Path) -> Path:
    """``NAME.json`` beside ``NAME.csv``."""
    return Path(csv_path).with_suffix(".json")


def write_trajectory(path: str | Path, traj: Trajectory, sidecar: dict[str, Any]) -> Path:
    """Write ``NAME.csv`` and its ``NAME.json`` sidecar atomically (never a partial file)."""
    path = Path(path)
    if path.suffix != ".csv":
        raise TrajectoryFileError(f"{path}: a trajectory file must end in .csv")
    side = json.dumps(sidecar, indent=2, default=_json_default)
    atomic_write(sidecar_path(path), side + "\n")
    atomic_write(path, traj.to_csv_text())
    return path


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def parse_trajectory_csv(text: str, source: str = "<csv>") -> Trajectory:
    """Parse contract CSV text; raise :class:`TrajectoryFileError` naming what is wrong."""
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        raise TrajectoryFileError(f"{source}: empty file, expected a header row")
    header = [h.strip() for h in rows[0]]
    columns = LEGACY_COLUMNS if tuple(header) == LEGACY_COLUMNS else COLUMNS
    if tuple(header) != columns:
        missing = [c for c in COLUMNS if c not in header]
        extra = [c for c in header if c not in COLUMNS]
        raise TrajectoryFileError(
            f"{source}: header does not match the contract (missing {missing}, unexpected "
            f"{extra}, or out of order)"
        )
    data = rows[1:]
    if len(data) < 2:
        raise TrajectoryFileError(f"{source}: needs at least 2 samples, found {len(data)}")
    a = np.empty((len(data), len(columns)))
    for i, row in enumerate(data):
        if len(row) != len(columns):
            raise TrajectoryFileError(
                f"{source}: row {i + 2} has {len(row)} fields, expected {len(columns)}"
            )
        for j, cell in enumerate(row):
            try:
                a[i, j] = float(cell)
            except ValueError:
                raise TrajectoryFileError(
                    f"{source}: row {i + 2}, column {COLUMNS[j]!r}: {cell!r} is not a number"
                ) from None
    if not np.all(np.isfinite(a)):
        i, j = np.argwhere(~np.isfinite(a))[0]
        raise TrajectoryFileError(f"{source}: row {i + 2}, column {COLUMNS[j]!r} is not finite")
    t = a[:, 0]
    dt = np.diff(t)
    if t[0] != 0.0 or np.any(dt <= 0) or not np.allclose(dt, dt[0], rtol=1e-9, atol=1e-12):
        raise TrajectoryFileError(f"{source}: column 't' must start at 0 and be uniformly spaced")
    qn = np.linalg.norm(a[:, 4:8], axis=1)
    if not np.allclose(qn, 1.0, atol=1e-9):
        bad = int(np.argmax(np.abs(qn - 1.0)))
        raise TrajectoryFileError(
            f"{source}: row {bad + 2}: base quaternion norm {qn[bad]!r} is not 1"
        )
    return Trajectory.from_table(a)


def read_trajectory(path: str | Path) -> tuple[Trajectory, dict[str, Any]]:
    """Read ``NAME.csv`` and its sidecar (empty dict if there is none)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise TrajectoryFileError(f"{path}: cannot read: {exc.strerror}") from None
    traj = parse_trajectory_csv(text, str(path))
    side: dict[str, Any] = {}
    sp = sidecar_path(path)
    if sp.exists():
        try:
            side = json.loads(sp.read_text())
        except json.JSONDecodeError as exc:
            raise TrajectoryFileError(f"{sp}: malformed JSON: {exc}") from None
    return traj, side
