"""Runs the design population of :mod:`biped_pin.app.population` and prints its outcomes.

Usage: ``python scripts/population.py [--perturbed 17] [--seed 0] [--max-iter 40] [--json FILE] [--no-fit-reach] [--unconstrained-synthesis]``.
Prints one line per design (status, binding constraint, seconds) and the fraction certified;
the README's population figures come from this script (a measurement, not a test; the
slow test ``tests/test_population.py`` runs the same population with its own settings).
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
from dataclasses import asdict

from biped_pin.app.main_job import MainJobSettings
from biped_pin.app.population import (
    paper_motion_target,
    perturbed_designs,
    run_population,
    stiff_knee_target,
    synthesized_designs,
)
from biped_pin.mechanism.target_gait_csv import winter_target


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
    args = parser.parse_args(argv)
    cases = perturbed_designs(args.perturbed, args.seed)
    settings = MainJobSettings(max_iter=args.max_iter)
    step = None if args.unconstrained_synthesis else settings.walking_rate / settings.steps_per_s
    targets = [winter_target(), paper_motion_target(), stiff_knee_target()]
    cases += synthesized_designs(targets, args.seed, step_length=step)

    def show(o) -> None:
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
