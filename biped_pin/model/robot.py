r"""Pinocchio model of a biped (or one leg): open tree, loop closures and the reduced-coordinate map.

:class:`RobotModel` bundles the ``pin.Model`` of the generated open-tree URDF
(:mod:`biped_pin.model.urdf`), its visual ``pin.GeometryModel`` (primitives only), the loop closures
read from the sidecar and their ``pin.RigidConstraintModel`` s (``CONTACT_3D`` between the
parent joints of the two cut frames, ``ReferenceFrame.LOCAL``), the feet and joint indices.

Configuration layout: Pinocchio orders the joints of a URDF depth-first with siblings sorted
by name, not in file order, and a continuous joint (``crank``, ``{leg}_femur_coupler``,
``{leg}_tibia_coupler``) has ``nq = 2`` (cos, sin) and ``nv = 1``. The paper biped therefore
has ``nq = 17``, ``nv = 12`` (base 3, crank 1, 4 per leg) and one leg model ``nq = 8``,
``nv = 5``. Always address coordinates through :attr:`RobotModel.idx_q` / :attr:`RobotModel.idx_v`
and move along the manifold with ``pin.integrate`` / ``pin.difference``.

The closed-chain configuration follows analytically from the reduced coordinates
``(q_i, q_m)`` (:func:`assemble_configuration`, :func:`configuration_jacobian`);
:func:`project_configuration` (damped Gauss-Newton) is only a fallback for configurations that
do not come from the kinematics. Note for the leg model: its root link ``body`` is fixed to
Pinocchio's universe, so ``pin.computeTotalMass`` does not count the body's mass there.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from biped_pin._common import read_text
from biped_pin.errors import DesignError, ModelFileError, ProjectionError
from biped_pin.mechanism.design import BipedDesign, paper_design
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.model.urdf import SIDECAR_FORMAT, Kind, joint_coordinates, model_closures, model_urdf

__all__ = [
    "RobotModel",
    "Closure",
    "Foot",
    "ReferenceConfiguration",
    "build_robot_model",
    "load_robot_model",
    "assemble_configuration",
    "assemble_leg_configuration",
    "configuration_jacobian",
    "configuration_from_joint_values",
    "joint_values",
    "stance_contact_model",
    "constraint_residual",
    "constraint_jacobian",
    "project_configuration",
    "closure_residuals",
    "frame_positions_world",
    "frame_id",
]

FloatArray = NDArray[np.float64]

#: Largest loop-closure residual accepted for a sidecar's reference configuration [m].
REFERENCE_CLOSURE_TOL: float = 1e-9


@dataclass(frozen=True)
class Closure:
    """One loop closure: ``point1`` on ``link1`` coincides with ``point2`` on ``link2``.

    Attributes:
        name: Closure name, e.g. ``"right_femur_closure"``.
        loop: ``"femur"`` (loop (14), point D) or ``"tibia"`` (loop (16), point F).
        leg: ``"right"`` or ``"left"``.
        link1: Link on the first side of the cut.
        point1: The cut point in ``link1``'s frame (3,) [m].
        frame1: Name of the frame at ``point1``.
        link2: Link on the second side.
        point2: The cut point in ``link2``'s frame (3,) [m].
        frame2: Name of the frame at ``point2``.
    """

    name: str
    loop: str
    leg: str
    link1: str
    point1: tuple[float, float, float]
    frame1: str
    link2: str
    point2: tuple[float, float, float]
    frame2: str


@dataclass(frozen=True)
class Foot:
    """A foot: contact point ``point`` (3,) [m] on ``link``, marked by ``frame``."""

    leg: str
    link: str
    point: tuple[float, float, float]
    frame: str


@dataclass(frozen=True)
class ReferenceConfiguration:
    """Assembled configuration recorded in the sidecar (right leg in stance, level double support).

    Attributes:
        q_i: Stance crank angle [rad].
        q_m: Stance femur angle [rad].
        step_length: Step length of the double support [m].
        step_length_rule: How the step length was chosen ("requested" or the fallback rule).
        joints: Joint name -> value [rad or m].
        q: The same as a Pinocchio configuration (nq,), read-only.
    """

    q_i: float
    q_m: float
    step_length: float
    step_length_rule: str
    joints: Mapping[str, float]
    q: FloatArray


@dataclass(frozen=True)
class RobotModel:
    """Pinocchio model of an open-tree biped or leg with its loop closures.

    Attributes:
        model: The open-tree ``pin.Model``.
        visual_model: Visual geometry (boxes, cylinders, spheres) from the URDF.
        kind: ``"biped"`` (planar base x, z, pitch) or ``"leg"`` (body fixed).
        geometry: Leg geometry the model was generated from (from the sidecar).
        closures: The loop closures, two per leg.
        constraint_models: One ``CONTACT_3D`` ``pin.RigidConstraintModel`` per closure, same order.
        feet: Leg -> foot.
        foot_frame_ids: Leg -> Pinocchio frame id of the foot.
        joint_ids: Joint name -> Pinocchio joint id (movable joints).
        idx_q: Joint name -> first index in q.
        idx_v: Joint name -> index in v.
        actuated_joint: Name of the motor-driven joint (``"crank"``).
        configuration_map: The sidecar's map: base joints, crank, per-leg joints and offsets.
        reference: Assembled reference configuration.
        design: The design, when built from one (None when loaded from files).
        urdf_path: File the model was loaded from, or None.
        closures_path: Sidecar file, or None.
    """

    model: pin.Model
    visual_model: pin.GeometryModel
    kind: Kind
    geometry: LegGeometry
    closures: tuple[Closure, ...]
    constraint_models: tuple[pin.RigidConstraintModel, ...]
    feet: Mapping[str, Foot]
    foot_frame_ids: Mapping[str, int]
    joint_ids: Mapping[str, int]
    idx_q: Mapping[str, int]
    idx_v: Mapping[str, int]
    actuated_joint: str
    configuration_map: Mapping[str, Any]
    reference: ReferenceConfiguration
    design: BipedDesign | None = None
    urdf_path: Path | None = None
    closures_path: Path | None = None

    @property
    def nq(self) -> int:
        """Size of the configuration vector."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Size of the velocity vector."""
        return int(self.model.nv)

    @property
    def legs(self) -> tuple[str, ...]:
        """Legs of the model, in the sidecar's order."""
        return tuple(self.feet)

    def constraint_model_vector(
        self, extra: Sequence[pin.RigidConstraintModel] = ()
    ) -> pin.StdVec_RigidConstraintModel:
        """The closures (and ``extra``, e.g. a stance contact) as Pinocchio's std::vector."""
        return pin.StdVec_RigidConstraintModel(list(self.constraint_models) + list(extra))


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
    try:
        model = pin.buildModelFromXML(urdf_text)
        visual = pin.buildGeomFromUrdfString(model, urdf_text, pin.GeometryType.VISUAL)
    except (RuntimeError, ValueError) as e:
        raise ModelFileError(f"{urdf_where}: Pinocchio cannot parse the URDF ({e}). {_REGENERATE}") from e
    kind = _require(sidecar, "kind", where)
    if kind not in ("biped", "leg"):
        raise _fail(f"kind must be 'biped' or 'leg', got {kind!r}", where, _REGENERATE)
    try:
        geometry = LegGeometry(**_require(sidecar, "geometry", where))
    except (TypeError, DesignError) as e:
        raise _fail(f"invalid geometry ({e})", where, _REGENERATE) from e

    closures, constraints = [], []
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
        cm = pin.RigidConstraintModel(
            pin.ContactType.CONTACT_3D,
            model,
            f1.parentJoint,
            f1.placement,
            f2.parentJoint,
            f2.placement,
            pin.ReferenceFrame.LOCAL,
        )
        cm.name = closure.name
        closures.append(closure)
        constraints.append(cm)

    feet, foot_ids = {}, {}
    for leg, f in _require(sidecar, "feet", where).items():
        w = f"{where}, feet[{leg!r}]"
        foot = Foot(leg, _require(f, "link", w), _point(_require(f, "point", w), "point", w), _require(f, "frame", w))
        link = _body_frame(model, foot.link, "foot", w, urdf_where)
        foot_ids[leg] = _named_frame(model, foot.frame, link, foot.point, "foot", w, urdf_where)
        feet[leg] = foot

    joint_ids = {name: jid for jid, name in enumerate(model.names) if jid > 0}
    actuated = _require(sidecar, "actuated_joint", where)
    cmap = _require(sidecar, "configuration_map", where)
    named = [actuated, *_require(cmap, "base", where), _require(cmap, "crank", where)]
    for leg_map in _require(cmap, "legs", where).values():
        named += [v for k, v in leg_map.items() if k not in ("crank_offset", "y_offset")]
    for name in named:
        if name not in joint_ids:
            raise _fail(f"joint {name!r} does not exist in the URDF {urdf_where}", where, _REGENERATE)
    robot_args = dict(
        model=model,
        visual_model=visual,
        kind=kind,
        geometry=geometry,
        closures=tuple(closures),
        constraint_models=tuple(constraints),
        feet=MappingProxyType(feet),
        foot_frame_ids=MappingProxyType(foot_ids),
        joint_ids=MappingProxyType(joint_ids),
        idx_q=MappingProxyType({n: int(model.joints[j].idx_q) for n, j in joint_ids.items()}),
        idx_v=MappingProxyType({n: int(model.joints[j].idx_v) for n, j in joint_ids.items()}),
        actuated_joint=actuated,
        configuration_map=MappingProxyType(dict(cmap)),
        design=design,
        urdf_path=urdf_path,
        closures_path=closures_path,
    )

    ref = _require(sidecar, "reference_configuration", where)
    joints = {str(k): float(v) for k, v in _require(ref, "joints", f"{where}, reference_configuration").items()}
    missing = sorted(set(joint_ids) - set(joints))
    unknown = sorted(set(joints) - set(joint_ids))
    if missing or unknown:
        raise _fail(f"reference_configuration.joints: missing {missing}, not in the URDF {unknown}", where, _REGENERATE)
    placeholder = ReferenceConfiguration(0.0, 0.0, 0.0, "", MappingProxyType(joints), np.zeros(0))
    robot = RobotModel(reference=placeholder, **robot_args)  # type: ignore[arg-type]
    q_ref = configuration_from_joint_values(robot, joints)
    reference = ReferenceConfiguration(
        q_i=float(_require(ref, "q_i", where)),
        q_m=float(_require(ref, "q_m", where)),
        step_length=float(_require(ref, "step_length", where)),
        step_length_rule=str(ref.get("step_length_rule", "")),
        joints=MappingProxyType(joints),
        q=q_ref,
    )
    robot = RobotModel(reference=reference, **robot_args)  # type: ignore[arg-type]
    residuals = closure_residuals(robot, q_ref)
    worst = max(residuals, key=residuals.__getitem__)
    if residuals[worst] > REFERENCE_CLOSURE_TOL:
        raise ModelFileError(
            f"{where}: the reference configuration does not close the loops ({worst}: residual "
            f"{residuals[worst]:.3g} m > {REFERENCE_CLOSURE_TOL:g} m) with the URDF {urdf_where}. The URDF and the "
            f"sidecar come from different designs; {_REGENERATE.lower()}"
        )
    return robot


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


