r"""The compiled velocity jumps of a step: the plastic impact with relabelling, and a push.

:func:`impact` is the reduced block system of :mod:`biped_pin.dynamics.impact` (route
``"reduced"``) from the packed tables (:mod:`biped_pin.walking.kernel`); :func:`push_jump` the
velocity jump of an impulse at the base origin with the stance foot pinned. Both run on real and
complex states (the complex step of :mod:`biped_pin.walking.kernel_sensitivity`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import overload

from biped_pin.walking.kernel import (
    CACHE,
    N_DYN,
    N_ROWS,
    P_MASS,
    P_PUSH_X,
    P_PUSH_Z,
    R_COSA,
    R_COSB,
    R_H00,
    R_H01,
    R_H10,
    R_H11,
    R_SINA,
    R_SINB,
    fourier,
    wrap_angle,
)


def atan2_any(y, x):
    """atan2 for real arguments, and its complex-step extension (real part atan2, first-order
    imaginary part) for complex ones (see :func:`_atan2_any_impl`)."""
    return math.atan2(y, x)


@overload(atan2_any)
def _atan2_any_impl(y, x):
    if isinstance(y, types.Complex) or isinstance(x, types.Complex):

        def impl(y, x):
            yr, xr = y.real, x.real
            return complex(math.atan2(yr, xr), (xr * y.imag - yr * x.imag) / (xr * xr + yr * yr))

        return impl
    return lambda y, x: math.atan2(y, x)


@njit(cache=CACHE)
def impact(re, im, par, st, x, out):
    """Plastic touchdown of the swing foot at the pre-impact state x, then relabelling.

    Writes ``out`` (10,): post-impact state with the new labels (4,), impulse on the new stance
    foot (f_T, f_N) [N s], post-impact velocity of the old stance foot (2,) [m/s], swing-foot
    x at touchdown [m] and the kinetic energy lost [J]. Complex arguments give the complex-step
    derivative along their imaginary parts (``out`` complex too).
    """
    work = np.empty((3, N_ROWS), dtype=out.dtype)
    fourier(re[st], im[st], 0, N_ROWS, x[0], work)
    qm = x[1]
    cm, sm = np.cos(qm), np.sin(qm)
    mass = par[P_MASS]
    de = np.zeros((4, 4), dtype=out.dtype)
    de[0, 0], de[0, 1], de[1, 0], de[1, 1] = work[0, 0], work[0, 1], work[0, 1], work[0, 2]
    # CoM Jacobian columns times M: R w'_com M, R J w_com M (ground frame).
    cols = np.empty((2, 2), dtype=out.dtype)
    cols[0, 0] = cm * work[1, 5] - sm * work[1, 6]
    cols[0, 1] = sm * work[1, 5] + cm * work[1, 6]
    cols[1, 0] = cm * -work[0, 6] - sm * work[0, 5]
    cols[1, 1] = sm * -work[0, 6] + cm * work[0, 5]
    for k in range(2):
        for j in range(2):
            de[k, 2 + j] = cols[k, j]
            de[2 + j, k] = cols[k, j]
    de[2, 2] = mass
    de[3, 3] = mass
    je = np.zeros((2, 4), dtype=out.dtype)
    je[0, 0] = cm * work[1, 7] - sm * work[1, 8]
    je[1, 0] = sm * work[1, 7] + cm * work[1, 8]
    je[0, 1] = cm * -work[0, 8] - sm * work[0, 7]
    je[1, 1] = sm * -work[0, 8] + cm * work[0, 7]
    je[0, 2] = 1.0
    je[1, 3] = 1.0
    kkt = np.zeros((6, 6), dtype=out.dtype)
    kkt[:4, :4] = de
    kkt[:4, 4:] = -je.T
    kkt[4:, :4] = je
    qe = np.zeros(4, dtype=out.dtype)
    qe[0], qe[1] = x[2], x[3]
    rhs = np.zeros(6, dtype=out.dtype)
    rhs[:4] = de @ qe
    sol = np.linalg.solve(kkt, rhs)
    qp = sol[:4]
    a = atan2_any(work[0, R_SINA], work[0, R_COSA])
    b = atan2_any(work[0, R_SINB], work[0, R_COSB])
    out[0] = wrap_angle(a)
    out[1] = wrap_angle(qm + b)
    out[2] = work[0, R_H00] * qp[0] + work[0, R_H01] * qp[1]
    out[3] = work[0, R_H10] * qp[0] + work[0, R_H11] * qp[1]
    out[4], out[5] = sol[4], sol[5]
    out[6], out[7] = qp[2], qp[3]
    out[8] = cm * work[0, 7] - sm * work[0, 8]
    out[9] = 0.5 * (qe @ de @ qe - qp @ de @ qp)


@njit(cache=CACHE)
def push_jump(re, im, par, st, x):
    r"""Adds to x's velocities (x[2], x[3]) the jump of the push (par[P_PUSH_X], par[P_PUSH_Z]) [N s].

    The impulse acts at the base origin with the stance foot pinned (its reaction has no moment
    about the foot and does no work): :math:`D(q)\,\Delta\dot q = J_b(q)^T \iota`, J_b the base
    origin's Jacobian (ground frame), from the plant's tables of stance index ``st``. Complex tables
    or a complex x (the complex step) give the complex jump: x must then be complex.
    """
    work = np.zeros((3, N_DYN)) + 0.0 * (x[0] + re[st, 0, 0])  # complex when either is
    fourier(re[st], im[st], 0, N_DYN, x[0], work)
    d11, d12, d22 = work[0, 0], work[0, 1], work[0, 2]
    cm, sm = np.cos(x[1]), np.sin(x[1])
    # Columns of J_b: R w_b' and R J w_b (J w = (-w_z, w_x)).
    c0x, c0z = cm * work[1, 9] - sm * work[1, 10], sm * work[1, 9] + cm * work[1, 10]
    c1x, c1z = -cm * work[0, 10] - sm * work[0, 9], -sm * work[0, 10] + cm * work[0, 9]
    ix, iz = par[P_PUSH_X], par[P_PUSH_Z]
    r0, r1 = c0x * ix + c0z * iz, c1x * ix + c1z * iz
    det = d11 * d22 - d12 * d12
    x[2] += (d22 * r0 - d12 * r1) / det
    x[3] += (d11 * r1 - d12 * r0) / det
