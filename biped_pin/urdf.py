r"""Open-tree URDF and loop-closure sidecar of a single-DOF biped (or of one leg mechanism).

URDF cannot describe closed chains, so each leg's two loops are cut at the joints D (femur
loop (14)) and F (tibia loop (16)); both sides of every cut carry a named frame, and a JSON
sidecar lists the closures (point coincidences) for :mod:`biped_pin.model`, which turns them
into ``pin.RigidConstraintModel`` objects. Everything here is pure (design -> text/dict) except
:func:`write_model_files`, the I/O edge.

Link frames (planar (x, y) of :mod:`biped_pin.conventions` -> 3-D (x, y_leg, z)):

=========================  ==============  ===================  ==========================================
link                       origin          +x axis              points in the link frame (planar)
=========================  ==============  ===================  ==========================================
``body``                   O crank pivot   O -> B               B = (r_b, 0)
``crank``                  O               O -> C of the RIGHT  right C = (r_i, 0), E = r_5 (cos a, sin a);
                                           leg                  left C = (-r_i, 0), E = -r_5 (cos a, sin a)
``{leg}_femur_coupler``    C               C -> D               D = (r_3, 0)
``{leg}_femur``            B               B -> K               D = (r_4, 0), K = (r_m, 0)
``{leg}_tibia_coupler``    E               E -> F               F = (r_6, 0)
``{leg}_tibia``            K               F -> P               F = (-r_7, 0), P = (r_9, 0)
=========================  ==============  ===================  ==========================================

with ``a = alpha_mech``. **The two cranks are one rigid driving body** (one motor shaft): the
left leg's arms are the right leg's turned by pi (CC3), so the biped has a single ``crank``
link whose inertial combines both legs' crank triangles. The right leg's parts sit at
``y = -0.04`` m and the left leg's at ``y = +0.04`` m so that a viewer shows them side by side;
every joint axis is along y, so the offset changes nothing in the sagittal plane.

Joints: every revolute joint has ``axis="0 -1 0"`` and ``rpy="0 0 0"``, so its angle is the
child's link angle minus the parent's, counter-clockwise as in the paper:

* biped base (the root link ``base`` is massless; there is no ``world`` link):
  ``base_x`` (prismatic, x) -> ``base_z`` (prismatic, z) -> ``base_pitch`` (revolute) -> ``body``.
  ``base_x``/``base_z`` are the world position of O, ``base_pitch`` the body pitch q_b.
* ``crank`` (continuous, actuated): body -> crank at O; its angle is the RIGHT leg's
  body-relative crank angle (the left leg's is ``crank + pi``).
* ``{leg}_hip`` (revolute): body -> femur at B; ``{leg}_knee`` (revolute): femur -> tibia at K.
* ``{leg}_femur_coupler`` / ``{leg}_tibia_coupler`` (continuous, passive): crank -> coupler at
  that leg's C / E. They turn without bound relative to the crank, hence continuous.

Continuous joints have ``nq = 2`` (cos, sin) and ``nv = 1`` in Pinocchio. Named frames (fixed
joints ``{frame}_joint`` to massless links) mark the cut points ``{leg}_femur_coupler_D``,
``{leg}_femur_D``, ``{leg}_tibia_coupler_F``, ``{leg}_tibia_F`` and the foot ``{leg}_foot``.

Inertials: each link's mass, centre of mass and planar moment ``I_yy`` come from
:meth:`BipedDesign.leg_inertials`; the body link carries ``2 m_b`` in the biped (the body is
counted once per mechanism). The out-of-plane moments do not enter planar dynamics (the
inertia tensors are diagonal, so a rotation about y produces no gyroscopic torque); they are
those of a lamina with the planar moment split equally between x and z, thickened by
:data:`OUT_OF_PLANE_THICKNESS`: ``I_xx = I_zz = I_yy / 2 + m t^2 / 12``, which satisfies the
triangle inequality strictly (``I_xx + I_zz > I_yy``) as MuJoCo requires. **Massless links**
(``base``, ``base_x_link``, ``base_z_link``, the cut-point frames and the feet) carry an
explicit ``<inertial>`` with mass 0 and zero inertia: without one PyBullet and urchin assume
1 kg per link. A ``<mujoco><compiler boundmass boundinertia fusestatic/></mujoco>`` extension
element (ignored by the other parsers) lets MuJoCo's URDF import lift them to
:data:`MUJOCO_BOUND_MASS` / :data:`MUJOCO_BOUND_INERTIA`, so every consumer sees the design's
mass (MuJoCo: plus 13 * MUJOCO_BOUND_MASS = 1.3e-8 kg). :func:`model_file_texts` refuses a
design whose real links are not above those bounds (:class:`UrdfExportError`).

Contact and actuation: each foot link has a ``<collision>`` sphere of radius
:data:`FOOT_SPHERE_RADIUS` centred on the foot point (the links have none, so the legs never
collide with each other), and a ``<transmission>`` (SimpleTransmission, effort interface,
reduction 1) makes the ``crank`` joint actuated for Drake (actuator ``crank_motor``) and
ros2_control.

Reference configuration (sidecar): the level double support of
:func:`biped_pin.composition.design_double_support` with the RIGHT leg in stance, its foot at
the world origin and the swing foot on the ground ahead, for the step length
:data:`DEFAULT_STEP_LENGTH` (the paper's 0.49 m/s at 2 steps/s), or, when the design cannot
reach that, 90 % of its largest upright level step length.

Files (:func:`write_model_files`): ``{name}.urdf`` + ``{name}.closures.json`` (biped) and
``{name}_leg.urdf`` + ``{name}_leg.closures.json`` (one leg). Each starts with the stamp of
:mod:`biped_pin.output` on its first line (``<!-- generated by biped_pin ... -->`` in the URDF,
which therefore has no XML declaration; a ``"_generated"`` key in the JSON) so biped_pin can
tell its own, unedited files from a user's. Numbers are written as shortest round-trip
decimals, so the parsed values are bit-exact and the output is deterministic on one machine;
on another CPU numpy's SIMD kernels may move the last digits (a few ulps, well below 1e-12),
so tests compare the committed files structurally and their numbers within 1e-12.

Sidecar keys (format :data:`SIDECAR_FORMAT`): ``format``, ``generator``, ``robot``, ``kind``
("biped" | "leg"), ``urdf``, ``geometry`` (the :class:`LegGeometry` fields), ``actuated_joint``,
``configuration_map`` (``base`` joints, ``crank``, per leg its joint names, ``crank_offset``
and ``y_offset``), ``closures`` (list of ``name``, ``loop``, ``leg``, ``point``, ``link1``,
``point1`` (3-D, link1 frame), ``frame1``, ``link2``, ``point2``, ``frame2``), ``feet`` (leg ->
``link``, ``point``, ``frame``) and ``reference_configuration`` (``stance``, ``stance_foot``,
``step_length``, ``step_length_rule``, ``q_i``, ``q_m``, ``joints``: name -> value).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._common import xml_number
from .composition import DoubleSupport, design_double_support
from .conventions import JOINT_AXIS, LEG_NAMES, wrap_angle
from .design import BipedDesign, LegGeometry, LinkInertial, combine_inertials, paper_design
from .errors import BipedPinError, OutputExistsError
from .kinematics import leg_kinematics, stance_leg_kinematics
from .output import GENERATED_MARKER, StagedDirectory, stamp, was_generated

__all__ = [
    "SIDECAR_FORMAT",
    "DEFAULT_STEP_LENGTH",
    "LEG_Y_OFFSET",
    "LEG_CRANK_OFFSET",
    "BASE_JOINTS",
    "ACTUATED_JOINT",
    "biped_urdf",
    "leg_urdf",
    "model_urdf",
    "biped_closures",
    "leg_closures",
    "model_closures",
    "sidecar_json",
    "joint_coordinates",
    "reference_double_support",
    "upright_step_lengths",
    "model_file_texts",
    "write_model_files",
    "leg_joint_names",
    "legs_of",
    "generator_version",
]

Kind = Literal["biped", "leg"]

#: Version tag of the closures sidecar; bump the number on incompatible changes.
SIDECAR_FORMAT: str = "biped_pin.closures/1"

#: Lateral (y) position of each leg's parts [m]; any value works, all joint axes are along y.
LEG_Y_OFFSET: dict[str, float] = {"right": -0.04, "left": 0.04}

#: Offset of each leg's crank angle from the ``crank`` joint [rad] (CC3).
LEG_CRANK_OFFSET: dict[str, float] = {"right": 0.0, "left": math.pi}

#: Step length of the reference double support [m]: the paper's 0.49 m/s at 2 steps/s.
DEFAULT_STEP_LENGTH: float = 0.245

#: Fraction of the largest upright level step used when DEFAULT_STEP_LENGTH is out of reach.
FALLBACK_STEP_FRACTION: float = 0.9

#: Thickness used only for the out-of-plane moments of inertia [m].
OUT_OF_PLANE_THICKNESS: float = 0.01

#: Joints of the planar base, in tree order (biped only).
BASE_JOINTS: tuple[str, str, str] = ("base_x", "base_z", "base_pitch")

#: The motor-driven joint.
ACTUATED_JOINT: str = "crank"

#: Nominal limits of the crank joint: the paper's peak torque is 3.6 N m at ~6.3 rad/s.
CRANK_EFFORT_LIMIT: float = 10.0
CRANK_VELOCITY_LIMIT: float = 30.0
PASSIVE_VELOCITY_LIMIT: float = 100.0

#: Lower bounds MuJoCo's URDF import applies to every body (the ``<mujoco><compiler boundmass
#: boundinertia/>`` extension element of the URDF) [kg] and [kg m^2]. Only the massless helper
#: links ``base_x_link`` and ``base_z_link`` are raised to them (the fixed-joint frame links are
#: fused into their parents), so MuJoCo's biped is 2 * MUJOCO_BOUND_MASS heavier than the others'.
#: A link with a real mass or moment at or below these bounds is refused (:class:`UrdfExportError`).
MUJOCO_BOUND_MASS: float = 1e-9
MUJOCO_BOUND_INERTIA: float = 1e-12

#: Radius of the collision (and visual) sphere at each foot [m].
FOOT_SPHERE_RADIUS: float = 0.012


class UrdfExportError(BipedPinError, ValueError):
    """The URDF would be rejected or silently changed by a consumer (names the link and the bound)."""


_COLOURS: dict[str, str] = {
    "body": "0.55 0.55 0.55 1",
    "crank": "0.15 0.15 0.15 1",
    "right": "0.85 0.33 0.10 1",
    "left": "0.10 0.45 0.85 1",
    "foot": "0.10 0.70 0.20 1",
}
_BAR_WIDTH = 0.006  # visual thickness along y [m]
_BAR_HEIGHT = 0.012  # visual height in the plane [m]


def leg_joint_names(leg: str) -> dict[str, str]:
    """URDF joint names of one leg keyed by role (hip, knee, femur_coupler, tibia_coupler)."""
    return {role: f"{leg}_{role}" for role in ("hip", "knee", "femur_coupler", "tibia_coupler")}


def legs_of(kind: Kind) -> tuple[str, ...]:
    """Legs present in a model: both for a biped, the right one for a leg model."""
    return LEG_NAMES if kind == "biped" else (LEG_NAMES[0],)


# --------------------------------------------------------------------------- tree description


@dataclass(frozen=True)
class _Visual:
    shape: str  # "box" | "cylinder" | "sphere"
    size: tuple[float, ...]
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    material: str


@dataclass(frozen=True)
class _Link:
    name: str
    inertial: LinkInertial | None = None
    visuals: tuple[_Visual, ...] = ()
    collisions: tuple[_Visual, ...] = ()


@dataclass(frozen=True)
class _Joint:
    name: str
    kind: str  # "prismatic" | "revolute" | "continuous" | "fixed"
    parent: str
    child: str
    xyz: tuple[float, float, float]
    axis: tuple[float, float, float] = JOINT_AXIS
    limit: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class _Tree:
    robot: str
    kind: Kind
    links: tuple[_Link, ...]
    joints: tuple[_Joint, ...]
    closures: tuple[dict[str, Any], ...]
    feet: dict[str, dict[str, Any]]


def _p3(point_xy: NDArray[np.float64] | tuple[float, float], y: float = 0.0) -> tuple[float, float, float]:
    """Planar (x, y) -> 3-D (x, y_offset, z) as a tuple of floats."""
    return (float(point_xy[0]), float(y), float(point_xy[1]))


def _bar(start: NDArray[np.float64], end: NDArray[np.float64], y: float, material: str) -> _Visual:
    """A thin box from ``start`` to ``end`` (planar, link frame) at lateral position ``y``."""
    d = np.asarray(end, float) - np.asarray(start, float)
    mid = 0.5 * (np.asarray(start, float) + np.asarray(end, float))
    angle = math.atan2(d[1], d[0])
    # A rotation about +y by -angle maps +x onto (cos angle, 0, sin angle).
    return _Visual(
        "box", (float(np.hypot(d[0], d[1])), _BAR_WIDTH, _BAR_HEIGHT), _p3(mid, y), (0.0, -angle, 0.0), material
    )


def _rotated_pi(inertial: LinkInertial) -> LinkInertial:
    """The same part turned by pi about the frame origin (the left leg's crank triangle)."""
    return LinkInertial(inertial.mass, (-inertial.com[0], -inertial.com[1]), inertial.inertia)


def _crank_points(g: LegGeometry, leg: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """C and E of ``leg`` in the crank link frame (planar) [m]."""
    c = np.array([g.crank_length, 0.0])
    e = g.crank_arm_length * np.array([math.cos(g.alpha_mech), math.sin(g.alpha_mech)])
    return (c, e) if leg == "right" else (-c, -e)


def _out_of_plane_moment(inertial: LinkInertial) -> float:
    """I_xx = I_zz of a link [kg m^2] (see the module docstring)."""
    return 0.5 * inertial.inertia + inertial.mass * OUT_OF_PLANE_THICKNESS**2 / 12.0


def _check_consumer_bounds(tree: _Tree) -> None:
    """Raises :class:`UrdfExportError` when MuJoCo's bounds would change (or reject) a massive link."""
    for link in tree.links:
        if link.inertial is not None:
            _check_link_bounds(link)


def _check_link_bounds(link: _Link) -> None:
    assert link.inertial is not None
    fix = "give the part a realistic mass and planar moment of inertia (BipedDesign.masses or .inertials)"
    if not link.inertial.mass > MUJOCO_BOUND_MASS:
        raise UrdfExportError(
            f"link {link.name!r}: mass {link.inertial.mass:.3g} kg is not above MuJoCo's bound "
            f"{MUJOCO_BOUND_MASS:g} kg (MuJoCo would reject or re-weigh it); {fix}"
        )
    moments = {"I_yy": link.inertial.inertia, "I_xx = I_zz": _out_of_plane_moment(link.inertial)}
    for label, value in moments.items():
        if not value > MUJOCO_BOUND_INERTIA:
            raise UrdfExportError(
                f"link {link.name!r}: {label} = {value:.3g} kg m^2 is not above MuJoCo's bound "
                f"{MUJOCO_BOUND_INERTIA:g} kg m^2 (MuJoCo would reject or change it); {fix}"
            )


def _mechanism_tree(design: BipedDesign, kind: Kind) -> _Tree:
    if kind not in ("biped", "leg"):
        raise ValueError(f"kind must be 'biped' or 'leg', got {kind!r}")
    g = design.geometry
    inertials = design.leg_inertials()
    legs = legs_of(kind)
    zero = np.zeros(2)
    links: list[_Link] = []
    joints: list[_Joint] = []

    body_inertial = combine_inertials([inertials.body, inertials.body]) if kind == "biped" else inertials.body
    body_visual = _Visual(
        "box",
        (g.body_length, 2.0 * abs(LEG_Y_OFFSET["left"]) - 0.02, 2.0 * _BAR_HEIGHT),
        (0.5 * g.body_length, 0.0, 0.0),
        (0.0, 0.0, 0.0),
        "body",
    )
    if kind == "biped":
        links += [_Link("base"), _Link("base_x_link"), _Link("base_z_link")]
        far = {"lower": -1000.0, "upper": 1000.0, "effort": 0.0, "velocity": PASSIVE_VELOCITY_LIMIT}
        joints += [
            _Joint("base_x", "prismatic", "base", "base_x_link", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), far),
            _Joint(
                "base_z",
                "prismatic",
                "base_x_link",
                "base_z_link",
                (0.0, 0.0, 0.0),
                (0.0, 0.0, 1.0),
                {"lower": -10.0, "upper": 10.0, "effort": 0.0, "velocity": PASSIVE_VELOCITY_LIMIT},
            ),
            _Joint(
                "base_pitch",
                "revolute",
                "base_z_link",
                "body",
                (0.0, 0.0, 0.0),
                JOINT_AXIS,
                {"lower": -math.pi, "upper": math.pi, "effort": 0.0, "velocity": PASSIVE_VELOCITY_LIMIT},
            ),
        ]
    links.append(_Link("body", body_inertial, (body_visual,)))

    crank_parts = [inertials.crank] + ([_rotated_pi(inertials.crank)] if kind == "biped" else [])
    shaft_y = [LEG_Y_OFFSET[leg] for leg in legs] + [0.0]
    shaft_len = max(shaft_y) - min(shaft_y)
    crank_visuals = [
        _Visual(
            "cylinder",
            (0.006, shaft_len),
            (0.0, 0.5 * (max(shaft_y) + min(shaft_y)), 0.0),
            (0.5 * math.pi, 0.0, 0.0),
            "crank",
        )
    ]
    for leg in legs:
        c, e = _crank_points(g, leg)
        y = LEG_Y_OFFSET[leg]
        crank_visuals += [_bar(zero, c, y, "crank"), _bar(zero, e, y, "crank"), _bar(c, e, y, "crank")]
    links.append(_Link("crank", combine_inertials(crank_parts), tuple(crank_visuals)))
    joints.append(
        _Joint(
            "crank",
            "continuous",
            "body",
            "crank",
            (0.0, 0.0, 0.0),
            JOINT_AXIS,
            {"effort": CRANK_EFFORT_LIMIT, "velocity": CRANK_VELOCITY_LIMIT},
        )
    )

    passive_revolute = {"lower": -math.pi, "upper": math.pi, "effort": 0.0, "velocity": PASSIVE_VELOCITY_LIMIT}
    passive_continuous = {"effort": 0.0, "velocity": PASSIVE_VELOCITY_LIMIT}
    closures: list[dict[str, Any]] = []
    feet: dict[str, dict[str, Any]] = {}
    for leg in legs:
        y = LEG_Y_OFFSET[leg]
        c, e = _crank_points(g, leg)
        names = leg_joint_names(leg)
        d_coupler = np.array([g.femur_coupler_length, 0.0])
        d_femur = np.array([g.femur_lever_length, 0.0])
        knee = np.array([g.femur_length, 0.0])
        f_coupler = np.array([g.tibia_coupler_length, 0.0])
        f_tibia = np.array([-g.tibia_lever_length, 0.0])
        foot = np.array([g.tibia_length, 0.0])
        links += [
            _Link(f"{leg}_femur_coupler", inertials.femur_coupler, (_bar(zero, d_coupler, 0.0, leg),)),
            _Link(f"{leg}_femur", inertials.femur, (_bar(zero, knee, 0.0, leg),)),
            _Link(f"{leg}_tibia_coupler", inertials.tibia_coupler, (_bar(zero, f_coupler, 0.0, leg),)),
            _Link(f"{leg}_tibia", inertials.tibia, (_bar(f_tibia, foot, 0.0, leg),)),
        ]
        joints += [
            _Joint(
                names["hip"],
                "revolute",
                "body",
                f"{leg}_femur",
                _p3((g.body_length, 0.0), y),
                JOINT_AXIS,
                passive_revolute,
            ),
            _Joint(names["knee"], "revolute", f"{leg}_femur", f"{leg}_tibia", _p3(knee), JOINT_AXIS, passive_revolute),
            _Joint(
                names["femur_coupler"],
                "continuous",
                "crank",
                f"{leg}_femur_coupler",
                _p3(c, y),
                JOINT_AXIS,
                passive_continuous,
            ),
            _Joint(
                names["tibia_coupler"],
                "continuous",
                "crank",
                f"{leg}_tibia_coupler",
                _p3(e, y),
                JOINT_AXIS,
                passive_continuous,
            ),
        ]
        marks = [
            (f"{leg}_femur_coupler_D", f"{leg}_femur_coupler", d_coupler),
            (f"{leg}_femur_D", f"{leg}_femur", d_femur),
            (f"{leg}_tibia_coupler_F", f"{leg}_tibia_coupler", f_coupler),
            (f"{leg}_tibia_F", f"{leg}_tibia", f_tibia),
        ]
        for frame, parent, point in marks:
            links.append(_Link(frame))
            joints.append(_Joint(f"{frame}_joint", "fixed", parent, frame, _p3(point)))
        foot_sphere = _Visual("sphere", (FOOT_SPHERE_RADIUS,), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), "foot")
        links.append(_Link(f"{leg}_foot", None, (foot_sphere,), (foot_sphere,)))
        joints.append(_Joint(f"{leg}_foot_joint", "fixed", f"{leg}_tibia", f"{leg}_foot", _p3(foot)))
        closures += [
            {
                "name": f"{leg}_femur_closure",
                "loop": "femur",
                "leg": leg,
                "point": "D",
                "link1": f"{leg}_femur_coupler",
                "point1": list(_p3(d_coupler)),
                "frame1": f"{leg}_femur_coupler_D",
                "link2": f"{leg}_femur",
                "point2": list(_p3(d_femur)),
                "frame2": f"{leg}_femur_D",
            },
            {
                "name": f"{leg}_tibia_closure",
                "loop": "tibia",
                "leg": leg,
                "point": "F",
                "link1": f"{leg}_tibia_coupler",
                "point1": list(_p3(f_coupler)),
                "frame1": f"{leg}_tibia_coupler_F",
                "link2": f"{leg}_tibia",
                "point2": list(_p3(f_tibia)),
                "frame2": f"{leg}_tibia_F",
            },
        ]
        feet[leg] = {"link": f"{leg}_tibia", "point": list(_p3(foot)), "frame": f"{leg}_foot"}
    robot = design.name if kind == "biped" else f"{design.name}_leg"
    return _Tree(robot, kind, tuple(links), tuple(joints), tuple(closures), feet)


