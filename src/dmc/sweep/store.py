"""RESULTS.parquet of a sweep, written so that a killed run loses only the rows in flight.

Every finished task's rows go at once into their own small Parquet file in
``RESULTS.parquet.parts/`` (written to a temporary name, then renamed: a file there is always
whole). ``consolidate`` merges the parts and the previous RESULTS.parquet into a new
RESULTS.parquet (again by rename) and removes the parts. A second run of the same sweep reads
both and solves only the rows missing from them. The spec travels in the file's metadata
(``dmc_sweep_spec``, ``dmc_sweep_digest``), with the chaser's ``dmc_sweep_urdf_sha256``; a
results file of another sweep, or of the same sweep for another chaser, is refused.
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from dmc.errors import InputError
from dmc.sweep.rows import METRICS
from dmc.sweep.spec import SweepSpec


def schema(spec: SweepSpec, urdf_sha256: str = "") -> pa.Schema:
    """Columns: row, the swept fields, case, status, constraint, violation, message, the
    metrics, solve_s, iterations, warm_started."""
    fields = [pa.field("row", pa.int64())]
    for name, values in spec.axes:
        v = values[0]
        kind = (
            pa.string() if isinstance(v, str) else pa.bool_() if isinstance(v, bool)
            else pa.int64() if isinstance(v, int) else pa.float64()
        )  # fmt: skip
        fields.append(pa.field(name, kind))
    fields += [
        pa.field("case", pa.string()),
        pa.field("status", pa.string()),
        pa.field("constraint", pa.string()),
        pa.field("violation", pa.float64()),
        pa.field("message", pa.string()),
        *(pa.field(k, pa.float64()) for k in METRICS),
        pa.field("solve_s", pa.float64()),
        pa.field("iterations", pa.int64()),
        pa.field("warm_started", pa.bool_()),
    ]
    meta = {
        "dmc_sweep_spec": json.dumps(spec.to_dict()),
        "dmc_sweep_digest": spec.digest,
        "dmc_sweep_urdf_sha256": urdf_sha256,
    }
    return pa.schema(fields, metadata=meta)


class ResultStore:
    """The results of one sweep at ``path`` (see the module docstring)."""

    def __init__(self, path: str | Path, spec: SweepSpec, urdf_sha256: str = "") -> None:
        self.path = Path(path)
        self.spec = spec
        self.urdf_sha256 = urdf_sha256
        self.schema = schema(spec, urdf_sha256)
        self.parts = self.path.with_name(self.path.name + ".parts")

    def _check(self, table: pa.Table, where: Path) -> None:
        meta = table.schema.metadata or {}
        digest = meta.get(b"dmc_sweep_digest", b"").decode()
        if digest != self.spec.digest:
            raise InputError(
                "--out",
                f"{where} holds the results of another sweep (its spec differs from this one): "
                "choose another --out, or delete the file to start over",
            )
        sha = meta.get(b"dmc_sweep_urdf_sha256", b"").decode()
        if sha and self.urdf_sha256 and sha != self.urdf_sha256:
            raise InputError(
                "--urdf",
                f"{where} holds this sweep's results for another chaser (URDF SHA-256 "
                f"{sha[:12]}..., this one {self.urdf_sha256[:12]}...): choose another --out",
            )

    def _tables(self) -> list[pa.Table]:
        out = []
        if self.path.exists():
            try:
                t = pq.read_table(self.path)
            except (pa.ArrowInvalid, OSError) as exc:
                raise InputError(
                    "--out", f"{self.path}: not a readable Parquet file ({exc})"
                ) from None
            self._check(t, self.path)
            out.append(t.cast(self.schema))
        if self.parts.is_dir():
            for f in sorted(self.parts.glob("*.parquet")):
                t = pq.read_table(f)
                self._check(t, f)
                out.append(t.cast(self.schema))
        return out

    def done_rows(self) -> set[int]:
        """Rows already solved (in RESULTS.parquet or in finished parts)."""
        rows: set[int] = set()
        for t in self._tables():
            rows.update(t.column("row").to_pylist())
        return rows

    def add(self, records: list[dict[str, Any]]) -> None:
        """Record a finished task's rows (atomically)."""
        if not records:
            return
        self.parts.mkdir(parents=True, exist_ok=True)
        table = pa.Table.from_pylist(records, schema=self.schema)
        name = f"{records[0]['row']:08d}-{uuid.uuid4().hex[:8]}"
        tmp = self.parts / f".{name}.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, self.parts / f"{name}.parquet")

    def consolidate(self) -> pa.Table:
        """Merge everything into RESULTS.parquet (sorted by row, one record per row)."""
        tables = self._tables()
        table = pa.concat_tables(tables) if tables else self.schema.empty_table()
        rows = table.column("row").to_pylist()
        keep, seen = [], set()
        for i in sorted(range(len(rows)), key=lambda i: rows[i]):
            if rows[i] not in seen:
                seen.add(rows[i])
                keep.append(i)
        table = table.take(keep).replace_schema_metadata(self.schema.metadata)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(f".{self.path.name}.{uuid.uuid4().hex[:8]}.tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, self.path)
        if self.parts.is_dir():
            shutil.rmtree(self.parts, ignore_errors=True)
        return table
