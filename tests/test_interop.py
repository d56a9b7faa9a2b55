"""The committed URDFs in the tools a robotics user has open: PyBullet, Drake, MuJoCo's URDF import, urchin.

Each tool is imported directly (a missing package is an ImportError, i.e. a failure, never a skip):
they are part of the ``[test]`` extra that CI installs. Every check compares the tool's own
numbers with Pinocchio's (joints matched by name) or with the design, and the last tests show
that the checks fail when the files lose an inertial, the MuJoCo bounds or the transmission.

Tolerances: mass matrices and gravity forces 1e-12 (same rigid-body algorithms in double
precision, different codes); constrained accelerations 1e-10 (a 22 x 22 KKT solve). MuJoCo's
import lifts the 13 massless links to ``MUJOCO_BOUND_MASS`` / ``MUJOCO_BOUND_INERTIA``, which
changes its total mass by at most 13 * MUJOCO_BOUND_MASS and a mass-matrix entry by at most
``MUJOCO_TOL`` (each lifted mass at most 1 m from every joint axis).
"""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin
import pybullet
import pytest
import urchin
import yourdfpy
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JointIndex

from biped_pin.dynamics.reduced import reduced_dynamics
from biped_pin.errors import UrdfExportError
from biped_pin.mechanism.design import paper_design
from biped_pin.mechanism.inertia import LinkInertial
from biped_pin.model import robot as M
from biped_pin.model import robot_build
from biped_pin.model.urdf import biped_urdf, write_model_files
from biped_pin.model.urdf_tree import MUJOCO_BOUND_INERTIA, MUJOCO_BOUND_MASS
from biped_pin.model.walker_build import paper_walker

REPO = Path(__file__).resolve().parent.parent
COMMITTED = REPO / "urdf"
FILES = {"biped": "paper_biped", "leg": "paper_biped_leg"}
PAPER_MASS = 6.275  # the paper's total mass [kg]; the design's is 6.276
MASSLESS_LINKS = 13  # base, base_x_link, base_z_link, 4 cut-point frames and a foot per leg
MUJOCO_TOL = MASSLESS_LINKS * (2.0 * MUJOCO_BOUND_MASS + 3.0 * MUJOCO_BOUND_INERTIA)


def _paths(kind: str, folder: Path = COMMITTED) -> tuple[Path, Path]:
    return folder / f"{FILES[kind]}.urdf", folder / f"{FILES[kind]}.closures.json"


def _design_mass(kind: str) -> float:
    """Mass of every link in the file [kg], from the design (the leg file has one body)."""
    design = paper_design()
    if kind == "biped":
        return design.total_mass()
    parts = design.leg_inertials()
    return float(
        sum(getattr(parts, n).mass for n in ("body", "crank", "femur_coupler", "femur", "tibia_coupler", "tibia"))
    )


def _moving_mass(kind: str) -> float:
    """Mass of the links that move [kg] (the leg file's body is the fixed root)."""
    return _design_mass(kind) - (0.0 if kind == "biped" else paper_design().leg_inertials().body.mass)


def _pinocchio(kind: str, folder: Path = COMMITTED) -> tuple[M.RobotModel, np.ndarray, np.ndarray]:
    """The model, its sidecar's reference configuration and Pinocchio's mass matrix there."""
    robot = robot_build.load_robot_model(*_paths(kind, folder))
    q = robot.reference.q
    mass = pin.crba(robot.model, robot.model.createData(), q)
    return robot, q, np.triu(mass) + np.triu(mass, 1).T


def _reorder(robot: M.RobotModel, names: list[str], matrix: np.ndarray) -> np.ndarray:
    """A tool's matrix over joints ``names`` (its order) in Pinocchio's velocity order."""
    order = [robot.idx_v[n] for n in names]
    out = np.zeros((robot.nv, robot.nv))
    out[np.ix_(order, order)] = matrix
    return out


def _drop(text: str, pattern: str) -> str:
    out, n = re.subn(pattern, "", text, count=1, flags=re.S)
    assert n == 1, f"pattern {pattern!r} not found"
    return out


