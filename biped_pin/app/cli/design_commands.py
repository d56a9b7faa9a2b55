"""``biped-pin export`` and ``biped-pin synth``: model files and kinematic synthesis.

Handlers import the library inside the function, so that ``biped-pin --help`` and argument
errors stay fast (Pinocchio and SciPy load only for the command that runs).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from biped_pin import ranges
from biped_pin.app.cli._args import (
    AddFn,
    in_range,
    json_file,
    load_design_or_paper,
    log,
    model_file_kinds,
)


def _cmd_export(args: argparse.Namespace) -> int:
    from biped_pin.model.mjcf import write_mjcf
    from biped_pin.model.urdf import write_model_files
    from biped_pin.output import StagedDirectory

    design = load_design_or_paper(args.design)
    out = Path(args.out)
    with StagedDirectory(out, force=args.force, expect=model_file_kinds(design.name)) as stage:  # all or none
        written = list(write_model_files(design, stage.path).values())
        written.append(write_mjcf(design, stage.path / f"{design.name}.xml"))
    for path in written:
        print(out / path.name)
    return 0


def _synthesis_outputs(args: argparse.Namespace, out_dir: Path) -> dict[str, Path]:
    """Runs synthesis and writes design.toml, synthesis.json and fig3_synthesis.png into out_dir."""
    from biped_pin.io.design_toml import save_design
    from biped_pin.mechanism.design import BipedDesign, paper_masses
    from biped_pin.mechanism.synthesis import synthesize
    from biped_pin.mechanism.synthesis_objectives import SynthesisSettings
    from biped_pin.mechanism.target_gait import load_target_csv, winter_target
    from biped_pin.output import write_text_atomic

    target = winter_target() if args.target is None else load_target_csv(args.target)
    log.info("synthesising a leg for target %s (window: %s)", target.source, args.window)
    start = time.perf_counter()
    make = SynthesisSettings.fast if args.fast else SynthesisSettings
    result = synthesize(target, make(seed=args.seed, window=args.window))
    log.info(
        "synthesis done in %.1f s: femur RMS %.2f deg (max %.2f), tibia RMS %.2f deg (max %.2f)",
        time.perf_counter() - start,
        result.femur_rms_deg,
        result.femur_max_deg,
        result.tibia_rms_deg,
        result.tibia_max_deg,
    )
    design = BipedDesign(geometry=result.geometry, masses=paper_masses(), name="synthesized")
    paths = {
        "design": save_design(design, out_dir / "design.toml", force=args.force),
        "summary": write_text_atomic(
            out_dir / "synthesis.json", json_file(result.summary(), "synthesis"), force=args.force
        ),
    }
    paths["figure"] = result.plot(out_dir / "fig3_synthesis.png")
    return paths


def _cmd_synth(args: argparse.Namespace) -> int:
    from biped_pin.output import StagedDirectory

    expect = [("design.toml", "design"), ("synthesis.json", "synthesis"), ("fig3_synthesis.png", "figure")]
    with StagedDirectory(Path(args.out), force=args.force, expect=expect) as stage:
        staged = _synthesis_outputs(args, stage.path)
    for path in staged.values():
        print(Path(args.out) / path.name)
    return 0


def register(sub: object, add: AddFn) -> None:
    """Adds ``export``, ``synth`` to the ``biped-pin`` parser (``add(name, func, help, example)``)."""
    del sub
    _add_export(add)
    _add_synth(add)


def _add_export(add: AddFn) -> None:
    p = add(
        "export",
        _cmd_export,
        "write the biped and leg URDFs, the loop-closure sidecar and an MJCF for MuJoCo",
        "biped-pin export --out model/ --design my_biped.toml",
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--design", help="design TOML (default: the paper's example)")
    p.add_argument("--force", action="store_true", help="replace files biped_pin did not write")


def _add_synth(add: AddFn) -> None:
    p = add(
        "synth",
        _cmd_synth,
        "fit a leg linkage to a target gait (four-bar femur, then the tibia loop)",
        "biped-pin synth --target my_gait.csv --out synth/",
    )
    p.add_argument("--target", help="target gait CSV (default: Winter 2009 human stride)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--seed", type=in_range(ranges.SEED), default=0, help="random seed of the global search")
    p.add_argument(
        "--window",
        choices=("stride", "stance"),
        default="stride",
        help="fit the whole stride (stance + swing, default) or the stance step only (paper eq. 15)",
    )
    p.add_argument("--fast", action="store_true", help="cheaper global search (a preview)")
    p.add_argument("--force", action="store_true", help="replace files biped_pin did not write")
