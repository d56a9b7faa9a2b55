"""One-step shooting evaluation of a gait point (the inner loop of eq. (18)).

Its result is :class:`~biped_pin.optimization.evaluation.Evaluation`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import simpson

from biped_pin._common import readonly
from biped_pin.dynamics.impact import impact_map
from biped_pin.dynamics.tabulated import TabulatedModel, scaled_inertias, tabulate
from biped_pin.errors import BipedPinError, OptimizationError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.model.walker import Walker, with_motor
from biped_pin.model.walker_build import paper_walker
from biped_pin.optimization.evaluation import Evaluation
from biped_pin.optimization.problem import EQUALITIES, INEQUALITIES, MASS_GROUPS, GaitPoint, GaitProblem
from biped_pin.optimization.push_scenarios import scenario_names
from biped_pin.optimization.scenarios import pushed_steps, scenario_margins
from biped_pin.walking.compiled_simulation import packed_for
from biped_pin.walking.control import output
from biped_pin.walking.kernel_door import impact_of, touchdown_heights
from biped_pin.walking.simulation import simulate
from biped_pin.walking.trajectory import SimulationOptions, StopReason, Trajectory
from biped_pin.walking.virtual_constraint import VirtualConstraint, crank_progress_constraint

FloatArray = NDArray[np.float64]


#: Friction coefficient of the inner simulation's own checks (off: friction is a margin).
_NO_FRICTION_LIMIT: float = 1e6

# -- models -------------------------------------------------------------------------------------


def problem_walker(design: BipedDesign, rotor_inertia: float = 0.0, motor_mass: float = 0.0) -> Walker:
    """The walker of ``design``, with the motor when either of its numbers is not 0
    (:func:`~biped_pin.model.walker.with_motor`: armature on the crank, point mass at O)."""
    walker = paper_walker(design)
    if rotor_inertia or motor_mass:
        walker = with_motor(walker, rotor_inertia, motor_mass)
    return walker


@functools.lru_cache(maxsize=4)
def base_models(
    design: BipedDesign, samples: int, rotor_inertia: float = 0.0, motor_mass: float = 0.0
) -> tuple[Walker, TabulatedModel]:
    """The walker of ``design`` (with the motor, see :func:`problem_walker`) and its model with the
    femur/tibia groups (tabulated once)."""
    walker = problem_walker(design, rotor_inertia, motor_mass)
    return walker, tabulate(walker, samples=samples, mass_groups=dict(MASS_GROUPS))


def scaled_models(problem: GaitProblem, point: GaitPoint) -> tuple[Walker, TabulatedModel]:
    """The walker and model with m_m and m_9 of ``point`` (exact rescaling of the groups) and the
    problem's motor."""
    walker, model = base_models(problem.design, problem.samples, problem.rotor_inertia, problem.motor_mass)
    f_femur = point.femur_mass / problem.design.masses.femur
    f_tibia = point.tibia_mass / problem.design.masses.tibia
    scales = {j: f_femur for j in MASS_GROUPS["femur"]} | {j: f_tibia for j in MASS_GROUPS["tibia"]}
    return scaled_inertias(walker, scales), model.with_mass_scale(femur=f_femur, tibia=f_tibia)


def surface_pre_impact(constraint: VirtualConstraint, theta_dot_minus: float) -> FloatArray:
    """The shooting's pre-impact state on the surface, x^- = (h_d(theta^-), theta^-, h_d'(theta^-) td, td)
    with td = ``theta_dot_minus`` (the one state of the evaluation and of its exact gradients)."""
    h, dh, _ = constraint.evaluate(constraint.theta_minus)
    td = float(theta_dot_minus)
    return readonly([h, constraint.theta_minus, dh * td, td])


def _bound_margin(value: float, bounds: tuple[float, float]) -> float:
    return min(value - bounds[0], bounds[1] - value)


# -- evaluation ---------------------------------------------------------------------------------


_NAN4 = readonly(np.full(4, math.nan))


def _variable_margins(problem: GaitProblem, point: GaitPoint) -> dict[str, float]:
    """Every margin NaN (not measured) except those of the variables themselves (bounds, h_d)."""
    steps = (0.0, *point.crank_progress, 1.0)
    monotonicity = min(b - a for a, b in zip(steps, steps[1:], strict=False)) - problem.min_progress_gap
    names = (*INEQUALITIES, *scenario_names(problem.push_scenarios))
    margins: dict[str, float] = dict.fromkeys(names, math.nan)  # NaN: not measured
    margins["monotonicity"] = monotonicity
    margins["femur_mass"] = _bound_margin(point.femur_mass, problem.femur_mass_bounds)
    margins["tibia_mass"] = _bound_margin(point.tibia_mass, problem.tibia_mass_bounds)
    margins["theta_dot"] = _bound_margin(point.theta_dot_minus, problem.theta_dot_bounds)
    return margins


