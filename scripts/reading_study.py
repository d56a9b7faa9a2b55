"""Readings of the paper's mechanism at the paper's masses: stable band, delta_zero^2, torque, power.

Usage: ``python scripts/reading_study.py --out readings/ [--readings rods,body_at_O]
[--processes 2] [--max-iter 10] [--tol 0.01] [--force]``. Every reading of
:mod:`biped_pin.studies.readings` is measured by
:func:`biped_pin.studies.reading_study.measure_reading` (one reading per local process);
``DIR/readings.csv`` (one row per reading), ``DIR/readings.json`` (the same with every
evaluated point), ``DIR/readings.png`` (each reading's evaluated rates and band) and
``DIR/designs/<reading>.toml`` (each reading's design, inertials included) are written
completely or not at all. Prints the table.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import io
import json
import math
import sys
import time
from pathlib import Path

from biped_pin import paper
from biped_pin.errors import BipedPinError
from biped_pin.io.design_toml import save_design
from biped_pin.output import (
    StagedDirectory,
    generator_version,
    stamp,
    stamp_json,
    stamp_png,
    write_bytes_atomic,
    write_text_atomic,
)
from biped_pin.studies.reading_study import ReadingResult, measure_named
from biped_pin.studies.readings import READING_NAMES, reading

_COLUMNS = (
    "name",
    "slowest",
    "fastest",
    "rate",
    "rate_status",
    "delta_zero_sq",
    "zeta2_star",
    "peak_torque",
    "peak_power",
    "spectral_radius",
    "family_rates",
    "default_gait.verdict",
    "default_gait.walking_rate",
    "default_gait.delta_zero_sq",
    "default_gait.zeta2_star",
    "default_gait.spectral_radius",
    "default_gait.peak_torque",
    "default_gait.peak_power",
    "default_gait.max_friction_ratio",
    "default_gait.reason",
    "femur_inertia_hip",
    "tibia_inertia_knee",
    "total_mass",
    "slowest_limit",
    "fastest_limit",
    "at_paper_rate",
    "description",
    "wall_time",
)


def _json_safe(value: object) -> object:
    """``value`` with every non-finite float as None (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return "-" if not math.isfinite(value) else f"{value:.4g}"
    if isinstance(value, (tuple, list)):
        return " to ".join(_fmt(v) for v in value)
    return str(value)


def _cell(result: ReadingResult, column: str) -> str:
    if column == "description":
        return result.description
    if column.startswith("default_gait."):
        return _fmt(result.default_gait.get(column.split(".", 1)[1], math.nan))
    return _fmt(getattr(result, column))


def _csv(results: list[ReadingResult]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(_COLUMNS)
    for r in results:
        writer.writerow([_cell(r, c) for c in _COLUMNS])
    return stamp(buf.getvalue(), "#", f"biped_pin {generator_version()} reading study", kind="readings")


def _figure(results: list[ReadingResult]) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = {"stable": ("tab:green", "o"), "unstable": ("tab:orange", "s")}
    fig, ax = plt.subplots(figsize=(8.0, 0.5 * len(results) + 1.5))
    for y, r in enumerate(results):
        lo, hi = r.family_rates
        if math.isfinite(lo):
            ax.plot([lo, hi], [y, y], color="0.8", lw=6, solid_capstyle="butt", zorder=1)
        if math.isfinite(r.slowest):
            ax.plot([r.slowest, r.fastest], [y, y], color="tab:green", lw=3, zorder=2)
        for row in r.rows:
            color, marker = styles.get(str(row.get("status")), ("tab:red", "x"))
            ax.scatter(float(row["walking_rate"]), y, color=color, marker=marker, s=18, zorder=3)
        rate = r.default_gait.get("walking_rate")
        if isinstance(rate, float) and math.isfinite(rate):
            stable = r.default_gait.get("verdict") == "stable"
            ax.scatter(rate, y + 0.25, color="tab:green" if stable else "tab:red", marker="*", s=60, zorder=4)
    ax.axvline(paper.REFERENCE["walking_rate_mps"], color="k", ls="--", lw=1)
    ax.set_yticks(range(len(results)), [r.name for r in results])
    ax.set_xlabel("walking rate [m/s] (step 0.245 m)")
    ax.set_title(
        "Readings at the paper's masses: optimised points (x infeasible, square unstable, o stable), band (green line),"
        "\nzero-dynamics family (grey); star: the default gait (green: certified stable)"
    )
    ax.title.set_fontsize(8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=110, format="png")
    plt.close(fig)
    return stamp_png(buf.getvalue(), f"biped_pin {generator_version()} reading study", kind="figure")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--readings", default=",".join(READING_NAMES))
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--max-iter", type=int, default=10)
    parser.add_argument("--tol", type=float, default=0.01)
    parser.add_argument("--force", action="store_true")
    args = parser.parse_args(argv)
    try:
        names = [n.strip() for n in args.readings.split(",") if n.strip()]
        readings = [reading(n) for n in names]  # an unknown name fails here, before any work
        if args.processes < 1 or args.max_iter < 1 or not args.tol > 0.0:
            raise BipedPinError("--processes and --max-iter must be >= 1 and --tol > 0")
        expect = [("readings.csv", "readings"), ("readings.json", "readings"), ("readings.png", "figure")]
        with StagedDirectory(args.out, force=args.force, expect=expect) as staged:
            t0 = time.perf_counter()
            with cf.ProcessPoolExecutor(max_workers=args.processes) as pool:
                results = list(pool.map(measure_named, names, [args.max_iter] * len(names), [args.tol] * len(names)))
            wall = time.perf_counter() - t0
            for r in readings:
                if r.design is not None:
                    save_design(r.design, staged.path / "designs" / f"{r.name}.toml")
            write_text_atomic(staged.path / "readings.csv", _csv(results))
            payload = {"wall_time_s": wall, "processes": args.processes, "max_iter": args.max_iter, "tol": args.tol}
            payload["readings"] = [{**r.summary(), "rows": list(r.rows)} for r in results]
            text = json.dumps(_json_safe(payload), indent=1, default=str, allow_nan=False)
            write_text_atomic(staged.path / "readings.json", stamp_json(text, "reading study", kind="readings"))
            write_bytes_atomic(staged.path / "readings.png", _figure(results))
    except BipedPinError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(_csv(results).split("\n", 1)[1], end="")
    print(f"wall time {wall:.0f} s on {args.processes} processes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
