"""``biped-pin simulate`` and ``biped-pin stability``: walk a gait and certify it.

Handlers import the library inside the function, so that ``biped-pin --help`` and argument
errors stay fast (Pinocchio and SciPy load only for the command that runs).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from biped_pin import paper, ranges
from biped_pin.app.cli._args import (
    AddFn,
    ProgressBar,
    floats,
    in_range,
    json_dump,
    json_file,
    load_design_or_paper,
    load_gait_for,
    log,
)
from biped_pin.errors import BipedPinError

if TYPE_CHECKING:  # annotations only: the command line imports the library when a command runs
    from biped_pin.walking.trajectory import Trajectory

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

#: Files ``biped-pin simulate`` writes into its output folder.
SIMULATE_FILES = (
    ("trajectory.csv", "trajectory"),
    ("steps.json", "steps"),
    *((f"fig{k}_{name}.png", "figure") for k, name in ((4, "joint_angles"), (5, "torque_power"), (6, "grf"))),
)


def _cell(value: float) -> str:
    """A CSV cell: the number, or empty when it is not finite (no ``nan`` is ever written)."""
    value = float(value)
    return f"{value:.12g}" if math.isfinite(value) else ""


def _trajectory_csv(traj: Trajectory) -> str:
    """The sampled trajectory as CSV text (one header row of TRAJECTORY_COLUMNS, SI units).

    The first line is biped_pin's stamp as a ``#`` comment (``comments='#'`` in numpy and pandas).
    """
    from biped_pin.output import generator_version, stamp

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
        cells = [f"{float(traj.t[k]):.12g}", str(step), traj.stances[step]] + [_cell(v) for v in numbers]
        lines.append(",".join(cells))
    return stamp("\n".join(lines) + "\n", "#", f"biped_pin {generator_version()} simulate", kind="trajectory")


def _cmd_simulate(args: argparse.Namespace) -> int:
    from biped_pin.app.figures import plot_ground_reaction, plot_joint_trajectories, plot_torque_power
    from biped_pin.output import StagedDirectory, write_text_atomic
    from biped_pin.stability import certificate
    from biped_pin.walking.trajectory import SimulationOptions

    design = load_design_or_paper(args.design)
    gait = load_gait_for(args.gait, design, args.design)
    out = Path(args.out)
    with StagedDirectory(out, force=args.force, expect=SIMULATE_FILES) as stage:
        log.info("simulating %d step(s) of gait %s on design %s (mu = %g)", args.steps, gait.name, design.name, args.mu)
        start = time.perf_counter()
        analysis = certificate.analyse_gait(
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
            "initial_state": floats(analysis.initial_state),
            **traj.summary(),
        }
        paths = [
            write_text_atomic(stage.path / "trajectory.csv", _trajectory_csv(traj)),
            write_text_atomic(stage.path / "steps.json", json_file(summary, "steps")),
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
        if not math.isfinite(value):
            return "n/a"
        return f"{value:{spec}}" + (f" {unit}" if unit else "")
    return str(value)


def _print_stability(report: dict[str, Any]) -> None:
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
        ("orbit max |F_T / F_N|", _fmt(report["max_friction_ratio"]), ""),
        ("orbit min F_N", _fmt(report["min_normal_grf_N"], "N"), ""),
        ("orbit peak |u|", _fmt(report["peak_torque_Nm"], "N m"), ""),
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
    from biped_pin.walking.trajectory import SimulationOptions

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
        design = load_design_or_paper(args.design)
        gait = load_gait_for(args.gait, design, args.design)
        if args.passive:
            gait = replace(gait, controller=Passive())
        log.info(
            "gait %s on design %s: zero dynamics, a %d-step walk, then Newton on the return map",
            gait.name,
            design.name,
            args.steps,
        )
        options = SimulationOptions(mu=args.mu, sample_dt=MAP_SAMPLE_DT)
        slope = 0.0 if args.slope_deg is None else math.radians(args.slope_deg)
        analysis = analyse_gait(design, gait, args.steps, options, progress=ProgressBar("warm-up walk"), slope=slope)
    report = stability_report(analysis)
    log.info("analysis done in %.1f s: %s", time.perf_counter() - start, report["verdict"])
    if args.json:
        sys.stdout.write(json_dump(report))
    else:
        _print_stability(report)
    return 0


def register(sub: object, add: AddFn) -> None:
    """Adds ``simulate``, ``stability`` to the ``biped-pin`` parser (``add(name, func, help, example)``)."""
    del sub
    _add_simulate(add)
    _add_stability(add)


def _add_simulate(add: AddFn) -> None:
    p = add(
        "simulate",
        _cmd_simulate,
        "walk N steps of a gait (hybrid simulation) and write the trajectory, step summary and Figs. 4-6",
        "biped-pin simulate --steps 4 --out walk/ --gait my_gait.toml",
    )
    p.add_argument("--design", help="design TOML (default: the paper's example)")
    p.add_argument("--gait", help="gait TOML (default: the package's paper_gait.toml)")
    p.add_argument("--steps", type=in_range(ranges.STEPS), required=True, help="number of steps to walk")
    p.add_argument("--out", required=True, help="output folder (written completely or not at all)")
    p.add_argument(
        "--mu",
        type=in_range(ranges.FRICTION),
        default=paper.FRICTION_COEFFICIENT,
        help="friction coefficient of CG3 and the impacts",
    )
    p.add_argument("--force", action="store_true", help="replace files biped_pin did not write")


def _add_stability(add: AddFn) -> None:
    p = add(
        "stability",
        _cmd_stability,
        "certify a gait: zero dynamics (conditions 11, 13) and the full-order Poincare fixed point",
        "biped-pin stability --model compass-gait --slope-deg 3 --passive --json",
    )
    p.add_argument("--model", choices=("biped", "compass-gait"), default="biped", help="walker to analyse")
    p.add_argument("--design", help="design TOML of --model biped (default: the paper's example)")
    p.add_argument("--gait", help="gait TOML of --model biped (default: the package's paper_gait.toml)")
    p.add_argument(
        "--slope-deg",
        type=in_range(ranges.SLOPE_DEG),
        help="ground slope [deg], > 0 downhill (default: the compass gait 3, the biped level ground)",
    )
    p.add_argument("--passive", action="store_true", help="no motor torque (u = 0)")
    p.add_argument(
        "--steps", type=in_range(ranges.STEPS), default=3, help="steps of the walk whose last impact warm-starts Newton"
    )
    p.add_argument(
        "--mu",
        type=in_range(ranges.FRICTION),
        default=paper.FRICTION_COEFFICIENT,
        help="friction coefficient of CG3 and the impacts",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
