"""A population of designs through the whole chain: each ends certified or diagnosed.

The population (seeded): the paper's link lengths each perturbed uniformly by up to +-15 %
(masses scaled to the lengths, :func:`~biped_pin.mechanism.walker_requirements.length_scaled_masses`),
and legs synthesised (fast settings, the walker-constrained fit at the request's step) from
three targets: Winter's 2009 human stride, the paper linkage's own motion, and Winter's stride
with the knee flexion scaled by 0.8 about its mean (a stiffer-kneed stride; derived here,
provenance in its ``source``). Each design goes through :func:`~biped_pin.app.main_job.solve_gait` and
:func:`~biped_pin.optimization.verify.verify`: **certified** when the full-order fixed point is
stable, else **diagnosed** with the one-line reason (the binding constraint of
:mod:`biped_pin.optimization.diagnosis`, an unbuildable design, or the verification's verdict).

The request is the settings' (the paper's 0.49 m/s at 2 steps/s), except for a leg whose
largest level step is shorter than the requested step: a designer of that leg asks for a step
it can make, so (with ``fit_reach``) the request keeps the step rate and takes the step that is
the same fraction of this leg's largest level step as the paper's request is of the paper
leg's (0.245 / 0.2565 m); the outcome's ``request`` says which was asked.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from biped_pin import paper
from biped_pin.app.main_job import MainJobSettings, solve_gait
from biped_pin.errors import BipedPinError
from biped_pin.mechanism.composition import upright_step_lengths
from biped_pin.mechanism.design import BipedDesign, paper_geometry, paper_masses
from biped_pin.mechanism.synthesis import synthesize
from biped_pin.mechanism.synthesis_objectives import SynthesisSettings, generated_angles
from biped_pin.mechanism.synthesis_walker import WalkerConstraints
from biped_pin.mechanism.target_gait import TargetGait
from biped_pin.mechanism.target_gait_csv import winter_target
from biped_pin.mechanism.walker_requirements import length_scaled_masses
from biped_pin.optimization.verify import verify

#: Link lengths of the paper's leg that the population perturbs (r_b stays the body's 0.08 m).
PERTURBED_LENGTHS: tuple[str, ...] = (
    "crank_length",
    "crank_arm_length",
    "femur_coupler_length",
    "femur_lever_length",
    "femur_length",
    "tibia_coupler_length",
    "tibia_lever_length",
    "tibia_length",
)


@dataclass(frozen=True)
class Outcome:
    """How one design of the population ended (SI)."""

    name: str
    provenance: str
    status: str  # "certified" or "diagnosed"
    binding: str  # the binding constraint or the kind of diagnosis ("" when certified)
    message: str
    wall_time: float
    request: str = ""  # what was asked ("0.49 m/s at 2 steps/s", "adapted: ..." for a short leg)


def fitted_request(design: BipedDesign, settings: MainJobSettings) -> tuple[MainJobSettings, str]:
    """``settings`` with a step inside ``design``'s reach when the requested one is beyond it.

    The step becomes the fraction of the leg's largest level step that the paper's request
    takes of the paper leg's; the step rate is kept. Returns the settings and a description.
    """
    asked = f"{settings.walking_rate:.4g} m/s at {settings.steps_per_s:g} steps/s"
    reach = float(upright_step_lengths(design.geometry).max())
    step = settings.walking_rate / settings.steps_per_s
    if step <= reach:
        return settings, asked
    paper_step = paper.REFERENCE["walking_rate_mps"] / paper.REFERENCE["steps_per_s"]
    fraction = paper_step / float(upright_step_lengths(paper_geometry()).max())
    rate = fraction * reach * settings.steps_per_s
    fitted = replace(settings, walking_rate=rate)
    return fitted, (
        f"adapted: {rate:.4g} m/s at {settings.steps_per_s:g} steps/s (step {fraction * reach:.4g} m = "
        f"{fraction:.3g} x this leg's largest level step {reach:.4g} m; {asked} asked a step beyond it)"
    )


def perturbed_designs(count: int, seed: int = 0, spread: float = 0.15) -> list[tuple[str, str, BipedDesign | str]]:
    """``count`` paper legs with every length of PERTURBED_LENGTHS times U(1 - spread, 1 + spread).

    Returns (name, provenance, design or the one-line reason it cannot be built).
    """
    rng = np.random.default_rng(seed)
    ref = paper_geometry()
    out: list[tuple[str, str, BipedDesign | str]] = []
    for k in range(count):
        factors = rng.uniform(1.0 - spread, 1.0 + spread, len(PERTURBED_LENGTHS))
        changes = {n: getattr(ref, n) * float(f) for n, f in zip(PERTURBED_LENGTHS, factors, strict=True)}
        provenance = f"paper lengths x U(1 -+ {spread:g}), seed {seed}, #{k}"
        try:
            geometry = replace(ref, **changes)
            design = BipedDesign(geometry, length_scaled_masses(geometry, ref, paper_masses()), name=f"perturbed_{k}")
        except BipedPinError as e:
            out.append((f"perturbed_{k}", provenance, str(e)))
            continue
        out.append((f"perturbed_{k}", provenance, design))
    return out


def stiff_knee_target(scale: float = 0.8) -> TargetGait:
    """Winter's stride with the knee flexion (tibia - femur) scaled by ``scale`` about its mean."""
    w = winter_target()
    knee = w.tibia - w.femur
    tibia = w.femur + knee.mean() + scale * (knee - knee.mean())
    return TargetGait(w.phase, w.femur, tibia, source=f"Winter 2009 stride, knee flexion x {scale:g} about its mean")