# --------------------------------------------------------------------------- configurations


def configuration_from_joint_values(robot: RobotModel, values: Mapping[str, ArrayLike]) -> FloatArray:
    """Pinocchio configuration(s) S + (nq,) from joint values of shape S [rad or m], read-only.

    Continuous joints get (cos, sin); joints not in ``values`` keep their neutral value.
    """
    shape = np.broadcast_shapes(*(np.shape(v) for v in values.values())) if values else ()
    q = np.broadcast_to(np.asarray(pin.neutral(robot.model), float), shape + (robot.nq,)).copy()
    for name, value in values.items():
        i = robot.idx_q[name]
        nq = robot.model.joints[robot.joint_ids[name]].nq
        value = np.asarray(value, float)
        if nq == 1:
            q[..., i] = value
        elif nq == 2:
            q[..., i], q[..., i + 1] = np.cos(value), np.sin(value)
        else:
            raise ValueError(f"joint {name!r} has nq = {nq}; only 1-DOF joints are supported")
    q.setflags(write=False)
    return q


def joint_values(robot: RobotModel, q: ArrayLike) -> dict[str, float]:
    """Joint name -> value [rad or m] of a configuration (nq,) (inverse of the above)."""
    q = np.asarray(q, dtype=float)
    out = {}
    for name, jid in robot.joint_ids.items():
        i = robot.idx_q[name]
        out[name] = float(q[i]) if robot.model.joints[jid].nq == 1 else math.atan2(q[i + 1], q[i])
    return out


