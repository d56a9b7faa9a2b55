"""One-step shooting evaluation of a gait point (the inner loop of eq. (18)) and the default start."""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import simpson

from biped_pin._common import readonly
from biped_pin.dynamics.impact import ImpactResult, impact_map
from biped_pin.dynamics.tabulated import TabulatedModel, scaled_inertias, tabulate
from biped_pin.errors import BipedPinError, OptimizationError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.model.walker import Walker, with_motor
from biped_pin.model.walker_build import paper_walker
from biped_pin.optimization.problem import EQUALITIES, INEQUALITIES, MASS_GROUPS, GaitPoint, GaitProblem
from biped_pin.walking.compiled_simulation import packed_for
from biped_pin.walking.control import output
from biped_pin.walking.kernel_door import touchdown_heights
from biped_pin.walking.simulation import simulate
from biped_pin.walking.trajectory import SimulationOptions, StopReason, Trajectory
from biped_pin.walking.virtual_constraint import VirtualConstraint, crank_progress_constraint

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Evaluation:
    """The one-step shooting evaluation of a point (SI units; NaN where a step failed).

    Attributes:
        point: The evaluated point.
        cost: J = integral of u^4 over the step (Simpson on the samples) [N^4 m^4 s].
        residuals: Equality residuals by name (0 = satisfied): ``step_time`` T - 1/steps_per_s
            [s], ``periodicity`` thetadot^-' - thetadot^- [rad/s].
        margins: Inequality margins by name (>= 0 = satisfied), each against the problem's limit
            with its margin (:attr:`GaitProblem.friction_limit` and the like; the nominal limits
            when the margins are 0): ``normal_force`` min F_N - F_min [N], ``friction``
            mu' - max |F_T/F_N| (mu' = mu - friction_margin), ``power`` P_max' - max |u dq_i| [W]
            (inf without a limit), ``clearance`` min swing height - c_min' [m], ``monotonicity``
            min crank-progress step - gap, ``femur_mass``/``tibia_mass`` distance inside the
            bounds [kg], ``theta_dot`` inside its bounds [rad/s], ``impact_normal_impulse``
            f_N - f_min [N s], ``impact_friction`` mu' f_N - |f_T| [N s], ``impact_lift_off`` old
            stance foot's vertical velocity [m/s].
        step_time: Duration of the step [s].
        step_length: Stance to swing foot at touchdown [m].
        speed: step_length / step_time [m/s].
        peak_torque: max |u| [N m].
        peak_power: max |u dq_i| [W].
        min_normal_force: min F_N [N].
        max_friction_ratio: max |F_T/F_N|.
        min_clearance: min swing-foot height over the clearance window [m].
        impulse: Impact impulse (f_T, f_N) [N s].
        pre_impact_state: x^- on the surface (4,).
        post_impact_state: x^+ after the impact, new labels (4,) (start of the simulated step).
        next_pre_impact_state: x^-' at the next touchdown (4,).
        output_error: (y, dy/dt) at the next touchdown [rad, rad/s] (left by the transient).
        theta_minus_error: q_m at the next touchdown minus theta^- [rad].
        failure: Why the step could not be evaluated (None when it was).
        failure_constraint: What the failure violates: ``"walking_rate"`` (EQ1 has no double
            support), ``"step"`` (the step could not be simulated), None.
    """

    point: GaitPoint
    cost: float
    residuals: Mapping[str, float]
    margins: Mapping[str, float]
    step_time: float
    step_length: float
    speed: float
    peak_torque: float
    peak_power: float
    min_normal_force: float
    max_friction_ratio: float
    min_clearance: float
    impulse: tuple[float, float]
    pre_impact_state: FloatArray
    post_impact_state: FloatArray
    next_pre_impact_state: FloatArray
    output_error: tuple[float, float]
    theta_minus_error: float
    failure: str | None = None
    failure_constraint: str | None = None

    def violations(self, problem: GaitProblem) -> dict[str, float]:
        """Constraints violated beyond the problem's tolerance -> amount, SI (|residual| or -margin)."""
        scales = problem.scales()
        out: dict[str, float] = {}
        if self.failure is not None:
            out[self.failure_constraint or "step"] = math.inf
        for name, r in self.residuals.items():
            if math.isnan(r):
                continue  # not measured (the step failed): reported as the failure above
            if not (abs(r) <= problem.tolerance * scales[name]):
                out[name] = abs(r) if math.isfinite(r) else math.inf
        for name, m in self.margins.items():
            if math.isnan(m):
                continue
            if not (m >= -problem.tolerance * scales[name]):
                out[name] = -m if math.isfinite(m) else math.inf
        return out

    def feasible(self, problem: GaitProblem) -> bool:
        """Every constraint holds within the problem's tolerance."""
        return not self.violations(problem)

    def max_violation(self, problem: GaitProblem) -> float:
        """Largest scaled violation (0 when feasible; inf when the step failed)."""
        scales = problem.scales()
        worst = 0.0
        if self.failure is not None:
            return math.inf
        for name, r in self.residuals.items():
            worst = max(worst, abs(r) / scales[name])
        for name, m in self.margins.items():
            worst = max(worst, -m / scales[name])
        return worst

    def as_dict(self) -> dict[str, Any]:
        """JSON-able dict (None for non-finite numbers)."""

        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "point": self.point.as_dict(),
            "cost_int_u4": num(self.cost),
            "residuals": {k: num(v) for k, v in self.residuals.items()},
            "margins": {k: num(v) for k, v in self.margins.items()},
            "step_time_s": num(self.step_time),
            "step_length_m": num(self.step_length),
            "speed_mps": num(self.speed),
            "peak_torque_Nm": num(self.peak_torque),
            "peak_power_W": num(self.peak_power),
            "min_normal_grf_N": num(self.min_normal_force),
            "max_friction_ratio": num(self.max_friction_ratio),
            "min_clearance_m": num(self.min_clearance),
            "impulse_Ns": [num(v) for v in self.impulse],
            "post_impact_state": [num(v) for v in self.post_impact_state],
            "output_error_at_impact": [num(v) for v in self.output_error],
            "theta_minus_error_rad": num(self.theta_minus_error),
            "failure": self.failure,
        }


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


