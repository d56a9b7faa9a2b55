"""The rows of a sweep: columns, their stored values, the atomic CSV and Parquet files.

One rule turns a row into what every table stores (:func:`stored_value`, the project's no-NaN
rule): a missing or non-finite number is an empty cell in the CSV, a null in Parquet and
``null`` in the journal (:mod:`biped_pin.studies.journal`, one JSON line per finished point);
the row keeps its ``status`` and ``reason``. In memory a row's missing number is NaN
(:func:`empty_outcome`; :func:`loaded_row` turns a stored null back into it). The CSV
``<name>.csv`` is rewritten from the rows with :func:`biped_pin.output.write_text_atomic`, so a
reader always sees a complete table (its first line is biped_pin's ``#`` header: read it with
``pandas.read_csv(path, comment="#")``). Where ``pyarrow`` is installed (the ``cluster`` and
``test`` extras), ``rows.parquet`` is written beside it the same way, with the same columns
typed by :func:`column_types`. The CSV stays the primary file: a core install writes only the CSV.
"""

from __future__ import annotations

import csv
import importlib.util
import io
import json
import math
import numbers
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from biped_pin import __version__
from biped_pin.output import (
    PARQUET_STAMP_KEY,
    parquet_data,
    path_inside,
    stamp,
    stamp_parquet_header,
    write_bytes_atomic,
    write_text_atomic,
)

#: A point's robustness figures (:mod:`biped_pin.studies.point_robustness`; NaN unless [base]
#: ``robustness = true``): survivable step down/up [m], pushes +x/-x [N s], smallest mu, GSN of a ground
#: step [per m] and of a push [per N s].
ROBUSTNESS_COLUMNS: tuple[str, ...] = (
    "survives_step_down_m",
    "survives_step_up_m",
    "survives_push_forward_Ns",
    "survives_push_backward_Ns",
    "survives_mu_min",
    "gsn_ground_height",
    "gsn_push",
)

#: Result columns of every row, after the point index and the parameters.
OUTCOME_COLUMNS: tuple[str, ...] = (
    "status",  # stable | unstable | infeasible | failed | timeout | worker died
    "feasible",
    "stable",
    "spectral_radius",
    "cost_int_u4",
    "cost_of_transport_mech",
    "cost_of_transport_elec",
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
    *ROBUSTNESS_COLUMNS,
)

#: Columns that record how a point ran, not what it computed (they differ between runs).
RUN_COLUMNS: tuple[str, ...] = ("attempts", "elapsed_s", "worker", "peak_rss_mb")

#: Statuses that count as failures in the progress line.
FAILED_STATUSES = frozenset({"failed", "timeout", "worker died"})


def empty_outcome(status: str, reason: str) -> dict[str, Any]:
    """A row's outcome when the point computed nothing (NaN numbers, the status and reason)."""
    row: dict[str, Any] = dict.fromkeys(OUTCOME_COLUMNS, math.nan)
    row.update(status=status, feasible=False, stable=False, reason=reason, warm_from="", solution="")
    return row


#: Type of every column that is not a float (``int``, ``bool`` or ``str``); the others are floats.
_NON_FLOAT: Mapping[str, type] = {
    "point": int,
    "attempts": int,
    "status": str,
    "feasible": bool,
    "stable": bool,
    "reason": str,
    "warm_from": str,
    "solution": str,
    "worker": str,
}


def columns(parameter_names: Sequence[str]) -> tuple[str, ...]:
    """All columns of a sweep over ``parameter_names``."""
    return ("point", *parameter_names, *OUTCOME_COLUMNS, *RUN_COLUMNS)


def column_types(parameter_names: Sequence[str]) -> dict[str, type]:
    """Column -> ``int``, ``bool``, ``str`` or ``float`` (the parameters are floats)."""
    return {c: _NON_FLOAT.get(c, float) for c in columns(parameter_names)}


def stored_value(value: object) -> object:
    """What a table stores for ``value``: None for a missing or non-finite number (the no-NaN
    rule), a plain ``int`` / ``float`` for any other number (numpy's too), else ``value``."""
    if value is None or isinstance(value, bool) or not isinstance(value, numbers.Real):
        return value
    if isinstance(value, numbers.Integral):
        return int(value)
    number = float(value)
    return number if math.isfinite(number) else None


def journal_line(row: Mapping[str, Any]) -> str:
    """The journal's line of ``row``: strict JSON (no NaN/Infinity tokens), one line with its newline."""
    stored = {k: stored_value(v) for k, v in row.items()}
    return json.dumps(stored, default=str, allow_nan=False) + "\n"


def loaded_row(row: Mapping[str, Any], parameter_names: Sequence[str]) -> dict[str, Any]:
    """A stored row back in memory: a null number column is NaN again (see the module docstring)."""
    types = column_types(parameter_names)
    return {k: math.nan if v is None and types.get(k) is float else v for k, v in row.items()}


def _cell(value: object) -> str:
    value = stored_value(value)
    if isinstance(value, float):
        return repr(value)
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


def parquet_available() -> bool:
    """True when ``pyarrow`` is installed (then the sweep writes ``rows.parquet`` too)."""
    return importlib.util.find_spec("pyarrow") is not None


def _typed(value: object, kind: type) -> object:
    if kind is str:
        return _cell(value)  # the CSV's text of it
    value = stored_value(value)
    if value is None or value == "":
        return None
    return kind(value)


def parquet_bytes(rows: Iterable[Mapping[str, Any]], parameter_names: Sequence[str], name: str) -> bytes:
    """The stamped Parquet file of ``rows`` (sorted by point index; see the module docstring)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrow = {int: pa.int64(), bool: pa.bool_(), str: pa.string(), float: pa.float64()}
    types = column_types(parameter_names)
    ordered = sorted(rows, key=lambda r: int(r["point"]))
    table = pa.table({c: pa.array([_typed(r.get(c), t) for r in ordered], type=arrow[t]) for c, t in types.items()})

    def encoded(metadata: dict[str, str] | None) -> bytes:
        buf = io.BytesIO()
        pq.write_table(table.replace_schema_metadata(metadata), buf)
        return buf.getvalue()

    plain = encoded(None)
    header = stamp_parquet_header(plain, f"biped_pin {__version__} sweep {name}", kind="sweep")
    stamped = encoded({PARQUET_STAMP_KEY: header})
    if parquet_data(stamped) != parquet_data(plain):  # the stamp would not verify: a later rewrite is refused
        raise RuntimeError("pyarrow encoded the same columns differently twice; cannot stamp rows.parquet")
    return stamped


def write_tables(
    folder: Path, rows: Mapping[int, Mapping[str, Any]], parameter_names: Sequence[str], name: str
) -> None:
    """Writes ``<name>.csv`` and, with pyarrow, ``rows.parquet``, each completely or not at all.

    Raises:
        OutputError: ``<name>.csv`` would lie outside ``folder`` (the spec validates the name; this
            is the defence behind it).
    """
    write_csv(path_inside(folder, f"{name}.csv"), rows.values(), parameter_names, name)
    if parquet_available():
        write_bytes_atomic(folder / "rows.parquet", parquet_bytes(rows.values(), parameter_names, name))
