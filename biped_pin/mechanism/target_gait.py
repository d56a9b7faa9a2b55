r"""Target gait for kinematic synthesis (paper, Sec. II-A): femur and tibia angles over a stride.

A :class:`TargetGait` holds one leg's absolute segment angles over one stride, sampled at
increasing stride phases in ``[0, 1)``; phase 0 is the leg's touchdown (the start of its stance
step). Angles are in the world frame of :mod:`biped_pin.conventions` (x forward, counter-clockwise
from +x) [rad]:

* femur: angle of the hip -> knee vector (the paper's :math:`\vec r_m`, :math:`\vartheta_m`);
* tibia: angle of the knee -> foot vector (:math:`\vec r_9`, :math:`\vartheta_9`).

Interpolation between the samples is a **periodic cubic spline** (``scipy`` ``CubicSpline`` with
``bc_type="periodic"``) through the samples and the closing point ``(1, value at phase 0)``: the
stride is closed on its first sample, so the target is a smooth (C^2) periodic function of phase.

Sources: :func:`winter_target` (Winter 2009 human walking, shipped with the package) and
:func:`load_target_csv` (a user's file; :func:`save_target_csv` writes the same format).
"""

from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline

from biped_pin._common import read_text, readonly
from biped_pin.errors import TargetGaitError

__all__ = [
    "MIN_SAMPLES",
    "StepTargets",
    "TargetGait",
    "load_target_csv",
    "parse_target_csv",
    "save_target_csv",
    "winter_target",
]

FloatArray = NDArray[np.float64]

#: Fewest samples accepted over one stride (a periodic cubic spline needs a few; a useful
#: target needs many more).
MIN_SAMPLES: int = 8

#: Columns of the user CSV format written by :func:`save_target_csv`.
USER_COLUMNS: tuple[str, str, str] = ("phase", "femur_deg", "tibia_deg")

#: Columns that identify the Winter (2009) table format.
WINTER_COLUMNS: tuple[str, ...] = ("time_s", "event", "thigh_deg", "shank_deg")

_WINTER_RESOURCE = "winter2009_walking_stride.csv"


@dataclass(frozen=True)
class StepTargets:
    """Targets of one biped step, sampled at the step progress ``s`` (paper, eqs. (15), (17)).

    Attributes:
        s: Step progress, shape (n,), from 0 (touchdown) to 1 (next touchdown) [-].
        stance_femur: Stance-leg femur angle over the step, (n,) [rad].
        stance_tibia: Stance-leg tibia angle over the step, (n,) [rad].
        swing_femur: Swing-leg femur angle over the same step, (n,) [rad].
        swing_tibia: Swing-leg tibia angle over the same step, (n,) [rad].
    """

    s: FloatArray
    stance_femur: FloatArray
    stance_tibia: FloatArray
    swing_femur: FloatArray
    swing_tibia: FloatArray


