"""The compiled kernel on the virtual-constraint surface, batched over shapes and mass settings.

The global search of the gait family (:mod:`biped_pin.optimization.global_search`) evaluates the zero
dynamics of thousands of h_d shapes and mass pairs. These are its doors into the kernel: the callers
pass packed models (:class:`~biped_pin.walking.kernel.Packed`) and get arrays back, never touching
the packed buffers themselves.

* :func:`surface_integrands`: 1/kappa and dsigma_2/dt along theta for each shape (a nogil loop of
  :func:`~biped_pin.walking.kernel.zero_dynamics_integrands`, so threads run it in parallel);
* :func:`mass_affine_impact`: the impact's velocity map and post-impact angle of a model whose tables
  are affine in the femur and tibia mass factors (three packs: nominal, femur x2, tibia x2).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from biped_pin.walking.kernel import CACHE, Packed, zero_dynamics_integrands
from biped_pin.walking.kernel_door import impact_velocity_map

FloatArray = NDArray[np.float64]


@njit(cache=CACHE, nogil=True)
def _integrand_rows(re, im, par, alphas, binom, st, theta, inv_kappa, rate):  # pragma: no cover - compiled
    """1/kappa and dsigma_2/dt for each row of ``alphas`` (the kernel's loop per shape)."""
    for s in range(alphas.shape[0]):
        k, r = zero_dynamics_integrands(re, im, par, alphas[s], binom, st, theta)
        for p in range(theta.size):
            inv_kappa[s, p] = 1.0 / k[p]
            rate[s, p] = r[p]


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
    _integrand_rows(
        packed.re, packed.im, packed.par, alphas, packed.binom, packed.stance_index(stance), theta, inv, rate
    )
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
