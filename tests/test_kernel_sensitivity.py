"""Exact (complex-step, event-corrected) sensitivities of the one-step map against central differences."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from biped_pin.io.gait_toml import default_gait
from biped_pin.stability.poincare import ReturnMap
from biped_pin.stability.start_state import initial_state
from biped_pin.stability.zero_dynamics import zero_dynamics
from biped_pin.walking.compiled_simulation import packed_for, step_map
from biped_pin.walking.control import Passive
from biped_pin.walking.kernel_sensitivity import step_jacobian
from biped_pin.walking.kernel_step import OUT_TOUCHDOWN
from biped_pin.walking.trajectory import SimulationOptions

OPTS = SimulationOptions(steps=1, rtol=1e-12, atol=1e-12, check_contact=False)  # as the optimiser's inner step


def _central(fn, x0, rel=1e-6):
    """Central differences of fn (returning (values, scalar)) at x0, steps rel * max(1, |x_k|)."""
    cols, dts = [], []
    for k in range(x0.size):
        h = rel * max(1.0, abs(x0[k]))
        e = np.zeros(x0.size)
        e[k] = h
        (a, ta), (b, tb) = fn(x0 + e), fn(x0 - e)
        cols.append((a - b) / (2 * h))
        dts.append((ta - tb) / (2 * h))
    return np.column_stack(cols), np.array(dts)


@pytest.fixture(scope="module")
def paper_case(paper_models):
    walker, model = paper_models
    gait = default_gait()
    constraint = gait.virtual_constraint(walker.design.geometry)
    zd = zero_dynamics(walker, model, constraint, "right")
    x0 = initial_state(model, constraint, gait, "right", zd)
    return packed_for(model, constraint, gait.controller, OPTS, x0), x0


def test_one_step_jacobian_equals_central_differences_at_three_states(paper_case):
    packed, x0 = paper_case

    def stepper(stance):
        def step(x):
            code, _, t_end, imp = step_map(packed, x, stance)
            assert code == OUT_TOUCHDOWN
            return np.array(imp[:4]), t_end

        return step

    # The gait's start, the state one step later (left stance), and a perturbed start off the surface.
    cases = [(x0, "right"), (stepper("right")(x0)[0], "left"), (x0 + np.array([0.01, 0.0, 0.3, -0.05]), "right")]
    for x, stance in cases:
        step = stepper(stance)
        x_next, jac, t_end, dt = step_jacobian(packed, x, stance)
        jac_fd, dt_fd = _central(step, x)
        assert np.abs(x_next - step(x)[0]).max() <= 1e-14
        assert np.abs(jac - jac_fd).max() <= 1e-6 * np.abs(jac).max()
        assert np.abs(dt - dt_fd).max() <= 1e-6 * np.abs(dt).max()
        assert np.abs(dt).max() > 1e-3  # the event time moves: its correction is not negligible


def test_return_map_jacobian_from_sensitivities_equals_central_differences(paper_models, paper_case):
    walker, model = paper_models
    gait = default_gait()
    constraint = gait.virtual_constraint(walker.design.geometry)
    _, x0 = paper_case
    rm = ReturnMap(walker, model, constraint, gait.controller, "right", OPTS, constraint.theta_plus)
    z = np.array([x0[0], x0[2], x0[3]])
    exact = rm.jacobian(z, method="sensitivity")
    fd = rm.jacobian(z, method="central")
    assert np.abs(exact - fd).max() <= 1e-6 * np.abs(exact).max()
    assert np.array_equal(rm.jacobian(z), exact)  # the default on the compiled route


def test_passive_compass_return_map_jacobian_on_a_slope(compass_models):
    walker, model = compass_models
    opts = SimulationOptions(steps=1, min_swing_ahead=0.05, ignore_ground_pass=True, check_contact=False)
    opts = replace(opts, rtol=1e-12, atol=1e-12)
    z = np.array([-0.54205736, 0.71500964, -1.09238359])
    rm = ReturnMap(walker, model, None, Passive(), "a", opts, q_m_reference=-math.pi / 2 + 0.27)
    exact = rm.jacobian(z, method="sensitivity")
    fd = rm.jacobian(z, method="central")
    assert np.abs(exact - fd).max() <= 1e-6 * np.abs(exact).max()


def test_sensitivity_needs_the_compiled_route(paper_models):
    walker, model = paper_models
    gait = default_gait()
    constraint = gait.virtual_constraint(walker.design.geometry)
    rm = ReturnMap(walker, model, constraint, gait.controller, "right", replace(OPTS, backend="scipy"), 0.0)
    with pytest.raises(ValueError, match="compiled route"):
        rm.jacobian(np.zeros(3), method="sensitivity")