# --------------------------------------------------------------------------- rendering


def generator_version() -> str:
    """Version string written into generated files (``biped_pin.__version__``, else the metadata)."""
    import importlib
    import importlib.metadata

    version = getattr(importlib.import_module("biped_pin"), "__version__", None)
    if version is None:
        try:
            version = importlib.metadata.version("biped_pin")
        except importlib.metadata.PackageNotFoundError:
            version = "unknown"
    return str(version)


def _nums(values: tuple[float, ...] | list[float]) -> str:
    return " ".join(xml_number(v) for v in values)


def _note(kind: Kind, robot: str) -> str:
    what = "biped" if kind == "biped" else "one leg mechanism, body fixed"
    return (
        f"biped_pin {generator_version()}, biped_pin.urdf: open tree of {robot!s} ({what}); do not edit by hand, "
        "regenerate with scripts/export_example_urdf.py or biped_pin.urdf.write_model_files"
    )


def _explanation(robot: str) -> str:
    return (
        "<!-- The loops are cut at D (femur loop) and F (tibia loop); the closures, feet and an assembled\n"
        f"     reference configuration are in {robot}.closures.json. Every revolute joint turns about\n"
        "     0 -1 0, so joint angle = paper angle (counter-clockwise in x-z). Units: m, kg, rad. -->\n"
    )


