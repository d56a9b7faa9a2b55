r"""A gait walked in MuJoCo: the walking MJCF, a virtual-constraint controller built from MuJoCo's own dynamics.

The plant is the walking MJCF (:mod:`biped_pin.model.mjcf_walking`): planar base, loops as
``<connect>`` constraints, point-like feet on a plastic contact, ``implicitfast`` at 1e-4 s. No
biped_pin dynamics enters the loop; biped_pin gives only the gait (h_d and the gains) and the
start state.

**The controller** (computed torque, as :class:`~biped_pin.walking.control.ComputedTorque`) uses
MuJoCo's numbers at every time step: the mass matrix ``M`` (``mj_fullM``), the bias forces
``c = qfrc_bias`` (Coriolis, centrifugal, gravity), and, in the controller's model, the loops and
the stance foot as hard point constraints ``J qdd + Jdot qd = 0`` (x and z rows of
``mj_jac`` / ``mj_jacDot`` at the cut sites and the stance foot; the y rows vanish in the plane).
The KKT system

.. math:: \begin{bmatrix} M & J^T \\ J & 0 \end{bmatrix}
          \begin{bmatrix} \ddot q \\ -\lambda \end{bmatrix} =
          \begin{bmatrix} -c + e_{crank} u \\ -\dot J \dot q \end{bmatrix}

gives ``qdd = a0 + b u`` (two solves), from which the output ``y = q_i - h_d(theta)`` is driven
by ``ydd = -kp y - kd yd`` exactly as in biped_pin. MuJoCo's own contact (soft, with friction)
is what the robot actually stands on; the pin is only the controller's belief.

**Touchdown**: the swing foot's contact pair becomes active (after the foot has once left the
floor). The ~1 ms contact transient that follows is not the pinned-stance model of either leg,
so the torque is **held** at its last value for :data:`HOLD_TIME`, then the stance switches
(relabelling as in biped_pin: the new stance leg's crank angle is ``crank (+ pi)``). A step's
record: the touchdown time, its duration and length (foot x at touchdown), the state
``(q_i, q_m, dq_i, dq_m)`` at the end of the hold, the peak |u| and the largest |F_T/F_N| of the
stance contact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from biped_pin.conventions import LEG_NAMES
from biped_pin.errors import MujocoWalkError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.mechanism.joint_map import joint_coordinates
from biped_pin.model.mjcf import biped_mjcf
from biped_pin.model.mjcf_walking import WalkingContact
from biped_pin.model.sidecar import biped_closures
from biped_pin.walking.control import ComputedTorque
from biped_pin.walking.virtual_constraint import VirtualConstraint

FloatArray = NDArray[np.float64]

#: Torque hold after a touchdown [s]: two time constants of the default contact (1 ms, damping
#: ratio 3), by which the impact's normal force has decayed and the old stance foot has left.
#: Measured on the main job's gait: steady step time +0.21 % off the certified one with 2 ms,
#: +0.33 % with 1.5 ms, +0.43 % with 1 ms.
HOLD_TIME: float = 2e-3

#: Body (crank pivot) height below which the walk is a fall [m].
FALL_HEIGHT: float = 0.2


@dataclass(frozen=True)
class MujocoStep:
    """One step walked in MuJoCo (SI).

    Attributes:
        stance: Stance leg of the step.
        touchdown_time: Time of the touchdown that ends it [s].
        duration: Time since the previous touchdown (the start, for the first step) [s].
        length: Forward distance from the stance foot to the swing foot at touchdown [m].
        post_state: (q_i, q_m, dq_i, dq_m) of the new stance leg at the end of the torque hold.
        peak_torque: Largest |u| over the step [N m].
        max_friction_ratio: Largest |F_T/F_N| of the stance foot's contact over the step
            (outside the holds) [-].
        max_friction_time: When it occurred, from the step's start (the previous touchdown) [s].
    """

    stance: str
    touchdown_time: float
    duration: float
    length: float
    post_state: tuple[float, float, float, float]
    peak_torque: float
    max_friction_ratio: float
    max_friction_time: float

    @property
    def speed(self) -> float:
        """length / duration [m/s]."""
        return self.length / self.duration


@dataclass(frozen=True)
class MujocoWalk:
    """A walk in MuJoCo.

    Attributes:
        steps: The completed steps, in order.
        reason: ``"completed"``, ``"fall"`` or ``"no touchdown"``.
        contact: The walking MJCF's contact settings.
        hold_time: Torque hold after each touchdown [s].
        contact_lost: Time steps (outside the holds) in which the stance foot had no contact.
    """

    steps: tuple[MujocoStep, ...]
    reason: str
    contact: WalkingContact = field(repr=False)
    hold_time: float
    contact_lost: int = 0

    @property
    def completed(self) -> bool:
        return self.reason == "completed"


class _Plant:
    """The MuJoCo model and data, with the index maps between MuJoCo and biped_pin's coordinates."""

    def __init__(self, design: BipedDesign, contact: WalkingContact) -> None:
        try:
            import mujoco  # type: ignore[import-untyped]
        except ImportError as e:
            raise MujocoWalkError("walking in MuJoCo needs mujoco: pip install 'biped_pin[interop]'") from e
        self.mj = mujoco
        self.model = mujoco.MjModel.from_xml_string(biped_mjcf(design, contact))
        self.data = mujoco.MjData(self.model)
        sidecar = biped_closures(design)
        self.geometry = design.geometry
        self.reference = {str(k): float(v) for k, v in sidecar["reference_configuration"]["joints"].items()}
        m = self.model
        self.joints = [m.joint(j).name for j in range(m.njnt)]
        self.crank_dof = int(m.joint("crank").dofadr[0])
        self.crank_qpos = int(m.joint("crank").qposadr[0])
        self.sites: list[tuple[int, int]] = []  # (site id, body id) pairs of each loop closure
        for c in sidecar["closures"]:
            self.sites.append(self._site(str(c["frame1"])))
            self.sites.append(self._site(str(c["frame2"])))
        self.feet = {leg: self._site(str(f["frame"])) for leg, f in sidecar["feet"].items()}
        self.femur = {leg: int(m.body(f"{leg}_femur").id) for leg in LEG_NAMES}
        self.pair_geom = {leg: int(m.geom(f"{sidecar['feet'][leg]['frame']}_geom_0").id) for leg in LEG_NAMES}
        self.body = int(m.body("body").id)

    def _site(self, name: str) -> tuple[int, int]:
        site = self.model.site(name)
        return int(site.id), int(site.bodyid[0])

    def set_state(self, x: FloatArray, stance: str) -> None:
        """qpos, qvel of the reduced state (q_i, q_m, dq_i, dq_m), stance foot at the origin."""
        values, rates = joint_coordinates(self.geometry, x[0], x[1], stance=stance, stance_foot=(0.0, 0.0))
        d = self.data
        self.mj.mj_resetData(self.model, d)
        for name in self.joints:
            j = self.model.joint(name)
            d.qpos[j.qposadr[0]] = float(values[name]) - self.reference[name]
            d.qvel[j.dofadr[0]] = float(np.asarray(rates[name]) @ x[2:])
        self.mj.mj_forward(self.model, d)

    def femur_rate_row(self, leg: str) -> FloatArray:
        """theta_dot = row @ qvel for a leg's femur (world pitch rate, counter-clockwise in x-z)."""
        jacr = np.zeros((3, self.model.nv))
        self.mj.mj_jacBody(self.model, self.data, None, jacr, self.femur[leg])
        return np.asarray(-jacr[1], dtype=float)

    def reduced_state(self, stance: str) -> FloatArray:
        """(q_i, q_m, dq_i, dq_m) of the stance leg (q_i of the left leg is crank + pi)."""
        d = self.data
        q_i = self.reference["crank"] + d.qpos[self.crank_qpos] + (0.0 if stance == LEG_NAMES[0] else math.pi)
        rot = d.xmat[self.femur[stance]].reshape(3, 3)
        q_m = math.atan2(rot[2, 0], rot[0, 0])
        return np.array([q_i, q_m, d.qvel[self.crank_dof], self.femur_rate_row(stance) @ d.qvel])

    def foot_contact(self, leg: str) -> FloatArray | None:
        """(F_N, |F_T|) of a foot's floor contact, or None when it has none."""
        d = self.data
        geom = self.pair_geom[leg]
        for k in range(d.ncon):
            if geom in (d.contact[k].geom1, d.contact[k].geom2):
                force = np.zeros(6)
                self.mj.mj_contactForce(self.model, d, k, force)
                return np.array([force[0], math.hypot(force[1], force[2])])
        return None


