"""Building the one ``pin.Model`` wrapper: a :class:`~biped_pin.model.robot.RobotModel` from a design
(in memory) or from exported files (URDF + closures sidecar), every sidecar entry checked against
the URDF (errors name the file, the key and the fix).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pinocchio as pin

from biped_pin._checks import door
from biped_pin._common import read_text
from biped_pin.errors import DesignError, ModelFileError
from biped_pin.mechanism.design import BipedDesign, paper_design
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.joint_map import Kind
from biped_pin.model import constraints
from biped_pin.model.robot import (
    REFERENCE_CLOSURE_TOL,
    Closure,
    Foot,
    ReferenceConfiguration,
    RobotModel,
    closure_residuals,
    frame_id,
    q_of_joint_values,
)
from biped_pin.model.sidecar import SIDECAR_FORMAT, model_closures
from biped_pin.model.urdf import model_urdf

# --------------------------------------------------------------------------- building


def _fail(item: str, where: str, fix: str) -> ModelFileError:
    return ModelFileError(f"{where}: {item}. {fix}")


_REGENERATE = (
    "Regenerate the URDF and its sidecar together (biped_pin.model.urdf.write_model_files or "
    "scripts/export_example_urdf.py), or correct the name in the sidecar"
)


def _require(d: Mapping[str, Any], key: str, where: str) -> Any:
    if key not in d:
        raise _fail(f"missing key {key!r}", where, "The sidecar is incomplete; " + _REGENERATE.lower())
    return d[key]


def _point(value: Any, what: str, where: str) -> tuple[float, float, float]:
    try:
        p = tuple(float(x) for x in value)
    except (TypeError, ValueError) as e:
        raise _fail(f"{what} must be three numbers, got {value!r}", where, _REGENERATE) from e
    if len(p) != 3 or not all(math.isfinite(x) for x in p):
        raise _fail(f"{what} must be three finite numbers, got {value!r}", where, _REGENERATE)
    return (p[0], p[1], p[2])


def _body_frame(model: pin.Model, link: str, what: str, where: str, urdf_where: str) -> pin.Frame:
    if not model.existBodyName(link):
        raise _fail(f"{what} link {link!r} does not exist in the URDF {urdf_where}", where, _REGENERATE)
    return model.frames[model.getBodyId(link)]


def _named_frame(
    model: pin.Model,
    frame: str,
    link: pin.Frame,
    point: tuple[float, float, float],
    what: str,
    where: str,
    urdf_where: str,
) -> int:
    if not model.existFrame(frame):
        raise _fail(f"{what} frame {frame!r} does not exist in the URDF {urdf_where}", where, _REGENERATE)
    fid = frame_id(model, frame)
    f = model.frames[fid]
    expected = link.placement.act(np.asarray(point))
    if f.parentJoint != link.parentJoint or not np.allclose(f.placement.translation, expected, rtol=0.0, atol=1e-12):
        raise _fail(
            f"{what} frame {frame!r} is not at point {list(point)} of link {link.name!r} in the URDF {urdf_where}",
            where,
            _REGENERATE,
        )
    return int(fid)


def _parse_urdf(urdf_text: str, urdf_where: str) -> tuple[pin.Model, pin.GeometryModel]:
    try:
        model = pin.buildModelFromXML(urdf_text)
        visual = pin.buildGeomFromUrdfString(model, urdf_text, pin.GeometryType.VISUAL)
    except (RuntimeError, ValueError) as e:
        raise ModelFileError(f"{urdf_where}: Pinocchio cannot parse the URDF ({e}). {_REGENERATE}") from e
    return model, visual


def _closures(
    model: pin.Model, sidecar: Mapping[str, Any], where: str, urdf_where: str
) -> tuple[list[Closure], list[pin.RigidConstraintModel]]:
    """The sidecar's closures and their ``CONTACT_3D`` constraint models (frames checked)."""
    closures, models = [], []
    for k, c in enumerate(_require(sidecar, "closures", where)):
        w = f"{where}, closures[{k}]"
        fields = {n: _require(c, n, w) for n in ("name", "loop", "leg", "link1", "frame1", "link2", "frame2")}
        closure = Closure(
            point1=_point(_require(c, "point1", w), "point1", w),
            point2=_point(_require(c, "point2", w), "point2", w),
            **fields,
        )
        link1 = _body_frame(model, closure.link1, "link1", w, urdf_where)
        link2 = _body_frame(model, closure.link2, "link2", w, urdf_where)
        f1 = model.frames[_named_frame(model, closure.frame1, link1, closure.point1, "frame1", w, urdf_where)]
        f2 = model.frames[_named_frame(model, closure.frame2, link2, closure.point2, "frame2", w, urdf_where)]
        closures.append(closure)
        models.append(
            constraints.coincidence(model, f1.parentJoint, f1.placement, f2.parentJoint, f2.placement, closure.name)
        )
    return closures, models


