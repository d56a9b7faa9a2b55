"""``biped-pin optimize`` and ``biped-pin reproduce``: the gait optimisation and the main job.

Handlers import the library inside the function, so that ``biped-pin --help`` and argument
errors stay fast (Pinocchio and SciPy load only for the command that runs).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from biped_pin import paper, ranges
from biped_pin.app.cli._args import (
    AddFn,
    in_range,
    json_file,
    load_design_or_paper,
    log,
    model_file_kinds,
    number_list,
)

if TYPE_CHECKING:  # annotations only: the command line imports the library when a command runs
    from biped_pin.app.main_job import MainJobSettings
    from biped_pin.app.main_robust import RobustGaits
    from biped_pin.mechanism.design import BipedDesign
    from biped_pin.optimization.problem import GaitPoint

#: Files of ``biped-pin reproduce`` outside ``urdf/`` and their kinds (checked before the main job).
REPRODUCE_FILES = (
    ("design.toml", "design"),
    ("gait.toml", "gait"),
    ("animation.html", "animation"),
    ("results.json", "results"),
    ("report.md", "report"),
    ("report.html", "report-html"),
    *(
        (f"fig{k}_{name}.png", "figure")
        for k, name in ((3, "synthesis"), (4, "joint_angles"), (5, "torque_power"), (6, "grf"))
    ),
    *((f"fig_{name}.png", "figure") for name in ("speed_band", "motor", "mass_map")),
    ("design_robust.toml", "design"),
    ("gait_robust.toml", "gait"),
    *((f"fig_basin_{label}.png", "figure") for label in ("nominal", "robust")),
)


def _composition_summary(design: BipedDesign, step_length: float) -> dict[str, Any]:
    from biped_pin.mechanism.assembly import check_assembly
    from biped_pin.mechanism.composition import design_double_support, swing_clearance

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


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from biped_pin.app.figures import plot_ground_reaction, plot_joint_trajectories, plot_torque_power
    from biped_pin.app.main_job import MainJobSettings, run_main_job
    from biped_pin.app.report import report_html, report_markdown
    from biped_pin.app.study_figures import write_study_figures
    from biped_pin.app.viewer import write_static_html
    from biped_pin.io.design_toml import design_hash, save_design
    from biped_pin.io.gait_toml import save_gait
    from biped_pin.mechanism.target_gait_csv import load_target_csv, winter_target
    from biped_pin.model.mjcf import write_mjcf
    from biped_pin.model.urdf import write_model_files
    from biped_pin.output import StagedDirectory, generator_version, stamp, write_text_atomic

    design = load_design_or_paper(args.design)
    target = winter_target() if args.target is None else load_target_csv(args.target)
    settings = MainJobSettings(
        walking_rate=args.rate,
        steps_per_s=args.steps_per_s,
        mu=args.mu,
        max_power=args.max_power,
        friction_margin=args.friction_margin,
        speed_bounds=tuple(args.speed_bounds),
        free_speed_bounds=tuple(args.free_speed_bounds),
        rotor_inertias=tuple(args.rotor_inertias),
        motor_mass=args.motor_mass,
        max_iter=args.max_iter,
        study_workers=args.study_workers,
        robustness=not args.no_robustness,
        envelope=not args.no_envelope,
    )
    out = Path(args.out)
    started = time.perf_counter()
    expect = [*REPRODUCE_FILES, *model_file_kinds(design.name, "urdf")]  # optimisation keeps the name
    with StagedDirectory(out, force=args.force, expect=expect) as stage:  # checked before the job
        composition = _composition_summary(design, settings.walking_rate / settings.steps_per_s)
        job = run_main_job(
            design,
            target,
            settings,
            progress=lambda msg: log.info("[%5.0f s] %s", time.perf_counter() - started, msg),
            studies=not args.no_studies,
        )
        optimized = job.optimized_design
        results = job.results()
        results["composition"] = composition
        results["wall_time_s"] = time.perf_counter() - started
        save_design(optimized, stage.path / "design.toml")
        write_model_files(optimized, stage.path / "urdf")
        write_mjcf(optimized, stage.path / "urdf" / f"{optimized.name}.xml")
        if job.optimization.gait is not None:
            save_gait(replace(job.optimization.gait, design_hash=design_hash(optimized)), stage.path / "gait.toml")
        job.synthesis_check.plot(stage.path / "fig3_synthesis.png")
        walk = job.verification.walk
        plot_joint_trajectories(walk, stage.path / "fig4_joint_angles.png")
        plot_torque_power(walk, stage.path / "fig5_torque_power.png")
        plot_ground_reaction(walk, settings.mu, stage.path / "fig6_grf.png")
        write_study_figures(results, stage.path)
        _write_robust_gaits(job.robustness, stage.path)
        write_static_html(optimized, walk, stage.path / "animation.html")
        write_text_atomic(stage.path / "results.json", json_file(results, "results"))
        note = f"biped_pin {generator_version()} reproduce"
        write_text_atomic(stage.path / "report.md", stamp(report_markdown(results), "<!--", note, "-->", kind="report"))
        html = report_html(results, stage.path)
        write_text_atomic(stage.path / "report.html", stamp(html, "<!--", note, "-->", kind="report-html"))
    log.info("main job done in %.0f s: verdict %s", time.perf_counter() - started, results["verdict"])
    print(out / "report.html")
    if results["verdict"] != "stable":
        check = job.verification
        why = check.fixed_point_error or f"verification walk: {check.walk.reason.value}"
        print(
            f"biped-pin reproduce: the gait found is not certified ({results['verdict']}): {why}; "
            f"the report in {out} has the details (try more --max-iter, or another request)",
            file=sys.stderr,
        )
        return 1
    return 0


def _write_robust_gaits(robust: RobustGaits | None, folder: Path) -> None:
    """The robust gait's design and gait files and the basin figure of each gait (nothing without them)."""
    from biped_pin.app.robustness_figure import plot_basin
    from biped_pin.io.design_toml import design_hash, save_design
    from biped_pin.io.gait_toml import save_gait

    if robust is None:
        return
    for row in (robust.nominal, robust.robust):
        if row is not None and row.certificate is not None:
            same = robust.robust_is_nominal and row.label == "robust"
            title = f"{row.label} gait" + (" (the nominal gait: margins inactive)" if same else "")
            plot_basin(row.certificate.basin, folder / f"fig_basin_{row.label}.png", title=title)
    if robust.robust is not None and robust.robust.optimization.gait is not None:
        design = robust.robust.optimization.design()
        save_design(design, folder / "design_robust.toml")
        gait = replace(robust.robust.optimization.gait, name="robust", design_hash=design_hash(design))
        save_gait(gait, folder / "gait_robust.toml")


