"""The main job: from the target gait to a certified, documented gait (paper Sec. III-F, IV-B).

:func:`run_main_job` chains the pipeline on a design (default: the paper's example):

1. synthesis check — how well the design's own linkage follows the target gait (best crank
   phase and body pitch, :func:`biped_pin.mechanism.synthesis_offsets.fit_offsets`; the Fig. 3 equivalent);
2. gait optimisation — min of the integral of u^4 (eq. 18) under EQ1, EQ2, IN1-IN3
   (:mod:`biped_pin.optimization.solve`);
3. full-order verification — a walk with the contact checks on, the closed-loop fixed point
   and its eigenvalues, and the restricted (zero-dynamics) numbers;
4. beyond the paper (:mod:`biped_pin.app.main_studies`, on local processes) — both ends of
   the stable speed band with what limits each (masses fixed, and re-optimised per speed), the
   gait re-optimised with a motor (reflected rotor inertia on the crank and the motor's mass at
   the crank pivot, footnote 4), and a femur x tibia mass map at the design speed;
5. beyond the paper (:mod:`biped_pin.app.main_robust`, in this process while the studies run) —
   the robust gait (eq. 18 with margins) beside the nominal one, the robustness certificate of
   both and their walks at every corner of an uncertainty set with model error.

Everything is computed; the paper's numbers appear only in :mod:`biped_pin.paper` as references.
File output is the CLI's job (``biped-pin reproduce``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from biped_pin import paper
from biped_pin.app.main_robust import RobustGaits, robust_gaits
from biped_pin.app.main_studies import PendingStudies, StudyPlan, StudyResults, log_grid, marked_points
from biped_pin.app.study_pool import PointPool
from biped_pin.errors import OptimizationError
from biped_pin.io.design_toml import save_design
from biped_pin.mechanism.design import BipedDesign, paper_design
from biped_pin.mechanism.synthesis_offsets import fit_offsets
from biped_pin.mechanism.synthesis_result import SynthesisResult
from biped_pin.mechanism.target_gait import TargetGait
from biped_pin.optimization.discovery import with_design_bounds
from biped_pin.optimization.envelope_cells import certified_point
from biped_pin.optimization.find_gait import discover_gait
from biped_pin.optimization.problem import GaitPoint, GaitProblem
from biped_pin.optimization.solve import OptimizationResult
from biped_pin.optimization.transport_cost import (
    DEFAULT_MOTOR,
    electrical_cost_of_transport,
    mechanical_cost_of_transport,
)
from biped_pin.optimization.verify import Verification, verify
from biped_pin.scratch import owned_folder
from biped_pin.studies.envelope_summary import EnvelopeReport, envelope_report
from biped_pin.studies.gait_point import gait_point


@dataclass(frozen=True)
class MainJobSettings:
    """Settings of :func:`run_main_job` (SI).

    Attributes:
        walking_rate: EQ1 speed [m/s].
        steps_per_s: EQ1 step rate [1/s].
        mu: Friction coefficient (IN1).
        max_power: IN2 power limit [W] or None.
        friction_margin: The nominal gait's friction margin: |F_T/F_N| <= mu - this on the
            optimiser's step (0: on the cone). The one-step shooting's step is not the full-order
            orbit's, so an optimum on the cone can slip on its orbit by ~0.002 (then the verdict
            is "orbit stops"); a margin of that size keeps the certified orbit inside mu.
        degree: Bezier degree of h_d.
        max_iter: SLSQP iterations.
        verify_steps: Steps of the verification walk.
        speed_bounds: Search bracket (low, high) of the stable speed band with the optimum's masses
            fixed [m/s] (same step length).
        free_speed_bounds: Search bracket of the band with the masses re-optimised per speed
            [m/s], wider (re-optimised masses walk further from the design speed).
        speed_tol: The band's ends are found to +- this [m/s].
        study_max_iter: SLSQP iterations per study point.
        rotor_inertias: Reflected rotor inertias J N^2 on the crank of the motor study [kg m^2];
            the case J = 0 has no motor mass either (the bare design, re-optimised the same way).
        motor_mass: Motor + gearhead mass at the crank pivot O in the motor study [kg].
        femur_map: (lightest, heaviest) femur mass m_m of the mass map [kg] (log-spaced).
        tibia_map: (lightest, heaviest) tibia mass m_9 of the mass map [kg] (log-spaced).
        map_points: Grid points per mass axis of the map.
        study_workers: Processes of the studies (None: all cores; 0: in this process).
        study_point_timeout: Limit per study point [s] (a row with the reason past it).
        robustness: Also optimise the robust gait and certify both (:mod:`biped_pin.app.main_robust`).
        envelope: Also trace the design's walking envelope with reduced settings
            (:data:`~biped_pin.studies.envelope_summary.REDUCED_ENVELOPE`, masses free, the request marked).
    """

    walking_rate: float = paper.REFERENCE["walking_rate_mps"]
    steps_per_s: float = paper.REFERENCE["steps_per_s"]
    mu: float = paper.FRICTION_COEFFICIENT
    max_power: float | None = None
    friction_margin: float = 0.0
    degree: int = 4
    max_iter: int = 40
    verify_steps: int = 3
    speed_bounds: tuple[float, float] = (0.30, 0.70)
    free_speed_bounds: tuple[float, float] = (0.20, 0.90)
    speed_tol: float = 0.01
    study_max_iter: int = 10
    rotor_inertias: tuple[float, ...] = (0.0, 0.002, 0.01)
    motor_mass: float = 0.3
    femur_map: tuple[float, float] = (0.2, 2.0)
    tibia_map: tuple[float, float] = (0.2, 1.0)
    map_points: int = 3
    study_workers: int | None = None
    study_point_timeout: float = 60.0
    robustness: bool = True
    envelope: bool = True

    def __post_init__(self) -> None:
        for name in ("speed_bounds", "free_speed_bounds"):
            bounds = tuple(getattr(self, name))
            low, high = (float(v) for v in bounds) if len(bounds) == 2 else (math.nan, math.nan)
            if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low < high):
                raise OptimizationError(f"{name}: need 0 < low < high m/s, got {getattr(self, name)!r}")
        if not (math.isfinite(self.speed_tol) and self.speed_tol > 0.0):
            raise OptimizationError(f"speed_tol: must be > 0 m/s, got {self.speed_tol!r}")
        for name in ("femur_map", "tibia_map"):
            lo, hi = getattr(self, name)
            if not (0.0 < lo < hi and math.isfinite(hi)):
                raise OptimizationError(f"{name}: need 0 < lightest < heaviest kg, got {getattr(self, name)!r}")
        if self.map_points < 2:
            raise OptimizationError(f"map_points: need >= 2 per axis, got {self.map_points!r}")


@dataclass(frozen=True)
class MainJobResult:
    """Everything the report needs."""

    design: BipedDesign
    settings: MainJobSettings
    synthesis_check: SynthesisResult
    optimization: OptimizationResult
    verification: Verification
    studies: StudyResults | None = field(default=None)
    robustness: RobustGaits | None = field(default=None)
    envelope: EnvelopeReport | None = field(default=None)

    @property
    def optimized_design(self) -> BipedDesign:
        """The design with the optimised masses."""
        return self.optimization.design()

    def results(self) -> dict[str, Any]:
        """The results.json content (SI units in the key names)."""
        opt, check = self.optimization, self.verification
        zd, fp = check.zero_dynamics, check.fixed_point
        orbit = check.orbit.steps[0] if check.orbit is not None and check.orbit.steps else None
        point = opt.point
        out = {
            "design": self.design.name,
            "total_mass_kg": self.optimized_design.total_mass(),
            "step_length_m": orbit.length if orbit else math.nan,
            "step_time_s": orbit.duration if orbit else math.nan,
            "walking_rate_mps": orbit.speed if orbit else math.nan,
            "steps_per_s": 1.0 / orbit.duration if orbit else math.nan,
            "delta_zero_sq": zd.delta_zero_sq,
            "zeta2_star": zd.zeta2_star,
            "v_zero_minus": zd.v_zero_minus,
            "condition_11": zd.condition_11,
            "condition_13": zd.condition_13,
            "impact_invariance_defect": zd.impact_invariance_defect,
            "peak_torque_Nm": orbit.peak_torque if orbit else math.nan,
            "peak_power_W": orbit.peak_power if orbit else math.nan,
            "max_friction_ratio": orbit.max_friction_ratio if orbit else math.nan,
            "min_normal_grf_N": orbit.min_normal_force if orbit else math.nan,
            "cost_int_u4": orbit.cost_u4 if orbit else math.nan,
            "cost_of_transport_mech": mechanical_cost_of_transport(opt, check.orbit),
            "cost_of_transport_elec": electrical_cost_of_transport(opt, check.orbit),
            "motor_model": asdict(DEFAULT_MOTOR),
            "full_order_eigenvalues": fp.eigenvalue_pairs() if fp is not None else None,
            "spectral_radius": fp.spectral_radius if fp is not None else None,
            "fixed_point_residual": fp.residual if fp is not None else None,
            "fixed_point": list(map(float, fp.z)) if fp is not None else None,
            "verdict": check.verdict,
            "orbit_failure": check.orbit_failure,
            "verification_walk": {"steps": len(check.walk.steps), "reason": check.walk.reason.name},
            "femur_mass_kg": point.femur_mass,
            "tibia_mass_kg": point.tibia_mass,
            "crank_progress": list(point.crank_progress),
            "theta_dot_minus_rad_s": point.theta_dot_minus,
            "optimization": opt.summary(),
            "requested": {
                "walking_rate_mps": self.settings.walking_rate,
                "steps_per_s": self.settings.steps_per_s,
                "mu": self.settings.mu,
                "max_power_W": self.settings.max_power,
            },
            "synthesis_check": {
                "target": self.synthesis_check.target.source,
                "femur_rms_deg": self.synthesis_check.femur_rms_deg,
                "femur_max_deg": self.synthesis_check.femur_max_deg,
                "tibia_rms_deg": self.synthesis_check.tibia_rms_deg,
                "tibia_max_deg": self.synthesis_check.tibia_max_deg,
            },
            "paper": paper.reference(),
        }
        if self.studies is not None:
            out.update(self.studies.as_dict())
        if self.robustness is not None:
            out["robustness"] = self.robustness.as_dict(self.settings.mu)
        if self.envelope is not None:
            out["envelope"] = self.envelope.as_dict()
        return out


def _study_plan(result: OptimizationResult, s: MainJobSettings, design_path: str | None) -> StudyPlan:
    point = result.point
    base: dict[str, Any] = {
        "walking_rate": s.walking_rate,
        "steps_per_s": s.steps_per_s,
        "mu": s.mu,
        "degree": s.degree,
        "max_iter": s.study_max_iter,
        "verify_steps": 2,
    }
    if s.max_power is not None:
        base["max_power"] = s.max_power
    if design_path is not None:
        base["design"] = design_path
    motors = tuple((j, s.motor_mass if j > 0.0 else 0.0) for j in s.rotor_inertias)
    return StudyPlan(
        base=base,
        rate=s.walking_rate,
        solution=(point.femur_mass, point.tibia_mass, *point.crank_progress, point.theta_dot_minus),
        bounds=(float(s.speed_bounds[0]), float(s.speed_bounds[1])),
        free_bounds=(float(s.free_speed_bounds[0]), float(s.free_speed_bounds[1])),
        tol=s.speed_tol,
        motors=motors,
        femur_grid=log_grid(s.femur_map, s.map_points),
        tibia_grid=log_grid(s.tibia_map, s.map_points),
        marked=marked_points((point.femur_mass, point.tibia_mass)),
    )


def gait_problem(design: BipedDesign, settings: MainJobSettings) -> GaitProblem:
    """The eq. (18) problem of ``design`` for ``settings`` (masses free in the design's density bounds)."""
    s = settings
    problem = GaitProblem(
        design=design,
        walking_rate=s.walking_rate,
        steps_per_s=s.steps_per_s,
        mu=s.mu,
        max_power=s.max_power,
        degree=s.degree,
        friction_margin=s.friction_margin,
    )
    return with_design_bounds(problem)


def solve_gait(
    design: BipedDesign,
    settings: MainJobSettings,
    progress: Callable[[int, dict[str, Any]], None] | None = None,
    starts: int = 1,
    seed: int = 0,
    x0: GaitPoint | None = None,
) -> OptimizationResult:
    """The eq. (18) optimisation of ``design`` for ``settings`` (from ``x0``, default the default
    start); raises when nothing is feasible.

    Raises:
        OptimizationError: no feasible gait; the message names the best point and the violated
            constraints with their amounts.
    """
    return discover_gait(gait_problem(design, settings), progress, settings.max_iter, starts, seed, x0=x0)


def run_main_job(
    design: BipedDesign,
    target: TargetGait,
    settings: MainJobSettings | None = None,
    progress: Callable[[str], None] | None = None,
    studies: bool = True,
) -> MainJobResult:
    """Runs the whole pipeline on ``design`` (see the module docstring); never prints.

    The studies' worker processes are forked once the optimum is known and verified (every kernel
    a point needs is then loaded, so they start warm), and their points submitted at once.

    Raises:
        OptimizationError: the optimisation found no feasible gait (the message names the best
            point and the violated constraints).
    """
    s = settings or MainJobSettings()
    say = progress or (lambda _msg: None)
    for name, flag in (("speed_bounds", "--speed-bounds"), ("free_speed_bounds", "--free-speed-bounds")):
        low, high = getattr(s, name)
        if studies and not low < s.walking_rate < high:
            raise OptimizationError(
                f"{name}: the band's search bracket ({low:g}, {high:g}) m/s must contain the walking rate "
                f"{s.walking_rate:g} m/s; pass {flag} LOW,HIGH around it, or --no-studies"
            )
    pool = None
    with owned_folder("biped_pin_studies_") as tmp:
        try:
            say("synthesis check: the design's linkage against the target gait")
            synthesis_check = fit_offsets(design.geometry, target)
            say("gait optimisation (min of the integral of u^4, eq. 18)")
            result = solve_gait(design, s)
            # Verified before the studies start: the verification compiles (or loads) the last
            # numba kernels the points need, so no two processes compile into the on-disk cache
            # at once (numba's cache is not safe for concurrent writers; numba issue #4807).
            say("full-order verification: walk, closed-loop fixed point, eigenvalues")
            check = verify(result, steps=s.verify_steps)
            pending = None
            if studies:  # forked now, from this process with every kernel of a point loaded
                pool = PointPool(gait_point, s.study_workers, s.study_point_timeout)
                path = None if design == paper_design() else str(save_design(design, Path(tmp) / "design.toml"))
                workers = f"{pool.workers or 'no'} worker process(es), {pool.start_method}"
                say(f"studies: speed band, motor, mass map on {workers}")
                pending = PendingStudies(pool, _study_plan(result, s, path), time.perf_counter)
            robust = None
            if s.robustness and check.stable:
                say("robust gait: eq. (18) with margins, certificates of both gaits, uncertainty corners")
                # one rollout thread beside the study workers, every core without them
                robust = robust_gaits(result, check, s.max_iter, s.verify_steps, threads=1 if pool else None)
            envelope = None
            if s.envelope:  # in this process, beside the study workers
                say("walking envelope of the design (reduced settings)")
                # the optimum, certified above, is a point of its own envelope (the coarse grid can miss it)
                anchors = (certified_point(result, check),) if check.walked and check.stable else ()
                envelope = envelope_report(design.name, gait_problem(design, s), anchors=anchors)
            study_results = None
            if pending is not None:
                say("studies: waiting for the last points")
                study_results = pending.collect(bool(check.stable and check.walked))
        finally:
            if pool is not None:
                pool.close()
    return MainJobResult(design, s, synthesis_check, result, check, study_results, robust, envelope)
