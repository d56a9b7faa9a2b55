r"""Compiled single step of the hybrid walk: DOP853 with dense output, events, impact.

:func:`walk_step` integrates one single-support phase of the closed loop of
:mod:`biped_pin.walking.kernel` until touchdown (or a stop condition), then applies the impact and
relabelling, all in one numba call. The integrator is scipy's DOP853 transcribed
(:mod:`biped_pin.walking.kernel_dop853`), with the same two phases (until touchdown is armed, then
until touchdown) and the same start-of-step checks as
:func:`biped_pin.walking.simulation._integrate_step`, the reference route it is tested against.
Unlike it, a failure of the right-hand side (singular decoupling), a non-finite state or torque,
and more than ``max_integrator_steps`` steps stop the step with a code.

A push of the step (the kernel's ``P_PUSH_*`` parameters, :mod:`biped_pin.walking.disturbances`)
cuts the phase it falls in at its time: the velocity jump
(:func:`biped_pin.walking.kernel_impact.push_jump`),
the limits at the pushed state, then a fresh integration, as the reference route calls solve_ivp again.

The dense output of every accepted step is kept (a :class:`~biped_pin.walking.kernel_dop853.Segments`)
so that the caller can sample the trajectory (:func:`sample`) exactly where the reference route samples it.
The kernels take the model as one :class:`~biped_pin.walking.kernel.Tables`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from biped_pin.walking.kernel import (
    CACHE,
    EV_ARMED,
    EV_BASE,
    EV_FRICTION,
    EV_NORMAL,
    EV_THETA,
    EV_TOUCHDOWN,
    N_DYN,
    N_EVENTS,
    P_MAX_T,
    P_MIN_BASE,
    P_PUSH_T,
    P_PUSH_X,
    P_PUSH_Z,
    P_TMINUS,
    P_TPLUS,
    ST_CONTROL,
    ST_OK,
    closed_loop,
    events,
    fourier,
    point_height,
)
from biped_pin.walking.kernel_dop853 import (
    _EVENT_OUT,
    OUT_BASE,
    OUT_CONTROL,
    OUT_FRICTION,
    OUT_MAX_STEPS,
    OUT_NO_TOUCHDOWN,
    OUT_NONFINITE,
    OUT_NORMAL,
    OUT_SCUFF,
    OUT_STEP_SIZE,
    OUT_THETA,
    OUT_TOUCHDOWN,
    Segments,
    Watch,
    _dense,
    _phase,
)
from biped_pin.walking.kernel_impact import impact, push_jump


@njit(cache=CACHE)
def _limits_code(tables, st, x, watch, g):
    """(outcome, event index) of a limit (CG1, CG2, CG3, base) broken at x, or a closed-loop failure
    there; (OUT_TOUCHDOWN, -1) when none (a broken limit never crosses zero: it is reported at once).
    The event functions at x go to ``g`` (N_EVENTS,)."""
    work = np.empty((3, N_DYN))
    out5 = np.empty(5)
    status = events(tables, st, x, watch.min_base, watch.direction, work, out5, g)
    if status != ST_OK:
        return (OUT_CONTROL if status == ST_CONTROL else OUT_NONFINITE), -1
    for k in (EV_THETA, EV_NORMAL, EV_FRICTION, EV_BASE):
        if g[k] < 0.0:
            return _EVENT_OUT[k], k
    return OUT_TOUCHDOWN, -1


@njit(cache=CACHE)
def _pushed_phase(tables, st, t, x, t_final, t_push, watch, segs):
    """:func:`_phase` to t_final, cut at the push time ``t_push`` when it comes first (inf: no push).

    At the cut the push's velocity jump is applied and the limits are checked at the pushed state,
    then a fresh :func:`_phase` goes on (as the reference route calls solve_ivp again). Returns
    (outcome, event index or -1, t, x, segs, pushed).
    """
    pushed = False
    if t_push < t_final:
        code, k, t, x, segs = _phase(tables, st, t, x, t_push, watch, segs)
        if k >= 0 or code != OUT_NO_TOUCHDOWN:
            return code, k, t, x, segs, False
        x = x.copy()
        push_jump(tables.re, tables.im, tables.par, st, x)
        pushed = True
        code, k = _limits_code(tables, st, x, watch, np.empty(N_EVENTS))
        if code != OUT_TOUCHDOWN:
            return code, k, t, x, segs, True
    code, k, t, x, segs = _phase(tables, st, t, x, t_final, watch, segs)
    return code, k, t, x, segs, pushed


@njit(cache=CACHE)
def walk_step(tables, st, t0, x0):
    """One step of the model ``tables`` (a :class:`~biped_pin.walking.kernel.Tables`) from the
    post-impact state x0 (4,) at t0 with stance index st.

    A push (``par[P_PUSH_X]``, ``par[P_PUSH_Z]`` not both 0) acts ``par[P_PUSH_T]`` after t0 (at once
    when 0, before the start-of-step checks); a push due after the step has ended is not applied.

    Returns:
        (outcome, t_end, x_end (4,), impact_out (10,) (see kernel.impact; NaN unless touchdown),
        segments) where ``segments`` (a :class:`~biped_pin.walking.kernel_dop853.Segments`) holds the
        accepted steps, the first ``n_first`` of the phase before touchdown was armed.
    """
    re, im, par = tables.re, tables.im, tables.par
    cap = 256
    segs = Segments(np.empty(cap), np.empty(cap), np.empty((cap, 4)), np.empty((cap, 7, 4)), 0, 0)
    imp = np.full(10, np.nan)
    work = np.empty((3, N_DYN))
    direction = 1.0 if par[P_TMINUS] - par[P_TPLUS] >= 0.0 else -1.0
    fourier(re[st], im[st], 0, N_DYN, x0[0], work)
    _, base0 = point_height(work, 9, x0[1])
    min_base = min(par[P_MIN_BASE], 0.5 * base0)
    t_push = np.inf
    x = x0.copy()
    if par[P_PUSH_X] != 0.0 or par[P_PUSH_Z] != 0.0:
        if par[P_PUSH_T] > 0.0:
            t_push = t0 + par[P_PUSH_T]
        else:
            push_jump(re, im, par, st, x)
    dirs = np.full(N_EVENTS, -1.0)
    dirs[EV_ARMED] = 1.0
    until_armed = np.ones(N_EVENTS, dtype=np.bool_)
    until_armed[EV_TOUCHDOWN] = False
    armed = np.ones(N_EVENTS, dtype=np.bool_)
    armed[EV_ARMED] = False
    armed[1] = False  # scuff is not watched once touchdown is armed
    first = Watch(until_armed, dirs, min_base, direction)
    g = np.empty(N_EVENTS)
    code, k = _limits_code(tables, st, x, first, g)
    if code != OUT_TOUCHDOWN:
        return code, t0, x, imp, segs
    t_final = t0 + par[P_MAX_T]
    t = t0
    if g[EV_ARMED] < 0.0:
        code, k, t, x, segs, pushed = _pushed_phase(tables, st, t, x, t_final, t_push, first, segs)
        if pushed:
            t_push = np.inf
        segs = Segments(segs.t, segs.h, segs.y, segs.f, segs.n, segs.n)  # n_first: this phase's steps
        if k != EV_ARMED:
            out = code if k < 0 else _EVENT_OUT[k]
            return out, t, x, imp, segs
    code, k, t, x, segs, _ = _pushed_phase(
        tables, st, t, x, t_final, t_push, Watch(armed, dirs, min_base, direction), segs
    )
    if k < 0:
        return code, t, x, imp, segs
    out = _EVENT_OUT[k]
    if k == EV_TOUCHDOWN:
        impact(re, im, par, st, x, imp)
        for j in range(10):
            if not math.isfinite(imp[j]):
                out = OUT_NONFINITE
    return out, t, x, imp, segs


@njit(cache=CACHE)
def walk_step_plain(tables, st, t0, x0):
    """:func:`walk_step` for callers in Python: the segments as a plain tuple (t, h, y, f, n, n_first).

    Boxing a named tuple runs Python code (its class's ``__new__``); a signal's exception raised there
    leaves numba's boxing a NULL object and the process dies (SIGSEGV, measured under load: the stop
    on SIGTERM during a long ``simulate``). A plain tuple is boxed in C."""
    code, t_end, x_end, imp, s = walk_step(tables, st, t0, x0)
    return code, t_end, x_end, imp, (s.t, s.h, s.y, s.f, s.n, s.n_first)


@njit(cache=CACHE)
def sample(tables, st, times, segs, x_end):
    """States (n + 1, 4), torque (n + 1,) and GRF (n + 1, 2) at ``times`` (n,) then at x_end, from
    a step's :class:`~biped_pin.walking.kernel_dop853.Segments`.

    A time t up to the arming of touchdown is read from the first phase's segments (when it
    has any), later ones
    from the second phase's, each from the segment whose start precedes t (scipy's
    OdeSolution). Torque and GRF are NaN where the closed loop fails.
    """
    re, im, par, alphas, binom = tables
    seg_t, seg_h, seg_y, seg_f, nseg, n_first = segs
    n = times.size
    states = np.empty((n + 1, 4), dtype=x_end.dtype)  # complex for a complex-step run
    u = np.empty(n + 1, dtype=x_end.dtype)
    grf = np.empty((n + 1, 2), dtype=x_end.dtype)
    work = np.empty((3, N_DYN), dtype=x_end.dtype)
    out5 = np.empty(5, dtype=x_end.dtype)
    y = np.empty(4, dtype=x_end.dtype)
    t_split = seg_t[n_first] if n_first < nseg else np.inf
    for i in range(n):
        t = times[i]
        if n_first > 0 and (t <= t_split or n_first == nseg):
            lo, hi = 0, n_first
        else:
            lo, hi = n_first, nseg
        j = lo
        while j + 1 < hi and seg_t[j + 1] < t:
            j += 1
        _dense(t, seg_t[j], seg_h[j], seg_y[j], seg_f[j], y)
        states[i] = y
    states[n] = x_end
    for i in range(n + 1):
        status = closed_loop(re, im, par, alphas, binom, st, states[i], work, out5)
        if status == ST_CONTROL:
            u[i] = np.nan
            grf[i, 0] = np.nan
            grf[i, 1] = np.nan
        else:
            u[i] = out5[2]
            grf[i, 0] = out5[3]
            grf[i, 1] = out5[4]
    return states, u, grf


__all__ = [
    "OUT_BASE",
    "OUT_CONTROL",
    "OUT_FRICTION",
    "OUT_MAX_STEPS",
    "OUT_NONFINITE",
    "OUT_NORMAL",
    "OUT_NO_TOUCHDOWN",
    "OUT_SCUFF",
    "OUT_STEP_SIZE",
    "OUT_THETA",
    "OUT_TOUCHDOWN",
    "sample",
    "walk_step",
]
