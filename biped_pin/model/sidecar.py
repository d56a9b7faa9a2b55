"""The closures sidecar of a generated URDF: loop cuts, feet, joint map and an assembled reference pose.

A URDF cannot express a loop, so each cut joint's two sides, the feet and a reference
configuration in level double support travel in ``NAME.closures.json`` beside it (format
:data:`SIDECAR_FORMAT`; see :mod:`biped_pin.model.urdf` for the fields).
"""

from __future__ import annotations

import json
from typing import Any

from biped_pin import paper
from biped_pin.errors import BipedPinError
from biped_pin.mechanism.composition import DoubleSupport, design_double_support, upright_step_lengths
from biped_pin.mechanism.design import BipedDesign, paper_design
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.joint_map import (
    ACTUATED_JOINT,
    BASE_JOINTS,
    LEG_CRANK_OFFSET,
    Kind,
    joint_coordinates,
    leg_joint_names,
    legs_of,
)
from biped_pin.model.urdf_tree import LEG_Y_OFFSET, Tree, generated_note, mechanism_tree
from biped_pin.output import generator_version, stamp_json

#: Version tag of the closures sidecar; bump the number on incompatible changes.
SIDECAR_FORMAT: str = "biped_pin.closures/1"

#: Step length of the reference double support [m]: the paper's 0.49 m/s at 2 steps/s.
DEFAULT_STEP_LENGTH: float = paper.STEP_LENGTH

#: Fraction of the largest upright level step used when DEFAULT_STEP_LENGTH is out of reach.
FALLBACK_STEP_FRACTION: float = 0.9

# --------------------------------------------------------------------------- sidecar


def reference_double_support(
    geometry: LegGeometry, step_length: float = DEFAULT_STEP_LENGTH
) -> tuple[DoubleSupport, str]:
    """The sidecar's reference double support and a note on how its step length was chosen.

    Uses ``step_length`` when the design reaches it upright with swing clearance, else
    :data:`FALLBACK_STEP_FRACTION` of the largest upright level step length.

    Raises:
        BipedPinError: Not even the fallback step length has an upright, clearing double support.
    """
    try:
        return design_double_support(geometry, step_length), "requested"
    except BipedPinError as requested_error:
        lengths = upright_step_lengths(geometry)
        if lengths.size == 0:
            raise BipedPinError(
                "the design has no upright level double support, so the URDF sidecar has no reference "
                "configuration; change the leg geometry"
            ) from requested_error
        fallback = FALLBACK_STEP_FRACTION * max(lengths)
        try:
            support = design_double_support(geometry, fallback)
        except BipedPinError as e:
            raise BipedPinError(
                f"no reference double support for the URDF sidecar: step length {step_length:.4g} m failed "
                f"({requested_error}) and so did the fallback {fallback:.4g} m ({e})"
            ) from e
        note = (
            f"{FALLBACK_STEP_FRACTION:.0%} of the largest upright level step length {max(lengths):.6g} m "
            f"(the requested {step_length:.6g} m is out of reach)"
        )
        return support, note


def _sidecar(tree: Tree, design: BipedDesign, step_length: float) -> dict[str, Any]:
    g = design.geometry
    support, note = reference_double_support(g, step_length)
    q_i, q_m = support.crank_angle_minus, support.theta_minus
    arrays, _ = joint_coordinates(g, q_i, q_m, stance="right", stance_foot=(0.0, 0.0), kind=tree.kind)
    values = {name: float(v) for name, v in arrays.items()}
    geometry = {name: getattr(g, name) for name in LegGeometry.__dataclass_fields__}
    legs = legs_of(tree.kind)
    return {
        "format": SIDECAR_FORMAT,
        "generator": f"biped_pin {generator_version()}",
        "robot": tree.robot,
        "kind": tree.kind,
        "urdf": f"{tree.robot}.urdf",
        "geometry": geometry,
        "actuated_joint": ACTUATED_JOINT,
        "configuration_map": {
            "base": list(BASE_JOINTS) if tree.kind == "biped" else [],
            "crank": ACTUATED_JOINT,
            "legs": {
                leg: {"crank_offset": LEG_CRANK_OFFSET[leg], "y_offset": LEG_Y_OFFSET[leg], **leg_joint_names(leg)}
                for leg in legs
            },
        },
        "closures": list(tree.closures),
        "feet": dict(tree.feet),
        "reference_configuration": {
            "description": (
                "level double support, right leg in stance with its foot at the world origin, swing foot on "
                "the ground ahead"
                if tree.kind == "biped"
                else "the crank angle of the biped's reference (right leg in stance); the body is fixed"
            ),
            "stance": "right",
            "stance_foot": [0.0, 0.0, 0.0] if tree.kind == "biped" else None,
            "step_length": support.step_length,
            "step_length_rule": note,
            "q_i": q_i,
            "q_m": q_m,
            "joints": values,
        },
    }


def biped_closures(design: BipedDesign | None = None, step_length: float = DEFAULT_STEP_LENGTH) -> dict[str, Any]:
    """Closures sidecar (a JSON-ready dict) of :func:`biped_urdf`."""
    design = design or paper_design()
    return _sidecar(mechanism_tree(design, "biped"), design, step_length)


def leg_closures(design: BipedDesign | None = None, step_length: float = DEFAULT_STEP_LENGTH) -> dict[str, Any]:
    """Closures sidecar (a JSON-ready dict) of :func:`leg_urdf`."""
    design = design or paper_design()
    return _sidecar(mechanism_tree(design, "leg"), design, step_length)


def model_closures(
    design: BipedDesign | None = None, kind: Kind = "biped", step_length: float = DEFAULT_STEP_LENGTH
) -> dict[str, Any]:
    """Closures sidecar of ``kind`` ("biped" or "leg")."""
    return biped_closures(design, step_length) if kind == "biped" else leg_closures(design, step_length)


def sidecar_json(sidecar: dict[str, Any]) -> str:
    """Deterministic JSON text of a sidecar dict (floats round-trip exactly), with the stamp.

    The first line is ``{"_generated": "generated by biped_pin (...) content-sha256=...",`` so
    :func:`biped_pin.output.was_generated` recognises the file (JSON has no comments); the
    hash covers the rest of the text, as for every generated file.
    """
    if not sidecar:
        raise ValueError("a sidecar needs at least one key")
    text = json.dumps(sidecar, indent=2) + "\n"
    note = generated_note(str(sidecar.get("kind", "biped")), str(sidecar.get("robot", "?")))  # type: ignore[arg-type]
    note = note.replace("open tree of", "loop closures of").replace('"', "'")
    return stamp_json(text, note, kind="closures")