def _failed(
    point: GaitPoint,
    margins: dict[str, float],
    reason: str,
    pre: FloatArray = _NAN4,
    post: FloatArray = _NAN4,
    impulse: tuple[float, float] = (math.nan, math.nan),
    kind: str = "step",
) -> Evaluation:
    """The Evaluation of a point whose step could not be completed (NaN cost, margins so far)."""
    return Evaluation(
        point=point,
        cost=math.nan,
        residuals=MappingProxyType(dict.fromkeys(EQUALITIES, math.nan)),
        margins=MappingProxyType(margins),
        step_time=math.nan,
        step_length=math.nan,
        speed=math.nan,
        peak_torque=math.nan,
        peak_power=math.nan,
        min_normal_force=math.nan,
        max_friction_ratio=math.nan,
        min_clearance=math.nan,
        impulse=impulse,
        pre_impact_state=pre,
        post_impact_state=post,
        next_pre_impact_state=_NAN4,
        output_error=(math.nan, math.nan),
        theta_minus_error=math.nan,
        failure=reason,
        failure_constraint=kind,
    )


def step_options(problem: GaitProblem) -> SimulationOptions:
    """One step, contact checks off: every limit is a continuous margin, not a stop."""
    return SimulationOptions(
        steps=1,
        mu=_NO_FRICTION_LIMIT,  # the impacts' friction is a margin here, not a stop
        max_step_time=max(4.0 * problem.step_time, 1.0),
        check_contact=False,
        rtol=problem.rtol,
        atol=problem.atol,
        sample_dt=problem.sample_dt,
    )


def _step_measures(
    problem: GaitProblem,
    constraint: VirtualConstraint,
    model: TabulatedModel,
    traj: Trajectory,
    stance: str,
    margins: dict[str, float],
) -> tuple[float, float, float, float, float]:
    """Cost, min F_N, max |F_T/F_N|, peak power and min clearance of a step; fills their margins."""
    t, u, grf = np.asarray(traj.t), np.asarray(traj.u), np.asarray(traj.grf)
    cost = float(simpson(u**4, x=t))
    normal = grf[:, 1]
    min_normal = float(normal.min())
    ratio = np.abs(grf[:, 0]) / np.where(normal > 0.0, normal, math.nan)
    max_ratio = float(np.nanmax(ratio)) if np.all(normal > 0.0) else math.inf
    peak_power = float(np.max(np.abs(traj.power)))
    s = constraint.s(traj.q[:, 1])
    window = (s >= problem.clearance_window[0]) & (s <= problem.clearance_window[1])
    min_clear = math.inf
    if np.any(window):  # the swing foot's height at the window's samples, in one compiled loop
        start = np.concatenate([traj.q[0], traj.qd[0]])
        packed = packed_for(model, constraint, problem.controller, step_options(problem), start)
        states = np.ascontiguousarray(np.column_stack([traj.q[window], traj.qd[window]]))
        min_clear = float(np.min(touchdown_heights(packed, stance, states)))
    margins["normal_force"] = min_normal - problem.normal_force_limit
    mu = problem.friction_limit
    if math.isfinite(max_ratio):
        margins["friction"] = mu - max_ratio
    else:  # F_N <= 0 somewhere: the cone form (mu F_N - |F_T|) / (M g), negative, stays finite
        margins["friction"] = float(np.min(mu * normal - np.abs(grf[:, 0]))) / problem.scales()["normal_force"]
    power_limit = problem.power_limit
    margins["power"] = math.inf if power_limit is None else power_limit - peak_power
    margins["clearance"] = min_clear - problem.clearance_limit
    return cost, min_normal, max_ratio, peak_power, min_clear


def _checked_point(problem: GaitProblem, point: GaitPoint | Sequence[float] | FloatArray) -> GaitPoint:
    """``point`` as a GaitPoint with the problem's number of crank_progress values.

    Raises:
        OptimizationError: The wrong number of crank_progress values, or not a valid point.
    """
    if not isinstance(point, GaitPoint):
        point = GaitPoint.from_vector(problem, point)
    if len(point.crank_progress) != problem.degree - 1:
        raise OptimizationError(
            f"crank_progress: degree {problem.degree} needs {problem.degree - 1} values, got {point.crank_progress}"
        )
    return point


def _impact(
    problem: GaitProblem, walker: Walker, model: TabulatedModel, constraint: VirtualConstraint, pre: FloatArray
) -> tuple[FloatArray, tuple[float, float], float]:
    """(x^+ with the new labels, impulse (f_T, f_N) [N s], old stance foot's vertical velocity
    [m/s]) of the impact at ``pre`` of the leg before ``problem.stance``.

    Raises:
        BipedPinError: the impact cannot be computed.
    """
    swing_stance = walker.other(problem.stance)  # the leg in stance before the impact
    if problem.impact_route == "pinocchio":
        imp = impact_map(walker, pre[:2], pre[2:], swing_stance, mu=problem.mu)
        post = np.concatenate([imp.q_after, imp.qd_after])
        return readonly(post), (float(imp.impulse[0]), float(imp.impulse[1])), float(imp.old_stance_foot_velocity[1])
    packed = packed_for(model, constraint, problem.controller, step_options(problem), pre)
    try:
        out = impact_of(packed, swing_stance, pre)
    except (np.linalg.LinAlgError, ZeroDivisionError) as e:
        raise BipedPinError(f"singular impact system ({e})") from e
    if not np.all(np.isfinite(out[:8])):
        raise BipedPinError("the impact gives a non-finite state or impulse")
    return readonly(out[:4]), (float(out[4]), float(out[5])), float(out[7])


