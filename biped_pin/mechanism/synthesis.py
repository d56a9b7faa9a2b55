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
crank-angle grid, and the result is confirmed with :func:`biped_pin.mechanism.assembly.closure_margins`
on a dense grid and :func:`biped_pin.mechanism.assembly.check_assembly`. Unbuildable candidates get the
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
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import differential_evolution, least_squares

from biped_pin._checks import door
from biped_pin._common import readonly
from biped_pin.conventions import wrap_angle
from biped_pin.errors import BipedPinError, SynthesisError
from biped_pin.mechanism.assembly import AssemblyReport, check_assembly, closure_margins
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.synthesis_objectives import (
    PENALTY,
    TWO_PI,
    WALKER_SPAN,
    FemurProblem,
    SynthesisSettings,
    TibiaProblem,
    Window,
    eval_grid,
    femur_body_angles,
    generated_angles,
    stride_crank_angle,
    window_nodes,
)
from biped_pin.mechanism.synthesis_result import StageStats, SynthesisCurves, SynthesisResult
from biped_pin.mechanism.synthesis_walker import grid as walker_grid
from biped_pin.mechanism.synthesis_walker_checks import check_walker, no_walker_error, walker_fit_settings
from biped_pin.mechanism.target_gait import TargetGait

FloatArray = NDArray[np.float64]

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

        def population_cost(x: np.ndarray, problem: Any = problem, counter: list[int] = counter) -> np.ndarray:
            counter[0] += x.shape[1]
            result: np.ndarray = problem.population_cost(x)
            return result

        for _ in range(settings.restarts):
            res = differential_evolution(
                population_cost,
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
        raise _unbuildable(problem, stage, branch_costs, x_de)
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


def _unbuildable(problem: Any, stage: str, branch_costs: list[tuple[int, float]], x: np.ndarray) -> SynthesisError:
    """The error of a stage whose best candidate is no linkage (or, with walker constraints, no walker)."""
    walker = isinstance(problem, TibiaProblem) and problem.walker is not None
    if walker:
        walker_error = no_walker_error(problem, x)
        if walker_error is not None:
            return walker_error
    offset = WALKER_SPAN if walker else 0.0
    return _no_linkage(stage, [(b, c - offset) for b, c in branch_costs], x)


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
    phase, weight = window_nodes(settings.window, settings.samples)
    femur_target = target.femur_at(phase)
    cos_min = math.cos(math.radians(settings.min_transmission_deg))
    b = settings.bounds
    de_bounds = [b.crank_length, b.femur_coupler_length, b.femur_lever_length, (0.0, TWO_PI)]

    pitch_bounds = settings.body_pitch_bounds or (-math.inf, math.inf)

    def make(branch: int) -> FemurProblem:
        return FemurProblem(settings.body_length, branch, phase, weight, femur_target, cos_min, pitch_bounds)

    def to_polish(problem: FemurProblem, x: np.ndarray) -> np.ndarray:
        return np.append(x, problem.best_pitch(*x))

    lo = np.array([b.crank_length[0], b.femur_coupler_length[0], b.femur_lever_length[0], -np.inf, pitch_bounds[0]])
    hi = np.array([b.crank_length[1], b.femur_coupler_length[1], b.femur_lever_length[1], np.inf, pitch_bounds[1]])
    return _global_then_polish(make, settings.femur_branches, de_bounds, to_polish, (lo, hi), settings, rng, "femur")


def _tibia_setup(
    target: TargetGait, settings: SynthesisSettings, femur_x: ArrayLike, femur_branch: int
) -> tuple[Callable[[int], TibiaProblem], list[tuple[float, float]], tuple[np.ndarray, np.ndarray]]:
    """Tibia-stage problem factory (per branch), global-search bounds and polish bounds."""
    r_i, r_3, r_4, phi0, pitch = (float(v) for v in np.asarray(femur_x, dtype=float))
    phase, weight = window_nodes(settings.window, settings.samples)
    q_window = stride_crank_angle(phi0, phase)
    q_check = np.linspace(0.0, TWO_PI, settings.check_samples, endpoint=False)
    one = (np.array([r_i]), np.array([r_3]), np.array([r_4]))
    theta_m_window = femur_body_angles(settings.body_length, *one, q_window[None, :], femur_branch)[0]
    theta_m_check = femur_body_angles(settings.body_length, *one, q_check[None, :], femur_branch)[0]
    cos_min = math.cos(math.radians(settings.min_transmission_deg))
    b = settings.bounds
    rm_bounds = (max(b.femur_length[0], r_4), max(b.femur_length[1], r_4 * (1.0 + 1e-9)))
    de_bounds = [rm_bounds, b.crank_arm_length, b.tibia_coupler_length, b.tibia_lever_length, b.alpha_mech]
    target_body = target.tibia_at(phase) - pitch
    walker = settings.walker
    q_walker = theta_m_walker = None
    if walker is not None:
        q_walker = walker_grid(walker)
        theta_m_walker = femur_body_angles(settings.body_length, *one, q_walker[None, :], femur_branch)[0]

    def make(branch: int) -> TibiaProblem:
        return TibiaProblem(
            theta_m_window,
            theta_m_check,
            q_window,
            q_check,
            settings.body_length,
            branch,
            weight,
            target_body,
            cos_min,
            walker,
            theta_m_walker,
            q_walker,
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
    q = np.linspace(0.0, TWO_PI, samples, endpoint=False)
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
    phase = eval_grid(window, n)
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


def fit_result(
    geometry: LegGeometry,
    phi0: float,
    pitch: float,
    target: TargetGait,
    settings: SynthesisSettings,
    stages: tuple[StageStats, ...],
    started: float,
) -> SynthesisResult:
    """The result of a fitted leg: confirms it builds on a dense grid, measures the fit, draws its curves."""
    assembly = _confirm_buildable(geometry, 10 * settings.check_samples)
    phi0 = float(phi0 % TWO_PI)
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


@door(target=TargetGait, settings=(SynthesisSettings, None))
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
    requested = settings
    if settings.walker is not None:
        settings = walker_fit_settings(settings)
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
        alpha_mech=float(alpha % TWO_PI),
        femur_coupler_length=r_3,
        femur_lever_length=r_4,
        femur_length=r_m,
        tibia_coupler_length=r_6,
        tibia_lever_length=r_7,
        tibia_length=r_m,
        femur_branch=femur.branch,
        tibia_branch=tibia.branch,
    )
    result = fit_result(geometry, phi0, pitch, target, requested, (femur.stats, tibia.stats), started)
    if requested.walker is not None:
        check_walker(result.geometry, requested)
    return result