def _point_rows(plant: _Plant, site: int, body: int) -> tuple[FloatArray, FloatArray]:
    """(J, Jdot qd) of a site's world x and z (2, nv), (2,): ``mj_jac`` and ``mj_jacDot`` at the site."""
    mj, m, d = plant.mj, plant.model, plant.data
    jacp, jdot = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mj.mj_jac(m, d, jacp, None, d.site_xpos[site], body)
    mj.mj_jacDot(m, d, jdot, None, d.site_xpos[site], body)
    return jacp[[0, 2]], jdot[[0, 2]] @ d.qvel


def _affine_acceleration(plant: _Plant, stance: str) -> tuple[FloatArray, FloatArray]:
    """(a0, b) with qdd = a0 + b u in the controller's model: MuJoCo's M and bias, loops and stance pinned."""
    m, d = plant.model, plant.data
    nv = m.nv
    mass = np.zeros((nv, nv))
    plant.mj.mj_fullM(m, d, mass)
    rows, drift = [], []
    for k in range(0, len(plant.sites), 2):  # each closure: its two sides' points coincide
        (j1, c1), (j2, c2) = _point_rows(plant, *plant.sites[k]), _point_rows(plant, *plant.sites[k + 1])
        rows.append(j1 - j2)
        drift.append(c1 - c2)
    jac_foot, drift_foot = _point_rows(plant, *plant.feet[stance])  # the stance foot pinned
    jac, jd = np.vstack([*rows, jac_foot]), np.concatenate([*drift, drift_foot])
    n = jac.shape[0]
    kkt = np.block([[mass, jac.T], [jac, np.zeros((n, n))]])
    rhs = np.zeros((nv + n, 2))
    rhs[:nv, 0] = -d.qfrc_bias
    rhs[nv:, 0] = -jd
    rhs[plant.crank_dof, 1] = 1.0
    sol = np.linalg.solve(kkt, rhs)
    return sol[:nv, 0], sol[:nv, 1]


