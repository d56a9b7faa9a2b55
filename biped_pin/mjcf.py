r"""MJCF (MuJoCo) export of the biped: the closed chains as ``<equality><connect>`` constraints.

URDF cannot express the loops; MJCF can, but it needs one root body and an *assembled* pose at
``qpos = 0`` (DESIGN.md section 5). :func:`biped_mjcf` therefore converts the generated open-tree
URDF (:mod:`biped_pin.urdf`) and its sidecar into MJCF with every body placed at the sidecar's
reference configuration (level double support, right leg in stance, its foot at the world
origin): **MJCF qpos = 0 is that pose**, and each joint's MJCF angle is the URDF joint value
minus its reference value.

Structure (``<worldbody>``):

* ``body`` — the root body, at the reference position and pitch of the body link, with the
  planar base as three joints applied in order: ``base_x`` (slide along world x), ``base_z``
  (slide along world z) and ``base_pitch`` (hinge about -y). The slide axes are written in the
  root body's frame (the world axes rotated by minus the reference pitch), so they move the
  robot along world x and z.
* nested bodies ``crank`` (in ``body``), ``{leg}_femur_coupler`` / ``{leg}_tibia_coupler`` (in
  ``crank``), ``{leg}_femur`` (in ``body``) and ``{leg}_tibia`` (in the femur), each with one
  hinge joint named like the URDF joint, ``axis="0 -1 0"`` (counter-clockwise in x-z, as in
  :mod:`biped_pin.conventions`), no joint limits.
* ``<inertial>``: the URDF's mass, centre of mass and ``diaginertia`` (I_xx, I_yy, I_zz).
* geoms: the URDF's visual boxes, cylinder and spheres with the URDF colours. Only the foot
  spheres collide, and only with the ``floor`` plane (``contype``/``conaffinity``), so links
  never collide with each other. The floor lies one foot radius below z = 0, so both foot
  spheres rest on it at the reference pose with their centres (the model's foot points) at z = 0.
* sites at the cut points (``{leg}_femur_coupler_D``, ``{leg}_femur_D``, ``{leg}_tibia_coupler_F``,
  ``{leg}_tibia_F``) and the feet (``{leg}_foot``), named like the URDF frames.

``<equality>``: one ``<connect name=... body1=link1 body2=link2 anchor=point1>`` per loop
closure of the sidecar. MuJoCo (and Pinocchio's MJCF reader) put the second body's point where
the anchor is at qpos = 0, which is why the closures must meet at the reference pose: biped_pin
checks that (and the inertias MuJoCo would reject) before writing anything, raising
:class:`MjcfError`. ``<actuator>``: a ``motor`` on ``crank`` with the URDF's effort limit.

Not in the file: the stance-foot contact. To pin a foot, add e.g.
``<connect body1="right_tibia" anchor="0.248 0 0"/>`` (``body2`` omitted = the world; a
``<connect>`` is a constraint, not a setting: Pinocchio's MJCF reader would read it too).

Simulation settings (``<option>`` and ``<default><equality>``): MuJoCo's equality constraints
are soft (``solref``/``solimp``); the file ships :data:`SIM_TIMESTEP`, :data:`SIM_INTEGRATOR`,
:data:`EQUALITY_SOLREF` and :data:`EQUALITY_SOLIMP`, which keep this mechanism's loops rigid
(tests/test_mjcf.py simulates the exported file unmodified). A larger step needs a softer
solref (time constant >= 2 steps) and gives visibly wrong motion for this light crank.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._common import xml_number
from .design import BipedDesign, paper_design
from .errors import BipedPinError
from .output import stamp, write_text_atomic

__all__ = ["MjcfError", "biped_mjcf", "mjcf_from_model", "write_mjcf", "MJCF_CLOSURE_TOL", "FOOT_RADIUS"]

FloatArray = NDArray[np.float64]

#: Largest gap [m] between the two sides of a loop closure at the reference pose.
MJCF_CLOSURE_TOL: float = 1e-9

#: Smallest principal moment of inertia accepted for a moving body [kg m^2] (MuJoCo's mjMINVAL
#: is 1e-15; anything near it makes the simulation stiff, so biped_pin asks for more).
MIN_INERTIA: float = 1e-12

#: Radius of the collision sphere at each foot [m] (the URDF's foot sphere).
FOOT_RADIUS: float = 0.012

#: Simulation settings written into the file, chosen for this mechanism: its light crank
#: (~1e-4 kg m^2) against ~6 kg of legs makes soft loops visibly wrong (MuJoCo's default 2 ms
#: step with solref 0.004 put pinned passive motion 15 % off in the crank angle after 0.15 s).
#: RK4 at 0.1 ms with equality time constant 2 steps and impedance 0.9999 keeps the loops closed
#: to ~1e-9 m and pinned passive motion within 2e-6 rad of biped_pin's reduced dynamics
#: (tests/test_mjcf.py). Semi-implicit ``implicitfast`` is first order: ~1e-3 rad at this step.
SIM_TIMESTEP: float = 1e-4
SIM_INTEGRATOR: str = "RK4"
SIM_SOLVER: dict[str, str] = {"solver": "Newton", "tolerance": "1e-12", "iterations": "200"}

#: Equality-constraint softness written into the file (time constant [s], damping ratio) and
#: impedance (d0, dwidth, width); the time constant is 2 time steps (the stability limit).
EQUALITY_SOLREF: tuple[float, float] = (2.0 * SIM_TIMESTEP, 1.0)
EQUALITY_SOLIMP: tuple[float, float, float] = (0.9999, 0.9999, 0.001)


class MjcfError(BipedPinError, ValueError):
    """The model cannot be written as MJCF that MuJoCo would accept (names the link or closure)."""


# --------------------------------------------------------------------------- URDF reading


@dataclass(frozen=True)
class _UrdfJoint:
    name: str
    kind: str
    parent: str
    child: str
    origin: FloatArray  # (4, 4) parent link -> joint frame
    axis: FloatArray  # (3,) in the joint (= child) frame
    effort: float | None


@dataclass(frozen=True)
class _UrdfLink:
    name: str
    inertial: dict[str, Any] | None  # mass, com (3,), rotation (3, 3), inertia (3, 3)
    visuals: tuple[dict[str, Any], ...]  # shape, size, pose (4, 4), rgba


def _floats(text: str | None, n: int, what: str) -> FloatArray:
    try:
        values = np.array([float(x) for x in (text or "").split()], dtype=float)
    except ValueError as e:
        raise MjcfError(f"URDF: {what} must be {n} numbers, got {text!r}") from e
    if values.shape != (n,) or not np.all(np.isfinite(values)):
        raise MjcfError(f"URDF: {what} must be {n} finite numbers, got {text!r}")
    return values


def _rpy_matrix(rpy: FloatArray) -> FloatArray:
    """URDF roll-pitch-yaw (fixed axes x, y, z) -> rotation matrix."""
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _axis_rotation(axis: FloatArray, angle: float) -> FloatArray:
    """Rotation by ``angle`` [rad] about the unit vector ``axis`` (Rodrigues)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def _pose(element: ET.Element | None, what: str) -> FloatArray:
    t = np.eye(4)
    if element is not None:
        t[:3, 3] = _floats(element.get("xyz", "0 0 0"), 3, f"{what} origin xyz")
        t[:3, :3] = _rpy_matrix(_floats(element.get("rpy", "0 0 0"), 3, f"{what} origin rpy"))
    return t