def assemble_configuration(
    robot: RobotModel,
    q_i: ArrayLike,
    q_m: ArrayLike | None = None,
    stance: str = "right",
    stance_foot: tuple[float, float] = (0.0, 0.0),
) -> FloatArray:
    """Closed-chain configuration (nq,) from the reduced coordinates, analytically.

    Args:
        robot: The model.
        q_i: Body-relative crank angle of the stance leg [rad]. With ``stance="left"`` the
            ``crank`` joint (the right leg's crank angle) is ``q_i - pi``. For a leg model: the
            leg's crank angle.
        q_m: Absolute angle of the stance femur [rad] (biped; ignored for a leg model).
        stance: Stance leg, ``"right"`` or ``"left"`` (a leg model has only ``"right"``).
        stance_foot: World (x, z) of the stance foot [m] (biped only).

    Returns:
        The configuration (nq,); vectorised: array inputs of shape S give S + (nq,).
    """
    values, _ = joint_coordinates(robot.geometry, q_i, q_m, stance=stance, stance_foot=stance_foot, kind=robot.kind)
    return configuration_from_joint_values(robot, values)


def assemble_leg_configuration(robot: RobotModel, q_i: float) -> FloatArray:
    """Configuration (nq,) of a leg model (body fixed) at crank angle ``q_i`` [rad]."""
    if robot.kind != "leg":
        raise ValueError("assemble_leg_configuration needs a leg model (build_robot_model(kind='leg'))")
    return assemble_configuration(robot, q_i)


