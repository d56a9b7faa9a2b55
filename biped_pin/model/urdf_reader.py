"""A generated URDF read back as links and joints with 4x4 poses, and the MJCF element helpers.

What :mod:`biped_pin.model.mjcf` needs from the URDF: each link's inertial and visuals, each
joint's type, parent, child, origin and axis (:func:`parse_urdf`); the inertial check MuJoCo
would otherwise fail on (:func:`check_inertial`); numbers, poses and geoms as MJCF attributes.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from biped_pin._common import xml_number
from biped_pin.errors import MjcfError

FloatArray = NDArray[np.float64]

#: Smallest principal moment of inertia accepted for a moving body [kg m^2] (MuJoCo's mjMINVAL
#: is 1e-15; anything near it makes the simulation stiff, so biped_pin asks for more).
MIN_INERTIA: float = 1e-12


# --------------------------------------------------------------------------- URDF reading


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    kind: str
    parent: str
    child: str
    origin: FloatArray  # (4, 4) parent link -> joint frame
    axis: FloatArray  # (3,) in the joint (= child) frame
    effort: float | None


@dataclass(frozen=True)
class UrdfLink:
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
    result: FloatArray = rz @ ry @ rx
    return result


def _axis_rotation(axis: FloatArray, angle: float) -> FloatArray:
    """Rotation by ``angle`` [rad] about the unit vector ``axis`` (Rodrigues)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    result: FloatArray = np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)
    return result


def _pose(element: ET.Element | None, what: str) -> FloatArray:
    t = np.eye(4)
    if element is not None:
        t[:3, 3] = _floats(element.get("xyz", "0 0 0"), 3, f"{what} origin xyz")
        t[:3, :3] = _rpy_matrix(_floats(element.get("rpy", "0 0 0"), 3, f"{what} origin rpy"))
    return t


def parse_urdf(urdf_text: str) -> tuple[dict[str, UrdfLink], dict[str, UrdfJoint]]:
    try:
        root = ET.fromstring(urdf_text)
    except ET.ParseError as e:
        raise MjcfError(f"URDF: not valid XML ({e}); regenerate it with biped_pin.model.urdf") from e
    colours = {
        m.get("name"): m.find("color").get("rgba")  # type: ignore[union-attr]
        for m in root.findall("material")
        if m.find("color") is not None
    }
    links: dict[str, UrdfLink] = {}
    for el in root.findall("link"):
        name = el.get("name", "")
        inertial: dict[str, Any] | None = None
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
        links[name] = UrdfLink(name, inertial, tuple(visuals))
    joints: dict[str, UrdfJoint] = {}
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
        effort_text = limit.get("effort") if limit is not None else None
        effort = float(effort_text) if effort_text is not None else None
        joints[child.get("link", "")] = UrdfJoint(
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


def check_inertial(link: UrdfLink) -> tuple[float, FloatArray, FloatArray]:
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


def quaternion(rotation: FloatArray) -> FloatArray:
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
    result: FloatArray = -q if q[0] < 0.0 else q
    return result


def _clean(values: FloatArray, scale: float = 1.0) -> list[float]:
    """Rounds away round-off noise (|v| < 1e-15 scale -> 0) so the text is stable."""
    return [0.0 if abs(v) < 1e-15 * scale else float(v) for v in values]


def nums(values: FloatArray, scale: float = 1.0) -> str:
    return " ".join(xml_number(v) for v in _clean(np.asarray(values, float), scale))


def pose_attrs(t: FloatArray) -> str:
    """``pos`` (and ``quat`` unless identity) of a relative pose."""
    out = f'pos="{nums(t[:3, 3])}"'
    q = quaternion(t[:3, :3])
    if not np.allclose(q, (1.0, 0.0, 0.0, 0.0), rtol=0.0, atol=1e-15):
        out += f' quat="{nums(q)}"'
    return out


def joint_motion(joint: UrdfJoint, value: float) -> FloatArray:
    t = np.eye(4)
    if joint.kind == "prismatic":
        t[:3, 3] = joint.axis * value
    elif joint.kind in ("revolute", "continuous"):
        t[:3, :3] = _axis_rotation(joint.axis, value)
    return t


def geom_element(visual: dict[str, Any], pose: FloatArray, name: str, collide: bool) -> str:
    a = visual["attrs"]
    if visual["shape"] == "box":
        size = 0.5 * _floats(a.get("size"), 3, f"box of {name}")
        kind = f'type="box" size="{nums(size)}"'
    elif visual["shape"] == "cylinder":
        kind = f'type="cylinder" size="{xml_number(float(a["radius"]))} {xml_number(0.5 * float(a["length"]))}"'
    elif visual["shape"] == "sphere":
        kind = f'type="sphere" size="{xml_number(float(a["radius"]))}"'
    else:
        raise MjcfError(f"URDF: visual {name!r} has an unsupported shape <{visual['shape']}> (box, cylinder, sphere)")
    contact = 'contype="1" conaffinity="0" condim="3"' if collide else 'contype="0" conaffinity="0"'
    return f'<geom name="{name}" {kind} {pose_attrs(pose)} rgba="{visual["rgba"]}" {contact}/>'
