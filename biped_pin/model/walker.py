r"""A planar walker as the dynamics and impact layers see it: any URDF, closures, feet and (q_i, q_m).

:class:`Walker` describes a planar robot generically: a ``pin.Model`` of an open tree whose
revolute joints all turn about the same axis (-y, :mod:`biped_pin.conventions`), its loop
closures (point coincidences, possibly none), one contact point per leg (a frame), and for
each choice of stance leg the two reduced coordinates

* ``q_i = sign * (actuated joint angle) + offset`` — the actuated relative angle;
* ``q_m = (world pitch angle of the stance link frame) + offset`` — the absolute stance angle.

Both are *linear* in the joint coordinates of a planar chain, so their velocity rows ``P``
(2, nv) are constant and the tangent map :math:`S = \partial q_{full} / \partial (q_i, q_m)`
and the velocity-product term :math:`\gamma = \dot S \dot q` solve the square systems

.. math:: \begin{bmatrix} J_c \\ P \end{bmatrix} S = \begin{bmatrix} 0 \\ I \end{bmatrix},\qquad
          \begin{bmatrix} J_c \\ P \end{bmatrix} \gamma = \begin{bmatrix} -\dot J_c v \\ 0 \end{bmatrix}

with :math:`J_c` the in-plane (x, z) rows of the closures and the stance-foot contact. Only the
position map (``q_i``, ``q_m``) -> ``q`` needs the mechanism's own kinematics (``assemble``);
without it a Newton projection is used (and raises if it fails).

Built-in walkers: :func:`paper_walker` (the single-DOF biped of :mod:`biped_pin.model.robot`) and
the compass gait (:mod:`biped_pin.model.compass_gait`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from biped_pin.errors import ProjectionError, SingularConfigurationError, StateError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.model import constraints
from biped_pin.model.constraints import IN_PLANE

FloatArray = NDArray[np.float64]

#: Assembles q (nq,) from (q_i, q_m, stance leg, stance foot (x, z)).
AssembleFn = Callable[[float, float, str, tuple[float, float]], FloatArray]


@dataclass(frozen=True)
class CoordinateMap:
    """The reduced coordinates for one stance leg.

    Attributes:
        stance: Stance leg name.
        swing: The other leg.
        actuated_joint: Joint whose angle (times ``q_i_sign``, plus ``q_i_offset``) is q_i.
        q_i_sign: +1 or -1.
        q_i_offset: Constant added to the joint angle [rad].
        stance_link: Link (body frame) whose world pitch (plus ``q_m_offset``) is q_m.
        q_m_offset: Constant added to the link's pitch [rad].
    """

    stance: str
    swing: str
    actuated_joint: str
    q_i_sign: float
    q_i_offset: float
    stance_link: str
    q_m_offset: float = 0.0


@dataclass(frozen=True)
class Walker:
    """A planar walker for the reduced dynamics and impact map.

    Attributes:
        name: Label.
        model: Open-tree ``pin.Model`` (planar base x, z, pitch plus the legs).
        closures: Loop closures as ``CONTACT_3D`` ``pin.RigidConstraintModel`` s (may be empty).
        foot_frames: Leg -> frame id of its contact point.
        coordinates: Stance leg -> its :class:`CoordinateMap`.
        assemble: Analytical position map, or None to use :func:`project_to_coordinates`.
        reference_q: A configuration near the walking poses (start of the Newton fallback).
        actuated_joint: Joint driven by the motor.
        design: The biped design, when the walker comes from one.
        body_joint: Joint whose child link is the body (the planar base's pitch joint), or
            None for the tree's first joint.
    """

    name: str
    model: pin.Model
    closures: tuple[pin.RigidConstraintModel, ...]
    foot_frames: Mapping[str, int]
    coordinates: Mapping[str, CoordinateMap]
    assemble: AssembleFn | None
    reference_q: FloatArray
    actuated_joint: str
    design: BipedDesign | None = None
    body_joint: str | None = None
    _rows: dict[str, FloatArray] = field(default_factory=dict, init=False, repr=False, compare=False)
    _fast: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def legs(self) -> tuple[str, ...]:
        """Leg names."""
        return tuple(self.foot_frames)

    @property
    def nv(self) -> int:
        """Velocity dimension of the open tree."""
        return int(self.model.nv)

    def other(self, leg: str) -> str:
        """The other leg."""
        return self.coordinates[leg].swing

    def coordinate_rows(self, stance: str) -> FloatArray:
        """P (2, nv): rows mapping the tree velocity v to (dq_i, dq_m) for ``stance``."""
        if stance not in self._rows:
            self._rows[stance] = _coordinate_rows(self, stance)
        result: FloatArray = self._rows[stance]
        return result

    def reduced_coordinates(self, q: FloatArray, stance: str, data: pin.Data | None = None) -> FloatArray:
        """(q_i, q_m) of configuration ``q`` (nq,) with ``stance`` as the stance leg [rad].

        ``data``: a ``pin.Data`` on which ``framesForwardKinematics(model, data, q)`` has already
        run (saves the forward kinematics in a loop); default: computed here.
        """
        cmap = self.coordinates[stance]
        if data is None:
            data = self.model.createData()
            pin.framesForwardKinematics(self.model, data, q)
        jid = self.model.getJointId(cmap.actuated_joint)
        joint = self.model.joints[jid]
        if joint.nq == 1:
            angle = float(q[joint.idx_q])
        else:
            angle = math.atan2(q[joint.idx_q + 1], q[joint.idx_q])
        q_i = math.remainder(cmap.q_i_sign * angle + cmap.q_i_offset, 2.0 * math.pi)
        rot = data.oMf[self.model.getFrameId(cmap.stance_link, pin.FrameType.BODY)].rotation
        q_m = math.remainder(math.atan2(rot[2, 0], rot[0, 0]) + cmap.q_m_offset, 2.0 * math.pi)
        return np.array([q_i, q_m])

    def configuration(
        self, q_i: float, q_m: float, stance: str, stance_foot: tuple[float, float] = (0.0, 0.0)
    ) -> FloatArray:
        """The tree configuration (nq,) for the stance leg's (q_i, q_m), foot at (x, z) [m]."""
        if stance not in self.coordinates:
            raise StateError(f"stance must be one of {self.legs}, got {stance!r}")
        if self.assemble is not None:
            return np.asarray(self.assemble(q_i, q_m, stance, stance_foot), dtype=float)
        return project_to_coordinates(self, q_i, q_m, stance, stance_foot)


def mass_matrix(model: pin.Model, data: pin.Data, q_full: ArrayLike) -> FloatArray:
    """Joint-space mass matrix M(q) (nv, nv), symmetric: ``pin.crba`` fills only its upper triangle."""
    m = np.array(pin.crba(model, data, np.asarray(q_full, dtype=float)))  # a copy: crba returns data.M
    lower = _lower_indices(m.shape[0])
    m[lower] = m.T[lower]
    return m


@functools.cache
def _lower_indices(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.tril_indices(n, -1)


def with_motor(walker: Walker, rotor_inertia: float, motor_mass: float) -> Walker:
    """A copy of ``walker`` with a motor: armature on the actuated joint, a point mass on the body.

    Args:
        walker: The walker (not modified).
        rotor_inertia: Reflected rotor inertia J N^2 on the actuated joint [kg m^2].
        motor_mass: Motor + gearhead mass at the origin of the body link (the crank pivot O) [kg].
    """
    model = walker.model.copy()
    actuated = model.getJointId(walker.actuated_joint)
    model.armature[model.joints[actuated].idx_v] = float(rotor_inertia)
    body = model.getJointId(walker.body_joint) if walker.body_joint is not None else 1
    model.inertias[body] = model.inertias[body] + pin.Inertia(float(motor_mass), np.zeros(3), np.zeros((3, 3)))
    return replace(walker, model=model)


def _pitch_row(model: pin.Model, data: pin.Data, frame: int) -> FloatArray:
    """Row of d(world pitch)/dv: minus the y angular velocity (joints turn about -y)."""
    jac = pin.getFrameJacobian(model, data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    result: FloatArray = -jac[4].copy()
    return result


def _coordinate_rows(walker: Walker, stance: str) -> FloatArray:
    model = walker.model
    data = model.createData()
    pin.computeJointJacobians(model, data, walker.reference_q)
    pin.updateFramePlacements(model, data)
    cmap = walker.coordinates[stance]
    row_i = np.zeros(model.nv)
    row_i[model.joints[model.getJointId(cmap.actuated_joint)].idx_v] = cmap.q_i_sign
    row_m = _pitch_row(model, data, model.getFrameId(cmap.stance_link, pin.FrameType.BODY))
    rows = np.vstack([row_i, row_m])
    rows.setflags(write=False)
    return rows


def _point_jacobian(model: pin.Model, data: pin.Data, joint: int, placement: pin.SE3) -> FloatArray:
    """In-plane (x, z) rows (2, nv) of the world velocity of a point fixed on ``joint``."""
    return constraints.point_jacobian(model, data, joint, placement)[IN_PLANE]


def _point_drift(model: pin.Model, data: pin.Data, joint: int, placement: pin.SE3) -> FloatArray:
    """In-plane (x, z) classical acceleration of a point for zero joint acceleration: dJ/dt v."""
    return constraints.point_drift(data, joint, placement)[IN_PLANE]


def _stacked(
    walker: Walker, data: pin.Data, feet: tuple[str, ...], of_point: Callable[..., FloatArray], width: int
) -> FloatArray:
    """``of_point(model, data, joint, placement)`` stacked over the closures (point 1 minus point 2, in
    order) and then the ``feet``; ``width``: the number of columns of an empty stack (0 for a vector)."""
    model = walker.model
    parts = [
        of_point(model, data, cm.joint1_id, cm.joint1_placement)
        - of_point(model, data, cm.joint2_id, cm.joint2_placement)
        for cm in walker.closures
    ]
    for leg in feet:
        frame = model.frames[walker.foot_frames[leg]]
        parts.append(of_point(model, data, frame.parentJoint, frame.placement))
    if not parts:
        return np.zeros((0, width)) if width else np.zeros(0)
    return np.vstack(parts) if width else np.concatenate(parts)


def _feet(stance: str | None, extra_feet: tuple[str, ...]) -> tuple[str, ...]:
    return ((stance,) if stance is not None else ()) + tuple(extra_feet)


def constraint_jacobian(
    walker: Walker, data: pin.Data, stance: str | None, extra_feet: tuple[str, ...] = ()
) -> FloatArray:
    """The J (2 k, nv) of :func:`constraint_rows` alone (needs only ``pin.computeJointJacobians``)."""
    return _stacked(walker, data, _feet(stance, extra_feet), _point_jacobian, walker.model.nv)


def constraint_rows(
    walker: Walker, data: pin.Data, stance: str | None, extra_feet: tuple[str, ...] = ()
) -> tuple[FloatArray, FloatArray]:
    """In-plane constraint Jacobian and drift of the closures and the given feet.

    Needs ``pin.forwardKinematics(model, data, q, v, 0)`` and ``pin.computeJointJacobians``
    (or ``computeForwardKinematicsDerivatives``) on ``data`` first.

    Returns:
        J (2 k, nv) and dJ/dt v (2 k,): closures first (in order), then the stance foot, then
        ``extra_feet``.
    """
    feet = _feet(stance, extra_feet)
    drift = _stacked(walker, data, feet, _point_drift, 0)
    return constraint_jacobian(walker, data, stance, extra_feet), drift


def tangent_map(
    walker: Walker, q: FloatArray, qd: FloatArray, stance: str, data: pin.Data | None = None
) -> tuple[FloatArray, FloatArray, FloatArray]:
    r"""S (nv, 2), the tree velocity v = S qd (nv,) and gamma = dS/dt qd (nv,) at ``q``.

    Raises:
        SingularConfigurationError: the stacked [J_c; P] is singular (toggle position or a
            rank-deficient constraint Jacobian), with its condition number.
    """
    model = walker.model
    data = model.createData() if data is None else data
    s, a_mat = _tangent_system(walker, q, stance, data)
    v = s @ np.asarray(qd, float)
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    _, drift = constraint_rows(walker, data, stance)
    gamma = np.linalg.solve(a_mat, np.concatenate([-drift, np.zeros(2)]))
    return s, v, gamma


def tangent_basis(walker: Walker, q: FloatArray, stance: str, data: pin.Data | None = None) -> FloatArray:
    """S (nv, 2) of :func:`tangent_map` alone (no velocity terms: cheaper, for tabulation).

    Raises:
        SingularConfigurationError: as :func:`tangent_map`.
    """
    return _tangent_system(walker, q, stance, walker.model.createData() if data is None else data)[0]


def _tangent_system(walker: Walker, q: FloatArray, stance: str, data: pin.Data) -> tuple[FloatArray, FloatArray]:
    """S (nv, 2) and the stacked square system [J_c; P] (nv, nv) it solves."""
    model = walker.model
    rows = walker.coordinate_rows(stance)
    pin.computeJointJacobians(model, data, q)
    jc = constraint_jacobian(walker, data, stance)
    a_mat = np.vstack([jc, rows])
    if a_mat.shape[0] != model.nv:
        raise SingularConfigurationError(
            f"{walker.name}: {a_mat.shape[0] - 2} in-plane constraint rows + 2 coordinates do not "
            f"match the {model.nv} tree velocities; the closures, feet and coordinates do not "
            "describe a two-degree-of-freedom walker"
        )
    cond = np.linalg.cond(a_mat)
    if not cond < 1e10:
        qr = walker.reduced_coordinates(q, stance)
        raise SingularConfigurationError(
            f"{walker.name}: constraint Jacobian is rank deficient at (q_i, q_m) = ({qr[0]:.6g}, {qr[1]:.6g}) "
            f"rad, stance {stance!r} (condition number {cond:.3g}): a loop is at a toggle position. "
            "Move away from this configuration or change the link lengths."
        )
    rhs = np.zeros((model.nv, 2))
    rhs[-2:] = np.eye(2)
    return np.asarray(np.linalg.solve(a_mat, rhs), dtype=np.float64), a_mat


def project_to_coordinates(
    walker: Walker,
    q_i: float,
    q_m: float,
    stance: str,
    stance_foot: tuple[float, float] = (0.0, 0.0),
    q0: FloatArray | None = None,
    tol: float = 1e-12,
    max_iter: int = 60,
) -> FloatArray:
    """Newton solve for q with the closures closed, the stance foot at ``stance_foot`` and
    the reduced coordinates equal to (q_i, q_m). The fallback when no analytical map exists.

    Raises:
        ProjectionError: no convergence (gives the residual).
    """
    model = walker.model
    data = model.createData()
    q = np.array(walker.reference_q if q0 is None else q0, dtype=float)
    rows = walker.coordinate_rows(stance)
    target = np.array([q_i, q_m], float)
    foot_id = walker.foot_frames[stance]
    for iteration in range(max_iter + 1):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        res = [constraints.residual(data, [cm])[IN_PLANE] for cm in walker.closures]
        foot = data.oMf[foot_id].translation
        res.append(foot[[0, 2]] - np.asarray(stance_foot, float))
        coords = walker.reduced_coordinates(q, stance)
        res.append(
            np.array(
                [math.remainder(coords[0] - target[0], 2 * math.pi), math.remainder(coords[1] - target[1], 2 * math.pi)]
            )
        )
        e = np.concatenate(res)
        if np.max(np.abs(e)) <= tol:
            return q
        if iteration == max_iter:
            break
        jc, _ = constraint_rows(walker, data, stance)
        dq = np.linalg.lstsq(np.vstack([jc, rows]), -e, rcond=None)[0]
        q = pin.integrate(model, q, dq)
    raise ProjectionError(
        f"{walker.name}: could not assemble (q_i, q_m) = ({q_i:.6g}, {q_m:.6g}) rad with stance {stance!r}: "
        f"residual {np.max(np.abs(e)):.3g} after {max_iter} Newton steps. The configuration may not be "
        "reachable; start from a nearer q0."
    )
