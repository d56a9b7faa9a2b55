"""Readings of the paper's mechanism at the paper's masses: stable band, delta_zero^2, torque, power.

Usage: ``python scripts/reading_study.py --out readings/ [--readings rods,body_at_O]
[--processes 2] [--max-iter 10] [--tol 0.01] [--force] [--write] [--from-record]``. Every reading of
:mod:`biped_pin.studies.readings` is measured by
:func:`biped_pin.studies.reading_study.measure_reading` (one reading per local process);
``DIR/readings.csv`` (one row per reading), ``DIR/readings.json`` (the same with every
evaluated point), ``DIR/readings.png`` (each reading's evaluated rates and band) and
``DIR/designs/<reading>.toml`` (each reading's design, inertials included) are written
completely or not at all. Prints the table. With ``--write`` (all readings, the default settings) it
also saves the readings' summaries as the record ``docs/data/readings.json`` and replaces the blocks
``reading-bands`` and ``reading-default-gait`` of ``docs/readings.md`` (markers: ``scripts/doc_blocks.py``)
with the record's rendering; ``--from-record`` prints that rendering without computing.
``tests/test_docs_tables.py`` fails when the page and the record disagree.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import io
import json
import math
import re
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import doc_blocks  # noqa: E402  (the scripts folder, also when this file is loaded by path)

from biped_pin import paper  # noqa: E402
from biped_pin.errors import BipedPinError  # noqa: E402
from biped_pin.io.design_toml import save_design  # noqa: E402
from biped_pin.output import (  # noqa: E402
    StagedDirectory,
    generator_version,
    stamp,
    stamp_json,
    stamp_png,
    write_bytes_atomic,
    write_text_atomic,
)
from biped_pin.studies.reading_study import ReadingResult, measure_named  # noqa: E402
from biped_pin.studies.readings import READING_NAMES, reading  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent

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


RECORD = "docs/data/readings.json"
PAGE = "docs/readings.md"
SCRIPT, SOURCE = "reading_study.py", RECORD
_NUMBER = re.compile(r"-?\d+\.\d+(?:e-?\d+)?")


def _f(value: Any, spec: str) -> str:
    """``value`` formatted by ``spec``, or "-" for a missing (None) or non-finite one."""
    return "-" if value is None or not math.isfinite(float(value)) else format(float(value), spec)


def _brief(text: str, size: int = 160, head: bool = True) -> str:
    """A reason for a table cell: its head (before the clauses that locate it: "; ", ", state [", ": the step
    from"; all of it when not ``head``), numbers to 3 significant digits, underscores as spaces, cut at a word."""
    text = re.split(r"; |, state \[|: the step from ", text, maxsplit=1)[0] if head else text
    text = _NUMBER.sub(lambda m: f"{float(m.group()):.3g}", text).replace("_", " ").replace("|", "\\|")
    return text if len(text) <= size else text[: text.rfind(" ", 0, size)] + " ..."


def _effort(torque: Any, power: Any) -> str:
    return "-" if _f(torque, ".3g") == "-" else f"{_f(torque, '.3g')} N m, {_f(power, '.0f')} W"


def bands_block(summaries: list[dict[str, Any]]) -> str:
    """The readings' family rates, stable band, best point at the paper's rate and nearest solved gait."""
    lines = [
        "| reading | femur I about B, tibia I about K [kg m^2] | family rates [m/s] | stable band [m/s], h_d "
        "re-optimised | at 0.49 m/s (best point found) | nearest solved gait: rate [m/s], status, delta_zero^2, "
        "zeta_2*, peak torque, power |",
        "|---|---|---|---|---|---|",
    ]
    for s in summaries:
        name, (lo, hi) = s["name"], s["family_rates"]
        if s["note"]:
            lines.append(f"| `{name}` | - | - | no design | {_brief(s['note'], 400, head=False)} | - |")
            continue
        inertia = f"{_f(s['femur_inertia_hip'], '.4f')}, {_f(s['tibia_inertia_knee'], '.4f')}"
        family = "-" if lo is None else f"{lo:.2f}-{hi:.2f}"
        band = "**none** on the grid" if s["slowest"] is None else f"**{s['slowest']:.2f}-{s['fastest']:.2f}**"
        at_paper, nearest = _brief(s["at_paper_rate"]), "-"
        if s["rate"] is None:  # the summary's torque and power are then the point's at 0.49 m/s
            at_paper += f"; {_effort(s['peak_torque'], s['peak_power'])}"
        else:
            nearest = (f"{s['rate']:.2f}, {_brief(s['rate_status'])}: {_f(s['delta_zero_sq'], '.3f')}, "
                       f"{_f(s['zeta2_star'], '.3g')}, {_effort(s['peak_torque'], s['peak_power'])}")  # fmt: skip
        lines.append(f"| `{name}` | {inertia} | {family} | {band} | {at_paper} | {nearest} |")
    return "\n".join(lines)


def default_gait_block(summaries: list[dict[str, Any]], meta: dict[str, Any]) -> str:
    """The shipped default gait certified on each reading, then the paper's figures and the run's time."""
    lines = [
        "| reading | verdict | walking rate [m/s] | delta_zero^2 | zeta_2* [(kg m^2/s)^2/2] | spectral radius "
        "| peak torque, power | max \\|F_T/F_N\\| |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in summaries:
        g = s["default_gait"]
        if not g:
            continue
        stepped = _f(g.get("peak_torque"), ".3g") != "-"
        verdict = f"**{g['verdict']}**" if g["verdict"] == "stable" else _brief(f"{g['verdict']}: {g['reason']}")
        rate = _f(g.get("walking_rate"), ".3f") if stepped else f"({_f(g.get('walking_rate'), '.3f')} zero dynamics)"
        lines.append(
            f"| `{s['name']}` | {verdict} | {rate} | {_f(g.get('delta_zero_sq'), '.3f')} | "
            f"{_f(g.get('zeta2_star'), '.3g')} | {_f(g.get('spectral_radius'), '.3f')} | "
            f"{_effort(g.get('peak_torque'), g.get('peak_power'))} | {_f(g.get('max_friction_ratio'), '.2f')} |"
        )
    ref = paper.REFERENCE
    lines.append(
        f"| paper | stable | {ref['walking_rate_mps']:g} | {ref['delta_zero_sq']:.2f} | {ref['zeta2_star']:g} "
        f'("N-m-s") | - | {ref["peak_torque_Nm"]:g} N m, {ref["peak_power_W"]:g} W | <= {ref["friction_coefficient"]:g} |'
    )
    lines += [
        "",
        f"One run of `python scripts/reading_study.py --out DIR --write` ({meta['max_iter']} SLSQP iterations a point, "
        f"tolerance {meta['tol']:g} m/s): {meta['wall_time_s']:.0f} s on {meta['processes']} processes.",
    ]
    return "\n".join(lines)


def blocks(summaries: list[dict[str, Any]], meta: dict[str, Any]) -> dict[str, str]:
    """Both blocks of the readings page, rendered from the summaries."""
    return {"reading-bands": bands_block(summaries), "reading-default-gait": default_gait_block(summaries, meta)}


def record_of(payload: dict[str, Any]) -> str:
    """The run's figures and every reading's summary (its evaluated points left out) as the JSON record."""
    meta = {k: payload[k] for k in ("wall_time_s", "processes", "max_iter", "tol")}
    readings = [{k: v for k, v in r.items() if k != "rows"} for r in payload["readings"]]
    return json.dumps(_json_safe({**meta, "readings": readings}), indent=1, default=str, allow_nan=False) + "\n"


def read_record(text: str) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The record's summaries and run figures."""
    data = json.loads(text)
    return data.pop("readings"), data


def write_docs(record: str) -> None:
    """Save ``record`` and replace the page's blocks by its rendering."""
    (ROOT / RECORD).parent.mkdir(parents=True, exist_ok=True)
    (ROOT / RECORD).write_text(record, encoding="utf-8")
    summaries, meta = read_record(record)  # render exactly what the record holds
    doc_blocks.rewrite(ROOT / PAGE, blocks(summaries, meta), SCRIPT, SOURCE)
    print(f"{RECORD}, {PAGE}: {', '.join(blocks(summaries, meta))}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--readings", default=",".join(READING_NAMES))
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--max-iter", type=int, default=10)
    parser.add_argument("--tol", type=float, default=0.01)
    parser.add_argument("--force", action="store_true")
    parser.add_argument("--write", action="store_true", help=f"save {RECORD} and replace the page's blocks")
    parser.add_argument("--from-record", action="store_true", help=f"render {RECORD} instead of computing")
    args = parser.parse_args(argv)
    if args.from_record:
        summaries, meta = read_record((ROOT / RECORD).read_text(encoding="utf-8"))
        print("\n\n".join(blocks(summaries, meta).values()))
        return 0
    if args.write and (args.readings, args.max_iter, args.tol) != (",".join(READING_NAMES), 10, 0.01):
        raise SystemExit("--write records the documented study: every reading, --max-iter 10, --tol 0.01")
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
        if args.write:
            write_docs(record_of(payload))
    except BipedPinError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(_csv(results).split("\n", 1)[1], end="")
    print(f"wall time {wall:.0f} s on {args.processes} processes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
