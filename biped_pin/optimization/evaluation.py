"""The one-step shooting evaluation of a gait point: cost, residuals, margins and the step's measures."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from biped_pin.optimization.problem import GaitPoint, GaitProblem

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
