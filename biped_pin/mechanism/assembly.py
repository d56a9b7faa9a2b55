"""Can the linkage be built: Grashof class of the femur four-bar, loop-closure residuals, and the
assembly check over a whole crank turn (the margins by which each loop's circles intersect)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.kinematics import LegKinematics, leg_kinematics, solve_loops, unit

FloatArray = NDArray[np.float64]


class GrashofClass(StrEnum):
    """Grashof type of the femur four-bar (ground O-B, crank O-C, coupler C-D, rocker B-D)."""

    CRANK_ROCKER = "crank-rocker"
    DOUBLE_CRANK = "double-crank"
    ROCKER_CRANK = "rocker-crank"
    DOUBLE_ROCKER = "double-rocker"
    CHANGE_POINT = "change-point"
    TRIPLE_ROCKER = "triple-rocker (non-Grashof)"


def grashof_class(geometry: LegGeometry, rel_tol: float = 1e-12) -> GrashofClass:
    """Grashof classification of the femur four-bar (ground r_b, input r_i, coupler r_3, output r_4).

    Grashof: s + l <= p + q (s shortest, l longest). The input link fully rotates iff the
    linkage is Grashof and the input or the ground is the shortest link.
    """
    g = geometry
    links = {
        "ground": g.body_length,
        "input": g.crank_length,
        "coupler": g.femur_coupler_length,
        "output": g.femur_lever_length,
    }
    values = sorted(links.values())
    s, p, q, longest = values
    scale = max(values)
    if abs((s + longest) - (p + q)) <= rel_tol * scale:
        return GrashofClass.CHANGE_POINT
    if s + longest > p + q:
        return GrashofClass.TRIPLE_ROCKER
    shortest = min(links, key=links.__getitem__)
    return {
        "input": GrashofClass.CRANK_ROCKER,
        "ground": GrashofClass.DOUBLE_CRANK,
        "output": GrashofClass.ROCKER_CRANK,
        "coupler": GrashofClass.DOUBLE_ROCKER,
    }[shortest]


@dataclass(frozen=True)
class AssemblyReport:
    """Result of :func:`check_assembly` over a full crank turn.

    Attributes:
        grashof: Grashof class of the femur four-bar.
        min_transmission_sin_femur: min |sin| of the angle between r_3 and r_4 [-].
        min_transmission_sin_tibia: min |sin| of the angle between r_6 and r_7 [-].
        max_closure_residual: Largest loop-closure error over the turn [m].
        samples: Number of crank angles checked.
    """

    grashof: GrashofClass
    min_transmission_sin_femur: float
    min_transmission_sin_tibia: float
    max_closure_residual: float
    samples: int


def loop_closure_residuals(geometry: LegGeometry, leg: LegKinematics) -> tuple[FloatArray, FloatArray]:
    """Residuals [m] of loops (14) and (16): |O->B->D - O->C->D| and |O->E->F->K - O->B->K|.

    Computed from the link vectors rebuilt from the angles, independently of how D and F were
    solved.
    """
    g = geometry
    a = leg.angles
    r_b = np.array([g.body_length, 0.0])
    lhs14 = r_b + g.femur_lever_length * unit(a["femur"])
    rhs14 = g.crank_length * unit(a["crank"]) + g.femur_coupler_length * unit(a["femur_coupler"])
    lhs16 = (
        g.crank_arm_length * unit(a["crank_arm"])
        + g.tibia_coupler_length * unit(a["tibia_coupler"])
        + g.tibia_lever_length * unit(a["tibia"])
    )
    rhs16 = r_b + g.femur_length * unit(a["femur"])
    return np.linalg.norm(lhs14 - rhs14, axis=-1), np.linalg.norm(lhs16 - rhs16, axis=-1)


def check_assembly(geometry: LegGeometry, samples: int = 720) -> AssemblyReport:
    """Checks that both loops assemble over the whole crank turn, on one branch.

    Raises:
        LinkageAssemblyError: A loop opens at some crank angle (names loop, lengths and angle).
        SingularConfigurationError: A loop passes through a toggle position.
    """
    q = np.linspace(0.0, 2.0 * np.pi, samples, endpoint=False)
    leg = leg_kinematics(geometry, q)
    g = geometry
    sin_f = np.abs(np.sin(leg.angles["femur_coupler"] - leg.angles["femur"]))
    sin_t = np.abs(np.sin(leg.angles["tibia"] - leg.angles["tibia_coupler"]))
    r14, r16 = loop_closure_residuals(g, leg)
    return AssemblyReport(
        grashof=grashof_class(g),
        min_transmission_sin_femur=float(sin_f.min()),
        min_transmission_sin_tibia=float(sin_t.min()),
        max_closure_residual=float(max(r14.max(), r16.max())),
        samples=samples,
    )


def closure_margins(geometry: LegGeometry, crank_angle: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Half-chord squares h^2 [m^2] of the two loops; negative where a loop cannot close.

    A cheap feasibility test for synthesis: no exception, just the margins.
    """
    q = np.asarray(crank_angle, dtype=float)
    _, _, margin_femur, margin_tibia = solve_loops(geometry, q)
    return margin_femur, margin_tibia
