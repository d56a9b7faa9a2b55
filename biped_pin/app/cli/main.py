"""The ``biped-pin`` command line: one subcommand per pipeline stage.

Exit codes: 0 success; 1 a problem with the input or the design (one-line message, no
traceback; ``-v`` shows the traceback); 2 bad command-line usage (argparse).
Handlers parse arguments, call the library and write files; the math lives in the library.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from biped_pin import __version__
from biped_pin.errors import BipedPinError

log = logging.getLogger("biped_pin")

PAPER_STEP_LENGTH = 0.245  # [m]: the paper's 0.49 m/s at 2 steps/s (a reference, used as a default target)


def _load_design(path: str | None):
    from biped_pin.io.design_toml import load_design
    from biped_pin.mechanism.design import paper_design

    return paper_design() if path is None else load_design(path)


def _json_dump(data: object) -> str:
    return json.dumps(data, indent=2, sort_keys=False) + "\n"


def _cmd_export(args: argparse.Namespace) -> int:
    from biped_pin.model.mjcf import write_mjcf
    from biped_pin.model.urdf import write_model_files
    from biped_pin.output import StagedDirectory

    design = _load_design(args.design)
    out = Path(args.out)
    with StagedDirectory(out, force=args.force) as stage:  # all files or none
        written = list(write_model_files(design, stage.path).values())
        written.append(write_mjcf(design, stage.path / f"{design.name}.xml"))
    for path in written:
        print(out / path.name)
    return 0


def _synthesis_outputs(args: argparse.Namespace, out_dir: Path) -> dict[str, Path]:
    """Runs synthesis and writes design.toml, synthesis.json and fig3_synthesis.png into out_dir."""
    from biped_pin.io.design_toml import save_design
    from biped_pin.mechanism.design import BipedDesign, paper_masses
    from biped_pin.mechanism.synthesis import SynthesisSettings, synthesize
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
        "summary": write_text_atomic(out_dir / "synthesis.json", _json_dump(result.summary()), force=args.force),
    }
    paths["figure"] = result.plot(out_dir / "fig3_synthesis.png")
    return paths


def _cmd_synth(args: argparse.Namespace) -> int:
    from biped_pin.output import StagedDirectory

    with StagedDirectory(Path(args.out), force=args.force) as stage:
        staged = _synthesis_outputs(args, stage.path)
    for path in staged.values():
        print(Path(args.out) / path.name)
    return 0


def _composition_summary(design, step_length: float) -> dict:
    from biped_pin.mechanism.composition import design_double_support, swing_clearance
    from biped_pin.mechanism.kinematics import check_assembly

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
    from biped_pin.app.viewer import write_static_html
    from biped_pin.io.design_toml import save_design
    from biped_pin.mechanism.target_gait import load_target_csv, winter_target
    from biped_pin.model.mjcf import write_mjcf
    from biped_pin.model.urdf import write_model_files
    from biped_pin.output import StagedDirectory, write_text_atomic
    from biped_pin.walking.gait import save_gait

    design = _load_design(args.design)
    target = winter_target() if args.target is None else load_target_csv(args.target)
    settings = MainJobSettings(
        walking_rate=args.rate,
        steps_per_s=args.steps_per_s,
        mu=args.mu,
        max_power=args.max_power,
        speed_study=tuple(args.speeds),
        rotor_inertias=tuple(args.rotor_inertias),
        motor_mass=args.motor_mass,
    )
    out = Path(args.out)
    started = time.perf_counter()
    with StagedDirectory(out, force=args.force) as stage:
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
            save_gait(job.optimization.gait, stage.path / "gait.toml")
        job.synthesis_check.plot(stage.path / "fig3_synthesis.png")
        walk = job.verification.walk
        plot_joint_trajectories(walk, stage.path / "fig4_joint_angles.png")
        plot_torque_power(walk, stage.path / "fig5_torque_power.png")
        plot_ground_reaction(walk, settings.mu, stage.path / "fig6_grf.png")
        write_static_html(optimized, walk, stage.path / "animation.html")
        write_text_atomic(stage.path / "results.json", _json_dump(_jsonable(results)))
        write_text_atomic(stage.path / "report.md", report_markdown(results))
        write_text_atomic(stage.path / "report.html", report_html(results, stage.path))
    log.info("main job done in %.0f s: verdict %s", time.perf_counter() - started, results["verdict"])
    print(out / "report.html")
    return 0


def _cmd_optimize(args: argparse.Namespace) -> int:
    from biped_pin.app.main_job import MainJobSettings, solve_gait
    from biped_pin.io.design_toml import save_design
    from biped_pin.optimization.solve import verify
    from biped_pin.output import StagedDirectory, write_text_atomic
    from biped_pin.walking.gait import save_gait

    design = _load_design(args.design)
    settings = MainJobSettings(
        walking_rate=args.rate,
        steps_per_s=args.steps_per_s,
        mu=args.mu,
        max_power=args.max_power,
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

    def progress(k: int, info: dict) -> None:
        log.info(
            "  iteration %d: cost %.5g, max violation %.3g, %d evaluations, %.0f s",
            k,
            info["cost"],
            info["max_violation"],
            info["evaluations"],
            info["elapsed_s"],
        )

    result = solve_gait(design, settings, progress=progress, starts=args.starts, seed=args.seed)
    point = result.point.as_dict()
    log.info("optimum found in %.0f s; verifying on the full-order closed loop", result.wall_time)
    check = verify(result, steps=3)
    fp = check.fixed_point
    summary = {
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
            "verdict": "no fixed point" if fp is None else fp.verdict,
            "fixed_point_error": check.fixed_point_error,
            "delta_zero_sq": check.zero_dynamics.delta_zero_sq,
            "zeta2_star": check.zero_dynamics.zeta2_star,
            "shooting_offset": check.shooting_offset,
        },
    }
    out = Path(args.out)
    with StagedDirectory(out, force=args.force) as stage:
        save_design(result.design(), stage.path / "design.toml")
        if result.gait is not None:
            save_gait(result.gait, stage.path / "gait.toml")
        write_text_atomic(stage.path / "optimization.json", _json_dump(_jsonable(summary)))
    for name in ("design.toml", "gait.toml", "optimization.json"):
        if (out / name).exists():
            print(out / name)
    return 0 if summary["verification"]["verdict"] == "stable" else 1


class ProgressBar:
    """A one-line text progress bar on stderr (only on a terminal, and not with -q)."""

    def __init__(self, label: str, enabled: bool = True, width: int = 30) -> None:
        self.label, self.width = label, width
        self.enabled = enabled and sys.stderr.isatty() and log.isEnabledFor(logging.INFO)

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or total <= 0:
            return
        filled = int(self.width * done / total)
        sys.stderr.write(f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] {done}/{total}")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _finite(text: str) -> float:
    """argparse type: a finite float."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _number_list(text: str) -> tuple[float, ...]:
    """argparse type: comma-separated finite numbers."""
    return tuple(_finite(part) for part in text.split(",") if part.strip())


