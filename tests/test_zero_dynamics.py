"""Zero dynamics: quadrature vs ODE, delta_zero vs Pinocchio's angular momentum, prediction vs full simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from biped_pin.dynamics.impact import impact_map
from biped_pin.dynamics.reduced import angular_momentum_about, reduced_dynamics
from biped_pin.mechanism.composition import design_double_support
from biped_pin.mechanism.design import paper_geometry
from biped_pin.model.walker import tangent_map
from biped_pin.stability.start_state import initial_state
from biped_pin.stability.zero_dynamics import kappa, zero_dynamics
from biped_pin.walking.control import ComputedTorque
from biped_pin.walking.simulation import simulate
from biped_pin.walking.trajectory import SimulationOptions
from biped_pin.walking.virtual_constraint import VirtualConstraint


@pytest.fixture(scope="module")
def bezier_gait(paper_models):
    walker, model = paper_models
    ds = design_double_support(paper_geometry(), 0.245)
    a0 = ds.crank_angle_plus
    constraint = VirtualConstraint(
        ds.theta_plus, ds.theta_minus, (a0, a0 - 0.1 * math.pi, a0 - 0.66 * math.pi, a0 - math.pi)
    )
    return constraint, zero_dynamics(walker, model, constraint, "right")


def _start_state(model, constraint, zd, stance):
    return initial_state(model, constraint, None, stance, zd)


def test_kappa_is_one_over_pinocchios_angular_momentum_per_unit_theta_dot(paper_models, bezier_gait):
    """kappa = theta_dot / sigma_2 on the surface; sigma_2 here from Pinocchio's centroidal
    momentum about the stance foot on the full tree (independent of the tabulated D)."""
    walker, model = paper_models
    constraint, _ = bezier_gait
    for theta in np.linspace(constraint.theta_plus, constraint.theta_minus, 5):
        h, dh, _ = constraint.evaluate(float(theta))
        q_full = walker.configuration(h, float(theta), "right")
        _, v_full, _ = tangent_map(walker, q_full, np.array([dh, 1.0]), "right")
        sigma = angular_momentum_about(walker, q_full, v_full, (0.0, 0.0))
        assert kappa(model, constraint, float(theta), "right") == pytest.approx(1.0 / sigma, rel=1e-8)
    # The same kappa as the zero dynamics' reference route (one implementation, bit for bit); the
    # default compiled route is compared with this one in tests/test_kernel.py (1e-12).
    zd = zero_dynamics(walker, model, constraint, "right", compiled=False)
    assert kappa(model, constraint, constraint.theta_plus, "right") == zd.kappa[0]


def test_v_zero_matches_integrating_the_zero_dynamics_ode(paper_models, bezier_gait):
    """(7): zeta_2(theta^-) = zeta_2^+ - V_zero(theta^-), from the ODE theta' = kappa sigma,
    sigma' = -G_2 integrated in time (an independent route from the quadrature)."""
    walker, model = paper_models
    constraint, zd = bezier_gait

    def rhs(_t, x):
        theta, sigma = x
        h, _, _ = constraint.evaluate(theta)
        _, _, grav, _ = model.terms(np.array([h, theta]), np.zeros(2), "right")
        return [kappa(model, constraint, theta, "right") * sigma, -grav[1]]

    sigma_plus = zd.sigma2()[0]
    end = lambda _t, x: x[0] - constraint.theta_minus  # noqa: E731
    end.terminal = True
    sol = solve_ivp(
        rhs, (0, 5), [constraint.theta_plus, sigma_plus], rtol=1e-12, atol=1e-12, events=end, method="DOP853"
    )
    sigma_minus = sol.y_events[0][0][1]
    assert 0.5 * sigma_minus**2 == pytest.approx(0.5 * sigma_plus**2 - zd.v_zero_minus, rel=1e-9)
    assert sol.t_events[0][0] == pytest.approx(zd.step_time, rel=1e-7)
    # On the fixed point, the pre-impact zeta_2 is zeta2_star.
    assert 0.5 * sigma_minus**2 == pytest.approx(zd.zeta2_star, rel=1e-9)


def test_delta_zero_is_the_angular_momentum_ratio_of_the_impact(paper_models, bezier_gait):
    walker, model = paper_models
    constraint, zd = bezier_gait
    h, dh, _ = constraint.evaluate(constraint.theta_minus)
    q, qd = np.array([h, constraint.theta_minus]), np.array([dh, 1.0]) * -2.0
    r = impact_map(walker, q, qd, "right")
    before = reduced_dynamics(walker, q, qd, "right")
    after = reduced_dynamics(walker, r.q_after, r.qd_after, r.stance_after)
    # sigma_2 about each stance foot, from Pinocchio's centroidal momentum (not from D).
    sigma_minus = angular_momentum_about(walker, before.q_full, before.v_full, (0.0, 0.0))
    sigma_plus = angular_momentum_about(walker, after.q_full, after.v_full, (0.0, 0.0))
    assert sigma_plus / sigma_minus == pytest.approx(zd.delta_zero, rel=1e-9)


def test_paper_gait_restricted_map_numbers(bezier_gait):
    """The reading's delta_zero^2 is close to the paper's 0.60 (reference, 0.05 tolerance)."""
    _, zd = bezier_gait
    assert zd.delta_zero_sq == pytest.approx(0.60, abs=0.05)
    assert zd.condition_13
    assert zd.condition_11 == (zd.zeta2_star > zd.v_zero_max / zd.delta_zero_sq)
    assert zd.zeta2_star == pytest.approx(-zd.v_zero_minus / (1 - zd.delta_zero_sq), rel=1e-12)


def test_first_simulated_step_matches_the_zero_dynamics(paper_models, bezier_gait):
    """Started on the surface at the restricted fixed point with exact computed torque, the full
    model follows the zero dynamics until the first impact (rel 1e-7 on time and speed)."""
    walker, model = paper_models
    constraint, zd = bezier_gait
    x0 = _start_state(model, constraint, zd, "right")
    traj = simulate(walker, model, constraint, ComputedTorque(), x0, "right", SimulationOptions(steps=1))
    step = traj.steps[0]
    assert step.duration == pytest.approx(zd.step_time, rel=1e-7)
    assert step.length == pytest.approx(zd.step_length, rel=1e-9)
    assert step.speed == pytest.approx(zd.walking_rate, rel=1e-7)


@pytest.mark.slow
def test_invariant_surface_every_step_matches_the_prediction(compass_models, invariant_compass_constraint):
    """Impact-invariant surface + exact controller: every step is the zero-dynamics step."""
    walker, model = compass_models
    constraint = invariant_compass_constraint
    zd = zero_dynamics(walker, model, constraint, "a")
    assert abs(zd.impact_invariance_defect) <= 1e-9
    x0 = _start_state(model, constraint, zd, "a")
    opts = SimulationOptions(
        steps=4, min_swing_ahead=0.05, ignore_ground_pass=True, check_contact=False, rtol=1e-12, atol=1e-12
    )
    traj = simulate(walker, model, constraint, ComputedTorque(400, 40), x0, "a", opts)
    assert traj.completed, traj.detail
    for step in traj.steps:
        assert step.duration == pytest.approx(zd.step_time, rel=1e-8), step
        assert step.speed == pytest.approx(zd.walking_rate, rel=1e-8), step
