"""One single-support phase integrated to its next event (arming, touchdown, CG1-CG3, scuff, fall).

The state x = (q_i, q_m, dq_i, dq_m) evolves under the tabulated model and the controller; the
events are terminal zero crossings of :func:`scipy.integrate.solve_ivp`. A push during the step
(:class:`Push`) cuts the integration at its time, jumps the velocities and integrates on with a
fresh solver, as the compiled kernel does.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from biped_pin.dynamics.tabulated import TabulatedModel
from biped_pin.errors import BipedPinError
from biped_pin.model.walker import Walker
from biped_pin.walking.control import Controller, control_torque
from biped_pin.walking.trajectory import SimulationOptions
from biped_pin.walking.virtual_constraint import VirtualConstraint

FloatArray = NDArray[np.float64]

#: An event function of solve_ivp: g(t, x), a stop where it crosses zero.
EventFn = Callable[[float, np.ndarray], float]


@dataclass(frozen=True)
class StepContext:
    """What one step is walked with; ``ground_height`` is the touchdown guard's height [m]."""

    walker: Walker
    model: TabulatedModel
    constraint: VirtualConstraint | None
    controller: Controller
    options: SimulationOptions
    ground_height: float = 0.0


@dataclass(frozen=True)
class Push:
    """A push during a step: at time ``time`` [s] (absolute) the state x becomes ``apply(x)``."""

    time: float
    apply: Callable[[np.ndarray], np.ndarray]


def evaluate_state(ctx: StepContext, x: np.ndarray, stance: str) -> tuple[float, np.ndarray, np.ndarray]:
    """(u, qdd, grf) at the state x."""
    q, qd = x[:2], x[2:]
    u, qdd, sample = control_torque(ctx.model, ctx.constraint, ctx.controller, q, qd, stance)
    return u, qdd, ctx.model.ground_reaction(q, qd, qdd, stance, sample)


def _progress(ctx: StepContext, theta: float, theta_plus: float, theta_minus: float) -> float:
    """s of eq. (4); a passive walker has no h_d, so only the swing-ahead test arms touchdown."""
    if ctx.constraint is None:
        return 1.0
    return (theta - theta_plus) / (theta_minus - theta_plus)


#: A solve_ivp event function g(t, x): the event is where it crosses zero.
_Event = Callable[[float, np.ndarray], float]


class Segments:
    """Dense outputs of consecutive integration phases of one step."""

    def __init__(self) -> None:
        self.parts: list[tuple[float, float, Callable[[float], np.ndarray]]] = []

    def add(self, sol: Any) -> None:  # scipy's OdeResult (untyped)
        self.parts.append((float(sol.t[0]), float(sol.t[-1]), sol.sol))

    def __call__(self, t: np.ndarray) -> np.ndarray:
        out = np.empty((t.size, 4))
        for k, tk in enumerate(t):
            for lo, hi, fn in self.parts:
                if tk <= hi or (lo, hi, fn) is self.parts[-1]:
                    out[k] = fn(tk)
                    break
        return out


def integrate_step(
    ctx: StepContext,
    t0: float,
    x0: np.ndarray,
    stance: str,
    theta_plus: float,
    theta_minus: float,
    push: Push | None = None,
) -> tuple[Segments, str | None, float, np.ndarray, str]:
    """One single-support phase in two parts: until touchdown is armed, then until touchdown.

    A ``push`` due before the step ends cuts the part it falls in: the velocity jump, the limits
    checked at the pushed state, then a fresh solver to the end.

    Returns (segments, event name or None, event time, event state, last solver message).
    """
    opts = ctx.options

    calls = [0]

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        # A failure stops the step (never a silent zero or NaN): the controller cannot act, the
        # state or torque is not finite, or the integrator works unboundedly long (stiff input).
        calls[0] += 1
        if calls[0] > 16 * opts.max_integrator_steps:
            raise _StepFailure("integrator", t, x, "over max_integrator_steps integrator steps in one walking step")
        try:
            u, qdd, _ = evaluate_state(ctx, x, stance)
        except BipedPinError as e:
            raise _StepFailure("control", t, x, str(e)) from e
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(qdd)) and math.isfinite(u)):
            raise _StepFailure("nonfinite", t, x, "the state or torque became non-finite")
        return np.array([x[2], x[3], qdd[0], qdd[1]])

    arm, common, phases = _event_functions(ctx, x0, stance, theta_plus, theta_minus)
    segments = Segments()
    t_start, x_start, t_final = t0, np.array(x0, float), t0 + opts.max_step_time
    broken = _broken_limit(ctx, common, t0, x_start, stance)
    if broken is not None:
        return segments, broken[0], t0, x_start, broken[1]
    message = ""
    for events in phases:
        if arm(t_start, x_start) >= 0.0 and "armed" in events:
            continue  # already armed (e.g. a start state past the arming point)
        while True:
            cut = push is not None and push.time < t_final
            t_bound = push.time if cut and push is not None else t_final
            solved = _solve(rhs, events, t_start, x_start, t_bound, opts)
            if isinstance(solved, tuple):
                kind, t_fail, x_fail, why = solved
                return segments, kind, t_fail, x_fail, why
            message = solved.message
            if solved.sol is not None:
                segments.add(solved)
            hit = _first_event(events, solved)
            if hit is None and cut and push is not None:
                t_start, x_start = t_bound, push.apply(np.array(solved.y[:, -1]))
                push = None
                broken = _broken_limit(ctx, common, t_start, x_start, stance)
                if broken is not None:
                    return segments, broken[0], t_start, x_start, broken[1]
                continue
            if hit is None:
                return segments, None, float(solved.t[-1]), np.array(solved.y[:, -1]), message
            name, t_ev, x_ev = hit
            if name != "armed":
                return segments, name, t_ev, x_ev, message
            t_start, x_start = t_ev, x_ev
            break
    return segments, None, t_start, x_start, message


