r"""Kinematic synthesis of the six-link leg to a target gait (paper, Sec. II-B and IV-A).

Mechanism-generated angles
--------------------------
During kinematic design the body is held at a constant mounting pitch ``body_pitch0`` (the
world angle of O -> B) and the crank turns **clockwise** at a uniform rate, one turn per stride
(a step is ``pi`` of crank, footnote 3). At stride phase ``p`` (0 = the leg's touchdown) the
body-relative crank angle and the generated absolute angles are

.. math::
    q_i(p) = \phi_0 - 2\pi p, \qquad
    \vartheta_m(p) = q_{b0} + \theta_m(q_i(p)), \qquad
    \vartheta_9(p) = q_{b0} + \theta_9(q_i(p)),

with :math:`\theta_m, \theta_9` the body-frame femur and tibia angles of
:func:`biped_pin.mechanism.kinematics.leg_kinematics` (see :func:`generated_angles`).

Two stages, as in the paper
---------------------------
1. **Femur** (four-bar O-C-D-B, loop (14)): minimise eq. (15),
   :math:`f_{fem} = \int_0^1 (\vartheta_m - \vartheta_m^d)^2 ds`, over ``|r_i|, |r_3|, |r_4|``
   (``|r_b|`` fixed: the motion is scale free), the crank phase ``phi0`` and the body mounting
   pitch ``body_pitch0``, on each femur branch. ``body_pitch0`` only shifts the femur curve, so
   during the global search it is eliminated in closed form (the mean of the error); the final
   least-squares polish frees it again.
2. **Tibia** (loop (16)): with the femur stage fixed (including ``phi0`` and ``body_pitch0``),
   minimise eq. (17), :math:`f_{tib} = \int_0^1 (\vartheta_9 - \vartheta_9^d)^2 ds`, over
   ``|r_m|, |r_5|, |r_6|, |r_7|, alpha_mech`` with ``|r_9| = |r_m|`` (paper), on each tibia branch.

The integral runs over the whole stride by default (``window="stride"``: the stance step plus the
matching swing, which under left-right symmetry is the same leg half a stride later), or over the
stance step only (``window="stance"``, the paper's eq. (15) literally; the swing half is then
unconstrained). ``s`` is normalised to the window, so a cost is a mean-square error [rad^2].
Quadrature: the periodic trapezoid rule for the stride (spectrally accurate), Gauss-Legendre
nodes for the stance step.

Each stage is a global search with :func:`scipy.optimize.differential_evolution` (vectorised over
the population, seeded through a :class:`numpy.random.Generator`), followed by a
:func:`scipy.optimize.least_squares` polish to tight tolerances. A candidate is buildable if both
loops close at every crank angle of a full turn (the crank fully rotates) with a transmission
angle of at least ``min_transmission_deg`` (no toggle); for the femur four-bar this is exact and
closed-form (|C - B| sweeps ``[|r_b - r_i|, r_b + r_i]``), for the tibia loop it is checked on a
crank-angle grid, and the result is confirmed with :func:`biped_pin.mechanism.kinematics.closure_margins`
on a dense grid and :func:`biped_pin.mechanism.kinematics.check_assembly`. Unbuildable candidates get the
cost ``PENALTY + violation`` (finite, larger than any buildable cost, and decreasing towards the
buildable set), never NaN.

Symmetries: for a fixed crank direction the two assembly branches of a loop generate different
curves (mirroring a branch reverses time), so they are searched separately; ``phi0`` is defined
modulo ``2 pi`` and reported in ``[0, 2 pi)``. Otherwise a generic target determines the lengths
uniquely (checked by the recovery test on the paper's design).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import differential_evolution, least_squares

from biped_pin._common import readonly
from biped_pin.conventions import wrap_angle
from biped_pin.errors import BipedPinError, SynthesisError
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.kinematics import (
    AssemblyReport,
    check_assembly,
    circle_intersection,
    closure_margins,
    leg_kinematics,
)
from biped_pin.mechanism.target_gait import TargetGait

__all__ = [
    "PENALTY",
    "StageStats",
    "SynthesisBounds",
    "SynthesisCurves",
    "SynthesisResult",
    "SynthesisSettings",
    "fit_offsets",
    "generated_angles",
    "stride_crank_angle",
    "synthesize",
]

FloatArray = NDArray[np.float64]
Window = Literal["stride", "stance"]

#: Cost given to an unbuildable candidate, plus its constraint violation [rad^2]. Any buildable
#: candidate costs less than pi^2.
PENALTY: float = 1.0e3

_TWO_PI = 2.0 * math.pi


# ---------------------------------------------------------------------------------------------
# Settings


@dataclass(frozen=True)
class SynthesisBounds:
    """Lower and upper bounds of the synthesis variables (paper: "upper and lower bounds").

    Defaults suit ``|r_b| = 0.080 m`` (the paper's body link) and contain the paper's design.

    Attributes:
        crank_length: (min, max) of |r_i| [m].
        femur_coupler_length: (min, max) of |r_3| [m].
        femur_lever_length: (min, max) of |r_4| [m].
        femur_length: (min, max) of |r_m| = |r_9| [m] (the lower bound is raised to |r_4|).
        crank_arm_length: (min, max) of |r_5| [m].
        tibia_coupler_length: (min, max) of |r_6| [m].
        tibia_lever_length: (min, max) of |r_7| [m].
        alpha_mech: (min, max) of the driving link's internal angle [rad].
    """

    crank_length: tuple[float, float] = (0.005, 0.060)
    femur_coupler_length: tuple[float, float] = (0.020, 0.300)
    femur_lever_length: tuple[float, float] = (0.020, 0.200)
    femur_length: tuple[float, float] = (0.100, 0.400)
    crank_arm_length: tuple[float, float] = (0.005, 0.150)
    tibia_coupler_length: tuple[float, float] = (0.030, 0.400)
    tibia_lever_length: tuple[float, float] = (0.020, 0.300)
    alpha_mech: tuple[float, float] = (0.0, _TWO_PI)

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            lo, hi = (float(v) for v in getattr(self, name))
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise SynthesisError(f"bounds.{name}: need finite min < max, got ({lo}, {hi})")
            if name != "alpha_mech" and lo <= 0.0:
                raise SynthesisError(f"bounds.{name}: lengths must be positive, got min {lo}")
            object.__setattr__(self, name, (lo, hi))


@dataclass(frozen=True)
class SynthesisSettings:
    """Knobs of :func:`synthesize`. Variants with :func:`dataclasses.replace`.

    Attributes:
        window: ``"stride"`` (default: stance step + matching swing) or ``"stance"`` (the
            paper's eq. (15) over the stance step only).
        body_length: |r_b|, held fixed [m].
        bounds: Bounds of the lengths and of alpha_mech.
        femur_branches: Femur (D) assembly branches to search, subset of (+1, -1).
        tibia_branches: Tibia (F) assembly branches to search.
        body_pitch_bounds: (min, max) of body_pitch0 within [-pi, pi] [rad], or None (free).
            E.g. (-0.3, 0.3) keeps O -> B near horizontal like the paper's design.
        min_transmission_deg: Smallest accepted transmission angle of either loop over the
            whole crank turn [deg] (0 would allow toggles).
        samples: Quadrature nodes of the cost over the window.
        check_samples: Crank angles of the tibia loop's buildability grid over a turn.
        eval_samples: Dense phase grid of the reported errors over the window.
        maxiter: Differential-evolution generations per stage and branch.
        popsize: Differential-evolution population size multiplier (members = popsize * dim).
        tol: Differential-evolution relative convergence tolerance (std of the population's
            costs <= atol + tol * |mean cost|).
        atol: Differential-evolution absolute convergence tolerance [rad^2].
        restarts: Independent differential-evolution runs per stage and branch (best kept).
        seed: Seed of the :class:`numpy.random.Generator` of the global search.
        polish_tol: ``xtol = ftol = gtol`` of the least-squares polish.
    """

    window: Window = "stride"
    body_length: float = 0.080
    bounds: SynthesisBounds = field(default_factory=SynthesisBounds)
    femur_branches: tuple[int, ...] = (1, -1)
    tibia_branches: tuple[int, ...] = (1, -1)
    body_pitch_bounds: tuple[float, float] | None = None
    min_transmission_deg: float = 20.0
    samples: int = 128
    check_samples: int = 360
    eval_samples: int = 2000
    maxiter: int = 1000
    popsize: int = 30
    tol: float = 1e-6
    atol: float = 1e-12
    restarts: int = 2
    seed: int = 0
    polish_tol: float = 1e-14

    def __post_init__(self) -> None:
        if self.window not in ("stride", "stance"):
            raise SynthesisError(f"settings.window: must be 'stride' or 'stance', got {self.window!r}")
        if not (math.isfinite(self.body_length) and self.body_length > 0.0):
            raise SynthesisError(f"settings.body_length: must be positive, got {self.body_length!r}")
        for name in ("femur_branches", "tibia_branches"):
            value = tuple(getattr(self, name))
            if not value or any(b not in (1, -1) for b in value):
                raise SynthesisError(f"settings.{name}: must be a non-empty subset of (1, -1), got {value!r}")
            object.__setattr__(self, name, value)
        if self.body_pitch_bounds is not None:
            lo, hi = (float(v) for v in self.body_pitch_bounds)
            if not -math.pi <= lo < hi <= math.pi:
                raise SynthesisError(
                    f"settings.body_pitch_bounds: need -pi <= min < max <= pi [rad], got {self.body_pitch_bounds!r}"
                )
            object.__setattr__(self, "body_pitch_bounds", (lo, hi))
        if not 0.0 <= self.min_transmission_deg < 90.0:
            raise SynthesisError(
                f"settings.min_transmission_deg: must be in [0, 90), got {self.min_transmission_deg!r}"
            )
        for name in ("samples", "check_samples", "eval_samples", "maxiter", "popsize", "restarts"):
            if int(getattr(self, name)) < 1:
                raise SynthesisError(f"settings.{name}: must be a positive integer, got {getattr(self, name)!r}")

    @classmethod
    def fast(cls, **changes: Any) -> SynthesisSettings:
        """Cheaper settings for tests and previews (one restart, smaller population and grids)."""
        base = cls(samples=64, check_samples=180, eval_samples=1000, maxiter=400, popsize=20, tol=1e-8, restarts=1)
        return replace(base, **changes)


# ---------------------------------------------------------------------------------------------
# Generated angles (the reference path, through kinematics.leg_kinematics)


def stride_crank_angle(phi0: float, phase: ArrayLike) -> FloatArray:
    """Body-relative crank angle ``q_i = phi0 - 2 pi phase`` (clockwise crank) [rad]."""
    return np.asarray(phi0 - _TWO_PI * np.asarray(phase, dtype=float), dtype=float)


def generated_angles(
    geometry: LegGeometry, phi0: float, body_pitch0: float, phase: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Mechanism-generated absolute femur and tibia angles at stride phase(s) ``phase``.

    Args:
        geometry: The leg.
        phi0: Crank angle at phase 0 (body-relative) [rad].
        body_pitch0: Constant body mounting pitch (world angle of O -> B) [rad].
        phase: Stride phase(s), any shape S [-]; the crank turns clockwise, ``q_i = phi0 - 2 pi
            phase``.

    Returns:
        ``(femur, tibia)``: absolute angles of hip -> knee and knee -> foot, shape S [rad],
        wrapped to [-pi, pi) (a leg below the hip is near -pi/2, far from the cut).

    Raises:
        LinkageAssemblyError: A loop cannot close at some phase.
    """
    leg = leg_kinematics(geometry, stride_crank_angle(phi0, phase))
    femur = wrap_angle(leg.angles["femur"] + body_pitch0)
    tibia = wrap_angle(leg.angles["tibia"] + body_pitch0)
    return np.asarray(femur, dtype=float), np.asarray(tibia, dtype=float)


# ---------------------------------------------------------------------------------------------
# Vectorised cost kernels (population x phase), using kinematics.circle_intersection


def _window_nodes(window: Window, n: int) -> tuple[FloatArray, FloatArray]:
    """Quadrature nodes (phase) and weights (sum 1) over the window."""
    if window == "stride":
        return np.arange(n) / n, np.full(n, 1.0 / n)
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.25 * (x + 1.0), 0.5 * w


def _eval_grid(window: Window, n: int) -> FloatArray:
    if window == "stride":
        return np.arange(n) / n
    return np.linspace(0.0, 0.5, n)


def _aligned(diff: np.ndarray) -> np.ndarray:
    """Angle differences (..., N) made continuous around the first one (no 2 pi jumps)."""
    ref = diff[..., :1]
    return ref + wrap_angle(diff - ref)


def _cos_transmission(a: np.ndarray, b: np.ndarray, d: np.ndarray) -> np.ndarray:
    """cos of the angle between sides a and b of a triangle with third side d (law of cosines)."""
    return (a**2 + b**2 - d**2) / (2.0 * a * b)


def _femur_violation(r_b: float, r_i: np.ndarray, r_3: np.ndarray, r_4: np.ndarray, cos_min: float) -> np.ndarray:
    """Exact buildability violation of the femur four-bar over a full crank turn (0 = buildable).

    |C - B| sweeps [|r_b - r_i|, r_b + r_i] once per turn and the transmission angle's cosine is
    monotonic in it, so the two extremes decide.
    """
    lo = np.abs(r_b - r_i)
    hi = r_b + r_i
    c_lo = np.abs(_cos_transmission(r_3, r_4, lo))
    c_hi = np.abs(_cos_transmission(r_3, r_4, hi))
    return np.maximum(c_lo - cos_min, 0.0) + np.maximum(c_hi - cos_min, 0.0)


def _femur_body_angles(
    r_b: float, r_i: np.ndarray, r_3: np.ndarray, r_4: np.ndarray, q: np.ndarray, branch: int
) -> np.ndarray:
    """Body-frame femur angle theta_m (S, N) for crank angles q (S, N); NaN where open."""
    hip = np.array([r_b, 0.0])
    c = r_i[:, None, None] * np.stack([np.cos(q), np.sin(q)], axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        d, _ = circle_intersection(np.broadcast_to(hip, c.shape), r_4[..., None], c, r_3[..., None], branch)
    return np.arctan2(d[..., 1], d[..., 0] - r_b)


def _tibia_body_angles(
    knee: np.ndarray,
    r_5: np.ndarray,
    r_6: np.ndarray,
    r_7: np.ndarray,
    alpha: np.ndarray,
    q: np.ndarray,
    branch: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Body-frame tibia angle theta_9 (S, N) and |K - E| (S, N) for knees (S, N, 2)."""
    arm = q + alpha[..., None]
    e = r_5[..., None, None] * np.stack([np.cos(arm), np.sin(arm)], axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        f, _ = circle_intersection(knee, r_7[..., None], e, r_6[..., None], branch)
    theta = np.arctan2(knee[..., 1] - f[..., 1], knee[..., 0] - f[..., 0])
    return theta, np.linalg.norm(knee - e, axis=-1)


@dataclass(frozen=True, eq=False)
class _FemurProblem:
    r_b: float
    branch: int
    phase: FloatArray
    weight: FloatArray
    target: FloatArray
    cos_min: float
    pitch_bounds: tuple[float, float] = (-math.inf, math.inf)

    def angles(self, r_i: np.ndarray, r_3: np.ndarray, r_4: np.ndarray, phi0: np.ndarray) -> np.ndarray:
        q = phi0[:, None] - _TWO_PI * self.phase[None, :]
        return _femur_body_angles(self.r_b, r_i, r_3, r_4, q, self.branch)

    def population_cost(self, x: np.ndarray) -> np.ndarray:
        """Cost (S,) of candidates x = (r_i, r_3, r_4, phi0) as rows (4, S); pitch eliminated."""
        r_i, r_3, r_4, phi0 = (np.atleast_1d(v) for v in x)
        violation = _femur_violation(self.r_b, r_i, r_3, r_4, self.cos_min)
        ok = violation <= 0.0
        cost = PENALTY + violation
        if np.any(ok):
            err = _aligned(self.target[None, :] - self.angles(r_i[ok], r_3[ok], r_4[ok], phi0[ok]))
            err = err - np.clip(err @ self.weight, *self.pitch_bounds)[:, None]
            cost[ok] = (err**2) @ self.weight
        return cost

    def residuals(self, y: np.ndarray) -> np.ndarray:
        """Weighted residuals (N,) of y = (r_i, r_3, r_4, phi0, body_pitch0) for least squares."""
        r_i, r_3, r_4, phi0, pitch = (np.array([v]) for v in y)
        if _femur_violation(self.r_b, r_i, r_3, r_4, self.cos_min)[0] > 0.0:
            return np.full(self.phase.size, math.sqrt(PENALTY / self.phase.size))
        err = _aligned(self.target[None, :] - pitch[:, None] - self.angles(r_i, r_3, r_4, phi0))[0]
        return np.sqrt(self.weight) * err

    def best_pitch(self, r_i: float, r_3: float, r_4: float, phi0: float) -> float:
        err = _aligned(self.target[None, :] - self.angles(*(np.array([v]) for v in (r_i, r_3, r_4, phi0))))[0]
        return float(np.clip(err @ self.weight, *self.pitch_bounds))


@dataclass(frozen=True, eq=False)
class _TibiaProblem:
    femur_angle_window: FloatArray  # theta_m at the window nodes (N,)
    femur_angle_check: FloatArray  # theta_m on the full-turn grid (M,)
    q_window: FloatArray
    q_check: FloatArray
    r_b: float
    branch: int
    weight: FloatArray
    target_body: FloatArray  # target tibia minus body_pitch0 (N,)
    cos_min: float

    def _knee(self, r_m: np.ndarray, theta_m: np.ndarray) -> np.ndarray:
        unit = np.stack([np.cos(theta_m), np.sin(theta_m)], axis=-1)
        return np.array([self.r_b, 0.0]) + r_m[:, None, None] * unit[None, :, :]

    def _violation(
        self, r_m: np.ndarray, r_5: np.ndarray, r_6: np.ndarray, r_7: np.ndarray, alpha: np.ndarray
    ) -> np.ndarray:
        """Transmission-angle violation (S,) of the tibia loop on the full-turn grid (0 = buildable).

        Uses |K - E|^2 = r_b^2 + r_m^2 + r_5^2 + 2 r_b r_m cos(th_m) - 2 r_b r_5 cos(q + alpha)
        - 2 r_m r_5 cos(th_m - q - alpha), linear in precomputed grid functions; the transmission
        cosine is monotonic in |K - E|^2, so its extremes over the grid decide.
        """
        th, q = self.femur_angle_check, self.q_check
        ca, sa = np.cos(alpha)[:, None], np.sin(alpha)[:, None]
        rm, r5 = r_m[:, None], r_5[:, None]
        d2 = (
            self.r_b**2
            + rm**2
            + r5**2
            + 2.0 * self.r_b * rm * np.cos(th)[None, :]
            - 2.0 * self.r_b * r5 * (ca * np.cos(q)[None, :] - sa * np.sin(q)[None, :])
            - 2.0 * rm * r5 * (ca * np.cos(th - q)[None, :] + sa * np.sin(th - q)[None, :])
        )
        d2 = np.maximum(d2, 0.0)
        total = np.zeros(r_m.size)
        for extreme in (d2.min(axis=1), d2.max(axis=1)):
            c = np.abs(_cos_transmission(r_6, r_7, np.sqrt(extreme)))
            total += np.maximum(c - self.cos_min, 0.0)
        return total

    def angles(
        self, r_m: np.ndarray, r_5: np.ndarray, r_6: np.ndarray, r_7: np.ndarray, alpha: np.ndarray
    ) -> np.ndarray:
        knee = self._knee(r_m, self.femur_angle_window)
        q = np.broadcast_to(self.q_window, (r_m.size, self.q_window.size))
        theta, _ = _tibia_body_angles(knee, r_5, r_6, r_7, alpha, q, self.branch)
        return theta

    def population_cost(self, x: np.ndarray) -> np.ndarray:
        """Cost (S,) of candidates x = (r_m, r_5, r_6, r_7, alpha_mech) as rows (5, S)."""
        r_m, r_5, r_6, r_7, alpha = (np.atleast_1d(v) for v in x)
        violation = self._violation(r_m, r_5, r_6, r_7, alpha)
        ok = violation <= 0.0
        cost = PENALTY + violation
        if np.any(ok):
            err = _aligned(self.target_body[None, :] - self.angles(r_m[ok], r_5[ok], r_6[ok], r_7[ok], alpha[ok]))
            cost[ok] = (err**2) @ self.weight
        return cost

    def residuals(self, y: np.ndarray) -> np.ndarray:
        cols = [np.array([v]) for v in y]
        if self._violation(*cols)[0] > 0.0:
            return np.full(self.weight.size, math.sqrt(PENALTY / self.weight.size))
        err = _aligned(self.target_body[None, :] - self.angles(*cols))[0]
        return np.sqrt(self.weight) * err


# ---------------------------------------------------------------------------------------------
# Result objects


@dataclass(frozen=True)
class StageStats:
    """Optimiser statistics of one synthesis stage.

    Attributes:
        stage: ``"femur"`` or ``"tibia"``.
        branch: Assembly branch of the best solution.
        cost: Final cost (mean-square angle error over the window) [rad^2].
        branch_costs: Best cost per searched branch [rad^2]: the global search's, polished for
            the winning branch (>= PENALTY: nothing buildable on that branch).
        nfev: Cost evaluations (candidates) of the global search, all branches and restarts.
        nit: Differential-evolution generations, all branches and restarts.
        polish_nfev: Residual evaluations of the least-squares polish.
        message: Message of the best branch's least-squares polish.
    """

    stage: str
    branch: int
    cost: float
    branch_costs: tuple[tuple[int, float], ...]
    nfev: int
    nit: int
    polish_nfev: int
    message: str


@dataclass(frozen=True, eq=False)
class SynthesisCurves:
    """Sampled curves over one stride, for plots (all shape (n,)).

    Attributes:
        phase: Stride phase [-], 0 = touchdown; the step boundary is 0.5.
        femur: Mechanism-generated femur angle [rad].
        tibia: Mechanism-generated tibia angle [rad].
        femur_target: Target femur angle [rad].
        tibia_target: Target tibia angle [rad].
    """

    phase: FloatArray
    femur: FloatArray
    tibia: FloatArray
    femur_target: FloatArray
    tibia_target: FloatArray


@dataclass(frozen=True, eq=False)
class SynthesisResult:
    """Outcome of :func:`synthesize` (or :func:`fit_offsets`).

    Attributes:
        geometry: The fitted leg (lengths [m], alpha_mech [rad], branches).
        phi0: Body-relative crank angle at stride phase 0, in [0, 2 pi) [rad].
        body_pitch0: Constant body mounting pitch used during design [rad].
        window: ``"stride"`` or ``"stance"``: where the errors below (and the fit) apply.
        femur_rms_deg: RMS femur-angle error over the window, dense grid [deg].
        femur_max_deg: Largest |femur-angle error| over the window [deg].
        tibia_rms_deg: RMS tibia-angle error over the window [deg].
        tibia_max_deg: Largest |tibia-angle error| over the window [deg].
        target: The target gait fitted.
        curves: Generated and target angles over the whole stride.
        assembly: :func:`biped_pin.mechanism.kinematics.check_assembly` of the geometry.
        stages: Optimiser statistics of the femur and the tibia stage.
        wall_time_s: Wall-clock time of the synthesis [s].
        settings: The settings used.
    """

    geometry: LegGeometry
    phi0: float
    body_pitch0: float
    window: Window
    femur_rms_deg: float
    femur_max_deg: float
    tibia_rms_deg: float
    tibia_max_deg: float
    target: TargetGait
    curves: SynthesisCurves
    assembly: AssemblyReport
    stages: tuple[StageStats, ...]
    wall_time_s: float
    settings: SynthesisSettings

    def summary(self) -> dict[str, Any]:
        """JSON-serialisable summary (lengths [m], angles [rad] and ``*_deg``)."""
        g = self.geometry
        a = self.assembly
        return {
            "target": self.target.source,
            "window": self.window,
            "geometry": {
                **g.lengths(),
                "alpha_mech": float(g.alpha_mech),
                "femur_branch": int(g.femur_branch),
                "tibia_branch": int(g.tibia_branch),
            },
            "phi0": float(self.phi0),
            "phi0_deg": math.degrees(self.phi0),
            "body_pitch0": float(self.body_pitch0),
            "body_pitch0_deg": math.degrees(self.body_pitch0),
            "errors_deg": {
                "femur_rms": self.femur_rms_deg,
                "femur_max": self.femur_max_deg,
                "tibia_rms": self.tibia_rms_deg,
                "tibia_max": self.tibia_max_deg,
            },
            "assembly": {
                "grashof": a.grashof.value,
                "min_transmission_deg_femur": math.degrees(math.asin(min(1.0, a.min_transmission_sin_femur))),
                "min_transmission_deg_tibia": math.degrees(math.asin(min(1.0, a.min_transmission_sin_tibia))),
                "max_closure_residual": a.max_closure_residual,
            },
            "stages": [
                {
                    "stage": s.stage,
                    "branch": s.branch,
                    "cost": s.cost,
                    "branch_costs": {str(b): c for b, c in s.branch_costs},
                    "nfev": s.nfev,
                    "nit": s.nit,
                    "polish_nfev": s.polish_nfev,
                    "message": s.message,
                }
                for s in self.stages
            ],
            "wall_time_s": self.wall_time_s,
            "settings": {
                "maxiter": self.settings.maxiter,
                "popsize": self.settings.popsize,
                "restarts": self.settings.restarts,
                "seed": self.settings.seed,
                "samples": self.settings.samples,
                "min_transmission_deg": self.settings.min_transmission_deg,
            },
        }

    def plot(self, path: str | Path) -> Path:
        """Writes a Fig. 3-style PNG of generated vs target angles (see :mod:`biped_pin.app.figures`)."""
        from biped_pin.app.figures import plot_synthesis

        return plot_synthesis(self, path)


# ---------------------------------------------------------------------------------------------
# Optimisation driver


@dataclass(frozen=True, eq=False)
class _StageOutcome:
    x: FloatArray
    cost: float
    branch: int
    stats: StageStats


def _global_then_polish(
    make_problem: Callable[[int], Any],
    branches: tuple[int, ...],
    de_bounds: list[tuple[float, float]],
    to_polish: Callable[[Any, np.ndarray], np.ndarray],
    polish_bounds: tuple[np.ndarray, np.ndarray],
    settings: SynthesisSettings,
    rng: np.random.Generator,
    stage: str,
) -> _StageOutcome:
    best: tuple[float, int, np.ndarray, Any] | None = None
    branch_costs: list[tuple[int, float]] = []
    nfev = nit = 0
    for branch in branches:
        problem = make_problem(branch)
        branch_best: tuple[float, np.ndarray] | None = None
        counter = [0]

        def cost(x: np.ndarray, problem: Any = problem, counter: list[int] = counter) -> np.ndarray:
            counter[0] += x.shape[1]
            return problem.population_cost(x)

        for _ in range(settings.restarts):
            res = differential_evolution(
                cost,
                de_bounds,
                maxiter=settings.maxiter,
                popsize=settings.popsize,
                tol=settings.tol,
                atol=settings.atol,
                rng=rng,
                polish=False,
                init="sobol",
                updating="deferred",
                vectorized=True,
            )
            nit += int(res.nit)
            if branch_best is None or res.fun < branch_best[0]:
                branch_best = (float(res.fun), np.asarray(res.x, dtype=float))
        assert branch_best is not None  # restarts >= 1 (validated)
        nfev += counter[0]
        branch_costs.append((branch, branch_best[0]))
        if best is None or branch_best[0] < best[0]:
            best = (branch_best[0], branch, branch_best[1], problem)
    assert best is not None
    cost, branch, x_de, problem = best
    if cost >= PENALTY:
        raise _no_linkage(stage, branch_costs, x_de)
    y0 = to_polish(problem, x_de)
    lo, hi = polish_bounds
    y0 = np.clip(y0, lo, hi)
    tol = settings.polish_tol
    sol = least_squares(
        problem.residuals, y0, bounds=(lo, hi), xtol=tol, ftol=tol, gtol=tol, method="trf", x_scale="jac"
    )
    y_best = y0
    polished_cost = float(np.sum(sol.fun**2))
    start_cost = float(np.sum(problem.residuals(y0) ** 2))
    if polished_cost <= start_cost:
        y_best, cost = np.asarray(sol.x, dtype=float), polished_cost
    else:
        cost = start_cost
    # Polishing may refine the winning branch; record the polished value for it.
    branch_costs = [(b, cost if b == branch else c) for b, c in branch_costs]
    stats = StageStats(
        stage=stage,
        branch=branch,
        cost=cost,
        branch_costs=tuple(branch_costs),
        nfev=nfev,
        nit=nit,
        polish_nfev=int(sol.nfev),
        message=str(sol.message),
    )
    return _StageOutcome(x=readonly(y_best), cost=cost, branch=branch, stats=stats)


def _no_linkage(stage: str, branch_costs: list[tuple[int, float]], x: np.ndarray) -> SynthesisError:
    names = {"femur": ("r_i", "r_3", "r_4", "phi0"), "tibia": ("r_m", "r_5", "r_6", "r_7", "alpha_mech")}[stage]
    point = ", ".join(f"{n} = {v:.6g}" for n, v in zip(names, x, strict=True))
    costs = ", ".join(f"branch {b:+d}: violation {c - PENALTY:.3g}" for b, c in branch_costs)
    return SynthesisError(
        f"{stage} stage: no buildable linkage (full crank rotation with transmission angle >= the minimum) "
        f"within the bounds; least-violating point {point} ({costs}). Widen the bounds, lower "
        "min_transmission_deg or increase maxiter/popsize."
    )


def _femur_stage(target: TargetGait, settings: SynthesisSettings, rng: np.random.Generator) -> _StageOutcome:
    phase, weight = _window_nodes(settings.window, settings.samples)
    femur_target = target.femur_at(phase)
    cos_min = math.cos(math.radians(settings.min_transmission_deg))
    b = settings.bounds
    de_bounds = [b.crank_length, b.femur_coupler_length, b.femur_lever_length, (0.0, _TWO_PI)]

    pitch_bounds = settings.body_pitch_bounds or (-math.inf, math.inf)

    def make(branch: int) -> _FemurProblem:
        return _FemurProblem(settings.body_length, branch, phase, weight, femur_target, cos_min, pitch_bounds)

    def to_polish(problem: _FemurProblem, x: np.ndarray) -> np.ndarray:
        return np.append(x, problem.best_pitch(*x))

    lo = np.array([b.crank_length[0], b.femur_coupler_length[0], b.femur_lever_length[0], -np.inf, pitch_bounds[0]])
    hi = np.array([b.crank_length[1], b.femur_coupler_length[1], b.femur_lever_length[1], np.inf, pitch_bounds[1]])
    return _global_then_polish(make, settings.femur_branches, de_bounds, to_polish, (lo, hi), settings, rng, "femur")


def _tibia_setup(
    target: TargetGait, settings: SynthesisSettings, femur_x: ArrayLike, femur_branch: int
) -> tuple[Callable[[int], _TibiaProblem], list[tuple[float, float]], tuple[np.ndarray, np.ndarray]]:
    """Tibia-stage problem factory (per branch), global-search bounds and polish bounds."""
    r_i, r_3, r_4, phi0, pitch = (float(v) for v in np.asarray(femur_x, dtype=float))
    phase, weight = _window_nodes(settings.window, settings.samples)
    q_window = stride_crank_angle(phi0, phase)
    q_check = np.linspace(0.0, _TWO_PI, settings.check_samples, endpoint=False)
    one = (np.array([r_i]), np.array([r_3]), np.array([r_4]))
    theta_m_window = _femur_body_angles(settings.body_length, *one, q_window[None, :], femur_branch)[0]
    theta_m_check = _femur_body_angles(settings.body_length, *one, q_check[None, :], femur_branch)[0]
    cos_min = math.cos(math.radians(settings.min_transmission_deg))
    b = settings.bounds
    rm_bounds = (max(b.femur_length[0], r_4), max(b.femur_length[1], r_4 * (1.0 + 1e-9)))
    de_bounds = [rm_bounds, b.crank_arm_length, b.tibia_coupler_length, b.tibia_lever_length, b.alpha_mech]
    target_body = target.tibia_at(phase) - pitch

    def make(branch: int) -> _TibiaProblem:
        return _TibiaProblem(
            theta_m_window, theta_m_check, q_window, q_check, settings.body_length, branch, weight, target_body, cos_min
        )

    lo = np.array([rm_bounds[0], b.crank_arm_length[0], b.tibia_coupler_length[0], b.tibia_lever_length[0], -np.inf])
    hi = np.array([rm_bounds[1], b.crank_arm_length[1], b.tibia_coupler_length[1], b.tibia_lever_length[1], np.inf])
    return make, de_bounds, (lo, hi)


def _tibia_stage(
    target: TargetGait, settings: SynthesisSettings, rng: np.random.Generator, femur: _StageOutcome
) -> _StageOutcome:
    make, de_bounds, polish_bounds = _tibia_setup(target, settings, femur.x, femur.branch)
    return _global_then_polish(
        make,
        settings.tibia_branches,
        de_bounds,
        lambda p, x: np.asarray(x, float),
        polish_bounds,
        settings,
        rng,
        "tibia",
    )


def _confirm_buildable(geometry: LegGeometry, samples: int) -> AssemblyReport:
    q = np.linspace(0.0, _TWO_PI, samples, endpoint=False)
    margin_femur, margin_tibia = closure_margins(geometry, q)
    if not (np.all(margin_femur >= 0.0) and np.all(margin_tibia >= 0.0)):
        loop = "femur" if not np.all(margin_femur >= 0.0) else "tibia"
        raise SynthesisError(
            f"the synthesised {loop} loop opens on a dense crank grid ({samples} angles): {geometry!r}. "
            "Raise check_samples or min_transmission_deg."
        )
    try:
        return check_assembly(geometry)
    except BipedPinError as e:
        raise SynthesisError(f"the synthesised linkage does not assemble over the whole turn: {e}") from e


def _fit_errors(
    geometry: LegGeometry, phi0: float, pitch: float, target: TargetGait, window: Window, n: int
) -> tuple[float, float, float, float]:
    phase = _eval_grid(window, n)
    femur, tibia = generated_angles(geometry, phi0, pitch, phase)
    e_f = np.degrees(wrap_angle(femur - target.femur_at(phase)))
    e_t = np.degrees(wrap_angle(tibia - target.tibia_at(phase)))
    if window == "stride":
        rms_f, rms_t = math.sqrt(np.mean(e_f**2)), math.sqrt(np.mean(e_t**2))
    else:  # trapezoid over the closed interval [0, 0.5]
        w = np.full(n, 1.0 / (n - 1))
        w[[0, -1]] *= 0.5
        rms_f, rms_t = math.sqrt(float(w @ e_f**2)), math.sqrt(float(w @ e_t**2))
    return rms_f, float(np.max(np.abs(e_f))), rms_t, float(np.max(np.abs(e_t)))


def _curves(geometry: LegGeometry, phi0: float, pitch: float, target: TargetGait, n: int = 401) -> SynthesisCurves:
    phase = np.linspace(0.0, 1.0, n)
    femur, tibia = generated_angles(geometry, phi0, pitch, phase)
    femur_t, tibia_t = target.femur_at(phase), target.tibia_at(phase)
    # Express the generated angles on the target's 2 pi branch (plot continuity).
    femur = femur_t + wrap_angle(femur - femur_t)
    tibia = tibia_t + wrap_angle(tibia - tibia_t)
    return SynthesisCurves(readonly(phase), readonly(femur), readonly(tibia), readonly(femur_t), readonly(tibia_t))


def _result(
    geometry: LegGeometry,
    phi0: float,
    pitch: float,
    target: TargetGait,
    settings: SynthesisSettings,
    stages: tuple[StageStats, ...],
    started: float,
) -> SynthesisResult:
    assembly = _confirm_buildable(geometry, 10 * settings.check_samples)
    phi0 = float(phi0 % _TWO_PI)
    pitch = float(wrap_angle(pitch))
    errors = _fit_errors(geometry, phi0, pitch, target, settings.window, settings.eval_samples)
    return SynthesisResult(
        geometry=geometry,
        phi0=phi0,
        body_pitch0=pitch,
        window=settings.window,
        femur_rms_deg=errors[0],
        femur_max_deg=errors[1],
        tibia_rms_deg=errors[2],
        tibia_max_deg=errors[3],
        target=target,
        curves=_curves(geometry, phi0, pitch, target),
        assembly=assembly,
        stages=stages,
        wall_time_s=time.perf_counter() - started,
        settings=settings,
    )


def synthesize(target: TargetGait, settings: SynthesisSettings | None = None) -> SynthesisResult:
    """Fits the six-link leg to ``target`` in the paper's two stages (femur, then tibia).

    Args:
        target: Femur and tibia angles over one stride.
        settings: Bounds, branches, window and optimiser knobs; default :class:`SynthesisSettings`
            (``SynthesisSettings.fast()`` for tests).

    Returns:
        The fitted geometry, ``phi0``, ``body_pitch0``, dense-grid errors and optimiser stats.

    Raises:
        SynthesisError: No buildable linkage (full crank turn, transmission angle above the
            minimum) within the bounds; the message gives the least-violating point.
    """
    settings = settings if settings is not None else SynthesisSettings()
    started = time.perf_counter()
    rng = np.random.default_rng(settings.seed)
    femur = _femur_stage(target, settings, rng)
    tibia = _tibia_stage(target, settings, rng, femur)
    r_i, r_3, r_4, phi0, pitch = (float(v) for v in femur.x)
    r_m, r_5, r_6, r_7, alpha = (float(v) for v in tibia.x)
    geometry = LegGeometry(
        body_length=settings.body_length,
        crank_length=r_i,
        crank_arm_length=r_5,
        alpha_mech=float(alpha % _TWO_PI),
        femur_coupler_length=r_3,
        femur_lever_length=r_4,
        femur_length=r_m,
        tibia_coupler_length=r_6,
        tibia_lever_length=r_7,
        tibia_length=r_m,
        femur_branch=femur.branch,
        tibia_branch=tibia.branch,
    )
    return _result(geometry, phi0, pitch, target, settings, (femur.stats, tibia.stats), started)


def fit_offsets(
    geometry: LegGeometry, target: TargetGait, settings: SynthesisSettings | None = None
) -> SynthesisResult:
    """Best crank phase ``phi0`` and body pitch ``body_pitch0`` of a *given* leg for ``target``.

    Minimises ``f_fem + f_tib`` (eqs. (15) + (17)) over the two offsets only: a scan of ``phi0``
    over a full turn with ``body_pitch0`` eliminated in closed form, then a least-squares polish.
    Useful to ask how well an existing design (e.g. the paper's) follows a target.

    Args:
        geometry: The leg (must assemble over the whole turn).
        target: The target gait.
        settings: ``window``, ``samples``, ``eval_samples`` and ``polish_tol`` are used.

    Returns:
        A result with the unchanged geometry (``stages`` holds one ``"offsets"`` entry).
    """
    settings = settings if settings is not None else SynthesisSettings()
    started = time.perf_counter()
    check_assembly(geometry)
    phase, weight = _window_nodes(settings.window, settings.samples)
    targets = np.concatenate([target.femur_at(phase), target.tibia_at(phase)])
    w2 = np.concatenate([weight, weight])

    def errors(phi0: np.ndarray) -> np.ndarray:
        femur, tibia = generated_angles(geometry, 0.0, 0.0, phase[None, :] - phi0[:, None] / _TWO_PI)
        return _aligned(targets[None, :] - np.concatenate([femur, tibia], axis=1))

    scan = np.linspace(0.0, _TWO_PI, 720, endpoint=False)
    err = errors(scan)
    err = err - (err @ w2 / w2.sum())[:, None]
    k = int(np.argmin((err**2) @ w2))

    def residuals(y: np.ndarray) -> np.ndarray:
        return np.sqrt(w2) * (errors(np.array([y[0]]))[0] - y[1])

    e0 = errors(scan[k : k + 1])[0]
    y0 = np.array([scan[k], float(e0 @ w2 / w2.sum())])
    tol = settings.polish_tol
    sol = least_squares(residuals, y0, xtol=tol, ftol=tol, gtol=tol, method="lm")
    cost = float(np.sum(sol.fun**2))
    stats = StageStats(
        stage="offsets",
        branch=int(geometry.femur_branch),
        cost=cost,
        branch_costs=((int(geometry.femur_branch), cost),),
        nfev=scan.size,
        nit=1,
        polish_nfev=int(sol.nfev),
        message=str(sol.message),
    )
    return _result(geometry, float(sol.x[0]), float(sol.x[1]), target, settings, (stats,), started)
