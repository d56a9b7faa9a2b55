"""SLSQP on the one-step shooting problem of eq. (18): scaled variables, cached gradients, restarts."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

from biped_pin import ranges
from biped_pin._checks import NUMBER, door
from biped_pin.errors import BipedPinError, OptimizationError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.optimization.evaluation import Evaluation
from biped_pin.optimization.objective import _BOUND_MARGINS, _Objective
from biped_pin.optimization.problem import GaitPoint, GaitProblem
from biped_pin.optimization.shooting import evaluate, scaled_models
from biped_pin.optimization.start import default_start, zero_dynamics_theta_dot
from biped_pin.stability.zero_dynamics import kappa
from biped_pin.walking.gait import Gait
from biped_pin.walking.virtual_constraint import crank_progress_constraint

FloatArray = NDArray[np.float64]

# -- optimisation -------------------------------------------------------------------------------

#: Largest change of a unit-box variable asked by SLSQP's first (steepest-descent) step.
_FIRST_STEP: float = 0.1


def _surface_theta_dot(problem: GaitProblem, point: GaitPoint, post_impact_state: np.ndarray) -> float:
    """theta_dot at theta^+ on the surface with the orbit's post-impact angular momentum sigma_2.

    The orbit starts off the surface (the impact reverses the crank), so a gait file, which
    starts on it, keeps what the motor cannot change at once: sigma_2 about the stance foot
    (its rate -G_2 does not depend on u). Then theta_dot = kappa(theta^+) sigma_2.
    """
    _, model = scaled_models(problem, point)
    x = np.asarray(post_impact_state, float)
    sigma = model.angular_momentum(x[:2], x[2:], problem.stance)
    constraint = crank_progress_constraint(problem.double_support(), point.crank_progress)
    return kappa(model, constraint, constraint.theta_plus, problem.stance) * float(sigma)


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
            (q_i, q_m, dq_i, dq_m) (4,): pass it to :func:`~biped_pin.walking.simulation.simulate`.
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

    def summary(self) -> dict[str, Any]:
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
    theta_dot = zero_dynamics_theta_dot(
        problem, moved.femur_mass, moved.tibia_mass, moved.crank_progress, base.theta_dot_minus
    )
    return replace(moved, theta_dot_minus=theta_dot)


def _first_point(problem: GaitProblem, x0: GaitPoint | Sequence[float] | None) -> GaitPoint:
    """The first start: ``x0`` (a point or a decision vector) or :func:`default_start`; a problem's
    fixed masses replace the start's own."""
    if x0 is None:
        first = default_start(problem)
    else:
        first = x0 if isinstance(x0, GaitPoint) else GaitPoint.from_vector(problem, x0)
    if problem.fixed_masses is not None and (first.femur_mass, first.tibia_mass) != problem.fixed_masses:
        # The problem holds the masses: a start's own masses (e.g. a neighbour's optimum) would
        # otherwise be evaluated and reported while the decision vector ignores them.
        first = replace(first, femur_mass=problem.fixed_masses[0], tibia_mass=problem.fixed_masses[1])
    if len(first.crank_progress) != problem.degree - 1:
        raise OptimizationError(
            f"x0: degree {problem.degree} needs {problem.degree - 1} crank_progress values, got {first.crank_progress}"
        )
    return first


def _scaled_objective(problem: GaitProblem, first: GaitPoint, exact: bool) -> tuple[_Objective, Evaluation]:
    """The objective with its cost scaled at the first start, and that start's evaluation."""
    first_eval = evaluate(problem, first)
    cost_scale = first_eval.cost if math.isfinite(first_eval.cost) and first_eval.cost > 0.0 else 1.0
    objective = _Objective(problem, cost_scale, exact=exact)
    z_first = np.clip(objective.z(first.vector(problem)), 0.0, 1.0)
    objective.cache[z_first.tobytes()] = first_eval
    objective.evaluations = 1
    if first_eval.failure is None:
        # SLSQP's first step is steepest descent with a unit Hessian: scale J so that it moves at
        # most ~_FIRST_STEP of each variable's range (else it jumps across the box).
        slope = float(np.max(np.abs(objective.gradients(z_first)[0])))
        objective.cost_scale *= max(1.0, slope / _FIRST_STEP)
        objective.grads.clear()  # scaled by the old cost_scale; the shooting Jacobian itself stays cached
    return objective, first_eval