def configuration_jacobian(
    robot: RobotModel,
    q_i: ArrayLike,
    q_m: ArrayLike | None = None,
    stance: str = "right",
    stance_foot: tuple[float, float] = (0.0, 0.0),
) -> FloatArray:
    r"""Tangent map :math:`S = \partial q_{full} / \partial (q_i, q_m)`, shape (nv, 2).

    For a leg model the shape is (nv, 1) (derivative with respect to q_i only). The columns
    span the null space of the closures' (and the stance contact's) constraint Jacobian, so
    ``v = S @ (dq_i, dq_m)`` for every admissible velocity. Vectorised: inputs of shape S give
    S + (nv, 2).
    """
    _, rates = joint_coordinates(robot.geometry, q_i, q_m, stance=stance, stance_foot=stance_foot, kind=robot.kind)
    first = next(iter(rates.values()))
    s = np.zeros(first.shape[:-1] + (robot.nv, first.shape[-1]))
    for name, rate in rates.items():
        s[..., robot.idx_v[name], :] = rate
    s.setflags(write=False)
    return s


# --------------------------------------------------------------------------- constraints


def stance_contact_model(
    robot: RobotModel, leg: str = "right", foot_position: tuple[float, float] = (0.0, 0.0)
) -> pin.RigidConstraintModel:
    """``CONTACT_3D`` constraint pinning ``leg``'s foot to the world point (x, z) = ``foot_position`` [m].

    The foot keeps its model y offset (the world point is at the foot frame's y).
    """
    if leg not in robot.feet:
        raise ValueError(f"leg must be one of {robot.legs}, got {leg!r}")
    frame = robot.model.frames[robot.foot_frame_ids[leg]]
    y = _frame_y(robot, leg)
    world = pin.SE3(np.eye(3), np.array([float(foot_position[0]), y, float(foot_position[1])]))
    cm = pin.RigidConstraintModel(
        pin.ContactType.CONTACT_3D, robot.model, frame.parentJoint, frame.placement, 0, world, pin.ReferenceFrame.LOCAL
    )
    cm.name = f"{leg}_foot_contact"
    return cm


