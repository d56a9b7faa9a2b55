"""Requests against a design's walking envelope: inside it, solved from the envelope's gait; outside it, diagnosed.

:func:`solve_in_envelope` answers a request (a :class:`~biped_pin.optimization.problem.GaitProblem`
of the envelope's design) with :func:`~biped_pin.optimization.find_gait.discover_gait`, started
from the gait of the envelope's certified point nearest the request
(:meth:`~biped_pin.optimization.envelope.Envelope.start_for`), and certifies it on the full-order
map. A request outside the envelope is refused before any solve with the envelope's nearest
boundary point and what fails beyond it.
"""

from __future__ import annotations

from dataclasses import dataclass

from biped_pin import ranges
from biped_pin._checks import door
from biped_pin.errors import EnvelopeError, NoFeasibleGaitError
from biped_pin.optimization.envelope import Envelope, EnvelopePoint
from biped_pin.optimization.find_gait import discover_gait
from biped_pin.optimization.problem import GaitProblem
from biped_pin.optimization.solve import OptimizationResult
from biped_pin.optimization.verify import Verification, verify


@dataclass(frozen=True)
class EnvelopeAnswer:
    """A request solved inside the envelope.

    Attributes:
        result: The optimisation at the request.
        verification: Its full-order check.
        start: The envelope's point whose gait was the start.
    """

    result: OptimizationResult
    verification: Verification
    start: EnvelopePoint | None

    @property
    def certified(self) -> bool:
        """Feasible, walked and stable on the full-order map."""
        return self.result.success and self.verification.walked and self.verification.stable


def outside_message(envelope: Envelope, problem: GaitProblem) -> str:
    """One line: the request is outside the envelope; the nearest boundary point and its limit."""
    request = f"{problem.walking_rate:g} m/s at {problem.steps_per_s:g} steps/s (step {problem.step_length:.3g} m)"
    near = envelope.nearest(problem.walking_rate, problem.steps_per_s)
    if near is None:
        return f"no certified gait anywhere in this design's envelope, so none for {request}"
    beyond = f" (fails at {near.beyond_rate:.3g} steps/s)" if near.beyond_rate == near.beyond_rate else ""
    return (
        f"{request} is outside this design's walking envelope; nearest envelope point: step {near.step_length:.3g} m "
        f"at {near.step_rate:.3g} steps/s ({near.walking_rate:.3g} m/s), limited beyond by {near.limit}{beyond}: "
        f"ask for --rate {near.walking_rate:.3g} --steps-per-s {near.step_rate:.3g}"
    )


@door(envelope=Envelope, problem=GaitProblem, max_iter=ranges.ITERATIONS)
def solve_in_envelope(envelope: Envelope, problem: GaitProblem, max_iter: int = 40) -> EnvelopeAnswer:
    """The gait at ``problem``'s request, from the envelope's nearest certified gait, certified.

    Raises:
        EnvelopeError: ``problem`` is for another design than the envelope's.
        NoFeasibleGaitError: the request is outside the envelope (the message names the nearest
            envelope point and its limiting constraint), or no gait was found inside it.
    """
    if problem.design != envelope.problem.design:
        raise EnvelopeError(
            f"the request is for design {problem.design.name!r}, the envelope for {envelope.problem.design.name!r}; "
            "trace the envelope of the request's design"
        )
    if not envelope.contains(problem.walking_rate, problem.steps_per_s):
        raise NoFeasibleGaitError(outside_message(envelope, problem), None)
    x0 = envelope.start_for(problem)
    start = envelope.nearest_certified(problem.walking_rate, problem.steps_per_s)
    result = discover_gait(problem, max_iter=max_iter, x0=x0, continuation=None)
    return EnvelopeAnswer(result, verify(result), start)
