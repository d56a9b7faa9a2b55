r"""Exact sensitivities of the one-step map: complex-step forward differentiation of the kernel.

The one-step map :math:`P(x_0) = \Delta(\varphi(t_e(x_0), x_0))` is a flow until the touchdown
event :math:`g(x) = 0` (the swing foot's height), then the impact and relabelling
:math:`\Delta`. Its Jacobian is

.. math:: \frac{\partial P}{\partial x_0} = \frac{\partial \Delta}{\partial x}
          \Big(\Phi + f(x_e)\,\frac{\partial t_e}{\partial x_0}\Big),\qquad
          \frac{\partial t_e}{\partial x_0} = -\frac{\nabla g\,\Phi}{\nabla g\cdot f(x_e)},

with :math:`\Phi = \partial\varphi/\partial x_0` at the fixed time :math:`t_e` (the variational
equation) and the bracket the event-time (saltation) correction. Every factor is computed by the
complex step: the kernels of :mod:`biped_pin.walking.kernel` are written for real *and* complex
arguments, so one run with the state ``x0 + i eps e_k`` through the *same accepted steps* as the
real solution (internal differentiation of DOP853, dense output at the event time included)
gives :math:`\Phi e_k` in the imaginary part without subtractive cancellation; the event
function, the right-hand side and the impact are then evaluated on complex states for
:math:`\nabla g\,\Phi e_k`, :math:`\nabla g\cdot f` and :math:`\partial\Delta/\partial x`.
The arming of touchdown switches only which events are watched, not the vector field, so it
needs no correction (the flow before and after it is the same).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from biped_pin.walking.kernel import CACHE, N_DYN, Packed, closed_loop, fourier, point_height
from biped_pin.walking.kernel_dop853 import (
    _B,
    _N_STAGES,
    OUT_TOUCHDOWN,
    Segments,
    _dense,
    _dense_coefficients,
    _f,
    _stage_state,
)
from biped_pin.walking.kernel_impact import impact
from biped_pin.walking.kernel_step import walk_step

#: Size of the complex step (the derivative is exact to round-off for any tiny value).
EPS: float = 1e-30


@njit(cache=CACHE)
def _propagate(tables, st, x0, segs, t_end, keep):
    """The complex state at t_e through the recorded steps (two phases), DOP853 as in kernel_step.

    ``segs`` is the real step's :class:`~biped_pin.walking.kernel_dop853.Segments` (its times, sizes and
    counts are read). With ``keep`` also every step's complex dense output (start states (n, 4), F (n, 7, 4))
    for :func:`biped_pin.walking.kernel_step.sample`; returns (state at t_e, start states, F).
    """
    seg_t, seg_h, nseg, n_first = segs.t, segs.h, segs.n, segs.n_first
    seg_y = np.zeros((nseg if keep else 0, 4), dtype=np.complex128)
    seg_f = np.zeros((nseg if keep else 0, 7, 4), dtype=np.complex128)
    y = x0.copy()
    work = np.empty((3, N_DYN), dtype=np.complex128)
    out5 = np.empty(5, dtype=np.complex128)
    k_ext = np.empty((16, 4), dtype=np.complex128)
    dy = np.empty(4, dtype=np.complex128)
    stage = np.empty(4, dtype=np.complex128)
    y_new = np.empty(4, dtype=np.complex128)
    f_mat = np.empty((7, 4), dtype=np.complex128)
    for phase in range(2):
        lo, hi = (0, n_first) if phase == 0 else (n_first, nseg)
        if hi <= lo:
            continue
        t_stop = seg_t[n_first] if (phase == 0 and n_first < nseg) else t_end
        for j in range(lo, hi):
            h = seg_h[j]
            _f(tables, st, y, work, out5, dy)
            k_ext[0] = dy
            for s in range(1, _N_STAGES):
                _stage_state(k_ext, s, y, h, stage)
                _f(tables, st, stage, work, out5, dy)
                k_ext[s] = dy
            for c in range(4):
                acc = 0.0j
                for r in range(_N_STAGES):
                    acc += k_ext[r, c] * _B[r]
                y_new[c] = y[c] + h * acc
            _f(tables, st, y_new, work, out5, dy)
            k_ext[_N_STAGES] = dy
            last = j == hi - 1
            if last or keep:
                for s in range(_N_STAGES + 1, 16):
                    _stage_state(k_ext, s, y, h, stage)
                    _f(tables, st, stage, work, out5, dy)
                    k_ext[s] = dy
                _dense_coefficients(k_ext, y, y_new, h, f_mat)
                if keep:
                    seg_y[j] = y
                    seg_f[j] = f_mat
            if not last:
                y[:] = y_new
                continue
            y_old = y.copy()
            _dense(t_stop, seg_t[j], h, y_old, f_mat, y)
    return y, seg_y, seg_f


@njit(cache=CACHE)
def _touchdown_height(re, im, st, x):
    work = np.empty((3, N_DYN), dtype=x.dtype)
    fourier(re[st], im[st], 0, N_DYN, x[0], work)
    return point_height(work, 7, x[1])[1]


@njit(cache=CACHE)
def touchdown_heights(re, im, st, states):
    """The swing foot's height at each row of ``states`` (n, 4), real or complex-step, in one compiled loop.

    Sums only the swing foot's two table rows (7, 8): each row's Fourier sum is computed alone,
    so the heights are bit for bit those of :func:`_touchdown_height`, at about a fifth of its work.
    """
    out = np.empty(states.shape[0], dtype=states.dtype)
    work = np.empty((3, 2), dtype=states.dtype)
    for k in range(states.shape[0]):
        fourier(re[st], im[st], 7, 2, states[k, 0], work)
        out[k] = point_height(work, 0, states[k, 1])[1]
    return out


@njit(cache=CACHE)
def step_derivative(tables, st, x0, segs, t_end, eps, keep=False):
    """One complex-step direction of the one-step map (x0 complex; the :class:`~biped_pin.walking.kernel.Tables`
    real, or complex for a parameter direction) through the real step's accepted steps ``segs``.

    Returns:
        (impact output (10,) complex: kernel.impact at the corrected state, whose imaginary
        part / eps is the derivative of every output; the corrected pre-impact state (4,)
        complex; d t_e along the direction (real); with ``keep`` the complex dense output of
        every step (start states, F), else empty arrays).
    """
    y, seg_y, seg_f = _propagate(tables, st, x0, segs, t_end, keep)
    re, im, par, alphas, binom = tables
    xr = y.real.copy()
    re_r, im_r, par_r, al_r = np.real(re).copy(), np.real(im).copy(), np.real(par).copy(), np.real(alphas).copy()
    work = np.empty((3, N_DYN))
    out5 = np.empty(5)
    closed_loop(re_r, im_r, par_r, al_r, np.real(binom).copy(), st, xr, work, out5)
    f_e = np.array([xr[2], xr[3], out5[0], out5[1]])
    g_dir = _touchdown_height(re, im, st, y).imag  # eps * (grad g . Phi e_k + dg/dp)
    g_dot = _touchdown_height(re_r, im_r, st, xr + 1j * eps * f_e).imag / eps
    dt = -g_dir / g_dot  # eps * dt_e
    xe = y + 1j * f_e * dt
    out = np.empty(10, dtype=np.complex128)
    impact(re, im, par, st, xe, out)
    return out, xe, dt / eps, seg_y, seg_f


def recorded_steps(seg_t: np.ndarray, seg_h: np.ndarray, n_seg: int, n_first: int) -> Segments:
    """A real step's accepted steps as :func:`step_derivative` reads them: start times, sizes and counts
    (the states and dense output, which it does not read, empty)."""
    return Segments(seg_t, seg_h, _NO_STATES, _NO_DENSE, int(n_seg), int(n_first))


_NO_STATES, _NO_DENSE = np.empty((0, 4)), np.empty((0, 7, 4))


def step_jacobian(packed: Packed, x0: np.ndarray, stance: str) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """The next post-impact state, its Jacobian d x+ / d x0 (4, 4), the step time and d t_e / d x0.

    Args:
        packed: From :func:`biped_pin.walking.compiled_simulation.packed_for`.
        x0: Post-impact start state (4,).
        stance: Stance leg of the step.

    Returns:
        (x_next (4,) new labels, jacobian (4, 4), step time [s], d step time / d x0 (4,)).

    Raises:
        ValueError: the step does not end in a touchdown (the map is undefined there).
    """
    x0 = np.asarray(x0, dtype=float)
    st = packed.stance_index(stance)
    code, t_end, _, imp, segs = walk_step(packed.tables, st, 0.0, x0)
    if code != OUT_TOUCHDOWN:
        raise ValueError(f"the step from {x0} does not end in a touchdown (outcome {code})")
    jac, dt = directional_derivatives(packed, x0, st, np.eye(4), (segs.t, segs.h, segs.n, segs.n_first, float(t_end)))
    return np.array(imp[:4]), jac[:4], float(t_end), dt


def directional_derivatives(
    packed: Packed,
    x0: np.ndarray,
    st: int,
    directions: np.ndarray,
    record: tuple[np.ndarray, np.ndarray, int, int, float],
) -> tuple[np.ndarray, np.ndarray]:
    """Derivatives of the impact output (10,) and of t_e along the state directions (4, m).

    ``record`` is (seg_t, seg_h, n_seg, n_first, t_end) of the real step from ``x0``. Returns
    ((10, m) derivatives of :func:`biped_pin.walking.kernel_impact.impact`'s outputs, (m,) of t_e).
    """
    seg_t, seg_h, nseg, n_first, t_end = record
    segs = recorded_steps(seg_t, seg_h, nseg, n_first)
    m = directions.shape[1]
    out = np.zeros((10, m))
    dt = np.zeros(m)
    for k in range(m):
        xc = x0 + 1j * EPS * directions[:, k]
        o, _, dt[k], _, _ = step_derivative(packed.tables, st, xc, segs, t_end, EPS)  # real tables: state directions
        out[:, k] = o.imag / EPS
    return out, dt
