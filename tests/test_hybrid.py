"""Hybrid simulation and the full-order Poincare map: limit cycles, eigenvalues, failure modes."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from biped_pin.mechanism.composition import design_double_support
from biped_pin.mechanism.design import paper_geometry
from biped_pin.stability.poincare import ReturnMap, find_fixed_point
from biped_pin.stability.start_state import initial_state
from biped_pin.stability.zero_dynamics import zero_dynamics
from biped_pin.walking.control import ComputedTorque, Passive
from biped_pin.walking.simulation import simulate
from biped_pin.walking.trajectory import SimulationOptions, StopReason
from biped_pin.walking.virtual_constraint import VirtualConstraint

COMPASS_OPTIONS = SimulationOptions(
    steps=1, min_swing_ahead=0.05, ignore_ground_pass=True, check_contact=False, rtol=1e-12, atol=1e-12
)
# Where the passive 3 deg compass gait settles from (-0.44, -pi/2 + 0.22, 1.5, -1.1) (measured).
PASSIVE_Z = np.array([-0.54205736, 0.71500964, -1.09238359])


@pytest.mark.slow
def test_passive_compass_gait_limit_cycle(compass_models):
    walker, model = compass_models
    # Warm start: walk 30 passive steps; a stable cycle attracts the state.
    x0 = np.array([-0.44, -math.pi / 2 + 0.22, 1.5, -1.1])
    traj = simulate(walker, model, None, Passive(), x0, "a", replace(COMPASS_OPTIONS, steps=30))
    assert traj.completed, traj.detail
    last = traj.post_impact_states[-1]
    z0 = np.array([last[0], last[2], last[3]])
    assert z0 == pytest.approx(PASSIVE_Z, abs=1e-5)
    pmap = ReturnMap(walker, model, None, Passive(), "a", COMPASS_OPTIONS, q_m_reference=last[1])
    fp = find_fixed_point(pmap, z0, tol=1e-10)
    assert fp.converged and fp.residual <= 1e-10
    assert np.max(np.abs(pmap.residual(fp.z))) <= 1e-9  # maps to itself after relabeling
    assert fp.verdict == "stable" and fp.spectral_radius < 1.0
    # A second integrator (implicit Radau) agrees on the fixed point and its eigenvalues.
    radau = replace(pmap, options=replace(COMPASS_OPTIONS, method="Radau", atol=1e-13))
    fp2 = find_fixed_point(radau, fp.z, tol=1e-10)
    assert np.abs(fp2.z - fp.z).max() <= 1e-8
    assert np.abs(np.array(fp2.eigenvalue_pairs()) - np.array(fp.eigenvalue_pairs())).max() <= 1e-6


@pytest.mark.slow
def test_invariant_surface_eigenvalue_is_delta_zero_squared(compass_models, invariant_compass_constraint):
    """Exact computed torque on an impact-invariant surface: one eigenvalue is delta_zero^2, and the
    transverse ones shrink as the gains grow (tolerance 1e-6 on the zero-dynamics eigenvalue)."""
    walker, model = compass_models
    constraint = invariant_compass_constraint
    zd = zero_dynamics(walker, model, constraint, "a")
    x0 = initial_state(model, constraint, None, "a", zd)
    z0 = np.array([x0[0], x0[2], x0[3]])
    transverse = []
    for kp, kd in [(100.0, 20.0), (400.0, 40.0), (1600.0, 80.0)]:
        pmap = ReturnMap(walker, model, constraint, ComputedTorque(kp, kd), "a", COMPASS_OPTIONS, constraint.theta_plus)
        fp = find_fixed_point(pmap, z0)
        assert fp.residual <= 1e-10
        magnitudes = sorted(np.abs(fp.eigenvalues), reverse=True)
        assert magnitudes[0] == pytest.approx(zd.delta_zero_sq, abs=1e-6), (kp, magnitudes)
        transverse.append(magnitudes[1])
        assert fp.z == pytest.approx(z0, abs=1e-9)  # the zero-dynamics fixed point is the orbit
    assert transverse[0] > transverse[1] > transverse[2]
    assert transverse[2] < 1e-4


def test_gait_pushed_too_slow_stops_with_cg1(paper_models):
    walker, model = paper_models
    ds = design_double_support(paper_geometry(), 0.245)
    a0 = ds.crank_angle_plus
    vc = VirtualConstraint(ds.theta_plus, ds.theta_minus, (a0, a0 - 0.1 * math.pi, a0 - 0.66 * math.pi, a0 - math.pi))
    h, dh, _ = vc.evaluate(vc.theta_plus)
    theta_dot = -0.3  # [rad/s]: far too slow to vault over the stance foot
    x0 = np.array([h, vc.theta_plus, dh * theta_dot, theta_dot])
    traj = simulate(walker, model, vc, ComputedTorque(), x0, "right", SimulationOptions(steps=2))
    assert traj.reason is StopReason.THETA_NOT_MONOTONIC, traj.detail
    assert len(traj.t) > 2 and np.all(np.isfinite(traj.q))  # the partial trajectory is returned
    assert abs(traj.qd[-1, 1]) <= 1e-8  # it stopped where theta_dot reached zero


def test_friction_violation_is_detected_and_reported(paper_models):
    walker, model = paper_models
    ds = design_double_support(paper_geometry(), 0.245)
    a0 = ds.crank_angle_plus
    vc = VirtualConstraint(ds.theta_plus, ds.theta_minus, (a0, a0 - 0.1 * math.pi, a0 - 0.66 * math.pi, a0 - math.pi))
    h, dh, _ = vc.evaluate(vc.theta_plus)
    x0 = np.array([h, vc.theta_plus, dh * -2.6, -2.6])
    traj = simulate(walker, model, vc, ComputedTorque(), x0, "right", SimulationOptions(steps=3, mu=0.2))
    assert traj.reason is StopReason.FRICTION, traj.detail
    last = traj.grf[-1]  # where it stopped: on the cone (a crossing) or outside it (at a step start)
    assert abs(last[0]) >= 0.2 * last[1] * (1.0 - 1e-6)
    ratio = np.abs(traj.grf[:-1, 0]) / traj.grf[:-1, 1]
    assert np.all(ratio <= 0.2 * (1.0 + 1e-6))  # never outside the cone before the stop


def test_bad_initial_state_is_a_clear_error(paper_models):
    walker, model = paper_models
    from biped_pin.errors import BipedPinError

    with pytest.raises(BipedPinError, match="four finite numbers"):
        simulate(walker, model, None, Passive(), np.array([0.0, np.nan, 0.0, 0.0]))


@pytest.mark.slow
def test_transverse_eigenvalues_shrink_with_higher_pd_gains(compass_models, invariant_compass_constraint):
    """High-gain PD (no model) approaches the zero dynamics: the dominant eigenvalue tends to
    delta_zero^2 and the transverse ones shrink (measured: 5e-3 -> 4e-9 for Kp 200 -> 3200)."""
    from biped_pin.walking.control import PDControl

    walker, model = compass_models
    constraint = invariant_compass_constraint
    zd = zero_dynamics(walker, model, constraint, "a")
    x0 = initial_state(model, constraint, None, "a", zd)
    z0 = np.array([x0[0], x0[2], x0[3]])
    dominant_gap, transverse = [], []
    for kp, kd in [(200.0, 20.0), (3200.0, 80.0)]:
        pmap = ReturnMap(walker, model, constraint, PDControl(kp, kd), "a", COMPASS_OPTIONS, constraint.theta_plus)
        fp = find_fixed_point(pmap, z0)
        assert fp.residual <= 1e-10 and fp.verdict == "stable"
        magnitudes = sorted(np.abs(fp.eigenvalues), reverse=True)
        dominant_gap.append(abs(magnitudes[0] - zd.delta_zero_sq))
        transverse.append(magnitudes[1])
    assert dominant_gap[1] < dominant_gap[0] and dominant_gap[1] < 0.01
    assert transverse[1] < 1e-3 * transverse[0]
