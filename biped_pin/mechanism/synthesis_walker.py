r"""Walker requirements as constraints of the synthesis fit (vectorised over a population).

The unconstrained fit (``SynthesisSettings.walker = None``, the reference route) only asks the
leg to follow the target angles. With :class:`WalkerConstraints` the tibia stage (the stage that
completes the leg) also requires, for every candidate, what
:func:`biped_pin.mechanism.walker_requirements.walker_requirements` checks afterwards:

* **reach**: the largest upright level double-support step exceeds the requested step length
  ``L`` by ``reach_margin`` (relative): ``max_k L_k >= L (1 + reach_margin)``;
* **swing clearance**: at the design double support (of the upright supports with step length
  ``L``, the one whose swing foot clears best, as
  :func:`~biped_pin.mechanism.composition.design_double_support` picks it) the swing foot stays
  ``>= min_clearance + clearance_margin`` above the ground for ``s`` in ``[0.05, 0.95]`` along
  the straight-line femur path ``theta^+ -> theta^-``;
* **body pitch** at that double support within ``+-(max_body_pitch - pitch_margin)``;

the transmission angles are the stage's buildability constraint already
(``min_transmission_deg``), and the femur stage bounds the body mounting pitch (``synthesize``
defaults ``body_pitch_bounds`` to ``+-max_body_pitch`` when walker constraints are on).

A candidate that violates a requirement gets the stage's finite penalty ``PENALTY + violation``
(a sum of relative violations, decreasing towards the feasible set), like an unbuildable one.

Discretisation
--------------
Everything here is evaluated on a grid of ``samples`` crank angles ``q_k = 2 pi k / M`` (``M``
even, so ``q_k + pi`` is on the grid): the body-frame foot ``P(q_k)`` of each candidate, the
double support at each ``q_k`` (composition's closed form: the pitch that levels the two feet),
the swing path of the step ending at ``q_k`` (the stance crank runs over half the grid), and the
support with step length ``L`` by linear interpolation between the two grid supports that
bracket it. The margins absorb this grid's error; the written design is then re-checked exactly
with :func:`~biped_pin.mechanism.walker_requirements.walker_requirements`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from biped_pin.errors import SynthesisError
from biped_pin.mechanism.walker_requirements import MAX_BODY_PITCH, MIN_CLEARANCE

FloatArray = NDArray[np.float64]

#: The ends of the step excluded from the clearance (composition.swing_clearance's margin).
_END_MARGIN = 0.05
_MAX_BRACKETS = 4


@dataclass(frozen=True)
class WalkerConstraints:
    """What the synthesised leg must do to walk (constraints of the tibia stage; SI units).

    Attributes:
        step_length: Requested step length ``L`` = walking rate / step rate [m].
        reach_margin: Relative margin of the largest level step over ``L`` [-].
        min_clearance: Smallest swing-foot height over the step [m].
        clearance_margin: Extra clearance the fit asks for (the grid's error) [m].
        max_body_pitch: Largest |body pitch| at the design double support [rad].
        pitch_margin: Extra body-pitch margin the fit asks for (the grid's error) [rad].
        transmission_margin_deg: Extra transmission angle the fit asks for over the settings'
            ``min_transmission_deg`` (the tibia loop is checked on a grid there) [deg].
        samples: Crank angles of the evaluation grid over one turn (even; a multiple of 40 puts
            the clearance window's ends s = 0.05, 0.95 on the grid).
    """

    step_length: float
    reach_margin: float = 0.02
    min_clearance: float = MIN_CLEARANCE
    clearance_margin: float = 0.002
    max_body_pitch: float = MAX_BODY_PITCH
    pitch_margin: float = math.radians(0.5)
    transmission_margin_deg: float = 0.5
    samples: int = 120

    def __post_init__(self) -> None:
        checks = (
            ("step_length", self.step_length > 0.0),
            ("reach_margin", 0.0 <= self.reach_margin < 1.0),
            ("min_clearance", self.min_clearance >= 0.0),
            ("clearance_margin", self.clearance_margin >= 0.0),
            ("max_body_pitch", 0.0 < self.max_body_pitch <= math.pi),
            ("pitch_margin", 0.0 <= self.pitch_margin < self.max_body_pitch),
            ("transmission_margin_deg", 0.0 <= self.transmission_margin_deg < 10.0),
        )
        for name, ok in checks:
            value = getattr(self, name)
            if not (math.isfinite(value) and ok):
                raise SynthesisError(f"walker.{name}: out of range, got {value!r}")
        if int(self.samples) < 16 or int(self.samples) % 2:
            raise SynthesisError(f"walker.samples: must be an even integer >= 16, got {self.samples!r}")

    @property
    def required_reach(self) -> float:
        """The largest level step the leg must reach [m]."""
        return self.step_length * (1.0 + self.reach_margin)


@dataclass(frozen=True)
class WalkerMeasures:
    """The walker quantities of a population on the grid (each shape (S,), SI).

    Attributes:
        largest_step: Largest upright level double-support step [m] (0 if none is upright).
        clearance: Swing-foot clearance at the design double support [m] (-inf if none).
        body_pitch: Body pitch at the design double support [rad] (nan if none).
    """

    largest_step: FloatArray
    clearance: FloatArray
    body_pitch: FloatArray


def _height(angle: np.ndarray, v: np.ndarray) -> np.ndarray:
    """y component of ``v`` (..., 2) rotated by ``angle`` (...)."""
    result: np.ndarray = np.sin(angle) * v[..., 0] + np.cos(angle) * v[..., 1]
    return result


def _clearance(
    femur_angle: FloatArray, foot: np.ndarray, swing: np.ndarray, pitch: np.ndarray, k: np.ndarray
) -> np.ndarray:
    """Swing-foot clearance (S, K) of the steps ending at grid supports ``k`` (S, K).

    The stance crank runs over the grid from ``q_k + pi`` down to ``q_k`` (``s`` = 0 -> 1), the
    stance femur linearly from theta^+ to theta^-; the body pitch is ``q_m - theta_m(q_i)``.
    """
    m = foot.shape[1]
    h = m // 2
    s = np.arange(h + 1) / h
    inside = (s >= _END_MARGIN - 1e-9) & (s <= 1.0 - _END_MARGIN + 1e-9)
    s_in, j_in = s[inside], np.arange(h + 1)[inside]
    rows = np.arange(foot.shape[0])[:, None]
    p = pitch[rows, k]  # (S, K)
    theta_minus = femur_angle[k] + p
    theta_plus = femur_angle[(k + h) % m] + p
    q_m = theta_plus[..., None] + (theta_minus - theta_plus)[..., None] * s_in  # (S, K, n)
    idx = (k[..., None] + h - j_in) % m  # (S, K, n)
    body = q_m - femur_angle[idx]
    rel = swing[rows[..., None], idx] - foot[rows[..., None], idx]  # (S, K, n, 2)
    result: np.ndarray = np.min(_height(body, rel), axis=-1)
    return result


def walker_measures(r_b: float, femur_angle: FloatArray, foot: np.ndarray, step_length: float) -> WalkerMeasures:
    """Largest level step, clearance and body pitch of candidates from their feet on the grid.

    Args:
        r_b: Body length |r_b| (hip at (r_b, 0) in the body frame) [m].
        femur_angle: Body-frame femur angle theta_m at the grid crank angles (M,) [rad].
        foot: Body-frame foot P of each candidate at the grid crank angles (S, M, 2) [m].
        step_length: Requested step length [m].
    """
    n_pop, m = foot.shape[:2]
    h = m // 2
    swing = np.roll(foot, -h, axis=1)  # the other leg's foot, crank at q_k + pi
    d = swing - foot
    length = np.hypot(d[..., 0], d[..., 1])
    pitch = -np.arctan2(d[..., 1], d[..., 0])
    upright = (_height(pitch, np.array([r_b, 0.0]) - foot) > 0.0) & (_height(pitch, -foot) > 0.0)
    largest = np.max(np.where(upright, length, 0.0), axis=1)
    # Supports with step length L: between grid supports k and k + 1 that bracket it, both upright.
    f = length - step_length
    f_next, up_next = np.roll(f, -1, axis=1), np.roll(upright, -1, axis=1)
    bracket = (f * f_next <= 0.0) & (f != f_next) & upright & up_next
    # At most _MAX_BRACKETS per candidate (a level step length is reached a few times per turn).
    order = np.argsort(~bracket, axis=1, kind="stable")[:, :_MAX_BRACKETS]  # bracketing k first
    rows = np.arange(n_pop)[:, None]
    valid = bracket[rows, order]
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(valid, f[rows, order] / (f[rows, order] - f_next[rows, order]), 0.0)
    c0 = _clearance(femur_angle, foot, swing, pitch, order)
    c1 = _clearance(femur_angle, foot, swing, pitch, (order + 1) % m)
    clear = np.where(valid, (1.0 - t) * c0 + t * c1, -np.inf)
    p0, p1 = pitch[rows, order], pitch[rows, (order + 1) % m]
    pitch_at = p0 + t * (np.remainder(p1 - p0 + math.pi, 2.0 * math.pi) - math.pi)
    best = np.argmax(clear, axis=1)
    found = valid.any(axis=1)
    rows = np.arange(n_pop)
    return WalkerMeasures(
        largest_step=largest,
        clearance=np.where(found, clear[rows, best], -np.inf),
        body_pitch=np.where(found, pitch_at[rows, best], np.nan),
    )


def walker_violations(measures: WalkerMeasures, walker: WalkerConstraints) -> dict[str, FloatArray]:
    """Relative violation (>= 0, 0 = holds) of each requirement, shape (S,) each.

    ``reach`` [-] relative to the required reach, ``clearance`` relative to the step length,
    ``body_pitch`` [rad]; a candidate without a support at the step length gets 1 for clearance
    and body pitch (besides its reach violation).
    """
    found = np.isfinite(measures.clearance)
    reach = np.maximum(walker.required_reach - measures.largest_step, 0.0) / walker.required_reach
    target = walker.min_clearance + walker.clearance_margin
    clear = np.where(found, np.maximum(target - np.where(found, measures.clearance, 0.0), 0.0), 1.0)
    limit = walker.max_body_pitch - walker.pitch_margin
    pitch = np.where(found, np.maximum(np.abs(np.nan_to_num(measures.body_pitch)) - limit, 0.0), 1.0)
    return {"reach": reach, "clearance": clear / walker.step_length, "body_pitch": pitch}


def grid(walker: WalkerConstraints) -> FloatArray:
    """The crank angles of the evaluation grid [rad]."""
    return np.linspace(0.0, 2.0 * math.pi, int(walker.samples), endpoint=False)
