r"""The robust gait: eq. (18) with margins and push scenarios, then walked at every corner of a stated uncertainty set.

:func:`robust_problem` is the nominal :class:`~biped_pin.optimization.problem.GaitProblem` with the
margins of :data:`ROBUST_MARGINS` and push scenarios (constraints inside SLSQP: each pushed step must
touch down without slipping, loaded and with theta monotonic, :mod:`biped_pin.optimization.scenarios`),
the pushes from the nominal gait's own survivable pushes by :func:`push_scenarios_from`;
:func:`corner_checks` walks a gait at every corner of an
:class:`UncertaintySet` with the plant built from the perturbed design and the computed torque from
the nominal one (model error, :class:`~biped_pin.walking.control.ComputedTorque` ``model=``).

The uncertainty corners are a **check after the optimisation, not a constraint inside SLSQP**: the
margins and the pushed steps are what the optimiser enforces (on the nominal plant); the corners
say whether that was enough.
A corner is *certified* when, on its plant with the nominal controller,

1. the plant's own full-order fixed point exists and its spectral radius is < 1 (a plant with
   model error has an orbit of its own, not the nominal one), and its orbit's largest |F_T/F_N|
   stays below the corner's mu;
2. the walk from the nominal post-impact state x* with the first touchdown at the corner's ground
   height survives ``steps`` steps at the corner's mu and ends within ``return_tol`` of the plant's
   own orbit (:func:`~biped_pin.stability.disturbed_walks.survival` against the walk's previous
   post-impact state).

Only the lowest mu of the set is walked: friction enters the hybrid model only through the slip
check |F_T/F_N| <= mu, so a walk that holds at ``mu_low`` holds at every larger mu.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Any, TypedDict

import numpy as np

from biped_pin import paper
from biped_pin.dynamics.tabulated import tabulate
from biped_pin.errors import BipedPinError, OptimizationError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.model.walker_build import paper_walker
from biped_pin.optimization.problem import GaitProblem
from biped_pin.stability.certificate import analyse_gait
from biped_pin.stability.disturbed_walks import WalkSetting, survival
from biped_pin.walking.control import ComputedTorque
from biped_pin.walking.disturbances import Disturbances
from biped_pin.walking.gait import Gait
from biped_pin.walking.trajectory import SimulationOptions


class RobustMargins(TypedDict):
    """The margins of :func:`robust_problem`, each a :class:`GaitProblem` field of that name."""

    friction_margin: float
    normal_force_margin: float
    impulse_margin: float
    clearance_margin: float


#: The robust preset's margins (see :func:`robust_problem` for why each value).
ROBUST_MARGINS: RobustMargins = {
    "friction_margin": 0.10,
    "normal_force_margin": 0.10,
    "impulse_margin": 0.05,
    "clearance_margin": 0.002,
}


#: The robust preset's push scenarios as factors of the nominal gait's survivable push along +x and -x
#: (:func:`push_scenarios_from`). Measured at the paper's request (0.49 m/s, 2 steps/s, mu 0.65), walked
#: 20 steps: forward, 1.25x buys a walked forward limit of 0.99 N s for the nominal's 0.76 at 3 % more
#: u^4; backward, no gait of the family near the nominal survives much more than the nominal's 0.43 N s
#: (alone at most 0.45 N s, at 2.6x the u^4, the orbit's own |F_T/F_N| at mu and the tibia at its
#: lightest; with the forward scenario, not even the nominal's), so the backward scenario is a guard at
#: 0.9x that keeps the forward push from being bought with the backward one.
PUSH_FACTORS: Mapping[str, float] = MappingProxyType({"push_forward": 1.25, "push_backward": 0.9})


def push_scenarios_from(limits: Mapping[str, tuple[float, float | None]]) -> tuple[float, ...]:
    """The push scenarios [N s] (+ forward, - backward) from the nominal gait's survivable pushes.

    Args:
        limits: ``"push_forward"`` / ``"push_backward"`` -> (largest push survived, smallest found to
            fail or None) [N s], e.g. a robustness certificate's bisection brackets. Each scenario is
            :data:`PUSH_FACTORS` x the bracket's middle (the best estimate of the true limit); a
            direction whose whole range survived, or not given, has none.
    """
    out = []
    for kind, sign in (("push_forward", 1.0), ("push_backward", -1.0)):
        low, high = limits.get(kind, (0.0, None))
        if high is None:
            continue
        middle = 0.5 * (low + high)
        if middle > 0.0:
            out.append(sign * PUSH_FACTORS[kind] * middle)
    return tuple(out)


def robust_problem(problem: GaitProblem, pushes: tuple[float, ...] = ()) -> GaitProblem:
    """``problem`` with the robust preset's margins (:data:`ROBUST_MARGINS`) and the push scenarios
    ``pushes`` [N s] (:func:`push_scenarios_from`; () = margins only).

    Why these values (the uncertainty set of :class:`UncertaintySet`, measured on the certificate
    of the shipped default gait, ``biped-pin robustness``):

    * ``friction_margin`` 0.10: the smallest mu a gait survives is its orbit's largest |F_T/F_N|
      (measured: the default gait peaks at 0.598 and its certificate's smallest mu is 0.598); with
      mu = 0.65 the margin keeps the orbit inside 0.55, the set's lowest mu. Model error moves the
      ratio too (the default gait slips with femur and tibia 6.6 % heavier than its controller
      believes): the margin is also what absorbs that.
    * ``normal_force_margin`` 0.10 of the weight: the stance foot stays loaded when the plant's
      legs are heavier or lighter than the controller's model (CG1/CG2 are what fail first for a
      lighter plant: x0.114 lifts off).
    * ``impulse_margin`` 0.05 of M v: the impact pushes into the floor with some margin, so a
      touchdown a few millimetres lower or higher is still an inelastic impact, not a lift-off.
    * ``clearance_margin`` 2 mm: the swing foot clears a floor 2 mm higher than the stance foot
      (the set's ground +- 2 mm) over the clearance window.

    No power margin: the main job has no power limit (set ``power_margin`` with ``max_power``).
    """
    try:
        return replace(problem, **ROBUST_MARGINS, push_scenarios=pushes)
    except OptimizationError as e:
        raise OptimizationError(f"the robust preset does not fit this problem: {e}") from e


@dataclass(frozen=True)
class UncertaintySet:
    """What a robust gait is checked against (SI units).

    Attributes:
        mass_error: The plant's femur and tibia masses are the design's x (1 +- this); the computed
            torque keeps the nominal design's model [-].
        mu_low: The floor's lowest friction coefficient [-].
        ground: The first touchdown +- this from the stance foot's level [m].
        steps: Steps of a corner's walk.
        return_tol: "Back on the plant's orbit": max |x_K - x_{K-1}| over (q_i, q_m, dq_i, dq_m).
    """

    mass_error: float = 0.10
    mu_low: float = paper.FRICTION_COEFFICIENT - ROBUST_MARGINS["friction_margin"]
    ground: float = 0.002
    steps: int = 20
    return_tol: float = 1e-2

    def __post_init__(self) -> None:
        checks = (
            ("mass_error", 0.0 <= self.mass_error < 1.0, "a fraction in [0, 1)"),
            ("mu_low", 0.0 < self.mu_low, "a friction coefficient > 0"),
            ("ground", 0.0 <= self.ground <= 0.1, "a height in [0, 0.1] m"),
            ("return_tol", 0.0 < self.return_tol, "a distance > 0"),
        )
        for name, ok, what in checks:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and ok):
                raise OptimizationError(f"uncertainty.{name}: must be {what}, got {value!r}")
        if isinstance(self.steps, bool) or not isinstance(self.steps, int) or self.steps < 2:
            raise OptimizationError(f"uncertainty.steps: must be a whole number >= 2, got {self.steps!r}")

    def mass_factors(self) -> tuple[float, ...]:
        """The plant's mass factors walked: 1 - e, 1 + e (just 1 without a mass error)."""
        return (1.0,) if self.mass_error == 0.0 else (1.0 - self.mass_error, 1.0 + self.mass_error)

    def grounds(self) -> tuple[float, ...]:
        """The first touchdown's heights walked [m]: -g, +g (just 0 without a ground error)."""
        return (0.0,) if self.ground == 0.0 else (-self.ground, self.ground)

    def as_dict(self) -> dict[str, Any]:
        """JSON-able (SI units in the key names)."""
        return {
            "femur_tibia_mass_error": self.mass_error,
            "controller_model": "the nominal design (model error)",
            "mu_low": self.mu_low,
            "first_touchdown_height_m": [-self.ground, self.ground],
            "steps": self.steps,
            "return_tol": self.return_tol,
        }


@dataclass(frozen=True)
class CornerCheck:
    """One corner of an :class:`UncertaintySet` walked.

    Attributes:
        mass_factor: Plant femur and tibia masses / the model's [-].
        mu: The floor's friction coefficient [-].
        ground: The first touchdown's height [m].
        spectral_radius: Of the plant's own fixed point (NaN: none found).
        orbit_friction_ratio: Largest |F_T/F_N| on the plant's orbit (NaN: none found).
        survived: The disturbed walk survived (see the module docstring).
        failure: What failed ("" for a certified corner).
    """

    mass_factor: float
    mu: float
    ground: float
    spectral_radius: float
    orbit_friction_ratio: float
    survived: bool
    failure: str

    @property
    def certified(self) -> bool:
        """Both conditions of the module docstring hold."""
        return self.spectral_radius < 1.0 and self.orbit_friction_ratio <= self.mu and self.survived

    def as_dict(self) -> dict[str, Any]:
        """JSON-able (SI units in the key names)."""
        return {
            "mass_factor": self.mass_factor,
            "mu": self.mu,
            "first_touchdown_height_m": self.ground,
            "spectral_radius": self.spectral_radius,
            "orbit_max_friction_ratio": self.orbit_friction_ratio,
            "walk_survived": self.survived,
            "certified": self.certified,
            "failure": self.failure,
        }


def _scaled(design: BipedDesign, factor: float) -> BipedDesign:
    m = design.masses
    return replace(design, masses=replace(m, femur=factor * m.femur, tibia=factor * m.tibia))


def _plant_orbit(plant: BipedDesign, gait: Gait, mu: float) -> tuple[float, float, str]:
    """(spectral radius, orbit's largest |F_T/F_N|, failure) of the plant's own fixed point."""
    try:
        a = analyse_gait(plant, gait, 2, SimulationOptions(mu=mu, check_contact=False))
    except BipedPinError as e:
        return math.nan, math.nan, f"no orbit: {e}"
    fp = a.fixed_point
    if fp is None:
        return math.nan, math.nan, f"no fixed point: {a.fixed_point_error}"
    ratio = a.orbit.steps[0].max_friction_ratio if a.orbit is not None and a.orbit.steps else math.nan
    why = "" if fp.spectral_radius < 1.0 else f"unstable fixed point (spectral radius {fp.spectral_radius:.3g})"
    if not why and not ratio <= mu:
        why = f"the plant's orbit slips (|F_T/F_N| {ratio:.3g} > mu {mu:g})"
    return fp.spectral_radius, ratio, why


def corner_checks(
    design: BipedDesign, gait: Gait, uncertainty: UncertaintySet | None = None, *, threads: int | None = 1
) -> tuple[CornerCheck, ...]:
    """Every corner of ``uncertainty`` walked on ``gait`` (a computed-torque gait on ``design``, the
    nominal design its controller believes in; see the module docstring).

    Raises:
        OptimizationError: the gait's controller is not a computed torque (no model to be wrong), or
            a perturbed design does not assemble (names the mass factor).
    """
    u = uncertainty or UncertaintySet()
    if not isinstance(gait.controller, ComputedTorque):
        raise OptimizationError(
            f"corner checks need a computed-torque gait (its model is the nominal design), got "
            f"{type(gait.controller).__name__}"
        )
    nominal = analyse_gait(design, gait, 2, SimulationOptions(mu=u.mu_low, check_contact=False))
    if nominal.fixed_point is None:
        raise OptimizationError(
            f"{nominal.name} has no fixed point to start the corners from: {nominal.fixed_point_error}"
        )
    x_star = np.asarray(nominal.fixed_point.state, float)
    controller = replace(gait.controller, model=nominal.model)
    out: list[CornerCheck] = []
    for factor in u.mass_factors():
        plant = _scaled(design, factor)
        try:
            model = nominal.model if factor == 1.0 else tabulate(paper_walker(plant))
        except BipedPinError as e:
            raise OptimizationError(f"uncertainty: the plant with masses x{factor:g} cannot be built: {e}") from e
        radius, ratio, orbit_failure = _plant_orbit(plant, replace(gait, controller=controller), u.mu_low)
        opts = replace(nominal.options, steps=u.steps, mu=u.mu_low, check_contact=True, rtol=1e-8, atol=1e-8)
        setting = WalkSetting(model, nominal.constraint, controller, nominal.stance, x_star, opts, threads=threads)
        grounds = u.grounds()
        heights = np.zeros((len(grounds), u.steps))
        heights[:, 0] = grounds
        mu = np.full((len(grounds), u.steps), u.mu_low)
        walked = setting.walk(setting.starts(len(grounds)), Disturbances(mu=mu, ground_height=heights))
        walks = survival(walked, None, u.return_tol, mu)
        for k, g in enumerate(grounds):
            failure = orbit_failure or walks.failure[k]
            out.append(CornerCheck(factor, u.mu_low, g, radius, ratio, bool(walks.survived[k]), failure))
    return tuple(out)


def corners_summary(checks: tuple[CornerCheck, ...]) -> dict[str, Any]:
    """JSON-able: every corner and how many are certified."""
    return {
        "corners": [c.as_dict() for c in checks],
        "certified": sum(c.certified for c in checks),
        "of": len(checks),
        "method": "a check after the optimisation (not a constraint inside SLSQP): the plant's own fixed point "
        "and a disturbed walk at each corner, the computed torque built from the nominal design",
    }


__all__ = [
    "PUSH_FACTORS",
    "ROBUST_MARGINS",
    "CornerCheck",
    "UncertaintySet",
    "corner_checks",
    "corners_summary",
    "push_scenarios_from",
    "robust_problem",
]
