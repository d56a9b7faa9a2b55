"""The biped design: two identical leg mechanisms pi apart sharing the body, and the paper's example.

All values are SI (metres, kilograms, radians). Designs are frozen dataclasses validated in
``__post_init__`` (the linkage must assemble over the whole crank turn); make variants with
:meth:`BipedDesign.replace`. The paper's example design (Sec. IV-B, numbers in
:mod:`biped_pin.paper`) is :func:`paper_design` and is the default everywhere.

Reading of the paper's masses (docs: *The paper's example, our reading*): ``M_tot = 2 * 3.138 kg = 6.276 kg``, which
the paper rounds to 6.275 kg.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from biped_pin import paper, ranges
from biped_pin._checks import door
from biped_pin.conventions import GRAVITY
from biped_pin.errors import DesignError
from biped_pin.mechanism.assembly import check_assembly
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.inertia import LINK_NAMES, LegInertials, LinkMasses, slender_rod_inertials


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
        if (
            not isinstance(self.name, str)
            or not 0 < len(self.name) <= 64
            or not all(ch.isascii() and (ch.isalnum() or ch in "-_") for ch in self.name)
        ):
            raise DesignError("name", f"must be 1 to 64 ASCII letters, digits, '-' or '_', got {self.name!r}")
        reason = ranges.GRAVITY.violation(self.gravity)
        if reason is not None:
            raise DesignError("gravity", reason)
        check_assembly(self.geometry)
        for keys, total in link_mass_sums(self):
            if total > ranges.MASS.high:
                raise DesignError(
                    " + ".join(keys),
                    f"these make one rigid link of the biped of {total:g} kg, above the link mass range "
                    f"{ranges.MASS.text()}; lower them",
                )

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


def link_mass_sums(design: BipedDesign) -> list[tuple[tuple[str, ...], float]]:
    """(the user's keys, total mass [kg]) of each link of the biped made of several masses.

    The biped's driving link is both mechanisms' cranks, each the triangle m_i + m_5 + m_8; its
    body carries 2 m_b. Each must itself be a link mass (:data:`~biped_pin.ranges.MASS`), so the
    design refuses them where the user gave them, not the model export later.
    """
    if design.inertials is not None:
        return [
            (("inertials.crank.mass",), 2.0 * design.inertials.crank.mass),
            (("inertials.body.mass",), 2.0 * design.inertials.body.mass),
        ]
    m = design.masses
    return [
        (("masses.crank", "masses.crank_arm", "masses.crank_web"), 2.0 * (m.crank + m.crank_arm + m.crank_web)),
        (("masses.body",), 2.0 * m.body),
    ]


@door(design=BipedDesign)
def replace_geometry(design: BipedDesign, **changes: float) -> BipedDesign:
    """Copy of ``design`` with geometry fields changed, e.g. ``femur_length=0.25`` [m] (validated)."""
    return dataclasses.replace(design, geometry=dataclasses.replace(design.geometry, **changes))  # type: ignore[arg-type]


def paper_geometry() -> LegGeometry:
    """Leg geometry of the paper's example design (Sec. IV-B)."""
    return LegGeometry(**paper.GEOMETRY)  # type: ignore[arg-type]  # the branch signs are ints


def paper_masses() -> LinkMasses:
    """Link masses of the paper's example design (Sec. IV-B) [kg]."""
    return LinkMasses(**paper.MASSES)


def paper_design() -> BipedDesign:
    """The paper's example biped (Sec. IV-B): the default design everywhere."""
    return BipedDesign(geometry=paper_geometry(), masses=paper_masses(), name=paper.DESIGN_NAME)
