"""Verification of an optimised gait on the full-order map (a walk, the fixed point, its orbit)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from biped_pin import ranges
from biped_pin._checks import NUMBER, door
from biped_pin.dynamics.tabulated import tabulate
from biped_pin.errors import OptimizationError
from biped_pin.optimization.shooting import problem_walker, scaled_models
from biped_pin.optimization.solve import OptimizationResult
from biped_pin.stability.certificate import certify_orbit
from biped_pin.stability.poincare import FixedPoint, ReturnMap
from biped_pin.stability.zero_dynamics import ZeroDynamics, zero_dynamics
from biped_pin.walking.simulation import simulate
from biped_pin.walking.trajectory import SimulationOptions, StopReason, Trajectory
from biped_pin.walking.virtual_constraint import crank_progress_constraint

FloatArray = NDArray[np.float64]

# -- verification -------------------------------------------------------------------------------


#: The one-word limit of a walk's stop (:attr:`Verification.limit`).
_LIMIT_OF_STOP = {
    StopReason.FRICTION: "friction",
    StopReason.NORMAL_FORCE: "normal force",
    StopReason.THETA_NOT_MONOTONIC: "CG1",
    StopReason.INVALID_IMPACT: "invalid impact",
    StopReason.SCUFF: "clearance",
}


@dataclass(frozen=True)
class Verification:
    """Checks of an optimised gait on the full-order map of the model of ``result.design()``.

    The model is the problem's, with its femur and tibia groups rescaled to the optimum's masses
    (exact: the tables are linear in the link inertias); ``verify(..., model_route="fresh")``
    rebuilds the walker and its table from the optimised design instead (the reference route, 14 ms
    more), and the tests check that both give the same verification.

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

    walk: Trajectory
    fixed_point: FixedPoint | None
    fixed_point_error: str | None
    orbit: Trajectory | None
    zero_dynamics: ZeroDynamics
    shooting_offset: float

    @property
    def walked(self) -> bool:
        """All steps of the walk completed."""
        return bool(self.walk.completed)

    @property
    def verdict(self) -> str:
        """``"stable"`` when the fixed point converged, its eigenvalues are inside the unit circle and
        its orbit step walks with the contact checks on; else ``"no fixed point"``, ``"unstable"`` or
        ``"orbit stops"`` (a stable map whose orbit slips, lifts or stops: no walking gait).

        The one-step shooting optimises from a post-impact state on the surface, the orbit starts from
        the map's fixed point: a friction-bound optimum can satisfy mu on the first and not on the second.
        """
        if self.fixed_point is None:
            return "no fixed point"
        if self.fixed_point.verdict != "stable":
            return str(self.fixed_point.verdict)
        if self.orbit is None or not self.orbit.completed:
            return "orbit stops"
        return "stable"

    @property
    def orbit_failure(self) -> str | None:
        """Why the orbit step stopped (its stop reason and detail), None when it walked."""
        if self.orbit is None or self.orbit.completed:
            return None
        return f"{self.orbit.reason.value} ({self.orbit.detail})"

    @property
    def limit(self) -> str:
        """What keeps the gait from being certified, in one word ("" when it is): the contact check
        that stopped the walk or the orbit ("friction", "normal force", "CG1", ...), "instability"
        (an eigenvalue outside the unit circle) or "no fixed point"."""
        for walk in (self.walk, self.orbit):
            if walk is not None and not walk.completed:
                return _LIMIT_OF_STOP.get(walk.reason, walk.reason.name.lower().replace("_", " "))
        if self.fixed_point is None:
            error = self.fixed_point_error or ""
            return "friction" if "CG3" in error else ("normal force" if "CG2" in error else "no fixed point")
        return "" if self.stable else "instability"

    @property
    def stable(self) -> bool:
        """:attr:`verdict` is ``"stable"``."""
        return self.verdict == "stable"


#: Where :func:`verify` takes its model from: the problem's rescaled, or rebuilt from the design.
MODEL_ROUTES = ("scaled", "fresh")


@door(result=OptimizationResult, steps=ranges.STEPS, tol=NUMBER, model_route=str)
def verify(result: OptimizationResult, steps: int = 3, tol: float = 1e-10, model_route: str = "scaled") -> Verification:
    """Walks ``steps`` steps from the optimum and finds the full-order fixed point (tolerance ``tol``).

    ``model_route`` (see :data:`MODEL_ROUTES`): ``"scaled"``, the problem's model with the optimum's
    masses; ``"fresh"``, the walker and its table rebuilt from ``result.design()``.

    Raises:
        OptimizationError: the result has no post-impact state (the step failed everywhere), or an
            unknown ``model_route``.
    """
    if model_route not in MODEL_ROUTES:
        raise OptimizationError(f"verify: model_route must be one of {MODEL_ROUTES}, got {model_route!r}")
    problem = result.problem
    x0 = np.asarray(result.post_impact_state, float)
    if not np.all(np.isfinite(x0)):
        raise OptimizationError("verify: the result has no post-impact state (its step failed); nothing to verify")
    if model_route == "fresh":
        walker = problem_walker(result.design(), problem.rotor_inertia, problem.motor_mass)
        model = tabulate(walker, samples=problem.samples)
    else:
        walker, model = scaled_models(problem, result.point)
    constraint = crank_progress_constraint(problem.double_support(), result.point.crank_progress)
    opts = SimulationOptions(steps=int(steps), mu=problem.mu, check_contact=True, rtol=1e-12, atol=1e-12)
    walk = simulate(walker, model, constraint, problem.controller, x0, problem.stance, opts)
    zd = zero_dynamics(walker, model, constraint, problem.stance)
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
    cert = certify_orbit(return_map, z0, tol=tol, orbit_options=opts)
    fp = cert.fixed_point
    offset = float(np.max(np.abs(np.asarray(fp.z) - z0))) if fp is not None else math.nan
    return Verification(walk, fp, cert.error, cert.orbit, zd, offset)