def _parse_urdf(urdf_text: str) -> tuple[dict[str, _UrdfLink], dict[str, _UrdfJoint]]:
    try:
        root = ET.fromstring(urdf_text)
    except ET.ParseError as e:
        raise MjcfError(f"URDF: not valid XML ({e}); regenerate it with biped_pin.urdf") from e
    colours = {
        m.get("name"): m.find("color").get("rgba")  # type: ignore[union-attr]
        for m in root.findall("material")
        if m.find("color") is not None
    }
    links: dict[str, _UrdfLink] = {}
    for el in root.findall("link"):
        name = el.get("name", "")
        inertial = None
        if (ie := el.find("inertial")) is not None:
            pose = _pose(ie.find("origin"), f"link {name!r} inertial")
            i = ie.find("inertia")
            mass_el = ie.find("mass")
            if i is None or mass_el is None:
                raise MjcfError(f"URDF: link {name!r} has an <inertial> without <mass> or <inertia>")
            keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
            vals = {k: float(i.get(k, "0")) for k in keys}
            tensor = np.array(
                [
                    [vals["ixx"], vals["ixy"], vals["ixz"]],
                    [vals["ixy"], vals["iyy"], vals["iyz"]],
                    [vals["ixz"], vals["iyz"], vals["izz"]],
                ]
            )
            inertial = {
                "mass": float(mass_el.get("value", "nan")),
                "com": pose[:3, 3],
                "rotation": pose[:3, :3],
                "inertia": tensor,
            }
        visuals = []
        for v in el.findall("visual"):
            geom = v.find("geometry")
            shape = geom[0] if geom is not None and len(geom) else None
            if shape is None:
                continue
            mat = v.find("material")
            rgba = colours.get(mat.get("name")) if mat is not None else None
            visuals.append(
                {
                    "name": v.get("name", ""),
                    "shape": shape.tag,
                    "attrs": dict(shape.attrib),
                    "pose": _pose(v.find("origin"), f"link {name!r} visual"),
                    "rgba": rgba or "0.7 0.7 0.7 1",
                }
            )
        if inertial is not None and inertial["mass"] == 0.0 and not np.any(inertial["inertia"]):
            inertial = None  # biped_pin's explicit massless links (mass 0, inertia 0)
        links[name] = _UrdfLink(name, inertial, tuple(visuals))
    joints: dict[str, _UrdfJoint] = {}
    for el in root.findall("joint"):
        name = el.get("name", "")
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None:
            raise MjcfError(f"URDF: joint {name!r} needs <parent> and <child>")
        axis_el = el.find("axis")
        axis = _floats(axis_el.get("xyz") if axis_el is not None else "1 0 0", 3, f"joint {name!r} axis")
        norm = float(np.linalg.norm(axis))
        if el.get("type") != "fixed" and not norm > 0.0:
            raise MjcfError(f"URDF: joint {name!r} has a zero axis")
        limit = el.find("limit")
        effort = float(limit.get("effort")) if limit is not None and limit.get("effort") is not None else None
        joints[child.get("link", "")] = _UrdfJoint(
            name,
            el.get("type", ""),
            parent.get("link", ""),
            child.get("link", ""),
            _pose(el.find("origin"), f"joint {name!r}"),
            axis / norm if norm > 0.0 else axis,
            effort,
        )
    return links, joints


