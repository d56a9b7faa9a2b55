r"""Swing-foot touchdown as a plastic impact, and the stance/swing relabeling (paper Sec. III-C).

At touchdown the swing foot's velocity drops to zero through an impulse
:math:`\hat f = (\hat f_h, \hat f_v)` at the new contact, the loop closures stay closed and the
old stance foot is released (it must then lift off). Two independent routes:

* ``"pinocchio"``: the full tree, ``pin.impulseDynamics`` with the explicit Jacobian ``J``
  stacking the in-plane rows of the closures and the new contact (restitution 0). The
  constraint-model overload of ``impulseDynamics`` is *not* used: with pin 4.1.0 it leaves a
  relative velocity across two-joint loop closures (a regression test, ``tests/test_impact.py``, records it).
* ``"reduced"``: the paper's block system in the extended coordinates
  :math:`q_e = (q_i, q_m, x, y)` (stance foot free to translate),

  .. math:: \begin{bmatrix} D_e & -J^T \\ J & 0 \end{bmatrix}
            \begin{bmatrix} \dot q_e^+ \\ \hat f \end{bmatrix} =
            \begin{bmatrix} D_e \dot q_e^- \\ 0 \end{bmatrix},

  with :math:`D_e = S_e^T M S_e` and :math:`J` the swing foot's Jacobian in :math:`q_e`.

Then the roles swap (:func:`relabel`): the old swing leg is the new stance leg, and the
reduced coordinates are read off the same tree state with the other leg's coordinate map; for
the paper's biped this is ``q_i -> q_i + pi``, ``q_m -> `` the old swing femur angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from biped_pin import paper
from biped_pin._checks import door
from biped_pin._common import readonly
from biped_pin.dynamics.reduced import angular_momentum_about, check_state, mass_properties
from biped_pin.errors import StateError
from biped_pin.model.walker import Walker, constraint_rows, mass_matrix, tangent_map

FloatArray = NDArray[np.float64]

#: Friction coefficient used by the paper (Sec. IV-B).
DEFAULT_MU: float = paper.FRICTION_COEFFICIENT

Method = Literal["pinocchio", "reduced"]


@dataclass(frozen=True)
class ImpactResult:
    """The impact at one pre-impact state, and the relabelled post-impact state.

    Attributes:
        stance_before: Stance leg before the impact.
        stance_after: The new stance leg (the old swing leg).
        q_before: (q_i, q_m) before, old labels [rad].
        qd_before: (dq_i, dq_m) before [rad/s].
        q_after: (q_i, q_m) after, new labels [rad].
        qd_after: (dq_i, dq_m) after, new labels [rad/s].
        q_full: Tree configuration at impact (nq,).
        v_before: Tree velocity before (nv,).
        v_after: Tree velocity after (nv,).
        impulse: Ground impulse on the new stance foot (f_h, f_v), world [N s].
        old_stance_foot_velocity: Post-impact (x, z) velocity of the old stance foot [m/s].
        new_stance_foot_velocity: Post-impact velocity of the new stance foot [m/s] (~0).
        closure_velocity_residual: max |relative velocity| across the loop closures after [m/s].
        kinetic_energy_before: [J].
        kinetic_energy_after: [J].
        mu: Friction coefficient of the validity check.
        method: Route used.
    """

    stance_before: str
    stance_after: str
    q_before: FloatArray
    qd_before: FloatArray
    q_after: FloatArray
    qd_after: FloatArray
    q_full: FloatArray
    v_before: FloatArray
    v_after: FloatArray
    impulse: FloatArray
    old_stance_foot_velocity: FloatArray
    new_stance_foot_velocity: FloatArray
    closure_velocity_residual: float
    kinetic_energy_before: float
    kinetic_energy_after: float
    mu: float
    method: str

    @property
    def normal_impulse_positive(self) -> bool:
        """The ground pushes (f_v > 0)."""
        return bool(self.impulse[1] > 0.0)

    @property
    def in_friction_cone(self) -> bool:
        """|f_h| <= mu f_v (no slip at touchdown)."""
        return bool(abs(self.impulse[0]) <= self.mu * self.impulse[1])

    @property
    def old_stance_lifts_off(self) -> bool:
        """The released foot moves up after the impact (else it would need to pull the ground)."""
        return bool(self.old_stance_foot_velocity[1] > 0.0)

    @property
    def valid(self) -> bool:
        """All three validity conditions hold."""
        return self.normal_impulse_positive and self.in_friction_cone and self.old_stance_lifts_off

    @property
    def friction_ratio(self) -> float:
        """|f_h / f_v| (inf when f_v <= 0)."""
        return abs(self.impulse[0]) / self.impulse[1] if self.impulse[1] > 0.0 else math.inf

    def flags(self) -> dict[str, bool]:
        """The validity flags by name."""
        return {
            "normal_impulse_positive": self.normal_impulse_positive,
            "in_friction_cone": self.in_friction_cone,
            "old_stance_lifts_off": self.old_stance_lifts_off,
            "valid": self.valid,
        }


def _foot_velocity(walker: Walker, q_full: FloatArray, v_full: FloatArray, leg: str) -> FloatArray:
    model = walker.model
    data = model.createData()
    pin.forwardKinematics(model, data, q_full, v_full)
    frame_id = walker.foot_frames[leg]
    vel = pin.getFrameVelocity(model, data, frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).linear
    return np.array(vel[[0, 2]])


def _closure_velocity_residual(walker: Walker, q_full: FloatArray, v_full: FloatArray) -> float:
    model = walker.model
    data = model.createData()
    pin.computeJointJacobians(model, data, q_full)
    jc, _ = constraint_rows(walker, data, None)
    return float(np.max(np.abs(jc @ v_full))) if jc.size else 0.0


def relabel(walker: Walker, q_full: ArrayLike, v_full: ArrayLike, new_stance: str) -> tuple[FloatArray, FloatArray]:
    """Reduced state (q, qd) of a tree state (q_full, v_full) with ``new_stance`` as stance leg."""
    q_full, v_full = np.asarray(q_full, float), np.asarray(v_full, float)
    q = walker.reduced_coordinates(q_full, new_stance)
    qd = walker.coordinate_rows(new_stance) @ v_full
    return readonly(q), readonly(qd)


def _pinocchio_route(
    walker: Walker, q_full: FloatArray, v_minus: FloatArray, new_stance: str
) -> tuple[FloatArray, FloatArray]:
    model = walker.model
    data = model.createData()
    pin.computeJointJacobians(model, data, q_full)
    jac, _ = constraint_rows(walker, data, new_stance)
    v_plus = np.array(pin.impulseDynamics(model, data, q_full, v_minus, jac, 0.0, 0.0))
    impulse = np.array(data.impulse_c)[-2:]
    return v_plus, impulse


def extended_tangent_map(walker: Walker, q_full: FloatArray, stance: str) -> FloatArray:
    """S_e (nv, 4): tree velocity per unit (dq_i, dq_m, dx, dy) of the extended coordinates.

    (x, y) is the stance foot's world position, free to move: the closures hold, the stance foot
    moves at (dx, dy).
    """
    model = walker.model
    data = model.createData()
    pin.computeJointJacobians(model, data, q_full)
    jc, _ = constraint_rows(walker, data, stance)  # closures..., stance foot (last 2 rows)
    a_mat = np.vstack([jc, walker.coordinate_rows(stance)])
    rhs = np.zeros((model.nv, 4))
    rhs[-4:-2, 2:4] = np.eye(2)  # stance-foot rows: velocity (dx, dy)
    rhs[-2:, 0:2] = np.eye(2)  # coordinate rows: (dq_i, dq_m)
    return np.linalg.solve(a_mat, rhs)


def _reduced_route(
    walker: Walker, q_full: FloatArray, qd: FloatArray, stance: str, new_stance: str
) -> tuple[FloatArray, FloatArray]:
    model = walker.model
    data = model.createData()
    s_e = extended_tangent_map(walker, q_full, stance)
    mass = mass_matrix(model, data, q_full)
    d_e = s_e.T @ mass @ s_e
    pin.computeJointJacobians(model, data, q_full)
    frame = model.frames[walker.foot_frames[new_stance]]
    j_swing = pin.getFrameJacobian(
        model, data, frame.parentJoint, frame.placement, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    )[[0, 2]]
    j_e = j_swing @ s_e
    qd_e_minus = np.concatenate([qd, np.zeros(2)])
    kkt = np.block([[d_e, -j_e.T], [j_e, np.zeros((2, 2))]])
    sol = np.linalg.solve(kkt, np.concatenate([d_e @ qd_e_minus, np.zeros(2)]))
    return s_e @ sol[:4], sol[4:]


@door(walker=Walker, stance=(str, None), method=str)
def impact_map(
    walker: Walker,
    q: ArrayLike,
    qd: ArrayLike,
    stance: str | None = None,
    mu: float = DEFAULT_MU,
    method: Method = "pinocchio",
    stance_foot: tuple[float, float] = (0.0, 0.0),
) -> ImpactResult:
    """Plastic touchdown of the swing foot at the pre-impact state (q, qd), then relabeling.

    Args:
        walker: The robot.
        q: Pre-impact (q_i, q_m) [rad], old labels.
        qd: Pre-impact (dq_i, dq_m) [rad/s].
        stance: Stance leg before the impact (default: the walker's first leg).
        mu: Friction coefficient for the validity flag.
        method: ``"pinocchio"`` or ``"reduced"`` (see the module docstring).
        stance_foot: World (x, z) of the old stance foot [m].

    Raises:
        StateError: q or qd is not two finite numbers, or mu or method is invalid.
    """
    stance = walker.legs[0] if stance is None else stance
    new_stance = walker.other(stance)
    q, qd = check_state(q, qd)
    if isinstance(mu, bool) or not isinstance(mu, (int, float)) or not (math.isfinite(mu) and mu >= 0.0):
        raise StateError(f"mu must be a non-negative number (friction coefficient), got {mu!r}")
    q_full = walker.configuration(float(q[0]), float(q[1]), stance, stance_foot)
    _, v_minus, _ = tangent_map(walker, q_full, qd, stance)
    if method == "pinocchio":
        v_plus, impulse = _pinocchio_route(walker, q_full, v_minus, new_stance)
    elif method == "reduced":
        v_plus, impulse = _reduced_route(walker, q_full, qd, stance, new_stance)
    else:
        raise StateError(f"method must be 'pinocchio' or 'reduced', got {method!r}")
    q_after, qd_after = relabel(walker, q_full, v_plus, new_stance)
    before = mass_properties(walker, q_full, v_minus)
    after = mass_properties(walker, q_full, v_plus)
    return ImpactResult(
        stance_before=stance,
        stance_after=new_stance,
        q_before=readonly(q),
        qd_before=readonly(qd),
        q_after=q_after,
        qd_after=qd_after,
        q_full=readonly(q_full),
        v_before=readonly(v_minus),
        v_after=readonly(v_plus),
        impulse=readonly(impulse),
        old_stance_foot_velocity=readonly(_foot_velocity(walker, q_full, v_plus, stance)),
        new_stance_foot_velocity=readonly(_foot_velocity(walker, q_full, v_plus, new_stance)),
        closure_velocity_residual=_closure_velocity_residual(walker, q_full, v_plus),
        kinetic_energy_before=before.kinetic_energy,
        kinetic_energy_after=after.kinetic_energy,
        mu=float(mu),
        method=method,
    )


def angular_momentum_change(walker: Walker, result: ImpactResult) -> float:
    """Change of the robot's angular momentum about the new contact point through the impact
    [kg m^2/s] (zero for a plastic point impact: the impulse acts at that point)."""
    model = walker.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, result.q_full)
    p = data.oMf[walker.foot_frames[result.stance_after]].translation[[0, 2]]
    return angular_momentum_about(walker, result.q_full, result.v_after, p) - angular_momentum_about(
        walker, result.q_full, result.v_before, p
    )


@dataclass(frozen=True)
class PushResult:
    r"""An impulse at the body in single support, the stance foot pinned and the closures closed.

    :math:`M (v^+ - v^-) = J_b^T \iota + J^T \lambda` with :math:`J v^+ = 0` (J: the closures, then
    the stance foot), so the robot's linear momentum changes by :math:`\iota + \Lambda`
    (``stance_impulse``; the closures' impulses are internal) and its angular momentum about the
    stance foot by exactly the moment of :math:`\iota` about it.

    Attributes:
        stance: Stance leg.
        q_full: Tree configuration (nq,), stance foot at the origin.
        v_before: Tree velocity before (nv,).
        v_after: Tree velocity after (nv,).
        qd_after: (dq_i, dq_m) after [rad/s].
        impulse: The push (x, z), ground frame [N s].
        point: Ground-frame (x, z) of the point pushed (the base origin) [m].
        stance_impulse: The ground's impulse on the stance foot that keeps it pinned (x, z) [N s].
    """

    stance: str
    q_full: FloatArray
    v_before: FloatArray
    v_after: FloatArray
    qd_after: FloatArray
    impulse: FloatArray
    point: FloatArray
    stance_impulse: FloatArray


@door(walker=Walker, stance=(str, None))
def push_map(walker: Walker, q: ArrayLike, qd: ArrayLike, stance: str | None, impulse: ArrayLike) -> PushResult:
    """The state right after an impulse ``impulse`` (x, z) [N s] at the base origin (Pinocchio, full tree).

    The impulse is added as the free velocity change :math:`M^{-1} J_b^T \\iota`, then
    ``pin.impulseDynamics`` projects it onto the closures and the pinned stance foot (restitution 0).

    Raises:
        StateError: q, qd or the impulse is not finite numbers of the right shape.
    """
    stance = walker.legs[0] if stance is None else stance
    q, qd = check_state(q, qd)
    iota = np.asarray(impulse, dtype=float)
    if iota.shape != (2,) or not np.all(np.isfinite(iota)):
        raise StateError(f"impulse must be two finite numbers (x, z) [N s], got {impulse!r}")
    model = walker.model
    q_full = walker.configuration(float(q[0]), float(q[1]), stance)
    _, v_minus, _ = tangent_map(walker, q_full, qd, stance)
    mass = mass_matrix(model, model.createData(), q_full)
    data = model.createData()
    pin.computeJointJacobians(model, data, q_full)
    body = model.getJointId(walker.body_joint) if walker.body_joint is not None else 1
    j_body = pin.getJointJacobian(model, data, body, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[[0, 2]]
    jac, _ = constraint_rows(walker, data, stance)
    v_free = v_minus + np.linalg.solve(mass, j_body.T @ iota)
    v_plus = np.array(pin.impulseDynamics(model, data, q_full, v_free, jac, 0.0, 0.0))
    return PushResult(
        stance=stance,
        q_full=readonly(q_full),
        v_before=readonly(v_minus),
        v_after=readonly(v_plus),
        qd_after=readonly(walker.coordinate_rows(stance) @ v_plus),
        impulse=readonly(iota),
        point=readonly(np.array(data.oMi[body].translation)[[0, 2]]),
        stance_impulse=readonly(np.array(data.impulse_c)[-2:]),
    )