def _bound_margin(value: float, bounds: tuple[float, float]) -> float:
    return min(value - bounds[0], bounds[1] - value)


# -- evaluation ---------------------------------------------------------------------------------


_NAN4 = readonly(np.full(4, math.nan))


def _variable_margins(problem: GaitProblem, point: GaitPoint) -> dict[str, float]:
    """Every margin NaN (not measured) except those of the variables themselves (bounds, h_d)."""
    steps = (0.0, *point.crank_progress, 1.0)
    monotonicity = min(b - a for a, b in zip(steps, steps[1:], strict=False)) - problem.min_progress_gap
    margins: dict[str, float] = dict.fromkeys(INEQUALITIES, math.nan)  # NaN: not measured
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


def _impact_margins(problem: GaitProblem, imp: ImpactResult, margins: dict[str, float]) -> tuple[float, float]:
    """Records the impact's margins (normal impulse, friction, lift-off) in ``margins``; returns its impulse."""
    impulse = (float(imp.impulse[0]), float(imp.impulse[1]))
    margins["impact_normal_impulse"] = impulse[1] - problem.impulse_limit
    margins["impact_friction"] = problem.friction_limit * impulse[1] - abs(impulse[0])
    margins["impact_lift_off"] = float(imp.old_stance_foot_velocity[1])
    return impulse


def evaluate(problem: GaitProblem, point: GaitPoint | Sequence[float] | FloatArray) -> Evaluation:
    """One-step shooting evaluation of ``point`` (a GaitPoint or a decision vector).

    Never raises for a bad point: a step that cannot be simulated gives an Evaluation with
    ``failure`` set, NaN cost and -inf margins for what could not be measured.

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
    swing_stance = walker.other(problem.stance)  # the leg in stance before the impact
    h, dh, _ = constraint.evaluate(constraint.theta_minus)
    td = point.theta_dot_minus
    pre = readonly([h, constraint.theta_minus, dh * td, td])
    try:
        imp = impact_map(walker, pre[:2], pre[2:], swing_stance, mu=problem.mu)
    except BipedPinError as e:
        return failed(f"impact map failed at x- = {pre}: {e}", pre)
    impulse = _impact_margins(problem, imp, margins)
    post = readonly(np.concatenate([imp.q_after, imp.qd_after]))
    try:
        traj = simulate(walker, model, constraint, problem.controller, post, imp.stance_after, step_options(problem))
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
        problem, constraint, model, traj, imp.stance_after, margins
    )
    y, yd, _, _ = output(constraint, nxt[:2], nxt[2:])
    residuals = {"step_time": summary.duration - problem.step_time, "periodicity": float(nxt[3]) - td}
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
