"""The MJCF body tree of a URDF and its closures sidecar: reading the sidecar, world poses at the
reference, nested bodies with their joints, inertials, sites and geoms, and their text."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from biped_pin._common import xml_number
from biped_pin.errors import MjcfError
from biped_pin.model.urdf_reader import (
    UrdfJoint,
    UrdfLink,
    check_inertial,
    geom_element,
    joint_motion,
    nums,
    pose_attrs,
    quaternion,
)

FloatArray = NDArray[np.float64]


@dataclass
class Bodies:
    """The MJCF bodies of the tree: lines inside each body, children, and which body carries a link."""

    root: str
    lines: dict[str, list[str]]
    children: dict[str, list[str]]
    owner: dict[str, str]


def sidecar_fields(
    sidecar: Mapping[str, Any], name: str | None
) -> tuple[list[str], dict[str, float], list[Any], dict[str, Any], str]:
    try:
        base_names = list(sidecar["configuration_map"]["base"])
        reference = {str(k): float(v) for k, v in sidecar["reference_configuration"]["joints"].items()}
        closures = list(sidecar["closures"])
        feet = dict(sidecar["feet"])
        robot = str(name or sidecar["robot"])
    except (KeyError, TypeError, ValueError) as e:
        raise MjcfError(f"closures sidecar: missing or malformed key ({e}); regenerate it with the URDF") from e
    return base_names, reference, closures, feet, robot


def root_link(links: Mapping[str, UrdfLink], joints: Mapping[str, UrdfJoint], reference: Mapping[str, float]) -> str:
    """The URDF's one root link (checks every moving joint has a reference value and a known type)."""
    roots = [n for n in links if n not in joints]
    if len(roots) != 1:
        raise MjcfError(f"URDF: expected one root link, found {roots}")
    for joint in joints.values():
        if joint.kind != "fixed" and joint.name not in reference:
            raise MjcfError(f"closures sidecar: no reference value for joint {joint.name!r}; regenerate it")
        if joint.kind not in ("fixed", "revolute", "continuous", "prismatic"):
            raise MjcfError(f"URDF: joint {joint.name!r} has unsupported type {joint.kind!r}")
    return roots[0]


def world_poses(
    links: Mapping[str, UrdfLink], joints: Mapping[str, UrdfJoint], reference: Mapping[str, float], root: str
) -> dict[str, FloatArray]:
    """World pose (4, 4) of every link at the reference configuration."""
    world: dict[str, FloatArray] = {root: np.eye(4)}

    def place(link: str) -> FloatArray:
        if link not in world:
            j = joints[link]
            world[link] = place(j.parent) @ j.origin @ joint_motion(j, reference.get(j.name, 0.0))
        return world[link]

    for link in links:
        place(link)
    return world


def inertial_line(link: UrdfLink) -> str:
    mass, moments, rotation = check_inertial(link)
    return (
        f'<inertial pos="{nums(link.inertial["com"])}"'  # type: ignore[index]
        + (f' quat="{nums(quaternion(rotation))}"' if not np.allclose(rotation, np.eye(3), atol=0.0) else "")
        + f' mass="{xml_number(mass)}" diaginertia="{nums(moments)}"/>'
    )


def base_joint_lines(
    by_name: Mapping[str, UrdfJoint], base_names: list[str], world: Mapping[str, FloatArray], root_link: str
) -> list[str]:
    """The planar base's joints, expressed in the root body (the base chain collapses into it)."""
    root_pose = world[root_link]
    lines = []
    for b in base_names:
        j = by_name[b]
        joint_world = world[j.parent] @ j.origin
        axis_local = root_pose[:3, :3].T @ (joint_world[:3, :3] @ j.axis)
        pos_local = root_pose[:3, :3].T @ (joint_world[:3, 3] - root_pose[:3, 3])
        if j.kind == "prismatic":  # a slide's position is irrelevant
            lines.append(f'<joint name="{j.name}" type="slide" pos="0 0 0" axis="{nums(axis_local)}"/>')
        else:
            lines.append(f'<joint name="{j.name}" type="hinge" pos="{nums(pos_local)}" axis="{nums(axis_local)}"/>')
    return lines


