r"""Gait optimisation (paper Sec. III-F, IV-B, eq. (18)): masses, h_d and speed for a cheap, valid gait.

.. math:: \min_{m_m,\ m_9,\ \alpha,\ \dot\theta^-} J = \int_0^T u(t)^4\,dt \qquad (18)

subject to EQ1 (walking rate at the step rate: the level double support of
``rate / steps_per_s`` fixes the step length, and the step time must be ``1 / steps_per_s``),
EQ2 (periodicity), IN1 (normal ground reaction > F_min and |F_T/F_N| <= mu along the step),
IN2 (peak mechanical power |u dq_i| <= P_max, optional), IN3 (bounds on m_m, m_9), a strictly
monotonic h_d (crank_progress strictly increasing), swing-foot clearance and a valid impact
(normal impulse > 0, inside the friction cone, old stance foot lifting off).

Inner evaluation: one-step shooting. The zero-dynamics surface is *not* impact-invariant for
this design (the impact reverses the crank velocity), so the zero dynamics alone do not give
the closed-loop orbit. From the pre-impact state on the surface,
``x^- = (h_d(theta^-), theta^-, h_d'(theta^-) thetadot^-, thetadot^-)``, the impact map (Pinocchio,
on the walker with the scaled femur/tibia inertias) gives ``x^+``; one step is simulated under
the controller (exact computed torque by default) with the contact checks off, so every limit
is a continuous margin, up to the next touchdown ``x^-'``. EQ2 is the scalar residual
``thetadot^-' - thetadot^-``; the output error left at the next impact (y, dy/dt ~
exp(-k_d T / 2) of the post-impact transient) is reported, and :func:`verify` confirms the
result on the full-order Poincare map (:mod:`biped_pin.poincare`).

Masses enter through :meth:`ReducedModel.with_mass_scale` (exact: D, C, G and the first moment
are linear in the link inertias) and :func:`~biped_pin.reduced_model.scaled_inertias` for the
impact. The model of a design is tabulated once (a small memo keyed by the design).

Sign convention: every inequality margin is >= 0 when satisfied; equality residuals are 0 when
satisfied. Margins are in SI units; the optimiser and the feasibility test use them divided by
the per-constraint scales of :meth:`GaitProblem.scales`.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import simpson
from scipy.optimize import minimize

from ._common import readonly
from .composition import DoubleSupport, design_double_support
from .control import ComputedTorque, Controller, PDControl, output
from .design import BipedDesign, paper_design
from .errors import BipedPinError
from .gait import Gait
from .impact import impact_map
from .reduced_model import ReducedModel, scaled_inertias, tabulate
from .simulation import SimulationOptions, StopReason, simulate
from .virtual_constraint import VirtualConstraint
from .walker import Walker, paper_walker

__all__ = [
    "MASS_GROUPS",
    "OptimizationError",
    "GaitProblem",
    "GaitPoint",
    "Evaluation",
    "OptimizationResult",
    "Verification",
    "default_start",
    "evaluate",
    "optimize",
    "verify",
]

FloatArray = NDArray[np.float64]

#: Mass groups of the optimisation: the joints whose child links are the femur (m_m) and tibia (m_9).
MASS_GROUPS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {"femur": ("right_hip", "left_hip"), "tibia": ("right_knee", "left_knee")}
)

#: Start of the default optimisation, from a zero-dynamics scan: light legs reach the speed.
#: (m_m [kg], m_9 [kg], cubic crank_progress); m_9 is clipped into the problem's bounds.
_SCAN_START: tuple[float, float, tuple[float, ...]] = (0.44, 0.14, (0.05, 0.3))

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


class OptimizationError(BipedPinError, ValueError):
    """A gait problem or point is malformed (names the field and the remedy)."""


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
    """

    design: BipedDesign = field(default_factory=paper_design)
    walking_rate: float = 0.49
    steps_per_s: float = 2.0
    min_normal_force: float = 0.5
    mu: float = 0.65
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

    def __post_init__(self) -> None:
        if not isinstance(self.design, BipedDesign):
            raise OptimizationError(f"design: must be a BipedDesign, got {type(self.design).__name__}")
        for name in ("walking_rate", "steps_per_s", "mu", "rtol", "atol", "sample_dt", "fd_step", "tolerance"):
            _positive(name, getattr(self, name))
        if not math.isfinite(self.min_normal_force) or self.min_normal_force < 0.0:
            raise OptimizationError(f"min_normal_force: must be >= 0 N, got {self.min_normal_force!r}")
        if self.max_power is not None:
            _positive("max_power", self.max_power)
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
        if self.stance not in ("right", "left"):
            raise OptimizationError(f"stance: must be 'right' or 'left', got {self.stance!r}")
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 16 or self.samples % 2:
            raise OptimizationError(f"samples: must be an even integer >= 16, got {self.samples!r}")

    @property
    def step_length(self) -> float:
        """EQ1: walking_rate / steps_per_s [m]."""
        return self.walking_rate / self.steps_per_s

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
        weight = self.design.total_mass() * self.design.gravity
        impulse = self.design.total_mass() * self.walking_rate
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
            }
        )

    def double_support(self) -> DoubleSupport:
        """The level double support of the EQ1 step length (solved once per geometry and length)."""
        return _double_support(self.design.geometry, self.step_length)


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
    def from_vector(problem: GaitProblem, x: Sequence[float]) -> GaitPoint:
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

    def as_dict(self) -> dict:
        """JSON-able dict (SI units in the key names)."""
        return {
            "femur_mass_kg": self.femur_mass,
            "tibia_mass_kg": self.tibia_mass,
            "crank_progress": list(self.crank_progress),
            "theta_dot_minus_rad_s": self.theta_dot_minus,
        }


