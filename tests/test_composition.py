"""Biped composition: double support, step length, swing clearance, swing-leg Jacobians."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biped_pin.errors import BipedPinError
from biped_pin.mechanism.composition import (
    biped_kinematics,
    crank_angles_for_step_length,
    design_double_support,
    double_support,
    step_length,
    swing_clearance,
)
from biped_pin.mechanism.design import paper_geometry
from biped_pin.mechanism.kinematics import POINT_NAMES, leg_kinematics

PAPER_STEP = 0.49 / 2.0  # [m]: 0.49 m/s at 2 steps/s (paper, Sec. IV-B)


def test_paper_step_length_is_reachable_in_level_double_support():
    g = paper_geometry()
    support = design_double_support(g, PAPER_STEP)
    assert support.step_length == pytest.approx(PAPER_STEP, abs=1e-12)
    assert support.hip_height == pytest.approx(0.46, abs=0.01)  # the paper's reading (docs/paper-reading.md)
    # Both feet on the ground, swing foot ahead, through the full-biped kinematics.
    kin = biped_kinematics(g, support.crank_angle_minus, support.theta_minus)
    assert kin.swing_foot == pytest.approx([PAPER_STEP, 0.0], abs=1e-12)
    assert kin.stance.points["B"][1] == pytest.approx(support.hip_height, abs=1e-12)
    assert kin.swing_angles["femur"] == pytest.approx(support.theta_plus, abs=1e-12)
    # Forward walking: the stance femur sweeps from ahead to behind (theta decreases).
    assert support.theta_plus > support.theta_minus


def test_relabelled_start_of_step_is_the_same_pose():
    """After relabeling, (q_i^+, theta^+) puts the old stance foot one step behind."""
    g = paper_geometry()
    support = design_double_support(g, PAPER_STEP)
    before = biped_kinematics(g, support.crank_angle_minus, support.theta_minus)
    after = biped_kinematics(g, support.crank_angle_plus, support.theta_plus, stance_foot=before.swing_foot)
    for name in POINT_NAMES:
        assert after.swing_points[name] == pytest.approx(before.stance.points[name], abs=1e-12), name
        assert after.stance.points[name] == pytest.approx(before.swing_points[name], abs=1e-12), name


def test_swing_foot_clears_the_ground_over_the_design_step():
    g = paper_geometry()
    clearance = swing_clearance(g, design_double_support(g, PAPER_STEP))
    assert clearance.clears
    assert clearance.height[0] == pytest.approx(0.0, abs=1e-12)
    assert clearance.height[-1] == pytest.approx(0.0, abs=1e-12)
    assert clearance.height.max() > 0.02  # [m] a few centimetres of lift


def test_crank_angles_for_step_length_solve_the_length():
    g = paper_geometry()
    solutions = crank_angles_for_step_length(g, PAPER_STEP)
    assert len(solutions) == 2
    for s in solutions:
        assert float(step_length(g, s.crank_angle_minus)) == pytest.approx(PAPER_STEP, abs=1e-12)
        assert s.is_upright


def test_unreachable_step_length_says_the_reachable_range():
    with pytest.raises(BipedPinError, match="reaches"):
        crank_angles_for_step_length(paper_geometry(), 0.5)
    with pytest.raises(BipedPinError, match="positive"):
        crank_angles_for_step_length(paper_geometry(), -0.1)


def test_double_support_levels_the_feet_at_any_crank_angle():
    g = paper_geometry()
    for q in np.linspace(0.0, 2 * np.pi, 17):
        ds = double_support(g, float(q))
        kin = biped_kinematics(g, ds.crank_angle_minus, ds.theta_minus)
        assert kin.swing_foot[1] == pytest.approx(0.0, abs=1e-12)
        assert kin.swing_foot[0] == pytest.approx(ds.step_length, abs=1e-12)


@pytest.mark.parametrize("q_i,q_m", [(1.0, -1.5), (2.5, -1.8), (-0.7, -1.2)])
def test_swing_leg_jacobians_match_finite_differences(q_i, q_m):
    g = paper_geometry()
    h = 1e-6
    kin = biped_kinematics(g, q_i, q_m)
    for j in range(2):
        dq = np.zeros(2)
        dq[j] = h
        plus = biped_kinematics(g, q_i + dq[0], q_m + dq[1])
        minus = biped_kinematics(g, q_i - dq[0], q_m - dq[1])
        for name in POINT_NAMES:
            fd = (plus.swing_points[name] - minus.swing_points[name]) / (2 * h)
            err = np.abs(fd - kin.swing_point_jacobians[name][:, j]).max()
            assert err <= 1e-8, f"swing {name}, column {j}, (q_i, q_m) = ({q_i}, {q_m}): {err:.2e}"


def test_swing_leg_is_the_same_mechanism_half_a_turn_later():
    g = paper_geometry()
    q_i, q_m = 0.8, -1.5
    kin = biped_kinematics(g, q_i, q_m)
    body = leg_kinematics(g, q_i + math.pi)
    # Shape of the swing leg (distances) equals the body-frame leg at q_i + pi.
    for a, b in [("O", "P"), ("B", "P"), ("C", "F")]:
        d_world = np.linalg.norm(kin.swing_points[b] - kin.swing_points[a])
        d_body = np.linalg.norm(body.points[b] - body.points[a])
        assert d_world == pytest.approx(d_body, abs=1e-14)
    # The body is shared: both legs' O and B coincide.
    assert kin.swing_points["O"] == pytest.approx(kin.stance.points["O"], abs=1e-15)
    assert kin.swing_points["B"] == pytest.approx(kin.stance.points["B"], abs=1e-15)
