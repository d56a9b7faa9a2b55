"""Parallel efficiency and cost of the sweep engine: one 32-point sweep serial, on 1 and on 2 workers.

Usage: ``python scripts/benchmark_sweep.py [--points 32] [--work 1.0] [--executor processes|dask]
[--real [--max-iter 3] [--verify-steps 1]] [--start fork|spawn] [--no-warmup] [--json PATH]``.

By default every point is :func:`biped_pin.studies.toy_point.toy_point` burning ``--work`` CPU
seconds (points are independent, so this measures what the engine adds: scheduling,
warm-start waits, pickling, the journal and the CSV). ``--real`` runs real gait points
instead: a walking rate x mu grid (``--points / 4`` rates in [0.46, 0.54] m/s x mu in
{0.5, 0.6, 0.65, 0.8}) on the paper's design, masses optimised, by default 3 SLSQP
iterations and a one-step verification per point (the cheapest real point, so the engine's
own cost shows most; ``--max-iter 10 --verify-steps 2`` are the spec's defaults), warmed by
:func:`biped_pin.studies.gait_warmup.warm_gait_point`.

The same spec runs three times into fresh folders: in this process (``serial``), then the
``--executor`` with 1 and with 2 workers. Efficiency = T(1 worker) / (2 T(2 workers)), and
also T(serial) / (2 T(2 workers)); wall times include starting the pool or cluster and the
warm-up. It also reports the serial sum, mean and p95 of the point times, the workers' peak
RSS and the bytes per row of the CSV and of the Parquet file (the README's cost section).
``--start spawn`` forces the spawn start of local workers (what the engine did before), and
``--no-warmup`` skips the warm-up: to measure what each contributes. Headless; writes into a
temporary folder that it removes.

With ``--real`` the serial run is made twice in the same process, first on the gait point's
reference route (``gait_point(..., impact_route="pinocchio")``: the shooting's impact by
Pinocchio, what every point took before) and then on its default route, and the point's mean
and p95 of both are reported with their ratio; ``--write-docs`` writes that table into
docs/speed.md (``sweep-point``, between its markers, with the machine, its load and the date);
``--serial-only`` skips the 1- and 2-worker runs (their figures are then the serial run's).
"""

from __future__ import annotations

import argparse
import functools
import json
import multiprocessing
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as `biped-pin` sets it (biped_pin.app.cli), before numpy loads

from speed_tables import Table, machine_line, write  # noqa: E402

from biped_pin.studies import executors  # noqa: E402
from biped_pin.studies.engine import run_sweep  # noqa: E402
from biped_pin.studies.gait_point import gait_point  # noqa: E402
from biped_pin.studies.gait_warmup import warm_gait_point  # noqa: E402
from biped_pin.studies.spec import parse_spec  # noqa: E402
from biped_pin.studies.toy_point import toy_point  # noqa: E402

#: mu values of the real benchmark (the paper's 0.65 among them).
REAL_MU = (0.5, 0.6, 0.65, 0.8)


