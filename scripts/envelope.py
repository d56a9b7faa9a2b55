"""The paper design's walking envelopes (masses fixed and free) for the docs: a figure and the tables.

Usage: ``python scripts/envelope.py [--write docs/envelope.md] [--figure docs/envelope.png] [--studies R/results.json]``.
Traces :func:`biped_pin.optimization.envelope.walking_envelope` three times on the paper's design:
its femur and tibia masses fixed at the paper request's optimum (the studies' fixed masses), free
within their density bounds, and fixed at the paper's own. Prints the tables (one row
per step length: the certified step rates and speeds, what limits each end, the best cost of
transport; the search's coverage); with ``--write`` it replaces the tables between the page's
``envelope-tables`` block (markers of ``scripts/doc_blocks.py``), with ``--figure`` it draws the free-mass envelope there.
With ``--studies`` (a main job's ``results.json``) it also compares the envelopes' rows at the request's
step length with the main job's speed bands (the ``envelope-vs-bands`` block).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import doc_blocks  # noqa: E402  (the scripts folder)

from biped_pin.app.envelope_outputs import plot_envelope
from biped_pin.mechanism.design import paper_design
from biped_pin.optimization.discovery import with_design_bounds
from biped_pin.optimization.envelope import Envelope, EnvelopeSettings, walking_envelope
from biped_pin.optimization.find_gait import discover_gait
from biped_pin.optimization.problem import GaitProblem

SCRIPT, SOURCE = "envelope.py", "the paper's design"
BEGIN, END = doc_blocks.begin("envelope-tables", SCRIPT, SOURCE), doc_blocks.end("envelope-tables")


def bands_table(envelopes: dict[str, Envelope], results: dict, step_length: float) -> str:
    """The envelopes' rows at the request's step length against the main job's speed bands
    (``results["speed_band"]``: masses fixed at the optimum, and free)."""
    lines = [
        f"At the request's step length {step_length:.3f} m:",
        "",
        "| masses | main job's speed band, stable ends [m/s] | envelope's row [m/s] | the envelope contains the band |",
        "| --- | --- | --- | --- |",
    ]
    for label, key in (("fixed", "masses_fixed"), ("free", "masses_optimised")):
        band = results.get("speed_band", {}).get(key)
        ends = [band.get(side) for side in ("lower", "upper")] if band else [None, None]
        if None in ends or any(e.get("stable_rate_mps") is None for e in ends):
            lines.append(f"| {label} | - | - | - |")
            continue
        lo, hi = (float(e["stable_rate_mps"]) for e in ends)
        row = envelopes[label].band(step_length)
        if row is None:
            lines.append(f"| {label} | {lo:.4g}-{hi:.4g} | none | no |")
            continue
        e_lo, e_hi = step_length * row[0], step_length * row[1]
        inside = e_lo <= lo + 1e-9 and e_hi >= hi - 1e-9
        short = [
            f"{side} end short by {gap:.2g} m/s"
            for side, gap in (("slow", e_lo - lo), ("fast", hi - e_hi))
            if gap > 1e-9
        ]
        verdict = "yes" if inside else "no: " + ", ".join(short)
        lines.append(f"| {label} | {lo:.4g}-{hi:.4g} | {e_lo:.4g}-{e_hi:.4g} | {verdict} |")
    return "\n".join(lines)


def replaced(page: str, tables: str) -> str:
    """``page`` with the text between the markers replaced by ``tables``."""
    return doc_blocks.replaced(page, "envelope-tables", tables, SCRIPT, SOURCE)


def _g(value: float) -> str:
    return f"{value:.3g}" if math.isfinite(value) else "-"


def envelope_table(envelope: Envelope, title: str) -> str:
    """One markdown table: a row per step length of the envelope."""
    lines = [
        f"**{title}** (certified points: {len(envelope.certified)}, {envelope.wall_time:.0f} s; the search: "
        f"{envelope.search.coverage.cubic_fraction:.0%} of the {envelope.search.coverage.cubic_in_set} grid points "
        f"of the monotone cubic set, covering radius {envelope.search.coverage.covering_radius:.3f}, "
        f"{envelope.search.coverage.evaluations} zero-dynamics evaluations)",
        "",
        "| step [m] | step rates [1/s] | speeds [m/s] | slow end: beyond it | fast end: beyond it | best CoT |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for length in sorted({p.step_length for p in envelope.points}):
        band = envelope.band(length)
        ends = {p.side: p for p in envelope.boundary if p.step_length == length and p.side in ("slow", "fast")}
        failed = [p.limit for p in envelope.points if p.step_length == length and not p.certified]
        if band is None:
            common = max(set(failed), key=failed.count) if failed else "-"
            lines.append(f"| {length:.3f} | none | - | {common} | {common} | - |")
            continue
        cots = [p.cost_of_transport for p in envelope.certified if p.step_length == length]
        best = min((c for c in cots if math.isfinite(c)), default=math.nan)
        slow, fast = (ends[s].limit if s in ends else "-" for s in ("slow", "fast"))
        lines.append(
            f"| {length:.3f} | {band[0]:.3g}-{band[1]:.3g} | {length * band[0]:.3g}-{length * band[1]:.3g} "
            f"| {slow} | {fast} | {_g(best)} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--write", help="the docs page whose tables to replace")
    parser.add_argument("--figure", help="PNG of the free-mass envelope")
    parser.add_argument("--studies", help="a main job's results.json: compare with its speed bands")
    args = parser.parse_args(argv)
    design = paper_design()
    free = with_design_bounds(GaitProblem(design=design))
    optimum = discover_gait(free).point  # the paper request's optimum (the studies' fixed masses)
    cases = (
        (f"masses fixed at the paper request's optimum ({optimum.femur_mass:.3f}, {optimum.tibia_mass:.3f} kg)",
         replace(free, fixed_masses=(optimum.femur_mass, optimum.tibia_mass))),
        ("masses free (density bounds)", free),
        (f"the paper's masses fixed ({design.masses.femur:.3f}, {design.masses.tibia:.3f} kg)",
         replace(free, fixed_masses=(design.masses.femur, design.masses.tibia))),
    )  # fmt: skip
    settings = EnvelopeSettings()
    tables, envelopes = [], {}
    for (title, problem), label in zip(cases, ("fixed", "free", "paper"), strict=True):
        envelopes[label] = envelope = walking_envelope(problem, settings)
        tables.append(envelope_table(envelope, f"The paper's design, {title}"))
        if args.figure and problem is free:
            plot_envelope(envelope, args.figure, title=f"the paper's design, {title}")
    text = "\n\n".join(tables)
    print(text)
    bands = None
    if args.studies:
        bands = bands_table(envelopes, json.loads(Path(args.studies).read_text()), free.step_length)
        print(bands)
    if args.write:  # (a page with the bands block needs --studies: rewrite refuses a block it was not given)
        blocks = {"envelope-tables": text} | ({"envelope-vs-bands": bands} if bands is not None else {})
        doc_blocks.rewrite(Path(args.write), blocks, SCRIPT, SOURCE)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
