"""The compiled kernel against the reference route it replaces (Python RHS, scipy solve_ivp, Pinocchio impact)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from biped_pin.dynamics.impact import impact_map
from biped_pin.io.gait_toml import default_gait
from biped_pin.stability.certificate import analyse_gait
from biped_pin.stability.start_state import initial_state
from biped_pin.stability.zero_dynamics import zero_dynamics
from biped_pin.walking import kernel as kn
from biped_pin.walking import kernel_impact
from biped_pin.walking.compiled_simulation import packed_for
from biped_pin.walking.control import ComputedTorque, Passive, PDControl
from biped_pin.walking.events import StepContext, evaluate_state
from biped_pin.walking.simulation import simulate
from biped_pin.walking.trajectory import SimulationOptions, StopReason
from biped_pin.walking.virtual_constraint import VirtualConstraint

REFERENCE = SimulationOptions(backend="scipy")


@pytest.fixture(scope="module")
def paper_gait(paper_models):
    walker, model = paper_models
    gait = default_gait()
    constraint = gait.virtual_constraint(walker.design.geometry)
    zd = zero_dynamics(walker, model, constraint, "right")
    return gait, constraint, initial_state(model, constraint, gait, "right", zd)


def _random_states(rng, n):
    q_i = rng.uniform(-math.pi, math.pi, n)
    q_m = rng.uniform(-2.2, -0.8, n)
    qd = rng.normal(0.0, 4.0, (n, 2))
    return np.column_stack([q_i, q_m, qd])


@pytest.mark.parametrize("q", [0.3, -2.9, 0.3 + 1e-20j])
def test_fourier_equals_the_direct_series(q):
    """The reassociated sums (kernel.FOURIER_FASTMATH) against Re sum c_k e^{ikq} and its two
    derivatives evaluated term by term; a complex-step q keeps its derivative in the imaginary part."""
    rng = np.random.default_rng(5)
    re, im = rng.normal(size=(kn.N_ROWS, 65)), rng.normal(size=(kn.N_ROWS, 65)) / np.arange(1, 66)
    out = np.empty((3, 4), dtype=complex if isinstance(q, complex) else float)
    kn.fourier(re, im, 7, 4, q, out)
    k = np.arange(65)
    terms = (re[7:11] + 1j * im[7:11]) * np.exp(1j * k * q.real)
    for order, got in enumerate(out):
        ref = ((1j * k) ** order * terms).sum(axis=1).real
        assert np.abs(got.real - ref).max() <= 1e-12 * np.abs((k**order) * np.abs(terms)).sum(axis=1).max()
    if isinstance(q, complex):  # d/dq of the values by the complex step = the first-derivative row
        assert np.abs(out[0].imag / 1e-20 - out[1].real).max() <= 1e-12 * np.abs(k * np.abs(terms)).sum(axis=1).max()


@pytest.mark.parametrize("controller", [ComputedTorque(2500.0, 123.3), PDControl(40.0, 1.5), Passive()])
def test_closed_loop_rhs_and_grf_equal_the_reference_at_random_states(paper_models, paper_gait, controller):
    walker, model = paper_models
    _, constraint, x0 = paper_gait
    packed = packed_for(model, constraint, controller, REFERENCE, x0)
    ctx = StepContext(walker, model, constraint, controller, REFERENCE)
    rng = np.random.default_rng(11)
    work, out = np.empty((3, kn.N_DYN)), np.empty(5)
    for stance in walker.legs:
        for x in _random_states(rng, 40):
            status = kn.closed_loop(
                packed.re, packed.im, packed.par, packed.alphas, packed.binom, packed.stance_index(stance), x, work, out
            )
            assert status == kn.ST_OK
            u, qdd, grf = evaluate_state(ctx, x, stance)
            scale = max(1.0, np.abs(qdd).max())
            assert np.abs(out[:2] - qdd).max() <= 1e-10 * scale
            assert abs(out[2] - u) <= 1e-10 * max(1.0, abs(u))
            assert np.abs(out[3:] - grf).max() <= 1e-10 * max(1.0, np.abs(grf).max())


def test_impact_and_relabel_equal_pinocchio(paper_models):
    walker, model = paper_models
    packed = packed_for(model, None, Passive(), REFERENCE, np.zeros(4))
    rng = np.random.default_rng(3)
    out = np.empty(10)
    for stance in walker.legs:
        for x in _random_states(rng, 10):
            kernel_impact.impact(packed.re, packed.im, packed.par, packed.stance_index(stance), x, out)
            r = impact_map(walker, x[:2], x[2:], stance)
            dq = np.array([math.remainder(out[k] - r.q_after[k], 2 * math.pi) for k in range(2)])
            assert np.abs(dq).max() <= 1e-10
            assert np.abs(out[2:4] - r.qd_after).max() <= 1e-10 * max(1.0, np.abs(r.qd_after).max())
            assert np.abs(out[4:6] - r.impulse).max() <= 1e-10 * max(1.0, np.abs(r.impulse).max())
            assert np.abs(out[6:8] - r.old_stance_foot_velocity).max() <= 1e-10
            assert out[9] == pytest.approx(r.kinetic_energy_before - r.kinetic_energy_after, abs=1e-10)


def test_ten_step_walk_equals_the_reference_route(paper_models, paper_gait):
    walker, model = paper_models
    gait, constraint, x0 = paper_gait
    opts = SimulationOptions(steps=10)
    fast = simulate(walker, model, constraint, gait.controller, x0, "right", opts)
    ref = simulate(walker, model, constraint, gait.controller, x0, "right", replace(opts, backend="scipy"))
    assert fast.completed and ref.completed
    assert np.abs(fast.post_impact_states - ref.post_impact_states).max() <= 1e-8
    assert np.abs(fast.pre_impact_states - ref.pre_impact_states).max() <= 1e-8
    assert fast.t.shape == ref.t.shape and np.abs(fast.t - ref.t).max() <= 1e-10
    assert np.abs(fast.q - ref.q).max() <= 1e-8 and np.abs(fast.qd - ref.qd).max() <= 1e-8
    assert np.abs(fast.u - ref.u).max() <= 1e-7 and np.abs(fast.grf - ref.grf).max() <= 1e-6
    for a, b in zip(fast.steps, ref.steps, strict=True):
        assert a.duration == pytest.approx(b.duration, abs=1e-10)
        assert a.length == pytest.approx(b.length, abs=1e-10)
        assert a.cost_u4 == pytest.approx(b.cost_u4, rel=1e-8)
        assert np.allclose(a.impulse, b.impulse, atol=1e-9, rtol=0.0)


def test_passive_compass_walk_on_a_slope_equals_the_reference_route(compass_models):
    walker, model = compass_models
    opts = SimulationOptions(steps=6, min_swing_ahead=0.05, ignore_ground_pass=True, check_contact=False)
    x0 = np.array([-0.44, -math.pi / 2 + 0.22, 1.5, -1.1])
    fast = simulate(walker, model, None, Passive(), x0, "a", opts)
    ref = simulate(walker, model, None, Passive(), x0, "a", replace(opts, backend="scipy"))
    assert fast.completed and ref.completed
    assert np.abs(fast.post_impact_states - ref.post_impact_states).max() <= 1e-8
    assert fast.t.shape == ref.t.shape and np.abs(fast.q - ref.q).max() <= 1e-8


@pytest.mark.slow
def test_fixed_point_and_eigenvalues_equal_the_reference_route(paper_models):
    walker, _ = paper_models
    gait = default_gait()
    fast = analyse_gait(walker.design, gait, 2)
    ref = analyse_gait(walker.design, gait, 2, options=REFERENCE)
    assert fast.fixed_point is not None and ref.fixed_point is not None
    assert fast.fixed_point.converged and ref.fixed_point.converged
    assert np.abs(fast.fixed_point.z - ref.fixed_point.z).max() <= 1e-9
    eig_fast, eig_ref = np.array(fast.fixed_point.eigenvalue_pairs()), np.array(ref.fixed_point.eigenvalue_pairs())
    assert np.abs(eig_fast - eig_ref).max() <= 1e-6


# -- bad input: a named stop and a partial trajectory, on both routes, never a silent NaN or an unbounded run --


@pytest.mark.parametrize("backend", ["compiled", "scipy"])
def test_overflowing_velocity_stops_with_a_named_reason(paper_models, paper_gait, backend):
    walker, model = paper_models
    gait, constraint, x0 = paper_gait
    x = np.array(x0)
    x[3] = 1e200
    traj = simulate(walker, model, constraint, gait.controller, x, "right", SimulationOptions(backend=backend))
    assert traj.reason in (StopReason.NON_FINITE, StopReason.THETA_NOT_MONOTONIC, StopReason.INTEGRATOR)
    assert traj.reason is not StopReason.COMPLETED and traj.t.size >= 1 and len(traj.steps) == 1
    assert traj.detail


@pytest.mark.parametrize("backend", ["compiled", "scipy"])
def test_huge_gain_stops_with_a_named_reason_in_bounded_time(paper_models, paper_gait, backend):
    walker, model = paper_models
    _, constraint, x0 = paper_gait
    opts = SimulationOptions(backend=backend, max_integrator_steps=2000)
    traj = simulate(walker, model, constraint, ComputedTorque(1e14, 1e7), x0, "right", opts)
    assert traj.reason in (StopReason.NON_FINITE, StopReason.INTEGRATOR), traj.detail
    assert traj.t.size >= 1 and np.all(np.isfinite(traj.q))


@pytest.mark.parametrize("backend", ["compiled", "scipy"])
def test_singular_decoupling_stops_with_control(paper_models, backend):
    """A linear h_d whose slope equals b_1 / b_2 of (D^-1 B) at the start: the crank cannot steer y."""
    walker, model = paper_models
    x0 = np.array([0.5, -1.2, -5.0, -2.0])
    sample = model.terms(x0[:2], x0[2:], "right")[0]
    bu = np.linalg.solve(sample.mass_matrix, sample.input_matrix)
    slope, span = bu[0] / bu[1], -0.8
    theta_plus = x0[1]
    constraint = VirtualConstraint(theta_plus, theta_plus + span, (x0[0], x0[0] + slope * span))
    traj = simulate(walker, model, constraint, ComputedTorque(), x0, "right", SimulationOptions(backend=backend))
    assert traj.reason is StopReason.CONTROL, traj.detail
    assert "decoupling" in traj.detail


def test_vectorised_tabulation_configurations_equal_one_call_per_sample(paper_models):
    from biped_pin.dynamics.tabulated import _configurations

    walker, _ = paper_models
    grid = np.linspace(0.0, 2 * math.pi, 16, endpoint=False)
    for stance in walker.legs:
        fast = _configurations(walker, grid, stance)
        slow = np.array([walker.configuration(float(q), 0.0, stance) for q in grid])
        assert fast.shape == slow.shape and np.abs(fast - slow).max() <= 1e-12


def test_tangent_basis_equals_the_tangent_map(paper_models):
    from biped_pin.model.walker import tangent_basis, tangent_map

    walker, _ = paper_models
    for stance in walker.legs:
        q = walker.configuration(0.7, -1.3, stance)
        assert np.abs(tangent_basis(walker, q, stance) - tangent_map(walker, q, np.zeros(2), stance)[0]).max() <= 1e-14


def test_compiled_zero_dynamics_integrands_equal_the_python_loop(paper_models, paper_gait):
    walker, model = paper_models
    _, constraint, _ = paper_gait
    fast = zero_dynamics(walker, model, constraint, "right")
    ref = zero_dynamics(walker, model, constraint, "right", compiled=False)
    assert np.abs(fast.kappa - ref.kappa).max() <= 1e-12 * np.abs(ref.kappa).max()
    assert np.abs(fast.v_zero - ref.v_zero).max() <= 1e-12 * np.abs(ref.v_zero).max()
    assert fast.zeta2_star == pytest.approx(ref.zeta2_star, rel=1e-12)
    assert fast.step_time == pytest.approx(ref.step_time, rel=1e-12)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("change", [{"theta_dot_minus": -1e200}, {"femur_mass": 1e300}])
def test_optimiser_reports_an_overflowing_point_as_infeasible_with_the_reason(change):
    from biped_pin.optimization.problem import GaitProblem
    from biped_pin.optimization.shooting import evaluate
    from biped_pin.optimization.start import default_start

    problem = GaitProblem()
    ev = evaluate(problem, replace(default_start(problem), **change))
    assert ev.failure is not None and ("non-finite" in ev.failure or "finite numbers" in ev.failure)
    assert not ev.feasible(problem)


def test_kernel_cache_is_dropped_when_any_kernel_source_changes(tmp_path):
    """numba checks a cached function against its own file only; ensure_fresh ties the three."""
    from biped_pin.walking._kernel_cache import KERNEL_MODULES, ensure_fresh

    for name in KERNEL_MODULES:
        (tmp_path / f"{name}.py").write_text(f"# {name}\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    stale = cache / "kernel_step.walk_step-1.py311.nbi"
    stale.write_text("x")
    assert ensure_fresh(tmp_path) and not stale.exists()  # no stamp yet: dropped
    stale.write_text("x")
    assert not ensure_fresh(tmp_path) and stale.exists()  # sources unchanged: kept
    (tmp_path / "kernel.py").write_text("# kernel, edited\n")  # a callee's file changes
    assert ensure_fresh(tmp_path) and not stale.exists()


def test_every_module_with_compiled_kernels_is_in_the_cache_unit():
    """A module of njit functions left out of KERNEL_MODULES would keep a stale cache after a callee's edit."""
    from pathlib import Path

    from biped_pin.walking import _kernel_cache

    folder = Path(_kernel_cache.__file__).parent
    compiled = {path.stem for path in folder.glob("*.py") if "@njit" in path.read_text()}
    assert compiled == set(_kernel_cache.KERNEL_MODULES)