def control_torque(plant: _Plant, constraint: VirtualConstraint, controller: ComputedTorque, stance: str) -> float:
    """Computed torque u [N m] on MuJoCo's dynamics at its current state (see the module docstring)."""
    a0, b = _affine_acceleration(plant, stance)
    x = plant.reduced_state(stance)
    h, dh, ddh = constraint.evaluate(float(x[1]))
    y = math.remainder(float(x[0]) - h, 2.0 * math.pi)
    yd = x[2] - dh * x[3]
    row = plant.femur_rate_row(stance)
    ai, bi = a0[plant.crank_dof], b[plant.crank_dof]
    at, bt = row @ a0, row @ b
    gain = bi - dh * bt
    if abs(gain) < 1e-12:
        raise MujocoWalkError(f"computed torque: the crank cannot steer the output at q = {x[:2]} (b_1 - h_d' b_2 = 0)")
    drift = ai - dh * at - ddh * x[3] ** 2
    return float((-controller.kp * y - controller.kd * yd - drift) / gain)


def _other(leg: str) -> str:
    return LEG_NAMES[1] if leg == LEG_NAMES[0] else LEG_NAMES[0]


def _check_arguments(
    controller: object, stance: str, steps: int, hold_time: float, max_step_time: float, contact: WalkingContact
) -> None:
    if contact.integrator == "RK4":
        raise MujocoWalkError(
            "walk_in_mujoco: RK4 cannot run split into mj_step1/mj_step2 (MuJoCo would use Euler); use implicitfast"
        )
    if not isinstance(controller, ComputedTorque):
        raise MujocoWalkError(f"the MuJoCo walk needs a computed-torque gait controller, got {controller!r}")
    if not (steps >= 1 and hold_time >= 0.0 and max_step_time > 0.0 and stance in LEG_NAMES):
        raise MujocoWalkError(
            f"walk_in_mujoco: steps >= 1, hold_time >= 0, max_step_time > 0 and stance in {LEG_NAMES} needed, got "
            f"{steps}, {hold_time}, {max_step_time}, {stance!r}"
        )


