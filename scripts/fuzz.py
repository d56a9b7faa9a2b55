#!/usr/bin/env python3
"""Runs the fuzz cases of ``tests/fuzz_cases.py`` at scale (>= 10,000 cases) and prints the counts.

    python scripts/fuzz.py                  # the README's run (13,200 cases, about 10 minutes)
    python scripts/fuzz.py --scale 0.1      # a tenth of each family
    python scripts/fuzz.py --seed 7         # another random sample (default: seed 0)
    python scripts/fuzz.py --family "sweep spec"   # one family

Each case ends as ``valid`` (accepted, result checked), ``named error`` (a BipedPinError naming
the field, file or option; for the CLI also ``usage error``, exit 2) or ``anything else``: a
different exception, a NaN, a traceback, a bad exit code or output left behind. The script
exits with 1 when ``anything else`` is not 0 and prints the first such case.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import traceback
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

import fuzz_cases as cases  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import seed as hypothesis_seed  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

#: family -> examples at scale 1 (13,200 in all).
COUNTS = {"design": 1200, "gait": 1000, "file": 6000, "cli": 2000, "sweep spec": 3000}


def _run(family: str, examples: int, seed: int, failures: list[str]) -> None:
    def record(check, *args) -> None:
        try:
            check(*args)
        except Exception:  # noqa: BLE001 - every other outcome is counted, with the first trace kept
            cases.OUTCOMES.setdefault(family if family != "file" else f"{args[0]} file", cases.Counter())[
                "anything else"
            ] += 1
            if not failures:
                failures.append(f"{family} {args!r}\n{traceback.format_exc()}")

    strategies = {
        "design": st.tuples(
            cases.design_dicts(),
            st.floats(-3.0, 3.0),
            st.floats(-2.2, -1.0),
            st.tuples(st.floats(-8, 8), st.floats(-4, 4)),
        ),
        "gait": cases.gait_dicts(),
        "file": cases.mutations(),
        "cli": cases.argvs(),
        "sweep spec": cases.spec_texts(),
    }
    checks = {
        "design": lambda c: record(cases.check_design_pipeline, *c),
        "gait": lambda c: record(cases.check_gait, c),
        "file": lambda c: record(cases.check_file, *c),
        "cli": lambda c: record(cases.check_cli, c[0], c[1]),
        "sweep spec": lambda c: record(cases.check_spec, c),
    }

    @hypothesis_seed(seed)
    @settings(max_examples=examples, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    @given(strategies[family])
    def run(case) -> None:
        checks[family](case)

    run()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", type=float, default=1.0, help="multiplies every family's count (default 1)")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the sample (default 0)")
    parser.add_argument("--json", action="store_true", help="print the counts as JSON")
    parser.add_argument("--family", choices=sorted(COUNTS), action="append", help="only this family (repeatable)")
    args = parser.parse_args(argv)
    failures: list[str] = []
    started = time.perf_counter()
    for family, count in COUNTS.items():
        if args.family and family not in args.family:
            continue
        t0 = time.perf_counter()
        _run(family, max(1, round(count * args.scale)), args.seed, failures)
        print(f"{family}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    table = {family: dict(sorted(c.items())) for family, c in sorted(cases.OUTCOMES.items())}
    total = sum(sum(c.values()) for c in cases.OUTCOMES.values())
    other = sum(c.get("anything else", 0) for c in cases.OUTCOMES.values())
    summary = {"cases": total, "anything_else": other, "wall_time_s": round(time.perf_counter() - started), **table}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{total} cases in {summary['wall_time_s']} s; anything else: {other}")
        for family, counts in table.items():
            print(f"  {family:12s} " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    if failures:
        print(failures[0], file=sys.stderr)
    return 0 if other == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
