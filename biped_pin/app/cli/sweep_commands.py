"""``biped-pin sweep SPEC.toml --out DIR``: a study of many "optimise a gait, certify it" points."""

from __future__ import annotations

import argparse
import sys
import time

from biped_pin.app.cli._args import AddFn, in_range, log
from biped_pin.ranges import Range

#: Accepted ranges of the sweep's own options.
_WORKERS = Range(1, 4096, "", "worker processes", integer=True)
_POINT_TIMEOUT = Range(0.01, 1e6, "s", "time limit per point")  # below 10 ms no point can start
#: --max-points; a spec must also fit in the memory available (BYTES_PER_POINT, biped_pin.studies.spec).
_MAX_POINTS = Range(1, 10**8, "", "largest number of points", integer=True)


class _SweepProgress:
    """``sweep NAME [#####.....] 12/32 done, 2 failed, ETA 1m05s`` on stderr (a terminal, not -q)."""

    def __init__(self, name: str, width: int = 30) -> None:
        self.name, self.width = name, width
        self.tty = sys.stderr.isatty()
        self._last = 0.0

    def __call__(self, done: int, total: int, failures: int, eta_s: float) -> None:
        filled = int(self.width * done / max(total, 1))
        eta = f"{int(eta_s // 60)}m{int(eta_s % 60):02d}s"
        bar = "#" * filled + "." * (self.width - filled)
        line = f"sweep {self.name} [{bar}] {done}/{total} done, {failures} failed, ETA {eta}"
        if self.tty:
            sys.stderr.write("\r" + line + ("\n" if done >= total else ""))
            sys.stderr.flush()
        elif done >= total or time.monotonic() - self._last > 10.0:
            log.info(line)
            self._last = time.monotonic()


def _cmd_sweep(args: argparse.Namespace) -> int:
    from biped_pin.app.sweep_figure import plot_sweep
    from biped_pin.output import check_writable, path_inside
    from biped_pin.studies.engine import run_sweep
    from biped_pin.studies.executors import check_scheduler_address
    from biped_pin.studies.gait_point import gait_point
    from biped_pin.studies.gait_warmup import warm_gait_point
    from biped_pin.studies.spec import available_memory, load_spec
    from biped_pin.studies.table import parquet_available

    spec = load_spec(args.spec, max_points=args.max_points, memory=available_memory())
    outputs = [(f"{spec.name}.csv", "sweep"), (f"{spec.name}.png", "figure"), ("sweep.json", None)]
    outputs += [("rows.jsonl", None)]
    outputs += [("rows.parquet", "sweep")] * parquet_available()
    for name, kind in outputs:  # before any point; the spec's name is a checked file name, this checks the paths
        path = path_inside(args.out, name)
        if kind is not None:
            check_writable(path, False, kind)
    if args.scheduler is not None:
        check_scheduler_address(args.scheduler)
    if args.scheduler is not None or args.workers is not None:
        executor, workers = "dask", args.workers
    else:
        executor, workers = ("serial" if args.serial else "processes"), args.processes
    progress = None if args.quiet else _SweepProgress(spec.name)
    result = run_sweep(
        spec,
        args.out,
        gait_point,
        executor=executor,
        workers=workers,
        scheduler=args.scheduler,
        point_timeout=args.point_timeout,
        progress=progress,
        warmup=warm_gait_point,
    )
    marks = []
    if spec.parameter_names[:2] == ("femur_mass", "tibia_mass"):
        from biped_pin.mechanism.design import paper_design

        masses = paper_design().masses
        marks.append((masses.femur, masses.tibia, "paper's masses"))
    figure = plot_sweep(
        list(result.rows.values()), spec.parameter_names, path_inside(args.out, f"{spec.name}.png"), spec.name, marks
    )
    stable = sum(r.get("status") == "stable" for r in result.rows.values())
    log.info(
        f"{len(result.rows)} points ({result.computed} computed now, {stable} stable) in {result.wall_time:.1f} s: "
        f"{result.csv_path}, {figure}"
    )
    return 0


def register(sub: object, add: AddFn) -> None:
    """Adds ``sweep`` to the ``biped-pin`` parser."""
    del sub
    p = add(
        "sweep",
        _cmd_sweep,
        "sweep named parameters (grids, lists, seeded random samples): optimise and certify a gait per point",
        "biped-pin sweep scripts/sweep_example.toml --out sweep/ --workers 2",
    )
    p.add_argument("spec", help="the SPEC.toml (format: biped_pin.studies.spec; example: scripts/sweep_example.toml)")
    p.add_argument("--out", required=True, help="output folder; rerunning the same spec into it resumes")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--serial", action="store_true", help="run the points one after the other in this process")
    where.add_argument("--scheduler", help="address of an existing Dask scheduler, tcp://HOST:PORT")
    where.add_argument(
        "--workers", type=in_range(_WORKERS), help="start a local Dask cluster (distributed) of N workers"
    )
    where.add_argument("--processes", type=in_range(_WORKERS), help="local worker processes (the default: all cores)")
    p.add_argument(
        "--point-timeout", type=in_range(_POINT_TIMEOUT), default=None, help="time limit per point [s] (default: none)"
    )
    p.add_argument(
        "--max-points",
        type=in_range(_MAX_POINTS),
        default=10_000,
        help="refuse a spec with more points than this (or than fit in the memory available, 8 KiB a point)",
    )