def _geometry(v: _Visual) -> str:
    if v.shape == "box":
        return f'<box size="{_nums(v.size)}"/>'
    if v.shape == "cylinder":
        return f'<cylinder radius="{xml_number(v.size[0])}" length="{xml_number(v.size[1])}"/>'
    return f'<sphere radius="{xml_number(v.size[0])}"/>'


def _render(tree: _Tree) -> str:
    out = [_explanation(tree.robot), f'<robot name="{tree.robot}">\n']
    for name, rgba in _COLOURS.items():
        out.append(f'  <material name="{name}">\n    <color rgba="{rgba}"/>\n  </material>\n')
    out.append(
        "  <!-- MuJoCo's URDF import: lift the massless helper links to tiny bounds (README, Model files). -->\n"
        f'  <mujoco>\n    <compiler boundmass="{xml_number(MUJOCO_BOUND_MASS)}" '
        f'boundinertia="{xml_number(MUJOCO_BOUND_INERTIA)}" fusestatic="true" discardvisual="true" '
        'angle="radian"/>\n  </mujoco>\n'
    )
    children = {j.child: j for j in tree.joints}
    for link in tree.links:
        if link.name in children:
            j = children[link.name]
            out.append(f'  <joint name="{j.name}" type="{j.kind}">\n')
            out.append(f'    <parent link="{j.parent}"/>\n    <child link="{j.child}"/>\n')
            out.append(f'    <origin xyz="{_nums(j.xyz)}" rpy="0 0 0"/>\n')
            if j.kind != "fixed":
                out.append(f'    <axis xyz="{_nums(j.axis)}"/>\n')
                attrs = " ".join(f'{k}="{xml_number(v)}"' for k, v in j.limit.items())
                out.append(f"    <limit {attrs}/>\n")
            out.append("  </joint>\n")
        out.append(f'  <link name="{link.name}">\n')
        out.append("    <inertial>\n")
        if link.inertial is None:  # massless, declared explicitly (README, Model files)
            out.append('      <origin xyz="0 0 0" rpy="0 0 0"/>\n      <mass value="0"/>\n')
            out.append('      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>\n')
        else:
            m, (cx, cz), iyy = link.inertial.mass, link.inertial.com, link.inertial.inertia
            ixx = _out_of_plane_moment(link.inertial)
            out.append(f'      <origin xyz="{_nums((cx, 0.0, cz))}" rpy="0 0 0"/>\n')
            out.append(f'      <mass value="{xml_number(m)}"/>\n')
            out.append(
                f'      <inertia ixx="{xml_number(ixx)}" ixy="0" ixz="0" iyy="{xml_number(iyy)}" '
                f'iyz="0" izz="{xml_number(ixx)}"/>\n'
            )
        out.append("    </inertial>\n")
        for k, v in enumerate(link.visuals):
            out.append(f'    <visual name="{link.name}_visual_{k}">\n')
            out.append(f'      <origin xyz="{_nums(v.xyz)}" rpy="{_nums(v.rpy)}"/>\n')
            out.append(f"      <geometry>\n        {_geometry(v)}\n      </geometry>\n")
            out.append(f'      <material name="{v.material}"/>\n    </visual>\n')
        for k, v in enumerate(link.collisions):
            out.append(f'    <collision name="{link.name}_collision_{k}">\n')
            out.append(f'      <origin xyz="{_nums(v.xyz)}" rpy="{_nums(v.rpy)}"/>\n')
            out.append(f"      <geometry>\n        {_geometry(v)}\n      </geometry>\n    </collision>\n")
        out.append("  </link>\n")
    if ACTUATED_JOINT in {j.name for j in tree.joints}:
        out.append(
            f'  <transmission name="{ACTUATED_JOINT}_transmission">\n'
            "    <type>transmission_interface/SimpleTransmission</type>\n"
            f'    <joint name="{ACTUATED_JOINT}">\n'
            "      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>\n"
            "    </joint>\n"
            f'    <actuator name="{ACTUATED_JOINT}_motor">\n'
            "      <mechanicalReduction>1</mechanicalReduction>\n"
            "    </actuator>\n"
            "  </transmission>\n"
        )
    out.append("</robot>\n")
    # No XML declaration: the generated-file stamp must be the first line (XML allows this).
    return stamp("".join(out), "<!--", _note(tree.kind, tree.robot), "-->")


