"""Walkers to analyse: the paper biped from a design or from exported files, and any planar URDF."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from biped_pin._checks import PATH, door
from biped_pin.errors import ModelFileError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.mechanism.joint_map import BASE_JOINTS, LEG_CRANK_OFFSET
from biped_pin.model.robot import RobotModel, assemble_configuration
from biped_pin.model.robot_build import build_robot_model, load_robot_model
from biped_pin.model.walker import AssembleFn, CoordinateMap, Walker

FloatArray = NDArray[np.float64]


@door(design=(BipedDesign, None))
def paper_walker(design: BipedDesign | None = None) -> Walker:
    """The single-DOF biped of :mod:`biped_pin.model.robot` as a :class:`Walker`.

    q_i is the stance leg's body-relative crank angle (the ``crank`` joint for the right leg,
    ``crank + pi`` for the left), q_m the stance femur's absolute angle.
    """
    robot = build_robot_model(design, kind="biped")
    return walker_from_robot(robot)


def walker_from_robot(robot: RobotModel) -> Walker:
    """Wraps a biped :class:`biped_pin.model.robot.RobotModel` (from a design or from files)."""
    right, left = robot.legs

    def assemble(q_i: float, q_m: float, stance: str, foot: tuple[float, float]) -> FloatArray:
        return assemble_configuration(robot, q_i, q_m, stance=stance, stance_foot=foot)

    coordinates = {
        leg: CoordinateMap(
            stance=leg,
            swing=other,
            actuated_joint=robot.actuated_joint,
            q_i_sign=1.0,
            q_i_offset=float(LEG_CRANK_OFFSET[leg]),
            stance_link=f"{leg}_femur",
        )
        for leg, other in ((right, left), (left, right))
    }
    return Walker(
        name=robot.model.name or "biped",
        model=robot.model,
        closures=tuple(robot.constraint_models),
        foot_frames=MappingProxyType(dict(robot.foot_frame_ids)),
        coordinates=MappingProxyType(coordinates),
        assemble=assemble,
        reference_q=robot.reference.q,
        actuated_joint=robot.actuated_joint,
        design=robot.design,
        body_joint=BASE_JOINTS[-1],
    )


def build_walker(
    urdf_xml: str,
    *,
    feet: Mapping[str, str],
    coordinates: Mapping[str, CoordinateMap],
    reference_q: FloatArray,
    actuated_joint: str,
    closures: Sequence[tuple[str, str]] = (),
    name: str = "walker",
    assemble: AssembleFn | None = None,
) -> Walker:
    """A :class:`Walker` from any planar URDF: the generic entry point of the dynamics layers.

    Args:
        urdf_xml: URDF text of the open tree (planar base included, joints about -y).
        feet: Leg -> name of the frame at its contact point.
        coordinates: Stance leg -> its :class:`CoordinateMap`.
        reference_q: A configuration (nq,) near the walking poses (Newton's start).
        actuated_joint: The motor-driven joint.
        closures: Loop closures as pairs of frame names that must coincide.
        name: Label.
        assemble: Analytical (q_i, q_m) -> q map; None uses :func:`project_to_coordinates`.

    Raises:
        ModelFileError: the URDF does not parse, or a named frame or joint is missing.
    """
    try:
        model = pin.buildModelFromXML(urdf_xml)
    except (RuntimeError, ValueError) as e:
        raise ModelFileError(f"{name}: Pinocchio cannot parse the URDF ({e})") from e

    def frame(label: str, frame_name: str) -> pin.Frame:
        if not model.existFrame(frame_name):
            names = ", ".join(f.name for f in model.frames if f.type != pin.FrameType.JOINT)
            raise ModelFileError(f"{name}: {label} frame {frame_name!r} is not in the URDF; frames: {names}")
        matches = [f for f in model.frames if f.name == frame_name]
        return next((f for f in matches if f.type == pin.FrameType.BODY), matches[0])

    for joint in [actuated_joint] + [c.actuated_joint for c in coordinates.values()]:
        if not model.existJointName(joint):
            raise ModelFileError(f"{name}: joint {joint!r} is not in the URDF; joints: {', '.join(model.names[1:])}")
    models = []
    for first, second in closures:
        f1, f2 = frame("closure", first), frame("closure", second)
        cm = pin.RigidConstraintModel(
            pin.ContactType.CONTACT_3D,
            model,
            f1.parentJoint,
            f1.placement,
            f2.parentJoint,
            f2.placement,
            pin.ReferenceFrame.LOCAL,
        )
        cm.name = f"{first}={second}"
        models.append(cm)
    foot_ids = {}
    for leg, frame_name in feet.items():
        frame("foot", frame_name)
        foot_ids[leg] = next(i for i, f in enumerate(model.frames) if f.name == frame_name)
    for cmap in coordinates.values():
        frame("stance link", cmap.stance_link)
    q_ref = np.array(reference_q, dtype=float)
    if q_ref.shape != (model.nq,):
        raise ModelFileError(f"{name}: reference_q must have shape ({model.nq},), got {q_ref.shape}")
    q_ref.setflags(write=False)
    return Walker(
        name=name,
        model=model,
        closures=tuple(models),
        foot_frames=MappingProxyType(foot_ids),
        coordinates=MappingProxyType(dict(coordinates)),
        assemble=assemble,
        reference_q=q_ref,
        actuated_joint=actuated_joint,
    )


@door(urdf_path=PATH, closures_path=PATH)
def walker_from_files(urdf_path: str | Path, closures_path: str | Path) -> Walker:
    """The biped walker from an exported URDF + closures sidecar (``biped-pin export``)."""
    return walker_from_robot(load_robot_model(urdf_path, closures_path))
