"""Design-agnostic gait discovery: the zero-dynamics family as the optimiser's start.

The hand-tuned start of :func:`~biped_pin.optimization.start.default_start` suits the paper's
linkage. For any other design a first periodic gait is found on the **zero-dynamics family**:
for a grid of h_d shapes (cubic crank-progress pairs fitted to the problem's degree) and femur
and tibia masses inside the problem's bounds, the restricted fixed point (eq. (12)) gives each
member's step time (about 0.1 s each, no integration of the full model); the member whose
step time is nearest the requested one is the start (its thetadot^- from the fixed point).
The same scan measures what the design can do when nothing is feasible: the range of step
times of its periodic gaits (:func:`biped_pin.optimization.diagnosis.explain_infeasible`).

Mass bounds follow the design (:func:`density_mass_bounds`): the problem's default bounds per
unit rod length of the paper's femur and tibia, times the design's rod lengths.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from biped_pin.errors import BipedPinError
from biped_pin.mechanism.composition import biped_kinematics
from biped_pin.mechanism.design import BipedDesign, paper_geometry
from biped_pin.mechanism.walker_requirements import rod_lengths
from biped_pin.optimization.problem import GaitPoint, GaitProblem
from biped_pin.optimization.shooting import evaluate, scaled_models
from biped_pin.optimization.start import fit_progress
from biped_pin.stability.zero_dynamics import zero_dynamics
from biped_pin.walking.virtual_constraint import VirtualConstraint, crank_progress_constraint

#: Cubic crank-progress pairs of the scan (early to late crank motion within a step).
SCAN_SHAPES: tuple[tuple[float, float], ...] = ((0.05, 0.3), (0.2, 0.5), (0.33, 0.67), (0.5, 0.8), (0.7, 0.95))
#: Femur and tibia masses of the scan, as fractions of the way through the log of their bounds.
SCAN_MASS_FRACTIONS: tuple[float, ...] = (0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0)


def density_mass_bounds(
    design: BipedDesign, femur: tuple[float, float] = (0.2, 4.0), tibia: tuple[float, float] = (0.2, 4.0)
) -> tuple[tuple[float, float], tuple[float, float]]:
    """IN3 mass bounds of ``design`` [kg]: ``femur``/``tibia`` (the paper leg's bounds) per unit
    rod length of the paper leg, times the design's rod lengths (identical for the paper's)."""
    new, ref = rod_lengths(design.geometry), rod_lengths(paper_geometry())
    f, t = new["femur"] / ref["femur"], new["tibia"] / ref["tibia"]
    return (femur[0] * f, femur[1] * f), (tibia[0] * t, tibia[1] * t)


@dataclass(frozen=True)
class FamilyMember:
    """One periodic gait of the zero-dynamics family (SI)."""

    femur_mass: float
    tibia_mass: float
    crank_progress: tuple[float, ...]
    step_time: float
    theta_dot_minus: float


def _log_grid(bounds: tuple[float, float], fractions: tuple[float, ...]) -> list[float]:
    lo, hi = bounds
    return [float(math.exp(math.log(lo) + f * (math.log(hi) - math.log(lo)))) for f in fractions]


def scan_family(
    problem: GaitProblem,
    shapes: tuple[tuple[float, float], ...] = SCAN_SHAPES,
    mass_fractions: tuple[float, ...] = SCAN_MASS_FRACTIONS,
) -> tuple[FamilyMember, ...]:
    """The members of the zero-dynamics family with a fixed point (condition (11)); may be empty.

    Raises:
        BipedPinError: the design has no level double support at the problem's step length.
    """
    support = problem.double_support()
    if problem.fixed_masses is not None:
        masses = [problem.fixed_masses]
    else:
        femurs = _log_grid(problem.femur_mass_bounds, mass_fractions)
        tibias = _log_grid(problem.tibia_mass_bounds, mass_fractions)
        masses = [(a, b) for a in femurs for b in tibias]
    members = []
    for shape in shapes:
        progress = fit_progress(shape, problem.degree, problem.min_progress_gap)
        constraint = crank_progress_constraint(support, progress)
        if swing_clearance_along(problem, constraint) <= problem.clearance_limit:
            continue  # the swing foot would scuff: no mass makes this shape walk
        for m_m, m_9 in masses:
            try:
                walker, model = scaled_models(problem, GaitPoint(m_m, m_9, progress, -1.0))
                zd = zero_dynamics(walker, model, constraint, walker.other(problem.stance), samples=301)
            except (BipedPinError, ValueError, np.linalg.LinAlgError):
                continue
            if zd.condition_11 and math.isfinite(zd.step_time) and zd.step_time > 0.0:
                members.append(FamilyMember(m_m, m_9, progress, zd.step_time, zd.theta_dot_minus))
    return tuple(members)


def swing_clearance_along(problem: GaitProblem, constraint: VirtualConstraint, margin: float = 0.03) -> float:
    """Lowest swing-foot height [m] over s in [margin, 1 - margin] with the crank on h_d."""
    s = np.linspace(margin, 1.0 - margin, 200)
    theta = constraint.theta_plus + s * constraint.span
    kin = biped_kinematics(problem.design.geometry, constraint.values(theta), theta)
    return float(kin.swing_foot[:, 1].min())


def family_start(problem: GaitProblem, members: tuple[FamilyMember, ...], tries: int = 8) -> FamilyStart | None:
    """The optimiser's start from the family (None without members).

    The ``tries`` members nearest the requested step time (in log) are evaluated by one-step
    shooting of the full model; the start is the least violating one (a completed step first),
    and the reasons the others fail are counted for the diagnosis.
    """
    if not members:
        return None
    ranked = sorted(members, key=lambda m: abs(math.log(m.step_time * problem.steps_per_s)))[:tries]
    failures: dict[str, int] = {}
    best: tuple[float, GaitPoint] | None = None
    for m in ranked:
        theta_dot = float(np.clip(m.theta_dot_minus, *problem.theta_dot_bounds))
        point = GaitPoint(m.femur_mass, m.tibia_mass, m.crank_progress, theta_dot)
        ev = evaluate(problem, point)
        if ev.failure is not None:
            reason = ev.failure.split(" (")[0].removeprefix("the step failed: ")
            failures[reason] = failures.get(reason, 0) + 1
        violation = ev.max_violation(problem)
        if best is None or violation < best[0]:
            best = (violation, point)
    assert best is not None
    return FamilyStart(best[1], math.isfinite(best[0]), len(ranked), failures)


@dataclass(frozen=True)
class FamilyStart:
    """The start taken from the family and what the full-order step made of the tries."""

    point: GaitPoint
    completes_a_step: bool
    tries: int
    failures: dict[str, int]


def with_design_bounds(problem: GaitProblem) -> GaitProblem:
    """``problem`` with the IN3 mass bounds of :func:`density_mass_bounds` for its design."""
    femur, tibia = density_mass_bounds(problem.design, problem.femur_mass_bounds, problem.tibia_mass_bounds)
    return replace(problem, femur_mass_bounds=femur, tibia_mass_bounds=tibia)