def biped_urdf(design: BipedDesign | None = None) -> str:
    """URDF text of the biped: planar base, body, one crank, both legs' open trees."""
    return _render(_mechanism_tree(design or paper_design(), "biped"))


def leg_urdf(design: BipedDesign | None = None) -> str:
    """URDF text of one (right) leg mechanism with the body fixed (root link ``body``)."""
    return _render(_mechanism_tree(design or paper_design(), "leg"))


def model_urdf(design: BipedDesign | None = None, kind: Kind = "biped") -> str:
    """URDF text of ``kind`` ("biped" or "leg")."""
    return biped_urdf(design) if kind == "biped" else leg_urdf(design)


# --------------------------------------------------------------------------- joint coordinates


def joint_coordinates(
    geometry: LegGeometry,
    q_i: ArrayLike,
    q_m: ArrayLike | None = None,
    *,
    stance: str = "right",
    stance_foot: tuple[float, float] = (0.0, 0.0),
    kind: Kind = "biped",
) -> tuple[dict[str, NDArray[np.float64]], dict[str, NDArray[np.float64]]]:
    """URDF joint values and their derivatives from the reduced coordinates, analytically.

    Vectorised: ``q_i`` and ``q_m`` broadcast to a common shape S.

    Args:
        geometry: The legs.
        q_i: Body-relative crank angle of the stance leg [rad] (for a leg model: of the leg).
        q_m: Absolute angle of the stance femur [rad] (biped only; ignored for a leg).
        stance: Stance leg, "right" or "left". With "left" the crank joint is ``q_i - pi``.
        stance_foot: World (x, z) of the stance foot [m] (biped only).
        kind: "biped" or "leg".

    Returns:
        ``(values, rates)``: joint name -> value, shape S [rad or m] (angles wrapped to
        [-pi, pi)), and joint name -> d value / d(q_i, q_m), shape S + (2,) for a biped,
        S + (1,) for a leg.
    """
    if stance not in LEG_NAMES:
        raise ValueError(f"stance must be one of {LEG_NAMES}, got {stance!r}")
    values: dict[str, NDArray[np.float64]] = {}
    rates: dict[str, NDArray[np.float64]] = {}
    if kind == "biped":
        if q_m is None:
            raise ValueError("a biped configuration needs the stance femur angle q_m")
        q_i, q_m = np.broadcast_arrays(np.asarray(q_i, float), np.asarray(q_m, float))
        st = stance_leg_kinematics(geometry, q_i, q_m, stance_foot)
        origin, jac = st.points["O"], st.point_jacobians["O"]
        values.update(base_x=origin[..., 0], base_z=origin[..., 1], base_pitch=np.asarray(wrap_angle(st.body_pitch)))
        rates.update(base_x=jac[..., 0, :], base_z=jac[..., 1, :], base_pitch=st.body_pitch_gradient)
        crank = q_i - LEG_CRANK_OFFSET[stance]
    elif kind == "leg":
        if stance != LEG_NAMES[0]:
            raise ValueError(f"a leg model has only the {LEG_NAMES[0]!r} leg, got stance={stance!r}")
        crank = np.asarray(q_i, float)
    else:
        raise ValueError(f"kind must be 'biped' or 'leg', got {kind!r}")
    unit = np.eye(2 if kind == "biped" else 1)[0]
    values[ACTUATED_JOINT] = np.asarray(wrap_angle(crank))
    rates[ACTUATED_JOINT] = np.ones_like(crank)[..., None] * unit
    for leg in legs_of(kind):
        lk = leg_kinematics(geometry, crank + LEG_CRANK_OFFSET[leg])
        a, r = lk.angles, lk.angle_rates
        names = leg_joint_names(leg)
        joint_angles = {
            "hip": (a["femur"], r["femur"]),
            "knee": (a["tibia"] - a["femur"], r["tibia"] - r["femur"]),
            "femur_coupler": (a["femur_coupler"] - crank, r["femur_coupler"] - 1.0),
            "tibia_coupler": (a["tibia_coupler"] - crank, r["tibia_coupler"] - 1.0),
        }
        for role, (value, rate) in joint_angles.items():
            values[names[role]] = np.asarray(wrap_angle(value))
            rates[names[role]] = np.asarray(rate)[..., None] * unit
    return values, rates


