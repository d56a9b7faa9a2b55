"""``biped-pin robustness``: the robustness certificate of a stable gait (a table, robustness.json, the basin
figure)."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from biped_pin import paper, ranges
from biped_pin.app.cli._args import AddFn, in_range, json_dump, json_file, load_design_or_paper, load_gait_for, log

if TYPE_CHECKING:  # annotations only: the command line imports the library when a command runs
    from biped_pin.mechanism.design import BipedDesign
    from biped_pin.stability.robustness import RobustnessSettings
    from biped_pin.walking.gait import Gait

#: Files ``biped-pin robustness --out DIR`` writes.
ROBUSTNESS_FILES = (("robustness.json", "robustness"), ("basin.png", "figure"))


def _num(value: float | None, spec: str = ".4g") -> str:
    if value is None or not math.isfinite(value):
        return "inf" if value == math.inf else "n/a"
    return f"{value:{spec}}"


def _print_report(report: dict[str, Any]) -> None:
    """The certificate as a readable table (the JSON has every field)."""
    print(f"robustness of {report['name']}")
    print(f"accuracy: {report['accuracy']}")
    f = report["floquet"]
    multipliers = ", ".join(f"{re:.6g}{im:+.3g}j" if im else f"{re:.6g}" for re, im in f["exact"])
    print(f"Floquet multipliers (exact Jacobian): {multipliers}")
    print(f"  vs central differences (step {f['central_step']:g}): max |difference| {f['eigenvalue_difference']:.2g}")
    print(f"survival: {report['survival']['definition']}")
    rows = [
        (m["kind"], m["quantity"], _num(m["limit"]), _num(m["beyond"]), m["failure"] or "survives the range")
        for m in report["survival"]["margins"]
    ]
    widths = [max(len(r[k]) for r in rows + [("kind", "quantity", "limit", "fails at", "")]) for k in range(4)]
    print(
        "  "
        + "  ".join(h.ljust(w) for h, w in zip(("kind", "quantity", "limit", "fails at"), widths, strict=True))
        + "  what fails"
    )
    for r in rows:
        print("  " + "  ".join(v.ljust(w) for v, w in zip(r[:4], widths, strict=True)) + f"  {r[4]}")
    for g in report["gait_sensitivity"]:
        parts = ", ".join(f"{name} {_num(v)}" for name, v in zip(g["indicators"], g["per_indicator"], strict=True))
        print(f"gait sensitivity norm, {g['disturbance']} [per {g['unit']}]: {_num(g['norm'])} ({parts})")
    fp = report["first_passage"]
    print(f"mean first-passage time on random floors ({fp['estimator']}):")
    for row in fp["rows"]:
        print(
            f"  sigma {row['sigma'] * 1e3:.3g} mm: MFPT {_num(row['mfpt'])} steps "
            f"[{_num(row['mfpt_low'])}, {_num(row['mfpt_high'])}], {row['failures']} of {row['walks']} walks fell"
        )
    crossing = fp["sigma_at_level"]
    where = "n/a" if crossing["sigma"] is None else f"~{crossing['sigma'] * 1e3:.3g} mm"
    print(f"  sigma at MFPT {crossing['level']:g} steps: {where} ({crossing['note']})")
    b = report["basin"]
    print(
        f"basin slice: {b['fraction_converged']:.1%} of the box converges "
        f"(theta_dot +-{b['theta_rate_deviation'][-1]:g} rad/s, crank rate +-{b['crank_rate_deviation'][-1]:g} rad/s)"
    )
    print("time: " + ", ".join(f"{k} {v:.2f} s" for k, v in report["seconds"].items()))


def _cmd_robustness(args: argparse.Namespace) -> int:
    from biped_pin.stability.robustness import RobustnessSettings

    design = load_design_or_paper(args.design)
    gait = load_gait_for(args.gait, design, args.design)
    out = Path(args.out) if args.out else None
    settings = RobustnessSettings(mu=args.mu)
    if out is None:
        return _run(design, gait, settings, args, None)
    from biped_pin.output import StagedDirectory

    with StagedDirectory(out, force=args.force, expect=ROBUSTNESS_FILES) as stage:
        code = _run(design, gait, settings, args, stage.path)
    for name, _ in ROBUSTNESS_FILES:
        log.info("%s", out / name)
    return code


def _run(
    design: BipedDesign, gait: Gait, settings: RobustnessSettings, args: argparse.Namespace, folder: Path | None
) -> int:
    from biped_pin.stability.robustness import robustness_certificate, robustness_report

    log.info("robustness of gait %s on design %s: margins, GSN, MFPT, basin", gait.name, design.name)
    start = time.perf_counter()
    cert = robustness_certificate(design, gait, settings)
    log.info("certificate done in %.1f s", time.perf_counter() - start)
    report = robustness_report(cert)
    if folder is not None:
        from biped_pin.app.robustness_figure import plot_basin
        from biped_pin.output import write_text_atomic

        write_text_atomic(folder / "robustness.json", json_file(report, "robustness"))
        plot_basin(cert.basin, folder / "basin.png", title=cert.name)
    if args.json:
        sys.stdout.write(json_dump(report))
    else:
        _print_report(report)
    return 0


def register(sub: object, add: AddFn) -> None:
    """Adds ``robustness`` to the ``biped-pin`` parser."""
    del sub
    p = add(
        "robustness",
        _cmd_robustness,
        "robustness certificate of a stable gait: Floquet accuracy, survivable disturbances, gait sensitivity "
        "norm, mean first-passage time on random floors, basin slice",
        "biped-pin robustness --out robust/",
    )
    p.add_argument("--design", help="design TOML (default: the paper's example)")
    p.add_argument("--gait", help="gait TOML (default: the package's paper_gait.toml)")
    p.add_argument("--out", help="output folder for robustness.json and basin.png (written completely or not at all)")
    p.add_argument(
        "--mu",
        type=in_range(ranges.FRICTION),
        default=paper.FRICTION_COEFFICIENT,
        help="friction coefficient of the floor",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--force", action="store_true", help="replace files biped_pin did not write")