def _impact_margins(
    problem: GaitProblem, impulse: tuple[float, float], lift_off: float, margins: dict[str, float]
) -> None:
    """Records the impact's margins (normal impulse, friction, lift-off) in ``margins``."""
    margins["impact_normal_impulse"] = impulse[1] - problem.impulse_limit
    margins["impact_friction"] = problem.friction_limit * impulse[1] - abs(impulse[0])
    margins["impact_lift_off"] = lift_off


def _pushed_margins(
    problem: GaitProblem, model: TabulatedModel, constraint: VirtualConstraint, post: FloatArray
) -> dict[str, float]:
    """The push scenarios' margins: each pushed step from x^+ on the kernel, as the exact gradients take it."""
    if not problem.push_scenarios:
        return {}
    packed = packed_for(model, constraint, problem.controller, step_options(problem), post)
    return scenario_margins(problem, pushed_steps(problem, packed, post), model, constraint)


def evaluate(problem: GaitProblem, point: GaitPoint | Sequence[float] | FloatArray) -> Evaluation:
    """One-step shooting evaluation of ``point`` (a GaitPoint or a decision vector).

    Never raises for a bad point: a step that cannot be simulated gives an Evaluation with
    ``failure`` set, NaN cost and -inf margins for what could not be measured. The impact is
    the tabulated model's or Pinocchio's on the walker (``problem.impact_route``).

    Raises:
        OptimizationError: ``point`` has the wrong number of crank_progress values for the
            problem's degree, or is not a valid point (non-finite, non-positive mass).
    """
    point = _checked_point(problem, point)
    margins = _variable_margins(problem, point)

    def failed(
        reason: str,
        pre: FloatArray = _NAN4,
        post: FloatArray = _NAN4,
        impulse: tuple[float, float] = (math.nan, math.nan),
        kind: str = "step",
    ) -> Evaluation:
        return _failed(point, margins, reason, pre, post, impulse, kind)

    try:
        ds = problem.double_support()
    except BipedPinError as e:
        return failed(
            f"EQ1: no level double support of step length {problem.step_length:.4g} m "
            f"({problem.walking_rate:.4g} m/s at {problem.steps_per_s:.4g} steps/s): {e}",
            kind="walking_rate",
        )
    try:
        constraint = crank_progress_constraint(ds, point.crank_progress)
    except BipedPinError as e:
        return failed(f"h_d cannot be built: {e}")
    walker, model = scaled_models(problem, point)
    pre = surface_pre_impact(constraint, point.theta_dot_minus)
    try:
        post, impulse, lift_off = _impact(problem, walker, model, constraint, pre)
    except BipedPinError as e:
        return failed(f"impact map failed at x- = {pre}: {e}", pre)
    _impact_margins(problem, impulse, lift_off, margins)
    try:
        traj = simulate(walker, model, constraint, problem.controller, post, problem.stance, step_options(problem))
    except BipedPinError as e:
        return failed(f"the step could not be simulated: {e}", pre, post, impulse)
    # The next impact is checked at the orbit's x^- (margins above): a touchdown counts even when
    # its impact would be invalid (at a fixed point it is the same impact).
    if traj.reason not in (StopReason.COMPLETED, StopReason.INVALID_IMPACT) or len(traj.pre_impact_states) == 0:
        return failed(f"the step failed: {traj.reason.value} ({traj.detail})", pre, post, impulse)
    summary = traj.steps[0]
    nxt = readonly(traj.pre_impact_states[0])
    if not (np.all(np.isfinite(traj.u)) and np.all(np.isfinite(traj.grf))):
        return failed("the controller could not act along the step (singular decoupling)", pre, post, impulse)
    cost, min_normal, max_ratio, peak_power, min_clear = _step_measures(
        problem, constraint, model, traj, problem.stance, margins
    )
    margins |= _pushed_margins(problem, model, constraint, post)
    y, yd, _, _ = output(constraint, nxt[:2], nxt[2:])
    residuals = {"step_time": summary.duration - problem.step_time, "periodicity": float(nxt[3] - pre[3])}
    return Evaluation(
        point=point,
        cost=cost,
        residuals=MappingProxyType(residuals),
        margins=MappingProxyType(margins),
        step_time=summary.duration,
        step_length=summary.length,
        speed=summary.speed,
        peak_torque=summary.peak_torque,
        peak_power=peak_power,
        min_normal_force=min_normal,
        max_friction_ratio=max_ratio,
        min_clearance=min_clear,
        impulse=impulse,
        pre_impact_state=pre,
        post_impact_state=post,
        next_pre_impact_state=nxt,
        output_error=(float(y), float(yd)),
        theta_minus_error=float(nxt[1]) - constraint.theta_minus,
    )