# --------------------------------------------------------------------------- sidecar


def upright_step_lengths(geometry: LegGeometry, samples: int = 720) -> NDArray[np.float64]:
    """Step lengths [m] of the upright level double supports at ``samples`` crank angles.

    Vectorised equivalent of :func:`biped_pin.composition.double_support` over a grid,
    keeping the configurations with hip and crank pivot above the ground.
    """
    q = np.linspace(0.0, 2.0 * math.pi, samples, endpoint=False)
    stance, swing = leg_kinematics(geometry, q), leg_kinematics(geometry, q + math.pi)
    d = swing.points["P"] - stance.points["P"]
    pitch = -np.arctan2(d[:, 1], d[:, 0])

    def height(point: str) -> NDArray[np.float64]:
        rel = stance.points[point] - stance.points["P"]
        return np.sin(pitch) * rel[:, 0] + np.cos(pitch) * rel[:, 1]

    upright = (height("B") > 0.0) & (height("O") > 0.0)
    return np.hypot(d[:, 0], d[:, 1])[upright]


def reference_double_support(
    geometry: LegGeometry, step_length: float = DEFAULT_STEP_LENGTH
) -> tuple[DoubleSupport, str]:
    """The sidecar's reference double support and a note on how its step length was chosen.

    Uses ``step_length`` when the design reaches it upright with swing clearance, else
    :data:`FALLBACK_STEP_FRACTION` of the largest upright level step length.

    Raises:
        BipedPinError: Not even the fallback step length has an upright, clearing double support.
    """
    try:
        return design_double_support(geometry, step_length), "requested"
    except BipedPinError as requested_error:
        lengths = upright_step_lengths(geometry)
        if lengths.size == 0:
            raise BipedPinError(
                "the design has no upright level double support, so the URDF sidecar has no reference "
                "configuration; change the leg geometry"
            ) from requested_error
        fallback = FALLBACK_STEP_FRACTION * max(lengths)
        try:
            support = design_double_support(geometry, fallback)
        except BipedPinError as e:
            raise BipedPinError(
                f"no reference double support for the URDF sidecar: step length {step_length:.4g} m failed "
                f"({requested_error}) and so did the fallback {fallback:.4g} m ({e})"
            ) from e
        note = (
            f"{FALLBACK_STEP_FRACTION:.0%} of the largest upright level step length {max(lengths):.6g} m "
            f"(the requested {step_length:.6g} m is out of reach)"
        )
        return support, note


