r"""Single-support dynamics in the reduced coordinates q = (q_i, q_m) (paper Sec. III-B, eq. (1)).

.. math:: D(q)\,\ddot q + C(q, \dot q)\,\dot q + G(q) = B\,u

computed by projecting the open tree's dynamics onto the constraint manifold of the loop
closures and the stance-foot contact (:func:`biped_pin.model.walker.tangent_map`):

* :math:`D = S^T M S` (``pin.crba``);
* :math:`C\dot q = S^T (M\gamma + h(q, v) - g(q))` with :math:`v = S\dot q`,
  :math:`\gamma = \dot S \dot q` and ``h = pin.nonLinearEffects``;
* :math:`G = S^T g(q)` (``pin.computeGeneralizedGravity``);
* :math:`B = S^T e_{act}`: the motor torque ``u`` acts on the actuated joint. For the paper's
  biped, q_i is the body-relative crank angle (the motor shaft angle), so ``B = [1, 0]^T``
  and q_m is cyclic (D depends on q_i only); the paper's world-referenced crank angle
  ``q_i + q_b`` would give the same motion with a different B (a change of coordinates).

The ground reaction at the stance foot is the contact part of the constraint forces
:math:`\lambda` in :math:`M a + h = \tau + J_c^T\lambda`, :math:`a = S\ddot q + \gamma`;
:func:`constrained_dynamics` gets the same motion from ``pin.constraintDynamics`` on the full
tree, an independent route used as a cross-check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from biped_pin._checks import NUMBER, door
from biped_pin._common import readonly
from biped_pin.errors import StateError
from biped_pin.model.constraints import foot_contact
from biped_pin.model.walker import Walker, constraint_rows, mass_matrix, tangent_map
from biped_pin.model.walker_tangent import analytical_tangent

FloatArray = NDArray[np.float64]

#: Proximal settings of ``pin.constraintDynamics``: a planar CONTACT_3D has a redundant
#: out-of-plane row, so mu must be > 0 (mu = 0 gives NaN; docs: *Dynamics, walking and stability*).
PROX_ACCURACY: float = 1e-13
PROX_MU: float = 1e-8
PROX_MAX_ITER: int = 200


@dataclass(frozen=True)
class ReducedDynamics:
    """The terms of eq. (1) at one single-support state.

    Attributes:
        stance: Stance leg.
        q: (q_i, q_m) [rad].
        qd: (dq_i, dq_m) [rad/s].
        mass_matrix: D (2, 2) [kg m^2].
        coriolis: C(q, qd) qd (2,) [N m].
        gravity: G (2,) [N m].
        input_matrix: B (2,) [-].
        q_full: Tree configuration (nq,).
        v_full: Tree velocity S qd (nv,).
        tangent: S (nv, 2).
        gamma: dS/dt qd (nv,).
    """

    stance: str
    q: FloatArray
    qd: FloatArray
    mass_matrix: FloatArray
    coriolis: FloatArray
    gravity: FloatArray
    input_matrix: FloatArray
    q_full: FloatArray
    v_full: FloatArray
    tangent: FloatArray
    gamma: FloatArray

    def acceleration(self, u: float = 0.0) -> FloatArray:
        """qdd (2,) [rad/s^2] for the motor torque ``u`` [N m]."""
        return np.asarray(
            np.linalg.solve(self.mass_matrix, self.input_matrix * u - self.coriolis - self.gravity), dtype=np.float64
        )

    def kinetic_energy(self) -> float:
        """1/2 qd^T D qd [J]."""
        return 0.5 * float(self.qd @ self.mass_matrix @ self.qd)


def check_state(q: ArrayLike, qd: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(q, qd) as float arrays (2,), or StateError naming what is wrong (shape, type, not finite)."""
    try:
        q_arr, qd_arr = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
    except (TypeError, ValueError) as e:
        raise StateError(
            f"q and qd must be numbers (q_i, q_m) [rad] and (dq_i, dq_m) [rad/s], got {q!r}, {qd!r}"
        ) from e
    if q_arr.shape != (2,) or qd_arr.shape != (2,):
        raise StateError(f"q and qd must be (q_i, q_m) and (dq_i, dq_m), got shapes {q_arr.shape} and {qd_arr.shape}")
    if not (np.all(np.isfinite(q_arr)) and np.all(np.isfinite(qd_arr))):
        raise StateError(f"the state must be finite, got q = {q_arr}, qd = {qd_arr}")
    return q_arr, qd_arr


