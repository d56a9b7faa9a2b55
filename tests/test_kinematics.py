"""Analytical leg kinematics: loop closure, derivatives, the geometric facts of the paper's reading (docs)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from biped_pin.errors import DesignError, LinkageAssemblyError
from biped_pin.mechanism.assembly import GrashofClass, check_assembly, grashof_class, loop_closure_residuals
from biped_pin.mechanism.design import paper_geometry
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.kinematics import ANGLE_NAMES, POINT_NAMES, leg_kinematics, stance_leg_kinematics

FD_STEP = 1e-6  # central differences: truncation ~h^2 * |third derivative| ~ 1e-12, rounding ~1e-10
FD_TOL = 1e-8  # [m/rad] and [-]


def test_loops_close_over_the_whole_crank_turn():
    g = paper_geometry()
    q = np.linspace(0.0, 2.0 * np.pi, 360, endpoint=False)
    leg = leg_kinematics(g, q)
    r14, r16 = loop_closure_residuals(g, leg)
    worst = int(np.argmax(np.maximum(r14, r16)))
    assert max(r14.max(), r16.max()) <= 1e-10, f"residual at q_i = {q[worst]:.4f} rad"
    # Link lengths between the solved points (independent of the angle bookkeeping).
    p = leg.points
    for a, b, length in [
        ("B", "D", g.femur_lever_length),
        ("C", "D", g.femur_coupler_length),
        ("E", "F", g.tibia_coupler_length),
        ("F", "K", g.tibia_lever_length),
        ("B", "K", g.femur_length),
        ("K", "P", g.tibia_length),
    ]:
        err = np.abs(np.linalg.norm(p[b] - p[a], axis=-1) - length)
        assert err.max() <= 1e-12, f"|{a}{b}| off by {err.max():.2e} m"
    # D on the femur line, K-P along F-K (rigid femur and tibia).
    femur_dir = (p["K"] - p["B"]) / g.femur_length
    cross = femur_dir[:, 0] * (p["D"] - p["B"])[:, 1] - femur_dir[:, 1] * (p["D"] - p["B"])[:, 0]
    assert np.abs(cross).max() <= 1e-12


def test_point_and_angle_rates_match_finite_differences():
    g = paper_geometry()
    q = np.linspace(0.0, 2.0 * np.pi, 73)
    leg = leg_kinematics(g, q)
    plus, minus = leg_kinematics(g, q + FD_STEP), leg_kinematics(g, q - FD_STEP)
    for name in POINT_NAMES:
        fd = (plus.points[name] - minus.points[name]) / (2 * FD_STEP)
        err = np.abs(fd - leg.point_rates[name]).max()
        assert err <= FD_TOL, f"point {name}: d/dq_i off by {err:.2e}"
    for name in ANGLE_NAMES:
        fd = np.angle(np.exp(1j * (plus.angles[name] - minus.angles[name]))) / (2 * FD_STEP)
        err = np.abs(fd - leg.angle_rates[name]).max()
        assert err <= FD_TOL, f"angle {name}: d/dq_i off by {err:.2e}"


@pytest.mark.parametrize("q_i,q_m", [(0.3, -1.4), (2.0, -1.9), (-2.5, -1.2), (4.0, -1.57)])
def test_femur_based_jacobians_match_finite_differences(q_i, q_m):
    g = paper_geometry()
    kin = stance_leg_kinematics(g, q_i, q_m, (0.1, -0.2))
    assert np.allclose(kin.points["P"], (0.1, -0.2), atol=1e-15)
    assert kin.angles["femur"] == pytest.approx(q_m, abs=1e-14)
    for j in range(2):
        dq = np.zeros(2)
        dq[j] = FD_STEP
        plus = stance_leg_kinematics(g, q_i + dq[0], q_m + dq[1], (0.1, -0.2))
        minus = stance_leg_kinematics(g, q_i - dq[0], q_m - dq[1], (0.1, -0.2))
        for name in POINT_NAMES:
            fd = (plus.points[name] - minus.points[name]) / (2 * FD_STEP)
            err = np.abs(fd - kin.point_jacobians[name][:, j]).max()
            assert err <= FD_TOL, f"{name} column {j} at (q_i, q_m) = ({q_i}, {q_m}): {err:.2e}"
        fd_pitch = (plus.body_pitch - minus.body_pitch) / (2 * FD_STEP)
        assert fd_pitch == pytest.approx(kin.body_pitch_gradient[j], abs=FD_TOL)


def test_geometric_facts_of_the_paper_design():
    """Paper reading (docs/paper-reading.md): femur -111..-66 deg, tibia -125..-104 deg, foot path 0.256 x 0.044 m."""
    g = paper_geometry()
    leg = leg_kinematics(g, np.linspace(0.0, 2.0 * np.pi, 3600, endpoint=False))
    femur = np.degrees(leg.angles["femur"])
    tibia = np.degrees(leg.angles["tibia"])
    assert femur.min() == pytest.approx(-111.0, abs=1.0) and femur.max() == pytest.approx(-66.0, abs=1.0)
    assert tibia.min() == pytest.approx(-125.0, abs=1.0) and tibia.max() == pytest.approx(-104.0, abs=1.0)
    foot = leg.points["P"]
    assert np.ptp(foot[:, 0]) == pytest.approx(0.256, abs=0.002)
    assert np.ptp(foot[:, 1]) == pytest.approx(0.044, abs=0.002)
    knee_flexion = femur - tibia  # Winter's knee angle: positive = flexed like a human's
    assert knee_flexion.min() > 0.0


def test_grashof_classes():
    assert grashof_class(paper_geometry()) is GrashofClass.CRANK_ROCKER
    base = paper_geometry()

    def four_bar(ground, crank, coupler, rocker):
        return dataclasses.replace(
            base,
            body_length=ground,
            crank_length=crank,
            femur_coupler_length=coupler,
            femur_lever_length=rocker,
            femur_length=max(rocker, base.femur_length),
        )

    assert grashof_class(four_bar(0.02, 0.08, 0.09, 0.07)) is GrashofClass.DOUBLE_CRANK
    assert grashof_class(four_bar(0.08, 0.07, 0.09, 0.02)) is GrashofClass.ROCKER_CRANK
    assert grashof_class(four_bar(0.08, 0.07, 0.02, 0.09)) is GrashofClass.DOUBLE_ROCKER
    assert grashof_class(four_bar(0.08, 0.06, 0.09, 0.12)) is GrashofClass.TRIPLE_ROCKER
    assert grashof_class(four_bar(0.05, 0.05, 0.05, 0.05)) is GrashofClass.CHANGE_POINT


def test_check_assembly_reports_the_paper_design():
    report = check_assembly(paper_geometry())
    assert report.grashof is GrashofClass.CRANK_ROCKER
    assert report.max_closure_residual <= 1e-12
    assert 0.1 < report.min_transmission_sin_femur <= 1.0
    assert 0.1 < report.min_transmission_sin_tibia <= 1.0


def test_crank_that_cannot_rotate_names_loop_lengths_and_angle():
    g = dataclasses.replace(paper_geometry(), crank_length=0.06)  # r_i + r_b > r_3 + r_4 near q_i = pi
    with pytest.raises(LinkageAssemblyError) as info:
        check_assembly(g)
    err = info.value
    assert err.loop == "femur"
    assert 0.0 <= err.crank_angle < 2.0 * math.pi
    text = str(err)
    assert "r_3" in text and "r_4" in text and "crank angle" in text and "deg" in text


def test_tibia_loop_that_cannot_close_is_named():
    g = dataclasses.replace(paper_geometry(), tibia_coupler_length=0.05)
    with pytest.raises(LinkageAssemblyError) as info:
        leg_kinematics(g, np.linspace(0, 2 * np.pi, 90))
    assert info.value.loop == "tibia"
    assert "r_6" in str(info.value) and "r_7" in str(info.value)


@pytest.mark.parametrize("field", ["body_length", "crank_length", "tibia_length", "femur_coupler_length"])
@pytest.mark.parametrize("value", [0.0, -0.01, float("nan"), float("inf")])
def test_non_positive_length_is_rejected_by_name(field, value):
    with pytest.raises(DesignError, match=field):
        dataclasses.replace(paper_geometry(), **{field: value})


def test_bad_branch_is_rejected():
    with pytest.raises(DesignError, match="femur_branch"):
        dataclasses.replace(paper_geometry(), femur_branch=0)


@settings(max_examples=60, deadline=None)
@given(
    crank=st.floats(0.01, 0.03),
    coupler=st.floats(0.08, 0.14),
    lever=st.floats(0.05, 0.10),
    alpha=st.floats(0.0, 2 * np.pi),
    q=st.floats(-10.0, 10.0),
)
def test_random_crank_rocker_legs_close_and_differentiate(crank, coupler, lever, alpha, q):
    """Property: any leg that assembles closes its loops to 1e-12 and its rates match FD."""
    g = dataclasses.replace(
        paper_geometry(), crank_length=crank, femur_coupler_length=coupler, femur_lever_length=lever, alpha_mech=alpha
    )
    try:
        leg = leg_kinematics(g, np.array([q - FD_STEP, q, q + FD_STEP]))
    except LinkageAssemblyError:
        return  # an unbuildable sample: the error path is tested above
    if min(abs(np.sin(leg.angles["femur"] - leg.angles["femur_coupler"]))) < 1e-3:
        return  # too close to a toggle for a fixed-step FD comparison
    r14, r16 = loop_closure_residuals(g, leg)
    assert max(r14.max(), r16.max()) <= 1e-12
    fd = (leg.points["P"][2] - leg.points["P"][0]) / (2 * FD_STEP)
    assert np.allclose(fd, leg.point_rates["P"][1], atol=1e-5, rtol=1e-5)


def test_results_are_read_only():
    leg = leg_kinematics(paper_geometry(), np.array([0.1, 0.2]))
    with pytest.raises(ValueError):
        leg.points["P"][0, 0] = 1.0


def test_lever_longer_than_femur_is_rejected():
    with pytest.raises(DesignError, match="femur_lever_length"):
        LegGeometry(**{**dataclasses.asdict(paper_geometry()), "femur_lever_length": 0.3})
