r"""Hybrid walking simulation: single support, touchdown, impact, relabel, repeat (Sec. III-B, III-C).

Each step integrates eq. (1) with the tabulated model (:mod:`biped_pin.dynamics.tabulated`) under a
controller (:mod:`biped_pin.walking.control`) until the swing foot touches down, then applies the
impact map of :mod:`biped_pin.dynamics.impact` (Pinocchio, exact) and relabels the legs. States are
``x = (q_i, q_m, dq_i, dq_m)`` of the current stance leg; positions are in the ground frame
(x along the ground, z normal), each stance foot on the ground line.

Touchdown is the swing foot's height crossing zero while descending, once the step has
progressed past ``touchdown_after_s`` (s of eq. (4)) and the swing foot is at least
``min_swing_ahead`` ahead of the stance foot. A simulation that cannot continue stops with a
:class:`StopReason` and returns what it computed, never raising from the integrator:

* CG1: theta stops being monotonic (theta_dot crosses zero);
* CG2: the normal ground reaction reaches zero;
* CG3: |F_T / F_N| exceeds mu;
* the impact is invalid (normal impulse <= 0, outside the friction cone, or the old stance foot
  would not lift off);
* the swing foot scuffs (crosses the ground before touchdown is armed; ``ignore_ground_pass``
  turns this off for the compass gait, whose swing foot passes the ground at mid-stance);
* the base (hip) falls below ``min_base_height``;
* no touchdown within ``max_step_time``;
* the controller cannot act (a vanishing decoupling term: CONTROL), the state, torque or ground
  reaction is not finite (NON_FINITE), or the integrator gives up (INTEGRATOR).

Disturbances (:class:`~biped_pin.walking.disturbances.Disturbances`, one walk: friction and
touchdown height per step, a velocity jump after an impact, a push at a given time of a step) act
alike on both routes; the reference route's push is Pinocchio's impulse balance with the stance
foot pinned (:func:`biped_pin.dynamics.impact.push_map`), the kernel's the same balance from the tables.

By default (``SimulationOptions.backend = "compiled"``) the walk runs on the numba kernel of
:mod:`biped_pin.walking.compiled_simulation`; ``backend="scipy"`` is the reference route here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from biped_pin._checks import door
from biped_pin.dynamics.impact import impact_map, push_map
from biped_pin.dynamics.tabulated import TabulatedModel
from biped_pin.errors import BipedPinError
from biped_pin.model.walker import Walker
from biped_pin.walking.compiled_simulation import simulate_compiled
from biped_pin.walking.control import Controller, Passive
from biped_pin.walking.disturbances import Disturbances, Schedule, schedule
from biped_pin.walking.events import Push, Segments, StepContext, evaluate_state, integrate_step
from biped_pin.walking.trajectory import (
    SimulationOptions,
    StepSummary,
    StopReason,
    Trajectory,
    grid_contact_breach,
    make_trajectory,
    step_summary,
    summary_spacing,
)
from biped_pin.walking.virtual_constraint import VirtualConstraint

FloatArray = NDArray[np.float64]


_EVENT_REASON = {
    "control": StopReason.CONTROL,
    "nonfinite": StopReason.NON_FINITE,
    "integrator": StopReason.INTEGRATOR,
    "scuff": StopReason.SCUFF,
    "theta": StopReason.THETA_NOT_MONOTONIC,
    "normal": StopReason.NORMAL_FORCE,
    "friction": StopReason.FRICTION,
    "base": StopReason.BASE_FALL,
}


@door(
    walker=Walker,
    model=TabulatedModel,
    constraint=(VirtualConstraint, None),
    controller=Controller,
    stance=(str, None),
    options=(SimulationOptions, None),
    progress=(Callable, None),
    disturbances=(Disturbances, None),
)
def simulate(
    walker: Walker,
    model: TabulatedModel,
    constraint: VirtualConstraint | None,
    controller: Controller,
    x0: np.ndarray,
    stance: str | None = None,
    options: SimulationOptions | None = None,
    progress: Callable[[int, int], None] | None = None,
    disturbances: Disturbances | None = None,
) -> Trajectory:
    """Simulates ``options.steps`` steps from the post-impact state ``x0`` (stance leg ``stance``).

    Args:
        walker: The robot (impacts are computed on it with Pinocchio).
        model: Its tabulated single-support model (sets the ground slope).
        constraint: The virtual constraint (None for a passive walker).
        controller: ComputedTorque, PDControl or Passive.
        x0: Initial state (q_i, q_m, dq_i, dq_m) at the start of a step.
        stance: Initial stance leg (default: the walker's first leg).
        options: Settings.
        progress: Called as ``progress(steps_done, steps_requested)`` after each step.
        disturbances: Per-step disturbances of this one walk (shapes (S,) or (1, S)[, 2]; None:
            none); ``post_impact_states`` are recorded before a velocity jump.

    Returns:
        The trajectory; ``reason`` says why it stopped (it never raises from the integrator).

    Raises:
        DisturbanceError: a disturbance is malformed or outside its documented range.
    """
    opts = options or SimulationOptions()
    stance = walker.legs[0] if stance is None else stance
    ctx = StepContext(walker, model, constraint, controller if constraint is not None else Passive(), opts)
    x = np.array(x0, dtype=float)
    if x.shape != (4,) or not np.all(np.isfinite(x)):
        raise BipedPinError(f"initial state must be four finite numbers (q_i, q_m, dq_i, dq_m), got {x0!r}")
    sched = None if disturbances is None else schedule(disturbances, 1, int(opts.steps), opts, model)
    if opts.backend == "compiled" and opts.method == "DOP853" and set(model.relabel) == set(model.tables):
        return simulate_compiled(walker, model, constraint, controller, x, stance, opts, progress, sched)
    return _simulate_reference(ctx, x, stance, sched, progress)


def _simulate_reference(
    base_ctx: StepContext,
    x: np.ndarray,
    stance: str,
    sched: Schedule | None,
    progress: Callable[[int, int], None] | None,
) -> Trajectory:
    """The reference route of :func:`simulate`: solve_ivp steps, Pinocchio's impacts and pushes."""
    ctx, opts, walker, model = base_ctx, base_ctx.options, base_ctx.walker, base_ctx.model
    theta_plus, theta_minus = _theta_range(base_ctx.constraint, x)
    t0, foot = 0.0, np.zeros(2)  # the stance foot's (x, z), ground frame
    ts, xs, steps_idx, feet = [], [], [], []
    summaries, post, pre, stances = [], [], [], []
    reason, detail = StopReason.COMPLETED, ""
    for k in range(int(opts.steps)):
        stances.append(stance)
        push = None
        if sched is not None:
            ctx, x, push = _step_disturbances(base_ctx, sched, k, t0, x, stance)
        segments, event, t_end, x_end, message = integrate_step(ctx, t0, x, stance, theta_plus, theta_minus, push)
        times, samples, step_u, grf = _sampled(ctx, segments, t0, t_end, x_end, stance, opts.sample_dt)
        spacing = summary_spacing(opts.sample_dt)
        fine = _sampled(ctx, segments, t0, t_end, x_end, stance, spacing) if spacing else None
        dense = (times, step_u, samples, grf) if fine is None else (fine[0], fine[2], fine[1], fine[3])
        ts.append(times)
        xs.append(samples)
        steps_idx.append(np.full(times.size, k))
        feet.append(np.tile(foot, (times.size, 1)))
        impulse = (math.nan, math.nan)
        length = math.nan
        breach = grid_contact_breach(dense[0], dense[3], ctx.options.mu) if opts.check_contact else None
        if event == "touchdown" and breach is not None:  # a CG2/CG3 excursion the events stepped over
            summaries.append(step_summary(k, stance, *dense, length, impulse))
            reason, detail = breach[0], f"step {k}: {breach[1]}"
            break
        if event == "touchdown":
            pos, _ = model.point_state("swing_foot", x_end[:2], x_end[2:], None, stance)
            length = float(pos[0])
            try:
                r = impact_map(walker, x_end[:2], x_end[2:], stance, mu=ctx.options.mu)
            except BipedPinError as e:
                reason, detail = StopReason.INVALID_IMPACT, f"step {k} at t = {t_end:.4f} s: {e}"
                summaries.append(step_summary(k, stance, *dense, length, impulse))
                break
            impulse = (float(r.impulse[0]), float(r.impulse[1]))
            summaries.append(step_summary(k, stance, *dense, length, impulse))
            pre.append(x_end)
            if not r.valid:
                reason = StopReason.INVALID_IMPACT
                detail = f"step {k} at t = {t_end:.4f} s: " + ", ".join(f"{n} = {v}" for n, v in r.flags().items())
                break
            x = np.concatenate([r.q_after, r.qd_after])
            post.append(x)
            if sched is not None:
                x = x + np.concatenate([[0.0, 0.0], sched.velocity_jump[0, k]])
            if progress is not None:
                progress(k + 1, int(opts.steps))
            stance = r.stance_after
            foot = foot + (length, ctx.ground_height)
            t0 = t_end
            continue
        summaries.append(step_summary(k, stance, *dense, length, impulse))
        reason, detail = _stop_without_touchdown(k, event, t0, t_end, x_end, message, opts)
        break
    return _trajectory(ctx, ts, xs, steps_idx, feet, summaries, reason, detail, post, pre, stances)


def _step_disturbances(
    ctx: StepContext, sched: Schedule, k: int, t0: float, x: np.ndarray, stance: str
) -> tuple[StepContext, np.ndarray, Push | None]:
    """Step k's context (its mu and touchdown height), start state (pushed when its push is at 0 s)
    and its later push (None: none), the push from Pinocchio's impulse balance."""
    step_ctx = replace(
        ctx, options=replace(ctx.options, mu=float(sched.mu[0, k])), ground_height=float(sched.ground_height[0, k])
    )
    impulse = sched.push[0, k]
    if not np.any(impulse != 0.0):
        return step_ctx, x, None

    def pushed(state: np.ndarray) -> np.ndarray:
        after = push_map(step_ctx.walker, state[:2], state[2:], stance, impulse).qd_after
        return np.concatenate([state[:2], after])

    if sched.push_time[0, k] > 0.0:
        return step_ctx, x, Push(t0 + float(sched.push_time[0, k]), pushed)
    return step_ctx, pushed(x), None


def _theta_range(constraint: VirtualConstraint | None, x: np.ndarray) -> tuple[float, float]:
    """(theta^+, theta^-) of a step: the constraint's, or for a passive walker from x's q_m and rate."""
    if constraint is not None:
        return constraint.theta_plus, constraint.theta_minus
    # passive: theta_dot's initial sign gives the walking direction (CG1)
    return float(x[1]), float(x[1]) + (math.copysign(1.0, x[3]) if x[3] != 0.0 else -1.0)


def _stop_without_touchdown(
    k: int,
    event: str | None,
    t0: float,
    t_end: float,
    x_end: np.ndarray,
    message: str,
    opts: SimulationOptions,
) -> tuple[StopReason, str]:
    """(reason, detail) of step ``k`` ending on ``event`` other than a touchdown (None: none)."""
    reason = StopReason.NO_TOUCHDOWN if event is None else _EVENT_REASON[event]
    if event is None and t_end < t0 + opts.max_step_time - 1e-9:
        reason = StopReason.INTEGRATOR
        detail = f"step {k}: integrator stopped at t = {t_end:.4f} s ({message})"
    elif event in ("control", "nonfinite", "integrator"):
        detail = f"step {k} at t = {t_end:.4f} s, state {np.array2string(x_end, precision=4)}: {message}"
    else:
        detail = f"step {k} at t = {t_end:.4f} s, state {np.array2string(x_end, precision=4)}"
    return reason, detail


def _sampled(
    ctx: StepContext, segments: Segments, t0: float, t_end: float, x_end: np.ndarray, stance: str, dt: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """A step's samples every ``dt`` plus its end: times, states, torque, GRF."""
    grid = np.arange(t0, t_end, dt)
    samples = np.vstack([segments(grid), x_end[None, :]]) if grid.size and segments.parts else x_end[None, :]
    times = np.append(grid, t_end)
    step_u = np.array([_safe_u(ctx, s, stance) for s in samples])
    grf = np.array([_safe_grf(ctx, s, stance) for s in samples])
    return times, samples, step_u, grf


def _trajectory(
    ctx: StepContext,
    ts: list[FloatArray],
    xs: list[FloatArray],
    steps_idx: list[NDArray[np.int64]],
    feet: list[FloatArray],
    summaries: list[StepSummary],
    reason: StopReason,
    detail: str,
    post: list[FloatArray],
    pre: list[FloatArray],
    stances: list[str],
) -> Trajectory:
    """The frozen trajectory of the samples and summaries of every step walked."""
    t = np.concatenate(ts)
    states = np.vstack(xs)
    u = np.array([_safe_u(ctx, s, st) for s, st in zip(states, _stance_per_sample(steps_idx, stances), strict=True)])
    grf = np.array(
        [_safe_grf(ctx, s, st) for s, st in zip(states, _stance_per_sample(steps_idx, stances), strict=True)]
    )
    return make_trajectory(t, states, u, grf, steps_idx, feet, summaries, reason, detail, post, pre, stances)


def _stance_per_sample(steps_idx: list[np.ndarray], stances: list[str]) -> list[str]:
    return [stances[int(k)] for k in np.concatenate(steps_idx)]


def _safe_u(ctx: StepContext, x: np.ndarray, stance: str) -> float:
    try:
        with np.errstate(over="ignore", invalid="ignore"):  # an overflowed walk's last samples
            return evaluate_state(ctx, x, stance)[0]
    except BipedPinError:
        return math.nan


def _safe_grf(ctx: StepContext, x: np.ndarray, stance: str) -> np.ndarray:
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            return evaluate_state(ctx, x, stance)[2]
    except BipedPinError:
        return np.full(2, math.nan)
