"""Exact gradients of the optimisation's one-step shooting against central differences of evaluate()."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from biped_pin.errors import OptimizationError
from biped_pin.optimization.problem import GaitPoint, GaitProblem
from biped_pin.optimization.shooting import evaluate
from biped_pin.optimization.shooting_gradients import OUTPUTS, shooting_gradients
from biped_pin.optimization.solve import optimize
from biped_pin.optimization.start import default_start

# Tight inner tolerances so that central differences resolve 1e-6 relative.
PROBLEM = GaitProblem(rtol=1e-12, atol=1e-12)


ROWS = [name for name in OUTPUTS if name != "power"]  # no power limit in PROBLEM: its margin is inf


def _outputs(problem: GaitProblem, x: np.ndarray) -> np.ndarray:
    ev = evaluate(problem, x)
    merged = {"cost": ev.cost, **ev.residuals, **ev.margins}
    return np.array([merged[name] for name in ROWS])


def _points(problem: GaitProblem) -> list[GaitPoint]:
    start = default_start(problem)
    progress = np.array(start.crank_progress)
    return [
        start,
        replace(start, femur_mass=0.38, tibia_mass=0.17, crank_progress=tuple(progress * 0.9)),
        replace(start, femur_mass=0.33, tibia_mass=0.2, theta_dot_minus=start.theta_dot_minus * 0.95),
    ]


@pytest.mark.parametrize("k", [0, 1, 2])
def test_shooting_gradients_equal_central_differences_at_three_points(k):
    point = _points(PROBLEM)[k]
    values, jac = shooting_gradients(PROBLEM, point)
    rows = [OUTPUTS.index(name) for name in ROWS]
    values, jac = values[rows], jac[rows]
    x = point.vector(PROBLEM)
    ref = _outputs(PROBLEM, x)
    assert np.abs(values - ref).max() <= 1e-9 * max(1.0, np.abs(ref).max())  # evaluate()'s chain
    fd = np.zeros_like(jac)
    for j in range(x.size):
        h = 1e-5 * max(abs(x[j]), 0.1)
        e = np.zeros(x.size)
        e[j] = h
        fd[:, j] = (_outputs(PROBLEM, x + e) - _outputs(PROBLEM, x - e)) / (2 * h)
    for row, name in enumerate(ROWS):
        scale = np.abs(jac[row]).max()
        assert scale > 0.0
        assert np.abs(jac[row] - fd[row]).max() <= 1e-6 * scale, (name, jac[row], fd[row])


def test_optimiser_with_exact_gradients_reaches_the_forward_difference_optimum():
    """Same problem, both gradient modes: both succeed, the costs agree to SLSQP's tolerance
    (ftol = problem.tolerance on the scaled cost) and exact gradients need fewer evaluations."""
    problem = GaitProblem(fixed_masses=(0.333, 0.2), degree=3, tolerance=1e-6)
    fwd = optimize(problem, gradients="forward")
    exact = optimize(problem, gradients="exact")
    assert fwd.success and exact.success
    assert exact.evaluation.cost == pytest.approx(fwd.evaluation.cost, rel=1e-5)
    assert exact.evaluations < fwd.evaluations
    with pytest.raises(OptimizationError, match="gradients"):
        optimize(problem, gradients="central")
