"""What makes a gait point cheaper, each checked to give the same numbers as the route it replaces."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from biped_pin.errors import OptimizationError
from biped_pin.io.gait_toml import default_gait
from biped_pin.mechanism.composition import design_double_support
from biped_pin.mechanism.design import paper_design
from biped_pin.optimization import objective as objective_module
from biped_pin.optimization.problem import GaitProblem
from biped_pin.optimization.shooting import evaluate, scaled_models, step_options
from biped_pin.optimization.solve import optimize
from biped_pin.optimization.start import default_start
from biped_pin.stability.poincare import ReturnMap, find_fixed_point
from biped_pin.stability.start_state import initial_state
from biped_pin.stability.zero_dynamics import zero_dynamics
from biped_pin.walking.compiled_simulation import packed_for
from biped_pin.walking.kernel_sensitivity import EPS, _touchdown_height, touchdown_heights
from biped_pin.walking.simulation import simulate
from biped_pin.walking.trajectory import SimulationOptions
from biped_pin.walking.virtual_constraint import crank_progress_constraint

PROBLEM = GaitProblem()


def test_double_support_is_solved_once_per_geometry_and_length():
    # every walker built for a design (its URDF sidecar) and every evaluation asks for it again
    geometry = paper_design().geometry
    assert design_double_support(geometry, 0.245) is design_double_support(geometry, 0.245)


def test_batched_touchdown_heights_are_bit_identical_to_one_state_at_a_time():
    point = default_start(PROBLEM)
    _, model = scaled_models(PROBLEM, point)
    constraint = crank_progress_constraint(PROBLEM.double_support(), point.crank_progress)
    packed = packed_for(model, constraint, PROBLEM.controller, step_options(PROBLEM), np.zeros(4))
    rng = np.random.default_rng(3)
    states = rng.uniform(-3.0, 3.0, (50, 4))
    complex_states = states + 1j * EPS * rng.uniform(-1.0, 1.0, states.shape)
    re_c = packed.re + 1j * EPS * rng.uniform(-1.0, 1.0, packed.re.shape)
    for st in (0, 1):
        for re, x in ((packed.re, states), (re_c, complex_states)):
            one = np.array([_touchdown_height(re, packed.im, st, row) for row in x])
            assert np.array_equal(touchdown_heights(re, packed.im, st, x), one), f"stance {st}, {x.dtype}"


def test_evaluate_clearance_equals_the_tabulated_swing_foot_height():
    # the clearance margin is now taken on the kernel's tables; the tabulated model's own
    # swing-foot position (the previous route) is the reference, 1e-12 m
    point = default_start(PROBLEM)
    ev = evaluate(PROBLEM, point)
    walker, model = scaled_models(PROBLEM, point)
    constraint = crank_progress_constraint(PROBLEM.double_support(), point.crank_progress)
    traj = simulate(walker, model, constraint, PROBLEM.controller, ev.post_impact_state, "right", step_options(PROBLEM))
    s = constraint.s(traj.q[:, 1])
    window = (s >= PROBLEM.clearance_window[0]) & (s <= PROBLEM.clearance_window[1])
    pairs = zip(traj.q, traj.qd, strict=True)
    heights = [model.point_state("swing_foot", q, qd, None, "right")[0][1] for q, qd in pairs]
    assert window.sum() > 10
    assert abs(ev.min_clearance - min(np.asarray(heights)[window])) <= 1e-12


def test_the_first_start_s_shooting_jacobian_is_computed_once(monkeypatch):
    # the cost scale of the first start changes after its gradient: the unscaled Jacobian is kept
    calls: list[bytes] = []
    original = objective_module.shooting_gradients

    def counting(problem, point):
        calls.append(np.asarray(point.vector(problem)).tobytes())
        return original(problem, point)

    monkeypatch.setattr(objective_module, "shooting_gradients", counting)
    optimize(PROBLEM, max_iter=2)
    assert calls and len(calls) == len(set(calls)), f"{len(calls) - len(set(calls))} Jacobians computed twice"


@pytest.fixture(scope="module")
def paper_return_map(paper_models):
    walker, model = paper_models
    gait = default_gait()
    constraint = gait.virtual_constraint(walker.design.geometry)
    zd = zero_dynamics(walker, model, constraint, "right")
    x0 = initial_state(model, constraint, gait, "right", zd)
    opts = SimulationOptions(steps=1, rtol=1e-12, atol=1e-12, sample_dt=0.1)
    rm = ReturnMap(walker, model, constraint, gait.controller, "right", opts, float(x0[1]))
    return rm, np.array([x0[0], x0[2], x0[3]])


def test_newton_reuses_its_jacobian_and_reports_the_eigenvalues_at_the_fixed_point(paper_return_map, monkeypatch):
    rm, z_start = paper_return_map
    reference = find_fixed_point(rm, z_start)
    counter = {"n": 0}
    original = ReturnMap.jacobian

    def counting(self, z, *args, **kwargs):
        counter["n"] += 1
        return original(self, z, *args, **kwargs)

    monkeypatch.setattr(ReturnMap, "jacobian", counting)
    near = reference.z + np.array([1e-5, -1e-4, 1e-4])  # a near fixed point, as the optimiser's orbit is
    fp = find_fixed_point(rm, near)
    assert fp.converged and fp.iterations >= 2
    assert counter["n"] < fp.iterations + 1, "a fresh Jacobian at every Newton step"
    assert np.abs(fp.z - reference.z).max() <= 1e-9
    monkeypatch.setattr(ReturnMap, "jacobian", original)
    exact = np.sort_complex(np.linalg.eigvals(rm.jacobian(fp.z)))
    assert np.array_equal(np.sort_complex(fp.eigenvalues), exact)
    assert np.abs(np.sort_complex(reference.eigenvalues) - exact).max() <= 1e-8
    assert replace(fp, iterations=0).verdict == reference.verdict


def test_the_problem_s_total_mass_is_computed_once(monkeypatch):
    # every margin and scale of every evaluation asks for it; the rods' inertials took ~0.2 ms each time
    calls = []
    original = type(PROBLEM.design).total_mass

    def counting(design):
        calls.append(1)
        return original(design)

    monkeypatch.setattr(type(PROBLEM.design), "total_mass", counting)
    problem = replace(PROBLEM, mu=0.6)  # a fresh problem: nothing cached yet
    evaluate(problem, default_start(problem))
    assert len(calls) == 1
    assert replace(problem, motor_mass=0.5).total_mass == pytest.approx(problem.total_mass + 0.5, abs=1e-12)


@pytest.mark.parametrize("masses", [None, (1.478, 0.468)])
def test_the_kernel_s_impact_gives_the_evaluation_of_pinocchio_s(masses):
    # the shooting's impact from the tabulated model (0.05 ms) instead of Pinocchio's impulseDynamics
    # on the walker (~3 ms, kept as the reference route): the same evaluation to 1e-10
    problem = replace(PROBLEM, fixed_masses=masses)
    start = default_start(problem)
    fast, reference = evaluate(problem, start), evaluate(replace(problem, impact_route="pinocchio"), start)
    assert fast.failure is None and reference.failure is None
    assert np.max(np.abs(fast.post_impact_state - reference.post_impact_state)) <= 1e-10
    assert np.allclose(fast.impulse, reference.impulse, rtol=0.0, atol=1e-10)
    assert abs(fast.cost - reference.cost) <= 1e-10 * reference.cost
    for name, value in reference.margins.items():
        assert fast.margins[name] == pytest.approx(value, rel=0.0, abs=1e-9), name
    for name, value in reference.residuals.items():
        assert abs(fast.residuals[name] - value) <= 1e-10, name


def test_an_unknown_impact_route_is_a_one_line_error():
    with pytest.raises(OptimizationError, match="impact_route: must be one of"):
        replace(PROBLEM, impact_route="mujoco")
