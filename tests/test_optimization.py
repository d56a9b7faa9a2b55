"""Gait optimisation (eq. 18): validation, deterministic one-step shooting, a reduced optimum checked by
an independent model (fresh tabulation of the optimised design, contact checks on, full-order fixed
point), and infeasible requests that end cleanly."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from biped_pin.dynamics.impact import impact_map
from biped_pin.dynamics.tabulated import tabulate
from biped_pin.errors import OptimizationError
from biped_pin.model.walker_build import paper_walker
from biped_pin.optimization.problem import GaitPoint, GaitProblem
from biped_pin.optimization.shooting import evaluate
from biped_pin.optimization.solve import optimize
from biped_pin.optimization.start import default_start
from biped_pin.optimization.verify import verify
from biped_pin.stability.zero_dynamics import zero_dynamics
from biped_pin.walking.control import Passive
from biped_pin.walking.gait import Gait
from biped_pin.walking.simulation import simulate
from biped_pin.walking.trajectory import SimulationOptions
from biped_pin.walking.virtual_constraint import crank_progress_constraint

#: Reduced problem: masses fixed, cubic h_d -> 3 variables (2 crank_progress, thetadot^-).
REDUCED = GaitProblem(fixed_masses=(0.333, 0.2), degree=3, tolerance=1e-5)


@pytest.fixture(scope="module")
def reduced_run():
    calls: list[tuple[int, dict]] = []
    result = optimize(REDUCED, max_iter=10, progress=lambda k, info: calls.append((k, info)))
    return result, calls


@pytest.fixture(scope="module")
def reduced_verification(reduced_run):
    return verify(reduced_run[0], steps=3)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"mu": -0.1}, "mu"),
        ({"walking_rate": 0.0}, "walking_rate"),
        ({"degree": 0}, "degree"),
        ({"femur_mass_bounds": (0.0, 1.0)}, "femur_mass_bounds"),
        ({"tibia_mass_bounds": (2.0, 1.0)}, "tibia_mass_bounds"),
        ({"theta_dot_bounds": (-3.0, 1.0)}, "theta_dot_bounds"),
        ({"max_power": -5.0}, "max_power"),
        ({"controller": Passive()}, "controller"),
        ({"fixed_masses": (0.3,)}, "fixed_masses"),
        ({"clearance_window": (0.5, 1.5)}, "clearance_window"),
    ],
)
def test_problem_validation_names_the_field(changes, field):
    with pytest.raises(OptimizationError, match=field):
        GaitProblem(**changes)


def test_start_is_the_scan_gait_at_any_degree():
    # Degree elevation of the cubic (0, 0.05, 0.3, 1) is exact: b_k = k/4 a_{k-1} + (1 - k/4) a_k.
    start = default_start(GaitProblem(degree=4))
    assert start.crank_progress == pytest.approx((0.0375, 0.175, 0.475), abs=1e-12)
    assert (start.femur_mass, start.tibia_mass) == (0.44, 0.2)  # m_9 = 0.14 clipped to its bound
    # thetadot^- is the zero-dynamics fixed point's, on a model built with those masses (not rescaled).
    problem = GaitProblem(degree=4)
    design = problem.design.replace(masses=replace(problem.design.masses, femur=0.44, tibia=0.2))
    walker = paper_walker(design)
    constraint = crank_progress_constraint(problem.double_support(), start.crank_progress)
    zd = zero_dynamics(walker, tabulate(walker, samples=problem.samples), constraint, "left")
    assert start.theta_dot_minus == pytest.approx(zd.theta_dot_minus, rel=1e-6)


def test_evaluate_is_deterministic_and_accepts_vectors():
    point = default_start(REDUCED)
    a, b = evaluate(REDUCED, point), evaluate(REDUCED, point.vector(REDUCED))
    assert a.failure is None
    assert a.cost == b.cost and dict(a.residuals) == dict(b.residuals) and dict(a.margins) == dict(b.margins)
    np.testing.assert_array_equal(a.next_pre_impact_state, b.next_pre_impact_state)
    assert a.margins["power"] == math.inf  # IN2 off by default
    limited = evaluate(replace(REDUCED, max_power=5.0), point)
    assert limited.margins["power"] == pytest.approx(5.0 - a.peak_power, abs=1e-12)
    assert "power" in limited.violations(replace(REDUCED, max_power=5.0))  # peak power ~22 W here
    with pytest.raises(OptimizationError, match="crank_progress"):
        evaluate(REDUCED, GaitPoint(0.3, 0.2, (0.2,), -1.8))


def test_evaluate_matches_a_fresh_model_of_the_scaled_design():
    """Mass scaling (with_mass_scale + scaled_inertias) vs a walker built with those masses."""
    problem = GaitProblem(degree=3)
    point = GaitPoint(0.6, 0.3, (0.05, 0.3), -1.9)
    ev = evaluate(problem, point)
    assert ev.failure is None
    design = problem.design.replace(masses=replace(problem.design.masses, femur=0.6, tibia=0.3))
    walker = paper_walker(design)
    model = tabulate(walker)
    pre = ev.pre_impact_state
    imp = impact_map(walker, pre[:2], pre[2:], "left")
    np.testing.assert_allclose(np.concatenate([imp.q_after, imp.qd_after]), ev.post_impact_state, atol=1e-9)
    # The crank velocity is reversed by the impact: the surface is not impact-invariant.
    assert pre[2] < 0.0 < ev.post_impact_state[2]
    gait = Gait("check", problem.step_length, point.crank_progress, problem.controller)
    traj = simulate(
        walker,
        model,
        gait.virtual_constraint(design.geometry),
        problem.controller,
        ev.post_impact_state,
        "right",
        SimulationOptions(steps=1, check_contact=False, mu=1e6, rtol=1e-10, atol=1e-10),
    )
    step = traj.steps[0]
    assert step.duration == pytest.approx(ev.step_time, abs=1e-7)
    assert step.min_normal_force == pytest.approx(ev.min_normal_force, rel=1e-3)
    assert step.cost_u4 == pytest.approx(ev.cost, rel=1e-3)  # trapezoid at 2 ms vs Simpson at 2.5 ms
    np.testing.assert_allclose(traj.pre_impact_states[0], ev.next_pre_impact_state, atol=1e-7)


def test_reduced_optimum_satisfies_its_constraints(reduced_run):
    result, calls = reduced_run
    assert result.success, (result.message, dict(result.violations))
    ev = result.evaluation
    assert abs(ev.residuals["step_time"]) <= 1e-5 * REDUCED.step_time
    assert ev.speed == pytest.approx(REDUCED.walking_rate, rel=1e-3)
    assert all(m >= -1e-5 for m in ev.margins.values()), dict(ev.margins)
    assert ev.cost < evaluate(REDUCED, result.start).cost  # it improved on the start
    # Progress is reported once per iteration, in order, with the documented keys.
    assert [k for k, _ in calls] == list(range(1, len(calls) + 1)) and len(calls) == result.iterations
    assert {"start", "cost", "max_violation", "point", "evaluations", "elapsed_s"} <= set(calls[-1][1])
    # The impact reverses the crank, so the cheapest h_d starts as flat as the monotonicity gap allows.
    assert "crank_progress[0] at its lower bound" in result.active_constraints()
    # The design and the gait carry the optimum.
    design = result.design()
    assert (design.masses.femur, design.masses.tibia) == REDUCED.fixed_masses
    assert result.gait.crank_progress == result.point.crank_progress
    # The gait file starts on the surface with the orbit's post-impact angular momentum about the foot.
    from biped_pin.dynamics.tabulated import tabulate
    from biped_pin.model.walker_build import paper_walker

    model = tabulate(paper_walker(design), samples=64)
    constraint = result.gait.virtual_constraint(design.geometry)
    h, dh, _ = constraint.evaluate(constraint.theta_plus)
    on_surface = np.array([dh, 1.0]) * result.gait.initial_theta_dot
    x = np.asarray(result.post_impact_state)
    sigma_orbit = model.angular_momentum(x[:2], x[2:], REDUCED.stance)
    sigma_file = model.angular_momentum(np.array([h, constraint.theta_plus]), on_surface, REDUCED.stance)
    assert sigma_file == pytest.approx(sigma_orbit, rel=1e-9)


def test_reduced_optimum_walks_on_an_independent_model(reduced_run, reduced_verification):
    """Fresh tabulation of result.design(), contact checks on at mu, full-order fixed point."""
    result, _ = reduced_run
    v = reduced_verification
    assert v.walked, v.walk.detail
    for step in v.walk.steps:
        assert step.duration == pytest.approx(REDUCED.step_time, abs=1e-3), step
        assert step.speed == pytest.approx(REDUCED.walking_rate, rel=2e-3), step
        assert step.max_friction_ratio <= REDUCED.mu
        assert step.min_normal_force >= REDUCED.min_normal_force
    fp = v.fixed_point
    assert fp is not None and fp.residual <= 1e-9, v.fixed_point_error
    assert fp.verdict == "stable"
    # The scalar one-step shooting leaves the transient's remainder ~exp(-kd T / 2) at the impact.
    assert v.shooting_offset < 1e-2
    orbit = v.orbit.steps[0]
    assert orbit.duration == pytest.approx(REDUCED.step_time, abs=1e-3)
    assert orbit.max_friction_ratio <= REDUCED.mu
    assert orbit.peak_torque == pytest.approx(result.evaluation.peak_torque, rel=1e-2)


def test_verification_on_the_rescaled_model_equals_one_on_a_fresh_model(reduced_run):
    """verify's default model (the problem's, groups rescaled) against the walker and table rebuilt
    from result.design(), at masses away from the design's (so that the rescaling is exercised)."""
    result, _ = reduced_run
    moved = replace(result, point=replace(result.point, femur_mass=0.36, tibia_mass=0.23))
    assert moved.design().masses.femur != REDUCED.design.masses.femur
    scaled, fresh = verify(moved, steps=2), verify(moved, steps=2, model_route="fresh")
    assert scaled.verdict == fresh.verdict and scaled.walk.reason == fresh.walk.reason
    np.testing.assert_allclose(scaled.walk.post_impact_states, fresh.walk.post_impact_states, atol=1e-9)
    assert (scaled.fixed_point is None) == (fresh.fixed_point is None)
    if fresh.fixed_point is not None:
        np.testing.assert_allclose(scaled.fixed_point.z, fresh.fixed_point.z, atol=1e-9)
        np.testing.assert_allclose(
            np.sort_complex(scaled.fixed_point.eigenvalues), np.sort_complex(fresh.fixed_point.eigenvalues), atol=1e-8
        )
    with pytest.raises(OptimizationError, match="model_route must be one of"):
        verify(moved, model_route="rebuilt")