@dataclass(frozen=True)
class Evaluation:
    """The one-step shooting evaluation of a point (SI units; NaN where a step failed).

    Attributes:
        point: The evaluated point.
        cost: J = integral of u^4 over the step (Simpson on the samples) [N^4 m^4 s].
        residuals: Equality residuals by name (0 = satisfied): ``step_time`` T - 1/steps_per_s
            [s], ``periodicity`` thetadot^-' - thetadot^- [rad/s].
        margins: Inequality margins by name (>= 0 = satisfied): ``normal_force`` min F_N - F_min
            [N], ``friction`` mu - max |F_T/F_N|, ``power`` P_max - max |u dq_i| [W] (inf without a
            limit), ``clearance`` min swing height - c_min [m], ``monotonicity`` min crank-progress
            step - gap, ``femur_mass``/``tibia_mass`` distance inside the bounds [kg],
            ``theta_dot`` inside its bounds [rad/s], ``impact_normal_impulse`` f_N [N s],
            ``impact_friction`` mu f_N - |f_T| [N s], ``impact_lift_off`` old stance foot's
            vertical velocity [m/s].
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

    def as_dict(self) -> dict:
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


@functools.lru_cache(maxsize=16)
def _double_support(geometry, step_length: float) -> DoubleSupport:
    """design_double_support, memoised: every evaluation of one problem asks for the same one."""
    return design_double_support(geometry, step_length)


@functools.lru_cache(maxsize=4)
def _base_models(design: BipedDesign, samples: int) -> tuple[Walker, ReducedModel]:
    """The walker of ``design`` and its model with the femur/tibia groups (tabulated once)."""
    walker = paper_walker(design)
    return walker, tabulate(walker, samples=samples, mass_groups=dict(MASS_GROUPS))


def _scaled_models(problem: GaitProblem, point: GaitPoint) -> tuple[Walker, ReducedModel]:
    """The walker and model with m_m and m_9 of ``point`` (exact rescaling of the groups)."""
    walker, model = _base_models(problem.design, problem.samples)
    f_femur = point.femur_mass / problem.design.masses.femur
    f_tibia = point.tibia_mass / problem.design.masses.tibia
    scales = {j: f_femur for j in MASS_GROUPS["femur"]} | {j: f_tibia for j in MASS_GROUPS["tibia"]}
    return scaled_inertias(walker, scales), model.with_mass_scale(femur=f_femur, tibia=f_tibia)


def _constraint(ds: DoubleSupport, progress: Sequence[float]) -> VirtualConstraint:
    """h_d of the double support with interior points at crank-turn fractions ``progress``."""
    a0 = ds.crank_angle_plus
    alphas = (a0, *(a0 - math.pi * f for f in progress), a0 - math.pi)
    return VirtualConstraint(ds.theta_plus, ds.theta_minus, alphas)


def _inner_options(problem: GaitProblem) -> SimulationOptions:
    """Options of the one-step shooting's simulation (friction and contact are margins, not stops)."""
    return SimulationOptions(
        steps=1,
        mu=_NO_FRICTION_LIMIT,  # the impacts' friction is a margin here, not a stop
        max_step_time=max(4.0 * problem.step_time, 1.0),
        check_contact=False,
        rtol=problem.rtol,
        atol=problem.atol,
        sample_dt=problem.sample_dt,
    )


def _bound_margin(value: float, bounds: tuple[float, float]) -> float:
    return min(value - bounds[0], bounds[1] - value)


# -- evaluation ---------------------------------------------------------------------------------


