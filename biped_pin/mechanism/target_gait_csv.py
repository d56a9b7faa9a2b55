"""Target-gait CSV files (the only file I/O of the target gait): the user and Winter formats, the shipped stride.

Parses, loads and saves :class:`~biped_pin.mechanism.target_gait.TargetGait` as CSV, and gives
:func:`winter_target` (Winter 2009 human walking, shipped with the package).
"""

from __future__ import annotations

import _csv  # the type of csv.reader(...) (annotations only)
import csv
import io
import math
import os
from collections.abc import Iterator
from importlib import resources
from pathlib import Path

import numpy as np

from biped_pin._checks import PATH, door
from biped_pin._common import read_text
from biped_pin.errors import TargetGaitError
from biped_pin.mechanism.target_gait import MIN_SAMPLES, TargetGait

__all__ = [
    "load_target_csv",
    "parse_target_csv",
    "save_target_csv",
    "winter_target",
]

#: Columns of the user CSV format written by :func:`save_target_csv`.
USER_COLUMNS: tuple[str, str, str] = ("phase", "femur_deg", "tibia_deg")

#: Columns that identify the Winter (2009) table format.
WINTER_COLUMNS: tuple[str, ...] = ("time_s", "event", "thigh_deg", "shank_deg")

_WINTER_RESOURCE = "winter2009_walking_stride.csv"


# ---------------------------------------------------------------------------------------------
# CSV loading (the only file I/O of this module).


def _fail(source: str, row: int | None, problem: str, fix: str) -> TargetGaitError:
    where = f"{source}, row {row}" if row is not None else source
    return TargetGaitError(f"{where}: {problem}. {fix}")


def _numbered_rows(reader: _csv.Reader, source: str) -> Iterator[tuple[int, list[str]]]:
    """(1-based line number, cells) of ``reader``; a malformed row is a TargetGaitError naming it."""
    while True:
        try:
            cells = next(reader)
        except StopIteration:
            return
        except csv.Error as e:
            raise _fail(source, reader.line_num, f"not a CSV row ({e})", "Write plain comma-separated numbers.") from e
        yield reader.line_num, cells


def _read_rows(text: str, source: str) -> tuple[list[str], list[tuple[int, dict[str, str]]]]:
    """Header and data rows with their 1-based line numbers; '#' lines and blank lines skipped."""
    header: list[str] | None = None
    rows: list[tuple[int, dict[str, str]]] = []
    reader = csv.reader(io.StringIO(text, newline=""))  # "" : a lone \r ends a row, as in the CSV standard
    for line_no, cells in _numbered_rows(reader, source):
        if not cells or all(not c.strip() for c in cells) or cells[0].lstrip().startswith("#"):
            continue
        cells = [c.strip() for c in cells]
        if header is None:
            header = cells
            continue
        if len(cells) != len(header):
            raise _fail(
                source,
                line_no,
                f"{len(cells)} cells but the header has {len(header)} ({', '.join(header)})",
                "Give every row one value per header column.",
            )
        rows.append((line_no, dict(zip(header, cells, strict=True))))
    if header is None:
        raise _fail(
            source, None, "the file is empty", f"Write a header line {','.join(USER_COLUMNS)} and one row per sample."
        )
    return header, rows


def _number(source: str, line_no: int, column: str, cell: str) -> float:
    try:
        value = float(cell)
    except ValueError:
        raise _fail(
            source,
            line_no,
            f"column '{column}' value {cell!r} is not a number",
            "Use a plain decimal number such as 12.5 (degrees for *_deg columns).",
        ) from None
    if not math.isfinite(value):
        raise _fail(
            source, line_no, f"column '{column}' value {cell!r} is not finite", "Replace it by a finite number."
        )
    return value


def _check_count(source: str, count: int, what: str) -> None:
    if count < MIN_SAMPLES:
        raise _fail(
            source,
            None,
            f"{count} data rows {what}, need at least {MIN_SAMPLES}",
            "Sample the stride more densely (a few dozen rows is typical).",
        )


def _parse_user(source: str, rows: list[tuple[int, dict[str, str]]]) -> TargetGait:
    phase, femur_deg, tibia_deg = [], [], []
    previous: float | None = None
    for line_no, row in rows:
        p = _number(source, line_no, "phase", row["phase"])
        if not 0.0 <= p < 1.0:
            raise _fail(
                source,
                line_no,
                f"phase {p} is outside [0, 1)",
                "Phase is (t - t_touchdown) / T_stride; do not repeat phase 1.",
            )
        if previous is not None and p <= previous:
            raise _fail(
                source,
                line_no,
                f"phase {p} is not greater than the previous row's {previous}",
                "Sort the rows by phase and remove duplicates (phase must be strictly increasing).",
            )
        previous = p
        phase.append(p)
        femur_deg.append(_number(source, line_no, "femur_deg", row["femur_deg"]))
        tibia_deg.append(_number(source, line_no, "tibia_deg", row["tibia_deg"]))
    _check_count(source, len(rows), "in the stride")
    return TargetGait(phase=np.asarray(phase), femur=np.radians(femur_deg), tibia=np.radians(tibia_deg), source=source)


