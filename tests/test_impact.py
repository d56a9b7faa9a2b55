"""Impact map of the paper's biped: two routes, conservation laws, relabeling, upstream trap."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from biped_pin.dynamics.impact import angular_momentum_change, impact_map, relabel
from biped_pin.dynamics.reduced import stance_contact

PAPER_STEP = 0.245  # [m]


PRE_IMPACT_VELOCITIES = [(-2 * np.pi, -1.5), (-4.0, -2.5), (-8.0, -0.7)]  # [rad/s], forward walking


@pytest.mark.parametrize("qd", PRE_IMPACT_VELOCITIES)
@pytest.mark.parametrize("stance", ["right", "left"])
def test_impact_stops_the_new_stance_foot_and_keeps_loops_closed(walker, support, qd, stance):
    r = impact_map(walker, [support.crank_angle_minus, support.theta_minus], qd, stance)
    assert np.abs(r.new_stance_foot_velocity).max() <= 1e-10, f"qd = {qd}, stance {stance}"
    assert r.closure_velocity_residual <= 1e-10
    scale = max(1.0, abs(r.kinetic_energy_before))
    # Plastic impact: angular momentum about the contact conserved, kinetic energy lost.
    assert abs(angular_momentum_change(walker, r)) <= 1e-10 * scale
    assert r.kinetic_energy_after <= r.kinetic_energy_before + 1e-12
    assert r.stance_after != r.stance_before


@pytest.mark.parametrize("qd", PRE_IMPACT_VELOCITIES)
def test_pinocchio_and_paper_block_routes_agree(walker, support, qd):
    q = [support.crank_angle_minus, support.theta_minus]
    a = impact_map(walker, q, qd, "right", method="pinocchio")
    b = impact_map(walker, q, qd, "right", method="reduced")
    assert np.abs(a.v_after - b.v_after).max() <= 1e-10 * max(1.0, np.abs(a.v_after).max())
    assert np.abs(a.impulse - b.impulse).max() <= 1e-10 * max(1.0, np.abs(a.impulse).max())
    assert a.qd_after == pytest.approx(b.qd_after, abs=1e-10)


def test_relabeling_matches_the_composition_and_applied_twice_is_identity(walker, support):
    r = impact_map(walker, [support.crank_angle_minus, support.theta_minus], (-2 * np.pi, -1.5), "right")
    # q_i -> q_i + pi, q_m -> the old swing femur angle (theta^+).
    assert r.q_after[0] == pytest.approx(support.crank_angle_plus, abs=1e-12)
    assert r.q_after[1] == pytest.approx(support.theta_plus, abs=1e-12)
    q_back, qd_back = relabel(walker, r.q_full, r.v_after, "right")
    q_twice, qd_twice = relabel(walker, r.q_full, r.v_after, "left")
    q_again, qd_again = relabel(walker, walker.configuration(*q_twice, "left"), r.v_after, "right")
    assert q_again == pytest.approx(q_back, abs=1e-12)
    assert qd_again == pytest.approx(qd_back, abs=1e-12)
    assert np.remainder(q_twice[0] - q_back[0], 2 * np.pi) == pytest.approx(np.pi, abs=1e-12)


def test_validity_flags_at_the_design_touchdown(walker, support):
    """The flags against what they claim: the cone flips at mu = |F_T/F_N| of the impulse, and the
    old stance foot's velocity is Pinocchio's frame velocity after the impact."""
    q_minus, qd_minus = [support.crank_angle_minus, support.theta_minus], (-2 * np.pi, -1.5)
    r = impact_map(walker, q_minus, qd_minus, "right")
    assert r.normal_impulse_positive and r.impulse[1] > 0.0
    ratio = abs(r.impulse[0]) / r.impulse[1]
    assert ratio > 1e-3  # a tangential impulse exists, so the cone can be too narrow
    assert impact_map(walker, q_minus, qd_minus, "right", mu=1.01 * ratio).in_friction_cone
    assert not impact_map(walker, q_minus, qd_minus, "right", mu=0.99 * ratio).in_friction_cone
    data = walker.model.createData()
    pin.forwardKinematics(walker.model, data, r.q_full, r.v_after)
    foot = pin.getFrameVelocity(walker.model, data, walker.foot_frames["right"], pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    assert r.old_stance_foot_velocity == pytest.approx(foot.linear[[0, 2]], abs=1e-12)
    assert r.old_stance_lifts_off and foot.linear[2] > 0.0  # the design's touchdown lifts the old foot


def test_upstream_constraint_model_impulse_overload_leaves_closure_velocity(walker, support):
    """Regression record (docs: *Dynamics, walking and stability*): with pin 4.1.0, impulseDynamics' constraint-model
    overload leaves a relative velocity across the two-joint loop closures. If this test fails,
    upstream behaviour changed: re-check it and consider using that overload."""
    r = impact_map(walker, [support.crank_angle_minus, support.theta_minus], (-2 * np.pi, -1.5), "right")
    model = walker.model
    data = model.createData()
    models = pin.StdVec_RigidConstraintModel(list(walker.closures) + [stance_contact(walker, r.q_full, "left")])
    datas = pin.StdVec_RigidConstraintData([cm.createData() for cm in models])
    pin.initConstraintDynamics(model, data, models, datas)
    v_plus = pin.impulseDynamics(
        model, data, r.q_full, r.v_before, models, datas, 0.0, pin.ProximalSettings(1e-14, 1e-8, 200)
    )
    pin.computeJointJacobians(model, data, r.q_full)
    from biped_pin.model.walker import constraint_rows

    jc, _ = constraint_rows(walker, data, None)
    closure_velocity = np.abs(jc @ v_plus).max()
    assert closure_velocity > 1e-3, (
        f"pin {pin.__version__}: constraint-model impulseDynamics now closes the loops "
        f"(residual {closure_velocity:.2e} m/s); upstream changed"
    )
    assert np.abs(jc @ r.v_after).max() <= 1e-10  # ours does
