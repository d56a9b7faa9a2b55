"""The open tree of a design before it becomes XML: links with inertials and visuals, joints, cuts, feet.

See :mod:`biped_pin.model.urdf` for the model's layout and conventions; this module only
describes it (:func:`mechanism_tree`), with the bounds every URDF consumer accepts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from biped_pin.conventions import JOINT_AXIS
from biped_pin.errors import UrdfExportError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.inertia import LegInertials, LinkInertial, combine_inertials
from biped_pin.mechanism.joint_map import (
    BASE_JOINTS,
    Kind,
    leg_joint_names,
    legs_of,
)
from biped_pin.output import generator_version

#: Lateral (y) position of each leg's parts [m]; any value works, all joint axes are along y.
LEG_Y_OFFSET: dict[str, float] = {"right": -0.04, "left": 0.04}


#: Thickness used only for the out-of-plane moments of inertia [m].
OUT_OF_PLANE_THICKNESS: float = 0.01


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


COLOURS: dict[str, str] = {
    "body": "0.55 0.55 0.55 1",
    "crank": "0.15 0.15 0.15 1",
    "right": "0.85 0.33 0.10 1",
    "left": "0.10 0.45 0.85 1",
    "foot": "0.10 0.70 0.20 1",
}
_BAR_WIDTH = 0.006  # visual thickness along y [m]
_BAR_HEIGHT = 0.012  # visual height in the plane [m]


# --------------------------------------------------------------------------- tree description


@dataclass(frozen=True)
class Visual:
    shape: str  # "box" | "cylinder" | "sphere"
    size: tuple[float, ...]
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    material: str


@dataclass(frozen=True)
class Link:
    name: str
    inertial: LinkInertial | None = None
    visuals: tuple[Visual, ...] = ()
    collisions: tuple[Visual, ...] = ()


@dataclass(frozen=True)
class Joint:
    name: str
    kind: str  # "prismatic" | "revolute" | "continuous" | "fixed"
    parent: str
    child: str
    xyz: tuple[float, float, float]
    axis: tuple[float, float, float] = JOINT_AXIS
    limit: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Tree:
    robot: str
    kind: Kind
    links: tuple[Link, ...]
    joints: tuple[Joint, ...]
    closures: tuple[dict[str, Any], ...]
    feet: dict[str, dict[str, Any]]


def _p3(point_xy: NDArray[np.float64] | tuple[float, float], y: float = 0.0) -> tuple[float, float, float]:
    """Planar (x, y) -> 3-D (x, y_offset, z) as a tuple of floats."""
    return (float(point_xy[0]), float(y), float(point_xy[1]))


def _bar(start: NDArray[np.float64], end: NDArray[np.float64], y: float, material: str) -> Visual:
    """A thin box from ``start`` to ``end`` (planar, link frame) at lateral position ``y``."""
    d = np.asarray(end, float) - np.asarray(start, float)
    mid = 0.5 * (np.asarray(start, float) + np.asarray(end, float))
    angle = math.atan2(d[1], d[0])
    # A rotation about +y by -angle maps +x onto (cos angle, 0, sin angle).
    return Visual(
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


def out_of_plane_moment(inertial: LinkInertial) -> float:
    """I_xx = I_zz of a link [kg m^2] (see the module docstring)."""
    return 0.5 * inertial.inertia + inertial.mass * OUT_OF_PLANE_THICKNESS**2 / 12.0


def check_consumer_bounds(tree: Tree) -> None:
    """Raises :class:`UrdfExportError` when MuJoCo's bounds would change (or reject) a massive link."""
    for link in tree.links:
        if link.inertial is not None:
            _check_link_bounds(link)


