"""What a walk gives and how it is set up: stop reasons, options, per-step summaries, the trajectory."""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from biped_pin._common import readonly
from biped_pin.dynamics.impact import DEFAULT_MU
from biped_pin.errors import BipedPinError
from biped_pin.walking.control import output
from biped_pin.walking.virtual_constraint import VirtualConstraint

FloatArray = NDArray[np.float64]

#: Largest spacing of the grid on which a step's summary (extremes of torque, power, friction
#: ratio and normal force; the u^4 cost) is evaluated [s], whatever the output ``sample_dt``: a
#: coarse output (the return map's 0.1 s) would otherwise miss the peaks (0.457 instead of 0.598
#: for the default gait's friction ratio). At 0.5 ms the extremes are within ~2e-5 of a 0.1 ms
#: resampling; the extra samples cost about 1 ms a step on the compiled route.
SUMMARY_DT: float = 5e-4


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
        backend: ``"compiled"`` (default): the numba kernel of :mod:`biped_pin.walking.compiled_simulation`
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

    def as_dict(self) -> dict[str, Any]:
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
        stance_foot_z: Ground-frame z of the stance foot of each sample (n,) [m]: the touchdown
            heights of the steps before (0 on level ground; None: not recorded).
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
    stance_foot_z: FloatArray | None = None

    @property
    def completed(self) -> bool:
        """True when all requested steps were walked."""
        return self.reason is StopReason.COMPLETED

    def summary(self) -> dict[str, Any]:
        """JSON-able per-step summary and totals."""
        return {
            "reason": self.reason.name,
            "reason_text": self.reason.value,
            "detail": self.detail,
            "steps": [s.as_dict() for s in self.steps],
        }


def summary_spacing(sample_dt: float) -> float | None:
    """Spacing of a step's summary grid when the output grid (``sample_dt``) is coarser than
    :data:`SUMMARY_DT`, else None (the output samples are dense enough)."""
    return SUMMARY_DT if sample_dt > SUMMARY_DT else None


def step_summary(
    k: int,
    stance: str,
    times: FloatArray,
    u: FloatArray,
    states: FloatArray,
    grf: FloatArray,
    length: float,
    impulse: tuple[float, float],
) -> StepSummary:
    """The :class:`StepSummary` of one step's samples (shared by the scipy and compiled routes).

    The samples must be no coarser than :data:`SUMMARY_DT` (see :func:`summary_spacing`): the
    extremes are the samples' extremes.
    """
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


#: Resolution of the contact checks on a step's summary grid: |F_T/F_N| above mu by more than this [-], or
#: F_N below minus this [N], is a breach. The events of CG2/CG3 are checked only at the integrator's steps,
#: which can be milliseconds apart at tight tolerances and step over a brief excursion; the summary grid
#: (:data:`SUMMARY_DT`) catches it. The margin keeps an optimum that sits on the friction bound to the
#: optimiser's constraint tolerance (~1e-7) from being called a slip.
GRID_CONTACT_TOL: float = 1e-6


def grid_contact_breach(times: FloatArray, grf: FloatArray, mu: float) -> tuple[StopReason, str] | None:
    """The first CG2/CG3 breach on a step's summary samples (see :data:`GRID_CONTACT_TOL`), or None.

    Returns the stop reason and a detail naming the time and the value.
    """
    normal, tangential = grf[:, 1], np.abs(grf[:, 0])
    lifted = np.flatnonzero(normal < -GRID_CONTACT_TOL)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(normal > 0.0, tangential / normal, np.nan)
    slipped = np.flatnonzero(ratio > mu + GRID_CONTACT_TOL)
    first = min([*lifted[:1], *slipped[:1]], default=None)
    if first is None:
        return None
    where = f"at t = {float(times[first]):.4f} s on the {SUMMARY_DT * 1e3:g} ms summary grid (between integrator steps)"
    if lifted.size and lifted[0] == first:
        return StopReason.NORMAL_FORCE, f"F_N = {float(normal[first]):.3g} N {where}"
    return StopReason.FRICTION, f"|F_T/F_N| = {float(ratio[first]):.6g} > mu = {mu:g} {where}"


def make_trajectory(
    t: FloatArray,
    states: FloatArray,
    u: FloatArray,
    grf: FloatArray,
    steps_idx: Sequence[NDArray[np.int64]],
    feet: Sequence[FloatArray],
    summaries: Sequence[StepSummary],
    reason: StopReason,
    detail: str,
    post: Sequence[FloatArray],
    pre: Sequence[FloatArray],
    stances: Sequence[str],
) -> Trajectory:
    """The frozen Trajectory of a walk's samples and per-step lists (shared by both routes).

    ``feet``: per step, the stance foot's ground-frame (x, z) at each of its samples (n_k, 2).
    """
    foot = np.concatenate(feet)
    return Trajectory(
        t=readonly(t),
        q=readonly(states[:, :2]),
        qd=readonly(states[:, 2:]),
        u=readonly(u),
        power=readonly(u * states[:, 2]),
        grf=readonly(grf),
        step=np.concatenate(steps_idx),
        stance_foot_x=readonly(foot[:, 0]),
        steps=tuple(summaries),
        reason=reason,
        detail=detail,
        post_impact_states=readonly(np.array(post).reshape(-1, 4)),
        pre_impact_states=readonly(np.array(pre).reshape(-1, 4)),
        stances=tuple(stances),
        stance_foot_z=readonly(foot[:, 1]),
    )


def output_error(constraint: VirtualConstraint, trajectory: Trajectory) -> FloatArray:
    """y = q_i - h_d(theta) along a trajectory (n,) [rad]."""
    return readonly([output(constraint, q, qd)[0] for q, qd in zip(trajectory.q, trajectory.qd, strict=True)])