def test_unreachable_walking_rate_reports_eq1():
    result = optimize(GaitProblem(walking_rate=2.0), max_iter=3)  # 1 m steps: the legs reach 0.26 m
    assert not result.success
    assert "walking_rate" in result.violations
    assert "double support" in result.evaluation.failure
    assert result.gait is None


def test_too_little_friction_reports_violations():
    problem = GaitProblem(mu=0.05, fixed_masses=(0.333, 0.2), degree=1)
    result = optimize(problem, max_iter=2)
    assert not result.success
    assert {"friction", "impact_friction"} <= set(result.violations)
    assert math.isfinite(result.point.theta_dot_minus)


def test_benchmark_script_smoke(capsys):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "scripts" / "benchmark_optimization.py"
    spec = importlib.util.spec_from_file_location("benchmark_optimization", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.main(["--quick", "--max-iter", "1", "--no-verify"])
    out = capsys.readouterr().out
    assert "optimum (one-step shooting)" in out and "peak torque" in out and "3.6" in out


def test_fixed_masses_override_an_explicit_starts_masses():
    """A start carrying other masses (e.g. a neighbour's optimum) is evaluated with the problem's
    fixed masses: the result and its design report the masses the problem holds."""
    start = GaitPoint(1.0, 0.9, (0.33, 0.67), -1.5)
    result = optimize(REDUCED, x0=start, max_iter=1)
    assert (result.start.femur_mass, result.start.tibia_mass) == REDUCED.fixed_masses
    assert (result.point.femur_mass, result.point.tibia_mass) == REDUCED.fixed_masses