def _broken_copy(tmp_path: Path, pattern: str) -> Path:
    """Copies of the committed biped files with the first match of ``pattern`` removed from the URDF."""
    urdf_path, closures_path = _paths("biped")
    (tmp_path / urdf_path.name).write_text(_drop(urdf_path.read_text(encoding="utf-8"), pattern), encoding="utf-8")
    (tmp_path / closures_path.name).write_text(closures_path.read_text(encoding="utf-8"), encoding="utf-8")
    return tmp_path


# --------------------------------------------------------------------------- PyBullet


def _pybullet_load(path: Path) -> tuple[int, int]:
    client = pybullet.connect(pybullet.DIRECT)
    body = pybullet.loadURDF(
        str(path), useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client
    )
    return client, body


def pybullet_check(kind: str, folder: Path, capfd: pytest.CaptureFixture[str]) -> None:
    """Loads with no warnings, total mass = the design's, mass matrix = Pinocchio's to 1e-12."""
    urdf_path, _ = _paths(kind, folder)
    capfd.readouterr()
    client, body = _pybullet_load(urdf_path)
    try:
        printed = capfd.readouterr()
        lines = [
            line
            for line in (printed.out + printed.err).splitlines()
            if "warning" in line.lower() or "error" in line.lower()
        ]
        assert not lines, f"PyBullet warns on {urdf_path.name}: {lines}"
        n = pybullet.getNumJoints(body, physicsClientId=client)
        mass = sum(pybullet.getDynamicsInfo(body, k, physicsClientId=client)[0] for k in range(-1, n))
        # A fixed base reports mass 0 in PyBullet: compare the moving links.
        assert mass == pytest.approx(_moving_mass(kind), abs=1e-12), f"PyBullet total mass {mass} kg"
        robot, q, pin_mass = _pinocchio(kind, folder)
        values = M.joint_values(robot, q)
        infos = [pybullet.getJointInfo(body, k, physicsClientId=client) for k in range(n)]
        movable = [i[1].decode() for i in infos if i[2] != pybullet.JOINT_FIXED]
        assert set(movable) == set(robot.idx_v), "PyBullet and Pinocchio see different joints"
        for k, info in enumerate(infos):
            if info[2] != pybullet.JOINT_FIXED:
                pybullet.resetJointState(body, k, values[info[1].decode()], physicsClientId=client)
        bullet_mass = np.array(
            pybullet.calculateMassMatrix(body, [values[name] for name in movable], physicsClientId=client)
        )
        err = np.abs(_reorder(robot, movable, bullet_mass) - pin_mass).max()
        assert err <= 1e-12, f"PyBullet's mass matrix differs from Pinocchio's by {err:.3g}"
    finally:
        pybullet.disconnect(client)


@pytest.mark.parametrize("kind", ["biped", "leg"])
def test_pybullet_loads_silently_with_the_design_mass_and_pinocchios_mass_matrix(kind, capfd):
    pybullet_check(kind, COMMITTED, capfd)


def test_pybullet_sees_the_foot_collision_spheres():
    client, body = _pybullet_load(_paths("biped")[0])
    try:
        n = pybullet.getNumJoints(body, physicsClientId=client)
        names = {pybullet.getJointInfo(body, k, physicsClientId=client)[12].decode(): k for k in range(n)}
        for leg in ("right", "left"):
            shapes = pybullet.getCollisionShapeData(body, names[f"{leg}_foot"], physicsClientId=client)
            assert len(shapes) == 1 and shapes[0][2] == pybullet.GEOM_SPHERE, f"{leg} foot: {shapes}"
            assert shapes[0][3][0] == pytest.approx(0.012, abs=1e-15), "foot sphere radius"
    finally:
        pybullet.disconnect(client)


def test_pybullet_needs_the_inertia_from_file_flag():
    # Why the README asks for URDF_USE_INERTIA_FROM_FILE: without it PyBullet recomputes the inertia
    # tensors from the collision shapes and its mass matrix is no longer the design's.
    robot, q, pin_mass = _pinocchio("biped")
    values = M.joint_values(robot, q)
    client = pybullet.connect(pybullet.DIRECT)
    try:
        body = pybullet.loadURDF(str(_paths("biped")[0]), useFixedBase=True, physicsClientId=client)
        infos = [pybullet.getJointInfo(body, k, physicsClientId=client) for k in range(pybullet.getNumJoints(body))]
        movable = [i[1].decode() for i in infos if i[2] != pybullet.JOINT_FIXED]
        bullet_mass = np.array(pybullet.calculateMassMatrix(body, [values[n] for n in movable], physicsClientId=client))
    finally:
        pybullet.disconnect(client)
    assert np.abs(_reorder(robot, movable, bullet_mass) - pin_mass).max() > 1e-3


