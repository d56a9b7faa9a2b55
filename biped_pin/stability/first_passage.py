r"""Mean first-passage time on random floors (after Byl & Tedrake, IJRR 28(8), 2009), by Monte Carlo.

Floor: the touchdown point of step k lies at height a_k ~ N(0, sigma^2) (independent), the first
stance foot at 0; a step's rollout ground height is its rise over the stance foot, a_k - a_{k-1}.

Estimator (:func:`mfpt_estimate`): every step of every walk is taken to fail with one probability
p (a geometric failure time, the model of a metastable walker: a two-state Markov chain of
walking and fallen). A walk that falls in step j contributes j - 1 walked steps and one failure,
one that completes its K steps (censored) K walked steps. The likelihood p^F (1 - p)^S gives the
MLE p = F / (F + S), and the MFPT, the mean number of steps up to and including the fall, is 1/p.
Its confidence interval is the Wald interval of log p, :math:`\log\hat p \pm z\sqrt{(1-\hat p)/F}`
(F >= 1); with no fall the MFPT is unbounded and its lower bound is 1 / (1 - (1 - c)^{1/S}), the
one-sided bound at level c.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from biped_pin.errors import RobustnessError
from biped_pin.stability.disturbed_walks import WalkSetting
from biped_pin.walking.disturbances import Disturbances
from biped_pin.walking.rollout import OUT_TOUCHDOWN

#: Confidence level of the MFPT's interval.
CONFIDENCE: float = 0.95


@dataclass(frozen=True)
class FirstPassage:
    """The MFPT estimate of N walks (see the module docstring).

    Attributes:
        sigma: Floor roughness, the standard deviation of the touchdown heights [m] (NaN: not a floor).
        walks: Walks N.
        max_steps: Steps K of a walk that does not fall.
        failures: Walks that fell F.
        steps_walked: Steps walked without falling S.
        failure_rate: MLE of the per-step failure probability p = F / (F + S).
        mfpt: 1 / p [steps] (inf with no fall).
        mfpt_low, mfpt_high: Its confidence interval at ``confidence`` [steps].
        confidence: Level of the interval.
    """

    sigma: float
    walks: int
    max_steps: int
    failures: int
    steps_walked: int
    failure_rate: float
    mfpt: float
    mfpt_low: float
    mfpt_high: float
    confidence: float = CONFIDENCE


def mfpt_estimate(
    steps_completed: np.ndarray,
    fell: np.ndarray,
    max_steps: int,
    *,
    sigma: float = math.nan,
    confidence: float = CONFIDENCE,
) -> FirstPassage:
    """The geometric MLE of the failure rate and the MFPT with its interval (censored walks counted).

    Args:
        steps_completed: Steps each walk completed (N,).
        fell: Whether each walk fell (N,) (False: it completed ``max_steps``, censored).
        max_steps: K.
        sigma: Recorded in the result [m].
        confidence: Level of the interval, in (0, 1).

    Raises:
        RobustnessError: no walks, mismatched shapes, or a level outside (0, 1).
    """
    done = np.asarray(steps_completed, dtype=np.int64).reshape(-1)
    fell = np.asarray(fell, dtype=bool).reshape(-1)
    if done.size == 0 or done.shape != fell.shape:
        raise RobustnessError(
            f"MFPT: expected one step count and one fall flag per walk, got {done.shape}, {fell.shape}"
        )
    if not 0.0 < confidence < 1.0:
        raise RobustnessError(f"MFPT: confidence must be in (0, 1), got {confidence!r}")
    failures, walked = int(fell.sum()), int(done.sum())
    if failures == 0:
        p, mfpt, high = 0.0, math.inf, math.inf
        low = 1.0 / (1.0 - (1.0 - confidence) ** (1.0 / walked)) if walked else 1.0
    else:
        p = failures / (failures + walked)
        half = NormalDist().inv_cdf(0.5 + 0.5 * confidence) * math.sqrt((1.0 - p) / failures)
        mfpt = 1.0 / p
        low, high = max(1.0, mfpt * math.exp(-half)), mfpt * math.exp(half)
    return FirstPassage(float(sigma), int(done.size), int(max_steps), failures, walked, p, mfpt, low, high, confidence)


def random_floor(rng: np.random.Generator, sigma: float, walks: int, steps: int) -> np.ndarray:
    """Rollout ground heights (walks, steps) [m] of floors with touchdown heights ~ N(0, sigma^2)."""
    if not (math.isfinite(sigma) and sigma >= 0.0):
        raise RobustnessError(f"sigma: the floor's roughness must be a finite number of metres >= 0, got {sigma!r}")
    heights = rng.normal(0.0, sigma, size=(walks, steps))
    return np.diff(heights, axis=1, prepend=0.0)


def random_floor_mfpt(
    setting: WalkSetting, sigmas: tuple[float, ...], walks: int, steps: int, rng: np.random.Generator
) -> tuple[FirstPassage, ...]:
    """MFPT on random floors of each roughness in ``sigmas``: ``walks`` walks of up to ``steps`` steps
    from the fixed point, all sigmas in one rollout (a walk falls when it stops before ``steps``, or
    slips on the extremes' grid: :func:`~biped_pin.stability.disturbed_walks.survival`)."""
    if not sigmas:
        raise RobustnessError("sigmas: give at least one floor roughness [m]")
    floors = np.concatenate([random_floor(rng, float(s), walks, steps) for s in sigmas])
    r = setting.walk(setting.starts(floors.shape[0]), Disturbances(ground_height=floors), steps=steps)
    # A step counts when its impact is valid and it did not slip on the extremes' grid (see survival()).
    good = (r.outcome == OUT_TOUCHDOWN) & ~(r.max_friction_ratio > setting.options.mu)
    done = np.cumprod(good, axis=1).sum(axis=1).reshape(len(sigmas), walks)
    return tuple(mfpt_estimate(done[i], done[i] < steps, steps, sigma=float(s)) for i, s in enumerate(sigmas))


@dataclass(frozen=True)
class SigmaCrossing:
    """Where the MFPT drops below ``level`` (approximate: log MFPT interpolated linearly in sigma).

    Attributes:
        level: The MFPT level [steps].
        sigma: The interpolated roughness [m], or None when the sigmas do not bracket the level.
        note: How it was found, or why not.
    """

    level: float
    sigma: float | None
    note: str


def sigma_at_mfpt(passages: tuple[FirstPassage, ...], level: float = 1000.0) -> SigmaCrossing:
    """The first sigma (in increasing order) at which the MFPT estimate crosses below ``level``.

    An MFPT without a fall (inf) enters the interpolation as max(its lower bound, ``level``): the
    sigma found then lies in the bracket but leans to its lower end (a cautious estimate).
    """
    rows = sorted(passages, key=lambda p: p.sigma)
    values = [p.mfpt if math.isfinite(p.mfpt) else max(p.mfpt_low, level) for p in rows]
    pairs = list(zip(rows, values, strict=True))
    for (lo, v_lo), (hi, v_hi) in zip(pairs, pairs[1:], strict=False):
        if v_lo >= level > v_hi:
            t = (math.log(v_lo) - math.log(level)) / (math.log(v_lo) - math.log(v_hi))
            sigma = lo.sigma + t * (hi.sigma - lo.sigma)
            bound = (
                "" if math.isfinite(lo.mfpt) else f" (no fall at {lo.sigma:g} m: max(its lower bound, {level:g}) used)"
            )
            return SigmaCrossing(
                level, sigma, f"log MFPT interpolated between sigma {lo.sigma:g} and {hi.sigma:g} m{bound}; approximate"
            )
    if values and values[0] < level:
        return SigmaCrossing(
            level, None, f"MFPT below {level:g} steps already at the smallest sigma {rows[0].sigma:g} m"
        )
    return SigmaCrossing(
        level, None, f"MFPT estimate above {level:g} steps up to the largest sigma {rows[-1].sigma:g} m"
    )