def evaluate(problem: GaitProblem, point: GaitPoint | Sequence[float]) -> Evaluation:
    """One-step shooting evaluation of ``point`` (a GaitPoint or a decision vector).

    Never raises for a bad point: a step that cannot be simulated gives an Evaluation with
    ``failure`` set, NaN cost and -inf margins for what could not be measured.

    Raises:
        OptimizationError: ``point`` has the wrong number of crank_progress values for the
            problem's degree, or is not a valid point (non-finite, non-positive mass).
    """
    if not isinstance(point, GaitPoint):
        point = GaitPoint.from_vector(problem, point)
    if len(point.crank_progress) != problem.degree - 1:
        raise OptimizationError(
            f"crank_progress: degree {problem.degree} needs {problem.degree - 1} values, got {point.crank_progress}"
        )
    steps = (0.0, *point.crank_progress, 1.0)
    monotonicity = min(b - a for a, b in zip(steps, steps[1:], strict=False)) - problem.min_progress_gap
    margins: dict[str, float] = dict.fromkeys(INEQUALITIES, math.nan)  # NaN: not measured
    margins["monotonicity"] = monotonicity
    margins["femur_mass"] = _bound_margin(point.femur_mass, problem.femur_mass_bounds)
    margins["tibia_mass"] = _bound_margin(point.tibia_mass, problem.tibia_mass_bounds)
    margins["theta_dot"] = _bound_margin(point.theta_dot_minus, problem.theta_dot_bounds)
    nan4 = readonly(np.full(4, math.nan))

    def failed(reason: str, pre=nan4, post=nan4, impulse=(math.nan, math.nan), kind: str = "step") -> Evaluation:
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
            next_pre_impact_state=nan4,
            output_error=(math.nan, math.nan),
            theta_minus_error=math.nan,
            failure=reason,
            failure_constraint=kind,
        )

    try:
        ds = problem.double_support()
    except BipedPinError as e:
        return failed(
            f"EQ1: no level double support of step length {problem.step_length:.4g} m "
            f"({problem.walking_rate:.4g} m/s at {problem.steps_per_s:.4g} steps/s): {e}",
            kind="walking_rate",
        )
    try:
        constraint = _constraint(ds, point.crank_progress)
    except BipedPinError as e:
        return failed(f"h_d cannot be built: {e}")
    walker, model = _scaled_models(problem, point)
    swing_stance = walker.other(problem.stance)  # the leg in stance before the impact
    h, dh, _ = constraint.evaluate(constraint.theta_minus)
    td = point.theta_dot_minus
    pre = readonly([h, constraint.theta_minus, dh * td, td])
    try:
        imp = impact_map(walker, pre[:2], pre[2:], swing_stance, mu=problem.mu)
    except BipedPinError as e:
        return failed(f"impact map failed at x- = {pre}: {e}", pre)
    impulse = (float(imp.impulse[0]), float(imp.impulse[1]))
    margins["impact_normal_impulse"] = impulse[1]
    margins["impact_friction"] = problem.mu * impulse[1] - abs(impulse[0])
    margins["impact_lift_off"] = float(imp.old_stance_foot_velocity[1])
    post = readonly(np.concatenate([imp.q_after, imp.qd_after]))
    try:
        traj = simulate(walker, model, constraint, problem.controller, post, imp.stance_after, _inner_options(problem))
    except BipedPinError as e:
        return failed(f"the step could not be simulated: {e}", pre, post, impulse)
    # The next impact is checked at the orbit's x^- (margins above): a touchdown counts even when
    # its impact would be invalid (at a fixed point it is the same impact).
    if traj.reason not in (StopReason.COMPLETED, StopReason.INVALID_IMPACT) or len(traj.pre_impact_states) == 0:
        return failed(f"the step failed: {traj.reason.value} ({traj.detail})", pre, post, impulse)
    summary = traj.steps[0]
    nxt = readonly(traj.pre_impact_states[0])
    t, u, grf = np.asarray(traj.t), np.asarray(traj.u), np.asarray(traj.grf)
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(grf))):
        return failed("the controller could not act along the step (singular decoupling)", pre, post, impulse)
    cost = float(simpson(u**4, x=t))
    normal = grf[:, 1]
    min_normal = float(normal.min())
    ratio = np.abs(grf[:, 0]) / np.where(normal > 0.0, normal, math.nan)
    max_ratio = float(np.nanmax(ratio)) if np.all(normal > 0.0) else math.inf
    peak_power = float(np.max(np.abs(traj.power)))
    s = constraint.s(traj.q[:, 1])
    window = (s >= problem.clearance_window[0]) & (s <= problem.clearance_window[1])
    heights = [
        float(model.point_state("swing_foot", q, qd, None, imp.stance_after)[0][1])
        for q, qd in zip(traj.q[window], traj.qd[window], strict=True)
    ]
    min_clear = min(heights) if heights else math.inf
    margins["normal_force"] = min_normal - problem.min_normal_force
    if math.isfinite(max_ratio):
        margins["friction"] = problem.mu - max_ratio
    else:  # F_N <= 0 somewhere: the cone form (mu F_N - |F_T|) / (M g), negative, stays finite
        margins["friction"] = float(np.min(problem.mu * normal - np.abs(grf[:, 0]))) / problem.scales()["normal_force"]
    margins["power"] = math.inf if problem.max_power is None else problem.max_power - peak_power
    margins["clearance"] = min_clear - problem.min_clearance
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