# --------------------------------------------------------------------------- Drake


def _drake(kind: str, folder: Path = COMMITTED):
    urdf_path, _ = _paths(kind, folder)
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    parser.SetStrictParsing()
    parser.AddModels(str(urdf_path))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base" if kind == "biped" else "body"))
    plant.Finalize()
    return plant, plant.CreateDefaultContext()


def _drake_joints(plant) -> dict[str, object]:
    joints = (plant.get_joint(JointIndex(k)) for k in range(plant.num_joints()))
    return {j.name(): j for j in joints if j.num_velocities() == 1}


def _drake_set(plant, context, values: dict[str, float], rates: dict[str, float] | None = None) -> list[str]:
    """Sets Drake's state from joint name -> value (and rate); returns joint names in Drake's v order."""
    joints = _drake_joints(plant)
    q, v = np.zeros(plant.num_positions()), np.zeros(plant.num_velocities())
    for name, joint in joints.items():
        q[joint.position_start()] = values[name]
        v[joint.velocity_start()] = (rates or {}).get(name, 0.0)
    plant.SetPositions(context, q)
    plant.SetVelocities(context, v)
    return sorted(joints, key=lambda n: joints[n].velocity_start())


@pytest.mark.parametrize("kind", ["biped", "leg"])
def test_drake_strict_parsing_mass_matrix_and_gravity_match_pinocchio(kind):
    plant, context = _drake(kind)
    robot, q, pin_mass = _pinocchio(kind)
    order = _drake_set(plant, context, M.joint_values(robot, q))
    assert plant.num_actuators() == 1, "the <transmission> makes the crank Drake's one actuator"
    assert plant.get_joint_actuator(plant.GetJointActuatorByName("crank_motor").index()).joint().name() == "crank"
    assert plant.CalcTotalMass(context) == pytest.approx(_design_mass(kind), abs=1e-12)
    err = np.abs(_reorder(robot, order, plant.CalcMassMatrix(context)) - pin_mass).max()
    assert err <= 1e-12, f"Drake's mass matrix differs from Pinocchio's by {err:.3g}"
    gravity_pin = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    tau_g = np.zeros(robot.nv)
    tau_g[[robot.idx_v[n] for n in order]] = plant.CalcGravityGeneralizedForces(context)
    # Drake's tau_g is on the right-hand side of M vdot + C v = tau_g + tau, Pinocchio's g on the left.
    err = np.abs(tau_g + gravity_pin).max()
    assert err <= 1e-12, f"Drake's gravity forces differ from Pinocchio's by {err:.3g}"