def _envelope_start(path: str, design: BipedDesign, settings: MainJobSettings) -> GaitPoint | None:
    """The start of ``--envelope CSV``: the gait of the envelope's nearest certified point; a request
    outside the envelope is refused before any work, naming the nearest boundary point and its limit."""
    from biped_pin.app.envelope_outputs import envelope_from_csv
    from biped_pin.app.main_job import gait_problem
    from biped_pin.errors import NoFeasibleGaitError
    from biped_pin.optimization.envelope_request import outside_message

    problem = gait_problem(design, settings)
    envelope = envelope_from_csv(path, problem)
    if not envelope.contains(problem.walking_rate, problem.steps_per_s):
        raise NoFeasibleGaitError(outside_message(envelope, problem))
    log.info("starting from the gait of %s's nearest certified point", path)
    return envelope.start_for(problem)


def _cmd_optimize(args: argparse.Namespace) -> int:
    from biped_pin.app.main_job import MainJobSettings, solve_gait
    from biped_pin.io.design_toml import design_hash, save_design
    from biped_pin.io.gait_toml import save_gait
    from biped_pin.optimization.verify import verify
    from biped_pin.output import StagedDirectory, write_text_atomic

    design = load_design_or_paper(args.design)
    settings = MainJobSettings(
        walking_rate=args.rate,
        steps_per_s=args.steps_per_s,
        mu=args.mu,
        max_power=args.max_power,
        friction_margin=args.friction_margin,
        degree=args.degree,
        max_iter=args.max_iter,
    )
    log.info(
        "optimising the gait of %s: %.3g m/s at %.3g steps/s, mu %.3g (min of the integral of u^4)",
        design.name,
        args.rate,
        args.steps_per_s,
        args.mu,
    )

    def progress(k: int, info: dict[str, Any]) -> None:
        log.info(
            "  iteration %d: cost %.5g, max violation %.3g, %d evaluations, %.0f s",
            k,
            info["cost"],
            info["max_violation"],
            info["evaluations"],
            info["elapsed_s"],
        )

    x0 = _envelope_start(args.envelope, design, settings) if args.envelope else None
    out = Path(args.out)
    expect = [("design.toml", "design"), ("gait.toml", "gait"), ("optimization.json", "optimization")]
    with StagedDirectory(out, force=args.force, expect=expect) as stage:  # checked before the optimisation
        result = solve_gait(design, settings, progress=progress, starts=args.starts, seed=args.seed, x0=x0)
        point = result.point.as_dict()
        log.info("optimum found in %.0f s; verifying on the full-order closed loop", result.wall_time)
        check = verify(result, steps=3)
        fp = check.fixed_point
        summary: dict[str, Any] = {
            "design": design.name,
            "request": {
                "walking_rate_mps": args.rate,
                "steps_per_s": args.steps_per_s,
                "mu": args.mu,
                "max_power_W": args.max_power,
                "degree": args.degree,
            },
            "optimum": point,
            "optimization": result.summary(),
            "verification": {
                "walked_steps": len(check.walk.steps),
                "walk_reason": check.walk.reason.name,
                "fixed_point_residual": None if fp is None else fp.residual,
                "eigenvalues": None if fp is None else fp.eigenvalue_pairs(),
                "verdict": check.verdict,
                "orbit_failure": check.orbit_failure,
                "fixed_point_error": check.fixed_point_error,
                "delta_zero_sq": check.zero_dynamics.delta_zero_sq,
                "zeta2_star": check.zero_dynamics.zeta2_star,
                "shooting_offset": check.shooting_offset,
            },
        }
        save_design(result.design(), stage.path / "design.toml")
        if result.gait is not None:
            save_gait(replace(result.gait, design_hash=design_hash(result.design())), stage.path / "gait.toml")
        write_text_atomic(stage.path / "optimization.json", json_file(summary, "optimization"))
    for name in ("design.toml", "gait.toml", "optimization.json"):
        if (out / name).exists():
            print(out / name)
    return 0 if summary["verification"]["verdict"] == "stable" else 1


