r"""Hybrid walking simulation: single support, touchdown, impact, relabel, repeat (Sec. III-B, III-C).

Each step integrates eq. (1) with the tabulated model (:mod:`biped_pin.reduced_model`) under a
controller (:mod:`biped_pin.control`) until the swing foot touches down, then applies the
impact map of :mod:`biped_pin.impact` (Pinocchio, exact) and relabels the legs. States are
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
* no touchdown within ``max_step_time``.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from ._common import readonly
from .control import Controller, Passive, control_torque, output
from .errors import BipedPinError
from .impact import DEFAULT_MU, impact_map
from .reduced_model import ReducedModel, _point_kinematics
from .virtual_constraint import VirtualConstraint
from .walker import Walker

FloatArray = NDArray[np.float64]


class StopReason(enum.StrEnum):
    """Why a simulation ended."""

    COMPLETED = "completed the requested steps"
    THETA_NOT_MONOTONIC = "CG1: theta stopped being monotonic (theta_dot = 0)"
    NORMAL_FORCE = "CG2: normal ground reaction reached zero (the stance foot would lift off)"
    FRICTION = "CG3: |F_T / F_N| exceeded mu (the stance foot would slip)"
    INVALID_IMPACT = "invalid impact (normal impulse, friction cone or lift-off of the old stance foot)"
    SCUFF = "the swing foot scuffed the ground before touchdown"
    BASE_FALL = "the hip (base) fell below the minimum height"
    NO_TOUCHDOWN = "no touchdown within the maximum step time"
    CONTROL = "the controller cannot act (singular decoupling)"
    NON_FINITE = "a non-finite (overflowing) state, torque or ground reaction"
    INTEGRATOR = "the integrator gave up (step size underflow or too many steps: a stiff or overflowing input)"


@dataclass(frozen=True)
class SimulationOptions:
    """Settings of :func:`simulate`.

    Attributes:
        steps: Number of steps to simulate (>= 1).
        mu: Friction coefficient of the CG3 and impact checks.
        max_step_time: Longest step before NO_TOUCHDOWN [s].
        touchdown_after_s: Touchdown is armed once s >= this.
        min_swing_ahead: ... and the swing foot is this far ahead of the stance foot [m].
        ignore_ground_pass: Do not stop when the swing foot passes below the ground before
            touchdown is armed (compass-gait convention); off by default.
        min_base_height: BASE_FALL below this height of the base origin [m].
        check_contact: Stop on CG2/CG3 (off for a passive analysis that only wants the map).
        rtol: Integrator relative tolerance.
        atol: Integrator absolute tolerance.
        method: ``scipy.integrate.solve_ivp`` method (e.g. "DOP853", "Radau").
        sample_dt: Output sampling interval [s] (events are added exactly).
        backend: ``"compiled"`` (default): the numba kernel of :mod:`biped_pin.compiled_simulation`
            (used when ``method`` is "DOP853" and the model comes from ``tabulate``);
            ``"scipy"``: the reference route (scipy ``solve_ivp``, Pinocchio impact).
        max_integrator_steps: Most integrator steps in one walking step before the walk stops
            with INTEGRATOR (bounds the run time of a stiff input such as a huge gain).
    """

    steps: int = 3
    mu: float = DEFAULT_MU
    max_step_time: float = 2.0
    touchdown_after_s: float = 0.5
    min_swing_ahead: float = 0.0
    ignore_ground_pass: bool = False
    min_base_height: float = 0.05
    check_contact: bool = True
    rtol: float = 1e-10
    atol: float = 1e-11
    method: str = "DOP853"
    sample_dt: float = 0.002
    backend: str = "compiled"
    max_integrator_steps: int = 20000

    def __post_init__(self) -> None:
        if int(self.steps) < 1:
            raise BipedPinError(f"options.steps: must be >= 1, got {self.steps!r}")
        if self.backend not in ("compiled", "scipy"):
            raise BipedPinError(f"options.backend: must be 'compiled' or 'scipy', got {self.backend!r}")
        if int(self.max_integrator_steps) < 1:
            raise BipedPinError(f"options.max_integrator_steps: must be >= 1, got {self.max_integrator_steps!r}")
        for name in ("mu", "max_step_time", "rtol", "atol", "sample_dt"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise BipedPinError(f"options.{name}: must be a positive number, got {value!r}")


@dataclass(frozen=True)
class StepSummary:
    """One completed (or the last, partial) step.

    Attributes:
        index: Step number from 0.
        stance: Stance leg.
        duration: [s].
        length: Stance foot to swing foot at touchdown, along the ground [m] (NaN if none).
        speed: length / duration [m/s].
        peak_torque: max |u| [N m].
        peak_power: max |u qd_i| [W].
        max_friction_ratio: max |F_T / F_N|.
        min_normal_force: min F_N [N].
        cost_u4: integral of u^4 dt over the step [N^4 m^4 s].
        impulse: Touchdown impulse (f_T, f_N) [N s] (NaN if none).
    """

    index: int
    stance: str
    duration: float
    length: float
    speed: float
    peak_torque: float
    peak_power: float
    max_friction_ratio: float
    min_normal_force: float
    cost_u4: float
    impulse: tuple[float, float]

    def as_dict(self) -> dict:
        """JSON-able dict (SI units in the key names)."""
        return {
            "index": self.index,
            "stance": self.stance,
            "duration_s": self.duration,
            "length_m": self.length,
            "speed_mps": self.speed,
            "peak_torque_Nm": self.peak_torque,
            "peak_power_W": self.peak_power,
            "max_friction_ratio": self.max_friction_ratio,
            "min_normal_grf_N": self.min_normal_force,
            "cost_int_u4": self.cost_u4,
            "impulse_Ns": list(self.impulse),
        }


@dataclass(frozen=True)
class Trajectory:
    """A hybrid simulation's result (sampled every ``sample_dt`` plus every event).

    Attributes:
        t: Time (n,) [s].
        q: (q_i, q_m) of the stance leg of the moment (n, 2) [rad].
        qd: (dq_i, dq_m) (n, 2) [rad/s].
        u: Motor torque (n,) [N m].
        power: u * dq_i (n,) [W].
        grf: Ground reaction (F_T, F_N) at the stance foot, ground frame (n, 2) [N].
        step: Step index of each sample (n,).
        stance_foot_x: Ground-frame x of the stance foot of each sample (n,) [m].
        steps: Per-step summaries.
        reason: Why it stopped.
        detail: Human-readable detail of the stop (time, state).
        post_impact_states: Post-impact states x+ after each touchdown, new labels (k, 4).
        pre_impact_states: Pre-impact states x- at each touchdown (k, 4).
        stances: Stance leg of each step.
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    u: FloatArray
    power: FloatArray
    grf: FloatArray
    step: NDArray[np.int64]
    stance_foot_x: FloatArray
    steps: tuple[StepSummary, ...]
    reason: StopReason
    detail: str
    post_impact_states: FloatArray
    pre_impact_states: FloatArray
    stances: tuple[str, ...] = field(default=())

    @property
    def completed(self) -> bool:
        """True when all requested steps were walked."""
        return self.reason is StopReason.COMPLETED

    def summary(self) -> dict:
        """JSON-able per-step summary and totals."""
        return {
            "reason": self.reason.name,
            "reason_text": self.reason.value,
            "detail": self.detail,
            "steps": [s.as_dict() for s in self.steps],
        }