def _broken_limit(
    ctx: StepContext, common: dict[str, EventFn], t: float, x: np.ndarray, stance: str
) -> tuple[str, str] | None:
    """(event, message) of a failure of the closed loop or a limit already broken at x (a limit broken
    at the start of a step or right after a push never crosses zero: it is reported at once), or None."""
    try:
        with np.errstate(over="raise", invalid="raise"):
            evaluate_state(ctx, x, stance)
    except BipedPinError as e:
        return "control", str(e)
    except FloatingPointError as e:
        return "nonfinite", f"floating-point overflow at the start of the step ({e})"
    for name in ("theta", "normal", "friction", "base"):
        if common[name](t, x) < 0.0:
            return name, "violated at the start of the step"
    return None


def _solve(
    rhs: Callable[[float, np.ndarray], np.ndarray],
    events: dict[str, EventFn],
    t_start: float,
    x_start: np.ndarray,
    t_bound: float,
    opts: SimulationOptions,
) -> Any:
    """solve_ivp from (t_start, x_start) to t_bound with the terminal ``events``, or (event, t, x, message)
    of a failure (overflow, a failing right-hand side)."""
    funcs = []
    for name, fn in events.items():
        wrapped: Any = (lambda f: lambda t, x: f(t, x))(fn)
        wrapped.terminal = True
        wrapped.direction = 1.0 if name == "armed" else -1.0
        funcs.append(wrapped)
    try:
        with np.errstate(over="raise", invalid="raise"):
            return solve_ivp(
                rhs,
                (t_start, t_bound),
                x_start,
                method=opts.method,
                rtol=opts.rtol,
                atol=opts.atol,
                events=funcs,
                dense_output=True,
            )
    except FloatingPointError as e:
        return "nonfinite", t_start, x_start, f"floating-point overflow ({e})"
    except _StepFailure as e:
        return e.kind, e.t, e.x, e.message


def _first_event(events: dict[str, EventFn], sol: Any) -> tuple[str, float, np.ndarray] | None:
    """(name, time, state) of the first of ``events`` (in their order) that stopped ``sol``, or None."""
    for name, t_ev, x_ev in zip(events, sol.t_events, sol.y_events, strict=True):
        if len(t_ev):
            return name, float(t_ev[0]), np.array(x_ev[0])
    return None


class _StepFailure(Exception):
    """Raised inside the reference route's right-hand side to stop the step with a reason."""

    def __init__(self, kind: str, t: float, x: np.ndarray, message: str) -> None:
        super().__init__(message)
        self.kind, self.t, self.x, self.message = kind, float(t), np.array(x, dtype=float), message


def _event_functions(
    ctx: StepContext, x0: np.ndarray, stance: str, theta_plus: float, theta_minus: float
) -> tuple[_Event, dict[str, _Event], list[dict[str, _Event]]]:
    """The arming test, the limits checked all step, and the events of the two phases of a step."""
    opts = ctx.options
    direction = math.copysign(1.0, theta_minus - theta_plus)
    base0 = ctx.model.point_state("base", x0[:2], x0[2:], None, stance)[0][1]
    min_base = min(opts.min_base_height, 0.5 * base0)
    ground = ctx.ground_height  # the touchdown guard's height (scuff stays on the stance foot's ground)

    def swing(x: np.ndarray) -> np.ndarray:
        result: np.ndarray = ctx.model.point_state("swing_foot", x[:2], x[2:], None, stance)[0]
        return result

    def arm(_t: float, x: np.ndarray) -> float:
        # Armed once s >= touchdown_after_s, the swing foot is far enough ahead and above ground.
        pos = swing(x)
        return min(
            _progress(ctx, x[1], theta_plus, theta_minus) - opts.touchdown_after_s,
            float(pos[0]) - opts.min_swing_ahead,
            float(pos[1]) - ground,
        )

    def touchdown(_t: float, x: np.ndarray) -> float:
        return float(swing(x)[1]) - ground

    def scuff(_t: float, x: np.ndarray) -> float:
        return 1.0 if opts.ignore_ground_pass else float(swing(x)[1]) + 1e-9

    def theta_reversal(_t: float, x: np.ndarray) -> float:
        return direction * float(x[3])  # positive while theta moves towards theta^-

    def normal_force(_t: float, x: np.ndarray) -> float:
        if not opts.check_contact:
            return 1.0
        try:
            return float(evaluate_state(ctx, x, stance)[2][1])
        except BipedPinError:
            return -1.0

    def friction(_t: float, x: np.ndarray) -> float:
        if not opts.check_contact:
            return 1.0
        try:
            grf = evaluate_state(ctx, x, stance)[2]
        except BipedPinError:
            return -1.0
        return float(opts.mu * grf[1] - abs(grf[0]))

    def base_fall(_t: float, x: np.ndarray) -> float:
        return float(ctx.model.point_state("base", x[:2], x[2:], None, stance)[0][1]) - min_base

    common: dict[str, _Event] = {
        "theta": theta_reversal,
        "normal": normal_force,
        "friction": friction,
        "base": base_fall,
    }
    phases: list[dict[str, _Event]] = [{"armed": arm, "scuff": scuff, **common}, {"touchdown": touchdown, **common}]
    return arm, common, phases