def _sidecar(tree: _Tree, design: BipedDesign, step_length: float) -> dict[str, Any]:
    g = design.geometry
    support, note = reference_double_support(g, step_length)
    q_i, q_m = support.crank_angle_minus, support.theta_minus
    arrays, _ = joint_coordinates(g, q_i, q_m, stance="right", stance_foot=(0.0, 0.0), kind=tree.kind)
    values = {name: float(v) for name, v in arrays.items()}
    geometry = {name: getattr(g, name) for name in LegGeometry.__dataclass_fields__}
    legs = legs_of(tree.kind)
    return {
        "format": SIDECAR_FORMAT,
        "generator": f"biped_pin {generator_version()}",
        "robot": tree.robot,
        "kind": tree.kind,
        "urdf": f"{tree.robot}.urdf",
        "geometry": geometry,
        "actuated_joint": ACTUATED_JOINT,
        "configuration_map": {
            "base": list(BASE_JOINTS) if tree.kind == "biped" else [],
            "crank": ACTUATED_JOINT,
            "legs": {
                leg: {"crank_offset": LEG_CRANK_OFFSET[leg], "y_offset": LEG_Y_OFFSET[leg], **leg_joint_names(leg)}
                for leg in legs
            },
        },
        "closures": list(tree.closures),
        "feet": dict(tree.feet),
        "reference_configuration": {
            "description": (
                "level double support, right leg in stance with its foot at the world origin, swing foot on "
                "the ground ahead"
                if tree.kind == "biped"
                else "the crank angle of the biped's reference (right leg in stance); the body is fixed"
            ),
            "stance": "right",
            "stance_foot": [0.0, 0.0, 0.0] if tree.kind == "biped" else None,
            "step_length": support.step_length,
            "step_length_rule": note,
            "q_i": q_i,
            "q_m": q_m,
            "joints": values,
        },
    }


