"""Find a gait for any request on any buildable design: the one entry point of eq. (18).

:func:`discover_gait` is what ``optimize``, ``reproduce``, the main job's studies and the sweep
call: the reach check (a step longer than the leg's largest level step is refused with the
largest one), SLSQP from the default start, then from the zero-dynamics family
(:mod:`biped_pin.optimization.discovery`) when the first finds nothing, then continuations
(:mod:`biped_pin.optimization.continuation`: the paper's walker morphed into the design, and the
step rate from the family's gaits' own step times to the request), and the measured one-line diagnosis
(:mod:`biped_pin.optimization.diagnosis`) when no gait exists.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

from biped_pin.errors import NoFeasibleGaitError, OptimizationError
from biped_pin.mechanism.composition import upright_step_lengths
from biped_pin.mechanism.design import paper_design
from biped_pin.optimization.continuation import DEFAULT_MARCH, Continuation, MarchSettings, continue_from_family
from biped_pin.optimization.continuation_design import continue_from_design
from biped_pin.optimization.diagnosis import explain_infeasible
from biped_pin.optimization.discovery import family_start, scan_family
from biped_pin.optimization.problem import GaitPoint, GaitProblem
from biped_pin.optimization.solve import OptimizationResult, optimize


def check_reach(problem: GaitProblem) -> None:
    """Raises when the problem's step length is beyond the design's largest level step.

    Raises:
        OptimizationError: names the step, the largest level step and the rate to ask for.
    """
    reach = float(upright_step_lengths(problem.design.geometry).max())
    if problem.step_length > reach:
        raise OptimizationError(
            f"step length {problem.step_length:.4g} m (walking rate / step rate) is beyond this leg's largest "
            f"level step {reach:.4g} m: ask for --rate <= {reach * problem.steps_per_s:.3g} m/s at "
            f"{problem.steps_per_s:g} steps/s, or design longer legs"
        )


def discover_gait(
    problem: GaitProblem,
    progress: Callable[[int, dict[str, Any]], None] | None = None,
    max_iter: int = 40,
    starts: int = 1,
    seed: int = 0,
    x0: GaitPoint | None = None,
    continuation: MarchSettings | None = DEFAULT_MARCH,
) -> OptimizationResult:
    """eq. (18) from ``x0`` (default: the default start), then from the zero-dynamics family's
    member nearest the requested step time, then the continuations
    (:mod:`biped_pin.optimization.continuation`): from the paper's design solved at this request
    morphed into this design, then in the step rate from the family's gaits at their own step
    times (``continuation`` None skips both; no stage gets more than ``max_iter`` iterations).

    Raises:
        OptimizationError: the step is beyond the leg's reach (names the largest level step).
        NoFeasibleGaitError: no feasible gait (the binding constraint with its margin and the
            nearest request, measured by the continuation when it ran); ``best`` is the least
            violating result at the request.
    """
    check_reach(problem)
    result = optimize(problem, x0=x0, progress=progress, max_iter=max_iter, starts=starts, seed=seed)
    if result.success:
        return result
    members = scan_family(problem)
    start = family_start(problem, members)
    if start is not None and start.completes_a_step:
        second = optimize(problem, x0=start.point, progress=progress, max_iter=max_iter, starts=starts, seed=seed)
        if second.success:
            return second
        if second.evaluation.max_violation(problem) < result.evaluation.max_violation(problem):
            result = second
    runs: list[Continuation] = []
    if continuation is not None:
        # no stage gets more SLSQP iterations than a start
        cap = {"max_iter": min(continuation.max_iter, max_iter), "first_iter": min(continuation.first_iter, max_iter)}
        continuation = replace(continuation, **cap)
        morphed = continue_from_design(problem, paper_design(), continuation, progress)
        if morphed is not None and morphed.reached and morphed.result is not None:
            return morphed.result
        stepped = continue_from_family(problem, members, settings=continuation, progress=progress)
        if stepped is not None and stepped.reached and stepped.result is not None:
            return stepped.result
        runs = [run for run in (stepped, morphed) if run is not None]
    raise NoFeasibleGaitError(explain_infeasible(problem, result, members, start, tuple(runs)), result)
