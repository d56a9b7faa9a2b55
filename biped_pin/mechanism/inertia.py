"""Link masses and planar inertials of one mechanism (uniform slender rods unless overridden).

Reading of the paper's masses (docs: *The paper's example, our reading*): the listed masses are per mechanism
(per leg); the body mass ``m_b`` is counted once per mechanism, so the biped's body weighs
``2 m_b``. The masses exclude the motor and gearhead (paper, footnote 4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from biped_pin import ranges
from biped_pin.errors import DesignError
from biped_pin.mechanism.geometry import LegGeometry, check_fields_in_range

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
        check_fields_in_range("masses.", self, list(MASS_SYMBOLS), ranges.MASS)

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
        check_fields_in_range("inertial.", self, ["mass"], ranges.MASS)
        if not isinstance(self.com, (tuple, list)) or len(self.com) != 2:
            raise DesignError("inertial.com", f"must be two numbers (x, y) [m], got {self.com!r}")
        for value in self.com:
            reason = ranges.COM.violation(value)
            if reason is not None:
                raise DesignError("inertial.com", reason)
        object.__setattr__(self, "com", (float(self.com[0]), float(self.com[1])))
        check_fields_in_range("inertial.", self, ["inertia"], ranges.INERTIA)


def combine_inertials(parts: list[LinkInertial]) -> LinkInertial:
    """Combines rigidly attached parts given in one frame (parallel-axis theorem)."""
    mass = sum(p.mass for p in parts)
    com = np.asarray(sum(p.mass * np.asarray(p.com) for p in parts), dtype=np.float64) / mass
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