# -- start point --------------------------------------------------------------------------------


def _bernstein(degree: int, s: FloatArray) -> FloatArray:
    k = np.arange(degree + 1)
    return np.array([math.comb(degree, j) for j in k]) * s[:, None] ** k * (1.0 - s[:, None]) ** (degree - k)


def _fit_progress(progress: Sequence[float], degree: int, gap: float) -> tuple[float, ...]:
    """crank_progress of degree ``degree`` closest (least squares in s) to the Bezier ``progress``.

    Exact (degree elevation) when ``degree`` >= the reference degree; the result is clipped to
    strictly increasing values with steps >= ``gap``.
    """
    ref = np.array([0.0, *progress, 1.0])
    s = np.linspace(0.0, 1.0, 201)
    target = _bernstein(ref.size - 1, s) @ ref
    if degree < 2:
        return ()
    basis = _bernstein(degree, s)
    rhs = target - basis[:, -1]  # c_0 = 0, c_M = 1
    inner, *_ = np.linalg.lstsq(basis[:, 1:-1], rhs, rcond=None)
    out = []
    for k, f in enumerate(inner):
        low = gap * (k + 1) if not out else out[-1] + gap
        out.append(float(min(max(f, low), 1.0 - gap * (degree - 1 - k))))
    return tuple(out)


def _zero_dynamics_theta_dot(
    problem: GaitProblem, m_m: float, m_9: float, progress: tuple[float, ...], fallback: float
) -> float:
    """thetadot^- of the zero-dynamics fixed point (eq. (12)) of a gait, clipped into the bounds;
    ``fallback`` when it has none (condition (11) fails) or cannot be evaluated."""
    from .zero_dynamics import zero_dynamics

    theta_dot = fallback
    try:
        constraint = _constraint(problem.double_support(), progress)
        walker, model = _scaled_models(problem, GaitPoint(m_m, m_9, progress, fallback))
        zd = zero_dynamics(model, walker, constraint, walker.other(problem.stance), samples=501)
        if zd.condition_11:
            theta_dot = float(zd.kappa[-1] * zd.sigma2()[-1])
    except (BipedPinError, ValueError, RuntimeError, np.linalg.LinAlgError):
        pass
    return float(np.clip(theta_dot, *problem.theta_dot_bounds))


def default_start(problem: GaitProblem) -> GaitPoint:
    """The start of the default optimisation (from a zero-dynamics scan).

    m_m = 0.44 kg, m_9 = 0.14 kg (clipped into the bounds; the problem's fixed masses if it has
    them), crank_progress fitted to the cubic (0.05, 0.3) at the problem's degree, and
    thetadot^- of the zero-dynamics fixed point of that gait (eq. (12)); -1.9 rad/s clipped into
    the bounds when the zero dynamics has no fixed point or cannot be evaluated.
    """
    if problem.fixed_masses is not None:
        m_m, m_9 = problem.fixed_masses
    else:
        m_m = float(np.clip(_SCAN_START[0], *problem.femur_mass_bounds))
        m_9 = float(np.clip(_SCAN_START[1], *problem.tibia_mass_bounds))
    progress = _fit_progress(_SCAN_START[2], problem.degree, problem.min_progress_gap)
    return GaitPoint(m_m, m_9, progress, _zero_dynamics_theta_dot(problem, m_m, m_9, progress, -1.9))


# -- optimisation -------------------------------------------------------------------------------

#: Scaled margins and residuals handed to SLSQP are clipped to +-this (a failed step reports
#: -inf; SLSQP needs finite numbers).
_CLIP: float = 10.0

#: Largest change of a unit-box variable asked by SLSQP's first (steepest-descent) step.
_FIRST_STEP: float = 0.1

#: Margins that are the variables' own bounds (SLSQP enforces them as bounds, not constraints).
_BOUND_MARGINS: frozenset[str] = frozenset({"femur_mass", "tibia_mass", "theta_dot", "monotonicity"})


def _surface_theta_dot(problem: GaitProblem, point: GaitPoint, post_impact_state: np.ndarray) -> float:
    """theta_dot at theta^+ on the surface with the orbit's post-impact angular momentum sigma_2.

    The orbit starts off the surface (the impact reverses the crank), so a gait file, which
    starts on it, keeps what the motor cannot change at once: sigma_2 about the stance foot
    (its rate -G_2 does not depend on u). Then theta_dot = kappa(theta^+) sigma_2.
    """
    _, model = _scaled_models(problem, point)
    x = np.asarray(post_impact_state, float)
    sigma = model.angular_momentum(x[:2], x[2:], problem.stance)
    constraint = _constraint(problem.double_support(), point.crank_progress)
    h, dh, _ = constraint.evaluate(constraint.theta_plus)
    d = model.terms(np.array([h, constraint.theta_plus]), np.zeros(2), problem.stance)[0].mass_matrix
    return float(sigma / (d[1, 0] * dh + d[1, 1]))