def walk_in_mujoco(
    design: BipedDesign,
    constraint: VirtualConstraint,
    controller: ComputedTorque,
    start: FloatArray,
    stance: str = "right",
    steps: int = 20,
    contact: WalkingContact | None = None,
    hold_time: float = HOLD_TIME,
    max_step_time: float = 2.0,
) -> MujocoWalk:
    """Walks ``steps`` steps in MuJoCo from a post-impact state (see the module docstring).

    Args:
        design: The biped (its walking MJCF is the plant).
        constraint: The gait's h_d (:meth:`~biped_pin.walking.gait.Gait.virtual_constraint`).
        controller: The gait's computed-torque gains (the model is MuJoCo's, never ``controller.model``).
        start: Post-impact state (q_i, q_m, dq_i, dq_m) of ``stance`` [rad, rad/s], both feet on the floor.
        stance: Stance leg of the first step.
        steps: Steps to walk (>= 1).
        contact: The walking MJCF's settings (None: the measured defaults of :class:`WalkingContact`).
        hold_time: Torque hold after each touchdown [s] (>= 0).
        max_step_time: A step longer than this ends the walk ("no touchdown") [s].

    Raises:
        MujocoWalkError: MuJoCo is not installed, the controller is not computed torque, or an
            argument is out of range.
    """
    contact = contact or WalkingContact()
    _check_arguments(controller, stance, steps, hold_time, max_step_time, contact)
    plant = _Plant(design, contact)
    plant.set_state(np.asarray(start, float), stance)
    mj, m, d = plant.mj, plant.model, plant.data
    done: list[MujocoStep] = []
    armed, hold_end, u, last_touchdown = False, -1.0, 0.0, 0.0
    peak, ratio, ratio_time = 0.0, 0.0, 0.0
    pending: dict[str, float] = {}
    lost = 0  # time steps without a stance contact (outside the holds)
    while True:
        mj.mj_step1(m, d)  # positions, velocities, collisions at time t
        t = float(d.time)
        if hold_end >= 0.0 and t >= hold_end - 1e-12:  # the transient is over: the new stance leg takes over
            stance, hold_end, armed = _other(stance), -1.0, False
            x = plant.reduced_state(stance)
            done.append(MujocoStep(stance=_other(stance), post_state=tuple(float(v) for v in x), **pending))  # type: ignore[arg-type]
            peak, ratio, ratio_time = 0.0, 0.0, 0.0
            if len(done) == steps:
                return MujocoWalk(tuple(done), "completed", contact, hold_time, lost)
        if hold_end < 0.0:
            u = control_torque(plant, constraint, controller, stance)
            peak = max(peak, abs(u))
        d.ctrl[0] = u
        mj.mj_step2(m, d)  # the contact forces of time t, then the step to t + dt
        if hold_end < 0.0:
            if plant.foot_contact(_other(stance)) is None:
                armed = True
            elif armed:  # touchdown at time t: hold the torque through the contact transient
                feet_x = {leg: float(d.site_xpos[plant.feet[leg][0]][0]) for leg in LEG_NAMES}
                pending = {
                    "touchdown_time": t,
                    "duration": t - last_touchdown,
                    "length": feet_x[_other(stance)] - feet_x[stance],
                    "peak_torque": peak,
                    "max_friction_ratio": ratio,
                    "max_friction_time": ratio_time,
                }
                last_touchdown, hold_end = t, t + hold_time
        if hold_end < 0.0:  # single support: the stance foot's friction demand
            force = plant.foot_contact(stance)
            if force is None:
                lost += 1
            elif force[0] > 0.0 and force[1] / force[0] > ratio:
                ratio, ratio_time = float(force[1] / force[0]), t - last_touchdown
        if d.xpos[plant.body][2] < FALL_HEIGHT or not np.all(np.isfinite(d.qpos)):
            return MujocoWalk(tuple(done), "fall", contact, hold_time, lost)
        if d.time - last_touchdown > max_step_time:
            return MujocoWalk(tuple(done), "no touchdown", contact, hold_time, lost)


def per_step_contraction(walk: MujocoWalk, steady_step_time: float, first: int = 0, count: int = 5) -> float:
    """Geometric mean of e_{k+1} / e_k over ``count`` steps from step ``first``, e_k = step time - steady [-].

    The step-time deviation of a perturbed walk shrinks by the return map's dominant eigenvalue per
    step once the faster modes have died out (the others of the paper's gait are ~1e-3).
    """
    e = np.array([s.duration for s in walk.steps[first : first + count + 1]]) - steady_step_time
    if len(e) < count + 1 or np.any(e == 0.0):
        raise MujocoWalkError(f"per_step_contraction: needs {count + 1} steps with a nonzero deviation from {first}")
    return float(np.exp(np.mean(np.log(np.abs(e[1:] / e[:-1])))))
