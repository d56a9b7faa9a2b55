r"""The walking variant of the MJCF export: ground contact made for walking, not for pinned motion.

The plain export (:mod:`biped_pin.model.mjcf`) is made for pinned passive motion: RK4, 12 mm foot
spheres resting on a floor one radius down. Walked with contact, that file is wrong three ways: a
12 mm sphere rolls along the floor as the tibia turns (its centre, the foot point, moves by
``radius * tibia rotation``: 3.0 mm over a step of the main job's gait) and meets the ground with
its rim, not the foot point; a critically damped contact (damping ratio 1) lets the landing foot
rebound (at 0.075 m/s); and RK4 cannot run split into ``mj_step1``/``mj_step2`` (MuJoCo falls
back to Euler there), which a controller that sets the torque from the current state needs.

:class:`WalkingContact` holds the settings written instead; each default was measured by walking
the main job's gait (``tests/test_mujoco_walk.py``, docs: *Model files and interop*):

* **Point-like feet** (:attr:`WalkingContact.foot_radius` = 0.2 mm): the foot sphere is centred
  on the model's foot point and the floor lies one radius below z = 0, so contact starts when
  the foot point reaches z = 0 and rolling moves the foot point by 0.01 mm per step. A sphere,
  because MuJoCo has no point geom.
* **A plastic contact**: ``solref = (1 ms, 3)``, an over-damped constraint (damping ratio 3 > 1)
  that stops the foot (largest upward velocity after touchdown 0.012 m/s, against 0.075 m/s at
  ratio 1); the time constant is 10 time steps (MuJoCo needs >= 2) and sets the ~1 ms impact
  transient. ``solimp`` is MuJoCo's default (0.9, 0.95, 1 mm): a
  stiffer impedance (0.99, 0.999) made the stance foot chatter (it left the floor in 1-10 % of
  the time steps and crept backwards by up to 0.3 mm per step).
* **Friction**: Coulomb ``mu`` (default 0.65, the paper's) on an elliptic cone with ``condim 3``
  (sliding only; no torsional or rolling friction, so the point foot turns freely like a pin).
* **Integrator**: ``implicitfast`` at 1e-4 s with the Newton solver, stable through the stiff
  contact. It is first order (pinned passive motion drifts ~1e-3 rad in 0.25 s against the
  reduced dynamics, where the plain export's RK4 stays within 2e-6 rad).
* **Contacts**: two explicit ``<pair>`` elements (each foot with the floor); no other geom
  collides. The crank ``motor`` is unlimited (the URDF's effort limit is a nominal rating; a
  walk reports its peak torque instead of clipping it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from biped_pin._common import xml_number
from biped_pin.errors import MjcfError

__all__ = ["WalkingContact", "walking_option_line", "floor_line", "contact_lines", "FLOOR_GEOM"]

#: Name of the floor geom in both exports.
FLOOR_GEOM: str = "floor"


@dataclass(frozen=True)
class WalkingContact:
    """Contact and integration settings of the walking MJCF (SI; see the module docstring).

    Attributes:
        mu: Coulomb friction coefficient of the feet on the floor [-] (> 0).
        foot_radius: Radius of each foot's contact sphere, centred on the foot point [m] (> 0).
        time_constant: Contact ``solref`` time constant [s] (>= 2 time steps).
        damping_ratio: Contact ``solref`` damping ratio [-] (> 1: plastic, no rebound).
        solimp: Contact impedance (d0, dwidth, width [m]).
        timestep: Integration step [s] (> 0).
        integrator: MuJoCo integrator name.
        noslip_iterations: Iterations of MuJoCo's noslip post-processor (0: off), which removes
            the creep of soft friction.
    """

    mu: float = 0.65
    foot_radius: float = 2e-4
    time_constant: float = 1e-3
    damping_ratio: float = 3.0
    solimp: tuple[float, float, float] = (0.9, 0.95, 1e-3)
    timestep: float = 1e-4
    integrator: str = "implicitfast"
    noslip_iterations: int = 0

    def __post_init__(self) -> None:
        for name in ("mu", "foot_radius", "time_constant", "damping_ratio", "timestep"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise MjcfError(f"walking contact: {name} must be a positive number, got {value!r}")
        if self.time_constant < 2.0 * self.timestep:
            raise MjcfError(
                f"walking contact: time_constant {self.time_constant:g} s is below 2 time steps "
                f"({2.0 * self.timestep:g} s), which MuJoCo would silently raise; lengthen it or shorten the timestep"
            )
        d0, dwidth, width = (float(v) for v in self.solimp)
        if not (0.0 < d0 < 1.0 and 0.0 < dwidth < 1.0 and width > 0.0):
            raise MjcfError(f"walking contact: solimp {self.solimp} must be (d0, dwidth) in (0, 1) and width > 0")
        if self.integrator not in ("implicitfast", "implicit", "Euler", "RK4"):
            raise MjcfError(
                f"walking contact: integrator {self.integrator!r} is not a MuJoCo integrator "
                "(implicitfast, implicit, Euler, RK4)"
            )


def walking_option_line(settings: WalkingContact, solver: str, gravity: float) -> str:
    """The ``<option>`` element: timestep, integrator, solver, elliptic cone, gravity."""
    return (
        f'  <option timestep="{xml_number(settings.timestep)}" integrator="{settings.integrator}" {solver} '
        f'cone="elliptic" noslip_iterations="{int(settings.noslip_iterations)}" gravity="0 0 {xml_number(-gravity)}"/>'
    )


def floor_line(depth: float, pairs_only: bool = False) -> str:
    """The floor plane, ``depth`` [m] below z = 0 (a foot sphere's radius: the foot point touches z = 0).

    ``pairs_only``: the floor collides only through explicit ``<pair>`` elements (else with every
    geom of ``contype`` 1, the plain export's feet).
    """
    affinity = "0" if pairs_only else "1"
    return (
        f'    <geom name="{FLOOR_GEOM}" type="plane" pos="0 0 {xml_number(-depth)}" size="5 1 0.05" '
        f'rgba="0.85 0.85 0.8 1" contype="0" conaffinity="{affinity}"/>'
    )


def contact_lines(settings: WalkingContact, foot_geoms: dict[str, str]) -> list[str]:
    """``<contact>`` with one ``<pair>`` per foot (leg -> foot geom name) and the floor."""
    solref = f"{xml_number(settings.time_constant)} {xml_number(settings.damping_ratio)}"
    solimp = " ".join(xml_number(float(v)) for v in settings.solimp)
    mu = xml_number(settings.mu)
    out = ["  <contact>"]
    for leg, geom in foot_geoms.items():
        out.append(
            f'    <pair name="{leg}_foot_floor" geom1="{geom}" geom2="{FLOOR_GEOM}" condim="3" '
            f'friction="{mu} {mu} 0 0 0" solref="{solref}" solimp="{solimp}"/>'
        )
    out.append("  </contact>")
    return out
