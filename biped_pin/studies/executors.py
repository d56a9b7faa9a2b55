"""Where a sweep's points run: one point as a row (:func:`run_point`) and the three executors.

:func:`run_point` computes one point and returns its row, never raising: a point that raises is
a ``failed`` row, one that runs past its time limit a ``timeout`` row. The timeout is hard
(``SIGALRM``) where the point runs in a process's main thread (serial, local processes) and
cooperative on Dask workers (``check()`` raises). The executors (serial, a local process pool,
a Dask cluster) share one small interface used by :mod:`biped_pin.studies.engine`:
``capacity``, ``submit``, ``wait``, ``rebuild`` (after a worker died) and ``close``.

Local processes start by ``fork`` (Linux, macOS) when this process runs no other Python thread
(a thread holding a lock at the fork would leave the child deadlocked), else by ``spawn``.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Mapping

from biped_pin.errors import SchedulerError, SweepSpecError
from biped_pin.studies.table import empty_outcome

PointFn = Callable[[Mapping[str, float], Mapping[str, object], "tuple[float, ...] | None", Callable[[], None]], dict]


class PointTimeout(Exception):
    """A point ran past its time limit."""


def run_point(point_fn: PointFn, index: int, params: dict, base: dict, warm, timeout: float | None) -> dict:
    """Computes one point and returns its row; never raises (what failed is the row's reason)."""
    t0 = time.perf_counter()
    deadline = None if timeout is None else time.monotonic() + timeout

    def check() -> None:
        if deadline is not None and time.monotonic() > deadline:
            raise PointTimeout

    hard = timeout is not None and threading.current_thread() is threading.main_thread()
    if hard and timeout is not None:

        def on_alarm(_signum, _frame):
            raise PointTimeout

        previous = signal.signal(signal.SIGALRM, on_alarm)
        signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        try:
            row = dict(point_fn(params, base, warm, check))
        finally:
            # Disarm before handling: the cooperative check and the alarm share one deadline, so
            # the alarm may fire just after the point raised; inside this try it is still caught.
            if hard:
                signal.setitimer(signal.ITIMER_REAL, 0.0)
    except PointTimeout:
        row = empty_outcome("timeout", f"ran past --point-timeout {timeout:g} s")
    except Exception as e:  # noqa: BLE001 - a point's failure is data, not a crashed sweep
        text = " ".join(str(e).split())[:300]
        row = empty_outcome("failed", f"{type(e).__name__}: {text}")
    finally:
        if hard:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            signal.signal(signal.SIGALRM, previous)
    for column, value in empty_outcome("", "").items():
        row.setdefault(column, value)  # a point function may leave columns out: NaN / empty
    row.update({"point": index, **params})
    row.update(
        elapsed_s=time.perf_counter() - t0,
        worker=f"{socket.gethostname()}:{os.getpid()}",
        peak_rss_mb=peak_rss_mb(),
    )
    return row


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far [MB] (NaN where ``resource`` is missing)."""
    try:
        import resource
    except ImportError:  # pragma: no cover - Windows
        return math.nan
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux, bytes on macOS
    return peak / 2**20 if sys.platform == "darwin" else peak / 2**10


def start_method() -> str:
    """``"fork"`` where it exists and only the main Python thread runs, else ``"spawn"``."""
    if "fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1:
        return "fork"
    return "spawn"


class _SerialExecutor:
    capacity = 1

    def submit(self, *args) -> cf.Future:
        future: cf.Future = cf.Future()
        future.set_result(run_point(*args))
        return future

    def wait(self, futures, timeout: float):
        return set(futures)

    def rebuild(self) -> None:  # pragma: no cover - nothing can break
        pass

    def close(self, wait: bool = False) -> None:
        pass


class _ProcessExecutor:
    """A local process pool; its workers are forked at the first submit (see the module docstring)."""

    def __init__(self, workers: int) -> None:
        self.capacity = workers
        self.method = ""
        self._pool = self._new()

    def _new(self) -> cf.ProcessPoolExecutor:
        self.method = start_method()
        if self.method == "fork":  # the children would write this process's unflushed output again
            sys.stdout.flush()
            sys.stderr.flush()
        # With "fork", Python >= 3.11 starts every worker at the first submit, before the pool's own thread.
        return cf.ProcessPoolExecutor(self.capacity, mp_context=multiprocessing.get_context(self.method))

    def submit(self, *args) -> cf.Future:
        return self._pool.submit(run_point, *args)

    def wait(self, futures, timeout: float):
        return cf.wait(futures, timeout=timeout, return_when=cf.FIRST_COMPLETED).done

    def rebuild(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._pool = self._new()

    def close(self, wait: bool = False) -> None:
        """Stops the pool; ``wait`` (a sweep that ended normally) joins its thread and workers, so
        that a next sweep in this process may fork again."""
        self._pool.shutdown(wait=wait, cancel_futures=True)


class _DaskExecutor:
    def __init__(self, scheduler: str | None, workers: int | None) -> None:
        try:
            import distributed
        except ImportError as e:  # pragma: no cover - depends on the install
            raise SchedulerError("Dask is not installed: pip install 'biped_pin[cluster]'") from e
        self._distributed = distributed
        self._cluster = None
        try:
            if scheduler is None:
                self._cluster = distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
                )
                scheduler = self._cluster.scheduler_address
            self.client = distributed.Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as e:
            self.close()
            raise SchedulerError(
                f"cannot reach the Dask scheduler at {scheduler}: {' '.join(str(e).split())[:200]}; "
                "start it (dask scheduler) or check --scheduler tcp://HOST:PORT"
            ) from e
        self.capacity = max(1, sum(self.client.nthreads().values()))

    def submit(self, *args):
        return self.client.submit(run_point, *args, pure=False)

    def wait(self, futures, timeout: float):
        try:
            return self._distributed.wait(list(futures), timeout=timeout, return_when="FIRST_COMPLETED").done
        except (TimeoutError, self._distributed.TimeoutError):
            return set()

    def rebuild(self) -> None:  # pragma: no cover - Dask reschedules by itself
        pass

    def close(self, wait: bool = False) -> None:
        del wait
        if getattr(self, "client", None) is not None:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def check_scheduler_address(address: str) -> None:
    """Raises SchedulerError unless ``address`` is ``tcp://HOST:PORT`` and accepts connections."""
    if not address.startswith("tcp://") or ":" not in address[6:]:
        raise SchedulerError(f"--scheduler {address!r}: expected tcp://HOST:PORT")
    host, _, port = address[6:].rpartition(":")
    try:
        with socket.create_connection((host, int(port)), timeout=3.0):
            pass
    except (OSError, ValueError) as e:
        raise SchedulerError(
            f"cannot reach the Dask scheduler at {address} ({e}); start one with `dask scheduler` or fix the address"
        ) from e


def make_executor(mode: str, workers: int | None, scheduler: str | None):
    """The executor of ``mode`` (``"serial"``, ``"processes"`` or ``"dask"``)."""
    if mode == "serial":
        return _SerialExecutor()
    if mode == "processes":
        return _ProcessExecutor(workers or os.cpu_count() or 1)
    if mode == "dask":
        if scheduler is not None:
            check_scheduler_address(scheduler)
        return _DaskExecutor(scheduler, workers or os.cpu_count() or 1)
    raise SweepSpecError(f"executor {mode!r}: use serial, processes or dask")