def _check_link_bounds(link: Link) -> None:
    assert link.inertial is not None
    fix = "give the part a realistic mass and planar moment of inertia (BipedDesign.masses or .inertials)"
    if not link.inertial.mass > MUJOCO_BOUND_MASS:
        raise UrdfExportError(
            f"link {link.name!r}: mass {link.inertial.mass:.3g} kg is not above MuJoCo's bound "
            f"{MUJOCO_BOUND_MASS:g} kg (MuJoCo would reject or re-weigh it); {fix}"
        )
    moments = {"I_yy": link.inertial.inertia, "I_xx = I_zz": out_of_plane_moment(link.inertial)}
    for label, value in moments.items():
        if not value > MUJOCO_BOUND_INERTIA:
            raise UrdfExportError(
                f"link {link.name!r}: {label} = {value:.3g} kg m^2 is not above MuJoCo's bound "
                f"{MUJOCO_BOUND_INERTIA:g} kg m^2 (MuJoCo would reject or change it); {fix}"
            )


def planar_base_joints(body: str) -> list[Joint]:
    """The planar base: world x and z slides and the pitch hinge of ``body`` (links base, base_x_link,
    base_z_link), shared by every generated planar walker."""
    far = {"lower": -1000.0, "upper": 1000.0, "effort": 0.0, "velocity": PASSIVE_VELOCITY_LIMIT}
    x, z, pitch = BASE_JOINTS
    return [
        Joint(x, "prismatic", "base", "base_x_link", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), far),
        Joint(
            z,
            "prismatic",
            "base_x_link",
            "base_z_link",
            (0.0, 0.0, 0.0),
            (0.0, 0.0, 1.0),
            {"lower": -10.0, "upper": 10.0, "effort": 0.0, "velocity": PASSIVE_VELOCITY_LIMIT},
        ),
        Joint(
            pitch,
            "revolute",
            "base_z_link",
            body,
            (0.0, 0.0, 0.0),
            JOINT_AXIS,
            {"lower": -math.pi, "upper": math.pi, "effort": 0.0, "velocity": PASSIVE_VELOCITY_LIMIT},
        ),
    ]


def _base_and_body(design: BipedDesign, kind: Kind, inertials: LegInertials) -> tuple[list[Link], list[Joint]]:
    """The planar base chain (biped only) and the body, which carries 2 m_b in a biped."""
    g = design.geometry
    links: list[Link] = []
    joints: list[Joint] = []
    body_inertial = combine_inertials([inertials.body, inertials.body]) if kind == "biped" else inertials.body
    body_visual = Visual(
        "box",
        (g.body_length, 2.0 * abs(LEG_Y_OFFSET["left"]) - 0.02, 2.0 * _BAR_HEIGHT),
        (0.5 * g.body_length, 0.0, 0.0),
        (0.0, 0.0, 0.0),
        "body",
    )
    if kind == "biped":
        links += [Link("base"), Link("base_x_link"), Link("base_z_link")]
        joints += planar_base_joints("body")
    links.append(Link("body", body_inertial, (body_visual,)))
    return links, joints


