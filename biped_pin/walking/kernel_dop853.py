r"""scipy's DOP853 with dense output and event location, transcribed for the compiled step.

The algorithm of ``solve_ivp(method="DOP853", dense_output=True, events=...)`` step for step: the
same coefficients (imported from scipy), initial step selection, error norm, step-size control,
7th-order dense output and Brent root finding of the events on it (xtol = rtol = 4 eps).
:func:`_phase` is one solve_ivp call; :mod:`biped_pin.walking.kernel_step` builds the walk's step
from it. The outcome codes ``OUT_*`` of a phase and of a step are defined here.

The one exception to the house's 80-line functions: :func:`_phase` (~160 lines) is scipy's loop
transcribed whole, so that it can be compared with scipy's source line by line; split into calls it
would pass a dozen work arrays around.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from scipy.integrate._ivp import dop853_coefficients as _dop

from biped_pin.walking.kernel import (
    CACHE,
    N_DYN,
    N_EVENTS,
    P_ATOL,
    P_MAX_STEPS,
    P_RTOL,
    ST_CONTROL,
    ST_NONFINITE,
    ST_OK,
    closed_loop,
    events,
)

_N_STAGES = _dop.N_STAGES
_A = np.ascontiguousarray(_dop.A, dtype=float)
_B = np.ascontiguousarray(_dop.B, dtype=float)
_C = np.ascontiguousarray(_dop.C, dtype=float)
_E3 = np.ascontiguousarray(_dop.E3, dtype=float)
_E5 = np.ascontiguousarray(_dop.E5, dtype=float)
_D = np.ascontiguousarray(_dop.D, dtype=float)
_EPS = float(np.finfo(float).eps)

#: Outcome codes of :func:`walk_step` (the Python side maps them to StopReason).
OUT_TOUCHDOWN, OUT_SCUFF, OUT_THETA, OUT_NORMAL, OUT_FRICTION, OUT_BASE = 0, 1, 2, 3, 4, 5
OUT_NO_TOUCHDOWN, OUT_CONTROL, OUT_NONFINITE, OUT_STEP_SIZE, OUT_MAX_STEPS = 6, 7, 8, 9, 10
_EVENT_OUT = np.array([-1, OUT_SCUFF, OUT_TOUCHDOWN, OUT_THETA, OUT_NORMAL, OUT_FRICTION, OUT_BASE])


class Segment(NamedTuple):
    """One accepted step's dense output: start time t [s], size h [s], start state y (4,), F (7, 4)."""

    t: float
    h: float
    y: np.ndarray
    f: np.ndarray


class Segments(NamedTuple):
    """The accepted steps of a walking step, rows ``0 .. n - 1`` of the buffers used (start times t (cap,),
    sizes h (cap,), start states y (cap, 4), dense-output coefficients f (cap, 7, 4)), the first ``n_first``
    of them before touchdown was armed."""

    t: np.ndarray
    h: np.ndarray
    y: np.ndarray
    f: np.ndarray
    n: int
    n_first: int


class Watch(NamedTuple):
    """What a phase watches: which events (active (7,) bool), each one's direction (dirs (7,): +1 rising,
    -1 falling), the base's lowest height min_base [m] and the sign of theta's progress (direction)."""

    active: np.ndarray
    dirs: np.ndarray
    min_base: float
    direction: float


class Scratch(NamedTuple):
    """Work buffers of the root finding: table sample work (3, 11), closed loop out5 (5,), events g (7,),
    state y (4,)."""

    work: np.ndarray
    out5: np.ndarray
    g: np.ndarray
    y: np.ndarray


@njit(cache=CACHE)
def _f(tables, st, y, work, out5, dy):
    """State derivative dy (4,) and the closed-loop status."""
    re, im, par, alphas, binom = tables
    status = closed_loop(re, im, par, alphas, binom, st, y, work, out5)
    dy[0] = y[2]
    dy[1] = y[3]
    dy[2] = out5[0]
    dy[3] = out5[1]
    if status == ST_OK:
        for j in range(4):
            if not np.isfinite(y[j]):
                status = ST_NONFINITE
    return status


@njit(cache=CACHE)
def _stage_state(k_ext, s, y, h, stage):
    """The state of Runge-Kutta stage s: y + h sum_r A[s, r] K_r -> stage (4,)."""
    for j in range(4):
        acc = 0.0
        for r in range(s):
            acc += k_ext[r, j] * _A[s, r]
        stage[j] = y[j] + acc * h


@njit(cache=CACHE)
def _dense_coefficients(k_ext, y, y_new, h, f_mat):
    """F (7, 4) of DOP853's dense output from the 16 stages of a step (scipy's _dense_output_impl)."""
    for j in range(4):
        delta_y = y_new[j] - y[j]
        f_mat[0, j] = delta_y
        f_mat[1, j] = h * k_ext[0, j] - delta_y
        f_mat[2, j] = 2.0 * delta_y - h * (k_ext[_N_STAGES, j] + k_ext[0, j])
        for p in range(4):
            acc = 0.0
            for r in range(16):
                acc += _D[p, r] * k_ext[r, j]
            f_mat[3 + p, j] = h * acc


