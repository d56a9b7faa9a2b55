"""The generic walker layer: any URDF + closures + feet + (q_i, q_m), Newton fallback, singularity."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from biped_pin.dynamics.impact import impact_map
from biped_pin.dynamics.reduced import reduced_dynamics
from biped_pin.errors import ModelFileError, ProjectionError, SingularConfigurationError
from biped_pin.model.compass_gait import compass_gait_urdf, compass_gait_walker
from biped_pin.model.robot import configuration_jacobian
from biped_pin.model.robot_build import build_robot_model
from biped_pin.model.walker import CoordinateMap, project_to_coordinates, tangent_map
from biped_pin.model.walker_build import build_walker, paper_walker, walker_from_files

URDF_DIR = Path(__file__).resolve().parent.parent / "urdf"


@pytest.fixture(scope="module")
def paper():
    return paper_walker()


def _generic_paper(paper):
    """The paper biped rebuilt through the generic entry point, without its analytical map."""
    text = (URDF_DIR / "paper_biped.urdf").read_text()
    closures = [(f"{leg}_femur_coupler_D", f"{leg}_femur_D") for leg in ("right", "left")]
    closures += [(f"{leg}_tibia_coupler_F", f"{leg}_tibia_F") for leg in ("right", "left")]
    return build_walker(
        text,
        feet={"right": "right_foot", "left": "left_foot"},
        coordinates=dict(paper.coordinates),
        reference_q=paper.reference_q,
        actuated_joint="crank",
        closures=closures,
        name="generic_paper",
    )


def test_tangent_map_equals_the_analytical_configuration_jacobian(paper):
    robot = build_robot_model()
    for q_i, q_m, stance in [(0.3, -1.5, "right"), (2.0, -1.9, "left"), (-2.4, -1.2, "right")]:
        q = paper.configuration(q_i, q_m, stance)
        s, _, _ = tangent_map(paper, q, np.zeros(2), stance)
        expected = configuration_jacobian(robot, q_i, q_m, stance=stance)
        assert np.abs(s - expected).max() <= 1e-12, f"(q_i, q_m) = ({q_i}, {q_m}), {stance}"


def test_gamma_is_the_time_derivative_of_s_along_qd(paper):
    robot = build_robot_model()
    q_i, q_m, qd = 1.1, -1.6, np.array([-5.0, -1.2])
    _, _, gamma = tangent_map(paper, paper.configuration(q_i, q_m, "right"), qd, "right")
    h = 1e-6
    plus = configuration_jacobian(robot, q_i + h * qd[0], q_m + h * qd[1])
    minus = configuration_jacobian(robot, q_i - h * qd[0], q_m - h * qd[1])
    fd = (plus - minus) / (2 * h) @ qd
    assert np.abs(fd - gamma).max() <= 1e-7 * np.abs(gamma).max()


def test_generic_urdf_walker_with_newton_assembly_matches_the_analytical_one(paper):
    generic = _generic_paper(paper)
    for q, stance in [((2.0, -1.6), "right"), ((-0.6, -1.1), "left")]:
        a = reduced_dynamics(paper, q, (-6.0, -1.0), stance)
        b = reduced_dynamics(generic, q, (-6.0, -1.0), stance)
        assert np.abs(a.mass_matrix - b.mass_matrix).max() <= 1e-10, f"{q}, {stance}"
        assert np.abs(a.coriolis - b.coriolis).max() <= 1e-9
        assert np.abs(a.gravity - b.gravity).max() <= 1e-9
    ia = impact_map(paper, (2.5573, -1.8447), (-6.0, -1.5), "right")
    ib = impact_map(generic, (2.5573, -1.8447), (-6.0, -1.5), "right")
    assert np.abs(ia.qd_after - ib.qd_after).max() <= 1e-9


def test_generic_compass_gait_with_newton_matches_its_analytical_walker():
    analytic = compass_gait_walker()
    generic = build_walker(
        compass_gait_urdf(),
        feet={"a": "leg_a_foot", "b": "leg_b_foot"},
        coordinates=dict(analytic.coordinates),
        reference_q=analytic.reference_q,
        actuated_joint="hip",
        name="generic_compass",
    )
    for stance in ("a", "b"):
        a = reduced_dynamics(analytic, (0.5, -1.8), (1.0, -0.7), stance)
        b = reduced_dynamics(generic, (0.5, -1.8), (1.0, -0.7), stance)
        assert np.abs(a.mass_matrix - b.mass_matrix).max() <= 1e-10
        assert np.abs(a.coriolis + a.gravity - b.coriolis - b.gravity).max() <= 1e-9


def test_walker_from_exported_files(paper):
    loaded = walker_from_files(URDF_DIR / "paper_biped.urdf", URDF_DIR / "paper_biped.closures.json")
    a = reduced_dynamics(paper, (1.0, -1.5), (-3.0, 0.5))
    b = reduced_dynamics(loaded, (1.0, -1.5), (-3.0, 0.5))
    assert np.abs(a.mass_matrix - b.mass_matrix).max() <= 1e-14


def test_missing_frame_names_the_frame(paper):
    with pytest.raises(ModelFileError, match="right_heel"):
        build_walker(
            (URDF_DIR / "paper_biped.urdf").read_text(),
            feet={"right": "right_heel", "left": "left_foot"},
            coordinates=dict(paper.coordinates),
            reference_q=paper.reference_q,
            actuated_joint="crank",
        )


def test_rank_deficient_coordinates_raise_singular_configuration(paper):
    """A q_m read off a link whose pitch never changes leaves [J_c; P] singular."""
    bad = dict(paper.coordinates)
    bad["right"] = dataclasses.replace(bad["right"], stance_link="base_x_link")
    broken = dataclasses.replace(paper, coordinates=bad)
    with pytest.raises(SingularConfigurationError, match="rank deficient"):
        tangent_map(broken, paper.reference_q, np.zeros(2), "right")


def test_unreachable_newton_assembly_raises_projection_error():
    walker = compass_gait_walker()
    with pytest.raises(ProjectionError, match="could not assemble"):
        project_to_coordinates(walker, 0.4, -1.8, "a", max_iter=0)


def test_coordinate_maps_are_named_and_symmetric(paper):
    assert isinstance(paper.coordinates["right"], CoordinateMap)
    assert paper.other("right") == "left" and paper.other("left") == "right"