# --------------------------------------------------------------------------- checks


def _check_inertial(link: _UrdfLink) -> tuple[float, FloatArray, FloatArray]:
    """(mass, principal moments (3,), rotation of the principal axes) of a moving body."""
    fix = (
        "MuJoCo rejects moving bodies without positive mass and inertia; give the link a positive mass "
        "and planar moment of inertia (BipedDesign.masses or .inertials)"
    )
    if link.inertial is None:
        raise MjcfError(f"link {link.name!r} moves but has no <inertial> (or a zero one). {fix}")
    mass, tensor = link.inertial["mass"], link.inertial["inertia"]
    if not (math.isfinite(mass) and mass > 0.0):
        raise MjcfError(f"link {link.name!r}: mass {mass!r} kg is not positive. {fix}")
    off_diagonal = tensor - np.diag(np.diag(tensor))
    if np.any(off_diagonal != 0.0):
        moments, axes = np.linalg.eigh(tensor)
    else:
        moments, axes = np.diag(tensor).copy(), np.eye(3)
    if not np.all(np.isfinite(moments)) or np.min(moments) <= MIN_INERTIA:
        names = ("I_xx", "I_yy", "I_zz")
        worst = names[int(np.argmin(moments))] if np.all(np.isfinite(moments)) else "a moment"
        raise MjcfError(
            f"link {link.name!r}: {worst} = {float(np.min(moments)):.3g} kg m^2 is not a physical inertia "
            f"(MuJoCo needs every principal moment > {MIN_INERTIA:g}; a point mass has I_yy = 0). {fix}"
        )
    a, b, c = np.sort(moments)
    if a + b < c * (1.0 - 1e-12):
        raise MjcfError(
            f"link {link.name!r}: principal moments {moments.tolist()} kg m^2 violate the triangle inequality "
            f"A + B >= C, which no rigid body can. {fix}"
        )
    rotation = link.inertial["rotation"] @ axes
    if np.linalg.det(rotation) < 0.0:
        rotation[:, 0] *= -1.0
    return float(mass), moments, rotation


