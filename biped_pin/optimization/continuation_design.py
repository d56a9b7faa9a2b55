"""The design continuation: a known walker morphed into the user's design at a fixed request.

The paper's design solved at the request (from its default start) is the first stage; every
link length, alpha_mech and link mass, and the IN3 mass bounds, then move linearly in lambda
from the walker's to the user's design, each stage solved warm-started from the previous one by
the march of :mod:`biped_pin.optimization.continuation` (same step control and diagnosis). A
morph needs the two designs on the same assembly branches and without explicit inertials;
a stage whose morph does not assemble counts as a failed stage.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import fields, replace
from typing import Any

from biped_pin.errors import BipedPinError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.optimization.continuation import DEFAULT_MARCH, Continuation, MarchSettings, march, solve_stage
from biped_pin.optimization.discovery import density_mass_bounds
from biped_pin.optimization.problem import GaitProblem
from biped_pin.optimization.start import default_start


def morph_design(reference: BipedDesign, target: BipedDesign, fraction: float) -> BipedDesign | None:
    """The design a ``fraction`` of the way from ``reference`` to ``target``: every link length,
    alpha_mech and link mass linear in ``fraction`` (``target``'s name, branches and gravity);
    None when the two cannot be joined (other assembly branches, explicit inertials) or the
    morph does not assemble."""
    g0, g1 = reference.geometry, target.geometry
    if (g0.femur_branch, g0.tibia_branch) != (g1.femur_branch, g1.tibia_branch):
        return None
    if reference.inertials is not None or target.inertials is not None:
        return None

    def lerp(a: object, b: object, names: list[str]) -> dict[str, Any]:
        return {n: (1.0 - fraction) * getattr(a, n) + fraction * getattr(b, n) for n in names}

    lengths = [f.name for f in fields(g1) if f.name not in ("femur_branch", "tibia_branch")]
    masses = [f.name for f in fields(target.masses)]
    try:
        return replace(
            target,
            geometry=replace(g1, **lerp(g0, g1, lengths)),
            masses=replace(target.masses, **lerp(reference.masses, target.masses, masses)),
        )
    except BipedPinError:
        return None


def continue_from_design(
    problem: GaitProblem,
    reference: BipedDesign,
    settings: MarchSettings = DEFAULT_MARCH,
    progress: Callable[[int, dict[str, Any]], None] | None = None,
    name: str = "the paper's design",
) -> Continuation | None:
    """The design continuation from ``reference`` solved at ``problem``'s request to
    ``problem``'s design (module docstring); None when the designs cannot be joined or are the
    same. The reference starts from the default start with its own density mass bounds."""
    if reference == problem.design or morph_design(reference, problem.design, 0.5) is None:
        return None
    t_begin = time.perf_counter()
    ref_bounds = density_mass_bounds(reference)
    target_bounds = (problem.femur_mass_bounds, problem.tibia_mass_bounds)

    def stage_of(fraction: float) -> GaitProblem | None:
        if fraction >= 1.0:
            return problem
        design = morph_design(reference, problem.design, fraction)
        if design is None:
            return None
        (f0, f1), (t0, t1) = ref_bounds, target_bounds
        femur = ((1.0 - fraction) * f0[0] + fraction * f1[0], (1.0 - fraction) * f0[1] + fraction * f1[1])
        tibia = ((1.0 - fraction) * t0[0] + fraction * t1[0], (1.0 - fraction) * t0[1] + fraction * t1[1])
        try:
            return replace(problem, design=design, femur_mass_bounds=femur, tibia_mass_bounds=tibia)
        except BipedPinError:
            return None

    first = stage_of(0.0)
    assert first is not None  # the reference itself
    origin = f"{name} walking at this request"
    try:
        res0 = solve_stage(first, default_start(first), settings.first_iter, settings, progress)
    except BipedPinError:
        return None
    stages, last, blocked, reached = march(res0, stage_of, settings, progress)
    f0 = problem.steps_per_s
    return Continuation(
        problem=problem,
        path="design",
        origin=origin,
        start_steps_per_s=f0,
        stages=tuple(stages),
        reached=reached,
        result=last,
        blocked=blocked,
        wall_time=time.perf_counter() - t_begin,
    )
