"""The push scenarios of :class:`~biped_pin.optimization.problem.GaitProblem`: their range, names and scales.

A scenario is a horizontal impulse along x [N s] at the body (the base origin) right after the
orbit's impact; the step it pushes is a constraint of eq. (18) through three margins each
(:mod:`biped_pin.optimization.scenarios` measures them):

* ``push{k}_friction``: mu - friction_margin - max |F_T/F_N| along the pushed step (CG3);
* ``push{k}_normal_force``: min F_N - the normal-force limit along the pushed step [N] (CG2);
* ``push{k}_cg1``: (m |m| - f^2) / 2 [rad^2/s^2] of the smallest |theta_dot| m along the pushed step
  and the floor f = |theta_dot_bounds[1]| (CG1: theta stays monotonic), continued past a reversal
  by the zero dynamics.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence

from biped_pin.errors import OptimizationError
from biped_pin.ranges import Range

#: Accepted size of a scenario's impulse: a few times the walker's own momentum (the paper's
#: walker, 3.4 kg at 0.49 m/s, carries 1.7 N s; its survivable pushes are below 1 N s).
PUSH_SIZE = Range(0.0, 10.0, "N s", "push scenario impulse |iota|", low_open=True)

#: The margins of one scenario, in order (see the module docstring).
MEASURES: tuple[str, ...] = ("friction", "normal_force", "cg1")


def checked_pushes(value: object) -> tuple[float, ...]:
    """``value`` as a tuple of impulses [N s] (each nonzero, |iota| in :data:`PUSH_SIZE`).

    Raises:
        OptimizationError: not a sequence of numbers, or an impulse outside the range.
    """
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise OptimizationError(f"push_scenarios: must be a tuple of impulses along x in N s, got {value!r}")
    out = []
    for k, p in enumerate(value):
        number = isinstance(p, numbers.Real) and not isinstance(p, bool)
        if not (number and PUSH_SIZE.contains(abs(float(p)))):
            raise OptimizationError(
                f"push_scenarios[{k}]: {p!r}: must be an impulse along x whose size is in {PUSH_SIZE.text()} "
                "(+ forward, - backward)"
            )
        out.append(float(p))
    return tuple(out)


def scenario_names(pushes: Sequence[float]) -> tuple[str, ...]:
    """The margins' names of the scenarios ``pushes`` (three per scenario, :data:`MEASURES`)."""
    return tuple(f"push{k}_{m}" for k in range(len(pushes)) for m in MEASURES)


def scenario_scales(pushes: Sequence[float], weight: float) -> dict[str, float]:
    """Each scenario margin's scale: 1 (friction), the weight M g [N] (normal force), 1 rad^2/s^2 (CG1)."""
    scale = {"friction": 1.0, "normal_force": weight, "cg1": 1.0}
    return {f"push{k}_{m}": scale[m] for k in range(len(pushes)) for m in MEASURES}


__all__ = ["MEASURES", "PUSH_SIZE", "checked_pushes", "scenario_names", "scenario_scales"]
