"""Shared fixtures: built models are expensive, so build them once per session."""

from __future__ import annotations

import math
import signal
from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

from biped_pin.dynamics.tabulated import tabulate
from biped_pin.mechanism.composition import design_double_support
from biped_pin.mechanism.design import paper_geometry
from biped_pin.model.compass_gait import compass_gait_walker
from biped_pin.model.walker_build import paper_walker
from biped_pin.stability.zero_dynamics import invariant_start_slope
from biped_pin.walking.virtual_constraint import VirtualConstraint

SLOPE = math.radians(3.0)


#: The paper's step length [m]: 0.49 m/s at 2 steps/s (Sec. IV-B).
PAPER_STEP = 0.245


@pytest.fixture(scope="session")
def walker():
    """The paper's biped as a walker (closed-form kinematics, Pinocchio model)."""
    return paper_walker()


@pytest.fixture(scope="session")
def support():
    """The paper's level double support at its 0.245 m step."""
    return design_double_support(paper_geometry(), PAPER_STEP)


@pytest.fixture(scope="session")
def paper_models():
    """(walker, tabulated model) of the paper's biped on level ground."""
    walker = paper_walker()
    return walker, tabulate(walker)


@pytest.fixture(scope="session")
def compass_models():
    """(walker, tabulated model) of the default compass gait on a 3 deg slope."""
    walker = compass_gait_walker()
    return walker, tabulate(walker).with_slope(SLOPE)


@pytest.fixture(scope="session")
def invariant_compass_constraint(compass_models):
    """A degree-5 h_d for the actuated compass gait on 3 deg, impact-invariant by construction.

    Symmetric double support with half inter-leg angle 0.25 rad; end slope -0.6; alpha_1 from
    the invariance condition; interior points keep the swing foot above ground for s > 0.55.
    """
    walker, _ = compass_models
    half = 0.25
    theta_plus, theta_minus = -math.pi / 2 + half, -math.pi / 2 - half
    q_plus, q_minus = -2 * half, 2 * half
    span, degree, end_slope = theta_minus - theta_plus, 5, -0.6
    start = invariant_start_slope(walker, np.array([q_minus, theta_minus]), end_slope, "a")
    alphas = (q_plus, q_plus + start * span / degree, 0.35, 0.3875, q_minus - end_slope * span / degree, q_minus)
    return VirtualConstraint(theta_plus, theta_minus, alphas)


@pytest.fixture
def time_limit() -> Iterator[None]:
    """Fails the test with TimeoutError after 20 s instead of letting it hang (a blocked read or wait)."""

    def expire(signum, frame):
        raise TimeoutError("the test blocked for 20 s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(20)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


# Hypothesis: a small, derandomised CI profile (tests/test_fuzz.py); scripts/fuzz.py runs >= 10,000.
settings.register_profile(
    "biped_pin-ci",
    deadline=None,
    derandomize=True,
    print_blob=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.load_profile("biped_pin-ci")