@dataclass(frozen=True)
class _Context:
    walker: Walker
    model: ReducedModel
    constraint: VirtualConstraint | None
    controller: Controller
    options: SimulationOptions


def _evaluate(ctx: _Context, x: np.ndarray, stance: str) -> tuple[float, np.ndarray, np.ndarray]:
    """(u, qdd, grf) at the state x."""
    q, qd = x[:2], x[2:]
    u, qdd, sample = control_torque(ctx.model, ctx.constraint, ctx.controller, q, qd, stance)
    _, _, first_moment_acc = _point_kinematics(sample.first_moment, q, qd, qdd)
    grf = first_moment_acc - ctx.model.total_mass * ctx.model.gravity_vector
    return u, qdd, grf


def _progress(ctx: _Context, theta: float, theta_plus: float, theta_minus: float) -> float:
    """s of eq. (4); a passive walker has no h_d, so only the swing-ahead test arms touchdown."""
    if ctx.constraint is None:
        return 1.0
    return (theta - theta_plus) / (theta_minus - theta_plus)


class _Segments:
    """Dense outputs of consecutive integration phases of one step."""

    def __init__(self) -> None:
        self.parts: list[tuple[float, float, object]] = []

    def add(self, sol) -> None:
        self.parts.append((float(sol.t[0]), float(sol.t[-1]), sol.sol))

    def __call__(self, t: np.ndarray) -> np.ndarray:
        out = np.empty((t.size, 4))
        for k, tk in enumerate(t):
            for lo, hi, fn in self.parts:
                if tk <= hi or (lo, hi, fn) is self.parts[-1]:
                    out[k] = fn(tk)
                    break
        return out