def _feet(
    model: pin.Model, sidecar: Mapping[str, Any], where: str, urdf_where: str
) -> tuple[dict[str, Foot], dict[str, int]]:
    """The sidecar's feet and their frame ids (checked against the URDF)."""
    feet: dict[str, Foot] = {}
    foot_ids: dict[str, int] = {}
    for leg, f in _require(sidecar, "feet", where).items():
        w = f"{where}, feet[{leg!r}]"
        foot = Foot(leg, _require(f, "link", w), _point(_require(f, "point", w), "point", w), _require(f, "frame", w))
        link = _body_frame(model, foot.link, "foot", w, urdf_where)
        foot_ids[leg] = _named_frame(model, foot.frame, link, foot.point, "foot", w, urdf_where)
        feet[leg] = foot
    return feet, foot_ids


def _check_named_joints(
    joint_ids: Mapping[str, int], actuated: str, cmap: Mapping[str, Any], where: str, urdf_where: str
) -> None:
    named = [actuated, *_require(cmap, "base", where), _require(cmap, "crank", where)]
    for leg_map in _require(cmap, "legs", where).values():
        named += [v for k, v in leg_map.items() if k not in ("crank_offset", "y_offset")]
    for name in named:
        if name not in joint_ids:
            raise _fail(f"joint {name!r} does not exist in the URDF {urdf_where}", where, _REGENERATE)


def _reference(
    model: pin.Model, joint_ids: Mapping[str, int], idx_q: Mapping[str, int], sidecar: Mapping[str, Any], where: str
) -> ReferenceConfiguration:
    """The sidecar's reference configuration (every URDF joint given, no other)."""
    ref = _require(sidecar, "reference_configuration", where)
    joints = {str(k): float(v) for k, v in _require(ref, "joints", f"{where}, reference_configuration").items()}
    missing = sorted(set(joint_ids) - set(joints))
    unknown = sorted(set(joints) - set(joint_ids))
    if missing or unknown:
        raise _fail(f"reference_configuration.joints: missing {missing}, not in the URDF {unknown}", where, _REGENERATE)
    return ReferenceConfiguration(
        q_i=float(_require(ref, "q_i", where)),
        q_m=float(_require(ref, "q_m", where)),
        step_length=float(_require(ref, "step_length", where)),
        step_length_rule=str(ref.get("step_length_rule", "")),
        joints=MappingProxyType(joints),
        q=q_of_joint_values(model, joint_ids, idx_q, joints),
    )


