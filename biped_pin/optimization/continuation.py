"""Continuation (homotopy) to the request when no start reaches it directly.

When SLSQP started at the request finds nothing, the request is reached through a sequence of
problems p(lambda), lambda in [0, 1], from one with a known feasible gait (lambda = 0) to the
request (lambda = 1), each solved by SLSQP warm-started from the previous stage's solution with
a small iteration budget. The step in lambda doubles after a success (up to ``max_step``) and
halves after a failure; the march stops at the request, when the step falls below
``min_step``, or after ``max_stages`` solves. Two paths:

- **step rate** (:func:`continue_to_request`, from a gait of the zero-dynamics family,
  :mod:`biped_pin.optimization.discovery`, which is periodic at **its own** step time): the
  step rate moves geometrically from the start's to the requested one at the requested step
  length (walking rate = step length x step rate, so the double support, h_d's end points and
  the reach do not change), and the friction coefficient linearly from what the start needs to
  the requested one::

      f(lambda) = f_0^(1 - lambda) f_req^lambda,  mu(lambda) = (1 - lambda) mu_0 + lambda mu_req.

  The start's step rate is measured by one full-model step from it
  (:func:`~biped_pin.optimization.shooting.evaluate`), mu_0 is the larger of the request's
  and ``friction_margin`` times the friction that step needs (raised once, and the first stage
  solved again, when the first stage's best point needs more). A march that stops short
  measures what the leg can do: "at this step length it walks at <= Y steps/s".
- **design** (:func:`~biped_pin.optimization.continuation_design.continue_from_design`, from
  a known walker, the paper's design solved at the same request): every link length and mass
  (and the IN3 mass bounds) moves linearly from the walker's to the user's design at the fixed
  request.

:meth:`Continuation.diagnosis` says how far a march got and what binds at the least violating
failed stage beyond its last feasible one.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from biped_pin.optimization.diagnosis import UNITS, binding_constraint
from biped_pin.optimization.discovery import FamilyMember
from biped_pin.optimization.evaluation import Evaluation
from biped_pin.optimization.problem import GaitPoint, GaitProblem
from biped_pin.optimization.shooting import evaluate
from biped_pin.optimization.solve import OptimizationResult, optimize


@dataclass(frozen=True)
class Stage:
    """One solved problem of a continuation (SI).

    Attributes:
        fraction: lambda of the stage in [0, 1] (0: the start, 1: the request).
        steps_per_s: Its step rate [1/s].
        mu: Its friction coefficient.
        walking_rate: Its walking rate [m/s].
        success: SLSQP found a feasible gait at the stage.
        max_violation: Largest scaled violation of the stage's best point (0 when feasible).
        iterations: SLSQP iterations spent on the stage.
        wall_time: [s].
    """

    fraction: float
    steps_per_s: float
    mu: float
    walking_rate: float
    success: bool
    max_violation: float
    iterations: int
    wall_time: float


@dataclass(frozen=True)
class Continuation:
    """Outcome of a continuation.

    Attributes:
        problem: The request.
        path: ``"step rate"`` or ``"design"``.
        origin: What the march started from (for the diagnosis).
        start_steps_per_s: The first stage's step rate [1/s] (NaN when the start completes no step).
        stages: Every stage tried, in order (failed ones included).
        reached: The last stage is the request and is feasible.
        result: The optimisation at the request when reached, else the last feasible stage's
            (None when no stage was feasible).
        blocked: The least violating failed stage beyond the last feasible one (what binds
            there), or None.
        wall_time: [s], all stages.
    """

    problem: GaitProblem
    path: str
    origin: str
    start_steps_per_s: float
    stages: tuple[Stage, ...]
    reached: bool
    result: OptimizationResult | None
    blocked: OptimizationResult | None
    wall_time: float

    @property
    def fraction(self) -> float:
        """lambda of the last feasible stage (-1 when none was feasible)."""
        feasible = [s.fraction for s in self.stages if s.success]
        return max(feasible) if feasible else -1.0

    @property
    def reached_steps_per_s(self) -> float:
        """The step rate of the last feasible stage [1/s] (NaN when none was feasible)."""
        return self.result.problem.steps_per_s if self.result is not None else math.nan

    def diagnosis(self) -> str:
        """One clause: where the continuation started, how far it got and what binds beyond."""
        p = self.problem
        if not math.isfinite(self.start_steps_per_s):
            return f"{self.path} continuation not run: {self.origin} completes no full-model step"
        head = f"{self.path} continuation from {self.origin}"
        if self.result is None:
            return f"{head}: no feasible gait even there" + _binding_clause(self.blocked, "")
        if self.reached:
            return f"{head} reached the request in {len(self.stages)} stages"
        if self.path == "design":
            text = f"{head} reached {self.fraction:.0%} of the way to this design's lengths and masses"
            return text + _binding_clause(self.blocked)
        f = self.reached_steps_per_s
        bound = "<=" if p.steps_per_s > self.start_steps_per_s else ">="
        mu = self.result.problem.mu
        at_mu = f" with mu {mu:.3g}" if mu > p.mu * (1.0 + 1e-6) else ""
        text = (
            f"{head} reached {f:.4g} steps/s ({p.step_length * f:.4g} m/s){at_mu}, not {p.steps_per_s:g}: "
            f"at {p.step_length:.3g} m per step this leg walks at {bound} {f:.4g} steps/s{at_mu}"
        )
        return text + _binding_clause(self.blocked)

    def nearest_request(self) -> tuple[float, float, float] | None:
        """(walking rate [m/s], step rate [1/s], mu) of a step-rate march's last feasible stage
        when it stopped short, else None."""
        if self.path != "step rate" or self.result is None or self.reached:
            return None
        p = self.result.problem
        return p.walking_rate, p.steps_per_s, p.mu


@dataclass(frozen=True)
class MarchSettings:
    """Step control of a continuation.

    Attributes:
        max_iter: SLSQP iterations per stage after the first.
        first_iter: SLSQP iterations of the first stage (from a zero-dynamics gait to a
            full-model one: the hardest).
        first_step: First step in lambda.
        max_step: Largest step in lambda.
        min_step: The march stops when a failure halves the step below this.
        max_stages: Largest number of stages solved (the first included).
        polish_below: A failed stage whose largest scaled violation is below this is solved
            once more from its best point (the budget ran out close to a gait) before the step
            is halved.
    """

    max_iter: int = 8
    first_iter: int = 24
    first_step: float = 0.25
    max_step: float = 0.5
    min_step: float = 1.0 / 16.0
    max_stages: int = 12
    polish_below: float = 0.02


#: The step control the continuations use by default.
DEFAULT_MARCH = MarchSettings()


def _stage_record(fraction: float, res: OptimizationResult) -> Stage:
    p = res.problem
    violation = res.evaluation.max_violation(p)
    return Stage(fraction, p.steps_per_s, p.mu, p.walking_rate, res.success, violation, res.iterations, res.wall_time)


def _violation(res: OptimizationResult) -> float:
    return res.evaluation.max_violation(res.problem)


def solve_stage(
    problem: GaitProblem,
    x0: GaitPoint,
    max_iter: int,
    settings: MarchSettings,
    progress: Callable[[int, dict[str, Any]], None] | None,
) -> OptimizationResult:
    """SLSQP from ``x0``; once more from its best point when it stopped close to a gait."""
    res = optimize(problem, x0=x0, max_iter=max_iter, progress=progress)
    if not res.success and _violation(res) < settings.polish_below:
        again = optimize(problem, x0=res.point, max_iter=max_iter, progress=progress)
        if again.success or _violation(again) < _violation(res):
            res = replace(
                again, iterations=res.iterations + again.iterations, wall_time=res.wall_time + again.wall_time
            )
    return res


def march(
    first: OptimizationResult,
    stage_of: Callable[[float], GaitProblem | None],
    settings: MarchSettings,
    progress: Callable[[int, dict[str, Any]], None] | None,
) -> tuple[list[Stage], OptimizationResult | None, OptimizationResult | None, bool]:
    """From the solved first stage ``first`` to lambda = 1: (stages, last feasible, blocked, reached).

    The march of every continuation (step control in ``settings``, module docstring).

    ``stage_of(lambda)`` is the stage's problem (None: it cannot be built, a failed stage).
    """
    stages = [_stage_record(0.0, first)]
    if not first.success:
        return stages, None, first, False
    last, blocked = first, None
    done, step = 0.0, settings.first_step
    while done < 1.0 and len(stages) < settings.max_stages:
        target = min(1.0, done + step)
        stage = stage_of(target)
        res = None
        if stage is not None:
            res = solve_stage(stage, last.point, settings.max_iter, settings, progress)
            stages.append(_stage_record(target, res))
        if res is not None and res.success:
            last, done, blocked = res, target, None
            step = min(2.0 * step, settings.max_step)
            continue
        if res is not None and (blocked is None or _violation(res) < _violation(blocked)):
            blocked = res
        step = (target - done) / 2.0  # the tried step, halved (it was clipped at the request)
        if step < settings.min_step:
            break
    reached = done >= 1.0
    return stages, last, None if reached else blocked, reached


def _binding_clause(result: OptimizationResult | None, where: str = "beyond it ") -> str:
    if result is None:
        return ""
    binding = binding_constraint(result)
    if binding is None:
        return ""
    name, amount = binding
    unit = UNITS.get(name, "")
    return f" ({where}{name} binds, by {amount:.3g}{' ' + unit if unit else ''})"


def stage_problem(problem: GaitProblem, steps_per_s: float, mu: float | None = None) -> GaitProblem:
    """``problem`` at ``steps_per_s`` (and ``mu``) with its step length kept (the walking rate follows)."""
    mu = problem.mu if mu is None else mu
    if math.isclose(steps_per_s, problem.steps_per_s, rel_tol=1e-12) and mu == problem.mu:
        return problem
    return replace(problem, steps_per_s=steps_per_s, walking_rate=problem.step_length * steps_per_s, mu=mu)


def friction_needed(evaluation: Evaluation) -> float:
    """The friction coefficient a completed step needs: max |F_T/F_N| in stance and |f_T|/f_N
    of the impact (NaN when not measured)."""
    ratios = [evaluation.max_friction_ratio]
    f_t, f_n = evaluation.impulse
    if math.isfinite(f_t) and math.isfinite(f_n) and f_n > 0.0:
        ratios.append(abs(f_t) / f_n)
    finite = [r for r in ratios if math.isfinite(r)]
    return max(finite) if finite else math.nan


def _start_mu(mu: float, needed: float, margin: float, largest: float) -> float:
    """The first stage's mu: ``mu``, raised to ``margin`` x ``needed`` (at most ``largest``)."""
    return min(max(mu, margin * needed), max(largest, mu)) if math.isfinite(needed) else mu


