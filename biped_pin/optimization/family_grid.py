r"""The zero dynamics of many h_d shapes and mass pairs at once: the vectorised core of the global search.

:func:`family_grid` evaluates, at one double support, the restricted fixed point (12), condition (11)
and the step time of every shape (S, M - 1) and every femur/tibia mass pair (K, 2): the model's tables
are affine in the two mass factors, so the compiled surface integrands (:mod:`biped_pin.walking.kernel_surface`)
run at three mass settings per shape and numpy combines them for every mass. :func:`clearance_of` is the
batched swing clearance of the shapes. :mod:`~biped_pin.optimization.global_search` drives them over its
search space; both equal :func:`biped_pin.stability.zero_dynamics.zero_dynamics` member by member (tests).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import cumulative_simpson, simpson

from biped_pin.conventions import LEG_NAMES
from biped_pin.dynamics.tabulated import TabulatedModel
from biped_pin.mechanism.composition import DoubleSupport, biped_kinematics
from biped_pin.optimization.problem import GaitProblem
from biped_pin.optimization.shooting import base_models
from biped_pin.walking.control import Passive
from biped_pin.walking.kernel import Packed, pack
from biped_pin.walking.kernel_surface import mass_affine_impact, surface_integrands
from biped_pin.walking.rollout import thread_count
from biped_pin.walking.virtual_constraint import crank_progress_constraint

FloatArray = NDArray[np.float64]


def other_leg(stance: str) -> str:
    """The leg that is not ``stance``."""
    return next(leg for leg in LEG_NAMES if leg != stance)


def _surface_terms(
    models: list[TabulatedModel], support: DoubleSupport, progress: FloatArray, stance: str, samples: int, threads: int
) -> tuple[FloatArray, FloatArray, tuple[Packed, Packed, Packed]]:
    """(1/kappa, rate) (3, S, n) at the three mass settings of ``models``, and their packs."""
    constraint = crank_progress_constraint(support, progress[0])
    theta = np.linspace(constraint.theta_plus, constraint.theta_minus, samples)
    a0 = support.crank_angle_plus
    alphas = np.ascontiguousarray(
        a0 - math.pi * np.column_stack([np.zeros(len(progress)), progress, np.ones(len(progress))])
    )
    inv = np.empty((3, len(progress), samples))
    rate = np.empty_like(inv)
    p0, p1, p2 = (pack(m, constraint, Passive()) for m in models)
    packs = (p0, p1, p2)
    chunks = np.array_split(np.arange(len(progress)), threads)

    def run(job: tuple[int, NDArray[np.int64]]) -> None:
        b, rows = job
        inv[b, rows], rate[b, rows] = surface_integrands(packs[b], stance, alphas[rows], theta)

    jobs = [(b, rows) for b in range(3) for rows in chunks if rows.size]
    with ThreadPoolExecutor(max_workers=threads) as pool:
        list(pool.map(run, jobs))
    return inv, rate, packs


def _impact_rows(
    models: list[TabulatedModel],
    packs: tuple[Packed, Packed, Packed],
    masses: FloatArray,
    factors: FloatArray,
    q_minus: FloatArray,
    stance: str,
) -> tuple[FloatArray, FloatArray]:
    """Per mass (K,): a (K, 2) and b (K, 2) with sigma_2^- = a . qd^- and sigma_2^+ = b . qd^-
    (qd^- the pre-impact velocity; the impact is linear in it)."""
    a = np.empty((len(masses), 2))
    b = np.empty((len(masses), 2))
    for k, (ff, ft) in enumerate(factors):
        delta, q_after = mass_affine_impact(packs, float(ff), float(ft), stance, q_minus)
        model = models[0].with_mass_scale(femur=float(ff), tibia=float(ft))
        a[k] = model.tables[stance].evaluate(float(q_minus[0])).mass_matrix[1]
        b[k] = model.tables[other_leg(stance)].evaluate(float(q_after[0])).mass_matrix[1] @ delta
    return a, b


@dataclass(frozen=True)
class FamilyGrid:
    """The zero dynamics of S shapes x K masses at one step length (arrays (S, K); NaN: no fixed point).

    Attributes:
        step_time: [s].
        theta_dot_minus: [rad/s].
        delta_zero_sq: [-].
    """

    step_time: FloatArray
    theta_dot_minus: FloatArray
    delta_zero_sq: FloatArray


def family_grid(
    problem: GaitProblem,
    support: DoubleSupport,
    progress: FloatArray,
    masses: FloatArray,
    stance: str,
    samples: int = 301,
    threads: int | None = None,
) -> FamilyGrid:
    """The restricted fixed point (12) and step time of every shape ``progress`` (S, M - 1) and
    mass pair ``masses`` (K, 2) [kg] at the double support ``support``, on the problem's design."""
    threads = thread_count(threads)
    _, base = base_models(problem.design, problem.samples, problem.rotor_inertia, problem.motor_mass)
    models = [base, base.with_mass_scale(femur=2.0), base.with_mass_scale(tibia=2.0)]
    progress = np.atleast_2d(np.asarray(progress, float))
    inv3, rate3, packs = _surface_terms(models, support, progress, stance, samples, threads)
    factors = np.asarray(masses, float) / np.array([problem.design.masses.femur, problem.design.masses.tibia])

    def affine(x: FloatArray) -> FloatArray:  # (3, S, n) -> (S, K, n)
        out: FloatArray = (
            x[0][:, None, :]
            + (factors[None, :, 0, None] - 1.0) * (x[1] - x[0])[:, None, :]
            + (factors[None, :, 1, None] - 1.0) * (x[2] - x[0])[:, None, :]
        )
        return out

    inv_kappa, rate = affine(inv3), affine(rate3)
    span = support.theta_minus - support.theta_plus
    dt = 1.0 / (samples - 1)
    v_zero = -span * cumulative_simpson(rate * inv_kappa, dx=dt, axis=-1, initial=0.0)
    q_minus = np.array([support.crank_angle_plus - math.pi, support.theta_minus])
    a, b = _impact_rows(models, packs, masses, factors, q_minus, stance)
    degree = progress.shape[1] + 1
    end_slope = degree * (-math.pi * (1.0 - progress[:, -1])) / span if degree > 1 else np.full(len(progress), -math.pi)
    qd = np.stack([end_slope, np.ones_like(end_slope)], axis=-1)  # (S, 2)
    delta = (qd @ b.T) / (qd @ a.T)  # (S, K)
    delta_sq = delta**2
    v_minus, v_max = v_zero[..., -1], v_zero.max(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = np.where(delta_sq < 1.0, -v_minus / (1.0 - delta_sq), np.nan)
        exists = np.isfinite(zeta) & (zeta > 0.0) & (zeta > v_max / delta_sq)
        energy = delta_sq[..., None] * zeta[..., None] - v_zero  # zeta_2 along the step
        kappa = 1.0 / inv_kappa
        speed = np.abs(kappa) * np.sqrt(2.0 * np.maximum(energy, 0.0))
        moving = np.all(speed > 0.0, axis=-1) & exists
        step_time = np.where(
            moving, abs(span) * simpson(1.0 / np.where(speed > 0.0, speed, 1.0), dx=dt, axis=-1), np.nan
        )
        sign = math.copysign(1.0, span) * np.sign(np.mean(kappa, axis=-1))
        theta_dot = np.where(exists, kappa[..., -1] * sign * np.sqrt(2.0 * np.maximum(energy[..., -1], 0.0)), np.nan)
    return FamilyGrid(step_time, theta_dot, delta_sq)


def clearance_of(
    problem: GaitProblem, support: DoubleSupport, progress: FloatArray, margin: float = 0.03
) -> FloatArray:
    """Lowest swing-foot height [m] over s in [margin, 1 - margin] of each shape (S,), crank on h_d
    (the batched :func:`~biped_pin.optimization.discovery.swing_clearance_along`)."""
    progress = np.atleast_2d(np.asarray(progress, float))
    s = np.linspace(margin, 1.0 - margin, 200)
    degree = progress.shape[1] + 1
    coeffs = np.column_stack([np.zeros(len(progress)), progress, np.ones(len(progress))])
    basis = np.stack([math.comb(degree, k) * s**k * (1.0 - s) ** (degree - k) for k in range(degree + 1)], axis=1)
    crank = support.crank_angle_plus - math.pi * (coeffs @ basis.T)  # (S, 200)
    theta = support.theta_plus + s * (support.theta_minus - support.theta_plus)
    kin = biped_kinematics(problem.design.geometry, crank.ravel(), np.tile(theta, len(progress)))
    lowest: FloatArray = kin.swing_foot[:, 1].reshape(len(progress), -1).min(axis=1)
    return lowest
