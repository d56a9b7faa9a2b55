"""Times the main job (``biped-pin reproduce``, with its studies) on this machine.

Usage: ``python scripts/benchmark_main_job.py [--runs N] [--no-studies | --both [--write-docs]]``.
Headless; writes into a temporary folder that it removes. Every run is a fresh process. Prints the
wall time, the CPU time of the runs (their processes and study workers), the load average before and after (the machine may be
shared), and the studies' own timing from results.json: their wall time, the sum of the points'
times in their workers (wall and CPU) and the serial-equivalent ratio (summed point time /
studies' wall). ``--both`` times, in the same run, the job with its studies and with ``--no-studies``,
and the paper's chain alone (``--no-robustness --no-envelope``) with and without its studies;
``--write-docs`` (with ``--both``) writes them into docs/speed.md (the ``main-job`` table,
with the machine, its load and the date), never typed by hand.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from speed_tables import Table, machine_line, write

#: ``--both``'s modes: the whole job with and without its studies, and the paper's chain alone (no robust
#: gait, no envelope: what the main job was when its speed target was set) with and without them.
BOTH_MODES: dict[str, tuple[str, ...]] = {
    "with its studies": (),
    "--no-studies": ("--no-studies",),
    "paper's chain (--no-robustness --no-envelope), with its studies": ("--no-robustness", "--no-envelope"),
    "paper's chain, --no-studies": ("--no-studies", "--no-robustness", "--no-envelope"),
}


def run_once(out: Path, flags: tuple[str, ...] = ()) -> float:
    """Wall time of one ``biped-pin reproduce`` in a fresh process (imports and the numba cache's load
    included, as a user runs it; no cache of an earlier run in this process helps it)."""
    started = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-m", "biped_pin.app.cli.main", "-q", "reproduce", "--out", str(out), *flags],
        capture_output=True,
        text=True,
        check=False,
    )
    elapsed = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"reproduce failed with exit code {done.returncode}: {done.stderr.strip()[-500:]}")
    return elapsed


def _timed(runs: int, flags: tuple[str, ...]) -> tuple[list[float], dict]:
    """Wall times of ``runs`` main jobs with the reproduce ``flags`` and the first run's results.json."""
    with tempfile.TemporaryDirectory() as tmp:
        times = [run_once(Path(tmp) / f"run{k}", flags) for k in range(runs)]
        return times, json.loads((Path(tmp) / "run0" / "results.json").read_text())


def _report(label: str, times: list[float], results: dict) -> None:
    print(
        f"main job{f' {label},' if label else ''} wall time over {len(times)} run(s): median {statistics.median(times):.1f} s "
        f"(min {min(times):.1f} s, max {max(times):.1f} s) on {os.cpu_count()} cores"
    )
    print(
        f"verdict {results['verdict']}, walking rate {results['walking_rate_mps']:.4f} m/s, "
        f"internal wall time {results['wall_time_s']:.1f} s"
    )
    if "studies" in results:
        t = results["studies"]
        print(
            f"studies (first run): {t['points']} points on {t['workers']} workers, {t['wall_time_s']:.1f} s wall, "
            f"points sum {t['point_seconds_sum']:.1f} s ({t['point_cpu_seconds_sum']:.1f} CPU s), "
            f"serial-equivalent ratio {t['serial_equivalent_ratio']:.2f}"
        )


def main_job_table(measured: dict[str, tuple[list[float], dict]], machine: str) -> Table:
    """docs/speed.md's ``main-job`` table: the wall time of each mode (median, min, max) and its studies."""
    rows = []
    for label, (times, results) in measured.items():
        t = results.get("studies")
        studies = f"{t['points']} points, {t['wall_time_s']:.1f} s wall on {t['workers']} workers" if t else "none"
        rows.append((label, f"{statistics.median(times):.1f} s", f"{min(times):.1f} s", f"{max(times):.1f} s", studies))
    header = ("main job", "median", "min", "max", "studies")
    return Table("main-job", "benchmark_main_job", machine, header, tuple(rows))


def main_benchmark(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=1, help="number of timed runs")
    parser.add_argument("--no-studies", action="store_true", help="time the main job without its studies")
    parser.add_argument(
        "--both", action="store_true", help="time the job and the paper's chain alone, each with and without studies"
    )
    parser.add_argument("--write-docs", action="store_true", help="with --both: write the table into docs/speed.md")
    args = parser.parse_args(argv)
    if args.write_docs and not args.both:
        raise SystemExit("--write-docs needs --both (the table has both modes)")
    load_before = os.getloadavg()
    modes = BOTH_MODES if args.both else {"": ("--no-studies",) if args.no_studies else ()}
    measured = {label: _timed(args.runs, flags) for label, flags in modes.items()}
    for label, (times, results) in measured.items():
        _report(label, times, results)
    runs = resource.getrusage(resource.RUSAGE_CHILDREN)
    print(
        f"CPU over all runs (their processes and study workers): {runs.ru_utime + runs.ru_stime:.1f} s; "
        f"load average (1 min) {load_before[0]:.1f} before, {os.getloadavg()[0]:.1f} after"
    )
    if args.write_docs:
        command = f"python scripts/benchmark_main_job.py --runs {args.runs} --both"
        write(main_job_table(measured, machine_line(command, load_before)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main_benchmark())