def _crank(g: LegGeometry, kind: Kind, inertials: LegInertials) -> tuple[Link, Joint]:
    """The one rigid driving body (both cranks pi apart in a biped) and its motor joint."""
    legs = legs_of(kind)
    zero = np.zeros(2)
    crank_parts = [inertials.crank] + ([_rotated_pi(inertials.crank)] if kind == "biped" else [])
    shaft_y = [LEG_Y_OFFSET[leg] for leg in legs] + [0.0]
    shaft_len = max(shaft_y) - min(shaft_y)
    crank_visuals = [
        Visual(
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
    link = Link("crank", combine_inertials(crank_parts), tuple(crank_visuals))
    joint = Joint(
        "crank",
        "continuous",
        "body",
        "crank",
        (0.0, 0.0, 0.0),
        JOINT_AXIS,
        {"effort": CRANK_EFFORT_LIMIT, "velocity": CRANK_VELOCITY_LIMIT},
    )
    return link, joint


def _leg_closures(
    leg: str,
    d_coupler: NDArray[np.float64],
    d_femur: NDArray[np.float64],
    f_coupler: NDArray[np.float64],
    f_tibia: NDArray[np.float64],
) -> list[dict[str, Any]]:
    """The leg's two loop cuts: D (femur loop) and F (tibia loop), each side's link, point and frame."""
    return [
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


def _leg(
    g: LegGeometry, leg: str, inertials: LegInertials
) -> tuple[list[Link], list[Joint], list[dict[str, Any]], dict[str, Any]]:
    """One leg: its four links and joints, the frames at both sides of each cut, the foot; its closures."""
    zero = np.zeros(2)
    passive_revolute = {"lower": -math.pi, "upper": math.pi, "effort": 0.0, "velocity": PASSIVE_VELOCITY_LIMIT}
    passive_continuous = {"effort": 0.0, "velocity": PASSIVE_VELOCITY_LIMIT}
    y = LEG_Y_OFFSET[leg]
    c, e = _crank_points(g, leg)
    names = leg_joint_names(leg)
    d_coupler = np.array([g.femur_coupler_length, 0.0])
    d_femur = np.array([g.femur_lever_length, 0.0])
    knee = np.array([g.femur_length, 0.0])
    f_coupler = np.array([g.tibia_coupler_length, 0.0])
    f_tibia = np.array([-g.tibia_lever_length, 0.0])
    foot = np.array([g.tibia_length, 0.0])
    links = [
        Link(f"{leg}_femur_coupler", inertials.femur_coupler, (_bar(zero, d_coupler, 0.0, leg),)),
        Link(f"{leg}_femur", inertials.femur, (_bar(zero, knee, 0.0, leg),)),
        Link(f"{leg}_tibia_coupler", inertials.tibia_coupler, (_bar(zero, f_coupler, 0.0, leg),)),
        Link(f"{leg}_tibia", inertials.tibia, (_bar(f_tibia, foot, 0.0, leg),)),
    ]
    hip = _p3((g.body_length, 0.0), y)
    joints = [
        Joint(names["hip"], "revolute", "body", f"{leg}_femur", hip, JOINT_AXIS, passive_revolute),
        Joint(names["knee"], "revolute", f"{leg}_femur", f"{leg}_tibia", _p3(knee), JOINT_AXIS, passive_revolute),
        Joint(
            names["femur_coupler"],
            "continuous",
            "crank",
            f"{leg}_femur_coupler",
            _p3(c, y),
            JOINT_AXIS,
            passive_continuous,
        ),
        Joint(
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
        links.append(Link(frame))
        joints.append(Joint(f"{frame}_joint", "fixed", parent, frame, _p3(point)))
    foot_sphere = Visual("sphere", (FOOT_SPHERE_RADIUS,), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), "foot")
    links.append(Link(f"{leg}_foot", None, (foot_sphere,), (foot_sphere,)))
    joints.append(Joint(f"{leg}_foot_joint", "fixed", f"{leg}_tibia", f"{leg}_foot", _p3(foot)))
    closures = _leg_closures(leg, d_coupler, d_femur, f_coupler, f_tibia)
    return links, joints, closures, {"link": f"{leg}_tibia", "point": list(_p3(foot)), "frame": f"{leg}_foot"}


def mechanism_tree(design: BipedDesign, kind: Kind) -> Tree:
    """The open tree of ``design``: base (biped), body, crank, then each leg with its cuts and foot."""
    if kind not in ("biped", "leg"):
        raise ValueError(f"kind must be 'biped' or 'leg', got {kind!r}")
    inertials = design.leg_inertials()
    links, joints = _base_and_body(design, kind, inertials)
    crank_link, crank_joint = _crank(design.geometry, kind, inertials)
    links.append(crank_link)
    joints.append(crank_joint)
    closures: list[dict[str, Any]] = []
    feet: dict[str, dict[str, Any]] = {}
    for leg in legs_of(kind):
        leg_links, leg_joints, leg_closures, feet[leg] = _leg(design.geometry, leg, inertials)
        links += leg_links
        joints += leg_joints
        closures += leg_closures
    robot = design.name if kind == "biped" else f"{design.name}_leg"
    return Tree(robot, kind, tuple(links), tuple(joints), tuple(closures), feet)


def generated_note(kind: Kind, robot: str) -> str:
    what = "biped" if kind == "biped" else "one leg mechanism, body fixed"
    return (
        f"biped_pin {generator_version()}, biped_pin.model.urdf: open tree of {robot!s} ({what}); do not edit by hand, "
        "regenerate with scripts/export_example_urdf.py or biped_pin.model.urdf.write_model_files"
    )
