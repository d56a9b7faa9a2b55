r"""The hybrid walk on the compiled kernel: the default route of :func:`biped_pin.walking.simulation.simulate`.

Each step is one call of :func:`biped_pin.walking.kernel_step.walk_step` (single support, events,
impact, relabelling in machine code); Python only samples the step's dense output on the
``sample_dt`` grid and assembles the same :class:`~biped_pin.walking.simulation.Trajectory` as the
reference route (``SimulationOptions(backend="scipy")``: scipy's ``solve_ivp`` on the Python
right-hand side, Pinocchio's impact), which the tests compare it with.

The impact here is the reduced block system of :mod:`biped_pin.dynamics.impact` (route ``"reduced"``)
evaluated from the tabulated model; it agrees with Pinocchio's ``impulseDynamics`` to ~1e-12
(tested), and the relabelling comes from the model's ``relabel`` tables.

:func:`step_map` is the bare one-step map (post-impact state -> next post-impact state)
without sampling, for the return map and the optimiser.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from biped_pin.dynamics.tabulated import TabulatedModel
from biped_pin.model.walker import Walker
from biped_pin.walking import kernel_door
from biped_pin.walking import kernel_step as ks
from biped_pin.walking.control import Controller, Passive
from biped_pin.walking.disturbances import Schedule
from biped_pin.walking.kernel import P_GROUND, P_MU, P_PUSH_T, P_PUSH_X, P_PUSH_Z, P_TMINUS, P_TPLUS, Packed, pack
from biped_pin.walking.trajectory import (
    SimulationOptions,
    StopReason,
    Trajectory,
    grid_contact_breach,
    make_trajectory,
    step_summary,
    summary_spacing,
)
from biped_pin.walking.virtual_constraint import VirtualConstraint

KERNEL_STOP_REASON = {
    ks.OUT_SCUFF: StopReason.SCUFF,
    ks.OUT_THETA: StopReason.THETA_NOT_MONOTONIC,
    ks.OUT_NORMAL: StopReason.NORMAL_FORCE,
    ks.OUT_FRICTION: StopReason.FRICTION,
    ks.OUT_BASE: StopReason.BASE_FALL,
    ks.OUT_NO_TOUCHDOWN: StopReason.NO_TOUCHDOWN,
    ks.OUT_CONTROL: StopReason.CONTROL,
    ks.OUT_NONFINITE: StopReason.NON_FINITE,
    ks.OUT_STEP_SIZE: StopReason.INTEGRATOR,
    ks.OUT_MAX_STEPS: StopReason.INTEGRATOR,
}

_FAILURE_TEXT = {
    ks.OUT_CONTROL: "the computed-torque decoupling term b_1 - h_d' b_2 vanished",
    ks.OUT_NONFINITE: "the state, torque or ground reaction became non-finite (an overflowing gain, mass or velocity)",
    ks.OUT_STEP_SIZE: "the step size fell below the spacing of floating-point numbers (a stiff or overflowing input)",
    ks.OUT_MAX_STEPS: "over max_integrator_steps integrator steps in one walking step (stiff input, e.g. a huge gain)",
}


def packed_for(
    model: TabulatedModel,
    constraint: VirtualConstraint | None,
    controller: Controller,
    options: SimulationOptions,
    x0: np.ndarray,
) -> Packed:
    """The kernel's arrays; a passive walker's walking direction comes from theta_dot of x0."""
    packed = pack(model, constraint, controller if constraint is not None else Passive(), options)
    if constraint is None:  # same convention as the reference route
        theta_plus = float(x0[1])
        packed.par[P_TPLUS] = theta_plus
        packed.par[P_TMINUS] = theta_plus + (math.copysign(1.0, x0[3]) if x0[3] != 0.0 else -1.0)
    return packed


def _impact_flags(imp: np.ndarray, mu: float) -> dict[str, bool]:
    normal = bool(imp[5] > 0.0)
    cone = bool(abs(imp[4]) <= mu * imp[5])
    lifts = bool(imp[7] > 0.0)
    return {
        "normal_impulse_positive": normal,
        "in_friction_cone": cone,
        "old_stance_lifts_off": lifts,
        "valid": normal and cone and lifts,
    }


def step_map(packed: Packed, x0: np.ndarray, stance: str) -> tuple[int, np.ndarray, float, np.ndarray]:
    """One step without sampling: (outcome code, x_end (4,), t_end, impact output (10,)).

    The next post-impact state (new labels) is ``impact_output[:4]`` when the outcome is
    ``kernel_step.OUT_TOUCHDOWN`` and the impact is valid (:func:`impact_valid`).
    """
    out = kernel_door.walk_step(packed, stance, 0.0, x0)
    return out.outcome, out.x_end, out.t_end, out.impact


def impact_valid(imp: np.ndarray, mu: float) -> bool:
    """Normal impulse > 0, inside the friction cone, and the old stance foot lifts off."""
    return _impact_flags(imp, mu)["valid"]


def _set_step_disturbances(par: np.ndarray, disturbances: Schedule, k: int) -> None:
    """Step k's friction, touchdown height and push into the kernel's parameters (walk 0)."""
    par[P_MU] = disturbances.mu[0, k]
    par[P_GROUND] = disturbances.ground_height[0, k]
    par[P_PUSH_T] = disturbances.push_time[0, k]
    par[P_PUSH_X], par[P_PUSH_Z] = disturbances.push[0, k]


def _sampled(
    packed: Packed, stance: str, step: kernel_door.StepResult, t0: float, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(times, u, states, GRF) of ``step`` (started at ``t0``) every ``dt`` [s] and at its end."""
    grid = np.arange(t0, step.t_end, dt) if step.n_seg else np.zeros(0)
    segments = (step.seg_t, step.seg_h, step.seg_y, step.seg_f, step.n_seg, step.n_first)
    states, u, grf = kernel_door.sample(packed, stance, grid, *segments, step.x_end)
    return np.append(grid, step.t_end), u, states, grf