@dataclass(frozen=True, eq=False)
class TargetGait:
    """One leg's target segment angles over one stride.

    Attributes:
        phase: Stride phase of each sample, shape (n,), strictly increasing in [0, 1); 0 is the
            leg's touchdown [-].
        femur: Absolute femur (hip -> knee) angle at each sample, (n,) [rad].
        tibia: Absolute tibia (knee -> foot) angle at each sample, (n,) [rad].
        source: Where the target came from (file name or description).
        stride_time: Duration of the stride if known [s], else None.

    Raises:
        TargetGaitError: Arrays of different lengths, fewer than :data:`MIN_SAMPLES` samples,
            non-finite values, or a phase that is not strictly increasing in [0, 1).
    """

    phase: FloatArray
    femur: FloatArray
    tibia: FloatArray
    source: str = "array"
    stride_time: float | None = None
    _splines: tuple[CubicSpline, CubicSpline] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        arrays = {}
        for name in ("phase", "femur", "tibia"):
            try:
                value = np.asarray(getattr(self, name), dtype=float)
            except (TypeError, ValueError) as e:
                raise TargetGaitError(f"target gait ({self.source}): {name} must be numeric: {e}") from e
            if value.ndim != 1:
                raise TargetGaitError(f"target gait ({self.source}): {name} must be 1-D, got shape {value.shape}")
            if not np.all(np.isfinite(value)):
                k = int(np.flatnonzero(~np.isfinite(value))[0])
                raise TargetGaitError(
                    f"target gait ({self.source}): {name}[{k}] = {value[k]} is not finite; "
                    "every sample must be a finite number"
                )
            arrays[name] = value
        n = arrays["phase"].size
        if arrays["femur"].size != n or arrays["tibia"].size != n:
            raise TargetGaitError(
                f"target gait ({self.source}): phase, femur and tibia must have the same length, got "
                f"{n}, {arrays['femur'].size}, {arrays['tibia'].size}"
            )
        if n < MIN_SAMPLES:
            raise TargetGaitError(
                f"target gait ({self.source}): {n} samples, need at least {MIN_SAMPLES} over one stride"
            )
        phase = arrays["phase"]
        if phase[0] < 0.0 or phase[-1] >= 1.0:
            raise TargetGaitError(
                f"target gait ({self.source}): phase must lie in [0, 1), got {phase[0]} .. {phase[-1]}; "
                "give one stride starting at touchdown, without repeating phase 1"
            )
        steps = np.diff(phase)
        if np.any(steps <= 0.0):
            k = int(np.flatnonzero(steps <= 0.0)[0])
            raise TargetGaitError(
                f"target gait ({self.source}): phase must be strictly increasing, but phase[{k + 1}] = "
                f"{phase[k + 1]} <= phase[{k}] = {phase[k]}"
            )
        if self.stride_time is not None and not (math.isfinite(self.stride_time) and self.stride_time > 0.0):
            raise TargetGaitError(
                f"target gait ({self.source}): stride_time must be positive or None, got {self.stride_time!r}"
            )
        for name, value in arrays.items():
            object.__setattr__(self, name, readonly(value))
        object.__setattr__(self, "_splines", (self._closed_spline(self.femur), self._closed_spline(self.tibia)))

    def _closed_spline(self, angle: FloatArray) -> CubicSpline:
        unwrapped = np.unwrap(angle)
        x = np.append(self.phase, self.phase[0] + 1.0)
        y = np.append(unwrapped, unwrapped[0])
        return CubicSpline(x, y, bc_type="periodic")

    def _evaluate(self, k: int, phase: ArrayLike, derivative: int) -> FloatArray:
        p = np.asarray(phase, dtype=float)
        x0 = self.phase[0]
        return np.asarray(self._splines[k]((p - x0) % 1.0 + x0, derivative), dtype=float)

    def femur_at(self, phase: ArrayLike, derivative: int = 0) -> FloatArray:
        """Femur angle [rad] (or its ``derivative``-th phase derivative) at any phase (periodic)."""
        return self._evaluate(0, phase, derivative)

    def tibia_at(self, phase: ArrayLike, derivative: int = 0) -> FloatArray:
        """Tibia angle [rad] (or its ``derivative``-th phase derivative) at any phase (periodic)."""
        return self._evaluate(1, phase, derivative)

    def step_targets(self, n: int = 101) -> StepTargets:
        """Stance- and swing-leg targets over one biped step, at ``n`` values of s in [0, 1].

        Mapping, **uniform in time**: a step is half a stride, ``phase = s / 2`` for the stance leg
        (stride phase 0 .. 0.5) and ``phase = 1/2 + s / 2`` for the swing leg, which under
        left-right symmetry is the same leg half a stride later (phase 0.5 .. 1). A point-foot
        biped has an instantaneous double support, so its step ends where the human's other foot
        lands (about phase 0.5); the human's double support (about phase 0.5 .. 0.61 of Winter's
        stride, whose stance lasts 61 %) is therefore part of this leg's *swing* target. The
        stance target is not stretched to 61 % of the stride.

        Args:
            n: Number of samples, at least 2.

        Returns:
            The step targets at ``s = linspace(0, 1, n)``.
        """
        if n < 2:
            raise ValueError(f"n must be >= 2, got {n}")
        s = np.linspace(0.0, 1.0, n)
        stance, swing = 0.5 * s, 0.5 + 0.5 * s
        return StepTargets(
            s=readonly(s),
            stance_femur=readonly(self.femur_at(stance)),
            stance_tibia=readonly(self.tibia_at(stance)),
            swing_femur=readonly(self.femur_at(swing)),
            swing_tibia=readonly(self.tibia_at(swing)),
        )


# ---------------------------------------------------------------------------------------------
# CSV loading (the only file I/O of this module).


def _fail(source: str, row: int | None, problem: str, fix: str) -> TargetGaitError:
    where = f"{source}, row {row}" if row is not None else source
    return TargetGaitError(f"{where}: {problem}. {fix}")


def _numbered_rows(reader, source: str):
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
    times = []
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
    text = read_text(path, TargetGaitError, "the target-gait file", encoding="utf-8-sig")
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