# --------------------------------------------------------------------------- conversion


def _quat(rotation: FloatArray) -> FloatArray:
    """Unit quaternion (w, x, y, z) of a rotation matrix, w >= 0 (Shepperd's method, no lost digits)."""
    r = rotation
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = np.array([s / 4.0, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s])
    elif r[0, 0] >= r[1, 1] and r[0, 0] >= r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = np.array([(r[2, 1] - r[1, 2]) / s, s / 4.0, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s])
    elif r[1, 1] >= r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = np.array([(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, s / 4.0, (r[1, 2] + r[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = np.array([(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, s / 4.0])
    q = q / np.linalg.norm(q)
    return -q if q[0] < 0.0 else q


def _clean(values: FloatArray, scale: float = 1.0) -> list[float]:
    """Rounds away round-off noise (|v| < 1e-15 scale -> 0) so the text is stable."""
    return [0.0 if abs(v) < 1e-15 * scale else float(v) for v in values]


def _nums(values: FloatArray, scale: float = 1.0) -> str:
    return " ".join(xml_number(v) for v in _clean(np.asarray(values, float), scale))


def _pose_attrs(t: FloatArray) -> str:
    """``pos`` (and ``quat`` unless identity) of a relative pose."""
    out = f'pos="{_nums(t[:3, 3])}"'
    q = _quat(t[:3, :3])
    if not np.allclose(q, (1.0, 0.0, 0.0, 0.0), rtol=0.0, atol=1e-15):
        out += f' quat="{_nums(q)}"'
    return out


def _joint_motion(joint: _UrdfJoint, value: float) -> FloatArray:
    t = np.eye(4)
    if joint.kind == "prismatic":
        t[:3, 3] = joint.axis * value
    elif joint.kind in ("revolute", "continuous"):
        t[:3, :3] = _axis_rotation(joint.axis, value)
    return t


def _geom(visual: dict[str, Any], pose: FloatArray, name: str, collide: bool) -> str:
    a = visual["attrs"]
    if visual["shape"] == "box":
        size = 0.5 * _floats(a.get("size"), 3, f"box of {name}")
        kind = f'type="box" size="{_nums(size)}"'
    elif visual["shape"] == "cylinder":
        kind = f'type="cylinder" size="{xml_number(float(a["radius"]))} {xml_number(0.5 * float(a["length"]))}"'
    elif visual["shape"] == "sphere":
        kind = f'type="sphere" size="{xml_number(float(a["radius"]))}"'
    else:
        raise MjcfError(f"URDF: visual {name!r} has an unsupported shape <{visual['shape']}> (box, cylinder, sphere)")
    contact = 'contype="1" conaffinity="0" condim="3"' if collide else 'contype="0" conaffinity="0"'
    return f'<geom name="{name}" {kind} {_pose_attrs(pose)} rgba="{visual["rgba"]}" {contact}/>'


def mjcf_from_model(urdf_text: str, sidecar: Mapping[str, Any], gravity: float = 9.81, name: str | None = None) -> str:
    """MJCF text of a generated biped URDF and its closures sidecar (no header stamp).

    Args:
        urdf_text: The open-tree URDF (:func:`biped_pin.urdf.biped_urdf`).
        sidecar: Its closures sidecar (:func:`biped_pin.urdf.biped_closures`); its reference
            configuration becomes MJCF qpos = 0.
        gravity: Gravitational acceleration [m/s^2].
        name: Model name (default: the sidecar's robot).

    Raises:
        MjcfError: A moving link has no positive mass or a non-physical inertia, a loop
            closure does not meet at the reference pose, or the URDF and sidecar disagree.
    """
    links, joints = _parse_urdf(urdf_text)
    try:
        base_names = list(sidecar["configuration_map"]["base"])
        reference = {str(k): float(v) for k, v in sidecar["reference_configuration"]["joints"].items()}
        closures = list(sidecar["closures"])
        feet = dict(sidecar["feet"])
        robot = str(name or sidecar["robot"])
    except (KeyError, TypeError, ValueError) as e:
        raise MjcfError(f"closures sidecar: missing or malformed key ({e}); regenerate it with the URDF") from e
    by_name = {j.name: j for j in joints.values()}
    roots = [n for n in links if n not in joints]
    if len(roots) != 1:
        raise MjcfError(f"URDF: expected one root link, found {roots}")
    for joint in joints.values():
        if joint.kind != "fixed" and joint.name not in reference:
            raise MjcfError(f"closures sidecar: no reference value for joint {joint.name!r}; regenerate it")
        if joint.kind not in ("fixed", "revolute", "continuous", "prismatic"):
            raise MjcfError(f"URDF: joint {joint.name!r} has unsupported type {joint.kind!r}")

    # World poses of every link at the reference configuration.
    world: dict[str, FloatArray] = {roots[0]: np.eye(4)}

    def place(link: str) -> FloatArray:
        if link not in world:
            j = joints[link]
            world[link] = place(j.parent) @ j.origin @ _joint_motion(j, reference.get(j.name, 0.0))
        return world[link]

    for link in links:
        place(link)

    # The root body: child of the last base joint (the base chain collapses into it).
    missing = [b for b in base_names if b not in by_name]
    if missing:
        raise MjcfError(f"closures sidecar: base joint(s) {missing} are not in the URDF; regenerate them together")
    root_link = by_name[base_names[-1]].child if base_names else roots[0]
    bodies: dict[str, list[str]] = {}  # body link -> lines inside it (joints, inertial, geoms, sites)
    children: dict[str, list[str]] = {}
    owner: dict[str, str] = {}  # link -> MJCF body that carries it

    def moving_body(link: str) -> None:
        mass, moments, rotation = _check_inertial(links[link])
        lines = bodies.setdefault(link, [])
        lines.append(
            f'<inertial pos="{_nums(links[link].inertial["com"])}"'  # type: ignore[index]
            + (f' quat="{_nums(_quat(rotation))}"' if not np.allclose(rotation, np.eye(3), atol=0.0) else "")
            + f' mass="{xml_number(mass)}" diaginertia="{_nums(moments)}"/>'
        )
        owner[link] = link

    root_pose = world[root_link]
    bodies[root_link] = []
    for b in base_names:
        j = by_name[b]
        joint_world = world[j.parent] @ j.origin
        axis_local = root_pose[:3, :3].T @ (joint_world[:3, :3] @ j.axis)
        pos_local = root_pose[:3, :3].T @ (joint_world[:3, 3] - root_pose[:3, 3])
        if j.kind == "prismatic":  # a slide's position is irrelevant
            line = f'<joint name="{j.name}" type="slide" pos="0 0 0" axis="{_nums(axis_local)}"/>'
        else:
            line = f'<joint name="{j.name}" type="hinge" pos="{_nums(pos_local)}" axis="{_nums(axis_local)}"/>'
        bodies[root_link].append(line)
    moving_body(root_link)
    for link in links:  # URDF order: parents before children
        if link in (roots[0], root_link) or link not in joints:
            continue
        j = joints[link]
        if j.name in base_names:
            continue
        if j.kind == "fixed":
            continue
        if j.parent not in owner:
            raise MjcfError(f"URDF: joint {j.name!r} hangs from {j.parent!r}, which is not a body of the model")
        moving_body(link)
        kind = "slide" if j.kind == "prismatic" else "hinge"
        bodies[link].insert(0, f'<joint name="{j.name}" type="{kind}" pos="0 0 0" axis="{_nums(j.axis)}"/>')
        children.setdefault(j.parent, []).append(link)
    foot_links = {f["frame"] for f in feet.values()} if all("frame" in f for f in feet.values()) else set()
    for link in links:  # fixed children: sites (frames) and their visuals
        if link not in joints or joints[link].kind != "fixed":
            continue
        j = joints[link]
        parent = owner.get(j.parent)
        if parent is None:
            raise MjcfError(f"URDF: fixed joint {j.name!r} hangs from {j.parent!r}, which is not a body")
        if links[link].inertial is not None:
            raise MjcfError(f"URDF: link {link!r} has mass but a fixed joint; merge its inertial into {parent!r}")
        rel = j.origin  # the frame's pose in its parent body
        bodies[parent].append(f'<site name="{link}" {_pose_attrs(rel)} size="0.004"/>')
        owner[link] = parent
        for k, v in enumerate(links[link].visuals):
            bodies[parent].append(_geom(v, rel @ v["pose"], f"{link}_geom_{k}", collide=link in foot_links))
    for link in list(bodies):
        for k, v in enumerate(links[link].visuals):
            bodies[link].append(_geom(v, v["pose"], f"{link}_geom_{k}", collide=False))

    # Loop closures must meet at the reference pose (MuJoCo infers body2's point from qpos = 0).
    connects = []
    for c in closures:
        try:
            p1 = world[c["link1"]] @ np.append(np.asarray(c["point1"], float), 1.0)
            p2 = world[c["link2"]] @ np.append(np.asarray(c["point2"], float), 1.0)
        except (KeyError, ValueError) as e:
            raise MjcfError(
                f"closures sidecar: closure {c.get('name', '?')!r} names a link the URDF lacks ({e})"
            ) from e
        for side in ("1", "2"):  # the sidecar's point must be the URDF's named frame
            frame = joints.get(str(c.get("frame" + side)))
            point = np.asarray(c["point" + side], float)
            if (
                frame is None
                or frame.parent != c["link" + side]
                or not np.allclose(frame.origin[:3, 3], point, atol=1e-12)
            ):
                raise MjcfError(
                    f"closure {c['name']!r}: point{side} {point.tolist()} on {c['link' + side]!r} is not the URDF "
                    f"frame {c.get('frame' + side)!r}; the URDF and sidecar come from different designs, regenerate "
                    "them together"
                )
        gap = float(np.linalg.norm(p1[:3] - p2[:3]))
        if not gap <= MJCF_CLOSURE_TOL:
            raise MjcfError(
                f"closure {c['name']!r} does not meet at the reference pose: {c['link1']} {list(c['point1'])} and "
                f"{c['link2']} {list(c['point2'])} are {gap:.3g} m apart (> {MJCF_CLOSURE_TOL:g} m). MJCF needs an "
                "assembled qpos = 0; the URDF and sidecar come from different designs, regenerate them together"
            )
        for link in (c["link1"], c["link2"]):
            if link not in bodies:
                raise MjcfError(f"closure {c['name']!r}: link {link!r} is not a moving body of the model")
        anchor = _nums(np.asarray(c["point1"], float))
        connects.append(f'<connect name="{c["name"]}" body1="{c["link1"]}" body2="{c["link2"]}" anchor="{anchor}"/>')

    foot_point = _nums(np.asarray(feet.get("right", {}).get("point", (0.0, 0.0, 0.0)), float))
    out = [f'<mujoco model="{robot}">']
    out.append(
        "  <!-- Planar single-DOF biped: qpos = 0 is the assembled reference pose (level double support, right "
        "foot at the\n       origin); joint angles are counter-clockwise in x-z (axis 0 -1 0). Units: m, kg, s, rad. "
        "The loops are\n       closed by the <connect> constraints; pin a stance foot with e.g. "
        f'<connect body1="right_tibia" anchor="{foot_point}"/>.\n       The timestep, RK4 and the equality '
        "solref/solimp keep the loops rigid; see biped_pin.mjcf before changing them. -->"
    )
    out.append('  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>')
    solver = " ".join(f'{k}="{v}"' for k, v in SIM_SOLVER.items())
    out.append(
        f'  <option timestep="{xml_number(SIM_TIMESTEP)}" integrator="{SIM_INTEGRATOR}" {solver} '
        f'gravity="0 0 {xml_number(-gravity)}"/>'
    )
    solref = " ".join(xml_number(v) for v in EQUALITY_SOLREF)
    solimp = " ".join(xml_number(v) for v in EQUALITY_SOLIMP)
    out.append(f'  <default>\n    <equality solref="{solref}" solimp="{solimp}"/>\n  </default>')
    out.append("  <worldbody>")
    out.append(
        f'    <geom name="floor" type="plane" pos="0 0 {xml_number(-FOOT_RADIUS)}" size="5 1 0.05" '
        'rgba="0.85 0.85 0.8 1" contype="0" conaffinity="1"/>'
    )
    out.append('    <light name="sun" pos="0 -2 3" dir="0 0.5 -1" directional="true"/>')

    def emit(link: str, indent: str) -> None:
        if link == root_link:
            rel = world[link]
        else:  # relative pose at the reference, computed directly (exact zeros stay zeros)
            rel = joints[link].origin @ _joint_motion(joints[link], reference[joints[link].name])
        out.append(f'{indent}<body name="{link}" {_pose_attrs(rel)}>')
        out.extend(f"{indent}  {line}" for line in bodies[link])
        for child in children.get(link, []):
            emit(child, indent + "  ")
        out.append(f"{indent}</body>")

    emit(root_link, "    ")
    out.append("  </worldbody>")
    out.append("  <equality>")
    out.extend(f"    {c}" for c in connects)
    out.append("  </equality>")
    motors = [j for j in joints.values() if j.name == sidecar.get("actuated_joint") and j.effort]
    if motors:
        out.append("  <actuator>")
        for j in motors:
            lim = xml_number(float(j.effort))  # type: ignore[arg-type]
            out.append(f'    <motor name="{j.name}_motor" joint="{j.name}" gear="1" ctrlrange="-{lim} {lim}"/>')
        out.append("  </actuator>")
    out.append("</mujoco>")
    return "\n".join(out) + "\n"


def _note(robot: str) -> str:
    from .urdf import generator_version

    return (
        f"biped_pin {generator_version()}, biped_pin.mjcf: {robot} with its loop closures for MuJoCo; do not edit by "
        "hand, regenerate with biped_pin.mjcf.write_mjcf"
    )


def biped_mjcf(design: BipedDesign | None = None) -> str:
    """MJCF text of the biped (closed chains as ``<connect>``), stamped header first.

    Args:
        design: The biped (None: the paper's design).

    Raises:
        MjcfError: MuJoCo would reject the model (a link without positive mass and inertia, or
            loops that do not meet at the reference pose); names the link or closure.
    """
    from .urdf import biped_closures, biped_urdf

    design = design or paper_design()
    sidecar = biped_closures(design)
    body = mjcf_from_model(biped_urdf(design), sidecar, gravity=design.gravity)
    return stamp(body, "<!--", _note(str(sidecar["robot"])), "-->")


def write_mjcf(design: BipedDesign | None, path: str | os.PathLike[str], force: bool = False) -> Path:
    """Writes :func:`biped_mjcf` to ``path`` completely or not at all.

    Raises:
        MjcfError: See :func:`biped_mjcf` (nothing is written).
        OutputExistsError: ``path`` exists, was not written by biped_pin (or was edited since)
            and ``force`` is False.
    """
    return write_text_atomic(Path(path), biped_mjcf(design), force=force)
