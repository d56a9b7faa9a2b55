"""Times the main job (``biped-pin reproduce``, with its studies) on this machine.

Usage: ``python scripts/benchmark_main_job.py [--runs N] [--no-studies]``. Headless; writes into
a temporary folder that it removes. Prints the wall time, the CPU time of this process and of
its study workers, the load average before and after (the machine may be shared), and the
studies' own timing from results.json: their wall time, the sum of the points' times in their
workers (wall and CPU) and the serial-equivalent ratio (summed point time / studies' wall).
The figures go into the README by hand (a measurement of this machine, not a test).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path

from biped_pin.app.cli.main import main


def run_once(out: Path, studies: bool = True) -> float:
    started = time.perf_counter()
    code = main(["-q", "reproduce", "--out", str(out), *([] if studies else ["--no-studies"])])
    elapsed = time.perf_counter() - started
    if code != 0:
        raise SystemExit(f"reproduce failed with exit code {code}")
    return elapsed


def main_benchmark(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=1, help="number of timed runs")
    parser.add_argument("--no-studies", action="store_true", help="time the main job without its studies")
    args = parser.parse_args(argv)
    times = []
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.runs):
            times.append(run_once(Path(tmp) / f"run{k}", not args.no_studies))
        results = json.loads((Path(tmp) / "run0" / "results.json").read_text())
    own = resource.getrusage(resource.RUSAGE_SELF)
    workers = resource.getrusage(resource.RUSAGE_CHILDREN)
    print(
        f"main job wall time over {args.runs} run(s): median {statistics.median(times):.1f} s "
        f"(min {min(times):.1f} s, max {max(times):.1f} s) on {os.cpu_count()} cores"
    )
    print(
        f"verdict {results['verdict']}, walking rate {results['walking_rate_mps']:.4f} m/s, "
        f"internal wall time {results['wall_time_s']:.1f} s"
    )
    print(
        f"CPU over all runs: this process {own.ru_utime + own.ru_stime:.1f} s, study workers "
        f"{workers.ru_utime + workers.ru_stime:.1f} s; load average (1 min) {load_before[0]:.1f} before, "
        f"{os.getloadavg()[0]:.1f} after"
    )
    if "studies" in results:
        t = results["studies"]
        print(
            f"studies (last run): {t['points']} points on {t['workers']} workers, {t['wall_time_s']:.1f} s wall, "
            f"points sum {t['point_seconds_sum']:.1f} s ({t['point_cpu_seconds_sum']:.1f} CPU s), "
            f"serial-equivalent ratio {t['serial_equivalent_ratio']:.2f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main_benchmark())
