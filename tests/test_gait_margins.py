"""Margins of the gait problem and the robust mode: validation, each margin moving its constraint by
exactly its amount (both routes: evaluate() and the complex-step gradients), the nominal problem
unchanged, and the corner checks against the certificate's independently bisected mass-error limit."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from biped_pin.errors import OptimizationError
from biped_pin.io.gait_toml import default_gait
from biped_pin.mechanism.design import paper_design
from biped_pin.optimization.problem import MARGIN_RANGES, GaitPoint, GaitProblem
from biped_pin.optimization.robust import ROBUST_MARGINS, UncertaintySet, corner_checks, robust_problem
from biped_pin.optimization.shooting import evaluate
from biped_pin.optimization.shooting_gradients import OUTPUTS, shooting_gradients

#: The main job's nominal optimum (rounded): a point whose step completes.
POINT = GaitPoint(0.3292, 0.2, (0.01, 0.2139, 0.5537), -1.8237)
MARGINS = {
    "friction_margin": 0.1,
    "normal_force_margin": 0.2,
    "impulse_margin": 0.05,
    "clearance_margin": 0.003,
    "power_margin": 0.25,
}


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"friction_margin": -0.01}, "friction_margin"),
        ({"friction_margin": 0.7}, "friction_margin: 0.7 leaves no friction"),
        ({"normal_force_margin": 1.5}, "normal_force_margin"),
        ({"impulse_margin": math.nan}, "impulse_margin"),
        ({"clearance_margin": 0.2}, "clearance_margin"),
        ({"power_margin": 0.1}, "power_margin: needs a power limit"),
        ({"power_margin": 0.95, "max_power": 10.0}, "power_margin"),
        ({"friction_margin": "0.1"}, "friction_margin"),
    ],
)
def test_a_bad_margin_is_a_named_one_line_error(changes, message):
    with pytest.raises(OptimizationError, match=message) as err:
        GaitProblem(**changes)
    assert "\n" not in str(err.value)


def test_every_margin_has_a_range_and_defaults_to_zero():
    problem = GaitProblem()
    assert set(MARGIN_RANGES) == set(MARGINS)
    assert all(getattr(problem, name) == 0.0 for name in MARGIN_RANGES)
    # zero margins: the limits are the nominal ones, exactly
    assert problem.friction_limit == problem.mu and problem.normal_force_limit == problem.min_normal_force
    assert problem.impulse_limit == 0.0 and problem.clearance_limit == problem.min_clearance


@pytest.fixture(scope="module")
def two_evaluations():
    nominal = GaitProblem(max_power=40.0)
    margined = replace(nominal, **MARGINS)
    return nominal, margined, evaluate(nominal, POINT), evaluate(margined, POINT)


def test_each_margin_moves_its_constraint_by_exactly_its_amount(two_evaluations):
    nominal, margined, a, b = two_evaluations
    assert a.failure is None and b.failure is None
    assert b.cost == a.cost and b.max_friction_ratio == a.max_friction_ratio  # the same step
    weight = nominal.total_mass * nominal.design.gravity
    f_n = a.impulse[1]
    expected = {
        "friction": 0.1,
        "impact_friction": 0.1 * f_n,
        "normal_force": 0.2 * weight,
        "impact_normal_impulse": 0.05 * nominal.total_mass * nominal.walking_rate,
        "clearance": 0.003,
        "power": 0.25 * 40.0,
    }
    for name, shift in expected.items():
        assert a.margins[name] - b.margins[name] == pytest.approx(shift, rel=1e-12, abs=1e-14), name
    # and against the raw measurements: margin = limit - what the step needs
    assert b.margins["friction"] == pytest.approx(0.65 - 0.1 - a.max_friction_ratio, abs=1e-15)
    assert b.margins["impact_friction"] == pytest.approx(0.55 * f_n - abs(a.impulse[0]), abs=1e-15)


def test_the_gradient_route_has_the_same_margins(two_evaluations):
    _, margined, _, b = two_evaluations
    values, _ = shooting_gradients(margined, POINT)
    for name in ("friction", "normal_force", "impact_normal_impulse", "impact_friction", "clearance", "power"):
        assert values[OUTPUTS.index(name)] == pytest.approx(b.margins[name], rel=1e-9, abs=1e-10), name


def test_the_robust_preset_changes_only_the_margins():
    nominal = GaitProblem()
    robust = robust_problem(nominal)
    assert {k: getattr(robust, k) for k in ROBUST_MARGINS} == ROBUST_MARGINS
    assert replace(robust, **dict.fromkeys(ROBUST_MARGINS, 0.0)) == nominal
    assert robust.friction_limit == pytest.approx(0.55, abs=1e-15)
    with pytest.raises(OptimizationError, match="robust preset does not fit"):
        robust_problem(GaitProblem(mu=0.08))


def test_corner_checks_find_the_certificates_mass_error_limit():
    """The default gait survives femur and tibia x1.061 with the nominal controller and slips at x1.066
    (its certificate's bisection, README): a x1.1 corner must fail on a slip and a x0.9 corner pass."""
    design, gait = paper_design(), default_gait()
    checks = corner_checks(design, gait, UncertaintySet(mass_error=0.1, mu_low=0.65, ground=0.0005, steps=8))
    by_factor = {(c.mass_factor, c.ground): c for c in checks}
    assert sorted(by_factor) == [(0.9, -0.0005), (0.9, 0.0005), (1.1, -0.0005), (1.1, 0.0005)]
    for g in (-0.0005, 0.0005):
        light, heavy = by_factor[(0.9, g)], by_factor[(1.1, g)]
        assert light.certified and light.failure == "" and light.spectral_radius < 1.0
        assert not heavy.certified and "slip" in heavy.failure
    assert np.isfinite(by_factor[(0.9, 0.0005)].orbit_friction_ratio)


def test_a_bad_uncertainty_set_is_a_named_error():
    for changes, name in (({"mass_error": 1.0}, "mass_error"), ({"mu_low": 0.0}, "mu_low"), ({"steps": 1}, "steps")):
        with pytest.raises(OptimizationError, match=f"uncertainty.{name}"):
            UncertaintySet(**changes)


def test_a_binding_friction_margin_lowers_the_optimums_friction_ratio():
    """Masses fixed, cubic h_d, 0.58 m/s: the nominal optimum needs |F_T/F_N| 0.398; with a margin of
    0.28 (limit 0.37) the optimum moves to the limit, at a higher cost (measured 0.642 -> 0.699)."""
    from biped_pin.optimization.solve import optimize

    rate = 0.58
    problem = GaitProblem(
        walking_rate=rate, steps_per_s=rate / 0.245, fixed_masses=(0.3292, 0.2), degree=3, tolerance=1e-5
    )
    nominal = optimize(problem, max_iter=30)
    margined = replace(problem, friction_margin=0.28)
    robust = optimize(margined, x0=nominal.point, max_iter=30)
    assert nominal.success and robust.success
    limit = margined.friction_limit
    assert nominal.evaluation.max_friction_ratio > limit + 0.02  # the margin binds
    assert robust.evaluation.max_friction_ratio <= limit + margined.tolerance
    assert "friction" in robust.active_constraints()
    assert robust.evaluation.cost > nominal.evaluation.cost
