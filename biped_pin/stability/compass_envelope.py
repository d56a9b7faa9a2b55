"""The walking envelope of the passive compass gait: its period-one gaits over a range of slopes.

A passive walker has no gait to choose: on each slope its limit cycle is the gait (Goswami et al.,
1996: one stable period-one cycle on shallow slopes, a period-doubling cascade past a critical
slope). Its envelope in (step length, step rate) is therefore a curve parameterised by the slope,
and the project traces it by natural continuation: the first slope from the warm-up walk of
:func:`~biped_pin.stability.certificate.analyse_compass_gait`, every next one by Newton on the return
map from the previous slope's fixed point. Each point keeps its step, its eigenvalues and what fails
there (``"instability"``: an eigenvalue outside the unit circle, ``"no fixed point"``: Newton failed,
or the orbit's own stop). It is the envelope machinery's known case: a test compares three of its
points with direct computations at those slopes (an analysis from its own warm-up walk, and an
independent closed-form model).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from biped_pin._checks import INTEGER, door
from biped_pin.errors import StabilityError
from biped_pin.model.compass_gait import CompassGait
from biped_pin.stability.certificate import GaitAnalysis, analyse_compass_gait

__all__ = ["CompassEnvelope", "CompassEnvelopePoint", "compass_envelope"]

#: Largest slope of the continuation [deg]: past it the compass gait has no period-one gait to follow.
MAX_SLOPE_DEG = 15.0


@dataclass(frozen=True)
class CompassEnvelopePoint:
    """The compass gait's period-one gait on one slope (SI, angles in rad; NaN without a fixed point).

    Attributes:
        slope_deg: Ground slope [deg] (downhill).
        step_length: Stance foot to swing foot at touchdown [m].
        step_time: [s].
        spectral_radius: Largest |eigenvalue| of the return map's Jacobian [-].
        stable: A fixed point with every eigenvalue inside the unit circle and an orbit that walks.
        limit: What fails there ("" when stable): ``"instability"``, ``"no fixed point"`` or the
            orbit's stop.
        z: The fixed point (q_i, dq_i, dq_m) [rad, rad/s] (empty without one).
    """

    slope_deg: float
    step_length: float
    step_time: float
    spectral_radius: float
    stable: bool
    limit: str
    z: tuple[float, ...]

    @property
    def step_rate(self) -> float:
        """1 / step_time [1/s]."""
        return 1.0 / self.step_time

    @property
    def walking_rate(self) -> float:
        """step_length / step_time [m/s]."""
        return self.step_length / self.step_time


@dataclass(frozen=True)
class CompassEnvelope:
    """The traced points, by increasing slope.

    Attributes:
        points: One per slope.
        params: The compass gait's parameters (None: the defaults).
        boundary: The last stable and the first failing slope of the first stable run after the
            bisections (None when no stable point is followed by a failing one); the failing one's
            ``limit`` is what ends the envelope.
    """

    points: tuple[CompassEnvelopePoint, ...]
    params: CompassGait | None
    boundary: tuple[CompassEnvelopePoint, CompassEnvelopePoint] | None

    @property
    def stable(self) -> tuple[CompassEnvelopePoint, ...]:
        """The stable points."""
        return tuple(p for p in self.points if p.stable)

    def slope_range(self) -> tuple[float, float] | None:
        """The slopes [deg] of the first run of stable points (None when none is stable)."""
        run = []
        for p in self.points:
            if p.stable:
                run.append(p.slope_deg)
            elif run:
                break
        return (run[0], run[-1]) if run else None

    def at(self, slope_deg: float) -> CompassEnvelopePoint:
        """The point of the traced slope nearest ``slope_deg``."""
        return min(self.points, key=lambda p: abs(p.slope_deg - slope_deg))


def _checked_slopes(slopes_deg: Sequence[float]) -> list[float]:
    try:
        slopes = [float(s) for s in slopes_deg]
    except (TypeError, ValueError) as e:
        raise StabilityError(f"slopes_deg: need numbers of degrees, got {slopes_deg!r}") from e
    if not slopes:
        raise StabilityError("slopes_deg: need at least one slope (an empty range)")
    bad = [s for s in slopes if not (math.isfinite(s) and 0.0 < s <= MAX_SLOPE_DEG)]
    if bad:
        raise StabilityError(f"slopes_deg: each must be in (0, {MAX_SLOPE_DEG:g}] deg (downhill), got {bad}")
    if any(b <= a for a, b in zip(slopes, slopes[1:], strict=False)):
        raise StabilityError(f"slopes_deg: must increase (a continuation in slope), got {slopes}")
    return slopes


#: Largest slope step of the continuation [deg] (finer than the slopes asked, so that Newton stays on
#: the stable branch: from 1 to 2 deg in one step it lands on the nearby unstable cycle).
MAX_STEP_DEG = 0.25


def _path(slopes: list[float], max_step: float) -> list[tuple[float, bool]]:
    """The continuation's slopes: the asked ones (True) with sub-steps of at most ``max_step`` between."""
    path = [(slopes[0], True)]
    for a, b in zip(slopes, slopes[1:], strict=False):
        n = max(1, math.ceil((b - a) / max_step - 1e-9))
        path += [(a + (b - a) * k / n, k == n) for k in range(1, n + 1)]
    return path


