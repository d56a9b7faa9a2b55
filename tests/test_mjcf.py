"""MJCF export: MuJoCo and Pinocchio's MJCF reader load the closed chains, and MuJoCo's motion
agrees with biped_pin's reduced dynamics.

MuJoCo comes from PyPI (the ``test`` extra). In CI (``CI=true``) a missing ``mujoco`` fails the
tests instead of skipping them, so the check cannot silently disappear.
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from biped_pin.dynamics.reduced import reduced_dynamics
from biped_pin.errors import MjcfError, OutputExistsError
from biped_pin.mechanism.design import paper_design
from biped_pin.mechanism.inertia import LinkInertial
from biped_pin.model.mjcf import EQUALITY_SOLIMP, EQUALITY_SOLREF, SIM_TIMESTEP, biped_mjcf, mjcf_from_model, write_mjcf
from biped_pin.model.robot import configuration_from_joint_values, configuration_jacobian
from biped_pin.model.robot_build import build_robot_model
from biped_pin.model.sidecar import biped_closures
from biped_pin.model.urdf import biped_urdf
from biped_pin.model.walker_build import paper_walker
from biped_pin.output import was_generated


def _mujoco():
    # mujoco is part of the 'test' extra: a missing package is a failure, as in test_interop.py.
    import mujoco

    return mujoco


@pytest.fixture(scope="module")
def robot():
    return build_robot_model()


@pytest.fixture(scope="module")
def mjcf_text():
    return biped_mjcf()


def _joint_offsets(robot, rng) -> dict[str, float]:
    return {name: float(rng.uniform(-0.3, 0.3)) for name in robot.joint_ids}


def test_mujoco_loads_with_the_design_mass_and_the_urdf_inertials(robot, mjcf_text):
    mujoco = _mujoco()
    m = mujoco.MjModel.from_xml_string(mjcf_text)
    design = paper_design()
    assert m.nq == m.nv == 12 and m.neq == 4 and m.nu == 1
    assert mujoco.mj_getTotalmass(m) == pytest.approx(design.total_mass(), rel=1e-12)
    # Every moving URDF link is the only body on its joint, so pin's joint inertia is the link's.
    for jid, name in enumerate(robot.model.names):
        if jid == 0 or name.startswith("base_") and name != "base_pitch":
            continue
        body = m.joint(name).bodyid[0]
        inertia = robot.model.inertias[jid]
        assert m.body_mass[body] == pytest.approx(inertia.mass, rel=1e-14), name
        np.testing.assert_allclose(m.body_ipos[body], inertia.lever, atol=1e-15, err_msg=name)
        np.testing.assert_allclose(m.body_inertia[body], np.diag(inertia.inertia), rtol=1e-14, err_msg=name)


def test_reference_pose_is_assembled_and_kinematics_match_the_urdf(robot, mjcf_text):
    """MJCF qpos = 0 is the sidecar's reference; qpos = joint value - reference value everywhere."""
    mujoco = _mujoco()
    m = mujoco.MjModel.from_xml_string(mjcf_text)
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    for c in robot.closures:
        gap = np.linalg.norm(d.site(c.frame1).xpos - d.site(c.frame2).xpos)
        assert gap < 1e-12, f"{c.name} open by {gap:.3g} m at qpos = 0"
    np.testing.assert_allclose(d.site("right_foot").xpos[[0, 2]], 0.0, atol=1e-14)
    np.testing.assert_allclose(d.site("left_foot").xpos[[0, 2]], (robot.reference.step_length, 0.0), atol=1e-12)

    rng = np.random.default_rng(7)
    data = robot.model.createData()
    for trial in range(5):
        offsets = _joint_offsets(robot, rng)
        for name, dq in offsets.items():
            d.qpos[m.joint(name).qposadr[0]] = dq
        mujoco.mj_kinematics(m, d)
        q = configuration_from_joint_values(robot, {n: robot.reference.joints[n] + dq for n, dq in offsets.items()})
        pin.framesForwardKinematics(robot.model, data, q)
        for frame in (
            [c.frame1 for c in robot.closures] + [c.frame2 for c in robot.closures] + ["right_foot", "left_foot"]
        ):
            np.testing.assert_allclose(
                d.site(frame).xpos,
                data.oMf[robot.model.getFrameId(frame)].translation,
                atol=1e-13,
                err_msg=f"trial {trial}: site {frame} with joint offsets {offsets}",
            )


