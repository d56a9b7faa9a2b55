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

import asyncio
import concurrent.futures as cf
import ctypes
import logging
import math
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from types import FrameType
from typing import Any, NoReturn, Protocol

from biped_pin.errors import SchedulerError, SweepSpecError, in_chain
from biped_pin.studies.table import empty_outcome

PointFn = Callable[
    [Mapping[str, float], Mapping[str, object], "tuple[float, ...] | None", Callable[[], None]], dict[str, Any]
]


class PointTimeout(Exception):
    """A point ran past its time limit."""


def run_point(
    point_fn: PointFn,
    index: int,
    params: dict[str, Any],
    base: dict[str, Any],
    warm: tuple[float, ...] | None,
    timeout: float | None,
) -> dict[str, Any]:
    """Computes one point and returns its row; raises only when interrupted (what failed is the row's reason).

    A ``KeyboardInterrupt`` (SIGINT, or the command line's SIGTERM) propagates, also when an
    extension returns it wrapped (numba: a ``SystemError`` whose context it is): an interrupted
    point has no row, so a resumed sweep computes it. The timeout's exception, wrapped or not,
    is a ``timeout`` row.
    """
    t0 = time.perf_counter()
    deadline = None if timeout is None else time.monotonic() + timeout

    def check() -> None:
        if deadline is not None and time.monotonic() > deadline:
            raise PointTimeout

    hard = timeout is not None and threading.current_thread() is threading.main_thread()
    if hard and timeout is not None:

        def on_alarm(_signum: int, _frame: FrameType | None) -> NoReturn:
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
    except Exception as e:  # noqa: BLE001 - a point's failure is data, not a crashed sweep
        stopped = in_chain(e, KeyboardInterrupt)
        if stopped is not None:  # SIGINT / SIGTERM wrapped by an extension: the point is not done
            raise stopped from None
        if in_chain(e, PointTimeout) is not None:  # the alarm, maybe wrapped likewise
            row = empty_outcome("timeout", f"ran past --point-timeout {timeout:g} s")
        else:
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


def start_worker(parent_pid: int) -> None:
    """Initializer of a local worker process: it leaves signals to its client and ends with it.

    SIGINT (a terminal's Ctrl-C reaches the whole process group) is ignored and SIGTERM ends the
    worker at once: the client, stopping, ends its workers itself (:func:`end_workers`). The
    worker exits when its client dies, even by ``kill -9``: on Linux by the parent-death signal
    (``prctl(PR_SET_PDEATHSIG, SIGKILL)``; it fires when the thread that started the worker
    ends, and the pools are started by the thread that runs the sweep or the job), and on every
    platform by a thread that checks twice a second that the parent is still ``parent_pid``.

    Args:
        parent_pid: The client's process id (``os.getpid()`` where the pool is made).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        except (OSError, AttributeError):  # pragma: no cover - a libc without prctl
            pass
    if os.getppid() != parent_pid:  # the client died before the prctl
        os._exit(1)
    threading.Thread(target=_exit_with_parent, args=(parent_pid,), name="biped-pin-parent-watch", daemon=True).start()


_PR_SET_PDEATHSIG = 1  # from <sys/prctl.h>


def _exit_with_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(0.5)
    os._exit(1)


def end_workers(pool: cf.ProcessPoolExecutor, grace: float = 0.5) -> None:
    """Stops ``pool`` at once: queued points are cancelled and the worker processes terminated
    (killed after ``grace`` seconds) instead of waited for (a stopped sweep, a stopped job)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())  # no public API before Python 3.14
    for process in processes:
        if process.is_alive():
            process.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    deadline = time.monotonic() + grace
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.kill()
            process.join(grace)


def start_method() -> str:
    """``"fork"`` where it exists and only the main Python thread runs, else ``"spawn"``."""
    if "fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1:
        return "fork"
    return "spawn"


class Executor(Protocol):
    """What the sweep engine asks of an executor: ``submit`` takes :func:`run_point`'s arguments
    and returns a future (a ``concurrent.futures`` one, or Dask's)."""

    capacity: int

    def submit(self, *args: Any) -> Any: ...

    def wait(self, futures: Iterable[Any], timeout: float) -> set[Any]: ...

    def rebuild(self) -> None: ...

    def close(self, wait: bool = False) -> None: ...


class _SerialExecutor:
    capacity = 1

    def submit(self, *args: Any) -> cf.Future[dict[str, Any]]:
        future: cf.Future[dict[str, Any]] = cf.Future()
        future.set_result(run_point(*args))
        return future

    def wait(self, futures: Iterable[Any], timeout: float) -> set[Any]:
        return set(futures)

    def rebuild(self) -> None:  # pragma: no cover - nothing can break
        pass

    def close(self, wait: bool = False) -> None:
        pass


