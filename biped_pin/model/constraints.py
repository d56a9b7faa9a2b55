"""The one constraint layer over a ``pin.Model``: point constraints, their residuals, Jacobians, drifts.

Loop closures and foot contacts are ``CONTACT_3D`` :class:`pinocchio.RigidConstraintModel` s
(a point on ``joint1`` coincides with a point on ``joint2``; joint 0 is the world). Both model
wrappers, :class:`~biped_pin.model.robot.RobotModel` (the exported files) and
:class:`~biped_pin.model.walker.Walker` (the dynamics), evaluate them here. In this planar model
the y rows are identically zero (the redundant out-of-plane rows); :data:`IN_PLANE` selects (x, z).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Rows (x, z) of a world-frame 3-vector: the sagittal plane.
IN_PLANE: list[int] = [0, 2]


def point_world(data: pin.Data, joint: int, placement: pin.SE3) -> FloatArray:
    """World position (3,) [m] of a point fixed on ``joint`` (needs forward kinematics on ``data``)."""
    return data.oMi[joint].act(placement.translation) if joint > 0 else placement.translation.copy()


def point_jacobian(model: pin.Model, data: pin.Data, joint: int, placement: pin.SE3) -> FloatArray:
    """World-aligned linear Jacobian (3, nv) of a point fixed on ``joint`` (needs joint Jacobians)."""
    if joint == 0:
        return np.zeros((3, model.nv))
    return pin.getFrameJacobian(model, data, joint, placement, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]


def point_drift(data: pin.Data, joint: int, placement: pin.SE3) -> FloatArray:
    """World classical acceleration (3,) of a point for zero joint acceleration: dJ/dt v.

    Needs ``pin.forwardKinematics(model, data, q, v, 0)`` on ``data``.
    """
    if joint == 0:
        return np.zeros(3)
    # World spatial acceleration of the joint; the point's classical acceleration adds omega x v.
    a = data.oMi[joint].act(data.a[joint])
    v = data.oMi[joint].act(data.v[joint])
    p = data.oMi[joint].act(placement.translation)
    lin_a = a.linear + np.cross(a.angular, p)
    lin_v = v.linear + np.cross(v.angular, p)
    return lin_a + np.cross(v.angular, lin_v)


def residual(data: pin.Data, models: Sequence[pin.RigidConstraintModel]) -> FloatArray:
    """Stacked world-frame point differences ``p1 - p2`` (3 k,) [m]."""
    parts = [
        point_world(data, cm.joint1_id, cm.joint1_placement) - point_world(data, cm.joint2_id, cm.joint2_placement)
        for cm in models
    ]
    return np.concatenate(parts) if parts else np.zeros(0)


def jacobian(model: pin.Model, data: pin.Data, models: Sequence[pin.RigidConstraintModel]) -> FloatArray:
    """World-aligned Jacobian (3 k, nv) of :func:`residual` (needs ``computeJointJacobians``)."""
    rows = [
        point_jacobian(model, data, cm.joint1_id, cm.joint1_placement)
        - point_jacobian(model, data, cm.joint2_id, cm.joint2_placement)
        for cm in models
    ]
    return np.vstack(rows) if rows else np.zeros((0, model.nv))


def drift(data: pin.Data, models: Sequence[pin.RigidConstraintModel]) -> FloatArray:
    """dJ/dt v (3 k,) of :func:`residual` (needs forward kinematics with v and zero a)."""
    parts = [
        point_drift(data, cm.joint1_id, cm.joint1_placement) - point_drift(data, cm.joint2_id, cm.joint2_placement)
        for cm in models
    ]
    return np.concatenate(parts) if parts else np.zeros(0)


def coincidence(
    model: pin.Model, joint1: int, placement1: pin.SE3, joint2: int, placement2: pin.SE3, name: str
) -> pin.RigidConstraintModel:
    """``CONTACT_3D``: the point ``placement1`` on ``joint1`` coincides with ``placement2`` on ``joint2``."""
    cm = pin.RigidConstraintModel(
        pin.ContactType.CONTACT_3D, model, joint1, placement1, joint2, placement2, pin.ReferenceFrame.LOCAL
    )
    cm.name = name
    return cm


def foot_contact(model: pin.Model, foot_frame: int, world_point: FloatArray, name: str) -> pin.RigidConstraintModel:
    """``CONTACT_3D`` pinning the foot frame's origin to ``world_point`` (3,) [m] (LOCAL frame)."""
    frame = model.frames[foot_frame]
    world = pin.SE3(np.eye(3), np.asarray(world_point, dtype=float).copy())
    return coincidence(model, frame.parentJoint, frame.placement, 0, world, name)
