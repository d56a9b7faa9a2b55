"""Runs the design population of :mod:`biped_pin.app.population` and prints its outcomes.

Usage: ``python scripts/population.py [--perturbed 17] [--seed 0] [--max-iter 40] [--json FILE] [--no-fit-reach]
[--unconstrained-synthesis] [--write] [--from-record]``.
Prints one line per design (status, binding constraint, seconds) and the fraction certified. With
``--write`` it saves the outcomes as the record ``docs/data/population.json`` and replaces the block
``population-request`` of ``docs/designs-of-your-own.md`` (markers: ``scripts/doc_blocks.py``) with the
record's rendering; ``--from-record`` renders the committed record instead of computing (seconds).
``tests/test_docs_tables.py`` fails when the page and the record disagree. The slow test
``tests/test_population.py`` runs the same population with its own settings.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import doc_blocks  # noqa: E402  (the scripts folder, also when this file is loaded by path)

from biped_pin.app.main_job import MainJobSettings  # noqa: E402
from biped_pin.app.population import (  # noqa: E402
    Outcome,
    paper_motion_target,
    perturbed_designs,
    run_population,
    stiff_knee_target,
    synthesized_designs,
)
from biped_pin.mechanism.target_gait_csv import winter_target  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RECORD = "docs/data/population.json"
PAGE, BLOCK = "docs/designs-of-your-own.md", "population-request"
SCRIPT, SOURCE = "population.py", RECORD

# what a diagnosis kind means, for the table (a kind not listed is shown as "`kind` binds")
_MEANING = {
    "step_time": "`step_time` binds (EQ1: the leg's gaits are faster than asked)",
    "periodicity": "`periodicity` binds",
    "normal_force": "`normal_force` binds (the family gaits scuff or the integrator gives up)",
    "full-order verification": "a gait found but not certified (its full-order fixed point or its orbit's walk fails)",
    "not buildable": "not buildable (a loop does not close)",
    "swing clearance at the step": "the swing foot hits the ground during every step of the requested length",
    "largest level step": "the step is beyond the leg's largest level step",
}


def _names(outcomes: list[Outcome]) -> str:
    return ", ".join(o.name + (" (adapted request)" if o.request.startswith("adapted") else "") for o in outcomes)


def request_block(outcomes: list[Outcome], meta: dict[str, Any]) -> str:
    """The population's outcomes at the fixed request: certified designs, then each diagnosis kind."""
    certified = [o for o in outcomes if o.status == "certified"]
    kinds = collections.Counter(o.binding for o in outcomes if o.status != "certified")
    lines = ["| outcome | designs |", "|---|---|"]
    radii = ", ".join(f"{o.name} ({o.message.removeprefix('stable, ')})" for o in certified) or "none"
    lines.append(
        f"| **certified** (stable full-order fixed point whose orbit walks) "
        f"| **{len(certified)} of {len(outcomes)}**: {radii} |"
    )
    for kind, count in sorted(kinds.items(), key=lambda kv: (-kv[1], kv[0])):
        group = [o for o in outcomes if o.status != "certified" and o.binding == kind]
        lines.append(f"| {_MEANING.get(kind, f'`{kind}` binds')} | {count}: {_names(group)} |")
    lines += [
        "",
        f"One run of `python scripts/population.py --max-iter {meta['max_iter']}"
        f"{'' if meta['fit_reach'] else ' --no-fit-reach'}"
        f"{' --unconstrained-synthesis' if meta['unconstrained_synthesis'] else ''} --write`: "
        f"certified {len(certified)} of {len(outcomes)} in {meta['wall_time_s']:.0f} s.",
    ]
    return "\n".join(lines)


def record_of(outcomes: list[Outcome], meta: dict[str, Any]) -> str:
    """The outcomes and the run's settings as the JSON record."""
    return json.dumps({**meta, "outcomes": [asdict(o) for o in outcomes]}, indent=1) + "\n"


def read_record(text: str) -> tuple[list[Outcome], dict[str, Any]]:
    """The record's outcomes and run figures."""
    data = json.loads(text)
    return [Outcome(**o) for o in data.pop("outcomes")], data


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--perturbed", type=int, default=17, help="number of perturbed paper legs")
    parser.add_argument("--seed", type=int, default=0, help="seed of the perturbations and the syntheses")
    parser.add_argument("--max-iter", type=int, default=4, help="SLSQP iterations per start")
    parser.add_argument("--json", help="write the outcomes as JSON here")
    parser.add_argument(
        "--no-fit-reach", action="store_true", help="ask every leg for the settings' step, even beyond its reach"
    )
    parser.add_argument(
        "--unconstrained-synthesis",
        action="store_true",
        help="synthesise the legs without the walker requirements as constraints (only the body pitch bounded)",
    )
    parser.add_argument("--write", action="store_true", help=f"save {RECORD} and replace the page's block")
    parser.add_argument("--from-record", action="store_true", help=f"render {RECORD} instead of computing")
    args = parser.parse_args(argv)
    if args.from_record:
        outcomes, meta = read_record((ROOT / RECORD).read_text(encoding="utf-8"))
        print(request_block(outcomes, meta))
        return 0
    if args.write and (args.perturbed, args.seed) != (17, 0):
        raise SystemExit("--write records the documented population: leave --perturbed 17 and --seed 0")
    cases = perturbed_designs(args.perturbed, args.seed)
    settings = MainJobSettings(max_iter=args.max_iter)
    step = None if args.unconstrained_synthesis else settings.walking_rate / settings.steps_per_s
    targets = [winter_target(), paper_motion_target(), stiff_knee_target()]
    t0 = time.perf_counter()
    cases += synthesized_designs(targets, args.seed, step_length=step)

    def show(o: Outcome) -> None:
        adapted = " [adapted request]" if o.request.startswith("adapted") else ""
        print(
            f"{o.name:16s} {o.status:9s} {o.binding:24s} {o.wall_time:6.1f} s{adapted}  {o.message[:400]}", flush=True
        )

    outcomes = run_population(cases, settings, progress=show, fit_reach=not args.no_fit_reach)
    certified = sum(o.status == "certified" for o in outcomes)
    print(
        f"certified {certified} of {len(outcomes)} in {sum(o.wall_time for o in outcomes):.0f} s; "
        f"binding: {dict(collections.Counter(o.binding for o in outcomes))}"
    )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump([asdict(o) for o in outcomes], f, indent=2)
    if args.write:
        meta = {
            "max_iter": args.max_iter,
            "fit_reach": not args.no_fit_reach,
            "unconstrained_synthesis": args.unconstrained_synthesis,
            "wall_time_s": time.perf_counter() - t0,
        }
        record = record_of(outcomes, meta)
        (ROOT / RECORD).parent.mkdir(parents=True, exist_ok=True)
        (ROOT / RECORD).write_text(record, encoding="utf-8")  # first: a rendering error loses no outcome
        outcomes, meta = read_record(record)  # render exactly what the record holds
        doc_blocks.rewrite(ROOT / PAGE, {BLOCK: request_block(outcomes, meta)}, SCRIPT, SOURCE)
        print(f"{RECORD}, {PAGE}: {BLOCK}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
