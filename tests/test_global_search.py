"""The global search of the zero-dynamics family against the reference zero dynamics, member by member."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biped_pin.errors import OptimizationError
from biped_pin.mechanism.composition import design_double_support
from biped_pin.optimization.discovery import swing_clearance_along
from biped_pin.optimization.global_search import (
    SearchSpace,
    clearance_of,
    family_grid,
    monotone_cubic_grid,
    search_family,
    seeded_progress,
)
from biped_pin.optimization.problem import GaitPoint, GaitProblem
from biped_pin.optimization.shooting import scaled_models
from biped_pin.stability.zero_dynamics import zero_dynamics
from biped_pin.walking.virtual_constraint import crank_progress_constraint

#: Relative tolerance of the batched zero dynamics against the reference (same rules, same grid;
#: the two differ by the order of floating-point sums only).
RTOL = 1e-9


def _reference(problem: GaitProblem, support, progress, masses) -> tuple[float, float]:
    walker, model = scaled_models(problem, GaitPoint(*masses, tuple(progress), -1.0))
    zd = zero_dynamics(walker, model, crank_progress_constraint(support, progress), walker.other(problem.stance), 301)
    return zd.step_time, zd.theta_dot_minus


def test_family_grid_equals_the_reference_zero_dynamics_for_every_shape_and_mass() -> None:
    problem = GaitProblem(degree=3)
    support = problem.double_support()
    progress = np.array([[0.2, 0.5], [0.05, 0.3], [0.9, 0.6]])  # (0.9, 0.6): monotone, not ordered
    masses = np.array([[1.478, 0.468], [0.5, 0.3], [3.0, 2.0]])
    grid = family_grid(problem, support, progress, masses, "left")
    for s, shape in enumerate(progress):
        for k, pair in enumerate(masses):
            t_ref, w_ref = _reference(problem, support, shape, pair)
            assert grid.step_time[s, k] == pytest.approx(t_ref, rel=RTOL), (shape, pair)
            assert grid.theta_dot_minus[s, k] == pytest.approx(w_ref, rel=RTOL), (shape, pair)


def test_clearance_of_equals_swing_clearance_along() -> None:
    problem = GaitProblem(degree=3)
    support = problem.double_support()
    progress = np.array([[0.2, 0.5], [0.6, 0.95]])
    ref = [swing_clearance_along(problem, crank_progress_constraint(support, p)) for p in progress]
    np.testing.assert_allclose(clearance_of(problem, support, progress), ref, rtol=0, atol=1e-12)


def test_monotone_cubic_grid_holds_exactly_the_monotone_cubics() -> None:
    progress, radius = monotone_cubic_grid(13)
    s = np.linspace(0.0, 1.0, 401)
    for f1, f2 in progress:  # the derivative of the cubic Bezier (0, f1, f2, 1) is >= 0
        d = 3 * ((1 - s) ** 2 * f1 + 2 * s * (1 - s) * (f2 - f1) + s**2 * (1 - f2))
        assert d.min() >= -1e-9, (f1, f2)
    assert np.any(progress[:, 0] > progress[:, 1])  # the set is larger than the ordered one
    assert radius == pytest.approx((4.0 / 3.0) / 12 / math.sqrt(2.0))


def test_search_finds_the_brute_force_grids_slowest_and_fastest_gait() -> None:
    """The search's coverage against a brute-force loop of the reference over the same small case."""
    problem = GaitProblem(degree=3, fixed_masses=(1.478, 0.468))
    space = SearchSpace(cubic_points=5, degrees=(4,), samples_per_degree=3, step_lengths=2, shortest_step=0.8)
    found = search_family(problem, space)
    assert found.coverage.cubic_fraction == 1.0
    cubic, _ = monotone_cubic_grid(5)
    rng = np.random.default_rng(space.seed)
    shapes = [*cubic, *seeded_progress(4, 3, rng)]
    brute = []
    for length in found.step_lengths:
        support = design_double_support(problem.design.geometry, length)
        for shape in shapes:
            t, w = _reference(problem, support, shape, problem.fixed_masses)
            clear = swing_clearance_along(problem, crank_progress_constraint(support, shape))
            lo, hi = problem.theta_dot_bounds
            if math.isfinite(t) and clear > problem.clearance_limit and lo <= w <= hi:
                brute.append(length / t)
    assert brute, "the small case must have periodic gaits"
    assert len(found.gaits) == len(brute)
    assert found.slowest().walking_rate == pytest.approx(min(brute), rel=RTOL)
    assert found.fastest().walking_rate == pytest.approx(max(brute), rel=RTOL)


def test_bad_search_space_is_a_named_error() -> None:
    with pytest.raises(OptimizationError, match="search.samples"):
        SearchSpace(samples=300)