class ProcessExecutor:
    """The local process pool of the sweeps and of the main job's studies.

    Its workers are forked at the first submit (see the module docstring) from this process, warm
    when it has run a point's kernels; ``method="spawn"`` starts fresh interpreters instead. Each
    worker ends with its client (:func:`start_worker`).
    """

    def __init__(self, workers: int, method: str | None = None) -> None:
        self.capacity = workers
        self._method = method
        self.method = ""
        self._pool = self._new()

    def _new(self) -> cf.ProcessPoolExecutor:
        self.method = self._method or start_method()
        if self.method == "fork":  # the children would write this process's unflushed output again
            sys.stdout.flush()
            sys.stderr.flush()
        # With "fork", Python >= 3.11 starts every worker at the first submit, before the pool's own thread.
        return cf.ProcessPoolExecutor(
            self.capacity,
            mp_context=multiprocessing.get_context(self.method),
            initializer=start_worker,
            initargs=(os.getpid(),),
        )

    def submit(self, *args: Any) -> cf.Future[dict[str, Any]]:
        """:func:`run_point` of ``args`` on a worker."""
        return self._pool.submit(run_point, *args)

    def call(self, fn: Callable[[], object]) -> cf.Future[object]:
        """``fn()`` on a worker (a warm-up; forked pools start every worker at the first call)."""
        return self._pool.submit(fn)

    def wait(self, futures: Iterable[Any], timeout: float) -> set[Any]:
        return cf.wait(futures, timeout=timeout, return_when=cf.FIRST_COMPLETED).done

    def rebuild(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._pool = self._new()

    def close(self, wait: bool = False) -> None:
        """Stops the pool; ``wait`` (a sweep that ended normally) joins its thread and workers, so
        that a next sweep in this process may fork again; else (stopped, failed) it ends the
        workers at once, running points and all."""
        if wait:
            self._pool.shutdown(wait=True, cancel_futures=True)
        else:
            end_workers(self._pool)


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
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    silence_logs=logging.ERROR,  # not the workers' warnings when a stop cancels their points
                )
                scheduler = self._cluster.scheduler_address
            self.client = distributed.Client(scheduler, timeout="10s")
        except BaseException as e:  # an error, or a stop while the cluster starts: nothing left running
            self.close()
            if not isinstance(e, OSError | TimeoutError | ValueError):
                raise
            raise SchedulerError(
                f"cannot reach the Dask scheduler at {scheduler}: {' '.join(str(e).split())[:200]}; "
                "start it (dask scheduler) or check --scheduler tcp://HOST:PORT"
            ) from e
        self.capacity = max(1, sum(self.client.nthreads().values()))

    def submit(self, *args: Any) -> Any:  # a distributed.Future
        return self.client.submit(run_point, *args, pure=False)

    def wait(self, futures: Iterable[Any], timeout: float) -> set[Any]:
        try:
            done: set[Any] = self._distributed.wait(list(futures), timeout=timeout, return_when="FIRST_COMPLETED").done
            return done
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


#: Seconds a Dask scheduler has to answer the handshake of :func:`check_scheduler_address`.
SCHEDULER_TIMEOUT = 10.0


def check_scheduler_address(address: str, timeout: float = SCHEDULER_TIMEOUT) -> None:
    """Raises SchedulerError unless a Dask scheduler answers at ``address`` (``tcp://HOST:PORT``).

    A port that accepts connections but does not speak Dask's protocol (another server) is an
    error after ``timeout`` seconds, not a hang: the scheduler must answer an ``identity`` request.
    """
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
    try:
        reply = asyncio.run(asyncio.wait_for(_identity(address), timeout))
    except ImportError as e:  # pragma: no cover - depends on the install
        raise SchedulerError("Dask is not installed: pip install 'biped_pin[cluster]'") from e
    except (OSError, TimeoutError, ValueError, TypeError) as e:
        reply = {"error": f"{type(e).__name__} {' '.join(str(e).split())[:120]}".strip()}
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        what = reply.get("error", "") if isinstance(reply, dict) else ""
        raise SchedulerError(
            f"{address} accepts connections but no Dask scheduler answered within {timeout:g} s"
            f"{f' ({what})' if what else ''}; check the port (`dask scheduler` prints its address)"
        )


async def _identity(address: str) -> object:
    """The scheduler's reply to Dask's ``identity`` request."""
    from distributed.comm.core import connect

    comm = await connect(address)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def make_executor(mode: str, workers: int | None, scheduler: str | None) -> Executor:
    """The executor of ``mode`` (``"serial"``, ``"processes"`` or ``"dask"``)."""
    if mode == "serial":
        return _SerialExecutor()
    if mode == "processes":
        return ProcessExecutor(workers or os.cpu_count() or 1)
    if mode == "dask":
        if scheduler is not None:
            check_scheduler_address(scheduler)
        return _DaskExecutor(scheduler, workers or os.cpu_count() or 1)
    raise SweepSpecError(f"executor {mode!r}: use serial, processes or dask")
