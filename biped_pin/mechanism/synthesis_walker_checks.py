"""Walker-constrained synthesis: the request's feasibility, the one-line errors, the exact re-check.

:mod:`~biped_pin.mechanism.synthesis_walker` evaluates the requirements on a crank grid inside
the fit; this module checks, before the fit, that the requested step is one some leg within the
bounds could make at all, explains (in one line, naming the quantity and its limit) a fit that
finds no walker, and re-checks the fitted leg exactly with
:func:`~biped_pin.mechanism.walker_requirements.walker_requirements`.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from biped_pin.errors import SynthesisError
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.synthesis_objectives import SynthesisSettings, TibiaProblem
from biped_pin.mechanism.synthesis_walker import WalkerConstraints
from biped_pin.mechanism.walker_requirements import Requirement, walker_requirements


def _walker(settings: SynthesisSettings) -> WalkerConstraints:
    if settings.walker is None:
        raise SynthesisError("settings.walker: no walker constraints to check (set SynthesisSettings.walker)")
    return settings.walker


def longest_possible_step(settings: SynthesisSettings) -> float:
    """An upper bound of any level step a leg within the bounds makes: 4 x max |r_m| [m].

    Both feet hang from the hip B through |r_m| (femur) and |r_9| = |r_m| (tibia), so the two feet
    are at most ``2 |r_m| + 2 |r_m|`` apart.
    """
    return 4.0 * settings.bounds.femur_length[1]


def check_walker_request(settings: SynthesisSettings) -> None:
    """Raises a one-line SynthesisError when no leg within the bounds can reach the step."""
    walker = _walker(settings)
    longest = longest_possible_step(settings)
    if walker.required_reach > longest:
        raise SynthesisError(
            f"walker: the step length {walker.step_length:.4g} m (with the {100 * walker.reach_margin:.3g} % reach "
            f"margin, {walker.required_reach:.4g} m) is longer than any leg within the bounds can make: at most "
            f"4 x the largest femur length {settings.bounds.femur_length[1]:.4g} m = {longest:.4g} m; ask for a "
            "shorter step (walking rate / step rate) or widen bounds.femur_length"
        )


def walker_fit_settings(settings: SynthesisSettings) -> SynthesisSettings:
    """The settings the walker-constrained fit runs with (after :func:`check_walker_request`).

    The body mounting pitch is bounded by +-``walker.max_body_pitch`` unless bounded already, and
    the transmission angle asks ``walker.transmission_margin_deg`` more than the limit checked.
    """
    check_walker_request(settings)
    walker = _walker(settings)
    pitch = settings.body_pitch_bounds or (-walker.max_body_pitch, walker.max_body_pitch)
    transmission = min(settings.min_transmission_deg + walker.transmission_margin_deg, 89.0)
    return replace(settings, body_pitch_bounds=pitch, min_transmission_deg=transmission)


def no_walker_error(problem: TibiaProblem, x: np.ndarray) -> SynthesisError | None:
    """The one-line error of a tibia stage whose least-violating point ``x`` is buildable but no walker.

    Returns None when ``x`` is not buildable (the stage's own message then applies).
    """
    walker = problem.walker
    cols = [np.array([float(v)]) for v in x]
    if walker is None or problem.buildability_violation(*cols)[0] > 0.0:
        return None
    violations = {k: float(v[0]) for k, v in problem.walker_violations(*cols).items()}
    worst = max(violations, key=lambda k: violations[k])
    m = problem.walker_measures(*cols)
    found = bool(np.isfinite(m.clearance[0]))
    if worst == "reach" or not found:
        detail = (
            f"largest level double-support step {m.largest_step[0]:.4g} m < the required "
            f"{walker.required_reach:.4g} m (step {walker.step_length:.4g} m + {100 * walker.reach_margin:.3g} %)"
        )
    elif worst == "clearance":
        detail = (
            f"swing-foot clearance {m.clearance[0]:.4g} m < the required "
            f"{walker.min_clearance + walker.clearance_margin:.4g} m at the {walker.step_length:.4g} m double support"
        )
    else:
        detail = (
            f"body pitch at double support {math.degrees(m.body_pitch[0]):.3g} deg, beyond +-"
            f"{math.degrees(walker.max_body_pitch - walker.pitch_margin):.3g} deg"
        )
    return SynthesisError(
        "no buildable linkage that follows this target is a walker within the bounds: the least-violating leg's "
        f"{detail}; ask for a shorter step, a looser requirement or wider bounds, or fit without the walker "
        "requirements"
    )


def exact_requirements(geometry: LegGeometry, settings: SynthesisSettings) -> tuple[Requirement, ...]:
    """:func:`walker_requirements` of ``geometry`` at the constraints' limits (without the fit's margins)."""
    walker = _walker(settings)
    return walker_requirements(
        geometry,
        walker.step_length,
        min_clearance=walker.min_clearance,
        max_body_pitch=walker.max_body_pitch,
        min_transmission_deg=settings.min_transmission_deg,
        reach_margin=walker.reach_margin,
    )


def check_walker(geometry: LegGeometry, settings: SynthesisSettings) -> tuple[Requirement, ...]:
    """Re-checks the fitted leg exactly; raises a one-line SynthesisError naming a failing requirement."""
    requirements = exact_requirements(geometry, settings)
    failing = [r for r in requirements if not r.holds]
    if failing:
        r = failing[0]
        value = "none" if r.value is None else f"{r.value:.4g}"
        raise SynthesisError(
            f"the fitted leg fails the walker requirement {r.name} = {value} (limit {r.limit:.4g}; {r.note}) although "
            "the fit's crank grid met it; raise walker.samples or the walker margins"
        )
    return requirements
