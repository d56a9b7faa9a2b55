"""Synthesis objectives (eqs. (15), (17)): settings, bounds, the angles a linkage generates, and the
femur and tibia stage costs with their buildability penalties."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from biped_pin.conventions import wrap_angle
from biped_pin.errors import SynthesisError
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.kinematics import (
    circle_intersection,
    leg_kinematics,
)
from biped_pin.mechanism.synthesis_settings import TWO_PI, SynthesisBounds, SynthesisSettings, Window
from biped_pin.mechanism.synthesis_walker import (
    WalkerConstraints,
    WalkerMeasures,
    walker_measures,
    walker_violations,
)

FloatArray = NDArray[np.float64]

#: Cost given to an unbuildable candidate, plus its constraint violation [rad^2]. Any buildable
#: candidate costs less than pi^2.
PENALTY: float = 1.0e3

#: With walker constraints: an unbuildable tibia candidate costs PENALTY + WALKER_SPAN + its
#: violation, a buildable one that is no walker PENALTY + its walker violation (capped below
#: WALKER_SPAN), so the search moves from unbuildable to buildable to walker.
WALKER_SPAN: float = 100.0


# ---------------------------------------------------------------------------------------------
# Generated angles (the reference path, through kinematics.leg_kinematics)


def stride_crank_angle(phi0: float, phase: ArrayLike) -> FloatArray:
    """Body-relative crank angle ``q_i = phi0 - 2 pi phase`` (clockwise crank) [rad]."""
    return np.asarray(phi0 - TWO_PI * np.asarray(phase, dtype=float), dtype=float)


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


def window_nodes(window: Window, n: int) -> tuple[FloatArray, FloatArray]:
    """Quadrature nodes (phase) and weights (sum 1) over the window."""
    if window == "stride":
        return np.arange(n) / n, np.full(n, 1.0 / n)
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.25 * (x + 1.0), 0.5 * w


def eval_grid(window: Window, n: int) -> FloatArray:
    if window == "stride":
        return np.arange(n) / n
    return np.linspace(0.0, 0.5, n)


def aligned(diff: np.ndarray) -> np.ndarray:
    """Angle differences (..., N) made continuous around the first one (no 2 pi jumps)."""
    ref = diff[..., :1]
    result: np.ndarray = ref + wrap_angle(diff - ref)
    return result


def _cos_transmission(a: np.ndarray, b: np.ndarray, d: np.ndarray) -> np.ndarray:
    """cos of the angle between sides a and b of a triangle with third side d (law of cosines)."""
    result: np.ndarray = (a**2 + b**2 - d**2) / (2.0 * a * b)
    return result


def _femur_violation(r_b: float, r_i: np.ndarray, r_3: np.ndarray, r_4: np.ndarray, cos_min: float) -> np.ndarray:
    """Exact buildability violation of the femur four-bar over a full crank turn (0 = buildable).

    |C - B| sweeps [|r_b - r_i|, r_b + r_i] once per turn and the transmission angle's cosine is
    monotonic in it, so the two extremes decide.
    """
    lo = np.abs(r_b - r_i)
    hi = r_b + r_i
    c_lo = np.abs(_cos_transmission(r_3, r_4, lo))
    c_hi = np.abs(_cos_transmission(r_3, r_4, hi))
    result: np.ndarray = np.maximum(c_lo - cos_min, 0.0) + np.maximum(c_hi - cos_min, 0.0)
    return result


def femur_body_angles(
    r_b: float, r_i: np.ndarray, r_3: np.ndarray, r_4: np.ndarray, q: np.ndarray, branch: int
) -> np.ndarray:
    """Body-frame femur angle theta_m (S, N) for crank angles q (S, N); NaN where open."""
    hip = np.array([r_b, 0.0])
    c = r_i[:, None, None] * np.stack([np.cos(q), np.sin(q)], axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        d, _ = circle_intersection(np.broadcast_to(hip, c.shape), r_4[..., None], c, r_3[..., None], branch)
    result: np.ndarray = np.arctan2(d[..., 1], d[..., 0] - r_b)
    return result


def tibia_body_angles(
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
class FemurProblem:
    r_b: float
    branch: int
    phase: FloatArray
    weight: FloatArray
    target: FloatArray
    cos_min: float
    pitch_bounds: tuple[float, float] = (-math.inf, math.inf)

    def angles(self, r_i: np.ndarray, r_3: np.ndarray, r_4: np.ndarray, phi0: np.ndarray) -> np.ndarray:
        q = phi0[:, None] - TWO_PI * self.phase[None, :]
        return femur_body_angles(self.r_b, r_i, r_3, r_4, q, self.branch)

    def population_cost(self, x: np.ndarray) -> np.ndarray:
        """Cost (S,) of candidates x = (r_i, r_3, r_4, phi0) as rows (4, S); pitch eliminated."""
        r_i, r_3, r_4, phi0 = (np.atleast_1d(v) for v in x)
        violation = _femur_violation(self.r_b, r_i, r_3, r_4, self.cos_min)
        ok = violation <= 0.0
        cost = PENALTY + violation
        if np.any(ok):
            err = aligned(self.target[None, :] - self.angles(r_i[ok], r_3[ok], r_4[ok], phi0[ok]))
            err = err - np.clip(err @ self.weight, *self.pitch_bounds)[:, None]
            cost[ok] = (err**2) @ self.weight
        result: np.ndarray = cost
        return result

    def residuals(self, y: np.ndarray) -> np.ndarray:
        """Weighted residuals (N,) of y = (r_i, r_3, r_4, phi0, body_pitch0) for least squares."""
        r_i, r_3, r_4, phi0, pitch = (np.array([v]) for v in y)
        if _femur_violation(self.r_b, r_i, r_3, r_4, self.cos_min)[0] > 0.0:
            return np.full(self.phase.size, math.sqrt(PENALTY / self.phase.size))
        err = aligned(self.target[None, :] - pitch[:, None] - self.angles(r_i, r_3, r_4, phi0))[0]
        result: np.ndarray = np.sqrt(self.weight) * err
        return result

    def best_pitch(self, r_i: float, r_3: float, r_4: float, phi0: float) -> float:
        err = aligned(self.target[None, :] - self.angles(*(np.array([v]) for v in (r_i, r_3, r_4, phi0))))[0]
        return float(np.clip(err @ self.weight, *self.pitch_bounds))


@dataclass(frozen=True, eq=False)
class TibiaProblem:
    femur_angle_window: FloatArray  # theta_m at the window nodes (N,)
    femur_angle_check: FloatArray  # theta_m on the full-turn grid (M,)
    q_window: FloatArray
    q_check: FloatArray
    r_b: float
    branch: int
    weight: FloatArray
    target_body: FloatArray  # target tibia minus body_pitch0 (N,)
    cos_min: float
    walker: WalkerConstraints | None = None
    femur_angle_walker: FloatArray | None = None  # theta_m on the walker grid (W,)
    q_walker: FloatArray | None = None  # the walker grid's crank angles (W,)

    def _knee(self, r_m: np.ndarray, theta_m: np.ndarray) -> np.ndarray:
        unit = np.stack([np.cos(theta_m), np.sin(theta_m)], axis=-1)
        result: np.ndarray = np.array([self.r_b, 0.0]) + r_m[:, None, None] * unit[None, :, :]
        return result

    def buildability_violation(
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
        theta, _ = tibia_body_angles(knee, r_5, r_6, r_7, alpha, q, self.branch)
        return theta

    def walker_measures(
        self, r_m: np.ndarray, r_5: np.ndarray, r_6: np.ndarray, r_7: np.ndarray, alpha: np.ndarray
    ) -> WalkerMeasures:
        """Largest level step, clearance and double-support pitch (S,) of buildable candidates."""
        if self.walker is None or self.femur_angle_walker is None or self.q_walker is None:
            raise SynthesisError("this tibia problem has no walker constraints")
        knee = self._knee(r_m, self.femur_angle_walker)
        q = np.broadcast_to(self.q_walker, (r_m.size, self.q_walker.size))
        theta, _ = tibia_body_angles(knee, r_5, r_6, r_7, alpha, q, self.branch)
        foot = knee + r_m[:, None, None] * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        return walker_measures(self.r_b, self.femur_angle_walker, foot, self.walker.step_length)

    def walker_violations(
        self, r_m: np.ndarray, r_5: np.ndarray, r_6: np.ndarray, r_7: np.ndarray, alpha: np.ndarray
    ) -> dict[str, np.ndarray]:
        """Violation (S,) of each walker requirement of buildable candidates (all 0 without walker)."""
        if self.walker is None:
            return {"none": np.zeros(r_m.size)}
        return walker_violations(self.walker_measures(r_m, r_5, r_6, r_7, alpha), self.walker)

    def population_cost(self, x: np.ndarray) -> np.ndarray:
        """Cost (S,) of candidates x = (r_m, r_5, r_6, r_7, alpha_mech) as rows (5, S)."""
        r_m, r_5, r_6, r_7, alpha = (np.atleast_1d(v) for v in x)
        violation = self.buildability_violation(r_m, r_5, r_6, r_7, alpha)
        if self.walker is not None:
            # Buildable non-walkers rank below every unbuildable candidate (which gets +WALKER_SPAN).
            built = violation <= 0.0
            violation[~built] += WALKER_SPAN
            if np.any(built):
                walk = sum(
                    self.walker_violations(r_m[built], r_5[built], r_6[built], r_7[built], alpha[built]).values()
                )
                violation[built] = np.minimum(walk, 0.5 * WALKER_SPAN)
        ok = violation <= 0.0
        cost = PENALTY + violation
        if np.any(ok):
            err = aligned(self.target_body[None, :] - self.angles(r_m[ok], r_5[ok], r_6[ok], r_7[ok], alpha[ok]))
            cost[ok] = (err**2) @ self.weight
        result: np.ndarray = cost
        return result

    def residuals(self, y: np.ndarray) -> np.ndarray:
        cols = [np.array([v]) for v in y]
        # cast: a sum of (1,) arrays (never of none: every requirement has an entry) is an array, not 0.
        if (
            self.buildability_violation(*cols)[0] > 0.0
            or cast(np.ndarray, sum(self.walker_violations(*cols).values()))[0] > 0.0
        ):
            return np.full(self.weight.size, math.sqrt(PENALTY / self.weight.size))
        err = aligned(self.target_body[None, :] - self.angles(*cols))[0]
        result: np.ndarray = np.sqrt(self.weight) * err
        return result


#: The settings (:mod:`biped_pin.mechanism.synthesis_settings`) are re-exported.
__all__ = [
    "FemurProblem",
    "FloatArray",
    "PENALTY",
    "SynthesisBounds",
    "SynthesisSettings",
    "TWO_PI",
    "TibiaProblem",
    "WALKER_SPAN",
    "Window",
    "aligned",
    "eval_grid",
    "femur_body_angles",
    "generated_angles",
    "stride_crank_angle",
    "tibia_body_angles",
    "window_nodes",
]
