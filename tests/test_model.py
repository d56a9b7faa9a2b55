"""Pinocchio model: loop closures, agreement with the analytical kinematics, tangent map, projection.

Tolerances: closures 1e-10 m, point positions 1e-12 m, J S 1e-9, finite differences 1e-6.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from biped_pin import model as M
from biped_pin.composition import biped_kinematics
from biped_pin.design import paper_design
from biped_pin.errors import ModelFileError, ProjectionError
from biped_pin.urdf import LEG_Y_OFFSET, write_model_files

REPO = Path(__file__).resolve().parent.parent
CRANK_ANGLES = np.linspace(0.0, 2.0 * math.pi, 360, endpoint=False)
FEMUR_ANGLES = (-1.9, -1.5, -1.1)


@pytest.fixture(scope="module")
def committed() -> M.RobotModel:
    return M.load_robot_model(REPO / "urdf" / "paper_biped.urdf", REPO / "urdf" / "paper_biped.closures.json")


@pytest.fixture(scope="module")
def fresh(tmp_path_factory) -> M.RobotModel:
    out = tmp_path_factory.mktemp("model")
    paths = write_model_files(paper_design(), out)
    return M.load_robot_model(paths["urdf"], paths["closures"])


@pytest.fixture(scope="module")
def biped() -> M.RobotModel:
    return M.build_robot_model()


@pytest.fixture(scope="module")
def leg() -> M.RobotModel:
    return M.build_robot_model(kind="leg")


def _with_stance(robot: M.RobotModel, stance: str, q_i: float, q_m: float) -> list[pin.RigidConstraintModel]:
    q = M.assemble_configuration(robot, q_i, q_m, stance=stance)
    foot = M.frame_positions_world(robot, q, [f"{stance}_foot"])[f"{stance}_foot"]
    return [*robot.constraint_models, M.stance_contact_model(robot, stance, (foot[0], foot[2]))]


@pytest.mark.parametrize("source", ["committed", "fresh"])
def test_loops_close_over_the_crank_turn(source, request):
    robot = request.getfixturevalue(source)
    for q_m in FEMUR_ANGLES:
        configurations = M.assemble_configuration(robot, CRANK_ANGLES, q_m)
        assert configurations.shape == (CRANK_ANGLES.size, robot.nq)
        for q_i, q in zip(CRANK_ANGLES, configurations, strict=True):
            residuals = M.closure_residuals(robot, q)
            worst = max(residuals, key=residuals.__getitem__)
            assert residuals[worst] <= 1e-10, (
                f"{source}: {worst} residual {residuals[worst]:.3g} m at q_i={q_i}, q_m={q_m}"
            )


def test_leg_model_loops_close(leg):
    for q_i, q in zip(CRANK_ANGLES, M.assemble_leg_configuration(leg, CRANK_ANGLES), strict=True):
        residuals = M.closure_residuals(leg, q)
        assert max(residuals.values()) <= 1e-10, f"leg model at q_i={q_i}: {residuals}"


_FRAMES = {  # analytical point -> Pinocchio frame of each leg
    "B": "{leg}_hip",
    "C": "{leg}_femur_coupler",
    "E": "{leg}_tibia_coupler",
    "K": "{leg}_knee",
    "D": "{leg}_femur_D",
    "F": "{leg}_tibia_F",
    "P": "{leg}_foot",
}


@pytest.mark.parametrize("stance", ["right", "left"])
def test_frames_match_analytical_points(biped, stance):
    swing = "left" if stance == "right" else "right"
    frames = ["body"] + [f.format(leg=leg) for leg in ("right", "left") for f in _FRAMES.values()]
    frames += [f"{leg}_femur_coupler_D" for leg in ("right", "left")] + [
        f"{leg}_tibia_coupler_F" for leg in ("right", "left")
    ]
    for q_m in FEMUR_ANGLES:
        for q_i in CRANK_ANGLES[::5]:
            kin = biped_kinematics(biped.geometry, q_i, q_m, (0.3, 0.0))
            q = M.assemble_configuration(biped, float(q_i), q_m, stance=stance, stance_foot=(0.3, 0.0))
            world = M.frame_positions_world(biped, q, frames)
            where = f"stance={stance}, q_i={q_i:.4f}, q_m={q_m}"
            assert np.abs(world["body"][[0, 2]] - kin.stance.points["O"]).max() <= 1e-12, f"O at {where}"
            for leg, points in ((stance, kin.stance.points), (swing, kin.swing_points)):
                for point, frame in _FRAMES.items():
                    p = world[frame.format(leg=leg)]
                    err = np.abs(p[[0, 2]] - points[point]).max()
                    assert err <= 1e-12, f"{leg} {point} ({frame.format(leg=leg)}) off by {err:.3g} m at {where}"
                    assert p[1] == pytest.approx(LEG_Y_OFFSET[leg], abs=1e-15)
                for frame, point in ((f"{leg}_femur_coupler_D", "D"), (f"{leg}_tibia_coupler_F", "F")):
                    assert np.abs(world[frame][[0, 2]] - points[point]).max() <= 1e-12, f"{frame} at {where}"


@pytest.mark.parametrize("stance", ["right", "left"])
def test_tangent_map_spans_constraint_null_space(biped, stance):
    for q_m in FEMUR_ANGLES:
        for q_i in CRANK_ANGLES[::15]:
            constraints = _with_stance(biped, stance, float(q_i), q_m)
            q = M.assemble_configuration(biped, float(q_i), q_m, stance=stance)
            s = M.configuration_jacobian(biped, float(q_i), q_m, stance=stance)
            assert s.shape == (biped.nv, 2)
            where = f"stance={stance}, q_i={q_i:.4f}, q_m={q_m}"
            # Pinocchio's own constraint Jacobian (LOCAL, needs the constraint datas updated by calc).
            models = pin.StdVec_RigidConstraintModel(constraints)
            datas = pin.StdVec_RigidConstraintData([c.createData() for c in constraints])
            data = biped.model.createData()
            pin.initConstraintDynamics(biped.model, data, models, datas)
            pin.computeJointJacobians(biped.model, data, q)
            for cm, cd in zip(models, datas, strict=True):
                cm.calc(biped.model, data, cd)
            jac = pin.getConstraintsJacobian(biped.model, data, models, datas)
            assert np.abs(jac @ s).max() <= 1e-9, f"J S != 0 at {where}"
            assert np.abs(M.constraint_jacobian(biped, q, constraints) @ s).max() <= 1e-9, f"world J S at {where}"
            assert np.linalg.matrix_rank(s) == 2
            assert np.linalg.matrix_rank(jac, tol=1e-9) == biped.nv - 2, f"mobility must be 2 at {where}"


@pytest.mark.parametrize("stance", ["right", "left"])
def test_tangent_map_matches_finite_differences(biped, stance):
    h = 1e-6
    for q_i, q_m in ((0.3, -1.5), (2.5573, -1.8447), (-2.0, -1.2), (4.0, -1.0)):
        s = M.configuration_jacobian(biped, q_i, q_m, stance=stance)
        for k, (di, dm) in enumerate(((h, 0.0), (0.0, h))):
            plus = M.assemble_configuration(biped, q_i + di, q_m + dm, stance=stance)
            minus = M.assemble_configuration(biped, q_i - di, q_m - dm, stance=stance)
            fd = pin.difference(biped.model, minus, plus) / (2.0 * h)
            err = np.abs(fd - s[:, k]).max()
            assert err <= 1e-6, f"column {k} off by {err:.3g} at stance={stance}, q_i={q_i}, q_m={q_m}"


def test_vectorised_assembly_matches_scalar(biped):
    q_i, q_m = np.array([0.1, 1.0, 4.0]), np.array([-1.6, -1.4, -1.2])
    many = M.assemble_configuration(biped, q_i, q_m, stance="left")
    tangents = M.configuration_jacobian(biped, q_i, q_m, stance="left")
    assert tangents.shape == (3, biped.nv, 2)
    # Vectorised and scalar numpy calls may take different SIMD kernels (a few ulps apart): 1e-13.
    for k in range(3):
        single_q = M.assemble_configuration(biped, q_i[k], q_m[k], stance="left")
        single_s = M.configuration_jacobian(biped, q_i[k], q_m[k], stance="left")
        assert np.abs(many[k] - single_q).max() <= 1e-13
        assert np.abs(tangents[k] - single_s).max() <= 1e-13


def test_leg_tangent_map(leg):
    h = 1e-6
    for q_i in CRANK_ANGLES[::30]:
        q = M.assemble_leg_configuration(leg, float(q_i))
        s = M.configuration_jacobian(leg, float(q_i))
        assert s.shape == (leg.nv, 1)
        assert np.abs(M.constraint_jacobian(leg, q) @ s).max() <= 1e-9, f"J S at q_i={q_i}"
        fd = pin.difference(
            leg.model, M.assemble_leg_configuration(leg, q_i - h), M.assemble_leg_configuration(leg, q_i + h)
        )
        assert np.abs(fd / (2 * h) - s[:, 0]).max() <= 1e-6, f"finite differences at q_i={q_i}"


def test_reference_configuration(committed, biped):
    ref = biped.reference
    assert ref.step_length == pytest.approx(0.245, abs=1e-12)
    q = M.assemble_configuration(biped, ref.q_i, ref.q_m)
    assert np.abs(pin.difference(biped.model, q, ref.q)).max() <= 1e-12
    # The committed sidecar may come from another CPU (numpy SIMD kernels differ by ulps): 1e-12.
    assert np.abs(pin.difference(biped.model, committed.reference.q, ref.q)).max() <= 1e-12
    feet = M.frame_positions_world(biped, ref.q, ["right_foot", "left_foot"])
    assert abs(feet["right_foot"][0]) < 1e-12 and abs(feet["right_foot"][2]) < 1e-12
    assert abs(feet["left_foot"][2]) < 1e-12 and feet["left_foot"][0] > 0.0


def test_robot_model_contents(biped):
    assert (biped.nq, biped.nv) == (17, 12)
    assert biped.actuated_joint == "crank" and biped.design is not None
    assert len(biped.constraint_models) == 4 and biped.visual_model.ngeoms > 0
    for cm, closure in zip(biped.constraint_models, biped.closures, strict=True):
        assert cm.type == pin.ContactType.CONTACT_3D and cm.reference_frame == pin.ReferenceFrame.LOCAL
        assert cm.name == closure.name
    assert set(biped.foot_frame_ids) == {"right", "left"}


def _write_sidecar(tmp_path: Path, edit) -> tuple[Path, Path]:
    urdf_path = REPO / "urdf" / "paper_biped.urdf"
    sidecar = json.loads((REPO / "urdf" / "paper_biped.closures.json").read_text())
    edit(sidecar)
    path = tmp_path / "edited.closures.json"
    path.write_text(json.dumps(sidecar))
    return urdf_path, path


def test_sidecar_naming_a_missing_link_is_rejected(tmp_path):
    def edit(s):
        s["closures"][1]["link2"] = "right_shin"

    with pytest.raises(ModelFileError, match=r"right_shin.*paper_biped\.urdf.*[Rr]egenerate"):
        M.load_robot_model(*_write_sidecar(tmp_path, edit))


@pytest.mark.parametrize(
    "key, value",
    [("frame1", "nowhere_D"), ("feet", {"right": {"link": "right_tibia", "point": [0.248, 0, 0], "frame": "toe"}})],
)
def test_sidecar_naming_missing_frames_is_rejected(tmp_path, key, value):
    def edit(s):
        if key == "feet":
            s["feet"] = value
        else:
            s["closures"][0][key] = value

    with pytest.raises(ModelFileError, match="does not exist"):
        M.load_robot_model(*_write_sidecar(tmp_path, edit))


def test_sidecar_whose_reference_does_not_close_is_rejected(tmp_path):
    def edit(s):
        s["reference_configuration"]["joints"]["left_hip"] += 0.01

    with pytest.raises(ModelFileError, match=r"left_(femur|tibia)_closure"):
        M.load_robot_model(*_write_sidecar(tmp_path, edit))


def test_projection_converges_from_a_perturbed_configuration(biped):
    rng = np.random.default_rng(7)
    for q_i, q_m in ((0.3, -1.5), (2.0, -1.2)):
        q = M.assemble_configuration(biped, q_i, q_m)
        q0 = pin.integrate(biped.model, q, 0.05 * rng.standard_normal(biped.nv))
        assert max(M.closure_residuals(biped, q0).values()) > 1e-3
        projected = M.project_configuration(biped, q0)
        assert max(M.closure_residuals(biped, projected).values()) <= 1e-10, f"closures after projection at q_i={q_i}"
        constraints = _with_stance(biped, "right", q_i, q_m)
        projected = M.project_configuration(biped, q0, constraints)
        assert np.abs(M.constraint_residual(biped, projected, constraints)).max() <= 1e-10


def test_projection_reports_failure(biped):
    q = M.assemble_configuration(biped, 0.3, -1.5)
    q0 = pin.integrate(biped.model, q, np.full(biped.nv, 0.02))
    with pytest.raises(ProjectionError, match="residual"):
        M.project_configuration(biped, q0, max_iter=0)
    unreachable = [
        *biped.constraint_models,
        M.stance_contact_model(biped, "right", (0.0, 0.0)),
        M.stance_contact_model(biped, "left", (2.0, 0.0)),
    ]
    with pytest.raises(ProjectionError, match="did not converge"):
        M.project_configuration(biped, q0, unreachable)
