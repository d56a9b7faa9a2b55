"""The ``biped-pin`` command line: one subcommand per pipeline stage.

Exit codes: 0 success; 1 a problem with the input or the design (one-line message, no
traceback; ``-v`` shows the traceback); 2 bad command-line usage (argparse).
Handlers parse arguments, call the library and write files; the math lives in the library.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path
from typing import Callable, Sequence

from . import __version__
from .errors import BipedPinError

log = logging.getLogger("biped_pin")

PAPER_STEP_LENGTH = 0.245  # [m]: the paper's 0.49 m/s at 2 steps/s (a reference, used as a default target)


def _load_design(path: str | None):
    from .design import paper_design
    from .design_io import load_design

    return paper_design() if path is None else load_design(path)


def _json_dump(data: object) -> str:
    return json.dumps(data, indent=2, sort_keys=False) + "\n"


def _cmd_export(args: argparse.Namespace) -> int:
    from .urdf import write_model_files

    design = _load_design(args.design)
    written = write_model_files(design, Path(args.out), force=args.force)
    for path in written.values():
        print(path)
    return 0


def _synthesis_outputs(args: argparse.Namespace, out_dir: Path) -> dict[str, Path]:
    """Runs synthesis and writes design.toml, synthesis.json and fig3_synthesis.png into out_dir."""
    from .design import BipedDesign, paper_masses
    from .design_io import save_design
    from .output import write_text_atomic
    from .synthesis import SynthesisSettings, synthesize
    from .target_gait import load_target_csv, winter_target

    target = winter_target() if args.target is None else load_target_csv(args.target)
    log.info("synthesising a leg for target %s (window: %s)", target.source, args.window)
    start = time.perf_counter()
    make = SynthesisSettings.fast if args.fast else SynthesisSettings
    result = synthesize(target, make(seed=args.seed, window=args.window))
    log.info(
        "synthesis done in %.1f s: femur RMS %.2f deg (max %.2f), tibia RMS %.2f deg (max %.2f)",
        time.perf_counter() - start, result.femur_rms_deg, result.femur_max_deg, result.tibia_rms_deg,
        result.tibia_max_deg,
    )
    design = BipedDesign(geometry=result.geometry, masses=paper_masses(), name="synthesized")
    paths = {
        "design": save_design(design, out_dir / "design.toml", force=args.force),
        "summary": write_text_atomic(out_dir / "synthesis.json", _json_dump(result.summary()), force=args.force),
    }
    paths["figure"] = result.plot(out_dir / "fig3_synthesis.png")
    return paths


def _cmd_synth(args: argparse.Namespace) -> int:
    from .output import StagedDirectory

    with StagedDirectory(Path(args.out), force=args.force) as stage:
        staged = _synthesis_outputs(args, stage.path)
    for path in staged.values():
        print(Path(args.out) / path.name)
    return 0


def _composition_summary(design, step_length: float) -> dict:
    from .composition import design_double_support, swing_clearance
    from .kinematics import check_assembly

    report = check_assembly(design.geometry)
    support = design_double_support(design.geometry, step_length)
    clearance = swing_clearance(design.geometry, support)
    return {
        "grashof_class": report.grashof.value,
        "max_loop_closure_residual_m": report.max_closure_residual,
        "min_transmission_sin_femur": report.min_transmission_sin_femur,
        "min_transmission_sin_tibia": report.min_transmission_sin_tibia,
        "total_mass_kg": design.total_mass(),
        "step_length_m": support.step_length,
        "crank_angle_minus_rad": support.crank_angle_minus,
        "crank_angle_plus_rad": support.crank_angle_plus,
        "theta_minus_rad": support.theta_minus,
        "theta_plus_rad": support.theta_plus,
        "body_pitch_rad": support.body_pitch,
        "hip_height_m": support.hip_height,
        "swing_min_clearance_m": clearance.min_interior_height,
        "swing_max_height_m": float(clearance.height.max()),
    }


def _paper_linkage_fit(design, target_path: str | None) -> dict:
    """How well the design's own linkage follows the target with its best crank phase and pitch."""
    from .synthesis import fit_offsets
    from .target_gait import load_target_csv, winter_target

    target = winter_target() if target_path is None else load_target_csv(target_path)
    fit = fit_offsets(design.geometry, target)
    return {
        "femur_rms_deg": fit.femur_rms_deg,
        "femur_max_deg": fit.femur_max_deg,
        "tibia_rms_deg": fit.tibia_rms_deg,
        "tibia_max_deg": fit.tibia_max_deg,
        "crank_phase_rad": fit.phi0,
        "body_pitch_rad": fit.body_pitch0,
    }


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .design_io import save_design
    from .output import StagedDirectory, write_text_atomic
    from .urdf import write_model_files

    design = _load_design(args.design)
    out = Path(args.out)
    with StagedDirectory(out, force=args.force) as stage:
        log.info("[1/3] design %s: assembly check and composition", design.name)
        summary = {"design": design.name, "composition": _composition_summary(design, args.step_length)}
        save_design(design, stage.path / "design.toml")
        log.info("[2/3] URDF + loop closures")
        write_model_files(design, stage.path / "urdf")
        log.info("[3/3] kinematic synthesis against the target gait")
        synth = _synthesis_outputs(
            argparse.Namespace(target=args.target, seed=args.seed, force=True, fast=False, window="stride"),
            stage.path / "synthesis",
        )
        summary["synthesis"] = json.loads(synth["summary"].read_text())
        summary["paper_linkage_vs_target"] = _paper_linkage_fit(design, args.target)
        write_text_atomic(stage.path / "results.json", _json_dump(summary))
    print(out / "results.json")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``biped-pin`` (subcommands along the pipeline)."""
    parser = argparse.ArgumentParser(
        prog="biped-pin",
        description="Design, simulate and certify single-DOF linkage bipeds (Pinocchio-based).",
        epilog="Exit codes: 0 success, 1 invalid input or design (message on stderr), 2 bad usage.",
    )
    parser.add_argument("--version", action="version", version=f"biped-pin {__version__}")
    verbosity = parser.add_mutually_exclusive_group()
    verbosity.add_argument("-v", "--verbose", action="store_true", help="show progress and tracebacks")
    verbosity.add_argument("-q", "--quiet", action="store_true", help="only print errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, func: Callable[[argparse.Namespace], int], help_: str, example: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_, description=f"{help_}\n\nExample:\n  {example}",
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        p.set_defaults(func=func)
        return p

    p = add("export", _cmd_export, "write the biped and leg URDFs and the loop-closure sidecar",
            "biped-pin export --out model/ --design my_biped.toml")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--design", help="design TOML (default: the paper's example)")
    p.add_argument("--force", action="store_true", help="replace files biped_pin did not write")

    p = add("synth", _cmd_synth, "fit a leg linkage to a target gait (four-bar femur, then the tibia loop)",
            "biped-pin synth --target my_gait.csv --out synth/")
    p.add_argument("--target", help="target gait CSV (default: Winter 2009 human stride)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--seed", type=int, default=0, help="random seed of the global search")
    p.add_argument("--window", choices=("stride", "stance"), default="stride",
                   help="fit the whole stride (stance + swing, default) or the stance step only (paper eq. 15)")
    p.add_argument("--fast", action="store_true", help="cheaper global search (a preview)")
    p.add_argument("--force", action="store_true", help="replace files biped_pin did not write")

    p = add("reproduce", _cmd_reproduce, "run the pipeline on a design (default: the paper's biped)",
            "biped-pin reproduce --out results/")
    p.add_argument("--out", required=True, help="output folder (written completely or not at all)")
    p.add_argument("--design", help="design TOML (default: the paper's example)")
    p.add_argument("--target", help="target gait CSV for the synthesis check (default: Winter 2009)")
    p.add_argument("--step-length", type=float, default=PAPER_STEP_LENGTH, help="step length [m]")
    p.add_argument("--seed", type=int, default=0, help="random seed of the global search")
    p.add_argument("--force", action="store_true", help="replace files biped_pin did not write")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``biped-pin``; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    logging.basicConfig(level=level, format="%(message)s", stream=sys.stderr)
    try:
        return int(args.func(args))
    except BipedPinError as e:
        if args.verbose:
            raise
        print(f"biped-pin {args.command}: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"biped-pin {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