def anchors(
    problem: GaitProblem, members: tuple[FamilyMember, ...], count: int = 3, tries: int = 12
) -> list[GaitPoint]:
    """The ``count`` best starts of a continuation among the ``tries`` members nearest the
    requested step time: those whose full-model step, at its own step time, violates the
    problem's constraints least (EQ1's step time left out: the first stage matches it)."""
    ranked = sorted(members, key=lambda m: abs(math.log(m.step_time * problem.steps_per_s)))[:tries]
    scored: list[tuple[float, GaitPoint]] = []
    for m in ranked:
        theta_dot = float(np.clip(m.theta_dot_minus, *problem.theta_dot_bounds))
        point = GaitPoint(m.femur_mass, m.tibia_mass, m.crank_progress, theta_dot)
        ev = evaluate(problem, point)
        if ev.failure is not None or not (math.isfinite(ev.step_time) and ev.step_time > 0.0):
            continue
        own = stage_problem(problem, 1.0 / ev.step_time)
        scales = own.scales()
        worst = abs(ev.residuals["periodicity"]) / scales["periodicity"]
        worst = max([worst] + [-v / scales[n] for n, v in ev.margins.items() if math.isfinite(v)])
        scored.append((worst if math.isfinite(worst) else math.inf, point))
    scored.sort(key=lambda sp: sp[0])
    return [p for _, p in scored[:count]]