class _Objective:
    """Cached evaluations in the unit-box variables z = (x - lo) / (hi - lo), with gradients."""

    def __init__(self, problem: GaitProblem, cost_scale: float, exact: bool = False) -> None:
        self.problem = problem
        self.exact = exact
        self.lo, self.hi = problem.bounds()
        self.scales = problem.scales()
        self.cost_scale = cost_scale
        self.cache: dict[bytes, Evaluation] = {}
        self.grads: dict[bytes, tuple[FloatArray, FloatArray, FloatArray]] = {}
        self.evaluations = 0
        self.ineq_names = [
            n for n in INEQUALITIES if n not in _BOUND_MARGINS and not (n == "power" and problem.max_power is None)
        ]
        self.n_progress = problem.degree - 1
        self.first_progress = 0 if problem.fixed_masses is not None else 2

    def x(self, z: np.ndarray) -> FloatArray:
        return self.lo + np.clip(z, 0.0, 1.0) * (self.hi - self.lo)

    def z(self, x: np.ndarray) -> FloatArray:
        return (np.asarray(x, float) - self.lo) / (self.hi - self.lo)

    def evaluation(self, z: np.ndarray) -> Evaluation:
        key = np.asarray(z, float).tobytes()
        if key not in self.cache:
            self.evaluations += 1
            self.cache[key] = evaluate(self.problem, self.x(z))
        return self.cache[key]

    def values(self, z: np.ndarray) -> tuple[float, FloatArray, FloatArray]:
        """(scaled cost, scaled equality residuals, scaled inequality margins)."""
        ev = self.evaluation(z)
        cost = ev.cost / self.cost_scale if math.isfinite(ev.cost) else _CLIP * 10.0
        eq = np.array([ev.residuals[n] / self.scales[n] for n in EQUALITIES])
        eq = np.clip(np.nan_to_num(eq, nan=_CLIP), -_CLIP, _CLIP)
        ineq = np.array([ev.margins[n] / self.scales[n] for n in self.ineq_names])
        ineq = np.clip(np.nan_to_num(ineq, nan=-_CLIP), -_CLIP, _CLIP)
        return cost, eq, np.concatenate([ineq, self._gaps(z)])

    def _gaps(self, z: np.ndarray) -> FloatArray:
        """Monotonicity between consecutive free crank_progress values (linear in z)."""
        x = self.x(z)
        f = x[self.first_progress : self.first_progress + self.n_progress]
        return np.diff(f) - self.problem.min_progress_gap

    def _exact_gradients(self, z: np.ndarray) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """(cost, eq, ineq) gradients from :mod:`biped_pin.shooting_gradients`, scaled and clipped
        like :meth:`values`; None where they do not apply (a failed or clipped evaluation)."""
        from .shooting_gradients import OUTPUTS, shooting_gradients

        ev = self.evaluation(z)
        if ev.failure is not None or not math.isfinite(ev.cost):
            return None
        try:
            _, jac = shooting_gradients(self.problem, ev.point)
        except (BipedPinError, ValueError):
            return None
        dxdz = self.hi - self.lo
        rows = {name: jac[OUTPUTS.index(name)] * dxdz for name in OUTPUTS}
        _, eq, ineq = self.values(z)
        g_eq = np.array([rows[n] / self.scales[n] for n in EQUALITIES])
        g_in = np.array([rows[n] / self.scales[n] for n in self.ineq_names])
        n_in = len(self.ineq_names)
        if np.any(np.abs(eq) >= _CLIP) or np.any(np.abs(ineq[:n_in]) >= _CLIP):
            return None  # a clipped value: its derivative is not the formula's
        gaps = np.zeros((max(self.n_progress - 1, 0), z.size))
        for k in range(self.n_progress - 1):
            gaps[k, self.first_progress + k + 1] = dxdz[self.first_progress + k + 1]
            gaps[k, self.first_progress + k] = -dxdz[self.first_progress + k]
        return rows["cost"] / self.cost_scale, g_eq, np.vstack([g_in, gaps]) if gaps.size else g_in

    def gradients(self, z: np.ndarray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Exact gradients (``exact``) where they apply, else forward differences of (cost, eq,
        ineq) with step ``fd_step`` (backward at the upper bound)."""
        z = np.asarray(z, float)
        key = z.tobytes()
        if key not in self.grads and self.exact:
            exact = self._exact_gradients(z)
            if exact is not None:
                self.grads[key] = exact
        if key not in self.grads:
            c0, e0, i0 = self.values(z)
            n = z.size
            gc, ge, gi = np.zeros(n), np.zeros((e0.size, n)), np.zeros((i0.size, n))
            for k in range(n):
                h = self.problem.fd_step if z[k] + self.problem.fd_step <= 1.0 else -self.problem.fd_step
                zk = z.copy()
                zk[k] += h
                c1, e1, i1 = self.values(zk)
                gc[k], ge[:, k], gi[:, k] = (c1 - c0) / h, (e1 - e0) / h, (i1 - i0) / h
            self.grads[key] = (gc, ge, gi)
        return self.grads[key]

    def best(self) -> Evaluation:
        """The cheapest feasible evaluation so far, else the least violating one."""
        evs = list(self.cache.values())
        feasible = [e for e in evs if e.feasible(self.problem) and math.isfinite(e.cost)]
        if feasible:
            return min(feasible, key=lambda e: e.cost)
        return min(evs, key=lambda e: (e.max_violation(self.problem), e.cost if math.isfinite(e.cost) else math.inf))


@dataclass(frozen=True)
class OptimizationResult:
    """Outcome of :func:`optimize` (SI units).

    Attributes:
        problem: The problem solved.
        point: The best point (m_m, m_9, crank_progress, thetadot^-): the cheapest feasible
            evaluation found, else the least violating one.
        evaluation: Its evaluation.
        success: The point satisfies every constraint within the problem's tolerance.
        violations: Violated constraints -> amount in SI units (empty on success).
        message: The optimiser's last message (per start, joined).
        iterations: SLSQP iterations, all starts.
        evaluations: One-step shooting evaluations, all starts.
        wall_time: [s].
        start: The first start point.
        post_impact_state: Start of a step on the optimised orbit, stance ``problem.stance``
            (q_i, q_m, dq_i, dq_m) (4,): pass it to :func:`~biped_pin.simulation.simulate`.
        gait: The optimised gait; its ``initial_theta_dot`` starts on the surface with the
            orbit's post-impact angular momentum about the foot (the orbit's post-impact state
            is off the surface: use ``post_impact_state`` to start exactly on the orbit). None
            when crank_progress is not strictly increasing.
        history: (iteration, scaled cost, max scaled violation) after each SLSQP iteration.
    """

    problem: GaitProblem
    point: GaitPoint
    evaluation: Evaluation
    success: bool
    violations: Mapping[str, float]
    message: str
    iterations: int
    evaluations: int
    wall_time: float
    start: GaitPoint
    post_impact_state: FloatArray
    gait: Gait | None
    history: tuple[tuple[int, float, float], ...] = ()

    def design(self) -> BipedDesign:
        """The problem's design with the optimised femur and tibia masses."""
        masses = replace(self.problem.design.masses, femur=self.point.femur_mass, tibia=self.point.tibia_mass)
        return replace(self.problem.design, masses=masses)

    def active_constraints(self, threshold: float = 1e-4) -> tuple[str, ...]:
        """Inequalities within ``threshold`` (scaled) of their limit and variables at a bound.

        At a successful optimum these (with EQ1 and EQ2) are what limits the gait.
        """
        scales = self.problem.scales()
        names = [
            n
            for n, m in self.evaluation.margins.items()
            if n not in _BOUND_MARGINS and math.isfinite(m) and m / scales[n] <= threshold
        ]
        lo, hi = self.problem.bounds()
        x = self.point.vector(self.problem)
        for name, v, a, b in zip(self.problem.variable_names, x, lo, hi, strict=True):
            if v - a <= threshold * (b - a):
                names.append(f"{name} at its lower bound")
            elif b - v <= threshold * (b - a):
                names.append(f"{name} at its upper bound")
        f = self.point.crank_progress
        names += [
            f"crank_progress[{k + 1}] - crank_progress[{k}] at the gap"
            for k in range(len(f) - 1)
            if f[k + 1] - f[k] - self.problem.min_progress_gap <= threshold
        ]
        return tuple(names)

    def summary(self) -> dict:
        """JSON-able summary."""
        return {
            "success": self.success,
            "active_constraints": list(self.active_constraints()),
            "violations": {k: (v if math.isfinite(v) else None) for k, v in self.violations.items()},
            "message": self.message,
            "iterations": self.iterations,
            "evaluations": self.evaluations,
            "wall_time_s": self.wall_time,
            "evaluation": self.evaluation.as_dict(),
        }