def _robot_from_texts(
    urdf_text: str,
    sidecar: Mapping[str, Any],
    design: BipedDesign | None,
    urdf_where: str,
    where: str,
    urdf_path: Path | None = None,
    closures_path: Path | None = None,
) -> RobotModel:
    if sidecar.get("format") != SIDECAR_FORMAT:
        raise _fail(
            f"unsupported format {sidecar.get('format')!r} (this biped_pin reads {SIDECAR_FORMAT!r})",
            where,
            "Regenerate the files with this version of biped_pin",
        )
    model, visual = _parse_urdf(urdf_text, urdf_where)
    kind = _require(sidecar, "kind", where)
    if kind not in ("biped", "leg"):
        raise _fail(f"kind must be 'biped' or 'leg', got {kind!r}", where, _REGENERATE)
    try:
        geometry = LegGeometry(**_require(sidecar, "geometry", where))
    except (TypeError, DesignError) as e:
        raise _fail(f"invalid geometry ({e})", where, _REGENERATE) from e
    closures, constraint_models = _closures(model, sidecar, where, urdf_where)
    feet, foot_ids = _feet(model, sidecar, where, urdf_where)
    joint_ids = {name: jid for jid, name in enumerate(model.names) if jid > 0}
    idx_q = {n: int(model.joints[j].idx_q) for n, j in joint_ids.items()}
    actuated = _require(sidecar, "actuated_joint", where)
    cmap = _require(sidecar, "configuration_map", where)
    _check_named_joints(joint_ids, actuated, cmap, where, urdf_where)
    robot = RobotModel(
        model=model,
        visual_model=visual,
        kind=kind,
        geometry=geometry,
        closures=tuple(closures),
        constraint_models=tuple(constraint_models),
        feet=MappingProxyType(feet),
        foot_frame_ids=MappingProxyType(foot_ids),
        joint_ids=MappingProxyType(joint_ids),
        idx_q=MappingProxyType(idx_q),
        idx_v=MappingProxyType({n: int(model.joints[j].idx_v) for n, j in joint_ids.items()}),
        actuated_joint=actuated,
        configuration_map=MappingProxyType(dict(cmap)),
        reference=_reference(model, joint_ids, idx_q, sidecar, where),
        design=design,
        urdf_path=urdf_path,
        closures_path=closures_path,
    )
    residuals = closure_residuals(robot, robot.reference.q)
    worst = max(residuals, key=residuals.__getitem__)
    if residuals[worst] > REFERENCE_CLOSURE_TOL:
        raise ModelFileError(
            f"{where}: the reference configuration does not close the loops ({worst}: residual "
            f"{residuals[worst]:.3g} m > {REFERENCE_CLOSURE_TOL:g} m) with the URDF {urdf_where}. The URDF and the "
            f"sidecar come from different designs; {_REGENERATE.lower()}"
        )
    return robot


@door(design=(BipedDesign, None), kind=str)
def build_robot_model(design: BipedDesign | None = None, kind: Kind = "biped") -> RobotModel:
    """Builds the Pinocchio model of ``design`` in memory (no files).

    Args:
        design: The biped (None: the paper's design).
        kind: ``"biped"`` (planar base, both legs) or ``"leg"`` (body fixed, right leg).
    """
    design = design or paper_design()
    if kind not in ("biped", "leg"):
        raise ValueError(f"kind must be 'biped' or 'leg', got {kind!r}")
    label = f"<generated {kind} of {design.name!r}>"
    return _robot_from_texts(model_urdf(design, kind), model_closures(design, kind), design, label, label)


def load_robot_model(urdf_path: str | Path, closures_path: str | Path) -> RobotModel:
    """Loads a model from a URDF and its closures sidecar, checking that they agree.

    Raises:
        ModelFileError: A file is missing or malformed, the sidecar names a link, frame or joint
            the URDF lacks, or the sidecar's reference configuration does not close the loops.
    """
    urdf_path, closures_path = Path(urdf_path), Path(closures_path)
    urdf_text = read_text(urdf_path, ModelFileError, "the URDF")
    try:
        sidecar = json.loads(read_text(closures_path, ModelFileError, "the closures sidecar"))
    except json.JSONDecodeError as e:
        raise ModelFileError(f"{closures_path}: not valid JSON ({e}). {_REGENERATE}") from e
    if not isinstance(sidecar, dict):
        raise ModelFileError(f"{closures_path}: the sidecar must be a JSON object. {_REGENERATE}")
    return _robot_from_texts(urdf_text, sidecar, None, str(urdf_path), str(closures_path), urdf_path, closures_path)