def _parse_winter(source: str, rows: list[tuple[int, dict[str, str]]]) -> TargetGait:
    """Winter-table format: the stride between the first two 'HCR' (heel contact) events."""
    hcr = [i for i, (_, row) in enumerate(rows) if row["event"].upper() == "HCR"]
    if len(hcr) < 2:
        raise _fail(
            source,
            None,
            f"found {len(hcr)} 'HCR' event(s) in column 'event', need two",
            "Mark the stance leg's heel contact at the start and at the end of the stride with HCR.",
        )
    first, last = hcr[0], hcr[1]
    _check_count(source, last - first, "between the two HCR events")
    times: list[float] = []
    for line_no, row in rows[first : last + 1]:
        t = _number(source, line_no, "time_s", row["time_s"])
        if times and t <= times[-1]:
            raise _fail(
                source,
                line_no,
                f"time_s {t} is not greater than the previous row's {times[-1]}",
                "Sort the rows by time.",
            )
        times.append(t)
    t0, stride_time = times[0], times[-1] - times[0]
    thigh = [_number(source, n, "thigh_deg", r["thigh_deg"]) for n, r in rows[first:last]]
    shank = [_number(source, n, "shank_deg", r["shank_deg"]) for n, r in rows[first:last]]
    phase = (np.asarray(times[:-1]) - t0) / stride_time
    return TargetGait(
        phase=phase,
        femur=np.radians(np.asarray(thigh) - 180.0),
        tibia=np.radians(np.asarray(shank) - 180.0),
        source=source,
        stride_time=float(stride_time),
    )


def parse_target_csv(text: str, source: str = "<string>") -> TargetGait:
    """Parses target-gait CSV text (format of :func:`load_target_csv`); ``source`` names it in errors."""
    header, rows = _read_rows(text, source)
    if all(c in header for c in USER_COLUMNS):
        return _parse_user(source, rows)
    if all(c in header for c in WINTER_COLUMNS):
        return _parse_winter(source, rows)
    needed = WINTER_COLUMNS if any(c in header for c in ("thigh_deg", "shank_deg")) else USER_COLUMNS
    missing = [c for c in needed if c not in header]
    raise _fail(
        source,
        1,
        f"missing column(s) {', '.join(missing)} (header has: {', '.join(header)})",
        f"The header must name the columns {','.join(USER_COLUMNS)} (user format) or "
        f"{','.join(WINTER_COLUMNS)} (Winter table format).",
    )


@door(path=PATH)
def load_target_csv(path: str | os.PathLike[str]) -> TargetGait:
    """Loads a target gait from a CSV file.

    Two formats, told apart by the header (first non-comment line; lines starting with '#' and
    blank lines are ignored, extra columns are ignored):

    * **user format** (what :func:`save_target_csv` writes), one stride, one row per sample::

          phase,femur_deg,tibia_deg
          0.0,-70.4,-69.8
          0.0145,-70.7,-71.8
          ...

      ``phase`` = (t - t_touchdown) / T_stride, strictly increasing in [0, 1), starting at the
      stance leg's touchdown (do not repeat phase 1: the stride is closed periodically);
      ``femur_deg`` = absolute angle of the hip -> knee vector, ``tibia_deg`` = knee -> foot,
      counter-clockwise from the walking direction +x with y up [deg] (a leg hanging straight
      down is -90).
    * **Winter table format** (``time_s,event,thigh_deg,shank_deg`` among the columns, as in
      the package's ``winter2009_walking_stride.csv``): the stride runs from the first row whose
      ``event`` is ``HCR`` to the next one (exclusive); femur = thigh_deg - 180, tibia =
      shank_deg - 180 (Winter's segments point distal -> proximal).

    Args:
        path: CSV file.

    Returns:
        The target gait, ``source`` = the file name.

    Raises:
        TargetGaitError: The file cannot be read, a column is missing, a cell is not a finite
            number, the phase (or time) is not strictly increasing or outside [0, 1), or there are
            fewer than :data:`MIN_SAMPLES` rows. The message names the file and the row.
    """
    source = os.fspath(path)
    text = read_text(source, TargetGaitError, "the target-gait file", encoding="utf-8-sig")
    return parse_target_csv(text, source)


def save_target_csv(target: TargetGait, path: str | os.PathLike[str]) -> Path:
    """Writes ``target`` in the user CSV format of :func:`load_target_csv` (degrees, 17 digits).

    Returns:
        The path written.
    """
    out = Path(path)
    lines = [f"# biped_pin target gait; source: {target.source}", ",".join(USER_COLUMNS)]
    for p, f, t in zip(target.phase, np.degrees(target.femur), np.degrees(target.tibia), strict=True):
        lines.append(f"{float(p)!r},{float(f)!r},{float(t)!r}")
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return out


def winter_target() -> TargetGait:
    """Human walking stride of Winter (2009), Appendix A, shipped as package data.

    The stride is right heel contact frame 28 -> frame 97 (69 samples, frames 28 .. 96, stride
    time 0.987 s, cadence about 2.03 steps/s); femur = thigh_deg - 180, tibia = shank_deg - 180
    [converted to rad]; phase = (t - t_HCR) / T_stride. The recorded angles at frame 97 differ
    from frame 28 by about 1 deg (one stride of one subject is not exactly periodic); the
    periodic interpolation closes the stride on frame 28.
    """
    text = resources.files("biped_pin").joinpath("data").joinpath(_WINTER_RESOURCE).read_text(encoding="utf-8")
    gait = parse_target_csv(text, source=f"biped_pin/data/{_WINTER_RESOURCE}")
    return gait
