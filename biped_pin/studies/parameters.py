"""The parameters a sweep may vary: their names, units and physical ranges.

:data:`SCALAR_PARAMETERS` (the request and the masses, with units) and ``geometry.<LegGeometry
field>`` / ``masses.<LinkMasses field>`` of the design (:func:`design_parameters`); every value a
spec gives one of them is checked against :func:`parameter_range` (:mod:`biped_pin.ranges`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

from biped_pin import ranges
from biped_pin.errors import SweepSpecError
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.inertia import LinkMasses

#: Parameters that are not fields of the design, with their unit (the request and the masses).
SCALAR_PARAMETERS: Mapping[str, str] = {
    "walking_rate": "m/s",
    "steps_per_s": "1/s",
    "mu": "-",
    "max_power": "W",
    "femur_mass": "kg",
    "tibia_mass": "kg",
    "rotor_inertia": "kg m^2",
    "motor_mass": "kg",
}


_SCALAR_RANGES: Mapping[str, ranges.Range] = {
    "walking_rate": ranges.SPEED,
    "steps_per_s": ranges.STEP_RATE,
    "mu": ranges.FRICTION,
    "max_power": ranges.POWER,
    "femur_mass": ranges.MASS,
    "tibia_mass": ranges.MASS,
    "rotor_inertia": ranges.ROTOR_INERTIA,
    "motor_mass": ranges.MOTOR_MASS,
}


def parameter_range(name: str) -> ranges.Range:
    """The physical range of a parameter's values (:mod:`biped_pin.ranges`)."""
    if name in _SCALAR_RANGES:
        return _SCALAR_RANGES[name]
    if name == "geometry.alpha_mech":
        return ranges.ANGLE
    return ranges.LENGTH if name.startswith("geometry.") else ranges.MASS


def _check_range(where: str, name: str, values: Sequence[float]) -> None:
    accepted = parameter_range(name)
    for v in values:
        reason = accepted.violation(v)
        if reason is not None:
            raise SweepSpecError(f"{where}: {reason} ({accepted.what})")


def design_parameters() -> tuple[str, ...]:
    """The ``geometry.*`` and ``masses.*`` parameter names (float fields of the design)."""
    names = [f"geometry.{f.name}" for f in dataclasses.fields(LegGeometry) if f.type in ("float", float)]
    names += [f"masses.{f.name}" for f in dataclasses.fields(LinkMasses) if f.type in ("float", float)]
    return tuple(names)


def known_parameters() -> tuple[str, ...]:
    """Every parameter name a spec may sweep."""
    return (*SCALAR_PARAMETERS, *design_parameters())