@door(walker=Walker, stance=(str, None))
def reduced_dynamics(
    walker: Walker,
    q: ArrayLike,
    qd: ArrayLike = (0.0, 0.0),
    stance: str | None = None,
    stance_foot: tuple[float, float] = (0.0, 0.0),
) -> ReducedDynamics:
    """D, C qd, G and B of eq. (1) at the state (q, qd) with ``stance`` on the ground.

    Raises:
        SingularConfigurationError: the constraint Jacobian is rank deficient there.
        LinkageAssemblyError: the configuration cannot be assembled.
        StateError: q or qd is not two finite numbers.
    """
    stance = walker.legs[0] if stance is None else stance
    q, qd = check_state(q, qd)
    fast = analytical_tangent(walker, q, qd, stance, stance_foot) if stance in walker.coordinates else None
    if fast is None:
        return reduced_dynamics_reference(walker, q, qd, stance, stance_foot)
    q_full, s, v, gamma = fast
    model = walker.model
    if "data" not in walker._fast:
        walker._fast["data"] = model.createData()
    data = walker._fast["data"]
    mass = mass_matrix(model, data, q_full)
    g = pin.computeGeneralizedGravity(model, data, q_full)
    h_plus = pin.rnea(model, data, q_full, v, gamma)  # M gamma + h(q, v)
    return _assembled(walker, stance, q, qd, q_full, s, v, gamma, mass, s.T @ (h_plus - g), g)


def reduced_dynamics_reference(
    walker: Walker, q: FloatArray, qd: FloatArray, stance: str, stance_foot: tuple[float, float] = (0.0, 0.0)
) -> ReducedDynamics:
    """:func:`reduced_dynamics` by the general route: ``walker.configuration``, then S and gamma from the
    constraint Jacobians (:func:`~biped_pin.model.walker.tangent_map`). Any walker; the reference
    the paper biped's analytical fast path is tested against."""
    model = walker.model
    data = model.createData()
    q_full = walker.configuration(float(q[0]), float(q[1]), stance, stance_foot)
    s, v, gamma = tangent_map(walker, q_full, qd, stance, data)
    mass = mass_matrix(model, data, q_full)
    h = pin.nonLinearEffects(model, data, q_full, v)
    g = pin.computeGeneralizedGravity(model, data, q_full)
    return _assembled(walker, stance, q, qd, q_full, s, v, gamma, mass, s.T @ (mass @ gamma + h - g), g)


def _assembled(
    walker: Walker,
    stance: str,
    q: FloatArray,
    qd: FloatArray,
    q_full: FloatArray,
    s: FloatArray,
    v: FloatArray,
    gamma: FloatArray,
    mass: FloatArray,
    coriolis: FloatArray,
    g: FloatArray,
) -> ReducedDynamics:
    """The :class:`ReducedDynamics` of the projected terms (D symmetrised, B from the actuated joint)."""
    model = walker.model
    iv = walker._fast.get("actuated_v")
    if iv is None:
        iv = walker._fast["actuated_v"] = model.joints[model.getJointId(walker.actuated_joint)].idx_v
    d_mat = s.T @ mass @ s
    return ReducedDynamics(
        stance=stance,
        q=readonly(q),
        qd=readonly(qd),
        mass_matrix=_frozen(0.5 * (d_mat + d_mat.T)),
        coriolis=_frozen(coriolis),
        gravity=_frozen(s.T @ g),
        input_matrix=_frozen(s[iv].copy()),
        q_full=readonly(q_full),  # a copy: a walker's own assemble() may keep its array
        v_full=_frozen(v),
        tangent=_frozen(s),
        gamma=_frozen(gamma),
    )


def _frozen(a: FloatArray) -> FloatArray:
    """``a`` (a fresh array of this module's) made read-only in place: :func:`readonly` without the copy."""
    a.setflags(write=False)
    return a