def biped_closures(design: BipedDesign | None = None, step_length: float = DEFAULT_STEP_LENGTH) -> dict[str, Any]:
    """Closures sidecar (a JSON-ready dict) of :func:`biped_urdf`."""
    design = design or paper_design()
    return _sidecar(_mechanism_tree(design, "biped"), design, step_length)


def leg_closures(design: BipedDesign | None = None, step_length: float = DEFAULT_STEP_LENGTH) -> dict[str, Any]:
    """Closures sidecar (a JSON-ready dict) of :func:`leg_urdf`."""
    design = design or paper_design()
    return _sidecar(_mechanism_tree(design, "leg"), design, step_length)


def model_closures(
    design: BipedDesign | None = None, kind: Kind = "biped", step_length: float = DEFAULT_STEP_LENGTH
) -> dict[str, Any]:
    """Closures sidecar of ``kind`` ("biped" or "leg")."""
    return biped_closures(design, step_length) if kind == "biped" else leg_closures(design, step_length)


def sidecar_json(sidecar: dict[str, Any]) -> str:
    """Deterministic JSON text of a sidecar dict (floats round-trip exactly), with the stamp.

    The first line is ``{"_generated": "generated by biped_pin (...) content-sha256=...",`` so
    :func:`biped_pin.output.was_generated` recognises the file (JSON has no comments); the
    hash covers the rest of the text, as for every generated file.
    """
    if not sidecar:
        raise ValueError("a sidecar needs at least one key")
    text = json.dumps(sidecar, indent=2) + "\n"
    rest = text.split("\n", 1)[1]
    digest = hashlib.sha256(rest.encode("utf-8")).hexdigest()
    note = _note(str(sidecar.get("kind", "biped")), str(sidecar.get("robot", "?")))  # type: ignore[arg-type]
    note = note.replace("open tree of", "loop closures of").replace('"', "'")
    return f'{{"_generated": "{GENERATED_MARKER} ({note}) content-sha256={digest}",\n' + rest


