"""A cheap, analytic point function: tests and benchmarks of the sweep engine run on it.

The row is a closed-form function of the parameters and the warm start, so two executors
must give the same rows; ``work`` burns CPU for that many seconds (a stand-in for a gait
optimisation), ``spin`` as many in a numba-compiled function (a stand-in for the compiled walk:
a signal, or the timeout's alarm, mostly lands in numba's Python code that boxes its results
and comes back wrapped in a ``SystemError``), and ``die_once`` / ``fail_on`` exercise the
engine's fault handling.
"""

from __future__ import annotations

import functools
import json
import math
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np


def toy_point(
    params: Mapping[str, float],
    base: Mapping[str, object],
    warm: tuple[float, ...] | None,
    check: Callable[[], None],
    work: float = 0.0,
    die_once: str | None = None,
    fail_on: int | None = None,
    log_dir: str | None = None,
    spin: float = 0.0,
) -> dict[str, Any]:
    """Row of a point: "feasible" when sum(x^2) <= 1, "stable" when also sum(x) < 1.

    Args:
        params: The point's parameters.
        base: The spec's [base] (unused).
        warm: Warm start (the parent's solution); it shifts ``cost`` so a wrong parent shows.
        check: Raises when the point is past its time limit (called while working).
        work: CPU seconds to burn.
        die_once: A file path: the first point to find it missing creates it and kills its
            own process (a worker dying mid-point).
        fail_on: Raise ValueError when round(first parameter) equals this.
        log_dir: Write one file per computed point there (tests count recomputations).
        spin: Seconds to spend calling a small numba-compiled function, without calling
            ``check`` (only the hard timeout or a signal stops it). Compiled at the first call.
    """
    del base
    x = [float(v) for v in params.values()]
    if log_dir is not None:
        Path(log_dir, f"{os.getpid()}-{time.perf_counter_ns()}.json").write_text(json.dumps(params))
    if die_once is not None and not os.path.exists(die_once):
        Path(die_once).write_text("died")
        os._exit(3)
    if fail_on is not None and round(x[0]) == fail_on:
        raise ValueError(f"toy failure at {x[0]}")
    if spin > 0.0:
        step, state = _compiled_step(), np.zeros(4)
        end = time.perf_counter() + spin
        while time.perf_counter() < end:
            state, _ = step(state)
    end = time.perf_counter() + work
    acc = 0.0
    while time.perf_counter() < end:
        for k in range(2000):
            acc += math.sin(k)
        check()
    r2 = sum(v * v for v in x)
    feasible = r2 <= 1.0
    stable = feasible and sum(x) < 1.0
    cost = r2 + (0.0 if warm is None else 1e-3 * sum(warm))
    return {
        "status": "stable" if stable else "unstable" if feasible else "infeasible",
        "feasible": feasible,
        "stable": stable,
        "spectral_radius": math.sqrt(r2),
        "cost_int_u4": cost,
        "reason": "" if feasible else f"r2 by {r2 - 1.0:.3g}",
        "solution": json.dumps(x) if feasible else "",
    }


@functools.cache
def _compiled_step() -> Callable[[np.ndarray], tuple[np.ndarray, float]]:
    """A numba-compiled function returning a new array and a float (numba boxes them in Python)."""
    from numba import njit

    @njit(cache=False)
    def step(state: np.ndarray) -> tuple[np.ndarray, float]:
        out = np.empty_like(state)
        for k in range(state.shape[0]):
            out[k] = math.sin(state[k]) + 1.0
        return out, out[0]

    step(np.zeros(4))
    return step