def _integrate_step(ctx: _Context, t0: float, x0: np.ndarray, stance: str, theta_plus: float, theta_minus: float):
    """One single-support phase in two parts: until touchdown is armed, then until touchdown.

    Returns (segments, event name or None, event time, event state, last solver message).
    """
    opts = ctx.options
    direction = math.copysign(1.0, theta_minus - theta_plus)
    base0 = ctx.model.point_state("base", x0[:2], x0[2:], None, stance)[0][1]
    min_base = min(opts.min_base_height, 0.5 * base0)

    calls = [0]

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        # A failure stops the step (never a silent zero or NaN): the controller cannot act, the
        # state or torque is not finite, or the integrator works unboundedly long (stiff input).
        calls[0] += 1
        if calls[0] > 16 * opts.max_integrator_steps:
            raise _StepFailure("integrator", t, x, "over max_integrator_steps integrator steps in one walking step")
        try:
            u, qdd, _ = _evaluate(ctx, x, stance)
        except BipedPinError as e:
            raise _StepFailure("control", t, x, str(e)) from e
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(qdd)) and math.isfinite(u)):
            raise _StepFailure("nonfinite", t, x, "the state or torque became non-finite")
        return np.array([x[2], x[3], qdd[0], qdd[1]])

    def swing(x: np.ndarray) -> np.ndarray:
        return ctx.model.point_state("swing_foot", x[:2], x[2:], None, stance)[0]

    def arm(_t: float, x: np.ndarray) -> float:
        # Armed once s >= touchdown_after_s, the swing foot is far enough ahead and above ground.
        pos = swing(x)
        return min(
            _progress(ctx, x[1], theta_plus, theta_minus) - opts.touchdown_after_s,
            float(pos[0]) - opts.min_swing_ahead,
            float(pos[1]),
        )

    def touchdown(_t: float, x: np.ndarray) -> float:
        return float(swing(x)[1])

    def scuff(_t: float, x: np.ndarray) -> float:
        return 1.0 if opts.ignore_ground_pass else float(swing(x)[1]) + 1e-9

    def theta_reversal(_t: float, x: np.ndarray) -> float:
        return direction * float(x[3])  # positive while theta moves towards theta^-

    def normal_force(_t: float, x: np.ndarray) -> float:
        if not opts.check_contact:
            return 1.0
        try:
            return float(_evaluate(ctx, x, stance)[2][1])
        except BipedPinError:
            return -1.0

    def friction(_t: float, x: np.ndarray) -> float:
        if not opts.check_contact:
            return 1.0
        try:
            grf = _evaluate(ctx, x, stance)[2]
        except BipedPinError:
            return -1.0
        return float(opts.mu * grf[1] - abs(grf[0]))

    def base_fall(_t: float, x: np.ndarray) -> float:
        return float(ctx.model.point_state("base", x[:2], x[2:], None, stance)[0][1]) - min_base

    common = {"theta": theta_reversal, "normal": normal_force, "friction": friction, "base": base_fall}
    phases = [{"armed": arm, "scuff": scuff, **common}, {"touchdown": touchdown, **common}]
    segments = _Segments()
    t_start, x_start, t_final = t0, np.array(x0, float), t0 + opts.max_step_time
    message = ""
    try:
        with np.errstate(over="raise", invalid="raise"):
            _evaluate(ctx, x_start, stance)
    except BipedPinError as e:
        return segments, "control", t0, x_start, str(e)
    except FloatingPointError as e:
        return segments, "nonfinite", t0, x_start, f"floating-point overflow at the start of the step ({e})"
    # A limit already broken at the start never crosses zero: report it at once.
    for name in ("theta", "normal", "friction", "base"):
        if common[name](t0, x_start) < 0.0:
            return segments, name, t0, x_start, "violated at the start of the step"
    for events in phases:
        funcs = []
        for name, fn in events.items():
            wrapped = (lambda f: lambda t, x: f(t, x))(fn)
            wrapped.terminal = True
            wrapped.direction = 1.0 if name == "armed" else -1.0
            funcs.append(wrapped)
        if arm(t_start, x_start) >= 0.0 and "armed" in events:
            continue  # already armed (e.g. a start state past the arming point)
        try:
            with np.errstate(over="raise", invalid="raise"):
                sol = solve_ivp(
                    rhs,
                    (t_start, t_final),
                    x_start,
                    method=opts.method,
                    rtol=opts.rtol,
                    atol=opts.atol,
                    events=funcs,
                    dense_output=True,
                )
        except FloatingPointError as e:
            return segments, "nonfinite", t_start, x_start, f"floating-point overflow ({e})"
        except _StepFailure as e:
            return segments, e.kind, e.t, e.x, e.message
        message = sol.message
        if sol.sol is not None:
            segments.add(sol)
        hit = None
        for name, t_ev, x_ev in zip(events, sol.t_events, sol.y_events, strict=True):
            if len(t_ev):
                hit = (name, float(t_ev[0]), np.array(x_ev[0]))
                break
        if hit is None:
            return segments, None, float(sol.t[-1]), np.array(sol.y[:, -1]), message
        name, t_ev, x_ev = hit
        if name != "armed":
            return segments, name, t_ev, x_ev, message
        t_start, x_start = t_ev, x_ev
    return segments, None, t_start, x_start, message


