r"""Compiled batch of walks: many start states and disturbance schedules in one call, without the GIL.

:func:`walk_range` walks the walks ``first .. last - 1`` of a batch one after the other, each step
one :func:`~biped_pin.walking.kernel_step.walk_step` (the kernel of every simulation), and writes
one record per step into the caller's arrays. It is ``nogil``: :mod:`biped_pin.walking.rollout`
runs disjoint ranges on a pool of threads, so a batch uses every core and a walk's record does not
depend on which thread walked it or how many there were.

A step's extremes (largest |F_T / F_N|, smallest F_N, largest |u| and |u dq_i|) and its u^4 cost
are those of :func:`biped_pin.walking.trajectory.step_summary` on the same grid: the step's dense
output sampled every ``check_dt`` from its start, plus its end state.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from biped_pin.walking.kernel import CACHE, P_GROUND, P_MU, P_PUSH_T, P_PUSH_X, P_PUSH_Z, Tables
from biped_pin.walking.kernel_step import OUT_TOUCHDOWN, sample, walk_step

#: Outcome code of a touchdown whose impact is invalid (after the ``kernel_step.OUT_*`` codes).
OUT_INVALID_IMPACT = 11

#: Outcome code of a step not walked (the walk stopped before it).
OUT_NOT_WALKED = -1

#: Columns of the per-step extremes record.
X_FRICTION, X_NORMAL, X_TORQUE, X_POWER, X_COST = range(5)
N_EXTREMES = 5


@njit(cache=CACHE)
def _extremes(times, states, u, grf, out):
    """step_summary's extremes and trapezoidal u^4 cost of one step's samples -> out (5,)."""
    ratio, normal, torque, power, cost = -math.inf, math.inf, -math.inf, -math.inf, 0.0
    any_ratio, any_normal, any_torque, any_power = False, False, False, False
    n = times.size
    for i in range(n):
        f_t, f_n, ui = grf[i, 0], grf[i, 1], u[i]
        if f_n > 0.0 and math.isfinite(f_t):
            r = abs(f_t) / f_n
            if math.isfinite(r):
                ratio = max(ratio, r)
                any_ratio = True
        if math.isfinite(f_n):
            normal = min(normal, f_n)
            any_normal = True
        if math.isfinite(ui):
            torque = max(torque, abs(ui))
            any_torque = True
            p = abs(ui * states[i, 2])
            if math.isfinite(p):
                power = max(power, p)
                any_power = True
        if i > 0:
            cost += 0.5 * (times[i] - times[i - 1]) * (u[i - 1] ** 4 + ui**4)
    out[X_FRICTION] = ratio if any_ratio else math.inf
    out[X_NORMAL] = normal if any_normal else math.nan
    out[X_TORQUE] = torque if any_torque else math.nan
    out[X_POWER] = power if any_power else math.nan
    out[X_COST] = cost if n > 1 else 0.0


class Walks(NamedTuple):
    """The walks of a batch: parameter vector pars (N, 24), first stance index st0 (N,), start state x0 (N, 4)."""

    pars: np.ndarray
    st0: np.ndarray
    x0: np.ndarray


class Schedule(NamedTuple):
    """Every step's disturbances: friction coefficient mu and touchdown ground height (N, S); jump, the change
    of (dq_i, dq_m) after its impact (N, S, 2) [rad/s]; its push (x, z) at the base origin (N, S, 2) [N s]
    and push_time, the push's time after the step's start (N, S) [s]."""

    mu: np.ndarray
    ground: np.ndarray
    jump: np.ndarray
    push: np.ndarray
    push_time: np.ndarray


class Records(NamedTuple):
    """The per-step outputs (N, S): outcome code, post- and pre-impact states post, pre (N, S, 4) (``pre``: at
    touchdown, before the impact), step times, lengths and extremes ext (N, S, 5)."""

    code: np.ndarray
    post: np.ndarray
    pre: np.ndarray
    times: np.ndarray
    lengths: np.ndarray
    ext: np.ndarray


@njit(cache=CACHE, nogil=True)
def walk_range(tables, walks, schedule, check_dt, first, last, records):
    """Walks ``first .. last - 1`` of the batch; writes their records (see :mod:`biped_pin.walking.rollout`).

    Args:
        tables: The packed model and h_d (:class:`~biped_pin.walking.kernel.Tables`; its ``par`` is not
            read: each walk has its own).
        walks: The walks' parameters, first stance indices and start states (:class:`Walks`).
        schedule: Every step's friction, ground, velocity jump and push (:class:`Schedule`).
        check_dt: Spacing of the extremes' grid [s].
        first, last: The walks to do.
        records: The outputs (:class:`Records`), filled by the caller with OUT_NOT_WALKED / NaN for the
            steps a walk does not reach.
    """
    re, im, _, alphas, binom = tables
    pars, st0, x0s = walks
    mu, ground, jump, push, push_time = schedule
    code, post, pre, times, lengths, ext = records
    steps = mu.shape[1]
    for n in range(first, last):
        p = pars[n].copy()
        step_tables = Tables(re, im, p, alphas, binom)  # p changes with every step's disturbances
        x = x0s[n].copy()
        st = st0[n]
        t0 = 0.0
        for k in range(steps):
            p[P_MU] = mu[n, k]
            p[P_GROUND] = ground[n, k]
            p[P_PUSH_T] = push_time[n, k]
            p[P_PUSH_X] = push[n, k, 0]
            p[P_PUSH_Z] = push[n, k, 1]
            out, t_end, x_end, imp, segs = walk_step(step_tables, st, t0, x)
            grid = np.arange(t0, t_end, check_dt) if segs.n > 0 else np.zeros(0)
            states, u, grf = sample(step_tables, st, grid, segs, x_end)
            _extremes(np.append(grid, t_end), states, u, grf, ext[n, k])
            times[n, k] = t_end - t0
            if out != OUT_TOUCHDOWN:
                code[n, k] = out
                break
            lengths[n, k] = imp[8]
            for j in range(4):
                pre[n, k, j] = x_end[j]
            if not (imp[5] > 0.0 and abs(imp[4]) <= p[P_MU] * imp[5] and imp[7] > 0.0):
                code[n, k] = OUT_INVALID_IMPACT
                break
            code[n, k] = OUT_TOUCHDOWN
            for j in range(4):
                post[n, k, j] = imp[j]
                x[j] = imp[j]
            x[2] += jump[n, k, 0]
            x[3] += jump[n, k, 1]
            st = 1 - st
            t0 = t_end