@njit(cache=CACHE)
def _rms(v):
    return math.sqrt(np.sum(v * v) / v.size)


@njit(cache=CACHE)
def _dense(t, t_old, h, y_old, f_mat, y):
    """DOP853 dense output (scipy's Dop853DenseOutput) at t -> y (4,)."""
    x = (t - t_old) / h
    for j in range(4):
        y[j] = 0.0
    n = f_mat.shape[0]
    for i in range(n):
        for j in range(4):
            y[j] += f_mat[n - 1 - i, j]
            y[j] *= x if i % 2 == 0 else 1.0 - x
    for j in range(4):
        y[j] += y_old[j]


@njit(cache=CACHE)
def _grow(seg_t, seg_h, seg_y, seg_f):
    """The dense-output buffers, twice as long: start times (n,), steps (n,), states (n, 4), F (n, 7, 4)."""
    n = seg_t.size * 2
    t2, h2, y2, f2 = np.empty(n), np.empty(n), np.empty((n, 4)), np.empty((n, 7, 4))
    t2[: seg_t.size] = seg_t
    h2[: seg_t.size] = seg_h
    y2[: seg_t.size] = seg_y
    f2[: seg_t.size] = seg_f
    return t2, h2, y2, f2


@njit(cache=CACHE)
def _event_at(tables, st, t, seg, k, watch, scratch):
    """Event k at time t on the dense output of the accepted step ``seg`` (a :class:`Segment`)."""
    work, out5, g, y = scratch
    _dense(t, seg.t, seg.h, seg.y, seg.f, y)
    events(tables, st, y, watch.min_base, watch.direction, work, out5, g)
    return g[k]


@njit(cache=CACHE)
def _brent(tables, st, xa, xb, seg, k, watch, scratch):
    """Root of event k on the dense output in [xa, xb] (scipy's brentq, xtol = rtol = 4 eps)."""
    xtol = 4.0 * _EPS
    rtol = 4.0 * _EPS
    xpre, xcur = xa, xb
    xblk, fblk, spre, scur = 0.0, 0.0, 0.0, 0.0
    fpre = _event_at(tables, st, xpre, seg, k, watch, scratch)
    fcur = _event_at(tables, st, xcur, seg, k, watch, scratch)
    if fpre == 0.0:
        return xpre
    if fcur == 0.0:
        return xcur
    for _ in range(100):
        if fpre != 0.0 and fcur != 0.0 and (fpre < 0.0) != (fcur < 0.0):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2.0
        sbis = (xblk - xcur) / 2.0
        if fcur == 0.0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2.0 * abs(stry) < min(abs(spre), 3.0 * abs(sbis) - delta):
                spre, scur = scur, stry
            else:
                spre, scur = sbis, sbis
        else:
            spre, scur = sbis, sbis
        xpre, fpre = xcur, fcur
        if abs(scur) > delta:
            xcur += scur
        else:
            xcur += delta if sbis > 0.0 else -delta
        fcur = _event_at(tables, st, xcur, seg, k, watch, scratch)
    return xcur


