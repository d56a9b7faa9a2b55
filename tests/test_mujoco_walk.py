"""The walking MJCF and a certified gait walked in MuJoCo with a controller built from MuJoCo's own dynamics.

References are biped_pin's own certificate of the gait (the full-order fixed point, its step time,
speed and dominant eigenvalue), computed here, never typed in. MuJoCo is part of the test extra.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

import biped_pin as bp
from biped_pin.app.mujoco_walk import per_step_contraction, walk_in_mujoco
from biped_pin.errors import MjcfError
from biped_pin.model.mjcf import FOOT_RADIUS, biped_mjcf
from biped_pin.model.mjcf_walking import WalkingContact


def test_walking_mjcf_has_point_feet_plastic_contact_and_implicitfast():
    settings = WalkingContact()
    text = biped_mjcf(walking=settings)
    m = mujoco.MjModel.from_xml_string(text)
    assert m.opt.timestep == 1e-4 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and m.npair == 2 and m.nu == 1
    assert not m.actuator_ctrllimited[0] and m.actuator_trnid[0, 0] == m.joint("crank").id
    np.testing.assert_array_equal(m.pair_solref[:, 1], settings.damping_ratio)
    assert settings.damping_ratio > 1.0  # plastic: over-damped, no rebound
    np.testing.assert_array_equal(m.pair_friction[:, 0], 0.65)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for leg in ("right", "left"):  # the foot point (sphere centre) is the contact point: dist = foot z
        geom = m.geom(f"{leg}_foot_geom_0")
        assert geom.size[0] == settings.foot_radius
        np.testing.assert_allclose(d.geom_xpos[geom.id], d.site(f"{leg}_foot").xpos, atol=1e-15)
    assert d.ncon == 2 and np.all(np.abs(d.contact.dist) < 1e-9)  # both feet touch at the reference pose
    # Only the pairs collide: no geom generates contacts dynamically.
    floor = ET.fromstring(text).find(".//geom[@name='floor']")
    assert floor.get("conaffinity") == "0"


def test_plain_export_is_unchanged_by_the_walking_variant():
    m = mujoco.MjModel.from_xml_string(biped_mjcf())
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and m.npair == 0
    assert m.geom("right_foot_geom_0").size[0] == FOOT_RADIUS and m.actuator_ctrllimited[0]


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [("damping_ratio", 0.0, "damping_ratio must be a positive"), ("time_constant", 1e-4, "below 2 time steps")],
)
def test_bad_walking_settings_are_named(field, value, message):
    with pytest.raises(MjcfError, match=message):
        WalkingContact(**{field: value})


@pytest.fixture(scope="module")
def certified():
    design, gait = bp.paper_design(), bp.default_gait()
    analysis = bp.analyse_gait(design, gait, steps=3)
    assert analysis.verdict == "stable"
    return design, gait, analysis


def _walk(certified, scale: float, steps: int):
    design, gait, analysis = certified
    x0 = np.array(analysis.fixed_point.state, float)
    x0[2:] *= scale
    return walk_in_mujoco(design, gait.virtual_constraint(design.geometry), gait.controller, x0, steps=steps)


@pytest.fixture(scope="module")
def nominal(certified):
    return _walk(certified, 1.0, 20)


@pytest.mark.slow
def test_the_certified_gait_walks_20_steps_in_mujoco(certified, nominal):
    """Regression bound, not the issue's target (see the next test): worst step within 1.2 %."""
    step = certified[2].orbit_step
    assert nominal.completed, f"MuJoCo walk stopped: {nominal.reason} after {len(nominal.steps)} steps"
    times = np.array([s.duration for s in nominal.steps])
    speeds = np.array([s.speed for s in nominal.steps])
    assert np.abs(times / step.duration - 1).max() < 0.012, times
    assert np.abs(speeds / step.speed - 1).max() < 0.012, speeds


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="measured (MuJoCo 4.2.0): step time 0.2915-0.2941 s against the certified 0.2939 s (-0.8 % .. +0.1 %), "
    "speed -0.1 % .. +0.9 %; the stance foot's soft contact slips at the end of each step (|F_T/F_N| reaches mu = "
    "0.65, where biped_pin's rigid foot needs 0.598) and loses contact in ~5 % of time steps (docs/interop.md)",
)
def test_the_certified_gait_walks_at_the_certified_step_time_and_speed_within_half_a_percent(certified, nominal):
    step = certified[2].orbit_step
    times = np.array([s.duration for s in nominal.steps])
    speeds = np.array([s.speed for s in nominal.steps])
    assert np.abs(times / step.duration - 1).max() < 0.005 and np.abs(speeds / step.speed - 1).max() < 0.005


@pytest.mark.slow
def test_a_velocity_perturbation_contracts_at_the_dominant_eigenvalue(certified, nominal):
    """-5 % of the post-impact velocities (+5 % slips at once: the default gait's friction margin is 0.05)."""
    eigenvalue = float(np.max(np.abs(certified[2].fixed_point.eigenvalues)))
    perturbed = _walk(certified, 0.95, 7)
    assert perturbed.completed, perturbed.reason
    steady = float(np.mean([s.duration for s in nominal.steps[5:]]))  # MuJoCo's own orbit
    rate = per_step_contraction(perturbed, steady, first=0, count=5)
    assert abs(rate - eigenvalue) < 0.02, f"MuJoCo contraction {rate:.4f} vs dominant eigenvalue {eigenvalue:.4f}"
