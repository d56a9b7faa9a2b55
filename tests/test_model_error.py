"""Model error: the plant built from one design, the computed torque from another (the nominal design
a builder believes in). The compiled kernel against the reference route (the same walk to 1e-10 in
state), the controller given the plant's own model against no model (the same walk), and the
output dynamics' residual against its closed form (y'' + kd y' + kp y = the two models' difference).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from biped_pin.dynamics.tabulated import tabulate
from biped_pin.io.gait_toml import default_gait
from biped_pin.mechanism.design import paper_design
from biped_pin.model.walker_build import paper_walker
from biped_pin.stability.certificate import analyse_gait
from biped_pin.walking.control import ComputedTorque, control_torque, output
from biped_pin.walking.simulation import simulate
from biped_pin.walking.trajectory import SimulationOptions


@pytest.fixture(scope="module")
def setting():
    """The plant (femur +10 %, tibia -10 %), the nominal model, the default gait and its start."""
    nominal = paper_design()
    plant = replace(
        nominal, masses=replace(nominal.masses, femur=1.1 * nominal.masses.femur, tibia=0.9 * nominal.masses.tibia)
    )
    nominal_model = tabulate(paper_walker(nominal))
    gait = default_gait()
    a = analyse_gait(plant, gait, 1, fixed_point=False)
    return a, nominal_model, gait


def test_the_kernel_and_the_reference_route_walk_the_same_with_model_error(setting) -> None:
    a, nominal_model, gait = setting
    controller = replace(gait.controller, model=nominal_model)
    opts = SimulationOptions(steps=2, check_contact=False)  # walk on whatever the friction: compare the states
    fast, ref = (
        simulate(a.walker, a.model, a.constraint, controller, a.initial_state, a.stance, replace(opts, backend=b))
        for b in ("compiled", "scipy")
    )
    assert fast.reason is ref.reason and len(fast.post_impact_states) == 2, (fast.reason, ref.reason)
    np.testing.assert_allclose(fast.post_impact_states, ref.post_impact_states, atol=1e-10, rtol=0)
    np.testing.assert_allclose(fast.steps[0].peak_torque, ref.steps[0].peak_torque, rtol=1e-9)
    plain = simulate(a.walker, a.model, a.constraint, gait.controller, a.initial_state, a.stance, opts)
    assert np.max(np.abs(plain.post_impact_states - fast.post_impact_states)) > 1e-3  # the error acts


def test_the_plants_own_model_is_no_model_error(setting) -> None:
    a, _, gait = setting
    opts = SimulationOptions(steps=2)
    own = replace(gait.controller, model=a.model)
    walks = [
        simulate(a.walker, a.model, a.constraint, c, a.initial_state, a.stance, opts) for c in (gait.controller, own)
    ]
    assert walks[0].reason is walks[1].reason
    np.testing.assert_allclose(walks[0].post_impact_states, walks[1].post_impact_states, atol=1e-12, rtol=0)


def test_the_output_residual_is_the_difference_of_the_two_models(setting) -> None:
    a, nominal_model, gait = setting
    kp, kd = gait.controller.kp, gait.controller.kd
    controller = replace(gait.controller, model=nominal_model)
    rng = np.random.default_rng(3)
    c = a.constraint

    def drift_and_gain(model, q, qd, dh, ddh):
        """(lf, lg) of y'' = lf + lg u in ``model``: from two passive evaluations, u = 0 and the model's qdd at u."""
        sample, c_qd, grav, b = model.terms(q, qd, a.stance)
        a0 = -np.linalg.solve(sample.mass_matrix, c_qd + grav)
        bu = np.linalg.solve(sample.mass_matrix, b)
        return a0[0] - dh * a0[1] - ddh * qd[1] ** 2, bu[0] - dh * bu[1]

    for _ in range(5):
        theta = rng.uniform(min(c.theta_plus, c.theta_minus), max(c.theta_plus, c.theta_minus))
        q = np.array([c.evaluate(theta)[0] + rng.normal(0.0, 0.02), theta])
        qd = np.array([rng.normal(0.0, 3.0), rng.normal(-4.0, 0.5)])
        u, qdd, _ = control_torque(a.model, c, controller, q, qd, a.stance)
        y, yd, dh, ddh = output(c, q, qd)
        ydd = qdd[0] - dh * qdd[1] - ddh * qd[1] ** 2
        lf_p, lg_p = drift_and_gain(a.model, q, qd, dh, ddh)
        lf_n, lg_n = drift_and_gain(nominal_model, q, qd, dh, ddh)
        assert u == pytest.approx((-kp * y - kd * yd - lf_n) / lg_n, rel=1e-9)  # cancels the nominal model
        expected = -kp * y - kd * yd + (lf_p - lf_n) + (lg_p - lg_n) * u
        assert ydd == pytest.approx(expected, rel=1e-9, abs=1e-9)
        assert abs(ydd + kp * y + kd * yd) > 1e-3  # the residual is not zero


def test_a_controller_model_of_another_kind_is_refused() -> None:
    with pytest.raises(TypeError, match="controller.model"):
        ComputedTorque(model="nominal.toml")
