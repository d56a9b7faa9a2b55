r"""MJCF (MuJoCo) export of the biped: the closed chains as ``<equality><connect>`` constraints.

URDF cannot express the loops; MJCF can, but it needs one root body and an *assembled* pose at
``qpos = 0`` (docs: *Model files and interop*). :func:`biped_mjcf` therefore converts the generated open-tree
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
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from biped_pin._checks import FLAG, PATH, door
from biped_pin._common import xml_number
from biped_pin.conventions import GRAVITY
from biped_pin.errors import MjcfError
from biped_pin.mechanism.design import BipedDesign, paper_design
from biped_pin.model.mjcf_bodies import (
    Bodies,
    add_sites_and_geoms,
    emit_bodies,
    moving_bodies,
    root_link,
    sidecar_fields,
    world_poses,
)
from biped_pin.model.mjcf_walking import WalkingContact, contact_lines, floor_line, walking_option_line
from biped_pin.model.sidecar import biped_closures
from biped_pin.model.urdf import biped_urdf
from biped_pin.model.urdf_reader import UrdfJoint, nums, parse_urdf
from biped_pin.output import generator_version, stamp, write_text_atomic

__all__ = [
    "MjcfError",
    "WalkingContact",
    "biped_mjcf",
    "mjcf_from_model",
    "write_mjcf",
    "MJCF_CLOSURE_TOL",
    "FOOT_RADIUS",
]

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
    closures: list[Any], joints: Mapping[str, UrdfJoint], world: Mapping[str, FloatArray], bodies: Bodies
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


def _preamble(robot: str, feet: Mapping[str, Any], gravity: float, walking: WalkingContact | None) -> list[str]:
    """``<mujoco>`` opening, the explanation, compiler, options, equality defaults, floor and light."""
    foot_point = nums(np.asarray(feet.get("right", {}).get("point", (0.0, 0.0, 0.0)), float))
    out = [f'<mujoco model="{robot}">']
    if walking is None:
        out.append(
            "  <!-- Planar single-DOF biped: qpos = 0 is the assembled reference pose (level double support, right "
            "foot at the\n       origin); joint angles are counter-clockwise in x-z (axis 0 -1 0). Units: m, kg, s, "
            "rad. The loops are\n       closed by the <connect> constraints; pin a stance foot with e.g. "
            f'<connect body1="right_tibia" anchor="{foot_point}"/>.\n       The timestep, RK4 and the equality '
            "solref/solimp keep the loops rigid; see biped_pin.model.mjcf before changing them. -->"
        )
    else:
        out.append(
            "  <!-- Planar single-DOF biped for WALKING: qpos = 0 is the assembled reference pose (level double "
            "support, right\n       foot at the origin); the loops are <connect> constraints, the feet point-like "
            "spheres on the floor (their\n       centres, the model's foot points, at z = 0), a plastic contact and "
            "implicitfast; see\n       biped_pin.model.mjcf_walking before changing them. -->"
        )
    out.append('  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>')
    solver = " ".join(f'{k}="{v}"' for k, v in SIM_SOLVER.items())
    if walking is None:
        out.append(
            f'  <option timestep="{xml_number(SIM_TIMESTEP)}" integrator="{SIM_INTEGRATOR}" {solver} '
            f'gravity="0 0 {xml_number(-gravity)}"/>'
        )
    else:
        out.append(walking_option_line(walking, solver, gravity))
    solref = " ".join(xml_number(v) for v in EQUALITY_SOLREF)
    solimp = " ".join(xml_number(v) for v in EQUALITY_SOLIMP)
    out.append(f'  <default>\n    <equality solref="{solref}" solimp="{solimp}"/>\n  </default>')
    out.append("  <worldbody>")
    out.append(floor_line(FOOT_RADIUS if walking is None else walking.foot_radius, pairs_only=walking is not None))
    out.append('    <light name="sun" pos="0 -2 3" dir="0 0.5 -1" directional="true"/>')
    return out


def _actuator_lines(joints: Mapping[str, UrdfJoint], actuated: object, walking: bool) -> list[str]:
    """``<actuator>``: a torque motor on the actuated joint (the URDF's effort limit; unlimited for walking)."""
    motors = [j for j in joints.values() if j.name == actuated and j.effort]
    if not motors:
        return []
    out = ["  <actuator>"]
    for j in motors:
        lim = xml_number(float(j.effort))  # type: ignore[arg-type]
        limits = 'ctrllimited="false"' if walking else f'ctrlrange="-{lim} {lim}"'
        out.append(f'    <motor name="{j.name}_motor" joint="{j.name}" gear="1" {limits}/>')
    out.append("  </actuator>")
    return out


def mjcf_from_model(
    urdf_text: str,
    sidecar: Mapping[str, Any],
    gravity: float = GRAVITY,
    name: str | None = None,
    walking: WalkingContact | None = None,
) -> str:
    """MJCF text of a generated biped URDF and its closures sidecar (no header stamp).

    Args:
        urdf_text: The open-tree URDF (:func:`biped_pin.model.urdf.biped_urdf`).
        sidecar: Its closures sidecar (:func:`biped_pin.model.sidecar.biped_closures`); its reference
            configuration becomes MJCF qpos = 0.
        gravity: Gravitational acceleration [m/s^2].
        name: Model name (default: the sidecar's robot).
        walking: None for the pinned-motion model; contact settings for the walking model
            (:mod:`biped_pin.model.mjcf_walking`: point-like feet, plastic contact pairs,
            implicitfast).

    Raises:
        MjcfError: A moving link has no positive mass or a non-physical inertia, a loop
            closure does not meet at the reference pose, or the URDF and sidecar disagree.
    """
    links, joints = parse_urdf(urdf_text)
    base_names, reference, closures, feet, robot = sidecar_fields(sidecar, name)
    root = root_link(links, joints, reference)
    world = world_poses(links, joints, reference, root)
    bodies = moving_bodies(links, joints, world, base_names, root)
    foot_geoms = add_sites_and_geoms(links, joints, bodies, feet, None if walking is None else walking.foot_radius)
    connects = _connects(closures, joints, world, bodies)
    out = _preamble(robot, feet, gravity, walking)
    emit_bodies(out, bodies, joints, world, reference)
    out.append("  </worldbody>")
    out.append("  <equality>")
    out.extend(f"    {c}" for c in connects)
    out.append("  </equality>")
    if walking is not None:
        out.extend(contact_lines(walking, {leg: foot_geoms[str(f["frame"])] for leg, f in feet.items()}))
    out.extend(_actuator_lines(joints, sidecar.get("actuated_joint"), walking is not None))
    out.append("</mujoco>")
    return "\n".join(out) + "\n"


def _note(robot: str) -> str:

    return (
        f"biped_pin {generator_version()}, biped_pin.model.mjcf: {robot} with its loop closures for MuJoCo; "
        "do not edit by hand, regenerate with biped_pin.model.mjcf.write_mjcf"
    )


def biped_mjcf(design: BipedDesign | None = None, walking: WalkingContact | None = None) -> str:
    """MJCF text of the biped (closed chains as ``<connect>``), stamped header first.

    Args:
        design: The biped (None: the paper's design).
        walking: None: the pinned-motion model (RK4, 12 mm foot spheres); a
            :class:`~biped_pin.model.mjcf_walking.WalkingContact`: the walking model (point-like
            feet, plastic contact, implicitfast; its defaults are the measured settings).

    Raises:
        MjcfError: MuJoCo would reject the model (a link without positive mass and inertia, or
            loops that do not meet at the reference pose); names the link or closure.
    """

    design = design or paper_design()
    sidecar = biped_closures(design)
    body = mjcf_from_model(biped_urdf(design), sidecar, gravity=design.gravity, walking=walking)
    return stamp(body, "<!--", _note(str(sidecar["robot"])), "-->", kind="mjcf")


@door(design=(BipedDesign, None), path=PATH, force=FLAG, walking=(WalkingContact, None))
def write_mjcf(
    design: BipedDesign | None,
    path: str | os.PathLike[str],
    force: bool = False,
    walking: WalkingContact | None = None,
) -> Path:
    """Writes :func:`biped_mjcf` to ``path`` completely or not at all.

    Args:
        design: The biped (None: the paper's design).
        path: The file to write.
        force: Replace a file biped_pin did not write.
        walking: None: the pinned-motion model; a
            :class:`~biped_pin.model.mjcf_walking.WalkingContact` (e.g. ``WalkingContact()``,
            the measured defaults): the walking model.

    Raises:
        MjcfError: See :func:`biped_mjcf` (nothing is written).
        OutputExistsError: ``path`` exists, was not written by biped_pin (or was edited since)
            and ``force`` is False.
    """
    return write_text_atomic(Path(path), biped_mjcf(design, walking), force=force)