def register(sub: object, add: AddFn) -> None:
    """Adds ``optimize``, ``reproduce`` to the ``biped-pin`` parser (``add(name, func, help, example)``)."""
    del sub
    _add_optimize(add)
    _add_reproduce(add)


def _gait_request_arguments(p: argparse.ArgumentParser) -> None:
    """EQ1 (walking rate, step rate; the paper's by default), IN1 (mu) and IN2 (peak power) of eq. (18)."""
    ref = paper.REFERENCE
    p.add_argument(
        "--rate", type=in_range(ranges.SPEED), default=ref["walking_rate_mps"], help="EQ1 walking rate [m/s]"
    )
    p.add_argument(
        "--steps-per-s", type=in_range(ranges.STEP_RATE), default=ref["steps_per_s"], help="EQ1 step rate [1/s]"
    )
    p.add_argument(
        "--mu", type=in_range(ranges.FRICTION), default=paper.FRICTION_COEFFICIENT, help="IN1 friction coefficient"
    )
    p.add_argument(
        "--max-power", type=in_range(ranges.POWER), default=None, help="IN2 peak mechanical power [W] (default: off)"
    )
    p.add_argument(
        "--friction-margin",
        type=in_range(ranges.FRICTION_MARGIN),
        default=0.0,
        help="keep the gait's |F_T/F_N| below mu minus this (default 0: on the cone allowed)",
    )