def _frame_y(robot: RobotModel, leg: str) -> float:
    """World y of a leg's foot (constant: every joint axis is along y)."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.reference.q)
    return float(data.oMf[robot.foot_frame_ids[leg]].translation[1])


def _point_world(data: pin.Data, joint: int, placement: pin.SE3) -> FloatArray:
    return data.oMi[joint].act(placement.translation) if joint > 0 else placement.translation.copy()


def constraint_residual(
    robot: RobotModel, q: ArrayLike, constraint_models: Sequence[pin.RigidConstraintModel] | None = None
) -> FloatArray:
    """Stacked world-frame point differences ``p1 - p2`` (3 k,) [m] of ``CONTACT_3D`` constraints."""
    models = robot.constraint_models if constraint_models is None else constraint_models
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, np.asarray(q, float))
    return _residual(data, models)


def _residual(data: pin.Data, models: Sequence[pin.RigidConstraintModel]) -> FloatArray:
    parts = [
        _point_world(data, cm.joint1_id, cm.joint1_placement) - _point_world(data, cm.joint2_id, cm.joint2_placement)
        for cm in models
    ]
    return np.concatenate(parts) if parts else np.zeros(0)


def _jacobian(robot: RobotModel, data: pin.Data, models: Sequence[pin.RigidConstraintModel]) -> FloatArray:
    """World-aligned Jacobian (3 k, nv) of the residual; needs computeJointJacobians first."""
    rows = []
    for cm in models:
        j = np.zeros((3, robot.nv))
        for joint, placement, sign in (
            (cm.joint1_id, cm.joint1_placement, 1.0),
            (cm.joint2_id, cm.joint2_placement, -1.0),
        ):
            if joint > 0:
                j += (
                    sign
                    * pin.getFrameJacobian(robot.model, data, joint, placement, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[
                        :3
                    ]
                )
        rows.append(j)
    return np.vstack(rows) if rows else np.zeros((0, robot.nv))


def constraint_jacobian(
    robot: RobotModel, q: ArrayLike, constraint_models: Sequence[pin.RigidConstraintModel] | None = None
) -> FloatArray:
    """Jacobian (3 k, nv) of :func:`constraint_residual`, world-aligned rows (x, y, z per constraint).

    The y rows are identically zero in this planar model (the redundant out-of-plane rows).
    """
    models = robot.constraint_models if constraint_models is None else constraint_models
    data = robot.model.createData()
    pin.computeJointJacobians(robot.model, data, np.asarray(q, float))
    return _jacobian(robot, data, models)


def project_configuration(
    robot: RobotModel,
    q0: ArrayLike,
    constraint_models: Sequence[pin.RigidConstraintModel] | None = None,
    *,
    tol: float = 1e-12,
    max_iter: int = 50,
    rcond: float = 1e-10,
) -> FloatArray:
    """Projects ``q0`` (nq,) onto the constraint manifold by damped Gauss-Newton (a fallback).

    Each step solves ``J dq = -e`` in the least-squares, minimum-norm sense (SVD pseudo-inverse:
    the out-of-plane rows of a planar ``CONTACT_3D`` constraint are zero, so J is rank deficient),
    halves the step until the residual decreases, and integrates on the configuration manifold.
    Prefer :func:`assemble_configuration`, which is exact.

    Args:
        robot: The model.
        q0: Start configuration (nq,).
        constraint_models: ``CONTACT_3D`` constraints to satisfy (default: the loop closures);
            add :func:`stance_contact_model` to also pin a foot.
        tol: Largest accepted point residual [m] (max norm over the constraints).
        max_iter: Largest number of Newton steps.
        rcond: Relative singular-value cut-off of the pseudo-inverse.

    Returns:
        The projected configuration (nq,).

    Raises:
        ProjectionError: No convergence within ``max_iter`` steps (gives the final residual).
    """
    models = list(robot.constraint_models if constraint_models is None else constraint_models)
    model, data = robot.model, robot.model.createData()
    q = np.array(q0, dtype=float)
    if q.shape != (model.nq,):
        raise ValueError(f"q0 must have shape ({model.nq},), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("q0 must be finite")
    q = pin.normalize(model, q)  # (cos, sin) pairs of continuous joints back on the unit circle

    def worst(e: FloatArray) -> float:
        return float(np.max(np.linalg.norm(e.reshape(-1, 3), axis=1))) if e.size else 0.0

    pin.computeJointJacobians(model, data, q)
    e = _residual(data, models)
    iterations = 0
    while not worst(e) <= tol:  # also stops on NaN
        if iterations >= max_iter:
            names = ", ".join(cm.name or "?" for cm in models)
            raise ProjectionError(
                f"projection onto the constraints ({names}) did not converge in {max_iter} iterations: "
                f"residual {worst(e):.3g} m > tol {tol:g} m. The constraints may be unreachable from q0 "
                "(or at all); start from assemble_configuration, or raise max_iter/tol."
            )
        iterations += 1
        dq = np.linalg.lstsq(_jacobian(robot, data, models), -e, rcond=rcond)[0]
        step, current = 1.0, np.linalg.norm(e)
        while True:
            q_new = pin.integrate(model, q, step * dq)
            pin.computeJointJacobians(model, data, q_new)
            e_new = _residual(data, models)
            if np.linalg.norm(e_new) < current or step < 1e-6 or not np.all(np.isfinite(e_new)):
                break
            step *= 0.5
        q, e = q_new, e_new
    q.setflags(write=False)
    return q


def frame_id(model: pin.Model, name: str) -> int:
    """Frame id of ``name``, preferring the link (BODY) frame when a joint has the same name.

    ``model.getFrameId(name)`` raises ValueError for names like ``"crank"`` that are both a
    joint and a link of the URDF.
    """
    if model.existFrame(name, pin.FrameType.BODY):
        return int(model.getFrameId(name, pin.FrameType.BODY))
    if not model.existFrame(name):
        raise KeyError(f"no frame named {name!r} in model {model.name!r}")
    return int(model.getFrameId(name))


def frame_positions_world(robot: RobotModel, q: ArrayLike, frames: Sequence[str]) -> dict[str, FloatArray]:
    """World positions (3,) [m] of named frames (Pinocchio forward kinematics).

    A name that is both a joint and a link resolves to the link (same origin).
    """
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.asarray(q, float))
    return {f: np.array(data.oMf[frame_id(robot.model, f)].translation) for f in frames}


def closure_residuals(robot: RobotModel, q: ArrayLike) -> dict[str, float]:
    """Closure name -> distance [m] between the two cut frames, by Pinocchio forward kinematics.

    Independent of the analytical kinematics and of the constraint models: it uses the frames
    named in the sidecar.
    """
    model, data = robot.model, robot.model.createData()
    pin.forwardKinematics(model, data, np.asarray(q, float))
    pin.updateFramePlacements(model, data)
    return {
        c.name: float(
            np.linalg.norm(
                data.oMf[frame_id(model, c.frame1)].translation - data.oMf[frame_id(model, c.frame2)].translation
            )
        )
        for c in robot.closures
    }