def continue_to_request(
    problem: GaitProblem,
    start: GaitPoint,
    settings: MarchSettings = DEFAULT_MARCH,
    friction_margin: float = 1.1,
    max_mu: float = 1.5,
    progress: Callable[[int, dict[str, Any]], None] | None = None,
) -> Continuation:
    """The step-rate continuation from ``start`` at its own step rate to ``problem``'s (module docstring).

    Args:
        problem: The request.
        start: A point whose full-model step completes (e.g. a family member's).
        settings: Step control.
        friction_margin: mu_0 is this times the friction the start's step needs (when above
            the request's).
        max_mu: Largest mu_0.
        progress: Passed to :func:`~biped_pin.optimization.solve.optimize` at every stage.
    """
    t_begin = time.perf_counter()
    origin = "the start's own step rate"
    first = evaluate(problem, start)
    step_time = first.step_time if first.failure is None else math.nan
    if not (math.isfinite(step_time) and step_time > 0.0):
        return Continuation(
            problem=problem,
            path="step rate",
            origin=origin,
            start_steps_per_s=math.nan,
            stages=(),
            reached=False,
            result=None,
            blocked=None,
            wall_time=time.perf_counter() - t_begin,
        )
    f0, f1 = 1.0 / step_time, problem.steps_per_s
    mu0 = _start_mu(problem.mu, friction_needed(first), friction_margin, max_mu)

    def stage_of(fraction: float) -> GaitProblem:
        if fraction >= 1.0:
            return problem
        f = math.exp((1.0 - fraction) * math.log(f0) + fraction * math.log(f1))
        return stage_problem(problem, f, (1.0 - fraction) * mu0 + fraction * problem.mu)

    res0 = solve_stage(stage_of(0.0), start, settings.first_iter, settings, progress)
    raised = _start_mu(mu0, friction_needed(res0.evaluation), friction_margin, max_mu)
    if not res0.success and raised > mu0:  # the first stage's optimum slips: once more with its friction
        mu0 = raised
        res0 = solve_stage(stage_of(0.0), res0.point, settings.first_iter, settings, progress)
    origin = f"the start's own {f0:.3g} steps/s" + (f" and mu {mu0:.3g}" if mu0 > problem.mu * (1.0 + 1e-6) else "")
    stages, last, blocked, reached = march(res0, stage_of, settings, progress)
    return Continuation(
        problem=problem,
        path="step rate",
        origin=origin,
        start_steps_per_s=f0,
        stages=tuple(stages),
        reached=reached,
        result=last,
        blocked=blocked,
        wall_time=time.perf_counter() - t_begin,
    )


def continue_from_family(
    problem: GaitProblem,
    members: tuple[FamilyMember, ...],
    count: int = 3,
    settings: MarchSettings = DEFAULT_MARCH,
    progress: Callable[[int, dict[str, Any]], None] | None = None,
) -> Continuation | None:
    """:func:`continue_to_request` from each of the family's :func:`anchors` until one reaches
    the request; the one that got furthest (None without a usable member)."""
    best: Continuation | None = None
    for point in anchors(problem, members, count):
        run = continue_to_request(problem, point, settings, progress=progress)
        if best is None or run.fraction > best.fraction:
            best = run
        if run.reached:
            break
    return best
