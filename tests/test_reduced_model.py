"""The tabulated (Fourier) single-support model against the exact Pinocchio route."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from biped_pin.dynamics.reduced import angular_momentum_about, ground_reaction, mass_properties, reduced_dynamics
from biped_pin.dynamics.tabulated import tabulate
from biped_pin.model.compass_gait import compass_gait_walker
from biped_pin.model.walker_build import paper_walker


@pytest.fixture(scope="module")
def paper():
    walker = paper_walker()
    return walker, tabulate(walker)


def _states(n, seed, q_m=(-2.0, -1.1)):
    rng = np.random.default_rng(seed)
    for k in range(n):
        yield np.array([rng.uniform(-4.0, 4.0), rng.uniform(*q_m)]), rng.normal(0.0, 3.0, 2), rng.normal(0.0, 2.0), k


def test_tabulated_terms_match_the_exact_route(paper):
    walker, model = paper
    for q, qd, u, k in _states(12, seed=11):
        stance = walker.legs[k % 2]
        exact = reduced_dynamics(walker, q, qd, stance)
        sample, c_qd, grav, b = model.terms(q, qd, stance)
        where = f"q = {q}, qd = {qd}, stance {stance}"
        assert np.abs(sample.mass_matrix - exact.mass_matrix).max() <= 1e-12, where
        assert np.abs(c_qd - exact.coriolis).max() <= 1e-10, where
        assert np.abs(grav - exact.gravity).max() <= 1e-10, where
        assert b == pytest.approx(exact.input_matrix, abs=1e-12)
        qdd = model.acceleration(q, qd, u, stance)
        assert np.abs(qdd - exact.acceleration(u)).max() <= 1e-10 * max(1.0, np.abs(qdd).max()), where
        grf_exact = ground_reaction(walker, exact, u)
        grf = model.ground_reaction(q, qd, qdd, stance)
        assert grf == pytest.approx([grf_exact.tangential, grf_exact.normal], rel=1e-10, abs=1e-9), where
        com_world = mass_properties(walker, exact.q_full).com_world
        assert model.com_from_foot(q, stance) == pytest.approx(com_world, abs=1e-12)


def test_sigma2_is_the_angular_momentum_about_the_stance_foot(paper):
    walker, model = paper
    for q, qd, _, _ in _states(6, seed=5):
        exact = reduced_dynamics(walker, q, qd, "right")
        sigma = angular_momentum_about(walker, exact.q_full, exact.v_full, (0.0, 0.0))
        assert model.angular_momentum(q, qd, "right") == pytest.approx(sigma, rel=1e-12, abs=1e-12)


def test_swing_foot_and_base_points_match_pinocchio(paper):
    walker, model = paper
    data = walker.model.createData()
    for q, qd, _, k in _states(6, seed=2):
        stance = walker.legs[k % 2]
        exact = reduced_dynamics(walker, q, qd, stance)
        pin.forwardKinematics(walker.model, data, exact.q_full, exact.v_full)
        pin.updateFramePlacements(walker.model, data)
        fid = walker.foot_frames[walker.other(stance)]
        pos, vel = model.point_state("swing_foot", q, qd, None, stance)
        assert pos == pytest.approx(data.oMf[fid].translation[[0, 2]], abs=1e-12)
        v = pin.getFrameVelocity(walker.model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).linear
        assert vel == pytest.approx(v[[0, 2]], abs=1e-10)
        base, _ = model.point_state("base", q, qd, None, stance)
        assert base == pytest.approx(exact.q_full[:2][[0, 1]], abs=1e-12)  # base_x, base_z of the tree


def test_slope_is_gravity_turned_in_the_ground_frame():
    """Compass gait on a slope: the tabulated G equals the exact G with Pinocchio's gravity
    rotated by the slope (ground frame)."""
    walker = compass_gait_walker()
    slope = math.radians(3.0)
    model = tabulate(walker).with_slope(slope)
    tilted = walker.model.copy()
    g = float(np.linalg.norm(walker.model.gravity.linear))
    tilted.gravity = pin.Motion(np.array([g * math.sin(slope), 0.0, -g * math.cos(slope)]), np.zeros(3))
    from dataclasses import replace

    tilted_walker = replace(walker, model=tilted)
    for q, qd, _, k in _states(6, seed=9, q_m=(-1.9, -1.2)):
        stance = walker.legs[k % 2]
        exact = reduced_dynamics(tilted_walker, q, qd, stance)
        _, c_qd, grav, _ = model.terms(q, qd, stance)
        assert grav == pytest.approx(exact.gravity, abs=1e-10), f"q = {q}, {stance}"
        assert c_qd == pytest.approx(exact.coriolis, abs=1e-10)


def test_bad_sample_count_is_rejected(paper):
    with pytest.raises(ValueError, match="even"):
        tabulate(paper[0], samples=15)


def test_mass_groups_rescale_exactly_like_a_rebuilt_model(paper):
    """D, C qd, G and the GRF are linear in the link inertias: rescaling a tabulated group equals
    tabulating nothing new and evaluating the exact route on a walker with scaled inertias."""
    from biped_pin.dynamics.tabulated import scaled_inertias

    walker, _ = paper
    groups = {"femur": ("right_hip", "left_hip"), "tibia": ("right_knee", "left_knee")}
    model = tabulate(walker, samples=64, mass_groups=groups)
    scaled = model.with_mass_scale(femur=1.3, tibia=0.7)
    exact_walker = scaled_inertias(walker, {"right_hip": 1.3, "left_hip": 1.3, "right_knee": 0.7, "left_knee": 0.7})
    assert scaled.total_mass == pytest.approx(model.total_mass + 0.3 * 2 * 1.478 - 0.3 * 2 * 0.468, rel=1e-12)
    for q, qd, u, k in _states(4, seed=21):
        stance = walker.legs[k % 2]
        exact = reduced_dynamics(exact_walker, q, qd, stance)
        sample, c_qd, grav, _ = scaled.terms(q, qd, stance)
        assert np.abs(sample.mass_matrix - exact.mass_matrix).max() <= 1e-12
        assert np.abs(c_qd - exact.coriolis).max() <= 1e-10 and np.abs(grav - exact.gravity).max() <= 1e-10
        qdd = scaled.acceleration(q, qd, u, stance)
        grf = ground_reaction(exact_walker, exact, u)
        assert scaled.ground_reaction(q, qd, qdd, stance) == pytest.approx([grf.tangential, grf.normal], rel=1e-9)
    with pytest.raises(KeyError, match="no mass group"):
        model.with_mass_scale(crank=2.0)
