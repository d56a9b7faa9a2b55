"""Times the main job (``biped-pin reproduce``) on this machine and prints the wall time.

Usage: ``python scripts/benchmark_main_job.py [--runs N]``. Headless; writes into a temporary
folder that it removes. The figure goes into the README by hand (it is a measurement of this
machine, not a test).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from biped_pin.app.cli.main import main


def run_once(out: Path) -> float:
    started = time.perf_counter()
    code = main(["-q", "reproduce", "--out", str(out)])
    elapsed = time.perf_counter() - started
    if code != 0:
        raise SystemExit(f"reproduce failed with exit code {code}")
    return elapsed


def main_benchmark(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=1, help="number of timed runs")
    args = parser.parse_args(argv)
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.runs):
            times.append(run_once(Path(tmp) / f"run{k}"))
        results = json.loads((Path(tmp) / "run0" / "results.json").read_text())
    print(
        f"main job wall time over {args.runs} run(s): median {statistics.median(times):.1f} s "
        f"(min {min(times):.1f} s, max {max(times):.1f} s) on {os.cpu_count()} cores"
    )
    print(
        f"verdict {results['verdict']}, walking rate {results['walking_rate_mps']:.4f} m/s, "
        f"internal wall time {results['wall_time_s']:.1f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main_benchmark())
