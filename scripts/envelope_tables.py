"""Writes the population and the readings by envelope into the docs (never typed by hand).

Usage: ``python scripts/envelope_tables.py [--write] [--from-record] [--processes 2]``. One run traces
the walking envelope of every population design (:mod:`biped_pin.app.population_envelope`: the 20
designs of ``scripts/population.py``, masses free, each certified one's best gait given a reduced
robustness certificate) and of every reading (:mod:`biped_pin.studies.reading_envelopes`: the
paper's masses fixed, the paper's request marked), prints the two tables and with ``--write`` saves
the rows as the record ``docs/data/envelope_tables.json`` and replaces the block
``population-envelopes`` of ``docs/designs-of-your-own.md`` and ``reading-envelopes`` of
``docs/readings.md`` (markers: ``scripts/doc_blocks.py``) with their rendering of the record.
``--from-record`` renders the committed record instead of computing (seconds).
``tests/test_docs_tables.py`` checks that the pages hold the record's rendering, and runs a reduced
case through the same code.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import doc_blocks  # noqa: E402  (the scripts folder, also when this file is loaded by path)

from biped_pin.app.population_envelope import DesignEnvelope, GaitMargins  # noqa: E402
from biped_pin.studies.envelope_summary import EnvelopeRow  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RECORD = "docs/data/envelope_tables.json"
PAGES = {"population-envelopes": "docs/designs-of-your-own.md", "reading-envelopes": "docs/readings.md"}
SCRIPT, SOURCE = "envelope_tables.py", RECORD


def _g(value: float, digits: int = 3) -> str:
    return f"{value:.{digits}g}" if math.isfinite(value) else "-"


def _null(value: Any) -> Any:
    """JSON has no NaN: a non-finite float becomes None."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


def _row(data: dict[str, Any]) -> EnvelopeRow:
    floats = {f.name for f in fields(EnvelopeRow) if f.type == "float"}
    values: dict[str, Any] = {k: (math.nan if v is None and k in floats else v) for k, v in data.items()}
    return EnvelopeRow(**values)


def record_of(population: list[DesignEnvelope], readings: list[EnvelopeRow], meta: dict[str, Any]) -> str:
    """The rows as the JSON record (NaN as null)."""

    def clean(d: dict[str, Any]) -> dict[str, Any]:
        return {k: _null(v) for k, v in d.items()}

    payload = {
        **meta,
        "population": [
            {"row": clean(asdict(d.row)), "margins": clean(asdict(d.margins)) if d.margins else None,
             "margins_error": d.margins_error}
            for d in population
        ],
        "readings": [clean(asdict(r)) for r in readings],
    }  # fmt: skip
    return json.dumps(payload, indent=1, allow_nan=False) + "\n"


def read_record(text: str) -> tuple[list[DesignEnvelope], list[EnvelopeRow], dict[str, Any]]:
    """The record's population, readings and run figures."""
    data = json.loads(text)
    population = [
        DesignEnvelope(
            _row(d["row"]),
            GaitMargins(**{k: math.nan if v is None else v for k, v in d["margins"].items()}) if d["margins"] else None,
            d["margins_error"],
        )
        for d in data.pop("population")
    ]
    return population, [_row(r) for r in data.pop("readings")], data


def _short(text: str, size: int = 100) -> str:
    """``text`` cut at a word before ``size`` characters (a table cell; the record keeps it whole)."""
    return text if len(text) <= size else text[: text.rfind(" ", 0, size)] + " ..."


def _speeds(r: EnvelopeRow) -> str:
    if not r.certified_points:
        return "-"
    return _g(r.slowest) if _g(r.slowest) == _g(r.fastest) else f"{_g(r.slowest)}-{_g(r.fastest)}"


def _envelope(r: EnvelopeRow) -> str:
    if r.status == "certified":
        return f"**certified**: {r.certified_points} point{'s' if r.certified_points > 1 else ''}"
    return f"{r.status}: {_short(r.diagnosis)}" if r.diagnosis else r.status


