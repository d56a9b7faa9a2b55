r"""Virtual constraint q_i = h_d(theta) as a Bezier polynomial in the step progression s (Sec. III-E).

.. math:: s(\theta) = \frac{\theta - \theta^+}{\theta^- - \theta^+} \in [0, 1] \quad (4),\qquad
          h_d(\theta) = \sum_{k=0}^{M} \alpha_k \binom{M}{k} s^k (1-s)^{M-k}.

The end coefficients are fixed by the double-support configurations: ``alpha_0 = q_i^+``
(the crank at the start of the step) and ``alpha_M = q_i^+ - pi`` (a step is pi of clockwise
crank rotation; angles are *unwrapped* within a step). The end slopes are
``h_d'(theta^+) = M (alpha_1 - alpha_0) / (theta^- - theta^+)`` and
``h_d'(theta^-) = M (alpha_M - alpha_{M-1}) / (theta^- - theta^+)``.

The zero-dynamics surface {y = 0, dy/dt = 0} is invariant under the impact only if the
post-impact velocity direction matches ``h_d'(theta^+)``: the impact is linear in the
velocity, so for a given end slope ``h_d'(theta^-)`` there is one start slope that makes it
invariant (:func:`invariant_start_slope`); :func:`impact_invariance_defect` measures any h_d.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from math import comb

import numpy as np
from numpy.typing import ArrayLike, NDArray

from biped_pin.errors import VirtualConstraintError
from biped_pin.mechanism.composition import DoubleSupport

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class VirtualConstraint:
    """A Bezier virtual constraint h_d(theta).

    Attributes:
        theta_plus: theta at the start of the step [rad].
        theta_minus: theta at the end of the step [rad] (differs from theta_plus).
        coefficients: Bezier coefficients alpha_0..alpha_M [rad], M >= 1.
    """

    theta_plus: float
    theta_minus: float
    coefficients: tuple[float, ...]

    def __post_init__(self) -> None:
        alphas = tuple(float(a) for a in self.coefficients)
        object.__setattr__(self, "coefficients", alphas)
        if len(alphas) < 2:
            raise VirtualConstraintError(
                f"coefficients: a Bezier h_d needs at least 2 coefficients (degree >= 1), got {len(alphas)}"
            )
        if not all(math.isfinite(a) for a in alphas):
            raise VirtualConstraintError(f"coefficients: must be finite numbers, got {alphas}")
        if not (math.isfinite(self.theta_plus) and math.isfinite(self.theta_minus)):
            raise VirtualConstraintError("theta_plus and theta_minus must be finite")
        if abs(self.theta_minus - self.theta_plus) < 1e-9:
            raise VirtualConstraintError(
                f"theta_minus = {self.theta_minus} and theta_plus = {self.theta_plus} must differ (s undefined)"
            )

    @property
    def degree(self) -> int:
        """Bezier degree M."""
        return len(self.coefficients) - 1

    @property
    def span(self) -> float:
        """theta^- - theta^+ [rad]."""
        return self.theta_minus - self.theta_plus

    def s(self, theta: ArrayLike) -> FloatArray:
        """Step progression (4)."""
        result: FloatArray = (np.asarray(theta, float) - self.theta_plus) / self.span
        return result

    def evaluate(self, theta: float) -> tuple[float, float, float]:
        """(h_d, dh_d/dtheta, d2h_d/dtheta2) at ``theta`` [rad, -, 1/rad]."""
        s = (theta - self.theta_plus) / self.span
        h, dh, ddh = _bezier(self.coefficients, s)
        return h, dh / self.span, ddh / self.span**2

    def values(self, theta: ArrayLike) -> FloatArray:
        """h_d at an array of theta [rad]."""
        return np.array([self.evaluate(float(t))[0] for t in np.ravel(theta)]).reshape(np.shape(theta))

    @property
    def start_slope(self) -> float:
        """dh_d/dtheta at theta^+."""
        a = self.coefficients
        return self.degree * (a[1] - a[0]) / self.span

    @property
    def end_slope(self) -> float:
        """dh_d/dtheta at theta^-."""
        a = self.coefficients
        return self.degree * (a[-1] - a[-2]) / self.span

    def monotonicity(self, samples: int = 401) -> float:
        """min over s of sign(dh/ds of the ends) * dh/ds: > 0 iff strictly monotonic [rad]."""
        direction = math.copysign(1.0, self.coefficients[-1] - self.coefficients[0])
        s = np.linspace(0.0, 1.0, samples)
        return float(min(direction * _bezier(self.coefficients, float(x))[1] for x in s))

    def check_monotonic(self, samples: int = 401) -> None:
        """Raises VirtualConstraintError unless h_d is strictly monotonic in theta (CG1 with q_i)."""
        margin = self.monotonicity(samples)
        if not margin > 0.0:
            raise VirtualConstraintError(
                f"h_d is not strictly monotonic over the step (min signed dh/ds = {margin:.3g} rad); make the "
                f"Bezier coefficients {self.coefficients} strictly decreasing (the crank turns clockwise)"
            )


def bernstein(degree: int, s: ArrayLike) -> FloatArray:
    r"""Bernstein basis :math:`\binom{M}{k} s^k (1-s)^{M-k}`, k = 0..M, at ``s`` (..., M + 1)."""
    k = np.arange(degree + 1)
    s = np.asarray(s, dtype=float)[..., None]
    result: FloatArray = np.array([comb(degree, j) for j in k]) * s**k * (1.0 - s) ** (degree - k)
    return result


def _bezier(alphas: tuple[float, ...], s: float) -> tuple[float, float, float]:
    """Value, d/ds and d2/ds2 of a Bezier polynomial (de Casteljau-free Bernstein sums)."""
    m = len(alphas) - 1
    a = np.asarray(alphas)
    h = float(bernstein(m, s) @ a)
    dh = float(bernstein(m - 1, s) @ (m * np.diff(a))) if m >= 1 else 0.0
    ddh = float(bernstein(m - 2, s) @ (m * (m - 1) * np.diff(a, 2))) if m >= 2 else 0.0
    return h, dh, ddh


def crank_progress_constraint(support: DoubleSupport, crank_progress: Sequence[float]) -> VirtualConstraint:
    """h_d of a level double support with interior points at fractions of the step's crank turn.

    ``alpha_0 = q_i^+``, ``alpha_k = q_i^+ - pi f_k`` for the interior fractions ``f_k`` in (0, 1),
    ``alpha_M = q_i^+ - pi`` (a step is pi of clockwise crank rotation); endpoints in theta from
    the double support.

    Args:
        support: The double support of the step (theta^+, theta^-, q_i^+).
        crank_progress: Interior fractions f_1..f_{M-1}, strictly increasing in (0, 1).
    """
    a0 = support.crank_angle_plus
    alphas = (a0, *(a0 - math.pi * f for f in crank_progress), a0 - math.pi)
    return VirtualConstraint(support.theta_plus, support.theta_minus, alphas)


def bezier_constraint(
    q_i_plus: float,
    theta_plus: float,
    theta_minus: float,
    interior: ArrayLike = (),
    degree: int | None = None,
    start_slope: float | None = None,
    end_slope: float | None = None,
) -> VirtualConstraint:
    """Builds h_d with the endpoints fixed by the double supports.

    ``alpha_0 = q_i^+`` and ``alpha_M = q_i^+ - pi``. The remaining coefficients are, in order:
    alpha_1 from ``start_slope`` (if given), alpha_{M-1} from ``end_slope`` (if given), and
    the free ``interior`` ones between them. Without ``interior``, free coefficients are placed
    on the straight line between the ends.

    Args:
        q_i_plus: Crank angle at the start of the step [rad].
        theta_plus: Stance femur angle at the start [rad].
        theta_minus: Stance femur angle at the end [rad].
        interior: Free coefficients [rad], alpha_2..alpha_{M-2} when both slopes are given.
        degree: M; default: the smallest that holds the slopes and ``interior``.
        start_slope: dh_d/dtheta at theta^+, or None (free).
        end_slope: dh_d/dtheta at theta^-, or None (free).

    Raises:
        VirtualConstraintError: the degree is too low for the conditions asked.
    """
    interior = [float(v) for v in np.ravel(interior)]
    n_fixed = 2 + (start_slope is not None) + (end_slope is not None)
    needed = n_fixed + len(interior) - 1
    m = max(needed, 1) if degree is None else int(degree)
    if m < needed:
        raise VirtualConstraintError(
            f"degree {m} is below what the conditions need: 2 endpoints"
            f"{' + start slope' if start_slope is not None else ''}{' + end slope' if end_slope is not None else ''}"
            f" + {len(interior)} interior coefficients need degree >= {needed}"
        )
    a0, am = float(q_i_plus), float(q_i_plus) - math.pi
    span = theta_minus - theta_plus
    alphas = list(np.linspace(a0, am, m + 1))
    if start_slope is not None:
        alphas[1] = a0 + start_slope * span / m
    if end_slope is not None:
        alphas[m - 1] = am - end_slope * span / m
    first = 1 + (start_slope is not None)
    for j, value in enumerate(interior):
        alphas[first + j] = value
    return VirtualConstraint(float(theta_plus), float(theta_minus), tuple(alphas))
