"""``biped-pin export`` and ``biped-pin synth``: model files and kinematic synthesis.

Handlers import the library inside the function, so that ``biped-pin --help`` and argument
errors stay fast (Pinocchio and SciPy load only for the command that runs).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from biped_pin import ranges
from biped_pin.app.cli._args import (
    PAPER_STEP_LENGTH,
    AddFn,
    in_range,
    json_file,
    load_design_or_paper,
    log,
    model_file_kinds,
)


def _cmd_export(args: argparse.Namespace) -> int:
    from biped_pin.model.mjcf import WalkingContact, write_mjcf
    from biped_pin.model.urdf import write_model_files
    from biped_pin.output import StagedDirectory

    design = load_design_or_paper(args.design)
    out = Path(args.out)
    expect = model_file_kinds(design.name) + ([(f"{design.name}_walking.xml", "mjcf")] if args.walking else [])
    with StagedDirectory(out, force=args.force, expect=expect) as stage:  # all or none
        written = list(write_model_files(design, stage.path).values())
        written.append(write_mjcf(design, stage.path / f"{design.name}.xml"))
        if args.walking:
            written.append(write_mjcf(design, stage.path / f"{design.name}_walking.xml", walking=WalkingContact()))
    for path in written:
        print(out / path.name)
    return 0


def _synthesis_outputs(args: argparse.Namespace, out_dir: Path) -> dict[str, Path]:
    """Runs synthesis and writes design.toml, synthesis.json and fig3_synthesis.png into out_dir."""
    from biped_pin.errors import SynthesisError
    from biped_pin.io.design_toml import save_design
    from biped_pin.mechanism.design import BipedDesign, paper_geometry, paper_masses
    from biped_pin.mechanism.synthesis import synthesize
    from biped_pin.mechanism.synthesis_objectives import SynthesisSettings
    from biped_pin.mechanism.synthesis_walker import WalkerConstraints
    from biped_pin.mechanism.synthesis_walker_checks import exact_requirements
    from biped_pin.mechanism.target_gait_csv import load_target_csv, winter_target
    from biped_pin.mechanism.walker_requirements import (
        MAX_BODY_PITCH,
        length_scaled_masses,
        requirements_summary,
        walker_requirements,
    )
    from biped_pin.output import write_text_atomic

    target = winter_target() if args.target is None else load_target_csv(args.target)
    log.info("synthesising a leg for target %s (window: %s)", target.source, args.window)
    start = time.perf_counter()
    make = SynthesisSettings.fast if args.fast else SynthesisSettings
    pitch = None if args.max_body_pitch_deg is None else math.radians(args.max_body_pitch_deg)
    walker = None
    if args.require_walker:  # the requirements are constraints of the fit; else only reported
        walker = WalkerConstraints(step_length=args.step_length, max_body_pitch=pitch or MAX_BODY_PITCH)
    settings = make(
        seed=args.seed,
        window=args.window,
        body_pitch_bounds=None if pitch is None else (-pitch, pitch),
        walker=walker,
    )
    result = synthesize(target, settings)
    log.info(
        "synthesis done in %.1f s: femur RMS %.2f deg (max %.2f), tibia RMS %.2f deg (max %.2f)",
        time.perf_counter() - start,
        result.femur_rms_deg,
        result.femur_max_deg,
        result.tibia_rms_deg,
        result.tibia_max_deg,
    )
    worst = max(("femur", result.femur_rms_deg), ("tibia", result.tibia_rms_deg), key=lambda t: t[1])
    if worst[1] > args.max_rms_deg:
        raise SynthesisError(
            f"no buildable linkage follows this stride: the best fit's {worst[0]} RMS error is {worst[1]:.3g} deg "
            f"> the limit {args.max_rms_deg:g} deg (--max-rms-deg); check the target's angles (absolute, degrees) "
            "or accept a looser fit with a larger --max-rms-deg"
        )
    masses = length_scaled_masses(result.geometry, paper_geometry(), paper_masses())
    design = BipedDesign(geometry=result.geometry, masses=masses, name="synthesized")
    if walker is not None:
        requirements = exact_requirements(result.geometry, settings)  # synthesize has checked they hold
    else:
        requirements = walker_requirements(result.geometry, args.step_length)
    for r in requirements:
        value = "none" if r.value is None else f"{r.value:.4g}"
        margin = "" if r.margin is None else f", margin {r.margin:+.3g}"
        log.info(
            "  %-24s %s (limit %.4g%s): %s, %s", r.name, value, r.limit, margin, "ok" if r.holds else "FAILS", r.note
        )
    summary = {
        **result.summary(),
        "masses_rule": "each link keeps the paper design's mass per unit length (uniform rods); body mass kept",
        "masses_kg": {
            k: getattr(masses, k)
            for k in ("body", "crank", "crank_arm", "crank_web", "femur_coupler", "femur", "tibia_coupler", "tibia")
        },
        "walker_requirements": {
            "step_length_m": args.step_length,
            "constrained_fit": walker is not None,
            **requirements_summary(requirements),
        },
    }
    paths = {
        "design": save_design(design, out_dir / "design.toml", force=args.force),
        "summary": write_text_atomic(out_dir / "synthesis.json", json_file(summary, "synthesis"), force=args.force),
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
    p.add_argument(
        "--walking",
        action="store_true",
        help="also write NAME_walking.xml: the MJCF for walking (point feet, plastic contact, implicitfast)",
    )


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
    p.add_argument(
        "--step-length",
        type=in_range(ranges.STEP_LENGTH),
        default=PAPER_STEP_LENGTH,
        help="step length at which the walker requirements are checked [m] (default: the paper's)",
    )
    p.add_argument(
        "--max-rms-deg",
        type=in_range(ranges.FIT_ERROR_DEG),
        default=15.0,
        help="fail (nothing written) when the fit's femur or tibia RMS error exceeds this [deg] (default 15)",
    )
    p.add_argument(
        "--max-body-pitch-deg",
        type=in_range(ranges.BODY_PITCH_DEG),
        help="bound the body's mounting pitch to +-this [deg] (the paper's body is level; default: free)",
    )
    p.add_argument(
        "--require-walker",
        action="store_true",
        help="make the walker requirements constraints of the fit (a level double support at --step-length with "
        "a 2 %% reach margin, swing clearance >= 5 mm, body pitch within --max-body-pitch-deg or 15 deg, transmission "
        "angles >= 20 deg); fails in one line (nothing written) when no buildable leg meets "
        "them. Without it the fit is unconstrained and the requirements are only reported",
    )
    p.add_argument("--force", action="store_true", help="replace files biped_pin did not write")
