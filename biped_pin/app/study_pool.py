"""Runs the main job's study points on local processes: the sweep engine's point runner on a pool.

Every study point is one :func:`biped_pin.studies.executors.run_point` call (a row, never an
exception) of a point function (the real one: :func:`biped_pin.studies.gait_point.gait_point`),
on the sweep engine's local process pool (:class:`biped_pin.studies.executors.ProcessExecutor`,
default: one process per core), or in one worker thread when ``workers`` is 0. The main job
creates the pool after its own optimum is verified, so the workers are forked from a process that
has loaded every kernel a point needs and start warm (spawned instead where this process runs other
Python threads, where a fork could deadlock). :meth:`PointPool.remote` is a point
function that runs on the pool and waits, so sequential searches (the speed band's bisection)
run side by side in threads and share the pool. The workers end with their client, even when it is
killed (:func:`biped_pin.studies.executors.start_worker`). The pool counts each point's own compute time
(``elapsed_s``, wall time in the worker, and ``cpu_s``, its CPU time), so a study reports its
serial-equivalent work.
"""

from __future__ import annotations

import concurrent.futures as cf
import functools
import math
import os
import sys
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

from biped_pin.studies.executors import PointFn, ProcessExecutor, run_point
from biped_pin.studies.table import empty_outcome


def _warm_up() -> int:
    """Imports the gait point's modules in a fresh worker (the first point pays no import)."""
    import biped_pin.studies.gait_point  # noqa: F401

    return os.getpid()


def _cpu_timed(
    point_fn: PointFn,
    params: Mapping[str, float],
    base: Mapping[str, object],
    warm: tuple[float, ...] | None,
    check: Callable[[], None],
) -> dict[str, Any]:
    """``point_fn``'s row with ``cpu_s``, the CPU time of this process spent on it [s]."""
    t0 = time.process_time()
    row = dict(point_fn(params, base, warm, check))
    row["cpu_s"] = time.process_time() - t0
    return row


class PointPool:
    """A pool of study points (see the module docstring).

    Args:
        point_fn: The point function (picklable: a module-level function).
        workers: Processes (None: all cores; 0: one worker thread in this process).
        timeout: Limit per point [s] (:func:`run_point`'s), or None.
    """

    def __init__(self, point_fn: PointFn, workers: int | None = None, timeout: float | None = None) -> None:
        self.point_fn, self.timeout = functools.partial(_cpu_timed, point_fn), timeout
        self.workers = (os.cpu_count() or 1) if workers is None else int(workers)
        self._lock = threading.Lock()
        self._seconds: list[tuple[float, float]] = []
        self._processes: ProcessExecutor | None = None
        self._thread: cf.ThreadPoolExecutor | None = None
        if self.workers > 0:
            self._processes = ProcessExecutor(self.workers)
            try:
                for _ in range(self.workers):  # forked now (all at once) or spawned and importing
                    self._processes.call(_warm_up)
            except BaseException:  # SIGINT / SIGTERM while the workers start: none left behind
                self.close()
                raise
        else:
            self._thread = cf.ThreadPoolExecutor(1)

    @property
    def start_method(self) -> str:
        """How the workers started: ``"fork"``, ``"spawn"``, or ``"thread"`` (``workers=0``)."""
        return "thread" if self._processes is None else self._processes.method

    def submit(
        self, params: Mapping[str, float], base: Mapping[str, Any], warm: tuple[float, ...] | None
    ) -> cf.Future[dict[str, Any]]:
        """Runs one point; the future's result is its row (with ``elapsed_s``, its compute time)."""
        args = (self.point_fn, 0, dict(params), dict(base), warm, self.timeout)
        if self._processes is not None:
            future = self._processes.submit(*args)
        else:
            assert self._thread is not None
            future = self._thread.submit(run_point, *args)
        future.add_done_callback(self._count)
        return future

    def _count(self, future: cf.Future[dict[str, Any]]) -> None:
        if not future.cancelled() and future.exception() is None:
            with self._lock:
                row = future.result()
                self._seconds.append((float(row["elapsed_s"]), float(row.get("cpu_s", math.nan))))

    @staticmethod
    def row(future: cf.Future[dict[str, Any]]) -> dict[str, Any]:
        """The point's row; a point whose worker died (the pool broke) is a row saying so."""
        try:
            value: dict[str, Any] = future.result()
            return value
        except Exception as e:  # noqa: BLE001 - run_point never raises: this is the pool failing
            return {**empty_outcome("worker died", f"{type(e).__name__}: {e}"), "elapsed_s": 0.0}

    def remote(self) -> Callable[..., dict[str, Any]]:
        """A point function that computes on the pool and waits (``compute_s``: the point's own time)."""

        def point(
            params: Mapping[str, float],
            base: Mapping[str, Any],
            warm: tuple[float, ...] | None,
            check: Callable[[], None],
        ) -> dict[str, Any]:
            check()
            row = self.row(self.submit(params, base, warm))
            return {**row, "compute_s": row["elapsed_s"]}

        return point

    @property
    def point_seconds(self) -> tuple[float, ...]:
        """The compute (wall) time of every finished point in its worker [s]."""
        with self._lock:
            return tuple(wall for wall, _ in self._seconds)

    @property
    def point_cpu_seconds(self) -> tuple[float, ...]:
        """The CPU time of every finished point in its worker [s] (NaN when a point raised)."""
        with self._lock:
            return tuple(cpu for _, cpu in self._seconds)

    def close(self) -> None:
        """Waits for the running points and stops the workers; called while an exception
        propagates (an error, SIGINT / SIGTERM, in a ``finally``), ends the workers at once."""
        if self._processes is not None:
            self._processes.close(wait=sys.exc_info()[0] is None)
        elif self._thread is not None:
            self._thread.shutdown(wait=True, cancel_futures=True)
