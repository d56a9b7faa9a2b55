r"""Many walks in one call: N start states, each with its own disturbances, on every core.

:func:`rollout` is the batched counterpart of :func:`biped_pin.walking.simulation.simulate`: the
same compiled step (:mod:`biped_pin.walking.kernel_step`), N walks of ``options.steps`` steps, and
per step only what a study of many walks needs (the post-impact state, the step's time and
length, how it ended, the extremes of the contact and actuator checks), not the sampled
trajectory. The walks run in the nogil kernel :func:`biped_pin.walking.kernel_rollout.walk_range`
on a pool of threads (like MuJoCo's ``rollout``): disjoint blocks of walks, so every walk's record
is the same bit for bit whatever the number of threads.

Disturbances (:class:`~biped_pin.walking.disturbances.Disturbances`, the type ``simulate`` takes too),
per walk and per step: the friction coefficient, the ground height at touchdown (a step up or down),
a velocity jump after the impact, and a push (an impulse at the body at a given time of the step);
see :mod:`biped_pin.walking.disturbances` for their definitions and ranges.

A walk that stops (a fall, a slip, a bad impact, ...) leaves its later steps unwalked
(``outcome == OUT_NOT_WALKED``, NaN numbers).

Memory: one step's record is :data:`BYTES_PER_STEP` bytes; 10,000 walks x 20 steps take ~34 MiB.
A batch over :data:`MAX_BYTES` is refused before it starts.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import os
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from biped_pin._checks import INTEGER, NUMBER, door
from biped_pin._common import readonly
from biped_pin.dynamics.tabulated import TabulatedModel
from biped_pin.errors import RolloutError
from biped_pin.walking import kernel_rollout as kr
from biped_pin.walking import kernel_step as ks
from biped_pin.walking.compiled_simulation import KERNEL_STOP_REASON, packed_for
from biped_pin.walking.control import Controller
from biped_pin.walking.disturbances import Disturbances, schedule
from biped_pin.walking.kernel import P_MU
from biped_pin.walking.trajectory import SUMMARY_DT, SimulationOptions, StopReason
from biped_pin.walking.virtual_constraint import VirtualConstraint

FloatArray = NDArray[np.float64]

OUT_TOUCHDOWN = ks.OUT_TOUCHDOWN
OUT_INVALID_IMPACT = kr.OUT_INVALID_IMPACT
OUT_NOT_WALKED = kr.OUT_NOT_WALKED

#: Bytes of one step's record (outcome, post- and pre-impact states, time, length, five extremes) plus
#: its disturbances (mu, ground height, velocity jump, push and its time).
BYTES_PER_STEP = 1 + 8 * (4 + 4 + 2 + kr.N_EXTREMES) + 8 * (2 + 2 + 2 + 1)

#: Largest batch accepted [bytes] (records and disturbances); split a larger study into batches.
MAX_BYTES = 4 * 2**30

#: Walks per block handed to a thread (small enough to balance walks that end early).
BLOCK = 16


@dataclass(frozen=True, eq=False)
class RolloutResult:
    """Per-step records of N walks of S steps (read-only arrays; SI units).

    Attributes:
        outcome: How each step ended (N, S): ``OUT_TOUCHDOWN`` (a valid impact), a
            ``kernel_step.OUT_*`` stop code, ``OUT_INVALID_IMPACT``, or ``OUT_NOT_WALKED``.
        post_impact_states: State after each step's impact, before its velocity jump, new labels
            (N, S, 4) [rad, rad/s]; NaN where no valid impact.
        pre_impact_states: State at each step's touchdown, before its impact, old labels (N, S, 4)
            [rad, rad/s]; NaN without a touchdown (set for an invalid impact too).
        step_time: Duration of each step (N, S) [s] (up to the stop for the last one).
        step_length: Stance to swing foot at touchdown (N, S) [m] (NaN without a touchdown).
        max_friction_ratio: Largest |F_T / F_N| (N, S) (inf when F_N <= 0 throughout).
        min_normal_force: Smallest F_N (N, S) [N].
        peak_torque: Largest |u| (N, S) [N m].
        peak_power: Largest |u dq_i| (N, S) [W].
        cost_u4: Integral of u^4 over the step (N, S) [N^4 m^4 s].
        check_dt: Spacing of the extremes' grid [s].
        threads: Threads used.
    """

    outcome: NDArray[np.int8]
    post_impact_states: FloatArray
    pre_impact_states: FloatArray
    step_time: FloatArray
    step_length: FloatArray
    max_friction_ratio: FloatArray
    min_normal_force: FloatArray
    peak_torque: FloatArray
    peak_power: FloatArray
    cost_u4: FloatArray
    check_dt: float
    threads: int = field(compare=False)

    @property
    def steps_completed(self) -> NDArray[np.int64]:
        """Valid impacts of each walk (N,)."""
        result: NDArray[np.int64] = np.sum(self.outcome == OUT_TOUCHDOWN, axis=1)
        return result

    @property
    def reasons(self) -> tuple[StopReason, ...]:
        """Why each walk stopped (COMPLETED when it walked every step)."""
        return tuple(_reason(row) for row in self.outcome)


def _reason(row: np.ndarray) -> StopReason:
    last = [int(c) for c in row if c != OUT_NOT_WALKED]
    if not last or last[-1] == OUT_TOUCHDOWN:
        return StopReason.COMPLETED
    if last[-1] == OUT_INVALID_IMPACT:
        return StopReason.INVALID_IMPACT
    return KERNEL_STOP_REASON[last[-1]]


def _frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def thread_count(threads: int | None) -> int:
    """``threads``, checked (an integer >= 1), or the CPUs this process may use when None."""
    if threads is None:
        return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise RolloutError(f"threads: must be an integer >= 1, got {threads!r}")
    return int(threads)


def _checked_starts(
    model: TabulatedModel, stance: str, x0: np.ndarray, opts: SimulationOptions, check_dt: float
) -> FloatArray:
    """The start states (N, 4) of :func:`rollout`, after every check of its arguments (RolloutError)."""
    if opts.method != "DOP853" or set(model.relabel) != set(model.tables):
        raise RolloutError("rollout runs the compiled kernel: options.method 'DOP853' and a model from tabulate()")
    if stance not in model.tables:
        raise RolloutError(f"stance: {stance!r} is not a leg of {model.name}; use one of {tuple(model.tables)}")
    if not (isinstance(check_dt, (int, float)) and math.isfinite(check_dt) and 1e-6 <= check_dt <= 1.0):
        raise RolloutError(f"check_dt: must be a number of seconds in [1e-6, 1], got {check_dt!r}")
    starts = np.array(x0, dtype=float, ndmin=2) if np.ndim(x0) == 1 else np.asarray(x0, dtype=float)
    if starts.ndim != 2 or starts.shape[1] != 4:
        raise RolloutError(f"x0: expected start states of shape (N, 4) or (4,), got shape {np.shape(x0)}")
    n, steps = starts.shape[0], int(opts.steps)
    if n == 0:
        raise RolloutError("x0: no start states (N = 0); give at least one (q_i, q_m, dq_i, dq_m)")
    bad = np.argwhere(~np.all(np.isfinite(starts), axis=1))
    if bad.size:
        raise RolloutError(f"x0: walk {int(bad[0, 0])} has a non-finite start state {starts[bad[0, 0]].tolist()}")
    need = n * steps * BYTES_PER_STEP
    if need > MAX_BYTES:
        raise RolloutError(
            f"{n} walks x {steps} steps need ~{need / 2**20:.0f} MB of records (> {MAX_BYTES / 2**20:.0f} MB); "
            "split the study into smaller batches"
        )
    return starts


@door(
    model=TabulatedModel,
    constraint=(VirtualConstraint, None),
    controller=Controller,
    stance=str,
    options=(SimulationOptions, None),
    disturbances=(Disturbances, None),
    threads=(INTEGER, None),
    check_dt=NUMBER,
)
def rollout(
    model: TabulatedModel,
    constraint: VirtualConstraint | None,
    controller: Controller,
    x0: np.ndarray,
    stance: str,
    options: SimulationOptions | None = None,
    disturbances: Disturbances | None = None,
    *,
    threads: int | None = None,
    check_dt: float = SUMMARY_DT,
) -> RolloutResult:
    """Walks ``options.steps`` steps from each start state, with its disturbances, on ``threads`` threads.

    Args:
        model: From :func:`~biped_pin.dynamics.tabulated.tabulate` (the compiled route's model).
        constraint: h_d, or None (passive walker).
        controller: The controller.
        x0: Post-impact start states (q_i, q_m, dq_i, dq_m), (N, 4), or one (4,) for N = 1.
        stance: Stance leg of every walk's first step.
        options: As for :func:`~biped_pin.walking.simulation.simulate` (``method`` must be DOP853;
            ``sample_dt`` is not used: the extremes' grid is ``check_dt``).
        disturbances: Per-walk, per-step disturbances (None: none).
        threads: Threads (default: the CPUs this process may use).
        check_dt: Spacing of the grid of the extremes [s] (default the step summaries' 0.5 ms, so
            that they equal ``simulate``'s; a Monte Carlo study may take a coarser grid).

    Raises:
        RolloutError: no walks, a malformed or non-finite start state, too large a batch, a model
            without relabel tables, a bad thread count; DisturbanceError (a RolloutError) for a
            disturbance outside its range (:func:`~biped_pin.walking.disturbances.schedule`).
    """
    opts = options or SimulationOptions()
    starts = _checked_starts(model, stance, x0, opts, check_dt)
    n, steps = starts.shape[0], int(opts.steps)
    sched = schedule(disturbances, n, steps, opts, model)
    mu = sched.mu
    packs = [packed_for(model, constraint, controller, opts, starts[i]) for i in range(n if constraint is None else 1)]
    packed = packs[0]
    pars = np.ascontiguousarray(np.stack([p.par for p in packs]) if len(packs) > 1 else np.tile(packed.par, (n, 1)))
    pars[:, P_MU] = mu[:, 0]
    st0 = np.full(n, packed.stance_index(stance), dtype=np.int64)
    code = np.full((n, steps), OUT_NOT_WALKED, dtype=np.int8)
    post = np.full((n, steps, 4), np.nan)
    pre = np.full((n, steps, 4), np.nan)
    times, lengths = np.full((n, steps), np.nan), np.full((n, steps), np.nan)
    ext = np.full((n, steps, kr.N_EXTREMES), np.nan)
    count = min(thread_count(threads), max(1, math.ceil(n / BLOCK)))
    args = (
        packed.tables,
        kr.Walks(pars, st0, starts),
        kr.Schedule(mu, sched.ground_height, sched.velocity_jump, sched.push, sched.push_time),
        float(check_dt),
    )
    outputs = kr.Records(code, post, pre, times, lengths, ext)
    blocks = [(i, min(i + BLOCK, n)) for i in range(0, n, BLOCK)]
    if count == 1:
        for first, last in blocks:
            kr.walk_range(*args, first, last, outputs)
    else:
        with cf.ThreadPoolExecutor(count, thread_name_prefix="biped_pin-rollout") as pool:
            for future in [pool.submit(kr.walk_range, *args, first, last, outputs) for first, last in blocks]:
                future.result()
    return RolloutResult(
        outcome=_frozen(code),
        post_impact_states=readonly(post),
        pre_impact_states=readonly(pre),
        step_time=readonly(times),
        step_length=readonly(lengths),
        max_friction_ratio=readonly(ext[:, :, kr.X_FRICTION]),
        min_normal_force=readonly(ext[:, :, kr.X_NORMAL]),
        peak_torque=readonly(ext[:, :, kr.X_TORQUE]),
        peak_power=readonly(ext[:, :, kr.X_POWER]),
        cost_u4=readonly(ext[:, :, kr.X_COST]),
        check_dt=float(check_dt),
        threads=count,
    )
