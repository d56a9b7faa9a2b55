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
from numpy.typing import ArrayLike, NDArray

from biped_pin.errors import ProjectionError
from biped_pin.model.robot import RobotModel

FloatArray = NDArray[np.float64]

#: Rows (x, z) of a world-frame 3-vector: the sagittal plane.
IN_PLANE: list[int] = [0, 2]


def point_world(data: pin.Data, joint: int, placement: pin.SE3) -> FloatArray:
    """World position (3,) [m] of a point fixed on ``joint`` (needs forward kinematics on ``data``)."""
    result: FloatArray = data.oMi[joint].act(placement.translation) if joint > 0 else placement.translation.copy()
    return result


def point_jacobian(model: pin.Model, data: pin.Data, joint: int, placement: pin.SE3) -> FloatArray:
    """World-aligned linear Jacobian (3, nv) of a point fixed on ``joint`` (needs joint Jacobians)."""
    if joint == 0:
        return np.zeros((3, model.nv))
    result: FloatArray = pin.getFrameJacobian(model, data, joint, placement, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
    return result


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
    lin_a = a.linear + _cross(a.angular, p)
    lin_v = v.linear + _cross(v.angular, p)
    result: FloatArray = lin_a + _cross(v.angular, lin_v)
    return result


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """a x b of two 3-vectors (np.cross's general machinery costs ~20 us a call on this hot path)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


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


# --------------------------------------------------------------------------- on a RobotModel


def stance_contact_model(
    robot: RobotModel, leg: str = "right", foot_position: tuple[float, float] = (0.0, 0.0)
) -> pin.RigidConstraintModel:
    """``CONTACT_3D`` constraint pinning ``leg``'s foot to the world point (x, z) = ``foot_position`` [m].

    The foot keeps its model y offset (the world point is at the foot frame's y).
    """
    if leg not in robot.feet:
        raise ValueError(f"leg must be one of {robot.legs}, got {leg!r}")
    world = np.array([float(foot_position[0]), _frame_y(robot, leg), float(foot_position[1])])
    return foot_contact(robot.model, robot.foot_frame_ids[leg], world, f"{leg}_foot_contact")


def _frame_y(robot: RobotModel, leg: str) -> float:
    """World y of a leg's foot (constant: every joint axis is along y)."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.reference.q)
    return float(data.oMf[robot.foot_frame_ids[leg]].translation[1])


def constraint_residual(
    robot: RobotModel, q: ArrayLike, constraint_models: Sequence[pin.RigidConstraintModel] | None = None
) -> FloatArray:
    """Stacked world-frame point differences ``p1 - p2`` (3 k,) [m] of ``CONTACT_3D``"""
    models = robot.constraint_models if constraint_models is None else constraint_models
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, np.asarray(q, float))
    return residual(data, models)


def constraint_jacobian(
    robot: RobotModel, q: ArrayLike, constraint_models: Sequence[pin.RigidConstraintModel] | None = None
) -> FloatArray:
    """Jacobian (3 k, nv) of :func:`constraint_residual`, world-aligned rows (x, y, z per constraint).

    The y rows are identically zero in this planar model (the redundant out-of-plane rows).
    """
    models = robot.constraint_models if constraint_models is None else constraint_models
    data = robot.model.createData()
    pin.computeJointJacobians(robot.model, data, np.asarray(q, float))
    return jacobian(robot.model, data, models)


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
    e = residual(data, models)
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
        dq = np.linalg.lstsq(jacobian(model, data, models), -e, rcond=rcond)[0]
        step, current = 1.0, np.linalg.norm(e)
        while True:
            q_new = pin.integrate(model, q, step * dq)
            pin.computeJointJacobians(model, data, q_new)
            e_new = residual(data, models)
            if np.linalg.norm(e_new) < current or step < 1e-6 or not np.all(np.isfinite(e_new)):
                break
            step *= 0.5
        q, e = q_new, e_new
    q.setflags(write=False)
    result: FloatArray = q
    return result
