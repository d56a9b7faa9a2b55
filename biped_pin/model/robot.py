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

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from biped_pin.mechanism.design import BipedDesign
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.joint_map import Kind, joint_coordinates

__all__ = [
    "RobotModel",
    "Closure",
    "Foot",
    "ReferenceConfiguration",
    "assemble_configuration",
    "assemble_leg_configuration",
    "configuration_jacobian",
    "configuration_from_joint_values",
    "joint_values",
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


# --------------------------------------------------------------------------- configurations


def configuration_from_joint_values(robot: RobotModel, values: Mapping[str, ArrayLike]) -> FloatArray:
    """Pinocchio configuration(s) S + (nq,) from joint values of shape S [rad or m], read-only.

    Continuous joints get (cos, sin); joints not in ``values`` keep their neutral value.
    """
    return q_of_joint_values(robot.model, robot.joint_ids, robot.idx_q, values)


def q_of_joint_values(
    model: pin.Model, joint_ids: Mapping[str, int], idx_q: Mapping[str, int], values: Mapping[str, ArrayLike]
) -> FloatArray:
    shape = np.broadcast_shapes(*(np.shape(v) for v in values.values())) if values else ()
    q = np.broadcast_to(np.asarray(pin.neutral(model), float), shape + (model.nq,)).copy()
    for name, value in values.items():
        i = idx_q[name]
        nq = model.joints[joint_ids[name]].nq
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
