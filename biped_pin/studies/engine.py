"""Runs a sweep: serial, on local processes or on a Dask cluster; timeouts, dead workers, resume.

:func:`run_sweep` computes every point of a :class:`~biped_pin.studies.spec.SweepSpec` with a
*point function* ``point_fn(params, base, warm, check) -> dict`` (the real one is
:func:`biped_pin.studies.gait_point.gait_point`; tests and benchmarks plug in cheap ones). A
level of points (:mod:`~biped_pin.studies.schedule`) is submitted once every coarser point has
finished, each point warm-started from the nearest solved coarser one. Fault tolerance:

* a point that raises, or runs past ``point_timeout``, is a row with its reason. The timeout is
  hard (``SIGALRM``) where the point runs in a process's main thread (serial, local processes)
  and cooperative on Dask workers (``check()`` raises; the real point calls it every SLSQP
  iteration); a point the executor has not returned within twice the timeout plus 30 s is
  recorded as timed out and abandoned;
* a local worker process that dies breaks the pool: the pool is rebuilt and its points rerun
  (up to :data:`MAX_ATTEMPTS` times); Dask reruns a dead worker's task itself;
* the rows go to a journal as they finish: running the same spec into the same folder again
  skips every recorded point. The folder is locked while a client runs in it, and its record
  holds the spec's identity, the [base] design file's hash included
  (:mod:`~biped_pin.studies.journal`).

Local processes start by ``fork`` (Linux, macOS) when this process runs no other Python thread
(a thread holding a lock at the fork would leave the child deadlocked), else by ``spawn``. A
forked worker starts in milliseconds with everything this process has imported and loaded; a
*warm-up* ``warmup(base)`` given to :func:`run_sweep` runs here once before the workers are
forked (for gait points :func:`biped_pin.studies.gait_warmup.warm_gait_point`: the compiled
kernels and the [base] design's tabulated model), so no worker pays the ~1-3 s of importing
pinocchio, loading numba's cache and tabulating the model that a spawned worker pays. With a
spawned pool or a local Dask cluster the warm-up runs too: it fills numba's on-disk cache
before any worker starts, so the workers only load it.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from biped_pin.output import path_inside
from biped_pin.studies import journal
from biped_pin.studies.executors import Executor, PointFn, check_scheduler_address, make_executor
from biped_pin.studies.schedule import NearestSolved, levels, scaled_coordinates, settled_parents
from biped_pin.studies.spec import Points, SweepSpec
from biped_pin.studies.table import FAILED_STATUSES, empty_outcome, write_tables

#: Attempts of a point whose worker process died before it is recorded as "worker died".
MAX_ATTEMPTS = 3

#: Seconds between two rewrites of the CSV (and Parquet) while points finish.
CSV_INTERVAL = 1.0

#: ``warmup(base)``: loads what the points need into this process before workers are forked.
WarmupFn = Callable[[Mapping[str, object]], object]


@dataclass(frozen=True)
class SweepResult:
    """Outcome of :func:`run_sweep`.

    Attributes:
        rows: Every row, by point index.
        csv_path: The CSV written.
        computed: Points computed by this run (the others were resumed from the journal).
        wall_time: [s].
    """

    rows: Mapping[int, Mapping[str, object]]
    csv_path: Path
    computed: int
    wall_time: float


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    point_fn: PointFn,
    executor: str = "processes",
    workers: int | None = None,
    scheduler: str | None = None,
    point_timeout: float | None = None,
    progress: Callable[[int, int, int, float], None] | None = None,
    warmup: WarmupFn | None = None,
) -> SweepResult:
    """Computes the points of ``spec`` not yet in ``out`` and writes the rows (see the module docstring).

    Args:
        spec: The sweep.
        out: Output folder (``sweep.json``, ``rows.jsonl``, ``<name>.csv``, ``rows.parquet`` with pyarrow).
        point_fn: The point function (picklable for processes and Dask).
        executor: ``"serial"``, ``"processes"`` or ``"dask"``.
        workers: Local processes (default all cores), or workers of a local Dask cluster.
        scheduler: Address of an existing Dask scheduler (``tcp://HOST:PORT``).
        point_timeout: Limit per point [s], or None.
        progress: Called as ``progress(done, total, failures, eta_s)`` after every point.
        warmup: Called as ``warmup(spec.base)`` in this process before local workers start
            (``"processes"`` or a local Dask cluster, with points left to compute). What it
            loads, forked workers have from their start; spawned ones (the ``spawn`` start, Dask)
            find its compiled kernels in numba's on-disk cache, so no two workers compile into
            it at once (not safe for concurrent writers, numba#4807). One that raises is
            ignored: the points then meet, and report, the same failure.

    Raises:
        SweepSpecError: the [base] design file is missing or no design (before ``out`` is
            created); ``out`` holds another spec's rows, or this spec's rows of an edited design
            file; a journal line is not a row (:class:`~biped_pin.errors.SweepJournalError`);
            another client runs in ``out`` (:class:`~biped_pin.errors.SweepFolderBusyError`).
        SchedulerError: the scheduler cannot be reached.
    """
    t0 = time.perf_counter()
    out = Path(out)
    points = spec.points()
    random_names = [a.name for a in spec.axes if a.kind == "random"]
    level = levels(points, random_names, spec.samples)
    inputs = journal.spec_inputs(spec)  # the design file loads: before the folder is touched
    if executor == "dask" and scheduler is not None:
        check_scheduler_address(scheduler)  # before the folder is touched
    with journal.open_folder(spec, out, inputs) as rows:  # locked until the tables are written
        local = executor == "processes" or (executor == "dask" and scheduler is None)
        if warmup is not None and local and len(rows) < len(points):
            try:
                warmup(spec.base)
            except Exception:  # noqa: BLE001 - see the docstring: the points report it
                pass
        engine = make_executor(executor, workers, scheduler)
        run = _Run(spec, out, point_fn, engine, points, level, rows, point_timeout, progress)
        finished = False
        try:
            run.loop()
            finished = True
        finally:
            engine.close(wait=finished)
            if rows:
                write_tables(out, rows, spec.parameter_names, spec.name)
    return SweepResult(dict(sorted(rows.items())), run.csv_path, run.computed, time.perf_counter() - t0)


class _Run:
    """The state of one :func:`run_sweep`: what waits, what runs, what is done."""

    def __init__(
        self,
        spec: SweepSpec,
        out: Path,
        point_fn: PointFn,
        engine: Executor,
        points: Points,
        level: tuple[int, ...],
        rows: dict[int, dict[str, Any]],
        point_timeout: float | None,
        progress: Callable[[int, int, int, float], None] | None,
    ) -> None:
        self.spec, self.point_fn, self.engine, self.points, self.level = spec, point_fn, engine, points, level
        self.rows, self.point_timeout, self.progress = rows, point_timeout, progress
        self.csv_path, self.journal_path = path_inside(out, f"{spec.name}.csv"), out / journal.JOURNAL_NAME
        self.t0 = time.perf_counter()
        self.waiting = {i for i in range(len(points)) if i not in rows}
        self.attempts = dict.fromkeys(self.waiting, 0)
        self.scaled = scaled_coordinates(points)
        self.levels_left = deque(sorted({level[i] for i in self.waiting}))
        self.by_level: dict[int, list[int]] = {}
        for i in sorted(self.waiting):
            self.by_level.setdefault(level[i], []).append(i)
        self.current = -1
        self.parent: dict[int, int | None] = {}  # decided once: a rerun keeps its warm start
        self.early_seen = -1
        self.ready: deque[int] = deque()
        self.nearest = NearestSolved(self.scaled, ())
        self.inflight: dict[Any, tuple[int, str]] = {}  # future (the engine's kind) -> (point, warm from)
        self.started: dict[int, float] = {}
        self.computed, self.last_csv, self.csv_cost = 0, 0.0, 0.0
        self.failures = sum(r.get("status") in FAILED_STATUSES for r in rows.values())
        self.grace = None if point_timeout is None else 2.0 * point_timeout + 30.0

    def record(self, row: dict[str, Any]) -> None:
        i = int(row["point"])
        row["attempts"] = self.attempts.get(i, 1)
        self.rows[i] = row
        self.waiting.discard(i)
        journal.append(self.journal_path, row)
        self.computed += 1
        self.failures += row.get("status") in FAILED_STATUSES
        now = time.perf_counter()
        if now - self.last_csv > max(CSV_INTERVAL, 10.0 * self.csv_cost):  # a big table: rewrite it less often
            write_tables(self.csv_path.parent, self.rows, self.spec.parameter_names, self.spec.name)
            self.last_csv = time.perf_counter()
            self.csv_cost = self.last_csv - now
        if self.progress is not None:
            done, total = len(self.rows), len(self.points)
            rate = (time.perf_counter() - self.t0) / self.computed
            self.progress(done, total, self.failures, rate * (total - done))

    def submit(self, i: int) -> None:
        if i not in self.parent:
            self.parent[i] = self.nearest(i)
        j = self.parent[i]
        warm = None if j is None else tuple(json.loads(str(self.rows[j]["solution"])))
        warm_from = "" if j is None else str(j)
        self.attempts[i] += 1
        future = self.engine.submit(self.point_fn, i, self.points[i], dict(self.spec.base), warm, self.point_timeout)
        self.inflight[future] = (i, warm_from)
        self.started[i] = time.monotonic()

    def next_level(self) -> None:
        """Every coarser point is done: queue the next level, warm-started from the solved ones."""
        lev = self.current = self.levels_left.popleft()
        solved = sorted(j for j, r in self.rows.items() if self.level[j] < lev and r.get("solution"))
        self.nearest = NearestSolved(self.scaled, solved)
        running = {i for i, _ in self.inflight.values()}  # started early (start_early)
        self.ready.extend(i for i in self.by_level[lev] if i in self.waiting and i not in running)

    def start_early(self) -> None:
        """While the last points of a level run, starts the next level's points whose warm-start
        parent those points cannot change (:func:`~biped_pin.studies.schedule.settled_parents`)."""
        if self.early_seen == len(self.rows):  # nothing finished since the last look
            return
        self.early_seen = len(self.rows)
        nxt, free = self.levels_left[0], 2 * self.engine.capacity - len(self.inflight)
        running = {i for i, _ in self.inflight.values()}
        todo = [i for i in self.by_level[nxt] if i in self.waiting and i not in running][: 4 * free]
        solved = sorted(j for j, r in self.rows.items() if self.level[j] < nxt and r.get("solution"))
        settled = settled_parents(self.scaled, todo, solved, [i for i in running if self.level[i] < nxt])
        for i in todo:
            if i in settled and len(self.inflight) < 2 * self.engine.capacity:
                self.parent[i] = settled[i]
                self.submit(i)

    def level_done(self) -> bool:
        """No point of the current level (or a coarser one) waits or runs."""
        return not self.ready and all(self.level[i] > self.current for i, _ in self.inflight.values())

    def loop(self) -> None:
        while self.levels_left or self.ready or self.inflight:
            if self.levels_left and self.level_done():
                self.next_level()
            while self.ready and len(self.inflight) < 2 * self.engine.capacity:
                self.submit(self.ready.popleft())
            if self.levels_left and not self.ready and len(self.inflight) < 2 * self.engine.capacity:
                self.start_early()
            for future in self.engine.wait(list(self.inflight), timeout=0.5):
                if future in self.inflight:  # else dropped with a broken pool, already queued again
                    self.collect(future)
            if self.grace is not None:
                self.abandon_overdue()

    def collect(self, future: Any) -> None:  # the engine's future
        i, warm_from = self.inflight.pop(future)
        try:
            row = future.result()
        except (cf.process.BrokenProcessPool, cf.CancelledError):
            self.requeue_broken(i)
            return
        except Exception as e:  # noqa: BLE001 - e.g. distributed.KilledWorker
            row = {**empty_outcome("worker died", f"{type(e).__name__}: {e}"), "point": i, **self.points[i]}
        row["warm_from"] = warm_from
        self.record(row)

    def abandon_overdue(self) -> None:
        for future, (i, _) in list(self.inflight.items()):
            if self.grace is not None and time.monotonic() - self.started[i] > self.grace:
                del self.inflight[future]  # abandoned: its result, if any, is ignored
                future.cancel()
                self.record(
                    {**empty_outcome("timeout", f"not returned within {self.grace:g} s"), "point": i, **self.points[i]}
                )

    def requeue_broken(self, i: int) -> None:
        """The local pool broke (a worker died): rebuild it and queue its points again."""
        lost = [i] + [j for j, _ in self.inflight.values()]
        self.inflight.clear()
        self.engine.rebuild()
        for j in lost:
            if self.attempts[j] >= MAX_ATTEMPTS:
                reason = f"its worker process died {self.attempts[j]} times"
                self.record({**empty_outcome("worker died", reason), "point": j, **self.points[j]})
            else:
                self.ready.appendleft(j)
