"""The rows of a sweep: columns, the append-only journal and the atomic CSV.

Every finished point is one JSON line appended to ``rows.jsonl`` (flushed and fsynced; a
half-written last line, left by a killed run, is ignored when the sweep resumes). The CSV
``<name>.csv`` is rewritten from the rows with :func:`biped_pin.output.write_text_atomic`, so a
reader always sees a complete table (its first line is biped_pin's ``#`` header: read it with
``pandas.read_csv(path, comment="#")``).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from biped_pin import __version__
from biped_pin.output import stamp, write_text_atomic

#: Result columns of every row, after the point index and the parameters.
OUTCOME_COLUMNS: tuple[str, ...] = (
    "status",  # stable | unstable | infeasible | failed | timeout | worker died
    "feasible",
    "stable",
    "spectral_radius",
    "cost_int_u4",
    "peak_torque_Nm",
    "peak_power_W",
    "max_friction_ratio",
    "min_normal_grf_N",
    "step_time_s",
    "walking_rate_mps",
    "femur_mass_kg",
    "tibia_mass_kg",
    "reason",
    "warm_from",
    "solution",
)

#: Columns that record how a point ran, not what it computed (they differ between runs).
RUN_COLUMNS: tuple[str, ...] = ("attempts", "elapsed_s", "worker")

#: Statuses that count as failures in the progress line.
FAILED_STATUSES = frozenset({"failed", "timeout", "worker died"})


def empty_outcome(status: str, reason: str) -> dict[str, Any]:
    """A row's outcome when the point computed nothing (NaN numbers, the status and reason)."""
    row: dict[str, Any] = dict.fromkeys(OUTCOME_COLUMNS, math.nan)
    row.update(status=status, feasible=False, stable=False, reason=reason, warm_from="", solution="")
    return row


def columns(parameter_names: Sequence[str]) -> tuple[str, ...]:
    """All columns of a sweep over ``parameter_names``."""
    return ("point", *parameter_names, *OUTCOME_COLUMNS, *RUN_COLUMNS)


def append_row(path: Path, row: Mapping[str, Any]) -> None:
    """Appends one row to the journal as one JSON line, flushed to disk."""
    line = json.dumps(row, default=str, allow_nan=True) + "\n"
    with open(path, "a", encoding="utf-8") as f:
        f.write(line)
        f.flush()
        os.fsync(f.fileno())


def read_rows(path: Path) -> dict[int, dict[str, Any]]:
    """The journal's rows by point index (a torn last line is skipped; a later row wins)."""
    rows: dict[int, dict[str, Any]] = {}
    if not path.exists():
        return rows
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(row, dict) and isinstance(row.get("point"), int):
            rows[row["point"]] = row
    return rows


def _cell(value: object) -> str:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else repr(value)
    return "" if value is None else str(value)


def csv_text(rows: Iterable[Mapping[str, Any]], parameter_names: Sequence[str], name: str) -> str:
    """The stamped CSV of ``rows`` (sorted by point index)."""
    cols = columns(parameter_names)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(cols)
    for row in sorted(rows, key=lambda r: int(r["point"])):
        writer.writerow([_cell(row.get(c)) for c in cols])
    return stamp(buf.getvalue(), "#", f"biped_pin {__version__} sweep {name}", kind="sweep")


def write_csv(path: Path, rows: Iterable[Mapping[str, Any]], parameter_names: Sequence[str], name: str) -> Path:
    """Writes the CSV completely or not at all (replaces only a file biped_pin wrote)."""
    return write_text_atomic(path, csv_text(rows, parameter_names, name))
