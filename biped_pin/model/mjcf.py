r"""MJCF (MuJoCo) export of the biped: the closed chains as ``<equality><connect>`` constraints.

URDF cannot express the loops; MJCF can, but it needs one root body and an *assembled* pose at
``qpos = 0`` (DESIGN.md section 5). :func:`biped_mjcf` therefore converts the generated open-tree
URDF (:mod:`biped_pin.model.urdf`) and its sidecar into MJCF with every body placed at the sidecar's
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

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from biped_pin._common import xml_number
from biped_pin.conventions import GRAVITY
from biped_pin.errors import MjcfError
from biped_pin.mechanism.design import BipedDesign, paper_design
from biped_pin.model.sidecar import biped_closures
from biped_pin.model.urdf import biped_urdf
from biped_pin.model.urdf_reader import (
    UrdfJoint,
    UrdfLink,
    check_inertial,
    geom_element,
    joint_motion,
    nums,
    parse_urdf,
    pose_attrs,
    quaternion,
)
from biped_pin.output import generator_version, stamp, write_text_atomic

__all__ = ["MjcfError", "biped_mjcf", "mjcf_from_model", "write_mjcf", "MJCF_CLOSURE_TOL", "FOOT_RADIUS"]

FloatArray = NDArray[np.float64]

#: Largest gap [m] between the two sides of a loop closure at the reference pose.
MJCF_CLOSURE_TOL: float = 1e-9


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


@dataclass
class _Bodies:
    """The MJCF bodies of the tree: lines inside each body, children, and which body carries a link."""

    root: str
    lines: dict[str, list[str]]
    children: dict[str, list[str]]
    owner: dict[str, str]


def _sidecar_fields(sidecar: Mapping[str, Any], name: str | None) -> tuple[list[str], dict, list, dict, str]:
    try:
        base_names = list(sidecar["configuration_map"]["base"])
        reference = {str(k): float(v) for k, v in sidecar["reference_configuration"]["joints"].items()}
        closures = list(sidecar["closures"])
        feet = dict(sidecar["feet"])
        robot = str(name or sidecar["robot"])
    except (KeyError, TypeError, ValueError) as e:
        raise MjcfError(f"closures sidecar: missing or malformed key ({e}); regenerate it with the URDF") from e
    return base_names, reference, closures, feet, robot


def _root_link(links: Mapping[str, UrdfLink], joints: Mapping[str, UrdfJoint], reference: Mapping[str, float]) -> str:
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


def _world_poses(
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


def _inertial_line(link: UrdfLink) -> str:
    mass, moments, rotation = check_inertial(link)
    return (
        f'<inertial pos="{nums(link.inertial["com"])}"'  # type: ignore[index]
        + (f' quat="{nums(quaternion(rotation))}"' if not np.allclose(rotation, np.eye(3), atol=0.0) else "")
        + f' mass="{xml_number(mass)}" diaginertia="{nums(moments)}"/>'
    )


def _base_joint_lines(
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


def _moving_bodies(
    links: Mapping[str, UrdfLink],
    joints: Mapping[str, UrdfJoint],
    world: Mapping[str, FloatArray],
    base_names: list[str],
    root: str,
) -> _Bodies:
    """One MJCF body per moving link (the root body carries the base joints), in URDF order."""
    by_name = {j.name: j for j in joints.values()}
    missing = [b for b in base_names if b not in by_name]
    if missing:
        raise MjcfError(f"closures sidecar: base joint(s) {missing} are not in the URDF; regenerate them together")
    root_link = by_name[base_names[-1]].child if base_names else root
    bodies = _Bodies(root_link, {root_link: _base_joint_lines(by_name, base_names, world, root_link)}, {}, {})
    bodies.lines[root_link].append(_inertial_line(links[root_link]))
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
        bodies.lines[link] = [joint_line, _inertial_line(links[link])]
        bodies.owner[link] = link
        bodies.children.setdefault(j.parent, []).append(link)
    return bodies


def _add_sites_and_geoms(
    links: Mapping[str, UrdfLink], joints: Mapping[str, UrdfJoint], bodies: _Bodies, feet: Mapping[str, Any]
) -> None:
    """Fixed children become sites (frames) with their visuals; the foot spheres collide."""
    foot_links = {f["frame"] for f in feet.values()} if all("frame" in f for f in feet.values()) else set()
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
            bodies.lines[parent].append(
                geom_element(v, rel @ v["pose"], f"{link}_geom_{k}", collide=link in foot_links)
            )
    for link in list(bodies.lines):
        for k, v in enumerate(links[link].visuals):
            bodies.lines[link].append(geom_element(v, v["pose"], f"{link}_geom_{k}", collide=False))


def _check_closure_frames(c: Mapping[str, Any], joints: Mapping[str, UrdfJoint]) -> None:
    for side in ("1", "2"):  # the sidecar's point must be the URDF's named frame
        frame = joints.get(str(c.get("frame" + side)))
        point = np.asarray(c["point" + side], float)
        if frame is None or frame.parent != c["link" + side] or not np.allclose(frame.origin[:3, 3], point, atol=1e-12):
            raise MjcfError(
                f"closure {c['name']!r}: point{side} {point.tolist()} on {c['link' + side]!r} is not the URDF "
                f"frame {c.get('frame' + side)!r}; the URDF and sidecar come from different designs, regenerate "
                "them together"
            )


def _connects(
    closures: list, joints: Mapping[str, UrdfJoint], world: Mapping[str, FloatArray], bodies: _Bodies
) -> list[str]:
    """One ``<connect>`` per closure; each must meet at the reference pose (MuJoCo infers body2's point)."""
    connects = []
    for c in closures:
        try:
            p1 = world[c["link1"]] @ np.append(np.asarray(c["point1"], float), 1.0)
            p2 = world[c["link2"]] @ np.append(np.asarray(c["point2"], float), 1.0)
        except (KeyError, ValueError) as e:
            raise MjcfError(
                f"closures sidecar: closure {c.get('name', '?')!r} names a link the URDF lacks ({e})"
            ) from e
        _check_closure_frames(c, joints)
        gap = float(np.linalg.norm(p1[:3] - p2[:3]))
        if not gap <= MJCF_CLOSURE_TOL:
            raise MjcfError(
                f"closure {c['name']!r} does not meet at the reference pose: {c['link1']} {list(c['point1'])} and "
                f"{c['link2']} {list(c['point2'])} are {gap:.3g} m apart (> {MJCF_CLOSURE_TOL:g} m). MJCF needs an "
                "assembled qpos = 0; the URDF and sidecar come from different designs, regenerate them together"
            )
        for link in (c["link1"], c["link2"]):
            if link not in bodies.lines:
                raise MjcfError(f"closure {c['name']!r}: link {link!r} is not a moving body of the model")
        anchor = nums(np.asarray(c["point1"], float))
        connects.append(f'<connect name="{c["name"]}" body1="{c["link1"]}" body2="{c["link2"]}" anchor="{anchor}"/>')
    return connects


def _preamble(robot: str, feet: Mapping[str, Any], gravity: float) -> list[str]:
    """``<mujoco>`` opening, the explanation, compiler, options, equality defaults, floor and light."""
    foot_point = nums(np.asarray(feet.get("right", {}).get("point", (0.0, 0.0, 0.0)), float))
    out = [f'<mujoco model="{robot}">']
    out.append(
        "  <!-- Planar single-DOF biped: qpos = 0 is the assembled reference pose (level double support, right "
        "foot at the\n       origin); joint angles are counter-clockwise in x-z (axis 0 -1 0). Units: m, kg, s, rad. "
        "The loops are\n       closed by the <connect> constraints; pin a stance foot with e.g. "
        f'<connect body1="right_tibia" anchor="{foot_point}"/>.\n       The timestep, RK4 and the equality '
        "solref/solimp keep the loops rigid; see biped_pin.model.mjcf before changing them. -->"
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
    return out


def _emit_bodies(
    out: list[str],
    bodies: _Bodies,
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


def mjcf_from_model(
    urdf_text: str, sidecar: Mapping[str, Any], gravity: float = GRAVITY, name: str | None = None
) -> str:
    """MJCF text of a generated biped URDF and its closures sidecar (no header stamp).

    Args:
        urdf_text: The open-tree URDF (:func:`biped_pin.model.urdf.biped_urdf`).
        sidecar: Its closures sidecar (:func:`biped_pin.model.sidecar.biped_closures`); its reference
            configuration becomes MJCF qpos = 0.
        gravity: Gravitational acceleration [m/s^2].
        name: Model name (default: the sidecar's robot).

    Raises:
        MjcfError: A moving link has no positive mass or a non-physical inertia, a loop
            closure does not meet at the reference pose, or the URDF and sidecar disagree.
    """
    links, joints = parse_urdf(urdf_text)
    base_names, reference, closures, feet, robot = _sidecar_fields(sidecar, name)
    root = _root_link(links, joints, reference)
    world = _world_poses(links, joints, reference, root)
    bodies = _moving_bodies(links, joints, world, base_names, root)
    _add_sites_and_geoms(links, joints, bodies, feet)
    connects = _connects(closures, joints, world, bodies)
    out = _preamble(robot, feet, gravity)
    _emit_bodies(out, bodies, joints, world, reference)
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

    return (
        f"biped_pin {generator_version()}, biped_pin.model.mjcf: {robot} with its loop closures for MuJoCo; "
        "do not edit by hand, regenerate with biped_pin.model.mjcf.write_mjcf"
    )


def biped_mjcf(design: BipedDesign | None = None) -> str:
    """MJCF text of the biped (closed chains as ``<connect>``), stamped header first.

    Args:
        design: The biped (None: the paper's design).

    Raises:
        MjcfError: MuJoCo would reject the model (a link without positive mass and inertia, or
            loops that do not meet at the reference pose); names the link or closure.
    """

    design = design or paper_design()
    sidecar = biped_closures(design)
    body = mjcf_from_model(biped_urdf(design), sidecar, gravity=design.gravity)
    return stamp(body, "<!--", _note(str(sidecar["robot"])), "-->", kind="mjcf")


def write_mjcf(design: BipedDesign | None, path: str | os.PathLike[str], force: bool = False) -> Path:
    """Writes :func:`biped_mjcf` to ``path`` completely or not at all.

    Raises:
        MjcfError: See :func:`biped_mjcf` (nothing is written).
        OutputExistsError: ``path`` exists, was not written by biped_pin (or was edited since)
            and ``force`` is False.
    """
    return write_text_atomic(Path(path), biped_mjcf(design), force=force)