def _slsqp(objective: _Objective, z0: np.ndarray, max_iter: int, callback: Callable[[np.ndarray], None]) -> str:
    """One SLSQP run from ``z0`` in the unit box; its message (the evaluations stay cached)."""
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
            options={"maxiter": int(max_iter), "ftol": objective.problem.tolerance},
        )
    except (ValueError, np.linalg.LinAlgError) as e:  # SLSQP gave up on non-finite data
        return f"SLSQP stopped: {e}"
    objective.evaluation(np.clip(sol.x, 0.0, 1.0))
    return f"{sol.message} ({sol.nit} iterations)"


def _gait_of(problem: GaitProblem, best: Evaluation) -> Gait | None:
    """The gait file of the optimum: its h_d, the controller and the surface theta_dot (None if none)."""
    if not np.all(np.isfinite(best.post_impact_state)):
        return None
    try:
        return Gait(
            "optimized",
            problem.step_length,
            best.point.crank_progress,
            problem.controller,
            _surface_theta_dot(problem, best.point, best.post_impact_state),
        )
    except BipedPinError:
        return None


def _iteration_callback(
    problem: GaitProblem,
    objective: _Objective,
    history: list[tuple[int, float, float]],
    progress: Callable[[int, dict[str, Any]], None] | None,
    j: int,
    counter: dict[str, int],
    t_begin: float,
) -> Callable[[np.ndarray], None]:
    """The SLSQP callback of start ``j``: counts iterations, records history, reports progress."""

    def callback(zk: np.ndarray) -> None:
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

    return callback


@door(
    problem=GaitProblem,
    progress=(Callable, None),
    max_iter=ranges.ITERATIONS,
    starts=ranges.STARTS,
    seed=ranges.SEED,
    spread=NUMBER,
    gradients=str,
)
def optimize(
    problem: GaitProblem,
    x0: GaitPoint | Sequence[float] | None = None,
    progress: Callable[[int, dict[str, Any]], None] | None = None,
    max_iter: int = 40,
    starts: int = 1,
    seed: int = 0,
    spread: float = 0.1,
    gradients: str = "exact",
) -> OptimizationResult:
    """Solves eq. (18) with SLSQP (bounds, EQ1/EQ2 equalities, inequality margins).

    Gradients (``gradients="exact"``, the default) are the complex-step sensitivities of the
    one-step shooting (:mod:`biped_pin.optimization.shooting_gradients`), with forward differences
    where they do not apply (a failed or clipped evaluation); ``"forward"`` uses forward
    differences throughout (step ``problem.fd_step`` of each variable's range, well above the
    integration noise at ``problem.rtol``). The first start is ``x0`` (default :func:`default_start`); further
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
        gradients: "exact" (complex step, default) or "forward" (forward differences).

    Raises:
        OptimizationError: ``x0`` does not fit the problem, or starts/max_iter < 1.
    """
    if starts < 1 or max_iter < 1:
        raise OptimizationError(f"starts and max_iter must be >= 1, got starts={starts}, max_iter={max_iter}")
    if gradients not in ("forward", "exact"):
        raise OptimizationError(f"gradients must be 'forward' or 'exact', got {gradients!r}")
    t_begin = time.perf_counter()
    first = _first_point(problem, x0)
    rng = np.random.default_rng(seed)
    objective, first_eval = _scaled_objective(problem, first, gradients == "exact")
    messages: list[str] = []
    history: list[tuple[int, float, float]] = []
    total_iter = 0
    for j in range(starts):
        start = first if j == 0 else _random_start(problem, first, rng, spread)
        z0 = np.clip(objective.z(start.vector(problem)), 0.0, 1.0)
        counter = {"k": 0, "offset": total_iter}
        callback = _iteration_callback(problem, objective, history, progress, j, counter, t_begin)
        if first_eval.failure_constraint == "walking_rate":
            messages.append(f"start {j}: not run ({first_eval.failure})")
            break
        messages.append(f"start {j}: " + _slsqp(objective, z0, max_iter, callback))
        total_iter += counter["k"]
    best = objective.best()
    violations = best.violations(problem)
    gait = _gait_of(problem, best)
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
