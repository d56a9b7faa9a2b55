"""``biped-pin envelope``: where a design walks -- its walking envelope over (step length, step rate)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from biped_pin import paper, ranges
from biped_pin.app.cli._args import AddFn, in_range, json_dump, load_design_or_paper, log

if TYPE_CHECKING:  # the library loads when a command runs
    from biped_pin.optimization.envelope import Envelope
    from biped_pin.optimization.problem import GaitProblem


def _problem(args: argparse.Namespace) -> GaitProblem:
    from biped_pin.optimization.discovery import with_design_bounds
    from biped_pin.optimization.problem import GaitProblem

    design = load_design_or_paper(args.design)
    fixed = (design.masses.femur, design.masses.tibia) if args.masses == "fixed" else None
    problem = GaitProblem(design=design, mu=args.mu, degree=args.degree, fixed_masses=fixed)
    return problem if fixed else with_design_bounds(problem)


def _summary(envelope: Envelope) -> dict[str, Any]:
    rows = sorted({p.step_length for p in envelope.points})
    bands = {f"{length:.4g}": envelope.band(length) for length in rows}
    speeds = [p.walking_rate for p in envelope.certified]
    cots = [p.cost_of_transport for p in envelope.certified if math.isfinite(p.cost_of_transport)]
    return {
        "design": envelope.problem.design.name,
        "certified_points": len(envelope.certified),
        "speed_range_mps": [min(speeds), max(speeds)] if speeds else None,
        "best_cost_of_transport": min(cots) if cots else None,
        "step_rate_bands": {k: list(v) if v else None for k, v in bands.items()},
        "boundary": [
            {"side": p.side, "step_length_m": p.step_length, "steps_per_s": p.step_rate, "limit": p.limit}
            for p in envelope.boundary
            if p.side in ("slow", "fast")
        ],
        "coverage": {
            "cubic_fraction": envelope.search.coverage.cubic_fraction,
            "cubic_in_set": envelope.search.coverage.cubic_in_set,
            "covering_radius": envelope.search.coverage.covering_radius,
            "evaluations": envelope.search.coverage.evaluations,
        },
        "wall_time_s": envelope.wall_time,
    }


def _cmd_envelope(args: argparse.Namespace) -> int:
    from biped_pin.app.envelope_outputs import ENVELOPE_FILES, envelope_csv, plot_envelope
    from biped_pin.optimization.envelope import EnvelopeSettings, walking_envelope
    from biped_pin.output import StagedDirectory, write_text_atomic

    settings = EnvelopeSettings(
        rate_cells=args.rate_cells,
        bisections=args.bisections,
        workers=args.workers,
        step_range=args.step_range,
        rate_range=args.rate_range,
    )
    problem = _problem(args)  # a design file that does not assemble is refused here, before any work
    out = Path(args.out)
    with StagedDirectory(out, force=args.force, expect=ENVELOPE_FILES) as stage:
        log.info("walking envelope of %s (masses %s): global search, then the rows", problem.design.name, args.masses)
        envelope = walking_envelope(problem, settings)
        write_text_atomic(stage.path / "envelope.csv", envelope_csv(envelope, problem.design.name))
        plot_envelope(envelope, stage.path / "envelope.png", title=f"{problem.design.name}, masses {args.masses}")
    summary = _summary(envelope)
    if args.json:
        sys.stdout.write(json_dump(summary))
    else:
        speeds = summary["speed_range_mps"]
        span = "none" if speeds is None else f"{speeds[0]:.3g}-{speeds[1]:.3g} m/s"
        print(f"envelope of {summary['design']}: {summary['certified_points']} certified points, speeds {span}")
        for p in summary["boundary"]:
            where = f"{p['step_length_m']:.3g} m, {p['steps_per_s']:.3g} steps/s"
            print(f"  {p['side']:4s} boundary at {where}: {p['limit']}")
        print(f"  {envelope.wall_time:.1f} s; {out / 'envelope.csv'}, {out / 'envelope.png'}")
    return 0


def register(sub: object, add: AddFn) -> None:
    """Adds ``envelope`` to the ``biped-pin`` parser."""
    del sub
    p = add(
        "envelope",
        _cmd_envelope,
        "walking envelope of a design: where over (step length, step rate) a certified gait exists, each "
        "boundary point with what limits it; a table and a figure",
        "biped-pin envelope --out envelope/",
    )
    p.add_argument("--design", help="design TOML (default: the paper's example)")
    p.add_argument("--out", required=True, help="output folder for envelope.csv and envelope.png (all or nothing)")
    p.add_argument("--masses", choices=("fixed", "free"), default="free",
                   help="femur and tibia masses: the design's, or free within their density bounds")  # fmt: skip
    p.add_argument("--mu", type=in_range(ranges.FRICTION), default=paper.FRICTION_COEFFICIENT, help="friction")
    p.add_argument("--degree", type=in_range(ranges.DEGREE), default=4, help="Bezier degree of h_d")
    p.add_argument("--step-range", nargs=2, type=float, metavar=("LOW", "HIGH"), help="step lengths kept [m]")
    p.add_argument("--rate-range", nargs=2, type=float, metavar=("LOW", "HIGH"), help="step rates kept [steps/s]")
    p.add_argument("--rate-cells", type=int, default=4, help="step rates per step length")
    p.add_argument("--bisections", type=int, default=4, help="bisections of each end of each step length")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores; 0: this one)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--force", action="store_true", help="replace files biped_pin did not write")
