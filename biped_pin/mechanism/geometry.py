"""Leg geometry: the link lengths, driving-link angle and assembly branches of one mechanism.

SI units (metres, radians). A frozen dataclass validated in ``__post_init__``; make variants
with :func:`dataclasses.replace`.
"""

from __future__ import annotations

from dataclasses import dataclass

from biped_pin import ranges
from biped_pin.errors import DesignError
from biped_pin.ranges import Range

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


def check_fields_in_range(prefix: str, obj: object, names: tuple[str, ...] | list[str], accepted: Range) -> None:
    """Raises DesignError naming ``prefix + name`` and the range when a field is outside ``accepted``."""
    for name in names:
        reason = accepted.violation(value := getattr(obj, name))
        if reason is not None:
            raise DesignError(f"{prefix}{name}", reason)
        if type(value) is not float:  # a numpy scalar or an int: stored as the float it is
            object.__setattr__(obj, name, float(value))


@dataclass(frozen=True)
class LegGeometry:
    """Kinematic parameters of one six-link leg mechanism (docs: *The mechanism and its conventions*).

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
        check_fields_in_range("geometry.", self, lengths, ranges.LENGTH)
        check_fields_in_range("geometry.", self, ["alpha_mech"], ranges.ANGLE)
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
