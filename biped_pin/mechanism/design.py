"""Design data model: leg geometry, link masses and inertias, and the biped.

All values are SI (metres, kilograms, radians). Designs are frozen dataclasses validated in
``__post_init__``; make variants with :func:`dataclasses.replace`. The paper's example design
(Sec. IV-B) is :func:`paper_design` and is the default everywhere.

Reading of the paper's masses (DESIGN.md section 3): the listed masses are per mechanism
(per leg); the body mass ``m_b`` is counted once per mechanism, so the biped's body weighs
``2 m_b`` and ``M_tot = 2 * 3.138 kg = 6.276 kg``, which the paper rounds to 6.275 kg. The
masses exclude the motor and gearhead (paper, footnote 4).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from biped_pin.conventions import GRAVITY
from biped_pin.errors import DesignError

#: Paper symbol of each geometry field (for messages and the README).
GEOMETRY_SYMBOLS: dict[str, str] = {
    "body_length": "r_b",
    "crank_length": "r_i",
    "crank_arm_length": "r_5",
    "alpha_mech": "alpha_mech",
    "femur_coupler_length": "r_3",
    "femur_lever_length": "r_4",
    "femur_length": "r_m",
    "tibia_coupler_length": "r_6",
    "tibia_lever_length": "r_7",
    "tibia_length": "r_9",
}

#: Paper symbol of each mass field.
MASS_SYMBOLS: dict[str, str] = {
    "body": "m_b",
    "crank": "m_i",
    "crank_arm": "m_5",
    "crank_web": "m_8",
    "femur_coupler": "m_3",
    "femur": "m_m",
    "tibia_coupler": "m_6",
    "tibia": "m_9",
}

#: Rigid bodies of one mechanism, in tree order.
LINK_NAMES: tuple[str, ...] = ("body", "crank", "femur_coupler", "femur", "tibia_coupler", "tibia")


def _check_positive(prefix: str, obj: object, names: tuple[str, ...] | list[str]) -> None:
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise DesignError(f"{prefix}{name}", f"must be a number, got {value!r}")
        if not math.isfinite(value) or value <= 0.0:
            raise DesignError(f"{prefix}{name}", f"must be a positive finite number, got {value!r}")


@dataclass(frozen=True)
class LegGeometry:
    """Kinematic parameters of one six-link leg mechanism (DESIGN.md section 3).

    Attributes:
        body_length: |r_b|, crank pivot O to hip pivot B on the body [m].
        crank_length: |r_i|, O to C on the driving link [m].
        crank_arm_length: |r_5|, O to E on the driving link [m].
        alpha_mech: Constant internal angle of the driving link, ``theta_5 = theta_i +
            alpha_mech`` [rad].
        femur_coupler_length: |r_3|, C to D [m].
        femur_lever_length: |r_4|, B to D on the femur [m].
        femur_length: |r_m|, B to the knee K [m].
        tibia_coupler_length: |r_6|, E to F [m].
        tibia_lever_length: |r_7|, F to the knee K on the tibia [m].
        tibia_length: |r_9|, knee K to the foot P [m].
        femur_branch: Assembly branch of D, +1 or -1 (see :mod:`biped_pin.conventions`).
        tibia_branch: Assembly branch of F, +1 or -1.
    """

    body_length: float
    crank_length: float
    crank_arm_length: float
    alpha_mech: float
    femur_coupler_length: float
    femur_lever_length: float
    femur_length: float
    tibia_coupler_length: float
    tibia_lever_length: float
    tibia_length: float
    femur_branch: int = 1
    tibia_branch: int = -1

    def __post_init__(self) -> None:
        lengths = [n for n in GEOMETRY_SYMBOLS if n != "alpha_mech"]
        _check_positive("geometry.", self, lengths)
        if isinstance(self.alpha_mech, bool) or not isinstance(self.alpha_mech, (int, float)):
            raise DesignError("geometry.alpha_mech", f"must be a number, got {self.alpha_mech!r}")
        if not math.isfinite(self.alpha_mech):
            raise DesignError("geometry.alpha_mech", f"must be finite, got {self.alpha_mech!r}")
        for name in ("femur_branch", "tibia_branch"):
            value = getattr(self, name)
            if value not in (1, -1) or isinstance(value, bool):
                raise DesignError(f"geometry.{name}", f"must be +1 or -1, got {value!r}")
        if self.femur_lever_length > self.femur_length:
            raise DesignError(
                "geometry.femur_lever_length",
                f"r_4 = {self.femur_lever_length} m must not exceed the femur length "
                f"r_m = {self.femur_length} m (D lies on the femur between B and K)",
            )

    def lengths(self) -> dict[str, float]:
        """Link lengths keyed by field name [m]."""
        return {n: float(getattr(self, n)) for n in GEOMETRY_SYMBOLS if n != "alpha_mech"}


@dataclass(frozen=True)
class LinkMasses:
    """Masses of one mechanism's links [kg] (paper, Sec. IV-B).

    Attributes:
        body: m_b, the body share of one mechanism [kg] (the biped's body is 2 m_b).
        crank: m_i, arm O-C of the driving link [kg].
        crank_arm: m_5, arm O-E of the driving link [kg].
        crank_web: m_8, the web C-E closing the driving link's triangle [kg].
        femur_coupler: m_3 [kg].
        femur: m_m, the whole femur B-D-K [kg].
        tibia_coupler: m_6 [kg].
        tibia: m_9, the whole tibia F-K-P [kg].
    """

    body: float
    crank: float
    crank_arm: float
    crank_web: float
    femur_coupler: float
    femur: float
    tibia_coupler: float
    tibia: float

    def __post_init__(self) -> None:
        _check_positive("masses.", self, list(MASS_SYMBOLS))

    def per_mechanism(self) -> float:
        """Mass of one mechanism including its body share [kg]."""
        return float(sum(getattr(self, n) for n in MASS_SYMBOLS))


@dataclass(frozen=True)
class LinkInertial:
    """Planar inertial parameters of one rigid link, in that link's frame.

    The link frame has its origin at the link's proximal joint and +x along the link
    (see :mod:`biped_pin.model.urdf` for each link's frame).

    Attributes:
        mass: Mass [kg].
        com: Centre of mass (x, y) in the link frame [m].
        inertia: Moment of inertia about the centre of mass, about the plane normal [kg m^2].
    """

    mass: float
    com: tuple[float, float]
    inertia: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mass) and self.mass > 0.0):
            raise DesignError("inertial.mass", f"must be positive, got {self.mass!r}")
        if len(self.com) != 2 or not all(math.isfinite(c) for c in self.com):
            raise DesignError("inertial.com", f"must be two finite numbers, got {self.com!r}")
        object.__setattr__(self, "com", (float(self.com[0]), float(self.com[1])))
        if not (math.isfinite(self.inertia) and self.inertia >= 0.0):
            raise DesignError("inertial.inertia", f"must be >= 0, got {self.inertia!r}")


def combine_inertials(parts: list[LinkInertial]) -> LinkInertial:
    """Combines rigidly attached parts given in one frame (parallel-axis theorem)."""
    mass = sum(p.mass for p in parts)
    com = sum(p.mass * np.asarray(p.com) for p in parts) / mass
    inertia = sum(p.inertia + p.mass * float(np.sum((np.asarray(p.com) - com) ** 2)) for p in parts)
    return LinkInertial(mass, (float(com[0]), float(com[1])), float(inertia))


def rod(mass: float, start: np.ndarray, end: np.ndarray) -> LinkInertial:
    """Uniform slender rod from ``start`` to ``end`` (2,) [m]: I = m L^2 / 12 about its centre."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    length = float(np.linalg.norm(end - start))
    mid = 0.5 * (start + end)
    return LinkInertial(mass, (float(mid[0]), float(mid[1])), mass * length**2 / 12.0)


@dataclass(frozen=True)
class LegInertials:
    """Inertial parameters of one mechanism's links, each in its own link frame."""

    body: LinkInertial
    crank: LinkInertial
    femur_coupler: LinkInertial
    femur: LinkInertial
    tibia_coupler: LinkInertial
    tibia: LinkInertial


def slender_rod_inertials(geometry: LegGeometry, masses: LinkMasses) -> LegInertials:
    """Inertials of one mechanism with every link a uniform slender rod (paper, Sec. IV-B).

    The driving link is the triangle of rods O-C (m_i), O-E (m_5) and C-E (m_8); the femur is
    one rod B-K of mass m_m; the tibia one rod F-P of mass m_9 (frame at the knee K).
    """
    g = geometry
    origin = np.zeros(2)
    c_point = np.array([g.crank_length, 0.0])
    e_point = g.crank_arm_length * np.array([math.cos(g.alpha_mech), math.sin(g.alpha_mech)])
    crank = combine_inertials(
        [
            rod(masses.crank, origin, c_point),
            rod(masses.crank_arm, origin, e_point),
            rod(masses.crank_web, c_point, e_point),
        ]
    )
    return LegInertials(
        body=rod(masses.body, origin, np.array([g.body_length, 0.0])),
        crank=crank,
        femur_coupler=rod(masses.femur_coupler, origin, np.array([g.femur_coupler_length, 0.0])),
        femur=rod(masses.femur, origin, np.array([g.femur_length, 0.0])),
        tibia_coupler=rod(masses.tibia_coupler, origin, np.array([g.tibia_coupler_length, 0.0])),
        tibia=rod(masses.tibia, np.array([-g.tibia_lever_length, 0.0]), np.array([g.tibia_length, 0.0])),
    )


@dataclass(frozen=True)
class BipedDesign:
    """A single-DOF biped: two identical leg mechanisms pi apart sharing the body (CC1-CC3).

    Attributes:
        geometry: Kinematics of each leg.
        masses: Link masses of each mechanism [kg].
        name: Short identifier used in file names.
        inertials: Per-mechanism inertials overriding the slender-rod model, or None.
        gravity: Gravitational acceleration [m/s^2].
    """

    geometry: LegGeometry
    masses: LinkMasses
    name: str = "biped"
    inertials: LegInertials | None = field(default=None)
    gravity: float = GRAVITY

    def __post_init__(self) -> None:
        if not isinstance(self.geometry, LegGeometry):
            raise DesignError("geometry", f"must be a LegGeometry, got {type(self.geometry).__name__}")
        if not isinstance(self.masses, LinkMasses):
            raise DesignError("masses", f"must be LinkMasses, got {type(self.masses).__name__}")
        if not self.name or not all(ch.isalnum() or ch in "-_" for ch in self.name):
            raise DesignError("name", f"must be non-empty letters, digits, '-' or '_', got {self.name!r}")
        if not (math.isfinite(self.gravity) and self.gravity > 0.0):
            raise DesignError("gravity", f"must be positive, got {self.gravity!r}")
        from biped_pin.mechanism.kinematics import check_assembly  # local: kinematics imports this module

        check_assembly(self.geometry)

    def leg_inertials(self) -> LegInertials:
        """Inertials of one mechanism (the override, or uniform slender rods)."""
        return self.inertials if self.inertials is not None else slender_rod_inertials(self.geometry, self.masses)

    def total_mass(self) -> float:
        """Mass of the whole biped, both mechanisms [kg]."""
        inertials = self.leg_inertials()
        return 2.0 * float(sum(getattr(inertials, n).mass for n in LINK_NAMES))

    def replace(self, **changes: object) -> BipedDesign:
        """Copy with fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]


def paper_geometry() -> LegGeometry:
    """Leg geometry of the paper's example design (Sec. IV-B)."""
    return LegGeometry(
        body_length=0.080,
        crank_length=0.021,
        crank_arm_length=0.056,
        alpha_mech=5.97,
        femur_coupler_length=0.108,
        femur_lever_length=0.074,
        femur_length=0.248,
        tibia_coupler_length=0.192,
        tibia_lever_length=0.128,
        tibia_length=0.248,
        femur_branch=1,
        tibia_branch=-1,
    )


def paper_masses() -> LinkMasses:
    """Link masses of the paper's example design (Sec. IV-B) [kg]."""
    return LinkMasses(
        body=0.500,
        crank=0.130,
        crank_arm=0.350,
        crank_web=0.024,
        femur_coupler=0.068,
        femur=1.478,
        tibia_coupler=0.120,
        tibia=0.468,
    )


def paper_design() -> BipedDesign:
    """The paper's example biped (Sec. IV-B): the default design everywhere."""
    return BipedDesign(geometry=paper_geometry(), masses=paper_masses(), name="paper_biped")