def population_block(population: list[DesignEnvelope], meta: dict[str, Any]) -> str:
    """The population table and its count line."""
    lines = [
        "| design | envelope | area [m/s] | speeds [m/s] | best CoT (step [m], rate [1/s]) | the request "
        "| step down / up [mm] | push +x / -x [N s] | smallest mu | spectral radius |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for d in population:
        r, m = d.row, d.margins
        best = f"{_g(r.best_cost_of_transport)} ({r.best_step_length:.3f}, {_g(r.best_step_rate)})" if (
            r.certified_points) else "-"  # fmt: skip
        if m is not None:
            robust = (f"{_g(1e3 * m.step_down)} / {_g(1e3 * m.step_up)} | {_g(m.push_forward)} / "
                      f"{_g(m.push_backward)} | {_g(m.smallest_mu)} | {_g(m.spectral_radius)}")  # fmt: skip
        else:
            robust = f"{_short(d.margins_error) or '-'} | - | - | -"
        area = _g(r.area) if r.certified_points else "-"
        lines.append(f"| {r.name} | {_envelope(r)} | {area} | {_speeds(r)} | {best} | {r.verdict or '-'} | {robust} |")
    statuses = Counter(d.row.status for d in population)
    reachable = [d for d in population if d.row.status not in ("not buildable", "no level step")]
    certified = [d.row.name for d in reachable if d.row.status == "certified"]
    inside = [d.row.name for d in population if d.row.verdict == "inside"]
    lines += [
        "",
        f"Certified at some request: **{len(certified)} of the {len(reachable)}** designs that assemble and have a "
        f"level double support ({', '.join(certified) or 'none'}); the population's request inside the envelope: "
        f"{len(inside)} ({', '.join(inside) or 'none'}). Outcomes: "
        + ", ".join(f"{k} {v}" for k, v in sorted(statuses.items()))
        + f". One run: {meta['population_wall_time_s']:.0f} s on {meta['processes']} processes.",
    ]
    return "\n".join(lines)


def readings_block(readings: list[EnvelopeRow], meta: dict[str, Any]) -> str:
    """The readings table and its line on the paper's request."""
    request = readings[0].request if readings else ""
    lines = [
        f"| reading | envelope | area [m/s] | speeds [m/s] | best CoT (step [m], rate [1/s]) | {request} |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in readings:
        best = f"{_g(r.best_cost_of_transport)} ({r.best_step_length:.3f}, {_g(r.best_step_rate)})" if (
            r.certified_points) else "-"  # fmt: skip
        area = _g(r.area) if r.certified_points else "-"
        lines.append(f"| `{r.name}` | {_envelope(r)} | {area} | {_speeds(r)} | {best} | {r.verdict or '-'} |")
    inside = [r.name for r in readings if r.verdict == "inside"]
    kept = Counter(r.verdict.split(" (")[0] for r in readings if r.verdict and r.verdict != "inside")
    lines += [
        "",
        f"Envelopes that contain {request}: **{len(inside)}** ({', '.join(inside) or 'none'}); what keeps it out: "
        + (", ".join(f"{k} ({v})" for k, v in kept.most_common()) or "-")
        + f". One run: {meta['readings_wall_time_s']:.0f} s on {meta['processes']} processes.",
    ]
    return "\n".join(lines)


def blocks(population: list[DesignEnvelope], readings: list[EnvelopeRow], meta: dict[str, Any]) -> dict[str, str]:
    """Both blocks, rendered from the rows."""
    return {
        "population-envelopes": population_block(population, meta),
        "reading-envelopes": readings_block(readings, meta),
    }


def compute(processes: int) -> tuple[list[DesignEnvelope], list[EnvelopeRow], dict[str, Any]]:
    """Every population design's and every reading's envelope, now (minutes on 2 cores)."""
    from biped_pin.app.main_job import MainJobSettings
    from biped_pin.app.population import paper_motion_target, perturbed_designs, stiff_knee_target, synthesized_designs
    from biped_pin.app.population_envelope import population_envelopes
    from biped_pin.mechanism.target_gait_csv import winter_target
    from biped_pin.studies.reading_envelopes import reading_envelopes
    from biped_pin.studies.readings import READING_NAMES

    settings = MainJobSettings()
    cases = perturbed_designs(17, 0)
    targets = [winter_target(), paper_motion_target(), stiff_knee_target()]
    cases += synthesized_designs(targets, 0, step_length=settings.walking_rate / settings.steps_per_s)
    t0 = time.perf_counter()
    population = population_envelopes(cases, processes)
    t1 = time.perf_counter()
    readings = reading_envelopes(list(READING_NAMES), processes)
    meta = {"processes": processes, "population_wall_time_s": t1 - t0, "readings_wall_time_s": time.perf_counter() - t1}
    return population, readings, meta


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help=f"save {RECORD} and replace the pages' blocks")
    parser.add_argument("--from-record", action="store_true", help=f"render {RECORD} instead of computing")
    parser.add_argument("--processes", type=int, default=2)
    args = parser.parse_args(argv)
    if args.from_record:
        population, readings, meta = read_record((ROOT / RECORD).read_text(encoding="utf-8"))
    else:
        population, readings, meta = compute(args.processes)
        record = record_of(population, readings, meta)
        if args.write:  # first: a rendering error loses no computed row
            (ROOT / RECORD).parent.mkdir(parents=True, exist_ok=True)
            (ROOT / RECORD).write_text(record, encoding="utf-8")
        population, readings, meta = read_record(record)  # render exactly what the record holds
    generated = blocks(population, readings, meta)
    for name, body in generated.items():
        print(f"{name} ({PAGES[name]}):\n{body}\n")
    if args.write:
        for name, page in PAGES.items():
            doc_blocks.rewrite(ROOT / page, {name: generated[name]}, SCRIPT, SOURCE)
            print(f"{page}: {name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
