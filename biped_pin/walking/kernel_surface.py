"""The compiled kernel on the virtual-constraint surface, batched over shapes and mass settings.

The global search of the gait family (:mod:`biped_pin.optimization.global_search`) evaluates the zero
dynamics of thousands of h_d shapes and mass pairs. These are its doors into the kernel: the callers
pass packed models (:class:`~biped_pin.walking.kernel.Packed`) and get arrays back, never touching
the packed buffers themselves.

* :func:`zero_dynamics_integrands`: kappa and dsigma_2/dt on the surface q_i = h_d(theta) of one shape;
* :func:`surface_integrands`: 1/kappa and dsigma_2/dt along theta for each shape (a nogil loop of
  :func:`_zero_dynamics_terms`, so threads run it in parallel);
* :func:`mass_affine_impact`: the impact's velocity map and post-impact angle of a model whose tables
  are affine in the femur and tibia mass factors (three packs: nominal, femur x2, tibia x2).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from biped_pin.walking.kernel import CACHE, P_GX, P_GZ, P_TMINUS, P_TPLUS, Packed, Tables, bezier
from biped_pin.walking.kernel_door import impact_velocity_map

FloatArray = NDArray[np.float64]


@njit(cache=CACHE)
def _zero_dynamics_terms(tables, st, theta):
    """kappa = 1/(D_21 h_d' + D_22) and dsigma_2/dt = -dV/dq_m on the surface q_i = h_d(theta) of the
    model ``tables`` (a :class:`~biped_pin.walking.kernel.Tables`), over the grid theta (n,) (the loop of
    :func:`biped_pin.zero_dynamics.zero_dynamics`).

    Only the values of the rows D_12, D_22, M w_x, M w_z (1, 2, 5, 6) are summed, orders in the
    outer loop and the grid points in the inner one, so that the inner loop vectorises.
    """
    re, im, par, alphas, binom = tables
    n = theta.size
    span = par[P_TMINUS] - par[P_TPLUS]
    gx, gz = par[P_GX], par[P_GZ]
    table_re, table_im = re[st], im[st]
    dh = np.empty(n)
    c1 = np.empty(n)
    s1 = np.empty(n)
    for p in range(n):
        h, dh[p], _ = bezier(alphas, binom, (theta[p] - par[P_TPLUS]) / span)
        c1[p], s1[p] = math.cos(h), math.sin(h)
    ck, sk = np.ones(n), np.zeros(n)
    d12, d22, wx, wz = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    for k in range(table_re.shape[1]):
        a1, b1 = table_re[1, k], table_im[1, k]
        a2, b2 = table_re[2, k], table_im[2, k]
        a5, b5 = table_re[5, k], table_im[5, k]
        a6, b6 = table_re[6, k], table_im[6, k]
        for p in range(n):
            c, s = ck[p], sk[p]
            d12[p] += a1 * c - b1 * s
            d22[p] += a2 * c - b2 * s
            wx[p] += a5 * c - b5 * s
            wz[p] += a6 * c - b6 * s
            ck[p] = c * c1[p] - s * s1[p]
            sk[p] = s * c1[p] + c * s1[p]
    kappa = np.empty(n)
    rate = np.empty(n)
    for p in range(n):
        kappa[p] = 1.0 / (d12[p] * dh[p] / span + d22[p])
        cm, sm = math.cos(theta[p]), math.sin(theta[p])
        rate[p] = gx * (cm * -wz[p] - sm * wx[p]) + gz * (sm * -wz[p] + cm * wx[p])
    return kappa, rate


@njit(cache=CACHE, nogil=True)
def _integrand_rows(tables, shapes, st, theta, inv_kappa, rate):  # pragma: no cover - compiled
    """1/kappa and dsigma_2/dt for each row of ``shapes`` (S, M + 1), the Bezier coefficients replacing
    the ``alphas`` of ``tables`` (the kernel's loop per shape)."""
    re, im, par, _, binom = tables
    for s in range(shapes.shape[0]):
        k, r = _zero_dynamics_terms(Tables(re, im, par, shapes[s], binom), st, theta)
        for p in range(theta.size):
            inv_kappa[s, p] = 1.0 / k[p]
            rate[s, p] = r[p]


def zero_dynamics_integrands(packed: Packed, stance: str, theta: FloatArray) -> tuple[FloatArray, FloatArray]:
    """kappa and dsigma_2/dt, each (n,), on the surface q_i = h_d(theta) over the grid ``theta`` (n,)."""
    grid = np.ascontiguousarray(theta, dtype=float)
    if grid.ndim != 1:
        raise ValueError(f"zero_dynamics_integrands: theta must be (n,), got shape {grid.shape}")
    result: tuple[FloatArray, FloatArray] = _zero_dynamics_terms(packed.tables, packed.stance_index(stance), grid)
    return result


def surface_integrands(
    packed: Packed, stance: str, alphas: FloatArray, theta: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(1/kappa, dsigma_2/dt), each (S, n), of the S Bezier shapes ``alphas`` (S, M + 1) [rad] at ``theta`` (n,)."""
    alphas = np.ascontiguousarray(alphas, dtype=float)
    theta = np.ascontiguousarray(theta, dtype=float)
    if alphas.ndim != 2 or theta.ndim != 1:
        raise ValueError(
            f"surface_integrands: alphas must be (S, M + 1) and theta (n,), got {alphas.shape}, {theta.shape}"
        )
    inv = np.empty((alphas.shape[0], theta.size))
    rate = np.empty_like(inv)
    _integrand_rows(packed.tables, alphas, packed.stance_index(stance), theta, inv, rate)
    return inv, rate


def mass_affine_impact(
    packs: tuple[Packed, Packed, Packed], femur: float, tibia: float, stance: str, q_minus: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The impact at ``q_minus`` of the model with mass factors (``femur``, ``tibia``), its tables
    interpolated from ``packs`` (nominal, femur x2, tibia x2; exact: the tables are affine in them).

    Returns the velocity map (2, 2) (post-impact (dq_i, dq_m) = map @ pre-impact) and the post-impact
    angles (2,).
    """
    p0, p1, p2 = packs
    re = p0.re + (femur - 1.0) * (p1.re - p0.re) + (tibia - 1.0) * (p2.re - p0.re)
    im = p0.im + (femur - 1.0) * (p1.im - p0.im) + (tibia - 1.0) * (p2.im - p0.im)
    par = p0.par + (femur - 1.0) * (p1.par - p0.par) + (tibia - 1.0) * (p2.par - p0.par)  # the total mass
    return impact_velocity_map(Packed(re, im, par, p0.alphas, p0.binom, p0.legs), stance, q_minus)
