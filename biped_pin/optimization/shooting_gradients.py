r"""Exact gradients of the gait optimisation's one-step shooting with respect to its variables.

:func:`biped_pin.optimization.evaluate` maps a point (m_m, m_9, crank_progress, thetadot^-)
to the pre-impact state on the surface ``x^- = (h_d(theta^-), theta^-, h_d' td, td)``, the
impact (new stance), one closed-loop step, and the next pre-impact state. This module gives
the derivatives of that chain by the complex step through the compiled kernel
(:mod:`biped_pin.walking.kernel_sensitivity`): each variable perturbs, along the imaginary axis, what
it changes exactly -- the mass groups' Fourier tables and the total mass (m_m, m_9: the model
is linear in them), the Bezier coefficients (crank_progress: alpha_k = a_0 - pi f_k) and the
pre-impact state (through h_d'(theta^-) and td) -- and the step is differentiated with the
event-time correction at touchdown. Outputs (:data:`OUTPUTS`): the cost (u^4 on the sample
grid), the equality residuals (step time, periodicity ``next thetadot^- - td``) and the
margins evaluate() measures (normal force, friction, power, clearance, impact normal impulse,
friction and lift-off); extrema over the samples are differentiated at their sample.
:func:`biped_pin.optimization.optimize` uses them by default (``gradients="exact"``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from biped_pin.optimization.problem import MASS_GROUPS, GaitPoint, GaitProblem
from biped_pin.optimization.push_scenarios import scenario_names
from biped_pin.optimization.scenarios import (
    cabs,
    friction_margin_of,
    pushed_steps,
    scenario_directional,
    scenario_margins,
)
from biped_pin.optimization.shooting import base_models, scaled_models, step_options, surface_pre_impact
from biped_pin.walking.compiled_simulation import packed_for
from biped_pin.walking.kernel import N_DYN, P_MASS
from biped_pin.walking.kernel_door import complex_pack, impact_of, sample, step_derivative, touchdown_heights, walk_step
from biped_pin.walking.kernel_sensitivity import EPS
from biped_pin.walking.kernel_step import OUT_TOUCHDOWN
from biped_pin.walking.virtual_constraint import VirtualConstraint, crank_progress_constraint

FloatArray = NDArray[np.float64]

#: Outputs of :func:`shooting_gradients`, in row order: the cost, evaluate()'s residuals and margins.
OUTPUTS: tuple[str, ...] = (
    "cost",
    "step_time",
    "periodicity",
    "normal_force",
    "friction",
    "power",
    "clearance",
    "impact_normal_impulse",
    "impact_friction",
    "impact_lift_off",
)


def output_names(problem: GaitProblem) -> tuple[str, ...]:
    """The rows of :func:`shooting_gradients` for ``problem``: :data:`OUTPUTS`, then each push scenario's
    margins (:func:`biped_pin.optimization.push_scenarios.scenario_names`)."""
    return OUTPUTS + scenario_names(problem.push_scenarios)


def _measures(
    problem: GaitProblem,
    constraint: VirtualConstraint,
    heights: NDArray[Any],
    t_end: complex,
    states: NDArray[Any],
    u: NDArray[Any],
    grf: NDArray[Any],
    imp: NDArray[Any],
    x_end: NDArray[Any],
    td: complex,
) -> dict[str, Any]:
    """evaluate()'s cost, residuals and margins from one step's samples (real or complex-step
    arrays; every max/min picks its sample by the real part, so the complex run differentiates
    the same formula)."""
    normal = grf[:, 1]
    out = {
        "step_time": t_end - problem.step_time,
        "periodicity": x_end[3] - td,
        "normal_force": normal[np.argmin(np.real(normal))] - problem.normal_force_limit,
        "impact_normal_impulse": imp[5] - problem.impulse_limit,
        "impact_friction": problem.friction_limit * imp[5] - cabs(imp[4]),
        "impact_lift_off": imp[7],
        "friction": friction_margin_of(problem, grf),
    }
    power = cabs(u * states[:, 2])
    limit = problem.power_limit
    out["power"] = (limit - power[np.argmax(np.real(power))]) if limit is not None else 0.0
    s = constraint.s(np.real(states[:, 1]))
    window = (s >= problem.clearance_window[0]) & (s <= problem.clearance_window[1])
    inside = heights[window]
    out["clearance"] = (inside[np.argmin(np.real(inside))] - problem.clearance_limit) if inside.size else 0.0
    return out


def _cost(u: NDArray[Any], times: np.ndarray, t_end: float, d_t_end: float | None = None) -> float:
    """simpson(u^4, t) as evaluate() has it; with ``d_t_end`` its derivative along a direction
    in which u changes by Im(u)/EPS and the last node by d_t_end (simpson is linear in the
    values; the end node's weight derivative by a central difference of the quadrature alone)."""
    from scipy.integrate import simpson

    x = np.append(times, t_end)
    if d_t_end is None:
        return float(simpson(np.real(u) ** 4, x=x))
    u_r = np.real(u)
    du = np.imag(u) / EPS
    d_values = float(simpson(4.0 * u_r**3 * du, x=x))
    h = 1e-6 * (x[-1] - x[-2])
    xp, xm = x.copy(), x.copy()
    xp[-1] += h
    xm[-1] -= h
    d_node: float = (float(simpson(u_r**4, x=xp)) - float(simpson(u_r**4, x=xm))) / (2.0 * h)
    return d_values + d_node * d_t_end


def shooting_gradients(problem: GaitProblem, point: GaitPoint) -> tuple[FloatArray, FloatArray]:
    """Values and Jacobian (len(names), n) of :func:`output_names` with respect to ``point.vector(problem)``.

    Raises:
        ValueError: the step from the point, or a push scenario's step, does not end in a touchdown.
    """
    ds = problem.double_support()
    constraint = crank_progress_constraint(ds, point.crank_progress)
    walker, model = scaled_models(problem, point)
    _, base = base_models(problem.design, problem.samples, problem.rotor_inertia, problem.motor_mass)
    swing_stance = walker.other(problem.stance)
    td = point.theta_dot_minus
    pre = np.array(surface_pre_impact(constraint, td))
    dh = float(constraint.evaluate(constraint.theta_minus)[1])  # h_d'(theta^-): d x^- / d td = (0, 0, dh, 1)
    packed = packed_for(model, constraint, problem.controller, step_options(problem), pre)
    legs = packed.legs
    span = constraint.span
    m = constraint.degree

    # Directions: (d re, d im, d par, d alphas, d pre) per variable.
    names = problem.variable_names
    directions: list[tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None, np.ndarray, np.ndarray]] = []
    if problem.fixed_masses is None:
        for group, mass in (("femur", problem.design.masses.femur), ("tibia", problem.design.masses.tibia)):
            d_coef = np.zeros(packed.table_shape, dtype=complex)
            for n, leg in enumerate(legs):
                d_coef[n, :N_DYN] = base.groups[group][leg].coefficients / mass
            d_par = np.zeros_like(packed.par)
            d_par[P_MASS] = base.group_mass[group] / mass
            directions.append((d_coef.real, d_coef.imag, d_par, np.zeros(m + 1), np.zeros(4)))
    for k in range(m - 1):
        d_alpha = np.zeros(m + 1)
        d_alpha[k + 1] = -math.pi
        # h_d'(theta^-) = M (alpha_M - alpha_{M-1}) / span moves with alpha_{M-1} only
        d_dh = -m * d_alpha[m - 1] / span
        directions.append((None, None, None, d_alpha, np.array([0.0, 0.0, d_dh * td, 0.0])))
    directions.append((None, None, None, np.zeros(m + 1), np.array([0.0, 0.0, dh, 1.0])))
    if len(directions) != len(names):
        raise AssertionError(f"{len(directions)} directions for {len(names)} variables")

    # The real chain: impact at x^-, then the step from x^+, sampled as evaluate() samples it.
    imp = impact_of(packed, swing_stance, pre)
    post = imp[:4].copy()
    st = walker.other(swing_stance)
    out = walk_step(packed, st, 0.0, post)
    if out[0] != OUT_TOUCHDOWN:
        raise ValueError(f"the step from x+ = {post} does not end in a touchdown (outcome {out[0]})")
    t_end, x_end = float(out[1]), out[2]
    seg_t, seg_h, nseg, n_first = out[4], out[5], out[8], out[9]
    times = np.arange(0.0, t_end, problem.sample_dt)
    states, u, grf = sample(packed, st, times, seg_t, seg_h, out[6], out[7], nseg, n_first, x_end)
    heights = touchdown_heights(packed, st, states)
    real = _measures(problem, constraint, heights, t_end, states, u, grf, imp, x_end, td)
    real["cost"] = _cost(u, times, t_end)
    runs = pushed_steps(problem, packed, post)
    if not all(run.touchdown for run in runs):
        raise ValueError(f"a push scenario's step from x+ = {post} does not end in a touchdown")
    real |= scenario_margins(problem, runs, model, constraint)
    names = output_names(problem)
    values = np.array([float(real[name]) for name in names])
    jac = np.zeros((len(names), len(directions)))
    for j, (dir_re, dir_im, dir_par, dir_alpha, dir_pre) in enumerate(directions):
        pc = complex_pack(packed, EPS, dir_re, dir_im, dir_par, dir_alpha)
        imp_c = impact_of(pc, swing_stance, pre + 1j * EPS * dir_pre)
        _, xe, dt, seg_y_c, seg_f_c = step_derivative(
            pc, st, imp_c[:4].copy(), seg_t, seg_h, nseg, n_first, t_end, EPS, True
        )
        states_c, u_c, grf_c = sample(pc, st, times, seg_t, seg_h, seg_y_c, seg_f_c, nseg, n_first, xe)
        heights_c = touchdown_heights(pc, st, states_c)
        td_c = td + 1j * EPS * dir_pre[3]
        cplx = _measures(problem, constraint, heights_c, t_end + 1j * EPS * dt, states_c, u_c, grf_c, imp_c, xe, td_c)
        cplx |= scenario_directional(problem, pc, runs, constraint, imp_c[:4].copy(), EPS)
        for row, name in enumerate(names):
            jac[row, j] = _cost(u_c, times, t_end, dt) if name == "cost" else float(np.imag(cplx[name])) / EPS
    return values, jac


__all__ = ["OUTPUTS", "MASS_GROUPS", "output_names", "shooting_gradients"]
