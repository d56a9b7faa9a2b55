r"""Stability of a gait: zero dynamics, a walking simulation and the full-order fixed point (Sec. III-G, IV-C).

Glue over the pipeline: :func:`analyse_gait` builds the paper walker of a design, its tabulated
model and the gait's virtual constraint (rejecting a non-monotonic h_d before any simulation),
evaluates the restricted Poincare map of :mod:`biped_pin.stability.zero_dynamics` (conditions (11) and
(13)), simulates the requested steps and then looks for the fixed point of the full-order return
map of :mod:`biped_pin.stability.poincare`, warm-started from the simulation. :func:`analyse_compass_gait`
does the same for the passive compass gait on a slope (no virtual constraint, no zero dynamics).
:func:`stability_report` turns either into a JSON-able dict beside the paper's reference values.

The start of a step is the post-impact state on the zero-dynamics surface
``y = q_i - h_d(theta) = 0, dy/dt = 0`` at ``theta = theta^+``
(:func:`biped_pin.stability.start_state.initial_state`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from biped_pin import paper, ranges
from biped_pin._checks import FLAG, door
from biped_pin._common import readonly
from biped_pin.dynamics.tabulated import TabulatedModel, tabulate
from biped_pin.errors import (
    PoincareError,
    StabilityError,
)
from biped_pin.mechanism.design import BipedDesign
from biped_pin.model.compass_gait import CompassGait, compass_gait_walker
from biped_pin.model.walker import Walker
from biped_pin.model.walker_build import paper_walker
from biped_pin.stability.poincare import FixedPoint, ReturnMap, find_fixed_point
from biped_pin.stability.start_state import initial_state
from biped_pin.stability.zero_dynamics import ZeroDynamics, zero_dynamics
from biped_pin.walking.control import Controller, Passive
from biped_pin.walking.gait import Gait
from biped_pin.walking.simulation import simulate
from biped_pin.walking.trajectory import SimulationOptions, StepSummary, Trajectory
from biped_pin.walking.virtual_constraint import VirtualConstraint

__all__ = [
    "GaitAnalysis",
    "COMPASS_GAIT_WARM_START",
    "OrbitCertificate",
    "certify_orbit",
    "analyse_gait",
    "analyse_compass_gait",
    "stability_report",
]

FloatArray = NDArray[np.float64]

#: Tolerance of the full-order fixed point, max |P(z) - z|.
FIXED_POINT_TOL: float = 1e-10

#: Integrator tolerances of the return map (both relative and absolute).
RETURN_MAP_TOL: float = 1e-12

#: Output sampling of the warm-up walk and the return map [s]: only events (exact) are used
#: there, and evaluating torque and GRF at every 2 ms sample costs ~4x the integration.
MAP_SAMPLE_DT: float = 0.1


#: Start of the compass gait's warm-up walk: (q_i, q_m, dq_i, dq_m), stance "a".
COMPASS_GAIT_WARM_START: tuple[float, float, float, float] = (-0.44, -0.5 * math.pi + 0.22, 1.5, -1.1)

#: Steps of the compass gait's warm-up walk before Newton.
COMPASS_GAIT_WARM_STEPS: int = 30


@dataclass(frozen=True)
class GaitAnalysis:
    """Everything :func:`stability_report` needs about one gait (SI units).

    Attributes:
        name: Label of the analysis (gait and design, or the compass gait).
        walker: The robot.
        model: Its tabulated single-support model (with the ground slope).
        constraint: The virtual constraint (None for a passive walker).
        controller: The controller.
        stance: Stance leg of the first step and of the return map.
        options: Simulation options of the walk.
        zero_dynamics: The restricted analysis (None for a passive walker).
        initial_state: Start state of the walk (q_i, q_m, dq_i, dq_m) (4,).
        trajectory: The simulated walk.
        return_map: The full-order return map (None when not asked for).
        warm_start: Newton's start z = (q_i, dq_i, dq_m) (3,) (None when not asked for).
        fixed_point: The fixed point, or None when Newton failed.
        fixed_point_error: Why Newton failed (None when it did not).
        orbit: One step simulated from the fixed point (None without a fixed point).
        slope: Ground slope [rad].
    """

    name: str
    walker: Walker
    model: TabulatedModel
    constraint: VirtualConstraint | None
    controller: Controller
    stance: str
    options: SimulationOptions
    zero_dynamics: ZeroDynamics | None
    initial_state: FloatArray
    trajectory: Trajectory
    return_map: ReturnMap | None = None
    warm_start: FloatArray | None = None
    fixed_point: FixedPoint | None = None
    fixed_point_error: str | None = None
    orbit: Trajectory | None = None
    slope: float = 0.0

    @property
    def verdict(self) -> str:
        """ "stable", "unstable", "no fixed point" (also when Newton failed) or "orbit stops" (a stable
        map whose orbit step, walked with the contact checks on, slips, lifts or stops)."""
        if self.fixed_point is None:
            return "no fixed point"
        if self.fixed_point.verdict == "stable" and self.orbit is not None and not self.orbit.completed:
            return "orbit stops"
        return str(self.fixed_point.verdict)

    @property
    def orbit_step(self) -> StepSummary | None:
        """The step of the fixed-point orbit (None without a completed one)."""
        if self.orbit is None or not self.orbit.completed or not self.orbit.steps:
            return None
        return self.orbit.steps[0]


def _section(x: np.ndarray) -> FloatArray:
    """Section coordinates z = (q_i, dq_i, dq_m) of a post-impact state."""
    return readonly([x[0], x[2], x[3]])


@dataclass(frozen=True)
class OrbitCertificate:
    """The full-order fixed point of a return map and one step on its orbit.

    Attributes:
        fixed_point: Newton's result (None when a step failed during the iteration).
        error: Why there is no (converged) fixed point, or None.
        orbit: One step from the fixed point (None without a fixed point or when not asked).
    """

    fixed_point: FixedPoint | None
    error: str | None
    orbit: Trajectory | None


def certify_orbit(
    return_map: ReturnMap,
    z0: np.ndarray,
    *,
    tol: float = FIXED_POINT_TOL,
    orbit_options: SimulationOptions | None = None,
    walk_orbit: bool = True,
) -> OrbitCertificate:
    """Newton on P(z) = z from ``z0``, then one step on the orbit: the one route of every caller.

    Args:
        return_map: The full-order return map.
        z0: Start of Newton, section coordinates (q_i, dq_i, dq_m).
        tol: Newton's residual tolerance.
        orbit_options: Options of the orbit step (``steps`` is set to 1); default the map's.
        walk_orbit: Also simulate the step on the orbit.
    """
    try:
        fp = find_fixed_point(return_map, z0, tol=tol)
    except PoincareError as e:
        return OrbitCertificate(None, str(e), None)
    orbit = None
    if walk_orbit:
        opts = replace(orbit_options or return_map.options, steps=1)
        rm = return_map
        orbit = simulate(rm.walker, rm.model, rm.constraint, rm.controller, fp.state, rm.stance, opts)
    message = None if fp.converged else f"Newton stopped after {fp.iterations} iterations at residual {fp.residual:.3g}"
    return OrbitCertificate(fp, message, orbit)


@door(
    design=BipedDesign,
    gait=Gait,
    steps=ranges.STEPS,
    options=(SimulationOptions, None),
    fixed_point=FLAG,
    stance=str,
    progress=(Callable, None),
)
def analyse_gait(
    design: BipedDesign,
    gait: Gait,
    steps: int,
    options: SimulationOptions | None = None,
    *,
    fixed_point: bool = True,
    stance: str = "right",
    progress: Callable[[int, int], None] | None = None,
    slope: float = 0.0,
) -> GaitAnalysis:
    """Zero dynamics, a walk of ``steps`` steps and (optionally) the full-order fixed point.

    Args:
        design: A :class:`~biped_pin.mechanism.design.BipedDesign`.
        gait: A :class:`~biped_pin.walking.gait.Gait`.
        steps: Steps to simulate (>= 1).
        options: Simulation options (``steps`` is replaced); default :class:`SimulationOptions`.
        fixed_point: Also solve P(z) = z (Newton from the walk's last post-impact state when the
            walk completed, else from its start state) with integrator tolerances 1e-12.
        stance: Stance leg of the first step and of the return map.
        progress: Passed to :func:`~biped_pin.walking.simulation.simulate` (steps done, requested).
        slope: Ground slope [rad], > 0 downhill (the model's gravity in the ground frame).

    Raises:
        StabilityError: the slope is not a finite number.
        VirtualConstraintError: h_d is not strictly monotonic (checked before simulating).
        NoZeroDynamicsFixedPointError: the gait gives no theta_dot and condition (11) fails.
    """

    if not math.isfinite(slope):
        raise StabilityError(f"slope: must be a finite number of radians, got {slope!r}")
    opts, walker = replace(options or SimulationOptions(), steps=int(steps)), paper_walker(design)
    model = tabulate(walker) if slope == 0.0 else tabulate(walker).with_slope(slope)
    constraint = gait.virtual_constraint(design.geometry)
    constraint.check_monotonic()
    zd = zero_dynamics(walker, model, constraint, stance)
    x0 = initial_state(model, constraint, gait, stance, zd)
    traj = simulate(walker, model, constraint, gait.controller, x0, stance, opts, progress)
    analysis = GaitAnalysis(
        name=f"{gait.name} on {design.name}",
        walker=walker,
        model=model,
        constraint=constraint,
        controller=gait.controller,
        stance=stance,
        options=opts,
        zero_dynamics=zd,
        initial_state=x0,
        trajectory=traj,
        slope=float(slope),
    )
    if not fixed_point:
        return analysis
    return_map = ReturnMap(
        walker,
        model,
        constraint,
        gait.controller,
        stance=stance,
        options=replace(opts, rtol=RETURN_MAP_TOL, atol=RETURN_MAP_TOL, sample_dt=MAP_SAMPLE_DT),
        q_m_reference=constraint.theta_plus,
    )
    warm = traj.post_impact_states[-1] if traj.completed and len(traj.post_impact_states) else x0
    z0 = _section(warm)
    cert = certify_orbit(return_map, z0)
    fp, error, orbit = cert.fixed_point, cert.error, cert.orbit
    return replace(analysis, return_map=return_map, warm_start=z0, fixed_point=fp, fixed_point_error=error, orbit=orbit)


def analyse_compass_gait(
    params: CompassGait | None = None, slope_deg: float = 3.0, z0: Sequence[float] | None = None
) -> GaitAnalysis:
    """The passive compass gait on a slope: warm-up walk, fixed point, eigenvalues.

    Without ``z0``, the walker first walks :data:`COMPASS_GAIT_WARM_STEPS` steps from
    :data:`COMPASS_GAIT_WARM_START` (stance "a") and Newton starts from the last post-impact
    state: the warm start selects the stable period-one gait (the map has an unstable one
    nearby, e.g. Newton from z = (-0.5, 0.7, -1.1) finds it).

    Args:
        params: :class:`~biped_pin.model.compass_gait.CompassGait` (default parameters if None).
        slope_deg: Ground slope [deg] (> 0: downhill along +x).
        z0: Newton's start (q_i, dq_i, dq_m) [rad, rad/s]; skips the warm-up walk's choice.

    Raises:
        StabilityError: the slope or z0 is not finite.
    """

    if not math.isfinite(slope_deg):
        raise StabilityError(f"slope_deg: must be a finite number of degrees, got {slope_deg!r}")
    slope = math.radians(slope_deg)
    walker = compass_gait_walker(params)
    model = tabulate(walker).with_slope(slope)
    controller = Passive()
    stance = "a"
    opts = SimulationOptions(
        steps=COMPASS_GAIT_WARM_STEPS,
        ignore_ground_pass=True,
        min_swing_ahead=0.05,
        check_contact=False,
        rtol=RETURN_MAP_TOL,
        atol=RETURN_MAP_TOL,
        sample_dt=MAP_SAMPLE_DT,
    )
    x0 = readonly(COMPASS_GAIT_WARM_START)
    traj = simulate(walker, model, None, controller, x0, stance, opts)
    if z0 is None:
        warm = traj.post_impact_states[-1] if len(traj.post_impact_states) else x0
        start = _section(warm)
        q_m_reference = float(warm[1])
    else:
        start = readonly(z0)
        if start.shape != (3,) or not np.all(np.isfinite(start)):
            raise StabilityError(f"z0: expected three finite numbers (q_i, dq_i, dq_m), got {z0!r}")
        q_m_reference = float(x0[1])
    return_map = ReturnMap(walker, model, None, controller, stance, replace(opts, steps=1), q_m_reference)
    cert = certify_orbit(return_map, start)
    fp, error, orbit = cert.fixed_point, cert.error, cert.orbit
    return GaitAnalysis(
        name=f"passive {walker.name} on a {slope_deg:g} deg slope",
        walker=walker,
        model=model,
        constraint=None,
        controller=controller,
        stance=stance,
        options=opts,
        zero_dynamics=None,
        initial_state=x0,
        trajectory=traj,
        return_map=return_map,
        warm_start=start,
        fixed_point=fp,
        fixed_point_error=error,
        orbit=orbit,
        slope=slope,
    )


def _num(value: float | None) -> float | None:
    """A JSON-safe number: None for NaN, infinities and None."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


@door(analysis=GaitAnalysis)
def stability_report(analysis: GaitAnalysis) -> dict[str, Any]:
    """JSON-able summary of an analysis (None where a quantity does not exist).

    Keys: the zero-dynamics quantities (delta_zero_sq, zeta2_star, v_zero_minus, condition_11,
    condition_13, impact_invariance_defect, zero_dynamics_step_time_s,
    zero_dynamics_walking_rate_mps; None for a passive walker), the full-order fixed point
    (fixed_point, fixed_point_residual, eigenvalues as [re, im] largest first, spectral_radius),
    the fixed-point orbit's step_time_s, step_length_m, walking_rate_mps and its extremes
    (max_friction_ratio, min_normal_grf_N, peak_torque_Nm, peak_power_W; evaluated every
    :data:`~biped_pin.walking.trajectory.SUMMARY_DT` at most, whatever the map's sampling), the verdict, and the
    paper's reference values under "paper" (None for the compass gait).
    """
    zd = analysis.zero_dynamics
    fp = analysis.fixed_point
    step = analysis.orbit_step
    traj = analysis.trajectory
    report: dict[str, Any] = {
        "name": analysis.name,
        "slope_rad": analysis.slope,
        "delta_zero_sq": _num(zd.delta_zero_sq) if zd else None,
        "zeta2_star": _num(zd.zeta2_star) if zd else None,
        "v_zero_minus": _num(zd.v_zero_minus) if zd else None,
        "condition_11": zd.condition_11 if zd else None,
        "condition_13": zd.condition_13 if zd else None,
        "impact_invariance_defect": _num(zd.impact_invariance_defect) if zd else None,
        "zero_dynamics_step_time_s": _num(zd.step_time) if zd else None,
        "zero_dynamics_walking_rate_mps": _num(zd.walking_rate) if zd else None,
        "simulation": {
            "steps_requested": analysis.options.steps,
            "steps_completed": len(traj.post_impact_states),
            "reason": traj.reason.name,
            "reason_text": traj.reason.value,
            "detail": traj.detail,
        },
        "warm_start": None if analysis.warm_start is None else [float(v) for v in analysis.warm_start],
        "fixed_point": None if fp is None else [float(v) for v in fp.z],
        "fixed_point_state": None if fp is None else [float(v) for v in fp.state],
        "fixed_point_residual": None if fp is None else _num(fp.residual),
        "fixed_point_iterations": None if fp is None else fp.iterations,
        "fixed_point_error": analysis.fixed_point_error,
        "eigenvalues": None if fp is None else fp.eigenvalue_pairs(),
        "spectral_radius": None if fp is None else _num(fp.spectral_radius),
        "step_time_s": _num(step.duration) if step else None,
        "step_length_m": _num(step.length) if step else None,
        "walking_rate_mps": _num(step.speed) if step else None,
        # Extremes along the orbit step, from its dense summary grid (trajectory.SUMMARY_DT).
        "max_friction_ratio": _num(step.max_friction_ratio) if step else None,
        "min_normal_grf_N": _num(step.min_normal_force) if step else None,
        "peak_torque_Nm": _num(step.peak_torque) if step else None,
        "peak_power_W": _num(step.peak_power) if step else None,
        "verdict": analysis.verdict,
        # The paper's values describe its biped; a compass gait has nothing to compare with.
        "paper": paper.reference("delta_zero_sq", "zeta2_star", "walking_rate_mps", "steps_per_s")
        if zd is not None
        else None,
    }
    if analysis.orbit is not None and not analysis.orbit.completed:
        report["orbit_failure"] = f"{analysis.orbit.reason.value} ({analysis.orbit.detail})"
    return report
