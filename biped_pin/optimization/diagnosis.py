"""Why no gait exists: the binding constraint with its margin and the nearest feasible request.

Everything in the message is measured: the violations of the best point the optimiser found
(SI amounts), the step times of the design's zero-dynamics periodic gaits
(:func:`~biped_pin.optimization.discovery.scan_family`), how far the continuation in the step
rate got (:mod:`biped_pin.optimization.continuation`; its last feasible stage is the nearest
request when it ran, else the nearest end of the family's range) and the friction the best
point needs. No optimiser's internal message is repeated.
"""

from __future__ import annotations

import math
from typing import Protocol

from biped_pin.optimization.discovery import FamilyMember, FamilyStart
from biped_pin.optimization.problem import GaitProblem
from biped_pin.optimization.solve import OptimizationResult


class MarchOutcome(Protocol):
    """What :func:`explain_infeasible` reads of a
    :class:`~biped_pin.optimization.continuation.Continuation` (a protocol: continuation imports
    this module)."""

    def diagnosis(self) -> str: ...

    def nearest_request(self) -> tuple[float, float, float] | None: ...


#: SI unit of each constraint's residual or margin (for the message).
UNITS: dict[str, str] = {
    "step_time": "s",
    "periodicity": "rad/s",
    "normal_force": "N",
    "friction": "",
    "power": "W",
    "clearance": "m",
    "monotonicity": "",
    "femur_mass": "kg",
    "tibia_mass": "kg",
    "theta_dot": "rad/s",
    "impact_normal_impulse": "N s",
    "impact_friction": "N s",
    "impact_lift_off": "m/s",
}


def binding_constraint(result: OptimizationResult) -> tuple[str, float] | None:
    """The most violated constraint of the best point (scaled) and its SI amount, or None."""
    finite = {k: v for k, v in result.violations.items() if math.isfinite(v)}
    if not finite:
        return None
    scales = result.problem.scales()
    name = max(finite, key=lambda k: finite[k] / scales.get(k, 1.0))
    return name, finite[name]


def needed_mu(result: OptimizationResult) -> float:
    """The friction coefficient the best point needs (stance and impact), NaN when not measured.

    From the margins: stance ``friction`` = (mu - friction_margin) - max |F_T/F_N|; the impact's |f_T| / f_N.
    """
    ev, mu = result.evaluation, result.problem.friction_limit  # the margins are against mu - friction_margin
    ratios = []
    stance = ev.margins.get("friction", math.nan)
    if math.isfinite(stance):
        ratios.append(mu - stance)
    f_t, f_n = ev.impulse
    if math.isfinite(f_t) and math.isfinite(f_n) and f_n > 0.0:
        ratios.append(abs(f_t) / f_n)
    return max(ratios) if ratios else math.nan


def explain_infeasible(
    problem: GaitProblem,
    result: OptimizationResult,
    members: tuple[FamilyMember, ...],
    start: FamilyStart | None = None,
    continued: tuple[MarchOutcome, ...] = (),
) -> str:
    """One line: the request, what binds (with its margin), and the nearest feasible request."""
    request = f"{problem.walking_rate:g} m/s at {problem.steps_per_s:g} steps/s with mu {problem.mu:g}"
    length = problem.step_length
    parts = [f"no feasible gait for {request} (step {length:.3g} m)"]
    binding = binding_constraint(result)
    if binding is not None:
        name, amount = binding
        unit = UNITS.get(name, "")
        parts.append(f"binding constraint {name}, violated by {amount:.3g}{' ' + unit if unit else ''}")
    elif result.evaluation.failure is not None:
        reason = result.evaluation.failure.split(" (")[0].removeprefix("the step failed: ")
        parts.append(f"binding: no step completes ({reason})")
    if start is not None and not start.completes_a_step:
        counted = ", ".join(f"{n} x {r}" for r, n in start.failures.items())
        parts.append(f"the {start.tries} family gaits nearest the step time all fail on the full model: {counted}")
    if members:
        t_lo = min(m.step_time for m in members)
        t_hi = max(m.step_time for m in members)
        f_lo, f_hi = 1.0 / t_hi, 1.0 / t_lo
        parts.append(
            f"this leg's periodic gaits ({len(members)} of its zero-dynamics family) take {t_lo:.3g}-{t_hi:.3g} s "
            f"per step: at {length:.3g} m per step it walks at {f_lo:.3g}-{f_hi:.3g} steps/s, "
            f"{length * f_lo:.3g}-{length * f_hi:.3g} m/s"
        )
    else:
        parts.append("this leg has no periodic zero-dynamics gait at this step length")
    nearest = None
    for run in continued:
        parts.append(run.diagnosis())
        nearest = nearest or run.nearest_request()
    if nearest is not None:
        rate, steps, mu = nearest
        at_mu = f" --mu {mu:.3g}" if mu > problem.mu * (1.0 + 1e-6) else ""
        parts.append(
            f"nearest request to try (a feasible gait there): --rate {rate:.4g} --steps-per-s {steps:.4g}{at_mu}"
        )
    elif members:
        f_near = min(max(problem.steps_per_s, f_lo), f_hi)
        if not math.isclose(f_near, problem.steps_per_s, rel_tol=1e-3):
            parts.append(f"nearest request to try: --rate {length * f_near:.3g} --steps-per-s {f_near:.3g}")
    mu = needed_mu(result)
    if math.isfinite(mu) and mu > problem.mu:
        parts.append(f"friction needs mu >= {mu:.3g} at the best point")
    return "; ".join(parts)