def simulate_compiled(
    walker: Walker,
    model: TabulatedModel,
    constraint: VirtualConstraint | None,
    controller: Controller,
    x0: np.ndarray,
    stance: str,
    opts: SimulationOptions,
    progress: Callable[[int, int], None] | None = None,
    disturbances: Schedule | None = None,
) -> Trajectory:
    """:func:`biped_pin.walking.simulation.simulate` on the compiled kernel (same arguments, same result).

    ``disturbances``: the walk's schedule (row 0 of a one-walk :class:`~biped_pin.walking.disturbances.Schedule`).
    """
    x = np.array(x0, dtype=float)
    packed = packed_for(model, constraint, controller, opts, x)
    t0, foot = 0.0, np.zeros(2)  # the stance foot's (x, z), ground frame
    ts, xs, us, grfs, steps_idx, feet = [], [], [], [], [], []
    summaries, post, pre, stances = [], [], [], []
    reason, detail = StopReason.COMPLETED, ""
    for k in range(int(opts.steps)):
        stances.append(stance)
        if disturbances is not None:
            _set_step_disturbances(packed.par, disturbances, k)
        step = kernel_door.walk_step(packed, stance, t0, x)
        out, t_end, x_end, imp = step.outcome, step.t_end, step.x_end, step.impact
        times, step_u, samples, grf = dense = _sampled(packed, stance, step, t0, opts.sample_dt)
        spacing = summary_spacing(opts.sample_dt)
        if spacing is not None and step.n_seg:  # the summary's own, finer grid (trajectory.SUMMARY_DT)
            dense = _sampled(packed, stance, step, t0, spacing)
        ts.append(times)
        xs.append(samples)
        us.append(step_u)
        grfs.append(grf)
        steps_idx.append(np.full(times.size, k))
        feet.append(np.tile(foot, (times.size, 1)))
        breach = grid_contact_breach(dense[0], dense[3], float(packed.par[P_MU])) if opts.check_contact else None
        if out == ks.OUT_TOUCHDOWN and breach is not None:  # a CG2/CG3 excursion the events stepped over
            summaries.append(step_summary(k, stance, *dense, math.nan, (math.nan, math.nan)))
            reason, detail = breach[0], f"step {k}: {breach[1]}"
            break
        if out == ks.OUT_TOUCHDOWN:
            length = float(imp[8])
            impulse = (float(imp[4]), float(imp[5]))
            summaries.append(step_summary(k, stance, *dense, length, impulse))
            pre.append(x_end.copy())
            flags = _impact_flags(imp, float(packed.par[P_MU]))
            if not flags["valid"]:
                reason = StopReason.INVALID_IMPACT
                detail = f"step {k} at t = {t_end:.4f} s: " + ", ".join(f"{n} = {v}" for n, v in flags.items())
                break
            x = np.array(imp[:4])
            post.append(x)
            if disturbances is not None:
                x = x + np.concatenate([[0.0, 0.0], disturbances.velocity_jump[0, k]])
            if progress is not None:
                progress(k + 1, int(opts.steps))
            stance = walker.other(stance)
            foot = foot + (length, float(packed.par[P_GROUND]))
            t0 = t_end
            continue
        summaries.append(step_summary(k, stance, *dense, math.nan, (math.nan, math.nan)))
        reason = KERNEL_STOP_REASON[out]
        state = np.array2string(x_end, precision=4)
        if out in _FAILURE_TEXT:
            detail = f"step {k} at t = {t_end:.4f} s, state {state}: {_FAILURE_TEXT[out]}"
        else:
            detail = f"step {k} at t = {t_end:.4f} s, state {state}"
        break
    states = np.vstack(xs)
    u = np.concatenate(us)
    return make_trajectory(
        np.concatenate(ts), states, u, np.vstack(grfs), steps_idx, feet, summaries, reason, detail, post, pre, stances
    )
