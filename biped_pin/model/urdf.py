r"""Open-tree URDF and loop-closure sidecar of a single-DOF biped (or of one leg mechanism).

URDF cannot describe closed chains, so each leg's two loops are cut at the joints D (femur
loop (14)) and F (tibia loop (16)); both sides of every cut carry a named frame, and a JSON
sidecar lists the closures (point coincidences) for :mod:`biped_pin.model.robot`, which turns them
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
:func:`biped_pin.mechanism.composition.design_double_support` with the RIGHT leg in stance, its foot at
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

import os
from pathlib import Path

from biped_pin import ranges
from biped_pin._checks import FLAG, PATH, door
from biped_pin._common import xml_number
from biped_pin.errors import OutputExistsError
from biped_pin.mechanism.design import BipedDesign, paper_design
from biped_pin.mechanism.joint_map import (
    ACTUATED_JOINT,
    Kind,
)
from biped_pin.model.sidecar import DEFAULT_STEP_LENGTH, biped_closures, leg_closures, sidecar_json
from biped_pin.model.urdf_tree import (
    COLOURS,
    MUJOCO_BOUND_INERTIA,
    MUJOCO_BOUND_MASS,
    Tree,
    Visual,
    check_consumer_bounds,
    generated_note,
    mechanism_tree,
    out_of_plane_moment,
)
from biped_pin.output import StagedDirectory, stamp, was_generated

# --------------------------------------------------------------------------- rendering


def _nums(values: tuple[float, ...] | list[float]) -> str:
    return " ".join(xml_number(v) for v in values)


def _explanation(robot: str) -> str:
    return (
        "<!-- The loops are cut at D (femur loop) and F (tibia loop); the closures, feet and an assembled\n"
        f"     reference configuration are in {robot}.closures.json. Every revolute joint turns about\n"
        "     0 -1 0, so joint angle = paper angle (counter-clockwise in x-z). Units: m, kg, rad. -->\n"
    )


def _geometry(v: Visual) -> str:
    if v.shape == "box":
        return f'<box size="{_nums(v.size)}"/>'
    if v.shape == "cylinder":
        return f'<cylinder radius="{xml_number(v.size[0])}" length="{xml_number(v.size[1])}"/>'
    return f'<sphere radius="{xml_number(v.size[0])}"/>'


def _render(tree: Tree) -> str:
    out = [_explanation(tree.robot), f'<robot name="{tree.robot}">\n']
    for name, rgba in COLOURS.items():
        out.append(f'  <material name="{name}">\n    <color rgba="{rgba}"/>\n  </material>\n')
    out.append(
        "  <!-- MuJoCo's URDF import: lift the massless helper links to tiny bounds (docs: interop). -->\n"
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
        if link.inertial is None:  # massless, declared explicitly (docs: Model files and interop)
            out.append('      <origin xyz="0 0 0" rpy="0 0 0"/>\n      <mass value="0"/>\n')
            out.append('      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>\n')
        else:
            m, (cx, cz), iyy = link.inertial.mass, link.inertial.com, link.inertial.inertia
            ixx = out_of_plane_moment(link.inertial)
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
    return stamp("".join(out), "<!--", generated_note(tree.kind, tree.robot), "-->", kind="urdf")


def biped_urdf(design: BipedDesign | None = None) -> str:
    """URDF text of the biped: planar base, body, one crank, both legs' open trees."""
    return _render(mechanism_tree(design or paper_design(), "biped"))


def leg_urdf(design: BipedDesign | None = None) -> str:
    """URDF text of one (right) leg mechanism with the body fixed (root link ``body``)."""
    return _render(mechanism_tree(design or paper_design(), "leg"))


def model_urdf(design: BipedDesign | None = None, kind: Kind = "biped") -> str:
    """URDF text of ``kind`` ("biped" or "leg")."""
    return biped_urdf(design) if kind == "biped" else leg_urdf(design)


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
        check_consumer_bounds(mechanism_tree(design, kind))
    name = design.name
    return {
        "urdf": (f"{name}.urdf", biped_urdf(design)),
        "closures": (f"{name}.closures.json", sidecar_json(biped_closures(design, step_length))),
        "leg_urdf": (f"{name}_leg.urdf", leg_urdf(design)),
        "leg_closures": (f"{name}_leg.closures.json", sidecar_json(leg_closures(design, step_length))),
    }


@door(design=(BipedDesign, None), out_dir=PATH, force=FLAG, step_length=ranges.STEP_LENGTH)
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