def _add_optimize(add: AddFn) -> None:
    p = add(
        "optimize",
        _cmd_optimize,
        "optimise the gait (min of the integral of u^4, eq. 18) and verify it on the full-order closed loop",
        "biped-pin optimize --out opt/ --rate 0.49 --steps-per-s 2",
    )
    p.add_argument("--out", required=True, help="output folder (design.toml, gait.toml, optimization.json)")
    p.add_argument("--design", help="design TOML (default: the paper's example)")
    _gait_request_arguments(p)
    p.add_argument("--degree", type=in_range(ranges.DEGREE), default=4, help="Bezier degree of h_d")
    p.add_argument("--max-iter", type=in_range(ranges.ITERATIONS), default=40, help="SLSQP iterations per start")
    p.add_argument("--starts", type=in_range(ranges.STARTS), default=1, help="number of (seeded) starts")
    p.add_argument("--seed", type=in_range(ranges.SEED), default=0, help="seed of the extra starts")
    p.add_argument(
        "--envelope", help="envelope.csv of this design (biped-pin envelope): start from its gait, refuse outside it"
    )
    p.add_argument("--force", action="store_true", help="replace files biped_pin did not write")


#: Study processes of ``reproduce`` (0: in the calling process).
_STUDY_WORKERS = ranges.Range(0, 4096, "", "study worker processes", integer=True)


def _add_reproduce(add: AddFn) -> None:
    p = add(
        "reproduce",
        _cmd_reproduce,
        "the main job: synthesis check, gait optimisation, full-order certificate, studies and report",
        "biped-pin reproduce --out results/",
    )
    p.add_argument("--out", required=True, help="output folder (written completely or not at all)")
    p.add_argument("--design", help="design TOML (default: the paper's example)")
    p.add_argument("--target", help="target gait CSV for the synthesis check (default: Winter 2009)")
    _gait_request_arguments(p)
    p.add_argument(
        "--max-iter", type=in_range(ranges.ITERATIONS), default=40, help="SLSQP iterations per start of the gait search"
    )
    p.add_argument("--no-studies", action="store_true", help="skip the studies (speed band, motor, mass map)")
    p.add_argument(
        "--no-robustness",
        action="store_true",
        help="skip the robust gait and the robustness certificates of both gaits",
    )
    p.add_argument("--no-envelope", action="store_true", help="skip the design's walking envelope (reduced settings)")
    p.add_argument(
        "--speed-bounds",
        type=number_list(ranges.SPEED),
        default=(0.30, 0.70),
        help="search bracket LOW,HIGH of the stable speed band, masses fixed [m/s] (default 0.30,0.70)",
    )
    p.add_argument(
        "--free-speed-bounds",
        type=number_list(ranges.SPEED),
        default=(0.20, 0.90),
        help="search bracket LOW,HIGH of the band with the masses re-optimised per speed [m/s] (default 0.20,0.90)",
    )
    p.add_argument(
        "--study-workers",
        type=in_range(_STUDY_WORKERS),
        default=None,
        help="processes of the studies (default: all cores; 0: in the calling process)",
    )
    p.add_argument(
        "--rotor-inertias",
        type=number_list(ranges.ROTOR_INERTIA),
        default=(0.0, 0.002, 0.01),
        help="reflected rotor inertias of the motor study [kg m^2], comma-separated",
    )
    p.add_argument(
        "--motor-mass",
        type=in_range(ranges.MOTOR_MASS),
        default=0.3,
        help="motor + gearhead mass of the motor study [kg]",
    )
    p.add_argument("--force", action="store_true", help="replace files biped_pin did not write")