def coriolis_matrix(
    walker: Walker, q: ArrayLike, qd: ArrayLike, stance: str | None = None, step: float = 1e-5
) -> FloatArray:
    r"""Coriolis matrix C (2, 2) from Christoffel symbols of D (central differences, step [rad]).

    :math:`C_{kj} = \sum_i \tfrac12(\partial_i D_{kj} + \partial_j D_{ki} - \partial_k D_{ij})\dot q_i`,
    the choice that makes :math:`\dot D - 2C` skew-symmetric. Accuracy ~ step^2.
    """
    q, qd = np.asarray(q, float), np.asarray(qd, float)
    dd = np.zeros((2, 2, 2))  # dd[i] = dD/dq_i
    for i in range(2):
        e = np.zeros(2)
        e[i] = step
        plus = reduced_dynamics(walker, q + e, stance=stance).mass_matrix
        minus = reduced_dynamics(walker, q - e, stance=stance).mass_matrix
        dd[i] = (plus - minus) / (2 * step)
    c = np.zeros((2, 2))
    for k in range(2):
        for j in range(2):
            c[k, j] = sum(0.5 * (dd[i][k, j] + dd[j][k, i] - dd[k][i, j]) * qd[i] for i in range(2))
    return c


@dataclass(frozen=True)
class GroundReaction:
    """Force of the ground on the stance foot, world frame [N].

    Attributes:
        tangential: F_T, along +x (walking direction) [N].
        normal: F_N, along +z (up) [N].
    """

    tangential: float
    normal: float

    @property
    def friction_ratio(self) -> float:
        """|F_T / F_N| (inf when F_N <= 0)."""
        return abs(self.tangential) / self.normal if self.normal > 0.0 else math.inf


def constraint_forces(walker: Walker, dyn: ReducedDynamics, u: float = 0.0) -> FloatArray:
    r"""In-plane constraint forces :math:`\lambda` (2 k,) [N]: closures, then the stance foot.

    Solves :math:`J_c^T \lambda = M a + h - \tau` with :math:`a = S\ddot q + \gamma`; the
    system is consistent because :math:`S^T` of it is eq. (1).
    """
    model = walker.model
    data = model.createData()
    qdd = dyn.acceleration(u)
    a = dyn.tangent @ qdd + dyn.gamma
    tau = np.zeros(model.nv)
    tau[model.joints[model.getJointId(walker.actuated_joint)].idx_v] = u
    rhs = pin.rnea(model, data, dyn.q_full, dyn.v_full, a) - tau
    pin.computeJointJacobians(model, data, dyn.q_full)
    jc, _ = constraint_rows(walker, data, dyn.stance)
    lam, *_ = np.linalg.lstsq(jc.T, rhs, rcond=None)
    result: FloatArray = lam
    return result


@door(walker=Walker, dyn=ReducedDynamics, u=NUMBER)
def ground_reaction(walker: Walker, dyn: ReducedDynamics, u: float = 0.0) -> GroundReaction:
    """Stance-foot ground reaction (F_T, F_N) for motor torque ``u`` [N m]."""
    lam = constraint_forces(walker, dyn, u)
    return GroundReaction(tangential=float(lam[-2]), normal=float(lam[-1]))


def stance_contact(walker: Walker, q_full: FloatArray, stance: str) -> pin.RigidConstraintModel:
    """CONTACT_3D pinning the stance foot to its current world position (LOCAL frame)."""
    model = walker.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q_full)
    foot = walker.foot_frames[stance]
    return foot_contact(model, foot, data.oMf[foot].translation, f"{stance}_foot_contact")


@dataclass(frozen=True)
class ConstrainedDynamics:
    """Result of ``pin.constraintDynamics`` on the full tree (closures + stance contact).

    Attributes:
        ddq_full: Tree acceleration (nv,).
        qdd: Its reduced part P ddq (2,) [rad/s^2].
        ground_reaction: Stance-foot force from the contact multiplier, world frame.
        closure_acceleration_residual: max |J_c a + dJ_c v| over the in-plane rows [m/s^2].
    """

    ddq_full: FloatArray
    qdd: FloatArray
    ground_reaction: GroundReaction
    closure_acceleration_residual: float