def paper_motion_target(n: int = 200) -> TargetGait:
    """The paper linkage's own femur and tibia motion (phi0 = 2.5 rad, body level)."""
    phase = np.arange(n) / n
    femur, tibia = generated_angles(paper_geometry(), 2.5, 0.0, phase)
    return TargetGait(phase, femur, tibia, source="the paper linkage's own motion (phi0 = 2.5 rad, body level)")


def synthesized_designs(
    targets: list[TargetGait],
    seed: int = 0,
    max_body_pitch: float = math.radians(15.0),
    step_length: float | None = None,
) -> list[tuple[str, str, BipedDesign | str]]:
    """A leg per target (fast synthesis, body pitch bounded), masses scaled to its lengths.

    With ``step_length`` [m] the fit is the walker-constrained one (``synth --require-walker``:
    reach, clearance, body pitch and transmission as constraints,
    :class:`~biped_pin.mechanism.synthesis_walker.WalkerConstraints`), as a designer asks it for a
    leg that walks at that step; without, only the body pitch is bounded.
    """
    out: list[tuple[str, str, BipedDesign | str]] = []
    walker = None if step_length is None else WalkerConstraints(step_length, max_body_pitch=max_body_pitch)
    how = "synth --fast" if walker is None else f"synth --fast --require-walker --step-length {step_length:.4g}"
    for k, target in enumerate(targets):
        settings = SynthesisSettings.fast(seed=seed, body_pitch_bounds=(-max_body_pitch, max_body_pitch), walker=walker)
        try:
            g = synthesize(target, settings).geometry
            design: BipedDesign | str = BipedDesign(g, length_scaled_masses(g, paper_geometry(), paper_masses()))
        except BipedPinError as e:
            design = str(e)
        out.append((f"synthesized_{k}", f"{how} from {target.source}", design))
    return out


def run_case(
    name: str, provenance: str, design: BipedDesign | str, settings: MainJobSettings, fit_reach: bool = True
) -> Outcome:
    """One design through gait discovery and the full-order certificate (``fit_reach``: a step
    beyond the leg's reach is replaced by :func:`fitted_request`'s)."""
    start = time.perf_counter()
    request = f"{settings.walking_rate:.4g} m/s at {settings.steps_per_s:g} steps/s"

    def done(status: str, binding: str, message: str) -> Outcome:
        return Outcome(name, provenance, status, binding, message, time.perf_counter() - start, request)

    if isinstance(design, str):
        return done("diagnosed", "not buildable", design)
    try:
        if fit_reach:
            settings, request = fitted_request(design, settings)
        result = solve_gait(design, settings)
        check = verify(result, steps=2)
    except BipedPinError as e:
        text = str(e)
        match = re.search(r"binding constraint (\w+)|binding: no step completes \(([^)]*)\)|(largest level step)", text)
        binding = next((g for g in match.groups() if g), "") if match else type(e).__name__
        if "swing foot hits the ground" in text:
            binding = "swing clearance at the step"
        return done("diagnosed", binding, text)
    fp = check.fixed_point
    if check.stable and check.walked and fp is not None:  # stable: the fixed point converged
        return done("certified", "", f"stable, spectral radius {fp.spectral_radius:.3g}")
    reason = check.fixed_point_error or f"walk stopped: {check.walk.reason.name}"
    return done("diagnosed", "full-order verification", reason)


def run_population(
    cases: list[tuple[str, str, BipedDesign | str]],
    settings: MainJobSettings,
    progress: Callable[[Outcome], None] | None = None,
    fit_reach: bool = True,
) -> list[Outcome]:
    """Every case through :func:`run_case` (never raises for a design's own failure)."""
    outcomes = []
    for name, provenance, design in cases:
        outcome = run_case(name, provenance, design, settings, fit_reach)
        if progress is not None:
            progress(outcome)
        outcomes.append(outcome)
    return outcomes
