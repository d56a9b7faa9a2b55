r"""Exact gradients of the gait optimisation's one-step shooting with respect to its variables.

:func:`biped_pin.optimization.evaluate` maps a point (m_m, m_9, crank_progress, thetadot^-)
to the pre-impact state on the surface ``x^- = (h_d(theta^-), theta^-, h_d' td, td)``, the
impact (new stance), one closed-loop step, and the next pre-impact state. This module gives
the derivatives of that chain by the complex step through the compiled kernel
(:mod:`biped_pin.kernel_sensitivity`): each variable perturbs, along the imaginary axis, what
it changes exactly -- the mass groups' Fourier tables and the total mass (m_m, m_9: the model
is linear in them), the Bezier coefficients (crank_progress: alpha_k = a_0 - pi f_k) and the
pre-impact state (through h_d'(theta^-) and td) -- and the step is differentiated with the
event-time correction at touchdown. Outputs: the equality residuals (step time, periodicity
``next thetadot^- - td``) and the impact margins (normal impulse, friction, lift-off).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .compiled_simulation import packed_for
from .kernel import N_DYN, P_MASS, impact
from .kernel_sensitivity import EPS, step_derivative
from .kernel_step import OUT_TOUCHDOWN, walk_step
from .optimization import (
    MASS_GROUPS,
    GaitPoint,
    GaitProblem,
    _base_models,
    _constraint,
    _inner_options,
    _scaled_models,
)

FloatArray = NDArray[np.float64]

#: Outputs of :func:`shooting_gradients`, in row order.
OUTPUTS: tuple[str, ...] = ("step_time", "periodicity", "impact_normal_impulse", "impact_friction", "impact_lift_off")


def shooting_gradients(problem: GaitProblem, point: GaitPoint) -> tuple[FloatArray, FloatArray]:
    """Values (5,) and Jacobian (5, n) of :data:`OUTPUTS` with respect to ``point.vector(problem)``.

    Raises:
        ValueError: the step from the point does not end in a touchdown.
    """
    ds = problem.double_support()
    constraint = _constraint(ds, point.crank_progress)
    walker, model = _scaled_models(problem, point)
    _, base = _base_models(problem.design, problem.samples)
    swing_stance = walker.other(problem.stance)
    h, dh, _ = constraint.evaluate(constraint.theta_minus)
    td = point.theta_dot_minus
    pre = np.array([h, constraint.theta_minus, dh * td, td])
    packed = packed_for(model, constraint, problem.controller, _inner_options(problem), pre)
    legs = packed.legs
    span = constraint.span
    m = constraint.degree

    # Directions: (d re, d im, d par, d alphas, d pre) per variable.
    names = problem.variable_names
    directions = []
    if problem.fixed_masses is None:
        for group, mass in (("femur", problem.design.masses.femur), ("tibia", problem.design.masses.tibia)):
            d_coef = np.zeros_like(packed.re, dtype=complex)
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

    # The real chain: impact at x^-, then the step from x^+.
    imp = np.empty(10)
    impact(packed.re, packed.im, packed.par, legs.index(swing_stance), pre, imp)
    post = imp[:4].copy()
    st = legs.index(walker.other(swing_stance))
    out = walk_step(packed.re, packed.im, packed.par, packed.alphas, packed.binom, st, 0.0, post)
    if out[0] != OUT_TOUCHDOWN:
        raise ValueError(f"the step from x+ = {post} does not end in a touchdown (outcome {out[0]})")
    t_end, x_end = float(out[1]), out[2]
    record = (out[4], out[5], out[8], out[9], t_end)
    values = np.array(
        [
            t_end - problem.step_time,
            float(x_end[3]) - td,
            imp[5],
            problem.mu * imp[5] - abs(imp[4]),
            imp[7],
        ]
    )
    jac = np.zeros((len(OUTPUTS), len(directions)))
    for j, (d_re, d_im, d_par, d_alpha, d_pre) in enumerate(directions):
        re = packed.re + 1j * EPS * (d_re if d_re is not None else 0.0)
        im = packed.im + 1j * EPS * (d_im if d_im is not None else 0.0)
        par = packed.par + 1j * EPS * (d_par if d_par is not None else 0.0)
        alphas = packed.alphas + 1j * EPS * d_alpha
        pre_c = pre + 1j * EPS * d_pre
        imp_c = np.empty(10, dtype=complex)
        impact(re, im, par, legs.index(swing_stance), pre_c, imp_c)
        _, xe, dt = step_derivative(
            re, im, par, alphas, packed.binom.astype(complex), st, imp_c[:4].copy(), *record[:4], t_end, EPS
        )
        d_imp = imp_c.imag / EPS
        jac[0, j] = dt
        jac[1, j] = xe[3].imag / EPS - d_pre[3]
        jac[2, j] = d_imp[5]
        jac[3, j] = problem.mu * d_imp[5] - math.copysign(1.0, imp[4]) * d_imp[4]
        jac[4, j] = d_imp[7]
    return values, jac


__all__ = ["OUTPUTS", "MASS_GROUPS", "shooting_gradients"]