def _random_start(problem: GaitProblem, base: GaitPoint, rng: np.random.Generator, spread: float) -> GaitPoint:
    """``base``'s masses and crank_progress moved by up to ``spread`` of their ranges (ordering
    kept), with the zero-dynamics thetadot^- of the moved gait."""
    lo, hi = problem.bounds()
    x = base.vector(problem) + spread * (hi - lo) * rng.uniform(-1.0, 1.0, lo.size)
    x = np.clip(x, lo, hi)
    i0 = 0 if problem.fixed_masses is not None else 2
    f = np.sort(x[i0 : i0 + problem.degree - 1])
    for k in range(1, f.size):
        f[k] = max(f[k], f[k - 1] + problem.min_progress_gap)
    x[i0 : i0 + f.size] = np.minimum(f, hi[i0 : i0 + f.size])
    moved = GaitPoint.from_vector(problem, x)
    # thetadot^- follows the new masses and shape (a random speed mostly gives a step that fails).
    theta_dot = _zero_dynamics_theta_dot(
        problem, moved.femur_mass, moved.tibia_mass, moved.crank_progress, base.theta_dot_minus
    )
    return replace(moved, theta_dot_minus=theta_dot)


def optimize(
    problem: GaitProblem,
    x0: GaitPoint | Sequence[float] | None = None,
    progress: Callable[[int, dict], None] | None = None,
    max_iter: int = 40,
    starts: int = 1,
    seed: int = 0,
    spread: float = 0.1,
    gradients: str = "exact",
) -> OptimizationResult:
    """Solves eq. (18) with SLSQP (bounds, EQ1/EQ2 equalities, inequality margins).

    Gradients (``gradients="exact"``, the default) are the complex-step sensitivities of the
    one-step shooting (:mod:`biped_pin.shooting_gradients`), with forward differences where
    they do not apply (a failed or clipped evaluation); ``"forward"`` uses forward differences
    throughout (step ``problem.fd_step`` of each variable's range, well above the integration
    noise at ``problem.rtol``).
    The first start is ``x0`` (default :func:`default_start`); further
    ``starts`` move ``x0``'s masses and crank_progress uniformly by up to ``spread`` of their
    ranges (seeded) and take thetadot^- from the moved gait's zero dynamics. The result
    is the cheapest feasible point evaluated in any start, else the least violating one; an
    infeasible request ends with ``success = False`` and the violations listed, never raising.

    Args:
        problem: The problem.
        x0: First start (GaitPoint or decision vector), or None.
        progress: Called as ``progress(iteration, info)`` after every SLSQP iteration with info
            keys start, cost, max_violation, point, evaluations, elapsed_s.
        max_iter: SLSQP iterations per start.
        starts: Number of starts (>= 1).
        seed: Seed of the random starts.
        spread: Half-width of the random starts, fraction of each variable's range.

    Raises:
        OptimizationError: ``x0`` does not fit the problem, or starts/max_iter < 1.
    """
    if starts < 1 or max_iter < 1:
        raise OptimizationError(f"starts and max_iter must be >= 1, got starts={starts}, max_iter={max_iter}")
    if gradients not in ("forward", "exact"):
        raise OptimizationError(f"gradients must be 'forward' or 'exact', got {gradients!r}")
    t_begin = time.perf_counter()
    first = (
        default_start(problem)
        if x0 is None
        else (x0 if isinstance(x0, GaitPoint) else GaitPoint.from_vector(problem, x0))
    )
    if len(first.crank_progress) != problem.degree - 1:
        raise OptimizationError(
            f"x0: degree {problem.degree} needs {problem.degree - 1} crank_progress values, got {first.crank_progress}"
        )
    rng = np.random.default_rng(seed)
    first_eval = evaluate(problem, first)
    cost_scale = first_eval.cost if math.isfinite(first_eval.cost) and first_eval.cost > 0.0 else 1.0
    objective = _Objective(problem, cost_scale, exact=gradients == "exact")
    z_first = np.clip(objective.z(first.vector(problem)), 0.0, 1.0)
    objective.cache[z_first.tobytes()] = first_eval
    objective.evaluations = 1
    if first_eval.failure is None:
        # SLSQP's first step is steepest descent with a unit Hessian: scale J so that it moves at
        # most ~_FIRST_STEP of each variable's range (else it jumps across the box).
        slope = float(np.max(np.abs(objective.gradients(z_first)[0])))
        objective.cost_scale *= max(1.0, slope / _FIRST_STEP)
        objective.grads.clear()
    messages, history = [], []
    total_iter = 0
    for j in range(starts):
        start = first if j == 0 else _random_start(problem, first, rng, spread)
        z0 = np.clip(objective.z(start.vector(problem)), 0.0, 1.0)
        counter = {"k": 0, "offset": total_iter}

        def callback(zk: np.ndarray, j: int = j, counter: dict = counter) -> None:
            counter["k"] += 1
            k = counter["offset"] + counter["k"]
            ev = objective.evaluation(zk)
            viol = ev.max_violation(problem)
            history.append((k, objective.values(zk)[0], viol))
            if progress is not None:
                progress(
                    k,
                    {
                        "start": j,
                        "cost": ev.cost,
                        "max_violation": viol,
                        "point": ev.point.as_dict(),
                        "evaluations": objective.evaluations,
                        "elapsed_s": time.perf_counter() - t_begin,
                    },
                )

        if first_eval.failure_constraint == "walking_rate":
            messages.append(f"start {j}: not run ({first_eval.failure})")
            break
        constraints = [
            {"type": "eq", "fun": lambda z: objective.values(z)[1], "jac": lambda z: objective.gradients(z)[1]},
            {"type": "ineq", "fun": lambda z: objective.values(z)[2], "jac": lambda z: objective.gradients(z)[2]},
        ]
        try:
            sol = minimize(
                lambda z: objective.values(z)[0],
                z0,
                jac=lambda z: objective.gradients(z)[0],
                method="SLSQP",
                bounds=[(0.0, 1.0)] * z0.size,
                constraints=constraints,
                callback=callback,
                options={"maxiter": int(max_iter), "ftol": problem.tolerance},
            )
            messages.append(f"start {j}: {sol.message} ({sol.nit} iterations)")
            objective.evaluation(np.clip(sol.x, 0.0, 1.0))
        except (ValueError, np.linalg.LinAlgError) as e:  # SLSQP gave up on non-finite data
            messages.append(f"start {j}: SLSQP stopped: {e}")
        total_iter += counter["k"]
    best = objective.best()
    violations = best.violations(problem)
    gait = None
    if np.all(np.isfinite(best.post_impact_state)):
        try:
            gait = Gait(
                "optimized",
                problem.step_length,
                best.point.crank_progress,
                problem.controller,
                _surface_theta_dot(problem, best.point, best.post_impact_state),
            )
        except BipedPinError:
            gait = None
    return OptimizationResult(
        problem=problem,
        point=best.point,
        evaluation=best,
        success=not violations,
        violations=MappingProxyType(violations),
        message="; ".join(messages),
        iterations=total_iter,
        evaluations=objective.evaluations,
        wall_time=time.perf_counter() - t_begin,
        start=first,
        post_impact_state=best.post_impact_state,
        gait=gait,
        history=tuple(history),
    )