def _drake_point_rows(plant, context, link: str, point, order: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """World x, z rows of a body point's velocity Jacobian (Pinocchio v order) and bias acceleration."""
    from pydrake.multibody.tree import JacobianWrtVariable

    frame, world = plant.GetFrameByName(link), plant.world_frame()
    p = np.asarray(point, float).reshape(3, 1)
    jac = plant.CalcJacobianTranslationalVelocity(context, JacobianWrtVariable.kV, frame, p, world, world)
    bias = plant.CalcBiasTranslationalAcceleration(context, JacobianWrtVariable.kV, frame, p, world, world)
    return jac[[0, 2]], np.asarray(bias).ravel()[[0, 2]]


@pytest.mark.parametrize(("q", "qd"), [((2.0, -1.6), (-6.28, -1.5)), ((1.0, -1.4), (3.0, 0.5))])
def test_drake_constrained_dynamics_reproduce_biped_pin_dynamics(q, qd):
    # Single support from Drake's own M, C v, tau_g and closure/contact Jacobians (x, z rows: the
    # y rows vanish, every axis is along y): [M J^T; J 0] [vdot; -lambda] = [tau_g - C v; -Jdot v].
    walker = paper_walker()
    dyn = reduced_dynamics(walker, q, qd, "right")
    robot = robot_build.load_robot_model(*_paths("biped"))
    sidecar = json.loads(_paths("biped")[1].read_text(encoding="utf-8"))
    plant, context = _drake("biped")
    values = M.joint_values(robot, dyn.q_full)
    rates = {name: float(dyn.v_full[robot.idx_v[name]]) for name in robot.idx_v}
    order = _drake_set(plant, context, values, rates)
    perm = [order.index(name) for name in sorted(robot.idx_v, key=robot.idx_v.get)]  # Pinocchio order -> Drake's

    def rows(link: str, point) -> tuple[np.ndarray, np.ndarray]:
        jac, bias = _drake_point_rows(plant, context, link, point, order)
        return jac[:, perm], bias

    jacobians, biases = [], []
    for c in sidecar["closures"]:
        (j1, b1), (j2, b2) = rows(c["link1"], c["point1"]), rows(c["link2"], c["point2"])
        jacobians.append(j1 - j2)
        biases.append(b1 - b2)
    foot = sidecar["feet"]["right"]
    j_foot, b_foot = rows(foot["link"], foot["point"])
    jac, bias = np.vstack([*jacobians, j_foot]), np.concatenate([*biases, b_foot])
    mass = plant.CalcMassMatrix(context)[np.ix_(perm, perm)]
    rhs = (plant.CalcGravityGeneralizedForces(context) - plant.CalcBiasTerm(context))[perm]
    nv, nc = robot.nv, jac.shape[0]
    kkt = np.block([[mass, jac.T], [jac, np.zeros((nc, nc))]])
    vdot = np.linalg.solve(kkt, np.concatenate([rhs, -bias]))[:nv]
    expected = dyn.tangent @ dyn.acceleration(0.0) + dyn.gamma
    err = np.abs(vdot - expected).max()
    assert err <= 1e-10 * max(1.0, np.abs(expected).max()), f"Drake's constrained vdot differs by {err:.3g}"


# --------------------------------------------------------------------------- MuJoCo's URDF import


def mujoco_check(kind: str, folder: Path = COMMITTED) -> None:
    """MuJoCo imports the URDF; its mass and mass matrix are Pinocchio's within what its bounds add."""
    urdf_path, _ = _paths(kind, folder)
    model = mujoco.MjModel.from_xml_path(str(urdf_path))
    robot, q, pin_mass = _pinocchio(kind, folder)
    mass = float(model.body_subtreemass[0])  # the leg's fixed body is fused into the world
    assert abs(mass - _moving_mass(kind)) <= MASSLESS_LINKS * MUJOCO_BOUND_MASS, f"MuJoCo mass {mass}"
    data = mujoco.MjData(model)
    values = M.joint_values(robot, q)
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, k) for k in range(model.njnt)]
    assert set(names) == set(robot.idx_v), "MuJoCo and Pinocchio see different joints"
    for k, name in enumerate(names):
        data.qpos[model.jnt_qposadr[k]] = values[name]
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    by_dof = sorted(names, key=lambda n: model.jnt_dofadr[names.index(n)])
    err = np.abs(_reorder(robot, by_dof, full) - pin_mass).max()
    assert err <= MUJOCO_TOL, f"MuJoCo's mass matrix differs from Pinocchio's by {err:.3g} > {MUJOCO_TOL:.3g}"


@pytest.mark.parametrize("kind", ["biped", "leg"])
def test_mujoco_urdf_import_matches_pinocchio_within_its_mass_bounds(kind):
    mujoco_check(kind)


def test_mujoco_urdf_import_keeps_the_foot_spheres():
    model = mujoco.MjModel.from_xml_path(str(_paths("biped")[0]))
    spheres = [k for k in range(model.ngeom) if model.geom_type[k] == mujoco.mjtGeom.mjGEOM_SPHERE]
    assert len(spheres) == 2 and np.allclose(model.geom_size[spheres, 0], 0.012, atol=1e-15)


# --------------------------------------------------------------------------- urchin, yourdfpy