def _positive(text: str) -> float:
    """argparse type: a positive finite float."""
    value = _finite(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _walker(args: argparse.Namespace):
    from biped_pin.model.walker import paper_walker

    return paper_walker(_load_design(args.design))


def _vector(a) -> list[float]:
    return [float(x) for x in a]


def _cmd_dynamics(args: argparse.Namespace) -> int:
    from biped_pin.dynamics.reduced import ground_reaction, mass_properties, reduced_dynamics

    walker = _walker(args)
    dyn = reduced_dynamics(walker, [args.q_i, args.q_m], [args.qd_i, args.qd_m], args.stance)
    grf = ground_reaction(walker, dyn, 0.0)
    props = mass_properties(walker, dyn.q_full, dyn.v_full)
    out = {
        "stance": dyn.stance,
        "q": _vector(dyn.q),
        "qd": _vector(dyn.qd),
        "D": [_vector(row) for row in dyn.mass_matrix],
        "C_qd": _vector(dyn.coriolis),
        "G": _vector(dyn.gravity),
        "B": _vector(dyn.input_matrix),
        "qdd_zero_input": _vector(dyn.acceleration(0.0)),
        "grf_zero_input_N": {"tangential": grf.tangential, "normal": grf.normal},
        "total_mass_kg": props.total_mass,
        "com_m": _vector(props.com),
        "kinetic_energy_J": props.kinetic_energy,
        "potential_energy_J": props.potential_energy,
    }
    if args.json:
        sys.stdout.write(_json_dump(out))
    else:
        d = dyn.mass_matrix
        print(f"stance {dyn.stance}, q = ({args.q_i:.6g}, {args.q_m:.6g}) rad, ", end="")
        print(f"qd = ({args.qd_i:.6g}, {args.qd_m:.6g}) rad/s")
        print(f"D    = [[{d[0, 0]:.6g}, {d[0, 1]:.6g}], [{d[1, 0]:.6g}, {d[1, 1]:.6g}]]  [kg m^2]")
        print(f"C qd = [{dyn.coriolis[0]:.6g}, {dyn.coriolis[1]:.6g}]  [N m]")
        print(f"G    = [{dyn.gravity[0]:.6g}, {dyn.gravity[1]:.6g}]  [N m]")
        print(f"B    = [{dyn.input_matrix[0]:.6g}, {dyn.input_matrix[1]:.6g}]")
        print(f"GRF (u = 0): F_T = {grf.tangential:.6g} N, F_N = {grf.normal:.6g} N")
        print(f"total mass {props.total_mass:.6g} kg, CoM ({props.com[0]:.6g}, {props.com[1]:.6g}) m")
    return 0


def _cmd_impact(args: argparse.Namespace) -> int:
    from biped_pin.dynamics.impact import angular_momentum_change, impact_map
    from biped_pin.mechanism.composition import design_double_support

    design = _load_design(args.design)
    walker = _walker(args)
    support = design_double_support(design.geometry, args.step_length)
    # Default pre-impact velocity: the straight-line gait (theta+ -> theta-, crank -pi) in one step time.
    qd_i = -math.pi / args.step_time if args.qd_i is None else args.qd_i
    qd_m = (support.theta_minus - support.theta_plus) / args.step_time if args.qd_m is None else args.qd_m
    q = [support.crank_angle_minus, support.theta_minus]
    r = impact_map(walker, q, [qd_i, qd_m], "right", mu=args.mu, method=args.method)
    out = {
        "stance_before": r.stance_before,
        "stance_after": r.stance_after,
        "q_before": _vector(r.q_before),
        "qd_before": _vector(r.qd_before),
        "q_after": _vector(r.q_after),
        "qd_after": _vector(r.qd_after),
        "impulse_Ns": {"tangential": float(r.impulse[0]), "normal": float(r.impulse[1])},
        "friction_ratio": r.friction_ratio,
        "mu": r.mu,
        "flags": r.flags(),
        "kinetic_energy_before_J": r.kinetic_energy_before,
        "kinetic_energy_after_J": r.kinetic_energy_after,
        "angular_momentum_change": angular_momentum_change(walker, r),
        "new_stance_foot_velocity_mps": _vector(r.new_stance_foot_velocity),
        "old_stance_foot_velocity_mps": _vector(r.old_stance_foot_velocity),
        "step_length_m": support.step_length,
        "method": r.method,
    }
    if args.json:
        sys.stdout.write(_json_dump(out))
    else:
        print(
            f"impact at step length {support.step_length:.4g} m, q- = ({q[0]:.6g}, {q[1]:.6g}) rad, "
            f"qd- = ({qd_i:.6g}, {qd_m:.6g}) rad/s, stance {r.stance_before} -> {r.stance_after}"
        )
        print(
            f"q+ = ({r.q_after[0]:.6g}, {r.q_after[1]:.6g}) rad, qd+ = ({r.qd_after[0]:.6g}, {r.qd_after[1]:.6g}) rad/s"
        )
        print(
            f"impulse: f_h = {r.impulse[0]:.6g} N s, f_v = {r.impulse[1]:.6g} N s (|f_h/f_v| = {r.friction_ratio:.3g})"
        )
        print(f"kinetic energy {r.kinetic_energy_before:.6g} J -> {r.kinetic_energy_after:.6g} J")
        print("flags: " + ", ".join(f"{k} = {v}" for k, v in r.flags().items()))
    return 0


def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


def _jsonable(value: object) -> object:
    """``value`` with every NaN or infinity replaced by None (strict JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def _load_gait(path: str | None):
    from biped_pin.walking.gait import default_gait, load_gait

    return default_gait() if path is None else load_gait(path)


TRAJECTORY_COLUMNS = (
    "t_s",
    "step",
    "stance",
    "q_i_rad",
    "q_m_rad",
    "qd_i_radps",
    "qd_m_radps",
    "u_Nm",
    "power_W",
    "grf_t_N",
    "grf_n_N",
    "friction_ratio",
    "stance_foot_x_m",
)


def _trajectory_csv(traj) -> str:
    """The sampled trajectory as CSV text (one header row of TRAJECTORY_COLUMNS, SI units)."""
    lines = [",".join(TRAJECTORY_COLUMNS)]
    for k in range(traj.t.size):
        step = int(traj.step[k])
        f_t, f_n = float(traj.grf[k, 0]), float(traj.grf[k, 1])
        ratio = abs(f_t) / f_n if f_n > 0.0 else math.nan
        numbers = (
            traj.q[k, 0],
            traj.q[k, 1],
            traj.qd[k, 0],
            traj.qd[k, 1],
            traj.u[k],
            traj.power[k],
            f_t,
            f_n,
            ratio,
            traj.stance_foot_x[k],
        )
        cells = [f"{float(traj.t[k]):.12g}", str(step), traj.stances[step]] + [f"{float(v):.12g}" for v in numbers]
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def _cmd_simulate(args: argparse.Namespace) -> int:
    from biped_pin.app.figures import plot_ground_reaction, plot_joint_trajectories, plot_torque_power
    from biped_pin.output import StagedDirectory, write_text_atomic
    from biped_pin.stability.certificate import analyse_gait
    from biped_pin.walking.simulation import SimulationOptions

    design = _load_design(args.design)
    gait = _load_gait(args.gait)
    log.info("simulating %d step(s) of gait %s on design %s (mu = %g)", args.steps, gait.name, design.name, args.mu)
    start = time.perf_counter()
    analysis = analyse_gait(
        design, gait, args.steps, SimulationOptions(mu=args.mu), fixed_point=False, progress=ProgressBar("walking")
    )
    traj = analysis.trajectory
    log.info(
        "simulation done in %.1f s: %d impact(s), %s",
        time.perf_counter() - start,
        len(traj.post_impact_states),
        traj.reason.value,
    )
    summary = {
        "gait": gait.name,
        "design": design.name,
        "steps_requested": args.steps,
        "mu": args.mu,
        "initial_state": _vector(analysis.initial_state),
        **traj.summary(),
    }
    out = Path(args.out)
    with StagedDirectory(out, force=args.force) as stage:
        paths = [
            write_text_atomic(stage.path / "trajectory.csv", _trajectory_csv(traj)),
            write_text_atomic(stage.path / "steps.json", _json_dump(_jsonable(summary))),
            plot_joint_trajectories(traj, stage.path / "fig4_joint_angles.png"),
            plot_torque_power(traj, stage.path / "fig5_torque_power.png"),
            plot_ground_reaction(traj, args.mu, stage.path / "fig6_grf.png"),
        ]
    for path in paths:
        print(out / path.name)
    if not traj.completed:
        print(
            f"biped-pin simulate: the walker stopped in step {len(traj.steps)} of {args.steps}: "
            f"{traj.reason.value} ({traj.detail}); the partial trajectory is in {out}",
            file=sys.stderr,
        )
        return 1
    return 0


def _fmt(value: object, unit: str = "", spec: str = ".6g") -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:{spec}}" + (f" {unit}" if unit else "")
    return str(value)


def _print_stability(report: dict) -> None:
    """The stability report as a readable table (the JSON has every field)."""
    paper = report["paper"] or {}
    step_ref = f"{1 / paper['steps_per_s']:g} s" if paper else ""
    rate_ref = f"{paper['walking_rate_mps']:g} m/s" if paper else ""
    fixed_point = report["fixed_point"] and "(" + ", ".join(f"{v:.8g}" for v in report["fixed_point"]) + ")"
    rows = [
        ("delta_zero^2 (restricted map multiplier)", _fmt(report["delta_zero_sq"]), paper.get("delta_zero_sq", "")),
        ("zeta2* (restricted fixed point)", _fmt(report["zeta2_star"]), paper.get("zeta2_star", "")),
        ("V_zero(theta-)", _fmt(report["v_zero_minus"]), ""),
        ("condition (11): fixed point exists", _fmt(report["condition_11"]), ""),
        ("condition (13): delta_zero^2 < 1", _fmt(report["condition_13"]), ""),
        ("impact-invariance defect", _fmt(report["impact_invariance_defect"]), ""),
        ("zero-dynamics step time", _fmt(report["zero_dynamics_step_time_s"], "s"), step_ref),
        ("zero-dynamics walking rate", _fmt(report["zero_dynamics_walking_rate_mps"], "m/s"), rate_ref),
        ("fixed point z = (q_i, dq_i, dq_m)", _fmt(fixed_point), ""),
        ("fixed-point residual max|P(z) - z|", _fmt(report["fixed_point_residual"], spec=".3g"), ""),
        ("spectral radius", _fmt(report["spectral_radius"]), ""),
        ("orbit step time", _fmt(report["step_time_s"], "s"), step_ref),
        ("orbit step length", _fmt(report["step_length_m"], "m"), ""),
        ("orbit walking rate", _fmt(report["walking_rate_mps"], "m/s"), rate_ref),
    ]
    if report["zero_dynamics_step_time_s"] is None and report["delta_zero_sq"] is None:
        rows = rows[8:]  # no zero dynamics (passive compass gait)
    print(f"stability of {report['name']}")
    sim = report["simulation"]
    print(f"walk: {sim['steps_completed']} of {sim['steps_requested']} step(s), {sim['reason_text']}")
    width = max(len(r[0]) for r in rows)
    print(f"{'':{width}}  {'this model':<16}  {'paper' if paper else ''}".rstrip())
    for label, value, ref in rows:
        print(f"{label:{width}}  {value:<16}  {ref}".rstrip())
    if report["eigenvalues"]:
        eig = ", ".join(f"{re:.6g}{im:+.6g}j" if im else f"{re:.6g}" for re, im in report["eigenvalues"])
        print(f"{'eigenvalues (largest first)':{width}}  {eig}")
    if report["fixed_point_error"]:
        print(f"{'Newton':{width}}  {report['fixed_point_error']}")
    print(f"verdict: {report['verdict']}")


def _cmd_stability(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from biped_pin.stability.certificate import MAP_SAMPLE_DT, analyse_compass_gait, analyse_gait, stability_report
    from biped_pin.walking.control import Passive
    from biped_pin.walking.simulation import SimulationOptions

    start = time.perf_counter()
    if args.model == "compass-gait":
        if args.design is not None or args.gait is not None:
            raise BipedPinError("--design and --gait apply to --model biped; the compass gait has its own parameters")
        if not args.passive:
            raise BipedPinError("only the passive compass gait is analysed; add --passive")
        slope_deg = 3.0 if args.slope_deg is None else args.slope_deg
        log.info("passive compass gait on a %g deg slope: warm-up walk, then Newton on the return map", slope_deg)
        analysis = analyse_compass_gait(slope_deg=slope_deg)
    else:
        if args.slope_deg not in (None, 0.0):
            raise BipedPinError("--slope-deg applies to --model compass-gait; the biped walks on level ground")
        design = _load_design(args.design)
        gait = _load_gait(args.gait)
        if args.passive:
            gait = replace(gait, controller=Passive())
        log.info(
            "gait %s on design %s: zero dynamics, a %d-step walk, then Newton on the return map",
            gait.name,
            design.name,
            args.steps,
        )
        options = SimulationOptions(mu=args.mu, sample_dt=MAP_SAMPLE_DT)
        analysis = analyse_gait(design, gait, args.steps, options, progress=ProgressBar("warm-up walk"))
    report = stability_report(analysis)
    log.info("analysis done in %.1f s: %s", time.perf_counter() - start, report["verdict"])
    if args.json:
        sys.stdout.write(_json_dump(report))
    else:
        _print_stability(report)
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
        p = sub.add_parser(
            name,
            help=help_,
            description=f"{help_}\n\nExample:\n  {example}",
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        p.set_defaults(func=func)
        return p

    p = add(
        "export",
        _cmd_export,
        "write the biped and leg URDFs, the loop-closure sidecar and an MJCF for MuJoCo",
        "biped-pin export --out model/ --design my_biped.toml",
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--design", help="design TOML (default: the paper's example)")
    p.add_argument("--force", action="store_true", help="replace files biped_pin did not write")

    p = add(
        "synth",
        _cmd_synth,
        "fit a leg linkage to a target gait (four-bar femur, then the tibia loop)",
        "biped-pin synth --target my_gait.csv --out synth/",
    )
    p.add_argument("--target", help="target gait CSV (default: Winter 2009 human stride)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--seed", type=int, default=0, help="random seed of the global search")
    p.add_argument(
        "--window",
        choices=("stride", "stance"),
        default="stride",
        help="fit the whole stride (stance + swing, default) or the stance step only (paper eq. 15)",
    )
    p.add_argument("--fast", action="store_true", help="cheaper global search (a preview)")
    p.add_argument("--force", action="store_true", help="replace files biped_pin did not write")

    p = add(
        "dynamics",
        _cmd_dynamics,
        "evaluate D, C qd, G, B and the stance GRF of eq. (1) at a state",
        "biped-pin dynamics --q-i 2.0 --q-m -1.6 --qd-i -6.28 --qd-m -1.5 --json",
    )
    p.add_argument("--design", help="design TOML (default: the paper's example)")
    p.add_argument("--q-i", type=_finite, required=True, help="stance crank angle, body-relative [rad]")
    p.add_argument("--q-m", type=_finite, required=True, help="stance femur absolute angle [rad]")
    p.add_argument("--qd-i", type=_finite, default=0.0, help="crank angular velocity [rad/s]")
    p.add_argument("--qd-m", type=_finite, default=0.0, help="femur angular velocity [rad/s]")
    p.add_argument("--stance", choices=("right", "left"), default="right", help="stance leg")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = add(
        "impact",
        _cmd_impact,
        "evaluate the touchdown impact at the level double support of a step",
        "biped-pin impact --qd-i -6.28 --qd-m -1.5 --json",
    )
    p.add_argument("--design", help="design TOML (default: the paper's example)")
    p.add_argument("--step-length", type=_positive, default=PAPER_STEP_LENGTH, help="step length [m]")
    p.add_argument(
        "--step-time",
        type=_positive,
        default=0.5,
        help="step time [s] setting the default pre-impact velocity (straight-line gait)",
    )
    p.add_argument("--qd-i", type=_finite, help="pre-impact crank velocity [rad/s] (default -pi / step time)")
    p.add_argument(
        "--qd-m", type=_finite, help="pre-impact femur velocity [rad/s] (default (theta- - theta+) / step time)"
    )
    p.add_argument("--mu", type=_finite, default=0.65, help="friction coefficient of the validity check")
    p.add_argument("--method", choices=("pinocchio", "reduced"), default="pinocchio", help="impact route")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = add(
        "simulate",
        _cmd_simulate,
        "walk N steps of a gait (hybrid simulation) and write the trajectory, step summary and Figs. 4-6",
        "biped-pin simulate --steps 4 --out walk/ --gait my_gait.toml",
    )
    p.add_argument("--design", help="design TOML (default: the paper's example)")
    p.add_argument("--gait", help="gait TOML (default: the package's paper_gait.toml)")
    p.add_argument("--steps", type=_positive_int, required=True, help="number of steps to walk")
    p.add_argument("--out", required=True, help="output folder (written completely or not at all)")
    p.add_argument("--mu", type=_positive, default=0.65, help="friction coefficient of CG3 and the impacts")
    p.add_argument("--force", action="store_true", help="replace files biped_pin did not write")

    p = add(
        "stability",
        _cmd_stability,
        "certify a gait: zero dynamics (conditions 11, 13) and the full-order Poincare fixed point",
        "biped-pin stability --model compass-gait --slope-deg 3 --passive --json",
    )
    p.add_argument("--model", choices=("biped", "compass-gait"), default="biped", help="walker to analyse")
    p.add_argument("--design", help="design TOML of --model biped (default: the paper's example)")
    p.add_argument("--gait", help="gait TOML of --model biped (default: the package's paper_gait.toml)")
    p.add_argument("--slope-deg", type=_finite, help="ground slope of --model compass-gait [deg] (default 3)")
    p.add_argument("--passive", action="store_true", help="no motor torque (u = 0)")
    p.add_argument(
        "--steps", type=_positive_int, default=3, help="steps of the walk whose last impact warm-starts Newton"
    )
    p.add_argument("--mu", type=_positive, default=0.65, help="friction coefficient of CG3 and the impacts")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = add(
        "optimize",
        _cmd_optimize,
        "optimise the gait (min of the integral of u^4, eq. 18) and verify it on the full-order closed loop",
        "biped-pin optimize --out opt/ --rate 0.49 --steps-per-s 2",
    )
    p.add_argument("--out", required=True, help="output folder (design.toml, gait.toml, optimization.json)")
    p.add_argument("--design", help="design TOML (default: the paper's example)")
    p.add_argument("--rate", type=_positive, default=0.49, help="EQ1 walking rate [m/s]")
    p.add_argument("--steps-per-s", type=_positive, default=2.0, help="EQ1 step rate [1/s]")
    p.add_argument("--mu", type=_positive, default=0.65, help="IN1 friction coefficient")
    p.add_argument("--max-power", type=_positive, default=None, help="IN2 peak mechanical power [W] (default: off)")
    p.add_argument("--degree", type=_positive_int, default=4, help="Bezier degree of h_d")
    p.add_argument("--max-iter", type=_positive_int, default=40, help="SLSQP iterations per start")
    p.add_argument("--starts", type=_positive_int, default=1, help="number of (seeded) starts")
    p.add_argument("--seed", type=int, default=0, help="seed of the extra starts")
    p.add_argument("--force", action="store_true", help="replace files biped_pin did not write")

    p = add(
        "reproduce",
        _cmd_reproduce,
        "the main job: synthesis check, gait optimisation, full-order certificate, studies and report",
        "biped-pin reproduce --out results/",
    )
    p.add_argument("--out", required=True, help="output folder (written completely or not at all)")
    p.add_argument("--design", help="design TOML (default: the paper's example)")
    p.add_argument("--target", help="target gait CSV for the synthesis check (default: Winter 2009)")
    p.add_argument("--rate", type=_positive, default=0.49, help="EQ1 walking rate [m/s]")
    p.add_argument("--steps-per-s", type=_positive, default=2.0, help="EQ1 step rate [1/s]")
    p.add_argument("--mu", type=_positive, default=0.65, help="IN1 friction coefficient")
    p.add_argument("--max-power", type=_positive, default=None, help="IN2 peak power [W] (default: off)")
    p.add_argument("--no-studies", action="store_true", help="skip the speed-range and motor studies")
    p.add_argument(
        "--speeds",
        type=_number_list,
        default=(0.45, 0.53),
        help="walking rates of the speed study [m/s], comma-separated (default 0.45,0.53)",
    )
    p.add_argument(
        "--rotor-inertias",
        type=_number_list,
        default=(0.0, 0.002, 0.01),
        help="reflected rotor inertias of the motor study [kg m^2], comma-separated",
    )
    p.add_argument("--motor-mass", type=_finite, default=0.3, help="motor + gearhead mass of the motor study [kg]")
    p.add_argument("--force", action="store_true", help="replace files biped_pin did not write")
    from biped_pin.app.cli.viz import register as register_viz  # light: meshcat is imported only when run

    register_viz(sub, add)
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