# --------------------------------------------------------------------------- I/O edge


def model_file_texts(
    design: BipedDesign | None = None, step_length: float = DEFAULT_STEP_LENGTH
) -> dict[str, tuple[str, str]]:
    """Role -> (file name, text) of every model file of ``design`` (nothing is written).

    Roles: ``"urdf"``, ``"closures"`` (biped) and ``"leg_urdf"``, ``"leg_closures"``.

    Raises:
        UrdfExportError: A link's mass or moment of inertia is not above MuJoCo's bounds
            (:data:`MUJOCO_BOUND_MASS`, :data:`MUJOCO_BOUND_INERTIA`), so MuJoCo's URDF import
            would reject or change it; names the link and the bound.
    """
    design = design or paper_design()
    for kind in ("biped", "leg"):
        _check_consumer_bounds(_mechanism_tree(design, kind))
    name = design.name
    return {
        "urdf": (f"{name}.urdf", biped_urdf(design)),
        "closures": (f"{name}.closures.json", sidecar_json(biped_closures(design, step_length))),
        "leg_urdf": (f"{name}_leg.urdf", leg_urdf(design)),
        "leg_closures": (f"{name}_leg.closures.json", sidecar_json(leg_closures(design, step_length))),
    }


def write_model_files(
    design: BipedDesign | None,
    out_dir: str | os.PathLike[str],
    force: bool = False,
    step_length: float = DEFAULT_STEP_LENGTH,
) -> dict[str, Path]:
    """Writes ``{name}.urdf``, ``{name}.closures.json``, ``{name}_leg.urdf``, ``{name}_leg.closures.json``.

    The files are written into a temporary folder beside ``out_dir`` and moved into place
    only when all of them are complete (:class:`biped_pin.output.StagedDirectory`), so a
    failure leaves no partial set behind. A file is replaced only when biped_pin wrote it and
    nobody edited it since (its header stamp matches), or with ``force``.

    Args:
        design: The biped (None: the paper's design).
        out_dir: Directory for the files (created if missing).
        force: Replace existing files even if biped_pin did not create them.
        step_length: Step length of the sidecars' reference double support [m].

    Returns:
        Role (see :func:`model_file_texts`) -> path written.

    Raises:
        OutputExistsError: A target exists, was not created by biped_pin and ``force`` is False
            (checked before anything is written).
        UrdfExportError: A link is too light for MuJoCo's bounds (see :func:`model_file_texts`;
            nothing is written).
    """
    texts = model_file_texts(design, step_length)
    out = Path(out_dir)
    targets = {role: out / fname for role, (fname, _) in texts.items()}
    foreign = [p for p in targets.values() if p.exists() and not force and not was_generated(p)]
    if foreign:
        listed = ", ".join(str(p) for p in foreign)
        raise OutputExistsError(
            f"refusing to overwrite {listed}: not created by biped_pin (or edited since). Pass force=True "
            "(CLI: --force) to replace, or choose another output directory."
        )
    with StagedDirectory(out, force=force) as staged:
        for fname, text in texts.values():
            with open(staged.path / fname, "w", encoding="utf-8", newline="\n") as f:
                f.write(text)
    return targets