def _pinned_model(mujoco, mjcf_text: str):
    """The exported MJCF as shipped (timestep, integrator, solver, solref/solimp untouched), plus the
    user's one addition the file's comment describes: a <connect> pinning the right foot to the world.
    Contacts are switched off at run time (the reduced dynamics has no swing-foot contact)."""
    root = ET.fromstring(mjcf_text)
    foot = next(s for s in root.iter("site") if s.get("name") == "right_foot")
    ET.SubElement(
        root.find("equality"), "connect", {"name": "stance", "body1": "right_tibia", "anchor": foot.get("pos")}
    )
    m = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    return m


def test_the_shipped_simulation_settings_are_the_tested_ones(mjcf_text):
    mujoco = _mujoco()
    m = mujoco.MjModel.from_xml_string(mjcf_text)
    assert m.opt.timestep == SIM_TIMESTEP and m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    np.testing.assert_array_equal(m.eq_solref[:, 0], EQUALITY_SOLREF[0])
    np.testing.assert_array_equal(m.eq_solimp[:, 0], EQUALITY_SOLIMP[0])


@pytest.mark.slow
def test_passive_motion_matches_biped_pin_reduced_dynamics(robot, mjcf_text):
    r"""MuJoCo (closed chains by <connect>, foot pinned) vs eq. (1) integrated by DOP853, u = 0.

    Start: the reference pose (level double support), right foot pinned, (dq_i, dq_m) =
    (-0.8, -0.4) rad/s; 0.25 s of free motion, in which q_i moves ~0.67 rad and q_m ~0.43 rad.
    MuJoCo's qpos maps to (q_i, q_m) by q_i = reference q_i + crank qpos (right stance) and
    q_m = the right femur body's world pitch.

    The MJCF is the exported file as shipped: its timestep (SIM_TIMESTEP = 1e-4 s), RK4, Newton
    solver and equality solref/solimp are not overridden (only the stance pin is added).

    Tolerance 2e-5 rad, and why: MuJoCo's equality constraints are soft (a spring-damper with
    time constant solref[0], here 2 time steps, and impedance solimp = 0.9999), so the loops and
    the pinned foot give a little and the motion deviates in proportion to that compliance.
    Measured with MuJoCo 4.0.1, RK4: max |error| over the run of 6.7e-6 rad (q_i) at dt = 2e-4 s,
    1.7e-6 rad at 1e-4 s and 4.3e-7 rad at 5e-5 s (~dt^2: the compliance, not the integrator,
    dominates; q_m's error is ~20x smaller). MuJoCo's semi-implicit ``implicitfast`` integrator
    is first order and gives 1.2e-3 rad at 1e-4 s, hence RK4 here. At dt = 1e-4 s the tolerance
    leaves a 10x margin for other MuJoCo versions and BLAS round-off; a genuine modelling error
    (a wrong inertia, axis or anchor) shows up at 1e-3..1e-1 rad.
    """
    mujoco = _mujoco()
    duration, tol, gap_tol = 0.25, 2e-5, 1e-8  # measured: 1.7e-6 rad (q_i), loop gap 6e-10 m
    qd0 = np.array([-0.8, -0.4])
    ref = robot.reference
    m = _pinned_model(mujoco, mjcf_text)
    dt = m.opt.timestep
    d = mujoco.MjData(m)
    v = configuration_jacobian(robot, ref.q_i, ref.q_m) @ qd0
    for name, iv in robot.idx_v.items():
        d.qvel[m.joint(name).dofadr[0]] = v[iv]
    femur, crank = m.body("right_femur").id, m.joint("crank").qposadr[0]
    steps = int(round(duration / dt))
    times, mj_q, worst_gap = [], [], 0.0
    for k in range(steps + 1):
        mujoco.mj_kinematics(m, d)
        rot = d.xmat[femur].reshape(3, 3)
        times.append(d.time)
        mj_q.append((ref.q_i + d.qpos[crank], math.atan2(rot[2, 0], rot[0, 0])))
        worst_gap = max(
            worst_gap, *(np.linalg.norm(d.site(c.frame1).xpos - d.site(c.frame2).xpos) for c in robot.closures)
        )
        if k < steps:
            mujoco.mj_step(m, d)

    walker = paper_walker()

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[2:], reduced_dynamics(walker, x[:2], x[2:], "right").acceleration(0.0)])

    sol = solve_ivp(
        rhs, (0.0, duration), [ref.q_i, ref.q_m, *qd0], method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True
    )
    assert sol.success, sol.message
    expected = sol.sol(np.array(times))[:2].T
    error = np.abs(np.array(mj_q) - expected)
    k = int(np.argmax(error.max(axis=1)))
    assert np.ptp(expected[:, 0]) > 0.3, "the test motion should be large compared with the tolerance"
    assert error.max() < tol, (
        f"MuJoCo vs reduced dynamics: max |error| (q_i, q_m) = {error.max(axis=0)} rad > {tol:g}, worst at "
        f"t = {times[k]:.4f} s (MuJoCo {mj_q[k]}, biped_pin {expected[k]})"
    )
    assert worst_gap < gap_tol, f"MuJoCo opened a loop by {worst_gap:.3g} m (> {gap_tol:g} m)"