# -- verification -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Verification:
    """Independent checks of an optimised gait on a freshly built model of ``result.design()``.

    The walker and its table are rebuilt from the optimised design (not rescaled), so the
    mass-scaling route of the optimisation is checked too.

    Attributes:
        walk: ``steps`` steps from the optimum's post-impact state with the contact checks on
            (CG2/CG3 at the problem's mu stop the walk).
        fixed_point: Full-order fixed point of the return map (None when Newton failed).
        fixed_point_error: Why Newton failed (None otherwise).
        orbit: One step from the fixed point, contact checks on (None without a fixed point).
        zero_dynamics: The restricted analysis of the optimised h_d (delta_zero^2, zeta2*).
        shooting_offset: max |z_fixed - z_optimum| of the post-impact section coordinates
            (q_i, dq_i, dq_m): how far the scalar one-step shooting is from the full orbit.
    """

    walk: object
    fixed_point: object | None
    fixed_point_error: str | None
    orbit: object | None
    zero_dynamics: object
    shooting_offset: float

    @property
    def walked(self) -> bool:
        """All steps of the walk completed."""
        return bool(self.walk.completed)

    @property
    def stable(self) -> bool:
        """The fixed point converged and all eigenvalues are inside the unit circle."""
        return self.fixed_point is not None and self.fixed_point.verdict == "stable"