def moving_bodies(
    links: Mapping[str, UrdfLink],
    joints: Mapping[str, UrdfJoint],
    world: Mapping[str, FloatArray],
    base_names: list[str],
    root: str,
) -> Bodies:
    """One MJCF body per moving link (the root body carries the base joints), in URDF order."""
    by_name = {j.name: j for j in joints.values()}
    missing = [b for b in base_names if b not in by_name]
    if missing:
        raise MjcfError(f"closures sidecar: base joint(s) {missing} are not in the URDF; regenerate them together")
    root_link = by_name[base_names[-1]].child if base_names else root
    bodies = Bodies(root_link, {root_link: base_joint_lines(by_name, base_names, world, root_link)}, {}, {})
    bodies.lines[root_link].append(inertial_line(links[root_link]))
    bodies.owner[root_link] = root_link
    for link in links:  # URDF order: parents before children
        if link in (root, root_link) or link not in joints:
            continue
        j = joints[link]
        if j.name in base_names or j.kind == "fixed":
            continue
        if j.parent not in bodies.owner:
            raise MjcfError(f"URDF: joint {j.name!r} hangs from {j.parent!r}, which is not a body of the model")
        kind = "slide" if j.kind == "prismatic" else "hinge"
        joint_line = f'<joint name="{j.name}" type="{kind}" pos="0 0 0" axis="{nums(j.axis)}"/>'
        bodies.lines[link] = [joint_line, inertial_line(links[link])]
        bodies.owner[link] = link
        bodies.children.setdefault(j.parent, []).append(link)
    return bodies


def add_sites_and_geoms(
    links: Mapping[str, UrdfLink],
    joints: Mapping[str, UrdfJoint],
    bodies: Bodies,
    feet: Mapping[str, Any],
    foot_radius: float | None = None,
) -> dict[str, str]:
    """Fixed children become sites (frames) with their visuals; the foot spheres collide.

    ``foot_radius`` [m] replaces the URDF's foot-sphere radius (None: keep it). Returns foot
    frame -> the name of its colliding geom.
    """
    foot_links = {f["frame"] for f in feet.values()} if all("frame" in f for f in feet.values()) else set()
    foot_geoms: dict[str, str] = {}
    for link in links:
        if link not in joints or joints[link].kind != "fixed":
            continue
        j = joints[link]
        parent = bodies.owner.get(j.parent)
        if parent is None:
            raise MjcfError(f"URDF: fixed joint {j.name!r} hangs from {j.parent!r}, which is not a body")
        if links[link].inertial is not None:
            raise MjcfError(f"URDF: link {link!r} has mass but a fixed joint; merge its inertial into {parent!r}")
        rel = j.origin  # the frame's pose in its parent body
        bodies.lines[parent].append(f'<site name="{link}" {pose_attrs(rel)} size="0.004"/>')
        bodies.owner[link] = parent
        for k, v in enumerate(links[link].visuals):
            collide = link in foot_links
            if collide and foot_radius is not None and v["shape"] == "sphere":
                v = {**v, "attrs": {**v["attrs"], "radius": foot_radius}}
            if collide:
                foot_geoms.setdefault(link, f"{link}_geom_{k}")
            bodies.lines[parent].append(geom_element(v, rel @ v["pose"], f"{link}_geom_{k}", collide=collide))
    for link in list(bodies.lines):
        for k, v in enumerate(links[link].visuals):
            bodies.lines[link].append(geom_element(v, v["pose"], f"{link}_geom_{k}", collide=False))
    return foot_geoms


def emit_bodies(
    out: list[str],
    bodies: Bodies,
    joints: Mapping[str, UrdfJoint],
    world: Mapping[str, FloatArray],
    reference: Mapping[str, float],
) -> None:
    def emit(link: str, indent: str) -> None:
        if link == bodies.root:
            rel = world[link]
        else:  # relative pose at the reference, computed directly (exact zeros stay zeros)
            rel = joints[link].origin @ joint_motion(joints[link], reference[joints[link].name])
        out.append(f'{indent}<body name="{link}" {pose_attrs(rel)}>')
        out.extend(f"{indent}  {line}" for line in bodies.lines[link])
        for child in bodies.children.get(link, []):
            emit(child, indent + "  ")
        out.append(f"{indent}</body>")

    emit(bodies.root, "    ")