def test_pinocchio_mjcf_reader_loads_the_closed_chains(tmp_path, robot):
    path = write_mjcf(None, tmp_path / "paper_biped.xml")
    model, point_anchors, frame_anchors = pin.buildModelAndConstraintsFromMJCF(str(path))
    assert model.nq == model.nv == 12
    assert pin.computeTotalMass(model) == pytest.approx(paper_design().total_mass(), rel=1e-12)
    assert len(point_anchors) == len(robot.closures) and len(frame_anchors) == 0
    # Pinocchio's neutral configuration is MJCF qpos = 0, the reference pose: the loops are closed.
    q = pin.neutral(model)
    np.testing.assert_array_equal(q, model.referenceConfigurations["qpos0"])
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    expected = {(c.link1, c.link2): c for c in robot.closures}
    for cm in point_anchors:
        closure = expected.pop((_body_of(model, cm.joint1_id), _body_of(model, cm.joint2_id)))
        p1 = data.oMi[cm.joint1_id].act(cm.joint1_placement.translation)
        p2 = data.oMi[cm.joint2_id].act(cm.joint2_placement.translation)
        assert np.linalg.norm(p1 - p2) < 1e-12, f"{closure.name}: residual {np.linalg.norm(p1 - p2):.3g} m"
        # ... and the second body's point that Pinocchio inferred is the sidecar's cut point.
        np.testing.assert_allclose(cm.joint1_placement.translation, closure.point1, atol=1e-14)
        np.testing.assert_allclose(cm.joint2_placement.translation, closure.point2, atol=1e-14)
    assert not expected, f"closures missing from Pinocchio's MJCF constraints: {sorted(expected)}"
    # The shortcut with geometry gives the same constraints.
    shortcut = pin.buildModelsAndConstraintsFromMJCF(str(path), constraints=True)
    assert len(shortcut[1]["point_anchor_constraint_models"]) == len(robot.closures)


def _body_of(model: pin.Model, joint_id: int) -> str:
    """The MJCF body moved by a joint (the BODY frame whose parent is that joint)."""
    return next(f.name for f in model.frames if f.type == pin.FrameType.BODY and f.parentJoint == joint_id)


def test_write_mjcf_is_stamped_and_never_clobbers_a_user_file(tmp_path):
    path = write_mjcf(None, tmp_path / "robot.xml")
    assert path.read_text().startswith("<!-- generated by biped_pin") and was_generated(path)
    write_mjcf(None, path)  # our own, unedited file: regenerating is fine
    path.write_text(path.read_text() + "<!-- edited -->\n")
    with pytest.raises(OutputExistsError, match="force"):
        write_mjcf(None, path)
    write_mjcf(None, path, force=True)
    assert was_generated(path)
    assert not list(tmp_path.glob(".*.tmp")), "temporary files left behind"


def test_point_mass_link_is_rejected_before_mujoco_sees_it(tmp_path):
    design = paper_design()
    inertials = design.leg_inertials()
    point_mass = dataclasses.replace(inertials, tibia=LinkInertial(inertials.tibia.mass, inertials.tibia.com, 0.0))
    bad = design.replace(inertials=point_mass)
    with pytest.raises(MjcfError, match=r"right_tibia.*I_yy"):
        biped_mjcf(bad)
    with pytest.raises(MjcfError):
        write_mjcf(bad, tmp_path / "bad.xml")
    assert not (tmp_path / "bad.xml").exists()


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("femur_length", 0.252, r"right_tibia_closure' does not meet at the reference pose.*0\.004 m"),
        ("femur_coupler_length", 0.110, r"point1 .* is not the URDF frame 'right_femur_coupler_D'"),
    ],
)
def test_closures_that_do_not_meet_at_the_reference_are_rejected(field, value, message):
    design = paper_design()
    other = design.replace(geometry=dataclasses.replace(design.geometry, **{field: value}))
    with pytest.raises(MjcfError, match=message):
        mjcf_from_model(biped_urdf(design), biped_closures(other))
