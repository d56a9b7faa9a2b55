r"""The push scenarios' pushed steps (:mod:`biped_pin.optimization.push_scenarios`): measured and differentiated.

A scenario iota [N s] starts from the orbit's post-impact state x^+ with the velocity jump of the
impulse (iota, 0) at the base origin, the stance foot pinned
(:func:`~biped_pin.walking.kernel_door.push_jump_of`: exactly the walks' push at a step's start),
and walks one full-order closed-loop step with the contact checks off (every limit is a margin,
as in the nominal step). Its margins, over the step's samples (every ``sample_dt`` and the last
state): the largest |F_T/F_N| and the smallest F_N against the problem's limits, and CG1 from the
smallest ``m = direction * theta_dot`` (direction: the sign of theta^- - theta^+) and the floor
f = |theta_dot_bounds[1]| as (m |m| - f^2) / 2 [rad^2/s^2]: in the units of the kinetic energy the
step has left at its slowest, so linear in the push near a reversal (m itself goes as a square root
there, and SLSQP's linear model of it overshoots).

When the pushed step reverses (theta_dot reaches 0 at theta_s: the kernel stops there), the CG1
margin goes on below -floor by the zero dynamics (:mod:`biped_pin.stability.zero_dynamics`): with
:math:`\zeta_2 = \sigma_2^2/2` and :math:`d\zeta_2/d\theta = \dot\sigma_2/\kappa`,
:math:`\zeta_2(\theta) = \int_{\theta_s}^{\theta} \dot\sigma_2/\kappa\,d\xi` on the surface, its
deficit :math:`D = -\min\zeta_2` over [theta_s, theta^-] is what the step lacked, and the margin is
:math:`m = -|\kappa_{top}|\sqrt{2D}`: the smallest theta_dot continued through 0 (a passing
step has :math:`m = |\kappa_{top}|\sqrt{2 S}` with its surplus S; the margin is then
:math:`\pm\kappa_{top}^2 S` - f^2/2 on both sides), so SLSQP sees a backward push's
reversal as a continuous shortfall, not a wall. Such a step has no exact gradient (the complex
step follows a step that ends in a touchdown): the optimiser takes forward differences there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import cumulative_trapezoid

from biped_pin.dynamics.tabulated import TabulatedModel
from biped_pin.optimization.problem import GaitProblem
from biped_pin.walking.kernel import Packed
from biped_pin.walking.kernel_door import StepResult, push_jump_of, sample, step_derivative, walk_step
from biped_pin.walking.kernel_step import OUT_THETA, OUT_TOUCHDOWN
from biped_pin.walking.virtual_constraint import VirtualConstraint

FloatArray = NDArray[np.float64]
Array = NDArray[np.inexact]

#: Points of the zero-dynamics integral past a reversal (theta_s to theta^-).
_REVERSAL_GRID: int = 201


def cabs(z: Any) -> Any:  # returns z's kind: an array or a number
    """|z| for real z, and its complex-step extension (sign of the real part) for complex z."""
    return z * np.sign(np.real(z))


def friction_margin_of(problem: GaitProblem, grf: NDArray[Any]) -> Any:
    """mu' - max |F_T/F_N| over the rows of ``grf`` (n, 2), or the cone's min (mu' F_N - |F_T|) / (M g) where
    F_N <= 0 somewhere (real or complex step; the extremum picked by the real part)."""
    normal = grf[:, 1]
    if np.all(np.real(normal) > 0.0):
        ratio = cabs(grf[:, 0]) / normal
        return problem.friction_limit - ratio[np.argmax(np.real(ratio))]
    cone = problem.friction_limit * normal - cabs(grf[:, 0])
    return cone[np.argmin(np.real(cone))] / problem.scales()["normal_force"]


def cg1_floor(problem: GaitProblem) -> float:
    """The smallest |theta_dot| a pushed step keeps [rad/s]: the problem's own floor on theta_dot^-."""
    return -problem.theta_dot_bounds[1]


def _direction(constraint: VirtualConstraint) -> float:
    return 1.0 if constraint.theta_minus - constraint.theta_plus >= 0.0 else -1.0


@dataclass(frozen=True)
class PushedStep:
    """One scenario's real pushed step.

    Attributes:
        push: The impulse along x [N s].
        start: x^+ with the push's velocity jump (4,).
        step: The kernel's step from it.
        times: Sample times (n,) [s].
        states, u, grf: The samples at ``times`` and at the step's end (n + 1, ...).
    """

    push: float
    start: Array
    step: StepResult
    times: FloatArray
    states: Array
    u: Array
    grf: Array

    @property
    def touchdown(self) -> bool:
        """The step ended in a touchdown."""
        return self.step.outcome == OUT_TOUCHDOWN


def pushed_steps(problem: GaitProblem, packed: Packed, post: Array) -> tuple[PushedStep, ...]:
    """Every scenario's pushed step from the orbit's post-impact state ``post`` (``packed``: the step's model)."""
    runs = []
    for push in problem.push_scenarios:
        start = push_jump_of(packed, problem.stance, post, (push, 0.0))
        step = walk_step(packed, problem.stance, 0.0, start)
        times = np.arange(0.0, step.t_end, problem.sample_dt)
        states, u, grf = sample(
            packed,
            problem.stance,
            times,
            step.seg_t,
            step.seg_h,
            step.seg_y,
            step.seg_f,
            step.n_seg,
            step.n_first,
            step.x_end,
        )
        runs.append(PushedStep(push, start, step, times, states, u, grf))
    return tuple(runs)


def _measures(problem: GaitProblem, direction: float, states: NDArray[Any], grf: NDArray[Any]) -> dict[str, Any]:
    """One pushed step's margins by measure name (real or complex-step samples)."""
    normal = grf[:, 1]
    rate = direction * states[:, 3]
    return {
        "friction": friction_margin_of(problem, grf),
        "normal_force": normal[np.argmin(np.real(normal))] - problem.normal_force_limit,
        "cg1": cg1_margin(problem, rate[np.argmin(np.real(rate))]),
    }


def cg1_margin(problem: GaitProblem, smallest: Any) -> Any:
    """(m |m| - floor^2) / 2 [rad^2/s^2] of the smallest theta_dot m along the walking direction (real or
    complex step): in the units of the kinetic energy it measures, linear in a step's surplus or deficit."""
    return 0.5 * (smallest * cabs(smallest) - cg1_floor(problem) ** 2)


def reversal_shortfall(
    problem: GaitProblem, model: TabulatedModel, constraint: VirtualConstraint, theta_s: float
) -> float:
    """|kappa_top| sqrt(2 D) [rad/s] of a step that stopped at ``theta_s`` (see the module docstring)."""
    grid = np.linspace(theta_s, constraint.theta_minus, _REVERSAL_GRID)
    rate = np.empty(grid.size)  # d zeta_2 / d theta = sigma_2' / kappa
    inv_kappa = np.empty(grid.size)  # 1 / kappa = D21 h_d' + D22
    for k, theta in enumerate(grid):
        h, dh, _ = constraint.evaluate(float(theta))
        terms = model.terms(np.array([h, theta]), np.zeros(2), problem.stance)
        d = terms.sample.mass_matrix
        inv_kappa[k] = d[1, 0] * dh + d[1, 1]
        rate[k] = -terms.gravity[1] * inv_kappa[k]
    zeta = cumulative_trapezoid(rate, grid, initial=0.0)
    top = int(np.argmin(zeta))
    return math.sqrt(2.0 * max(-float(zeta[top]), 0.0)) / abs(float(inv_kappa[top]))


def scenario_margins(
    problem: GaitProblem, runs: tuple[PushedStep, ...], model: TabulatedModel, constraint: VirtualConstraint
) -> dict[str, float]:
    """Every scenario's margins by name (``push{k}_{measure}``); -inf for a step that neither touches
    down nor reverses (it fell, scuffed or the controller failed)."""
    out: dict[str, float] = {}
    direction = _direction(constraint)
    for k, run in enumerate(runs):
        if run.touchdown or run.step.outcome == OUT_THETA:
            measures = {name: float(v) for name, v in _measures(problem, direction, run.states, run.grf).items()}
            if not run.touchdown:  # theta reversed: CG1 continued by the zero dynamics
                shortfall = reversal_shortfall(problem, model, constraint, float(run.step.x_end[1]))
                measures["cg1"] = float(cg1_margin(problem, -shortfall))
        else:
            measures = dict.fromkeys(("friction", "normal_force", "cg1"), -math.inf)
        out |= {f"push{k}_{name}": value for name, value in measures.items()}
    return out


def scenario_directional(
    problem: GaitProblem,
    packed: Packed,
    runs: tuple[PushedStep, ...],
    constraint: VirtualConstraint,
    post: NDArray[Any],
    eps: float,
) -> dict[str, complex]:
    """The scenarios' margins along one complex-step direction: ``packed`` a complex pack, ``post`` the
    complex post-impact state; each step through its real step's accepted steps (all touch down)."""
    out: dict[str, complex] = {}
    direction = _direction(constraint)
    for k, run in enumerate(runs):
        s = run.step
        start = push_jump_of(packed, problem.stance, post, (run.push, 0.0))
        _, x_end, _, seg_y, seg_f = step_derivative(
            packed, problem.stance, start, s.seg_t, s.seg_h, s.n_seg, s.n_first, s.t_end, eps, True
        )
        states, _, grf = sample(
            packed, problem.stance, run.times, s.seg_t, s.seg_h, seg_y, seg_f, s.n_seg, s.n_first, x_end
        )
        out |= {f"push{k}_{name}": complex(v) for name, v in _measures(problem, direction, states, grf).items()}
    return out


__all__ = [
    "PushedStep",
    "cabs",
    "cg1_floor",
    "friction_margin_of",
    "pushed_steps",
    "reversal_shortfall",
    "scenario_directional",
    "scenario_margins",
]
