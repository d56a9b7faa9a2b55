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

Sources (in :mod:`biped_pin.mechanism.target_gait_csv`): ``winter_target`` (Winter 2009 human
walking, shipped with the package) and ``load_target_csv`` (a user's file; ``save_target_csv``
writes the same format).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline

from biped_pin._common import readonly
from biped_pin.errors import TargetGaitError

__all__ = [
    "MIN_SAMPLES",
    "StepTargets",
    "TargetGait",
]

FloatArray = NDArray[np.float64]

#: Fewest samples accepted over one stride (a periodic cubic spline needs a few; a useful
#: target needs many more).
MIN_SAMPLES: int = 8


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