# _phase is ~160 lines on purpose: it is scipy's DOP853 loop (step, error control, dense output,
# event location) transcribed in one numba function; split into calls it would pass a dozen
# work arrays around and be harder to compare with scipy's source line by line.
@njit(cache=CACHE)
def _phase(tables, st, t0, y0, t_bound, watch, segs):
    """One solve_ivp call: DOP853 from (t0, y0) until an event of ``watch``, t_bound or a failure,
    its accepted steps appended to ``segs`` (a :class:`Segments`, grown when full).

    Returns (outcome, event index or -1, t, y, segs).
    """
    par = tables.par
    seg_t, seg_h, seg_y, seg_f, nseg, n_first = segs
    active, dirs, min_base, direction = watch
    rtol, atol = par[P_RTOL], par[P_ATOL]
    max_steps = int(par[P_MAX_STEPS])
    work = np.empty((3, N_DYN))
    out5 = np.empty(5)
    k_ext = np.empty((16, 4))
    y = y0.copy()
    t = t0
    f = np.empty(4)
    status = _f(tables, st, y, work, out5, f)
    if status != ST_OK:
        code = OUT_CONTROL if status == ST_CONTROL else OUT_NONFINITE
        return code, -1, t, y, Segments(seg_t, seg_h, seg_y, seg_f, nseg, n_first)
    # select_initial_step (order 7)
    interval = abs(t_bound - t0)
    scale = atol + np.abs(y) * rtol
    d0 = _rms(y / scale)
    d1 = _rms(f / scale)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, interval)
    f1 = np.empty(4)
    _f(tables, st, y + h0 * f, work, out5, f1)
    d2 = _rms((f1 - f) / scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    h_abs = min(100.0 * h0, h1, interval)
    g = np.empty(N_EVENTS)
    events(tables, st, y, min_base, direction, work, out5, g)
    g_new = np.empty(N_EVENTS)
    g_tmp = np.empty(N_EVENTS)
    y_new = np.empty(4)
    y_tmp = np.empty(4)
    scratch = Scratch(work, out5, g_tmp, y_tmp)
    dy = np.empty(4)
    stage = np.empty(4)
    f_mat = np.empty((7, 4))
    steps = 0
    while True:
        min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
        accepted, rejected = False, False
        error_norm = 0.0
        h = 0.0
        t_new = t
        while not accepted:
            if h_abs < min_step:
                return OUT_STEP_SIZE, -1, t, y, Segments(seg_t, seg_h, seg_y, seg_f, nseg, n_first)
            t_new = t + h_abs
            if t_new - t_bound > 0.0:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            # rk_step
            for j in range(4):
                k_ext[0, j] = f[j]
            for s in range(1, _N_STAGES):
                _stage_state(k_ext, s, y, h, stage)
                status = _f(tables, st, stage, work, out5, dy)
                if status != ST_OK:
                    code = OUT_CONTROL if status == ST_CONTROL else OUT_NONFINITE
                    return code, -1, t, y, Segments(seg_t, seg_h, seg_y, seg_f, nseg, n_first)
                k_ext[s] = dy
            for j in range(4):
                acc = 0.0
                for r in range(_N_STAGES):
                    acc += k_ext[r, j] * _B[r]
                y_new[j] = y[j] + h * acc
            status = _f(tables, st, y_new, work, out5, dy)
            if status != ST_OK:
                code = OUT_CONTROL if status == ST_CONTROL else OUT_NONFINITE
                return code, -1, t, y, Segments(seg_t, seg_h, seg_y, seg_f, nseg, n_first)
            k_ext[_N_STAGES] = dy
            e5sq, e3sq = 0.0, 0.0
            for j in range(4):
                sc = atol + max(abs(y[j]), abs(y_new[j])) * rtol
                a5, a3 = 0.0, 0.0
                for r in range(_N_STAGES + 1):
                    a5 += k_ext[r, j] * _E5[r]
                    a3 += k_ext[r, j] * _E3[r]
                e5sq += (a5 / sc) ** 2
                e3sq += (a3 / sc) ** 2
            if e5sq == 0.0 and e3sq == 0.0:
                error_norm = 0.0
            else:
                error_norm = abs(h) * e5sq / math.sqrt((e5sq + 0.01 * e3sq) * 4.0)
            if error_norm < 1.0:
                factor = 10.0 if error_norm == 0.0 else min(10.0, 0.9 * error_norm ** (-1.0 / 8.0))
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
            else:
                h_abs *= max(0.2, 0.9 * error_norm ** (-1.0 / 8.0))
                rejected = True
        # dense output (three extra stages)
        for s in range(_N_STAGES + 1, 16):
            _stage_state(k_ext, s, y, h, stage)
            status = _f(tables, st, stage, work, out5, dy)
            if status != ST_OK:
                code = OUT_CONTROL if status == ST_CONTROL else OUT_NONFINITE
                return code, -1, t, y, Segments(seg_t, seg_h, seg_y, seg_f, nseg, n_first)
            k_ext[s] = dy
        _dense_coefficients(k_ext, y, y_new, h, f_mat)
        if nseg == seg_t.size:
            seg_t, seg_h, seg_y, seg_f = _grow(seg_t, seg_h, seg_y, seg_f)
        seg_t[nseg] = t
        seg_h[nseg] = h
        seg_y[nseg] = y
        seg_f[nseg] = f_mat
        nseg += 1
        t_old = t
        y_old = y.copy()
        t = t_new
        y[:] = y_new
        f[:] = k_ext[_N_STAGES]
        steps += 1
        events(tables, st, y, min_base, direction, work, out5, g_new)
        best_k, best_t = -1, 0.0
        for k in range(N_EVENTS):
            if not active[k]:
                continue
            up = g[k] <= 0.0 and g_new[k] >= 0.0
            down = g[k] >= 0.0 and g_new[k] <= 0.0
            if (up and dirs[k] > 0) or (down and dirs[k] < 0):
                root = _brent(tables, st, t_old, t, Segment(t_old, h, y_old, f_mat), k, watch, scratch)
                if best_k < 0 or root < best_t:
                    best_k, best_t = k, root
        if best_k >= 0:
            _dense(best_t, t_old, h, y_old, f_mat, y_tmp)
            return best_k, best_k, best_t, y_tmp.copy(), Segments(seg_t, seg_h, seg_y, seg_f, nseg, n_first)
        g[:] = g_new
        if t == t_bound:
            return OUT_NO_TOUCHDOWN, -1, t, y, Segments(seg_t, seg_h, seg_y, seg_f, nseg, n_first)
        if steps >= max_steps:
            return OUT_MAX_STEPS, -1, t, y, Segments(seg_t, seg_h, seg_y, seg_f, nseg, n_first)