def verify(result: OptimizationResult, steps: int = 3, tol: float = 1e-10) -> Verification:
    """Walks ``steps`` steps from the optimum and finds the full-order fixed point (tolerance ``tol``).

    Raises:
        OptimizationError: the result has no post-impact state (the step failed everywhere).
    """
    from .poincare import PoincareError, ReturnMap, find_fixed_point
    from .zero_dynamics import zero_dynamics

    problem = result.problem
    x0 = np.asarray(result.post_impact_state, float)
    if not np.all(np.isfinite(x0)):
        raise OptimizationError("verify: the result has no post-impact state (its step failed); nothing to verify")
    walker = paper_walker(result.design())
    model = tabulate(walker, samples=problem.samples)
    constraint = _constraint(problem.double_support(), result.point.crank_progress)
    opts = SimulationOptions(steps=int(steps), mu=problem.mu, check_contact=True, rtol=1e-12, atol=1e-12)
    walk = simulate(walker, model, constraint, problem.controller, x0, problem.stance, opts)
    zd = zero_dynamics(model, walker, constraint, problem.stance)
    return_map = ReturnMap(
        walker,
        model,
        constraint,
        problem.controller,
        problem.stance,
        replace(opts, steps=1, sample_dt=0.1),
        float(x0[1]),
    )
    z0 = np.array([x0[0], x0[2], x0[3]])
    fp, error, orbit, offset = None, None, None, math.nan
    try:
        fp = find_fixed_point(return_map, z0, tol=tol)
        if not fp.converged:
            error = f"Newton stopped after {fp.iterations} iterations at residual {fp.residual:.3g}"
        offset = float(np.max(np.abs(np.asarray(fp.z) - z0)))
        orbit = simulate(
            walker, model, constraint, problem.controller, fp.state, problem.stance, replace(opts, steps=1)
        )
    except PoincareError as e:
        error = str(e)
    return Verification(walk, fp, error, orbit, zd, offset)