def urdf_library_masses(kind: str, folder: Path = COMMITTED) -> dict[str, Any]:
    urdf_path, _ = _paths(kind, folder)
    loaded = urchin.URDF.load(str(urdf_path))
    masses = {"urchin": sum(link.inertial.mass for link in loaded.links)}
    robot = yourdfpy.URDF.load(str(urdf_path))
    masses["yourdfpy"] = sum(link.inertial.mass for link in robot.robot.links if link.inertial is not None)
    masses["urchin transmitted joints"] = [j.name for t in loaded.transmissions for j in t.joints]
    return masses


@pytest.mark.parametrize("kind", ["biped", "leg"])
def test_urchin_and_yourdfpy_see_the_design_mass(kind):
    masses = urdf_library_masses(kind)
    assert masses["urchin"] == pytest.approx(_design_mass(kind), abs=1e-12)
    assert masses["yourdfpy"] == pytest.approx(_design_mass(kind), abs=1e-12)
    assert masses["urchin transmitted joints"] == ["crank"]


def test_every_consumer_sees_the_papers_mass():
    assert abs(_design_mass("biped") - PAPER_MASS) <= 0.0015, "the design's 6.276 kg vs the paper's 6.275 kg"


# --------------------------------------------------------------------------- the checks fail on broken files


def test_a_dropped_inertial_is_detected(tmp_path, capfd):
    # Without its explicit zero <inertial>, PyBullet (with a warning) and urchin give the foot 1 kg.
    folder = _broken_copy(tmp_path, r'(?<=<link name="left_foot">\n)    <inertial>.*?</inertial>\n')
    with pytest.raises(AssertionError, match="PyBullet warns"):
        pybullet_check("biped", folder, capfd)
    assert urdf_library_masses("biped", folder)["urchin"] == pytest.approx(_design_mass("biped") + 1.0)


def test_a_dropped_real_inertial_is_detected_by_every_tool(tmp_path, capfd):
    folder = _broken_copy(tmp_path, r'(?<=<link name="right_tibia">\n)    <inertial>.*?</inertial>\n')
    with pytest.raises(AssertionError):
        pybullet_check("biped", folder, capfd)
    with pytest.raises(AssertionError, match="MuJoCo mass"):
        mujoco_check("biped", folder)
    assert urdf_library_masses("biped", folder)["yourdfpy"] < _design_mass("biped") - 0.1


def test_without_the_mujoco_bounds_mujoco_rejects_the_biped(tmp_path):
    folder = _broken_copy(tmp_path, r"  <mujoco>.*?</mujoco>\n")
    with pytest.raises(ValueError, match="mjMINVAL"):
        mujoco_check("biped", folder)


def test_without_the_transmission_drake_has_no_actuator(tmp_path):
    folder = _broken_copy(tmp_path, r"  <transmission.*?</transmission>\n")
    plant, _ = _drake("biped", folder)
    assert plant.num_actuators() == 0


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("mass", "inertia", "message"),
    [
        # A mass below MuJoCo's 1e-9 kg bound is refused earlier, by the design's accepted range
        # (biped_pin.ranges.MASS, tests/test_bad_input.py); a zero inertia is inside its range.
        (0.1, 0.0, r"'right_tibia': I_yy = 0 kg m\^2 is not above MuJoCo's bound 1e-12 kg m\^2"),
    ],
)
def test_a_link_mujoco_would_change_is_refused_before_anything_is_written(tmp_path, mass, inertia, message):
    design = paper_design()
    parts = design.leg_inertials()
    bad = design.replace(inertials=dataclasses.replace(parts, tibia=LinkInertial(mass, parts.tibia.com, inertia)))
    with pytest.raises(UrdfExportError, match=message):
        write_model_files(bad, tmp_path / "out")
    assert not (tmp_path / "out").exists(), "nothing may be written"
    # Why: MuJoCo's URDF import would silently lift that link to its bounds (a different robot).
    model = mujoco.MjModel.from_xml_string(biped_urdf(bad))
    body = model.body("right_tibia").id
    lifted = model.body_mass[body] != mass or model.body_inertia[body][1] != inertia
    assert lifted, "MuJoCo kept the link as designed; the bound check would be pointless"
