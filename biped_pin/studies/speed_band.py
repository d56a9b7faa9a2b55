"""Both ends of the stable speed band, by bisection, with what limits each end.

From a walking rate where the point is stable, each end is bracketed between the last stable
and the first failing rate found by bisection until the bracket is at most ``2 tol`` wide, so
the end lies within ``tol`` of the bracket's middle. Every evaluation is one sweep point
(:data:`biped_pin.studies.executors.PointFn`), warm-started from the nearest stable rate so far;
the failing side's row says why the band ends there (:func:`limit_of`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from biped_pin.errors import SweepSpecError
from biped_pin.studies.executors import PointFn, run_point

#: Row reason keywords -> what limits the band (first match wins).
_LIMITS: tuple[tuple[str, str], ...] = (
    ("CG3", "friction (CG3: the stance foot slips on the full-order orbit)"),
    ("CG2", "normal force (CG2: the stance foot lifts on the full-order orbit)"),
    ("CG1", "CG1 (theta not monotonic on the full-order orbit)"),
    ("friction", "friction (IN1)"),
    ("normal_force", "normal force (IN1)"),
    ("power", "power (IN2)"),
    ("monotonicity", "CG1 (monotonic h_d)"),
    ("theta_dot", "thetadot^- at its bound"),
    ("walking_rate", "no double support at this step length (EQ1)"),
    ("step_time", "EQ1 step time"),
    ("periodicity", "no periodic gait (EQ2)"),
    ("clearance", "swing clearance"),
    ("unstable", "instability (full-order spectral radius >= 1)"),
)


def limit_of(row: Mapping[str, Any]) -> str:
    """What a failing row says limits the gait (a short class, else its status and reason)."""
    reason = str(row.get("reason", ""))
    first = reason.split(",")[0]  # the largest violation comes first
    for key, label in _LIMITS:
        if key in first:
            return label
    if row.get("status") == "unstable":
        return "instability (full-order spectral radius >= 1)"
    return f"{row.get('status')}: {reason}"


@dataclass(frozen=True)
class BandEnd:
    """One end of the stable band.

    Attributes:
        stable_rate: The last stable walking rate found [m/s].
        failing_rate: The first failing one beyond it [m/s] (None: the search bound is stable).
        limit: What fails at ``failing_rate``.
        row: The failing row (or the stable one at the search bound).
    """

    stable_rate: float
    failing_rate: float | None
    limit: str
    row: Mapping[str, Any]

    @property
    def rate(self) -> float:
        """The end's estimate: middle of the bracket [m/s] (within the tolerance)."""
        return self.stable_rate if self.failing_rate is None else 0.5 * (self.stable_rate + self.failing_rate)


def _evaluate(
    point_fn: PointFn,
    params: Mapping[str, float],
    base: Mapping[str, Any],
    rate: float,
    warm: tuple[float, ...] | None,
    timeout: float | None,
) -> dict[str, Any]:
    return run_point(point_fn, 0, {**params, "walking_rate": rate}, dict(base), warm, timeout)


def _solution(row: Mapping[str, Any]) -> tuple[float, ...] | None:
    text = row.get("solution")
    return tuple(json.loads(text)) if text else None


def band_end(
    point_fn: PointFn,
    base: Mapping[str, Any],
    start: Mapping[str, Any],
    bound: float,
    tol: float = 0.01,
    params: Mapping[str, float] | None = None,
    timeout: float | None = None,
    log: Callable[[float, Mapping[str, Any]], None] | None = None,
) -> BandEnd:
    """The end of the stable band between ``start`` (a stable row at its walking rate) and ``bound``.

    Raises:
        SweepSpecError: ``start`` is not stable, or ``tol`` is not positive.
    """
    if start.get("status") != "stable":
        raise SweepSpecError(
            f"speed band: the start rate {start.get('walking_rate')} is not stable ({start.get('reason')})"
        )
    if not tol > 0.0:
        raise SweepSpecError(f"speed band: tol must be > 0 m/s, got {tol!r}")
    params = dict(params or {})
    good_rate, good = float(start["walking_rate"]), start
    row = _evaluate(point_fn, params, base, bound, _solution(good), timeout)
    if log is not None:
        log(bound, row)
    if row.get("status") == "stable":
        return BandEnd(bound, None, "search bound reached, still stable", row)
    bad_rate, bad = bound, row
    while abs(bad_rate - good_rate) > 2.0 * tol:
        mid = 0.5 * (good_rate + bad_rate)
        row = _evaluate(point_fn, params, base, mid, _solution(good), timeout)
        if log is not None:
            log(mid, row)
        if row.get("status") == "stable":
            good_rate, good = mid, row
        else:
            bad_rate, bad = mid, row
    return BandEnd(good_rate, bad_rate, limit_of(bad), bad)


def speed_band(
    point_fn: PointFn,
    base: Mapping[str, Any],
    rate: float,
    low: float,
    high: float,
    tol: float = 0.01,
    params: Mapping[str, float] | None = None,
    timeout: float | None = None,
) -> tuple[Mapping[str, Any], BandEnd | None, BandEnd | None]:
    """(row at ``rate``, lower end, upper end) of the stable band searched in [low, high] [m/s].

    The ends are None when ``rate`` itself is not stable (the row says why).
    """
    if not low < rate < high or not all(math.isfinite(v) for v in (low, rate, high)):
        raise SweepSpecError(f"speed band: need low < rate < high, got {low!r}, {rate!r}, {high!r}")
    start = _evaluate(point_fn, dict(params or {}), base, rate, None, timeout)
    if start.get("status") != "stable":
        return start, None, None
    lower = band_end(point_fn, base, start, low, tol, params, timeout)
    upper = band_end(point_fn, base, start, high, tol, params, timeout)
    return start, lower, upper
