"""Exact gradients of the optimisation's one-step shooting against central differences of evaluate()."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from biped_pin.optimization import GaitPoint, GaitProblem, default_start, evaluate
from biped_pin.shooting_gradients import OUTPUTS, shooting_gradients

# Tight inner tolerances so that central differences resolve 1e-6 relative.
PROBLEM = GaitProblem(rtol=1e-12, atol=1e-12)


def _outputs(problem: GaitProblem, x: np.ndarray) -> np.ndarray:
    ev = evaluate(problem, x)
    merged = {**ev.residuals, **ev.margins}
    return np.array([merged[name] for name in OUTPUTS])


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
    x = point.vector(PROBLEM)
    assert np.abs(values - _outputs(PROBLEM, x)).max() <= 1e-9  # the kernel chain is evaluate()'s chain
    fd = np.zeros_like(jac)
    for j in range(x.size):
        h = 1e-5 * max(abs(x[j]), 0.1)
        e = np.zeros(x.size)
        e[j] = h
        fd[:, j] = (_outputs(PROBLEM, x + e) - _outputs(PROBLEM, x - e)) / (2 * h)
    for row in range(len(OUTPUTS)):
        scale = np.abs(jac[row]).max()
        assert scale > 0.0
        assert np.abs(jac[row] - fd[row]).max() <= 1e-6 * scale, (OUTPUTS[row], jac[row], fd[row])