class _StepFailure(Exception):
    """Raised inside the reference route's right-hand side to stop the step with a reason."""

    def __init__(self, kind: str, t: float, x: np.ndarray, message: str) -> None:
        super().__init__(message)
        self.kind, self.t, self.x, self.message = kind, float(t), np.array(x, dtype=float), message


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


def simulate(
    walker: Walker,
    model: ReducedModel,
    constraint: VirtualConstraint | None,
    controller: Controller,
    x0: np.ndarray,
    stance: str | None = None,
    options: SimulationOptions | None = None,
    progress: Callable[[int, int], None] | None = None,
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

    Returns:
        The trajectory; ``reason`` says why it stopped (it never raises from the integrator).
    """
    opts = options or SimulationOptions()
    stance = walker.legs[0] if stance is None else stance
    ctx = _Context(walker, model, constraint, controller if constraint is not None else Passive(), opts)
    x = np.array(x0, dtype=float)
    if x.shape != (4,) or not np.all(np.isfinite(x)):
        raise BipedPinError(f"initial state must be four finite numbers (q_i, q_m, dq_i, dq_m), got {x0!r}")
    if opts.backend == "compiled" and opts.method == "DOP853" and set(model.relabel) == set(model.tables):
        from .compiled_simulation import simulate_compiled

        return simulate_compiled(walker, model, constraint, controller, x, stance, opts, progress)
    if constraint is not None:
        theta_plus, theta_minus = constraint.theta_plus, constraint.theta_minus
    else:  # passive: theta_dot's initial sign gives the walking direction (CG1)
        theta_plus, theta_minus = float(x[1]), float(x[1]) + (math.copysign(1.0, x[3]) if x[3] != 0.0 else -1.0)
    t0, foot_x = 0.0, 0.0
    ts, xs, steps_idx, feet = [], [], [], []
    summaries, post, pre, stances = [], [], [], []
    reason, detail = StopReason.COMPLETED, ""
    for k in range(int(opts.steps)):
        stances.append(stance)
        segments, event, t_end, x_end, message = _integrate_step(ctx, t0, x, stance, theta_plus, theta_minus)
        grid = np.arange(t0, t_end, opts.sample_dt)
        samples = np.vstack([segments(grid), x_end[None, :]]) if grid.size and segments.parts else x_end[None, :]
        times = np.append(grid, t_end)
        ts.append(times)
        xs.append(samples)
        steps_idx.append(np.full(times.size, k))
        feet.append(np.full(times.size, foot_x))
        step_u = np.array([_safe_u(ctx, s, stance) for s in samples])
        grf = np.array([_safe_grf(ctx, s, stance) for s in samples])
        impulse = (math.nan, math.nan)
        length = math.nan
        if event == "touchdown":
            pos, _ = model.point_state("swing_foot", x_end[:2], x_end[2:], None, stance)
            length = float(pos[0])
            try:
                r = impact_map(walker, x_end[:2], x_end[2:], stance, mu=opts.mu)
            except BipedPinError as e:
                reason, detail = StopReason.INVALID_IMPACT, f"step {k} at t = {t_end:.4f} s: {e}"
                summaries.append(_summary(k, stance, times, step_u, samples, grf, length, impulse))
                break
            impulse = (float(r.impulse[0]), float(r.impulse[1]))
            summaries.append(_summary(k, stance, times, step_u, samples, grf, length, impulse))
            pre.append(x_end)
            if not r.valid:
                reason = StopReason.INVALID_IMPACT
                detail = f"step {k} at t = {t_end:.4f} s: " + ", ".join(f"{n} = {v}" for n, v in r.flags().items())
                break
            x = np.concatenate([r.q_after, r.qd_after])
            post.append(x)
            if progress is not None:
                progress(k + 1, int(opts.steps))
            stance = r.stance_after
            foot_x += length
            t0 = t_end
            continue
        summaries.append(_summary(k, stance, times, step_u, samples, grf, length, impulse))
        reason = StopReason.NO_TOUCHDOWN if event is None else _EVENT_REASON[event]
        if event is None and t_end < t0 + opts.max_step_time - 1e-9:
            reason = StopReason.INTEGRATOR
            detail = f"step {k}: integrator stopped at t = {t_end:.4f} s ({message})"
        elif event in ("control", "nonfinite", "integrator"):
            detail = f"step {k} at t = {t_end:.4f} s, state {np.array2string(x_end, precision=4)}: {message}"
        else:
            detail = f"step {k} at t = {t_end:.4f} s, state {np.array2string(x_end, precision=4)}"
        break
    t = np.concatenate(ts)
    states = np.vstack(xs)
    u = np.array([_safe_u(ctx, s, st) for s, st in zip(states, _stance_per_sample(steps_idx, stances), strict=True)])
    grf = np.array(
        [_safe_grf(ctx, s, st) for s, st in zip(states, _stance_per_sample(steps_idx, stances), strict=True)]
    )
    return _trajectory(t, states, u, grf, steps_idx, feet, summaries, reason, detail, post, pre, stances)


def _trajectory(t, states, u, grf, steps_idx, feet, summaries, reason, detail, post, pre, stances) -> Trajectory:
    """The frozen Trajectory of a walk's samples and per-step lists (shared by both routes)."""
    return Trajectory(
        t=readonly(t),
        q=readonly(states[:, :2]),
        qd=readonly(states[:, 2:]),
        u=readonly(u),
        power=readonly(u * states[:, 2]),
        grf=readonly(grf),
        step=np.concatenate(steps_idx),
        stance_foot_x=readonly(np.concatenate(feet)),
        steps=tuple(summaries),
        reason=reason,
        detail=detail,
        post_impact_states=readonly(np.array(post).reshape(-1, 4)),
        pre_impact_states=readonly(np.array(pre).reshape(-1, 4)),
        stances=tuple(stances),
    )


def _stance_per_sample(steps_idx: list[np.ndarray], stances: list[str]) -> list[str]:
    return [stances[int(k)] for k in np.concatenate(steps_idx)]


def _safe_u(ctx: _Context, x: np.ndarray, stance: str) -> float:
    try:
        with np.errstate(over="ignore", invalid="ignore"):  # an overflowed walk's last samples
            return _evaluate(ctx, x, stance)[0]
    except BipedPinError:
        return math.nan


def _safe_grf(ctx: _Context, x: np.ndarray, stance: str) -> np.ndarray:
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            return _evaluate(ctx, x, stance)[2]
    except BipedPinError:
        return np.full(2, math.nan)


def _summary(k, stance, times, u, states, grf, length, impulse) -> StepSummary:
    duration = float(times[-1] - times[0])
    power = np.abs(u * states[:, 2])
    ratio = np.abs(grf[:, 0]) / np.where(grf[:, 1] > 0.0, grf[:, 1], np.nan)
    cost = float(np.trapezoid(u**4, times)) if times.size > 1 else 0.0
    return StepSummary(
        index=k,
        stance=stance,
        duration=duration,
        length=length,
        speed=length / duration if duration > 0.0 and math.isfinite(length) else math.nan,
        peak_torque=float(np.nanmax(np.abs(u))) if np.any(np.isfinite(u)) else math.nan,
        peak_power=float(np.nanmax(power)) if np.any(np.isfinite(power)) else math.nan,
        max_friction_ratio=float(np.nanmax(ratio)) if np.any(np.isfinite(ratio)) else math.inf,
        min_normal_force=float(np.nanmin(grf[:, 1])) if np.any(np.isfinite(grf[:, 1])) else math.nan,
        cost_u4=cost,
        impulse=impulse,
    )


def output_error(constraint: VirtualConstraint, trajectory: Trajectory) -> FloatArray:
    """y = q_i - h_d(theta) along a trajectory (n,) [rad]."""
    return readonly([output(constraint, q, qd)[0] for q, qd in zip(trajectory.q, trajectory.qd, strict=True)])
