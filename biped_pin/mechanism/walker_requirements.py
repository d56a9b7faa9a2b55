"""What a leg needs to be a walker, checked and reported; masses that follow the link lengths.

A synthesised leg fits a target stride; to walk it also needs (checked here, each reported
with its value and limit): a **level double support** at the requested step length, a
**swing foot** that clears the ground over the step, a **body pitch** at double support
within a bound (the paper's body is level in stance), and **transmission angles** of both
loops above a minimum over the crank turn.

:func:`length_scaled_masses` gives a new leg masses by the rule *each link keeps the reference
design's mass per unit length* (uniform slender rods: ``m = m_ref L / L_ref`` with ``L`` the
link's rod length of :func:`~biped_pin.mechanism.inertia.slender_rod_inertials`); the body,
which carries the motor, keeps its mass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from biped_pin.errors import BipedPinError
from biped_pin.mechanism.assembly import check_assembly
from biped_pin.mechanism.composition import design_double_support, swing_clearance, upright_step_lengths
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.inertia import LinkMasses

#: Default limits of the requirements (SI): clearance [m], |body pitch| [rad], transmission [deg].
MIN_CLEARANCE: float = 0.005
MAX_BODY_PITCH: float = math.radians(15.0)
MIN_TRANSMISSION_DEG: float = 20.0


def rod_lengths(geometry: LegGeometry) -> dict[str, float]:
    """The rod length of each mass of :class:`~biped_pin.mechanism.inertia.LinkMasses` [m]."""
    g = geometry
    web = math.hypot(
        g.crank_arm_length * math.cos(g.alpha_mech) - g.crank_length, g.crank_arm_length * math.sin(g.alpha_mech)
    )
    return {
        "body": g.body_length,
        "crank": g.crank_length,
        "crank_arm": g.crank_arm_length,
        "crank_web": web,
        "femur_coupler": g.femur_coupler_length,
        "femur": g.femur_length,
        "tibia_coupler": g.tibia_coupler_length,
        "tibia": g.tibia_lever_length + g.tibia_length,
    }


def length_scaled_masses(geometry: LegGeometry, reference: LegGeometry, masses: LinkMasses) -> LinkMasses:
    """Masses of ``geometry`` with ``reference``'s mass per length per link; the body's kept [kg]."""
    new, old = rod_lengths(geometry), rod_lengths(reference)
    scaled = {k: getattr(masses, k) * (new[k] / old[k] if k != "body" else 1.0) for k in new}
    return LinkMasses(**scaled)


@dataclass(frozen=True)
class Requirement:
    """One walker requirement: its value, its limit and whether it holds (SI; angles in deg)."""

    name: str
    value: float | None
    limit: float
    holds: bool
    note: str
    upper: bool = False

    @property
    def margin(self) -> float | None:
        """How far the value is inside its limit (negative: violated), in its units; None if no value.

        ``value - limit`` for a lower bound, ``limit - |value|`` for an upper bound (``upper``).
        """
        if self.value is None:
            return None
        return self.limit - abs(self.value) if self.upper else self.value - self.limit


def walker_requirements(
    geometry: LegGeometry,
    step_length: float,
    min_clearance: float = MIN_CLEARANCE,
    max_body_pitch: float = MAX_BODY_PITCH,
    min_transmission_deg: float = MIN_TRANSMISSION_DEG,
    reach_margin: float = 0.0,
) -> tuple[Requirement, ...]:
    """The walker requirements of a leg at ``step_length`` [m], each evaluated (never raises).

    ``double_support`` holds when a level double support of that length exists (with the swing
    foot above the ground) and the largest upright level step is at least
    ``step_length (1 + reach_margin)`` (its limit).
    """
    lengths = upright_step_lengths(geometry)
    largest = float(lengths.max()) if lengths.size else 0.0
    reach = step_length * (1.0 + reach_margin)
    try:
        support = design_double_support(geometry, step_length)
    except BipedPinError as e:
        return (Requirement("double_support", largest, reach, False, f"none at {step_length:.4g} m: {e}"),)
    note = f"largest level step {largest:.4g} m" + (f" (>= step x {1.0 + reach_margin:.4g})" if reach_margin else "")
    out = [Requirement("double_support", largest, reach, largest >= reach, note)]
    clearance = swing_clearance(geometry, support).min_interior_height
    out.append(
        Requirement("swing_clearance_m", clearance, min_clearance, clearance >= min_clearance, "s in [0.05, 0.95]")
    )
    pitch = math.degrees(support.body_pitch)
    limit = math.degrees(max_body_pitch)
    out.append(Requirement("body_pitch_deg", pitch, limit, abs(pitch) <= limit, "at double support", upper=True))
    report = check_assembly(geometry)
    for loop, sin in (("femur", report.min_transmission_sin_femur), ("tibia", report.min_transmission_sin_tibia)):
        deg = math.degrees(math.asin(min(1.0, max(0.0, sin))))
        out.append(
            Requirement(
                f"transmission_{loop}_deg", deg, min_transmission_deg, deg >= min_transmission_deg, "over a crank turn"
            )
        )
    return tuple(out)


def requirements_summary(requirements: tuple[Requirement, ...]) -> dict[str, Any]:
    """JSON-ready dict: every requirement by name (value, limit, margin, holds, note), and ``all_hold``."""
    return {
        "all_hold": all(r.holds for r in requirements),
        **{
            r.name: {"value": r.value, "limit": r.limit, "margin": r.margin, "holds": r.holds, "note": r.note}
            for r in requirements
        },
    }
