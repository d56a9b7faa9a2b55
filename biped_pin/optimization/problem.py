"""The gait optimisation problem (eq. (18)): its settings, decision vector and constraint names.

See :mod:`biped_pin.optimization` for the method.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from biped_pin import paper, ranges
from biped_pin._common import readonly
from biped_pin.conventions import LEG_NAMES
from biped_pin.errors import OptimizationError
from biped_pin.mechanism.composition import DoubleSupport, design_double_support
from biped_pin.mechanism.design import BipedDesign, paper_design
from biped_pin.mechanism.joint_map import leg_joint_names
from biped_pin.optimization.push_scenarios import checked_pushes, scenario_scales
from biped_pin.walking.control import ComputedTorque, Controller, PDControl

FloatArray = NDArray[np.float64]

#: Mass groups of the optimisation: the joints whose child links are the femur (m_m) and tibia (m_9).
MASS_GROUPS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        role: tuple(leg_joint_names(leg)[joint] for leg in LEG_NAMES)
        for role, joint in (("femur", "hip"), ("tibia", "knee"))
    }
)

#: Names of the equality residuals and inequality margins (in this order).
EQUALITIES: tuple[str, ...] = ("step_time", "periodicity")
INEQUALITIES: tuple[str, ...] = (
    "normal_force",
    "friction",
    "power",
    "clearance",
    "monotonicity",
    "femur_mass",
    "tibia_mass",
    "theta_dot",
    "impact_normal_impulse",
    "impact_friction",
    "impact_lift_off",
)


#: Routes of the impact in the one-step shooting (:func:`biped_pin.optimization.shooting.evaluate`):
#: the tabulated model's (the kernel's, as the step and the exact gradients take it) and
#: Pinocchio's ``impulseDynamics`` on the walker (the reference route; equal to ~1e-12).
IMPACT_ROUTES: tuple[str, ...] = ("kernel", "pinocchio")

#: The margins of :class:`GaitProblem` and their accepted ranges (all 0 in the nominal problem).
MARGIN_RANGES: Mapping[str, ranges.Range] = MappingProxyType(
    {
        "friction_margin": ranges.FRICTION_MARGIN,
        "normal_force_margin": ranges.NORMAL_FORCE_MARGIN,
        "impulse_margin": ranges.IMPULSE_MARGIN,
        "clearance_margin": ranges.CLEARANCE_MARGIN,
        "power_margin": ranges.POWER_MARGIN,
    }
)


def _positive(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0.0):
        raise OptimizationError(f"{name}: must be a positive finite number, got {value!r}")


def _interval(name: str, value: Sequence[float], positive: bool = False) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError) as e:
        raise OptimizationError(f"{name}: must be two numbers (lower, upper), got {value!r}") from e
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise OptimizationError(f"{name}: need finite lower < upper, got {value!r}")
    if positive and lo <= 0.0:
        raise OptimizationError(f"{name}: the lower bound must be > 0 (a physical mass), got {lo!r}")
    return lo, hi


@dataclass(frozen=True)
class GaitProblem:
    """The optimisation problem of eq. (18) (SI units).

    Attributes:
        design: The biped; its femur and tibia masses are the variables' reference.
        walking_rate: EQ1 target speed [m/s].
        steps_per_s: EQ1 step rate [1/s]; step length = walking_rate / steps_per_s [m].
        min_normal_force: IN1: F_N >= this along the step [N].
        mu: IN1: |F_T/F_N| <= mu along the step, and the impact impulse in the same cone.
        max_power: IN2: max |u dq_i| <= this [W]; None = no power limit.
        femur_mass_bounds: IN3 bounds on m_m, one femur [kg].
        tibia_mass_bounds: IN3 bounds on m_9, one tibia [kg].
        fixed_masses: (m_m, m_9) held fixed [kg] (fewer variables), or None = both free.
        degree: Bezier degree M of h_d (>= 1); M - 1 crank_progress coefficients are free.
        theta_dot_bounds: Bounds on the pre-impact femur velocity thetadot^- [rad/s]; both < 0
            (forward walking: theta decreases).
        min_clearance: Swing-foot height >= this over ``clearance_window`` [m].
        clearance_window: Range of s (eq. (4)) where the clearance is required.
        min_progress_gap: crank_progress steps (0, f_1, ..., f_{M-1}, 1) >= this: a strictly
            monotonic h_d with a margin.
        controller: ComputedTorque or PDControl.
        stance: Stance leg of the simulated step.
        rtol: Integrator relative tolerance of the inner step.
        atol: Integrator absolute tolerance of the inner step.
        sample_dt: Sampling of the step for the margins and the cost quadrature [s].
        fd_step: Forward-difference step of the gradients, relative to each variable's range.
        tolerance: Feasibility tolerance on the scaled residuals and margins
            (:meth:`scales`); also SLSQP's ``ftol``.
        samples: q_i samples of the model tabulation.
        rotor_inertia: The motor's reflected rotor inertia J N^2 on the crank joint [kg m^2]
            (armature; :func:`biped_pin.model.walker.with_motor`); 0 = no motor.
        motor_mass: Motor + gearhead mass at the body origin O (the crank pivot) [kg]; 0 = none.
        friction_margin: IN1 with a margin: |F_T/F_N| <= mu - this along the step, and the impact
            impulse in the cone of mu - this [-] (0 = the nominal problem).
        normal_force_margin: F_N >= min_normal_force + this x the weight M g along the step [-].
        impulse_margin: The impact's normal impulse f_N >= this x M v (the walker's momentum at
            the walking rate) [-] (0: f_N >= 0, the nominal impact condition).
        clearance_margin: Swing-foot height >= min_clearance + this over ``clearance_window`` [m].
        power_margin: IN2 with a margin: max |u dq_i| <= (1 - this) max_power [-]; needs max_power.
        impact_route: The shooting's impact: ``"kernel"`` (the tabulated model's, 0.05 ms) or
            ``"pinocchio"`` (the walker's ``impulseDynamics``, ~3 ms: the reference route).
        push_scenarios: Impulses along x [N s] at the body right after the orbit's impact; each pushed
            step is a constraint (no slip in mu - friction_margin, F_N above its limit, theta monotonic:
            :mod:`biped_pin.optimization.push_scenarios`); () = none, the nominal problem.
    """

    design: BipedDesign = field(default_factory=paper_design)
    walking_rate: float = paper.REFERENCE["walking_rate_mps"]
    steps_per_s: float = paper.REFERENCE["steps_per_s"]
    min_normal_force: float = 0.5
    mu: float = paper.FRICTION_COEFFICIENT
    max_power: float | None = None
    femur_mass_bounds: tuple[float, float] = (0.2, 4.0)
    tibia_mass_bounds: tuple[float, float] = (0.2, 4.0)
    fixed_masses: tuple[float, float] | None = None
    degree: int = 4
    theta_dot_bounds: tuple[float, float] = (-8.0, -0.2)
    min_clearance: float = 0.0
    clearance_window: tuple[float, float] = (0.1, 0.9)
    min_progress_gap: float = 0.01
    controller: Controller = field(default_factory=ComputedTorque)
    stance: str = "right"
    rtol: float = 1e-10
    atol: float = 1e-10
    sample_dt: float = 0.0025
    fd_step: float = 1e-5
    tolerance: float = 1e-6
    samples: int = 128
    rotor_inertia: float = 0.0
    motor_mass: float = 0.0
    friction_margin: float = 0.0
    normal_force_margin: float = 0.0
    impulse_margin: float = 0.0
    clearance_margin: float = 0.0
    power_margin: float = 0.0
    impact_route: str = "kernel"
    push_scenarios: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.design, BipedDesign):
            raise OptimizationError(f"design: must be a BipedDesign, got {type(self.design).__name__}")
        for name in ("walking_rate", "steps_per_s", "mu", "rtol", "atol", "sample_dt", "fd_step", "tolerance"):
            _positive(name, getattr(self, name))
        if not math.isfinite(self.min_normal_force) or self.min_normal_force < 0.0:
            raise OptimizationError(f"min_normal_force: must be >= 0 N, got {self.min_normal_force!r}")
        if self.max_power is not None:
            _positive("max_power", self.max_power)
        for name, unit in (("rotor_inertia", "kg m^2"), ("motor_mass", "kg")):
            value = getattr(self, name)
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (number and math.isfinite(value) and value >= 0.0):
                raise OptimizationError(f"{name}: must be a finite number >= 0 {unit} (0 = no motor), got {value!r}")
            object.__setattr__(self, name, float(value))
        object.__setattr__(self, "femur_mass_bounds", _interval("femur_mass_bounds", self.femur_mass_bounds, True))
        object.__setattr__(self, "tibia_mass_bounds", _interval("tibia_mass_bounds", self.tibia_mass_bounds, True))
        if self.fixed_masses is not None:
            try:
                masses = tuple(float(m) for m in self.fixed_masses)
            except (TypeError, ValueError) as e:
                raise OptimizationError(f"fixed_masses: must be (m_m, m_9) in kg, got {self.fixed_masses!r}") from e
            if len(masses) != 2:
                raise OptimizationError(f"fixed_masses: must be (m_m, m_9) in kg, got {self.fixed_masses!r}")
            for name, m in zip(("fixed_masses[0] (m_m)", "fixed_masses[1] (m_9)"), masses, strict=True):
                _positive(name, m)
            object.__setattr__(self, "fixed_masses", masses)
        if isinstance(self.degree, bool) or not isinstance(self.degree, int) or self.degree < 1:
            raise OptimizationError(f"degree: must be an integer >= 1 (Bezier degree of h_d), got {self.degree!r}")
        lo, hi = _interval("theta_dot_bounds", self.theta_dot_bounds)
        if hi >= 0.0:
            raise OptimizationError(
                f"theta_dot_bounds: both bounds must be < 0 rad/s (forward walking), got {self.theta_dot_bounds!r}"
            )
        object.__setattr__(self, "theta_dot_bounds", (lo, hi))
        if not math.isfinite(self.min_clearance):
            raise OptimizationError(f"min_clearance: must be a finite height in m, got {self.min_clearance!r}")
        s_lo, s_hi = _interval("clearance_window", self.clearance_window)
        if not (0.0 <= s_lo and s_hi <= 1.0):
            raise OptimizationError(
                f"clearance_window: must lie in [0, 1] (values of s), got {self.clearance_window!r}"
            )
        object.__setattr__(self, "clearance_window", (s_lo, s_hi))
        _positive("min_progress_gap", self.min_progress_gap)
        if self.min_progress_gap * self.degree >= 1.0:
            raise OptimizationError(
                f"min_progress_gap: {self.degree} gaps of {self.min_progress_gap} do not fit in one step; "
                "lower the gap or the degree"
            )
        if not isinstance(self.controller, (ComputedTorque, PDControl)):
            raise OptimizationError(
                f"controller: must be ComputedTorque or PDControl (a passive walker has no h_d), "
                f"got {type(self.controller).__name__}"
            )
        if self.impact_route not in IMPACT_ROUTES:
            raise OptimizationError(f"impact_route: must be one of {IMPACT_ROUTES}, got {self.impact_route!r}")
        if self.stance not in LEG_NAMES:
            raise OptimizationError(f"stance: must be 'right' or 'left', got {self.stance!r}")
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 16 or self.samples % 2:
            raise OptimizationError(f"samples: must be an even integer >= 16, got {self.samples!r}")
        self._check_margins()

    def _check_margins(self) -> None:
        for name, accepted in MARGIN_RANGES.items():
            why = accepted.violation(getattr(self, name))
            if why is not None:
                raise OptimizationError(f"{name}: {why}")
            object.__setattr__(self, name, float(getattr(self, name)))
        if self.friction_margin >= self.mu:
            raise OptimizationError(
                f"friction_margin: {self.friction_margin:g} leaves no friction of mu = {self.mu:g}; "
                "use a margin below mu"
            )
        if self.power_margin > 0.0 and self.max_power is None:
            raise OptimizationError("power_margin: needs a power limit; set max_power too, or the margin to 0")
        object.__setattr__(self, "push_scenarios", checked_pushes(self.push_scenarios))

    @property
    def friction_limit(self) -> float:
        """IN1's friction coefficient with its margin: mu - friction_margin [-]."""
        return self.mu - self.friction_margin

    @property
    def normal_force_limit(self) -> float:
        """The smallest F_N allowed: min_normal_force + normal_force_margin M g [N]."""
        return self.min_normal_force + self.normal_force_margin * self.total_mass * self.design.gravity

    @property
    def impulse_limit(self) -> float:
        """The smallest normal impact impulse allowed: impulse_margin M v [N s]."""
        return self.impulse_margin * self.total_mass * self.walking_rate

    @property
    def clearance_limit(self) -> float:
        """The lowest swing-foot height allowed over the window: min_clearance + clearance_margin [m]."""
        return self.min_clearance + self.clearance_margin

    @property
    def power_limit(self) -> float | None:
        """IN2's bound with its margin: (1 - power_margin) max_power [W], or None without a limit."""
        return None if self.max_power is None else self.max_power * (1.0 - self.power_margin)

    @property
    def step_length(self) -> float:
        """EQ1: walking_rate / steps_per_s [m]."""
        return self.walking_rate / self.steps_per_s

    @cached_property
    def total_mass(self) -> float:
        """The design's mass plus the motor's [kg] (the masses of the design, not of a point).

        Computed once per problem (the rods' inertials are a few hundred us, and every margin
        and scale of every evaluation asks for it)."""
        return self.design.total_mass() + self.motor_mass

    @property
    def step_time(self) -> float:
        """EQ1: 1 / steps_per_s [s]."""
        return 1.0 / self.steps_per_s

    @property
    def variable_names(self) -> tuple[str, ...]:
        """Names of the decision variables, in the order of :meth:`GaitPoint.vector`."""
        masses = () if self.fixed_masses is not None else ("femur_mass", "tibia_mass")
        return (*masses, *(f"crank_progress[{k}]" for k in range(self.degree - 1)), "theta_dot_minus")

    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """(lower, upper) of the decision vector (n,) [kg, -, rad/s]."""
        gap = self.min_progress_gap
        lo: list[float] = []
        hi: list[float] = []
        if self.fixed_masses is None:
            lo += [self.femur_mass_bounds[0], self.tibia_mass_bounds[0]]
            hi += [self.femur_mass_bounds[1], self.tibia_mass_bounds[1]]
        m = self.degree - 1
        lo += [gap * (k + 1) for k in range(m)]
        hi += [1.0 - gap * (m - k) for k in range(m)]
        lo.append(self.theta_dot_bounds[0])
        hi.append(self.theta_dot_bounds[1])
        return readonly(lo), readonly(hi)

    def scales(self) -> Mapping[str, float]:
        """Per-constraint scale: a residual or margin divided by it is dimensionless."""
        weight = self.total_mass * self.design.gravity
        impulse = self.total_mass * self.walking_rate
        return MappingProxyType(
            {
                "step_time": self.step_time,
                "periodicity": abs(self.theta_dot_bounds[0]),
                "normal_force": weight,
                "friction": 1.0,
                "power": self.max_power if self.max_power is not None else 1.0,
                "clearance": self.step_length,
                "monotonicity": 1.0,
                "femur_mass": 1.0,
                "tibia_mass": 1.0,
                "theta_dot": 1.0,
                "impact_normal_impulse": impulse,
                "impact_friction": impulse,
                "impact_lift_off": self.walking_rate,
                **scenario_scales(self.push_scenarios, weight),
            }
        )

    def double_support(self) -> DoubleSupport:
        """The level double support of the EQ1 step length (solved once per geometry and length)."""
        return design_double_support(self.design.geometry, self.step_length)


@dataclass(frozen=True)
class GaitPoint:
    """One candidate of the decision variables.

    Attributes:
        femur_mass: m_m, one femur [kg].
        tibia_mass: m_9, one tibia [kg].
        crank_progress: Interior Bezier points of h_d as crank-turn fractions (M - 1 values).
        theta_dot_minus: Pre-impact stance-femur velocity thetadot^- [rad/s] (< 0 walking forward).
    """

    femur_mass: float
    tibia_mass: float
    crank_progress: tuple[float, ...]
    theta_dot_minus: float

    def __post_init__(self) -> None:
        _positive("femur_mass", self.femur_mass)
        _positive("tibia_mass", self.tibia_mass)
        progress = tuple(float(f) for f in self.crank_progress)
        if not all(math.isfinite(f) for f in progress):
            raise OptimizationError(f"crank_progress: must be finite numbers, got {self.crank_progress!r}")
        object.__setattr__(self, "crank_progress", progress)
        if not math.isfinite(self.theta_dot_minus):
            raise OptimizationError(f"theta_dot_minus: must be a finite number in rad/s, got {self.theta_dot_minus!r}")
        object.__setattr__(self, "femur_mass", float(self.femur_mass))
        object.__setattr__(self, "tibia_mass", float(self.tibia_mass))
        object.__setattr__(self, "theta_dot_minus", float(self.theta_dot_minus))

    def vector(self, problem: GaitProblem) -> FloatArray:
        """The decision vector of ``problem`` (masses omitted when the problem fixes them)."""
        masses = [] if problem.fixed_masses is not None else [self.femur_mass, self.tibia_mass]
        return readonly([*masses, *self.crank_progress, self.theta_dot_minus])

    @staticmethod
    def from_vector(problem: GaitProblem, x: Sequence[float] | NDArray[np.float64]) -> GaitPoint:
        """The point of a decision vector of ``problem``."""
        x = [float(v) for v in x]
        n = len(problem.variable_names)
        if len(x) != n:
            raise OptimizationError(f"decision vector: expected {n} values {problem.variable_names}, got {len(x)}")
        if problem.fixed_masses is not None:
            m_m, m_9 = problem.fixed_masses
            rest = x
        else:
            m_m, m_9, rest = x[0], x[1], x[2:]
        return GaitPoint(m_m, m_9, tuple(rest[:-1]), rest[-1])

    def as_dict(self) -> dict[str, Any]:
        """JSON-able dict (SI units in the key names)."""
        return {
            "femur_mass_kg": self.femur_mass,
            "tibia_mass_kg": self.tibia_mass,
            "crank_progress": list(self.crank_progress),
            "theta_dot_minus_rad_s": self.theta_dot_minus,
        }