@door(slopes_deg=(list, tuple, np.ndarray), params=(CompassGait, None), bisections=INTEGER)
def compass_envelope(
    slopes_deg: Sequence[float], params: CompassGait | None = None, bisections: int = 4
) -> CompassEnvelope:
    """The compass gait's period-one gait on each slope of ``slopes_deg`` (increasing), by continuation.

    The first slope starts from the warm-up walk (which selects the stable cycle); the continuation
    then steps at most :data:`MAX_STEP_DEG` at a time, Newton starting from the secant through the
    last two fixed points (the last one alone after a failure; the warm-up walk when none is left).
    The first change from stable to failing is bisected ``bisections`` times (:attr:`CompassEnvelope.boundary`).

    Raises:
        StabilityError: an empty, non-increasing or out-of-range list of slopes (before any work).
    """
    slopes = _checked_slopes(slopes_deg)
    if bisections < 0:
        raise StabilityError(f"bisections: must be an integer >= 0, got {bisections!r}")
    points = []
    known: list[tuple[float, np.ndarray]] = []  # (slope, z) of the last fixed points
    for slope, asked in _path(slopes, MAX_STEP_DEG):
        z0 = None
        if len(known) >= 2:
            (s0, z_a), (s1, z_b) = known[-2:]
            z0 = tuple(z_b + (z_b - z_a) * (slope - s1) / (s1 - s0))
        elif known:
            z0 = tuple(known[-1][1])
        analysis = analyse_compass_gait(params, slope_deg=slope, z0=z0)
        fp, orbit = analysis.fixed_point, analysis.orbit
        known = [] if fp is None or orbit is None else [*known[-1:], (slope, np.asarray(fp.z, float))]
        if not asked:
            continue
        points.append(_point(slope, analysis))
    return CompassEnvelope(tuple(points), params, _boundary(points, params, bisections))


def _point(slope: float, analysis: GaitAnalysis) -> CompassEnvelopePoint:
    fp, orbit = analysis.fixed_point, analysis.orbit
    if fp is None or orbit is None or not orbit.steps:
        return CompassEnvelopePoint(slope, math.nan, math.nan, math.nan, False, "no fixed point", ())
    verdict = analysis.verdict
    limit = "" if verdict == "stable" else ("instability" if verdict == "unstable" else verdict)
    step = orbit.steps[0]
    z = tuple(map(float, fp.z))
    return CompassEnvelopePoint(slope, step.length, step.duration, fp.spectral_radius, verdict == "stable", limit, z)


def _boundary(
    points: list[CompassEnvelopePoint], params: CompassGait | None, bisections: int
) -> tuple[CompassEnvelopePoint, CompassEnvelopePoint] | None:
    """(last stable, first failing) slope of the first stable run, the gap bisected ``bisections``
    times, each Newton started from z interpolated between the two sides."""
    pairs = [(a, b) for a, b in zip(points, points[1:], strict=False) if a.stable and not b.stable]
    if not pairs:
        return None
    good, bad = pairs[0]
    for _ in range(bisections):
        mid = 0.5 * (good.slope_deg + bad.slope_deg)
        z0 = np.asarray(good.z) + 0.5 * (np.asarray(bad.z) - np.asarray(good.z)) if bad.z else np.asarray(good.z)
        cell = _point(mid, analyse_compass_gait(params, slope_deg=mid, z0=tuple(z0)))
        good, bad = (cell, bad) if cell.stable else (good, cell)
    return good, bad