def constrained_dynamics(walker: Walker, dyn: ReducedDynamics, u: float = 0.0) -> ConstrainedDynamics:
    """The same single-support motion from ``pin.constraintDynamics`` (independent route)."""
    model = walker.model
    data = model.createData()
    contact = stance_contact(walker, dyn.q_full, dyn.stance)
    models = pin.StdVec_RigidConstraintModel(list(walker.closures) + [contact])
    datas = pin.StdVec_RigidConstraintData([cm.createData() for cm in models])
    pin.initConstraintDynamics(model, data, models, datas)
    tau = np.zeros(model.nv)
    tau[model.joints[model.getJointId(walker.actuated_joint)].idx_v] = u
    settings = pin.ProximalSettings(PROX_ACCURACY, PROX_MU, PROX_MAX_ITER)
    ddq = np.array(pin.constraintDynamics(model, data, dyn.q_full, dyn.v_full, tau, models, datas, settings))
    # Contact force: LOCAL frame of the foot (joint1 side); the force on the robot is +lambda.
    lam_local = np.array(data.lambda_c[-3:])
    frame = model.frames[walker.foot_frames[dyn.stance]]
    pin.forwardKinematics(model, data, dyn.q_full, dyn.v_full, np.zeros(model.nv))
    rot = data.oMi[frame.parentJoint].rotation @ frame.placement.rotation
    force_world = rot @ lam_local
    pin.computeJointJacobians(model, data, dyn.q_full)
    jc, drift = constraint_rows(walker, data, dyn.stance)
    residual = float(np.max(np.abs(jc @ ddq + drift)))
    rows = walker.coordinate_rows(dyn.stance)
    return ConstrainedDynamics(
        ddq_full=readonly(ddq),
        qdd=readonly(rows @ ddq),
        ground_reaction=GroundReaction(float(force_world[0]), float(force_world[2])),
        closure_acceleration_residual=residual,
    )


@dataclass(frozen=True)
class MassProperties:
    """Whole-robot mass properties at a configuration.

    Attributes:
        total_mass: [kg].
        com_world: Centre of mass (x, z) in the world [m].
        kinetic_energy: [J] (at the given velocity).
        potential_energy: [J] (zero at z = 0).
    """

    total_mass: float
    com_world: FloatArray
    kinetic_energy: float
    potential_energy: float

    @property
    def energy(self) -> float:
        """Total mechanical energy [J]."""
        return self.kinetic_energy + self.potential_energy


@door(walker=Walker)
def mass_properties(walker: Walker, q_full: ArrayLike, v_full: ArrayLike | None = None) -> MassProperties:
    """Total mass, centre of mass and energies of the tree at (q, v)."""
    model = walker.model
    data = model.createData()
    q_full = np.asarray(q_full, float)
    v_full = np.zeros(model.nv) if v_full is None else np.asarray(v_full, float)
    com = pin.centerOfMass(model, data, q_full)
    kinetic = pin.computeKineticEnergy(model, data, q_full, v_full)
    potential = pin.computePotentialEnergy(model, data, q_full)
    return MassProperties(
        total_mass=float(data.mass[0]),
        com_world=readonly(com[[0, 2]]),
        kinetic_energy=float(kinetic),
        potential_energy=float(potential),
    )


def angular_momentum_about(walker: Walker, q_full: ArrayLike, v_full: ArrayLike, point_xz: ArrayLike) -> float:
    """Angular momentum of the whole robot about a world point (x, z) [kg m^2/s], CCW positive.

    From Pinocchio's centroidal momentum: :math:`L_P = L_G + (c - p) \\times m v_G`; CCW in the
    (x, z) plane is the -y component.
    """
    model = walker.model
    data = model.createData()
    q_full, v_full = np.asarray(q_full, float), np.asarray(v_full, float)
    h = pin.computeCentroidalMomentum(model, data, q_full, v_full)
    com = data.com[0]
    xz = np.asarray(point_xz, dtype=np.float64)
    p = np.array([xz[0], com[1], xz[1]], dtype=np.float64)
    l_p = h.angular + np.cross(com - p, h.linear)
    return -float(l_p[1])
