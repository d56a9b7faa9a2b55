"""Parallel efficiency of the sweep engine: a 32-point sweep on 1 and on 2 workers.

Usage: ``python scripts/benchmark_sweep.py [--points 32] [--work 1.0] [--executor processes|dask]
[--real]``. By default every point is :func:`biped_pin.studies.toy_point.toy_point` burning
``--work`` CPU seconds (points are independent, so this measures what the engine adds:
scheduling, warm-start waits, pickling, the journal and the CSV); ``--real`` runs real gait
points instead (a walking-rate grid, masses fixed at the optimised design's, 3 SLSQP
iterations). Efficiency = T(1 worker) / (2 T(2 workers)), wall times including the pool or
cluster start. Headless; writes into a temporary folder that it removes.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import tempfile
import time
from pathlib import Path

from biped_pin.studies.engine import run_sweep
from biped_pin.studies.gait_point import gait_point
from biped_pin.studies.spec import parse_spec
from biped_pin.studies.toy_point import toy_point


def _spec(points: int, real: bool):
    if real:
        base = {"masses": "free", "max_iter": 3, "verify_steps": 1}
        return parse_spec(
            {
                "sweep": {"name": "bench"},
                "base": base,
                "parameters": {"walking_rate": {"grid": {"start": 0.46, "stop": 0.54, "num": points}}},
            }
        )
    return parse_spec(
        {"sweep": {"name": "bench"}, "parameters": {"mu": {"grid": {"start": 0.05, "stop": 0.95, "num": points}}}}
    )


def time_sweep(points: int, work: float, executor: str, workers: int, real: bool) -> float:
    """Wall time [s] of one sweep into a fresh folder."""
    fn = gait_point if real else functools.partial(toy_point, work=work)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = run_sweep(_spec(points, real), Path(tmp) / "out", fn, executor=executor, workers=workers)
        elapsed = time.perf_counter() - t0
    if len(result.rows) != points:
        raise SystemExit(f"the sweep returned {len(result.rows)} rows, expected {points}")
    return elapsed


def main_benchmark(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--points", type=int, default=32)
    parser.add_argument("--work", type=float, default=1.0, help="CPU seconds per toy point")
    parser.add_argument("--executor", choices=("processes", "dask"), default="processes")
    parser.add_argument("--real", action="store_true", help="real gait points instead of the toy")
    args = parser.parse_args(argv)
    t1 = time_sweep(args.points, args.work, args.executor, 1, args.real)
    t2 = time_sweep(args.points, args.work, args.executor, 2, args.real)
    efficiency = t1 / (2.0 * t2)
    what = "real gait points" if args.real else f"toy points of {args.work:g} CPU s"
    print(
        f"{args.points} {what}, {args.executor}: 1 worker {t1:.1f} s, 2 workers {t2:.1f} s, "
        f"speed-up {t1 / t2:.2f}, parallel efficiency {100 * efficiency:.0f} % ({os.cpu_count()} cores, shared)"
    )
    print(json.dumps({"points": args.points, "t1_s": t1, "t2_s": t2, "efficiency": efficiency}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main_benchmark())
