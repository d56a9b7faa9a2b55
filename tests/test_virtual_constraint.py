"""Bezier virtual constraint: derivatives, endpoints, monotonicity, degree checks, invariance helper."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biped_pin.errors import VirtualConstraintError
from biped_pin.stability.zero_dynamics import (
    impact_invariance_defect,
    invariant_end_slope,
    invariant_start_slope,
    make_impact_invariant,
)
from biped_pin.walking.virtual_constraint import VirtualConstraint, bezier_constraint


def test_derivatives_match_finite_differences(support):
    vc = bezier_constraint(
        support.crank_angle_plus, support.theta_plus, support.theta_minus, degree=5, start_slope=1.5, end_slope=6.0
    )
    h = 1e-6
    for theta in np.linspace(support.theta_plus, support.theta_minus, 9):
        value, d1, d2 = vc.evaluate(float(theta))
        plus, minus = vc.evaluate(float(theta) + h), vc.evaluate(float(theta) - h)
        assert d1 == pytest.approx((plus[0] - minus[0]) / (2 * h), rel=1e-7, abs=1e-7)
        assert d2 == pytest.approx((plus[1] - minus[1]) / (2 * h), rel=1e-6, abs=1e-6)


def test_endpoints_and_slopes_are_the_double_support_and_the_requested_ones(support):
    vc = bezier_constraint(
        support.crank_angle_plus, support.theta_plus, support.theta_minus, degree=4, start_slope=1.5, end_slope=6.0
    )
    assert vc.evaluate(support.theta_plus)[0] == pytest.approx(support.crank_angle_plus, abs=1e-14)
    assert vc.evaluate(support.theta_minus)[0] == pytest.approx(support.crank_angle_plus - math.pi, abs=1e-14)
    assert math.remainder(
        vc.evaluate(support.theta_minus)[0] - support.crank_angle_minus, 2 * math.pi
    ) == pytest.approx(0.0, abs=1e-12)
    assert vc.start_slope == pytest.approx(1.5) and vc.evaluate(support.theta_plus)[1] == pytest.approx(1.5)
    assert vc.end_slope == pytest.approx(6.0) and vc.evaluate(support.theta_minus)[1] == pytest.approx(6.0)


def test_degree_elevation_leaves_the_curve_unchanged(support):
    line = bezier_constraint(support.crank_angle_plus, support.theta_plus, support.theta_minus, degree=1)
    cubic = bezier_constraint(support.crank_angle_plus, support.theta_plus, support.theta_minus, degree=3)
    theta = np.linspace(support.theta_plus, support.theta_minus, 7)
    assert cubic.values(theta) == pytest.approx(line.values(theta), abs=1e-14)


def test_non_monotonic_h_d_is_rejected(support):
    a0 = support.crank_angle_plus
    bad = VirtualConstraint(support.theta_plus, support.theta_minus, (a0, a0 + 0.5, a0 - 2.0, a0 - math.pi))
    with pytest.raises(VirtualConstraintError, match="not strictly monotonic"):
        bad.check_monotonic()
    good = VirtualConstraint(support.theta_plus, support.theta_minus, (a0, a0 - 0.5, a0 - 2.0, a0 - math.pi))
    good.check_monotonic()
    assert good.monotonicity() > 0.0


def test_degree_below_the_conditions_is_rejected(support):
    with pytest.raises(VirtualConstraintError, match="degree >= 3"):
        bezier_constraint(
            support.crank_angle_plus, support.theta_plus, support.theta_minus, degree=2, start_slope=1.0, end_slope=5.0
        )
    with pytest.raises(VirtualConstraintError, match="at least 2"):
        VirtualConstraint(-1.0, -1.8, (0.0,))
    with pytest.raises(VirtualConstraintError, match="must differ"):
        VirtualConstraint(-1.0, -1.0, (0.0, -1.0))


def test_invariance_helpers_are_inverse_and_zero_the_defect(paper_models, support):
    walker, _ = paper_models
    q_minus = np.array([support.crank_angle_minus, support.theta_minus])
    start = invariant_start_slope(walker, q_minus, 40.0, "right")
    assert invariant_end_slope(walker, q_minus, start, "right") == pytest.approx(40.0, rel=1e-9)
    base = bezier_constraint(support.crank_angle_plus, support.theta_plus, support.theta_minus, degree=4)
    fixed = make_impact_invariant(walker, base, "right")
    assert abs(impact_invariance_defect(walker, fixed, "right")) <= 1e-9
    assert abs(impact_invariance_defect(walker, base, "right")) > 1.0  # the straight line is far from it
