r"""The compass-gait biped (point feet, hip actuator) as a :class:`biped_pin.model.walker.Walker`.

The textbook walker of Goswami, Thuilot and Espiau (1996) and Spong: two straight rigid legs
of length ``l`` joined at a hip, point masses only — ``m_h`` at the hip and ``m`` on each leg
at distance ``b`` from the hip (``a = l - b`` from the foot) — and a motor between the legs.

Open tree (URDF, same planar base as the single-DOF biped of :mod:`biped_pin.model.urdf`)::

    base --base_x (prismatic, x)--> base_x_link --base_z (prismatic, z)--> base_z_link
         --base_pitch (revolute, 0 -1 0)--> leg_a --hip (revolute, 0 -1 0, actuated)--> leg_b

The base places the hip: ``base_x``, ``base_z`` are the hip's world (x, z) and ``base_pitch``
is leg a's world angle. Each leg's link frame has its origin at the hip and +x along
hip -> foot; the feet are the massless frames ``leg_a_foot`` and ``leg_b_foot`` at
``(l, 0, 0)``. As every revolute joint turns about -y (:mod:`biped_pin.conventions`),
``hip = theta_b - theta_a`` with ``theta`` the legs' counter-clockwise world angles from +x
(about ``-pi/2`` for a vertical leg).

Inertials are the exact point masses: ``leg_a`` carries ``m_h`` at its origin plus ``m`` at
``(b, 0, 0)``, i.e. mass ``m_h + m`` with its centre of mass at ``m b / (m_h + m)`` and
``I_yy = I_zz = m_h m b^2 / (m_h + m)``, ``I_xx = 0`` about it; ``leg_b`` carries ``m`` at
``(b, 0, 0)`` with a zero inertia tensor. Pinocchio accepts zero rotational inertia, and the
joint-space mass matrix stays positive definite because every joint moves at least one mass
(``b > 0``: the hip joint has the inertia ``m b^2``).

Reduced coordinates (:class:`biped_pin.model.walker.CoordinateMap`), for stance leg ``s`` and swing
leg ``w``: ``q_i = theta_w - theta_s`` (the actuated relative angle; ``+hip`` for stance a,
``-hip`` for stance b) and ``q_m = theta_s`` (the stance leg's absolute angle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from biped_pin._common import xml_number
from biped_pin.conventions import GRAVITY, JOINT_AXIS
from biped_pin.errors import DesignError
from biped_pin.model.sidecar import SIDECAR_FORMAT
from biped_pin.model.urdf_tree import planar_base_joints
from biped_pin.model.walker import CoordinateMap, Walker
from biped_pin.output import generator_version, stamp

__all__ = [
    "CompassGait",
    "COMPASS_GAIT_LEGS",
    "COMPASS_GAIT_ACTUATED_JOINT",
    "compass_gait_urdf",
    "compass_gait_sidecar",
    "compass_gait_walker",
]

FloatArray = NDArray[np.float64]

#: Leg names; the leg's link is ``leg_{name}``, its foot frame ``leg_{name}_foot``.
COMPASS_GAIT_LEGS: tuple[str, str] = ("a", "b")

#: The motor-driven joint (between the legs, at the hip).
COMPASS_GAIT_ACTUATED_JOINT: str = "hip"

#: Reference configuration: stance leg a, legs apart symmetrically, both feet on level ground.
REFERENCE_Q_I: float = 0.4
REFERENCE_Q_M: float = -0.5 * math.pi - 0.2

#: Nominal limits of the hip motor [N m], [rad/s], and of the passive base joints [m/s, rad/s].
HIP_EFFORT_LIMIT: float = 100.0
HIP_VELOCITY_LIMIT: float = 100.0

#: Relative tolerance of the check ``a + b == leg_length``.
LENGTH_SUM_RTOL: float = 1e-9


@dataclass(frozen=True)
class CompassGait:
    """Parameters of the compass-gait biped (Goswami et al. 1996), SI units.

    Attributes:
        leg_length: Leg length l, hip to foot [m].
        a: Distance from the foot to the leg's point mass [m].
        b: Distance from the leg's point mass to the hip [m]; ``a + b == leg_length``.
        leg_mass: Point mass m on each leg [kg].
        hip_mass: Point mass m_h at the hip [kg].
        gravity: Gravitational acceleration g, along -z [m/s^2].
        name: Robot name written into the URDF.
    """

    leg_length: float = 1.0
    a: float = 0.5
    b: float = 0.5
    leg_mass: float = 5.0
    hip_mass: float = 10.0
    gravity: float = GRAVITY
    name: str = "compass_gait"

    def __post_init__(self) -> None:
        for name in ("leg_length", "a", "b", "leg_mass", "hip_mass", "gravity"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise DesignError(name, f"must be a finite number, got {value!r}")
        if self.leg_length <= 0.0:
            raise DesignError("leg_length", f"must be positive, got {self.leg_length!r} m")
        if self.b <= 0.0:
            raise DesignError(
                "b", f"must be positive (a leg mass at the hip gives the hip joint no inertia), got {self.b!r} m"
            )
        if self.a < 0.0:
            raise DesignError("a", f"must be non-negative, got {self.a!r} m")
        if abs(self.a + self.b - self.leg_length) > LENGTH_SUM_RTOL * self.leg_length:
            raise DesignError(
                "a",
                f"a + b must equal leg_length: {self.a!r} + {self.b!r} != {self.leg_length!r} m; "
                "set a = leg_length - b",
            )
        if self.leg_mass <= 0.0:
            raise DesignError("leg_mass", f"must be positive, got {self.leg_mass!r} kg")
        if self.hip_mass < 0.0:
            raise DesignError("hip_mass", f"must be non-negative, got {self.hip_mass!r} kg")
        if self.gravity < 0.0:
            raise DesignError("gravity", f"must be non-negative (it acts along -z), got {self.gravity!r} m/s^2")
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise DesignError("name", f"must be an identifier-like robot name, got {self.name!r}")


# --------------------------------------------------------------------------- URDF text


def _nums(values: tuple[float, ...]) -> str:
    return " ".join(xml_number(v) for v in values)


def _leg_inertials(params: CompassGait) -> dict[str, tuple[float, float, float, float]]:
    """Link -> (mass [kg], com x [m], I_xx, I_yy = I_zz about the com [kg m^2]); points on x."""
    m, m_h, b = params.leg_mass, params.hip_mass, params.b
    total = m_h + m
    return {
        "leg_a": (total, m * b / total, 0.0, m_h * m * b**2 / total),
        "leg_b": (m, b, 0.0, 0.0),
    }


def _inertial_xml(mass: float, com_x: float, ixx: float, iyy: float) -> str:
    return (
        "    <inertial>\n"
        f'      <origin xyz="{_nums((com_x, 0.0, 0.0))}" rpy="0 0 0"/>\n'
        f'      <mass value="{xml_number(mass)}"/>\n'
        f'      <inertia ixx="{xml_number(ixx)}" ixy="0" ixz="0" iyy="{xml_number(iyy)}" '
        f'iyz="0" izz="{xml_number(iyy)}"/>\n'
        "    </inertial>\n"
    )


def _joint_xml(
    name: str,
    kind: str,
    parent: str,
    child: str,
    xyz: tuple[float, float, float],
    axis: tuple[float, float, float] | None = None,
    limit: dict[str, float] | None = None,
) -> str:
    out = [
        f'  <joint name="{name}" type="{kind}">\n',
        f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n',
        f'    <origin xyz="{_nums(xyz)}" rpy="0 0 0"/>\n',
    ]
    if axis is not None:
        out.append(f'    <axis xyz="{_nums(axis)}"/>\n')
    if limit:
        out.append("    <limit " + " ".join(f'{k}="{xml_number(v)}"' for k, v in limit.items()) + "/>\n")
    out.append("  </joint>\n")
    return "".join(out)


def _leg_visual_xml(params: CompassGait, leg: str) -> str:
    """A thin bar from the hip to the foot and a sphere at the leg mass (link frame)."""
    ell, b = params.leg_length, params.b
    colour = "leg_a" if leg == "a" else "leg_b"
    return (
        f'    <visual name="leg_{leg}_bar">\n'
        f'      <origin xyz="{_nums((0.5 * ell, 0.0, 0.0))}" rpy="0 0 0"/>\n'
        f'      <geometry>\n        <box size="{_nums((ell, 0.01, 0.02))}"/>\n      </geometry>\n'
        f'      <material name="{colour}"/>\n    </visual>\n'
        f'    <visual name="leg_{leg}_mass">\n'
        f'      <origin xyz="{_nums((b, 0.0, 0.0))}" rpy="0 0 0"/>\n'
        f'      <geometry>\n        <sphere radius="{xml_number(0.04 * ell)}"/>\n      </geometry>\n'
        f'      <material name="{colour}"/>\n    </visual>\n'
    )


def compass_gait_urdf(params: CompassGait | None = None) -> str:
    """URDF text of the compass gait: planar base (hip position, leg a's angle), hip joint, feet.

    The first line is the generated-file stamp of :func:`biped_pin.output.stamp` (so there is
    no XML declaration). Numbers are shortest round-trip decimals, the output deterministic.
    """

    p = params or CompassGait()
    ell = p.leg_length
    turn = {"lower": -math.pi, "upper": math.pi}
    inertials = _leg_inertials(p)
    base = [_joint_xml(j.name, j.kind, j.parent, j.child, j.xyz, j.axis, j.limit) for j in planar_base_joints("leg_a")]
    out = [
        "<!-- Compass-gait biped: point masses m_h at the hip and m on each leg at b from the hip.\n"
        "     base_x, base_z: world (x, z) of the hip; base_pitch: world angle of leg_a (hip -> foot,\n"
        "     counter-clockwise from +x); hip = angle of leg_b - angle of leg_a. Every revolute joint\n"
        "     turns about 0 -1 0. Units: m, kg, rad. -->\n",
        f'<robot name="{p.name}">\n',
        '  <material name="leg_a">\n    <color rgba="0.85 0.33 0.10 1"/>\n  </material>\n',
        '  <material name="leg_b">\n    <color rgba="0.10 0.45 0.85 1"/>\n  </material>\n',
        '  <material name="hip">\n    <color rgba="0.15 0.15 0.15 1"/>\n  </material>\n',
        '  <link name="base"/>\n',
        base[0],
        '  <link name="base_x_link"/>\n',
        base[1],
        '  <link name="base_z_link"/>\n',
        base[2],
        '  <link name="leg_a">\n',
        _inertial_xml(*inertials["leg_a"]),
        _leg_visual_xml(p, "a"),
        '    <visual name="hip_mass">\n      <origin xyz="0 0 0" rpy="0 0 0"/>\n'
        f'      <geometry>\n        <sphere radius="{xml_number(0.06 * ell)}"/>\n      </geometry>\n'
        '      <material name="hip"/>\n    </visual>\n',
        "  </link>\n",
        _joint_xml(
            COMPASS_GAIT_ACTUATED_JOINT,
            "revolute",
            "leg_a",
            "leg_b",
            (0.0, 0.0, 0.0),
            JOINT_AXIS,
            {**turn, "effort": HIP_EFFORT_LIMIT, "velocity": HIP_VELOCITY_LIMIT},
        ),
        '  <link name="leg_b">\n',
        _inertial_xml(*inertials["leg_b"]),
        _leg_visual_xml(p, "b"),
        "  </link>\n",
    ]
    for leg in COMPASS_GAIT_LEGS:
        out.append(_joint_xml(f"leg_{leg}_foot_joint", "fixed", f"leg_{leg}", f"leg_{leg}_foot", (ell, 0.0, 0.0)))
        out.append(f'  <link name="leg_{leg}_foot"/>\n')
    out.append("</robot>\n")
    note = (
        f"biped_pin {generator_version()}, biped_pin.model.compass_gait: {p.name} (compass-gait biped); do not edit "
        "by hand, regenerate with biped_pin.model.compass_gait.compass_gait_urdf"
    )
    return stamp("".join(out), "<!--", note, "-->", kind="urdf")


def compass_gait_sidecar(params: CompassGait | None = None) -> dict[str, Any]:
    """JSON-ready sidecar of :func:`compass_gait_urdf` (format of :data:`biped_pin.model.sidecar.SIDECAR_FORMAT`).

    Keys: ``format``, ``generator``, ``robot``, ``kind`` ("compass_gait"), ``urdf``,
    ``parameters`` (the :class:`CompassGait` fields), ``actuated_joint``, ``closures`` (empty:
    the compass gait is an open tree), ``feet`` (leg -> ``link``, ``point``, ``frame``) and
    ``reference_configuration`` (``stance``, ``stance_foot``, ``q_i``, ``q_m``, ``joints``).
    """

    p = params or CompassGait()
    q = _assemble(p, REFERENCE_Q_I, REFERENCE_Q_M, "a", (0.0, 0.0))
    names = ("base_x", "base_z", "base_pitch", COMPASS_GAIT_ACTUATED_JOINT)
    return {
        "format": SIDECAR_FORMAT,
        "generator": f"biped_pin {generator_version()}",
        "robot": p.name,
        "kind": "compass_gait",
        "urdf": f"{p.name}.urdf",
        "parameters": {
            "leg_length": p.leg_length,
            "a": p.a,
            "b": p.b,
            "leg_mass": p.leg_mass,
            "hip_mass": p.hip_mass,
            "gravity": p.gravity,
        },
        "actuated_joint": COMPASS_GAIT_ACTUATED_JOINT,
        "closures": [],
        "feet": {
            leg: {"link": f"leg_{leg}", "point": [p.leg_length, 0.0, 0.0], "frame": f"leg_{leg}_foot"}
            for leg in COMPASS_GAIT_LEGS
        },
        "reference_configuration": {
            "stance": "a",
            "stance_foot": [0.0, 0.0, 0.0],
            "q_i": REFERENCE_Q_I,
            "q_m": REFERENCE_Q_M,
            "joints": {name: float(value) for name, value in zip(names, q, strict=True)},
        },
    }


# --------------------------------------------------------------------------- walker


def _assemble(params: CompassGait, q_i: float, q_m: float, stance: str, stance_foot: tuple[float, float]) -> FloatArray:
    """Joint values (base_x, base_z, base_pitch, hip) in tree order; angles wrapped to [-pi, pi]."""
    if stance == "a":
        angle_a, angle_b = q_m, q_m + q_i
    elif stance == "b":
        angle_a, angle_b = q_m + q_i, q_m
    else:
        raise ValueError(f"stance must be one of {COMPASS_GAIT_LEGS}, got {stance!r}")
    ell = params.leg_length
    hip_x = float(stance_foot[0]) - ell * math.cos(q_m)
    hip_z = float(stance_foot[1]) - ell * math.sin(q_m)
    return np.array(
        [hip_x, hip_z, math.remainder(angle_a, 2.0 * math.pi), math.remainder(angle_b - angle_a, 2.0 * math.pi)]
    )


def compass_gait_walker(params: CompassGait | None = None) -> Walker:
    r"""The compass gait as a :class:`biped_pin.model.walker.Walker` with an analytical ``assemble``.

    Stance ``"a"``: ``q_i = hip`` and ``q_m`` = world angle of ``leg_a``; stance ``"b"``:
    ``q_i = -hip`` and ``q_m`` = world angle of ``leg_b``. In both, ``q_i`` is the swing leg's
    angle minus the stance leg's, so the two stances have the same reduced dynamics. The
    model's gravity is ``(0, 0, -params.gravity)``; it has no closures.
    """
    p = params or CompassGait()
    try:
        model = pin.buildModelFromXML(compass_gait_urdf(p))
    except Exception as e:  # pinocchio raises plain RuntimeError/ValueError
        raise DesignError("compass_gait", f"Pinocchio could not build the generated URDF: {e}") from e
    model.gravity = pin.Motion(np.array([0.0, 0.0, -p.gravity]), np.zeros(3))
    order = [model.joints[model.getJointId(n)].idx_q for n in ("base_x", "base_z", "base_pitch", "hip")]

    def assemble(q_i: float, q_m: float, stance: str, stance_foot: tuple[float, float]) -> FloatArray:
        values = _assemble(p, float(q_i), float(q_m), stance, stance_foot)
        q = np.zeros(model.nq)
        q[order] = values
        return q

    coordinates = {
        "a": CoordinateMap("a", "b", COMPASS_GAIT_ACTUATED_JOINT, 1.0, 0.0, "leg_a"),
        "b": CoordinateMap("b", "a", COMPASS_GAIT_ACTUATED_JOINT, -1.0, 0.0, "leg_b"),
    }
    feet = {leg: model.getFrameId(f"leg_{leg}_foot", pin.FrameType.BODY) for leg in COMPASS_GAIT_LEGS}
    reference_q = assemble(REFERENCE_Q_I, REFERENCE_Q_M, "a", (0.0, 0.0))
    reference_q.setflags(write=False)
    return Walker(
        name=p.name,
        model=model,
        closures=(),
        foot_frames=MappingProxyType(feet),
        coordinates=MappingProxyType(coordinates),
        assemble=assemble,
        reference_q=reference_q,
        actuated_joint=COMPASS_GAIT_ACTUATED_JOINT,
    )
