"""The main job: from the target gait to a certified, documented gait (paper Sec. III-F, IV-B).

:func:`run_main_job` chains the pipeline on a design (default: the paper's example):

1. synthesis check — how well the design's own linkage follows the target gait (best crank
   phase and body pitch, :func:`biped_pin.mechanism.synthesis_offsets.fit_offsets`; the Fig. 3 equivalent);
2. gait optimisation — min of the integral of u^4 (eq. 18) under EQ1, EQ2, IN1-IN3
   (:mod:`biped_pin.optimization.solve`);
3. full-order verification — a walk with the contact checks on, the closed-loop fixed point
   and its eigenvalues, and the restricted (zero-dynamics) numbers;
4. beyond the paper — the walking speeds near the design speed at which the same mechanism
   (masses fixed) still walks stably with a re-optimised h_d, and the effect of a motor:
   reflected rotor inertia on the crank and the motor's mass at the crank pivot (footnote 4).

Everything is computed; the paper's numbers appear only in :mod:`biped_pin.paper` as references.
File output is the CLI's job (``biped-pin reproduce``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from biped_pin import paper
from biped_pin.dynamics.impact import impact_map
from biped_pin.dynamics.tabulated import tabulate
from biped_pin.errors import OptimizationError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.mechanism.synthesis_offsets import fit_offsets
from biped_pin.mechanism.synthesis_result import SynthesisResult
from biped_pin.mechanism.target_gait import TargetGait
from biped_pin.model.walker import with_motor
from biped_pin.model.walker_build import paper_walker
from biped_pin.optimization.discovery import with_design_bounds
from biped_pin.optimization.find_gait import discover_gait
from biped_pin.optimization.problem import GaitProblem
from biped_pin.optimization.solve import OptimizationResult
from biped_pin.optimization.verify import Verification, verify
from biped_pin.stability.certificate import certify_orbit
from biped_pin.stability.poincare import ReturnMap
from biped_pin.walking.simulation import simulate
from biped_pin.walking.trajectory import SimulationOptions


@dataclass(frozen=True)
class MainJobSettings:
    """Settings of :func:`run_main_job` (SI).

    Attributes:
        walking_rate: EQ1 speed [m/s].
        steps_per_s: EQ1 step rate [1/s].
        mu: Friction coefficient (IN1).
        max_power: IN2 power limit [W] or None.
        degree: Bezier degree of h_d.
        max_iter: SLSQP iterations.
        verify_steps: Steps of the verification walk.
        speed_study: Walking rates of the speed-range study [m/s] (same step length).
        study_max_iter: SLSQP iterations per speed of the study.
        rotor_inertias: Reflected rotor inertias J N^2 on the crank of the motor study [kg m^2].
        motor_mass: Motor + gearhead mass at the crank pivot in the motor study [kg].
    """

    walking_rate: float = paper.REFERENCE["walking_rate_mps"]
    steps_per_s: float = paper.REFERENCE["steps_per_s"]
    mu: float = paper.FRICTION_COEFFICIENT
    max_power: float | None = None
    degree: int = 4
    max_iter: int = 40
    verify_steps: int = 3
    speed_study: tuple[float, ...] = (0.45, 0.53)
    study_max_iter: int = 10
    rotor_inertias: tuple[float, ...] = (0.0, 0.002, 0.01)
    motor_mass: float = 0.3


@dataclass(frozen=True)
class SpeedCase:
    """One walking rate of the speed study (masses fixed, h_d re-optimised)."""

    walking_rate: float
    feasible: bool
    stable: bool
    spectral_radius: float
    peak_torque: float
    peak_power: float
    max_friction_ratio: float
    note: str


@dataclass(frozen=True)
class MotorCase:
    """The optimised gait (same h_d and controller) with a motor added."""

    rotor_inertia: float
    motor_mass: float
    walked: bool
    verdict: str
    spectral_radius: float
    walking_rate: float
    peak_torque: float
    peak_power: float
    max_friction_ratio: float
    crank_velocity_jump: float
    note: str


@dataclass(frozen=True)
class MainJobResult:
    """Everything the report needs."""

    design: BipedDesign
    settings: MainJobSettings
    synthesis_check: SynthesisResult
    optimization: OptimizationResult
    verification: Verification
    speed_cases: tuple[SpeedCase, ...] = field(default=())
    motor_cases: tuple[MotorCase, ...] = field(default=())

    @property
    def optimized_design(self) -> BipedDesign:
        """The design with the optimised masses."""
        return self.optimization.design()

    def results(self) -> dict:
        """The results.json content (SI units in the key names)."""
        opt, check = self.optimization, self.verification
        zd, fp = check.zero_dynamics, check.fixed_point
        orbit = check.orbit.steps[0] if check.orbit is not None and check.orbit.steps else None
        point = opt.point
        return {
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
            "full_order_eigenvalues": fp.eigenvalue_pairs() if fp is not None else None,
            "spectral_radius": fp.spectral_radius if fp is not None else None,
            "fixed_point_residual": fp.residual if fp is not None else None,
            "fixed_point": list(map(float, fp.z)) if fp is not None else None,
            "verdict": fp.verdict if fp is not None else "no fixed point",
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
            "speed_study": [vars(c) for c in self.speed_cases],
            "motor_study": [vars(c) for c in self.motor_cases],
            "paper": paper.reference(),
        }


def _speed_case(result: OptimizationResult, rate: float, settings: MainJobSettings) -> SpeedCase:
    """Re-optimise h_d (masses fixed) for ``rate`` at the same step length, then verify."""
    base = result.problem
    masses = (result.point.femur_mass, result.point.tibia_mass)
    step = base.step_length
    problem = replace(base, design=result.design(), walking_rate=rate, steps_per_s=rate / step, fixed_masses=masses)
    try:
        res = discover_gait(problem, max_iter=settings.study_max_iter)
    except OptimizationError as e:
        return SpeedCase(rate, False, False, math.nan, math.nan, math.nan, math.nan, f"infeasible: {e}")
    check = verify(res, steps=2)
    fp = check.fixed_point
    ev = res.evaluation
    stable = bool(check.stable and check.walked)
    note = "walks stably" if stable else (check.fixed_point_error or f"walk: {check.walk.reason.name}")
    radius = fp.spectral_radius if fp is not None else math.nan
    return SpeedCase(rate, True, stable, radius, ev.peak_torque, ev.peak_power, ev.max_friction_ratio, note)


def _motor_case(result: OptimizationResult, rotor_inertia: float, motor_mass: float) -> MotorCase:

    problem = result.problem
    walker = with_motor(paper_walker(result.design()), rotor_inertia, motor_mass)
    model = tabulate(walker, samples=problem.samples)
    constraint = result.gait.virtual_constraint(result.design().geometry)
    x0 = np.asarray(result.post_impact_state, float)
    opts = SimulationOptions(steps=12, mu=problem.mu, rtol=1e-10, atol=1e-10, sample_dt=0.005)
    walk = simulate(walker, model, constraint, problem.controller, x0, problem.stance, opts)
    h, dh, _ = constraint.evaluate(constraint.theta_minus)
    jump = impact_map(walker, [h, constraint.theta_minus], [dh * -1.0, -1.0], "left")
    crank_jump = float(jump.qd_after[0] - jump.qd_before[0])  # per unit theta_dot^- [rad/s per rad/s]
    if not walk.completed or not walk.post_impact_states.size:
        return MotorCase(
            rotor_inertia,
            motor_mass,
            False,
            "no fixed point",
            math.nan,
            math.nan,
            math.nan,
            math.nan,
            math.nan,
            crank_jump,
            f"walk stopped: {walk.reason.value}",
        )
    last = walk.post_impact_states[-1]
    pmap = ReturnMap(
        walker,
        model,
        constraint,
        problem.controller,
        walker.other(walk.stances[-1]),
        replace(opts, steps=1, rtol=1e-12, atol=1e-12, sample_dt=0.1),
        float(last[1]),
    )
    cert = certify_orbit(pmap, np.array([last[0], last[2], last[3]]), walk_orbit=False)
    if cert.fixed_point is not None:
        fp = cert.fixed_point
        verdict, radius, note = fp.verdict, fp.spectral_radius, "gait kept, not re-optimised"
    else:
        verdict, radius, note = "no fixed point", math.nan, cert.error
    step = walk.steps[-1]
    return MotorCase(
        rotor_inertia,
        motor_mass,
        True,
        verdict,
        radius,
        step.speed,
        step.peak_torque,
        step.peak_power,
        step.max_friction_ratio,
        crank_jump,
        note,
    )


def solve_gait(
    design: BipedDesign,
    settings: MainJobSettings,
    progress: Callable[[int, dict], None] | None = None,
    starts: int = 1,
    seed: int = 0,
) -> OptimizationResult:
    """The eq. (18) optimisation of ``design`` for ``settings``; raises when nothing is feasible.

    Raises:
        OptimizationError: no feasible gait; the message names the best point and the violated
            constraints with their amounts.
    """

    s = settings
    problem = GaitProblem(
        design=design,
        walking_rate=s.walking_rate,
        steps_per_s=s.steps_per_s,
        mu=s.mu,
        max_power=s.max_power,
        degree=s.degree,
    )
    return discover_gait(with_design_bounds(problem), progress, s.max_iter, starts, seed)


def run_main_job(
    design: BipedDesign,
    target: TargetGait,
    settings: MainJobSettings | None = None,
    progress: Callable[[str], None] | None = None,
    studies: bool = True,
) -> MainJobResult:
    """Runs the whole pipeline on ``design`` (see the module docstring); never prints.

    Raises:
        OptimizationError: the optimisation found no feasible gait (the message names the best
            point and the violated constraints).
    """
    s = settings or MainJobSettings()
    say = progress or (lambda _msg: None)
    say("synthesis check: the design's linkage against the target gait")
    synthesis_check = fit_offsets(design.geometry, target)
    say("gait optimisation (min of the integral of u^4, eq. 18)")
    result = solve_gait(design, s)
    say("full-order verification: walk, closed-loop fixed point, eigenvalues")
    check = verify(result, steps=s.verify_steps)
    speed_cases: list[SpeedCase] = []
    motor_cases: list[MotorCase] = []
    if studies:
        for rate in s.speed_study:
            say(f"speed study: {rate:g} m/s")
            speed_cases.append(_speed_case(result, rate, s))
        for inertia in s.rotor_inertias:
            mass = s.motor_mass if inertia > 0.0 else 0.0  # the first case is the bare design
            say(f"motor study: rotor inertia {inertia:g} kg m^2, motor mass {mass:g} kg")
            motor_cases.append(_motor_case(result, inertia, mass))
    return MainJobResult(design, s, synthesis_check, result, check, tuple(speed_cases), tuple(motor_cases))