def bench_spec(points: int, real: bool, max_iter: int = 3, verify_steps: int = 1):
    """The benchmark's spec (see the module docstring)."""
    if real:
        if points % len(REAL_MU):
            raise SystemExit(f"--real needs --points a multiple of {len(REAL_MU)}, got {points}")
        rates = {"grid": {"start": 0.46, "stop": 0.54, "num": points // len(REAL_MU)}}
        return parse_spec(
            {
                "sweep": {"name": "bench"},
                "base": {"masses": "free", "max_iter": max_iter, "verify_steps": verify_steps},
                "parameters": {"walking_rate": rates, "mu": {"values": list(REAL_MU)}},
            }
        )
    return parse_spec(
        {"sweep": {"name": "bench"}, "parameters": {"mu": {"grid": {"start": 0.05, "stop": 0.95, "num": points}}}}
    )


def _burn(seconds: float) -> float:
    t0, c0 = time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:
        sum(i * i for i in range(10_000))
    return time.process_time() - c0


def cores_available(seconds: float = 1.0) -> float:
    """CPU seconds per wall second that two busy processes get now: 2.0 on an idle 2-core machine.

    On a shared machine the scheduler shares the CPU between sessions, so a load average alone
    does not say what this run got; an efficiency is meaningful only when this is near 2.
    """
    with multiprocessing.get_context("fork").Pool(2) as pool:
        pool.map(_burn, [0.0, 0.0])  # both started
        t0 = time.perf_counter()
        cpu = sum(pool.map(_burn, [seconds, seconds]))
        return cpu / (time.perf_counter() - t0)


def time_sweep(spec, point_fn, executor: str, workers: int | None, warmup) -> dict:
    """Wall time [s] and measurements of one sweep into a fresh folder."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = run_sweep(spec, Path(tmp) / "out", point_fn, executor=executor, workers=workers, warmup=warmup)
        elapsed = time.perf_counter() - t0
        parquet = Path(tmp) / "out" / "rows.parquet"
        sizes = {
            "csv_bytes": result.csv_path.stat().st_size,
            "parquet_bytes": parquet.stat().st_size if parquet.exists() else None,
            "journal_bytes": (Path(tmp) / "out" / "rows.jsonl").stat().st_size,
        }
    rows = list(result.rows.values())
    if len(rows) != spec.size():
        raise SystemExit(f"the sweep returned {len(rows)} rows, expected {spec.size()}")
    times = sorted(float(r["elapsed_s"]) for r in rows)
    rss: dict[str, float] = {}
    for r in rows:
        rss[str(r["worker"])] = max(rss.get(str(r["worker"]), 0.0), float(r["peak_rss_mb"]))
    return {
        "wall_s": elapsed,
        "sum_point_s": sum(times),
        "mean_point_s": statistics.fmean(times),
        "p95_point_s": times[min(len(times) - 1, int(0.95 * len(times)))],
        "workers": len(rss),
        "peak_rss_mb": max(rss.values()),
        "statuses": {s: sum(r["status"] == s for r in rows) for s in sorted({str(r["status"]) for r in rows})},
        **sizes,
    }


def point_table(reference: dict, new: dict, machine: str) -> Table:
    """docs/speed.md's ``sweep-point`` table: the point's serial mean and p95 on both routes."""

    def row(route: str, r: dict) -> tuple[str, ...]:
        stable = r["statuses"].get("stable", 0)
        total = sum(r["statuses"].values())
        return (route, f"{1e3 * r['mean_point_s']:.0f} ms", f"{1e3 * r['p95_point_s']:.0f} ms", f"{stable} of {total}")

    ratio = (
        "reference / new",
        f"{reference['mean_point_s'] / new['mean_point_s']:.2f}",
        f"{reference['p95_point_s'] / new['p95_point_s']:.2f}",
        "",
    )
    rows = (row("reference (Pinocchio impact)", reference), row("new (kernel impact)", new), ratio)
    return Table("sweep-point", "benchmark_sweep", machine, ("route", "point mean", "point p95", "stable"), rows)


def main_benchmark(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--points", type=int, default=32)
    parser.add_argument("--work", type=float, default=1.0, help="CPU seconds per toy point")
    parser.add_argument("--executor", choices=("processes", "dask"), default="processes")
    parser.add_argument("--real", action="store_true", help="real gait points instead of the toy")
    parser.add_argument("--max-iter", type=int, default=3, help="SLSQP iterations per real point")
    parser.add_argument("--verify-steps", type=int, default=1, help="verification steps per real point")
    parser.add_argument("--start", choices=("fork", "spawn"), default=None, help="force the local start method")
    parser.add_argument("--no-warmup", action="store_true", help="do not warm this process before forking")
    parser.add_argument("--json", help="also write the measurements to this JSON file")
    parser.add_argument("--write-docs", action="store_true", help="write the sweep-point table into docs/speed.md")
    parser.add_argument("--serial-only", action="store_true", help="skip the 1- and 2-worker runs")
    args = parser.parse_args(argv)
    if args.write_docs and not args.real:
        raise SystemExit("--write-docs needs --real (the table is the real gait point's)")
    if args.start is not None:
        executors.start_method = lambda: args.start  # type: ignore[assignment]  # a benchmark's A/B switch
    spec = bench_spec(args.points, args.real, args.max_iter, args.verify_steps)
    fn = gait_point if args.real else functools.partial(toy_point, work=args.work)
    warmup = None if args.no_warmup or not args.real else warm_gait_point
    load = os.getloadavg()
    cores_before = cores_available()
    reference = None
    if args.real:  # the reference route first, in the same process (both warm: the first run paid the loads)
        reference = time_sweep(spec, functools.partial(gait_point, impact_route="pinocchio"), "serial", None, None)
    serial = time_sweep(spec, fn, "serial", None, None)
    if args.serial_only:
        one = two = serial
    else:
        one = time_sweep(spec, fn, args.executor, 1, warmup)
        two = time_sweep(spec, fn, args.executor, 2, warmup)
    cores_after = cores_available()
    t0, t1, t2 = serial["wall_s"], one["wall_s"], two["wall_s"]
    what = f"real gait points ({args.max_iter} SLSQP iterations)" if args.real else f"toy points of {args.work:g} CPU s"
    start = args.start or executors.start_method()
    parallel = (
        "no worker runs (--serial-only)"
        if args.serial_only
        else f"1 worker {t1:.1f} s, 2 workers {t2:.1f} s; speed-up {t1 / t2:.2f}, parallel efficiency "
        f"{100 * t1 / (2 * t2):.0f} % vs 1 worker, {100 * t0 / (2 * t2):.0f} % vs serial"
    )
    print(
        f"{args.points} {what}, {args.executor} ({start} start, warm-up {'on' if warmup else 'off'}): "
        f"serial {t0:.1f} s (sum of point times {serial['sum_point_s']:.1f} s), {parallel}; load average before "
        f"{load[0]:.2f}, CPU that 2 busy processes got before / after: {cores_before:.2f} / {cores_after:.2f} "
        f"of {os.cpu_count()} cores"
    )
    print(
        f"point time mean {serial['mean_point_s']:.3f} s, p95 {serial['p95_point_s']:.3f} s (serial); "
        f"peak RSS of a worker {two['peak_rss_mb']:.0f} MB (2 workers), of the serial process {serial['peak_rss_mb']:.0f} MB; "
        f"CSV {serial['csv_bytes'] / args.points:.0f} B/row"
        + (f", Parquet {serial['parquet_bytes'] / args.points:.0f} B/row" if serial["parquet_bytes"] else "")
        + f", journal {serial['journal_bytes'] / args.points:.0f} B/row"
    )
    if reference is not None:
        print(
            f"gait point, serial: reference route mean {reference['mean_point_s']:.3f} s, p95 "
            f"{reference['p95_point_s']:.3f} s; new route mean {serial['mean_point_s']:.3f} s, p95 "
            f"{serial['p95_point_s']:.3f} s; ratio {reference['mean_point_s'] / serial['mean_point_s']:.2f} (mean), "
            f"{reference['p95_point_s'] / serial['p95_point_s']:.2f} (p95)"
        )
    if args.write_docs and reference is not None:
        command = (
            f"python scripts/benchmark_sweep.py --real --max-iter {args.max_iter} --verify-steps {args.verify_steps}"
        )
        command += " --serial-only" if args.serial_only else ""
        write(point_table(reference, serial, machine_line(command, load)))
    report = {
        "points": args.points,
        "reference_route_serial": reference,
        "real": args.real,
        "base": dict(spec.base),
        "executor": args.executor,
        "start": start,
        "warmup": warmup is not None,
        "load_average": load,
        "cores_available_before": cores_before,
        "cores_available_after": cores_after,
        "serial": serial,
        "one_worker": one,
        "two_workers": two,
        "efficiency_vs_1_worker": t1 / (2 * t2),
        "efficiency_vs_serial": t0 / (2 * t2),
    }
    if args.json:  # before the line below, which a closed pipe (| head) may refuse
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main_benchmark())
