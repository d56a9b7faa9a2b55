"""``biped-pin dynamics`` and ``biped-pin impact``: eq. (1) and the touchdown at one state.

Handlers import the library inside the function, so that ``biped-pin --help`` and argument
errors stay fast (Pinocchio and SciPy load only for the command that runs).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import TYPE_CHECKING

from biped_pin import paper, ranges
from biped_pin.app.cli._args import (
    PAPER_STEP_LENGTH,
    AddFn,
    floats,
    in_range,
    json_dump,
    load_design_or_paper,
    require_finite,
)

if TYPE_CHECKING:  # annotations only: the command line imports the library when a command runs
    from biped_pin.model.walker import Walker


def _walker(args: argparse.Namespace) -> Walker:
    from biped_pin.model.walker_build import paper_walker

    return paper_walker(load_design_or_paper(args.design))


def _cmd_dynamics(args: argparse.Namespace) -> int:
    from biped_pin.dynamics.reduced import ground_reaction, mass_properties, reduced_dynamics

    walker = _walker(args)
    dyn = reduced_dynamics(walker, [args.q_i, args.q_m], [args.qd_i, args.qd_m], args.stance)
    grf = ground_reaction(walker, dyn, 0.0)
    props = mass_properties(walker, dyn.q_full, dyn.v_full)
    out = {
        "stance": dyn.stance,
        "q": floats(dyn.q),
        "qd": floats(dyn.qd),
        "D": [floats(row) for row in dyn.mass_matrix],
        "C_qd": floats(dyn.coriolis),
        "G": floats(dyn.gravity),
        "B": floats(dyn.input_matrix),
        "qdd_zero_input": floats(dyn.acceleration(0.0)),
        "grf_zero_input_N": {"tangential": grf.tangential, "normal": grf.normal},
        "total_mass_kg": props.total_mass,
        "com_m": floats(props.com_world),
        "kinetic_energy_J": props.kinetic_energy,
        "potential_energy_J": props.potential_energy,
    }
    if args.json:
        sys.stdout.write(json_dump(out))
    else:
        require_finite(
            f"the dynamics at q = ({args.q_i:g}, {args.q_m:g}) rad, qd = ({args.qd_i:g}, {args.qd_m:g}) rad/s",
            {"D": dyn.mass_matrix, "C qd": dyn.coriolis, "G": dyn.gravity, "GRF": [grf.tangential, grf.normal]},
        )
        d = dyn.mass_matrix
        print(f"stance {dyn.stance}, q = ({args.q_i:.6g}, {args.q_m:.6g}) rad, ", end="")
        print(f"qd = ({args.qd_i:.6g}, {args.qd_m:.6g}) rad/s")
        print(f"D    = [[{d[0, 0]:.6g}, {d[0, 1]:.6g}], [{d[1, 0]:.6g}, {d[1, 1]:.6g}]]  [kg m^2]")
        print(f"C qd = [{dyn.coriolis[0]:.6g}, {dyn.coriolis[1]:.6g}]  [N m]")
        print(f"G    = [{dyn.gravity[0]:.6g}, {dyn.gravity[1]:.6g}]  [N m]")
        print(f"B    = [{dyn.input_matrix[0]:.6g}, {dyn.input_matrix[1]:.6g}]")
        print(f"GRF (u = 0): F_T = {grf.tangential:.6g} N, F_N = {grf.normal:.6g} N")
        print(f"total mass {props.total_mass:.6g} kg, CoM ({props.com_world[0]:.6g}, {props.com_world[1]:.6g}) m")
    return 0


def _cmd_impact(args: argparse.Namespace) -> int:
    from biped_pin.dynamics.impact import angular_momentum_change, impact_map
    from biped_pin.mechanism.composition import design_double_support

    design = load_design_or_paper(args.design)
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
        "q_before": floats(r.q_before),
        "qd_before": floats(r.qd_before),
        "q_after": floats(r.q_after),
        "qd_after": floats(r.qd_after),
        "impulse_Ns": {"tangential": float(r.impulse[0]), "normal": float(r.impulse[1])},
        "friction_ratio": r.friction_ratio,
        "mu": r.mu,
        "flags": r.flags(),
        "kinetic_energy_before_J": r.kinetic_energy_before,
        "kinetic_energy_after_J": r.kinetic_energy_after,
        "angular_momentum_change": angular_momentum_change(walker, r),
        "new_stance_foot_velocity_mps": floats(r.new_stance_foot_velocity),
        "old_stance_foot_velocity_mps": floats(r.old_stance_foot_velocity),
        "step_length_m": support.step_length,
        "method": r.method,
    }
    if args.json:
        sys.stdout.write(json_dump(out))
    else:
        require_finite(
            f"the impact at q- = ({q[0]:g}, {q[1]:g}) rad, qd- = ({qd_i:g}, {qd_m:g}) rad/s",
            {
                "qd+": r.qd_after,
                "impulse": r.impulse,
                "kinetic energy": [r.kinetic_energy_before, r.kinetic_energy_after],
            },
        )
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


def register(sub: object, add: AddFn) -> None:
    """Adds ``dynamics``, ``impact`` to the ``biped-pin`` parser (``add(name, func, help, example)``)."""
    del sub
    _add_dynamics(add)
    _add_impact(add)


def _add_dynamics(add: AddFn) -> None:
    p = add(
        "dynamics",
        _cmd_dynamics,
        "evaluate D, C qd, G, B and the stance GRF of eq. (1) at a state",
        "biped-pin dynamics --q-i 2.0 --q-m -1.6 --qd-i -6.28 --qd-m -1.5 --json",
    )
    p.add_argument("--design", help="design TOML (default: the paper's example)")
    p.add_argument(
        "--q-i", type=in_range(ranges.JOINT_ANGLE), required=True, help="stance crank angle, body-relative [rad]"
    )
    p.add_argument("--q-m", type=in_range(ranges.JOINT_ANGLE), required=True, help="stance femur absolute angle [rad]")
    p.add_argument("--qd-i", type=in_range(ranges.JOINT_VELOCITY), default=0.0, help="crank angular velocity [rad/s]")
    p.add_argument("--qd-m", type=in_range(ranges.JOINT_VELOCITY), default=0.0, help="femur angular velocity [rad/s]")
    p.add_argument("--stance", choices=("right", "left"), default="right", help="stance leg")
    p.add_argument("--json", action="store_true", help="print JSON")


def _add_impact(add: AddFn) -> None:
    p = add(
        "impact",
        _cmd_impact,
        "evaluate the touchdown impact at the level double support of a step",
        "biped-pin impact --qd-i -6.28 --qd-m -1.5 --json",
    )
    p.add_argument("--design", help="design TOML (default: the paper's example)")
    p.add_argument(
        "--step-length", type=in_range(ranges.STEP_LENGTH), default=PAPER_STEP_LENGTH, help="step length [m]"
    )
    p.add_argument(
        "--step-time",
        type=in_range(ranges.STEP_TIME),
        default=0.5,
        help="step time [s] setting the default pre-impact velocity (straight-line gait)",
    )
    p.add_argument(
        "--qd-i",
        type=in_range(ranges.JOINT_VELOCITY),
        help="pre-impact crank velocity [rad/s] (default -pi / step time)",
    )
    p.add_argument(
        "--qd-m",
        type=in_range(ranges.JOINT_VELOCITY),
        help="pre-impact femur velocity [rad/s] (default (theta- - theta+) / step time)",
    )
    p.add_argument(
        "--mu",
        type=in_range(ranges.FRICTION),
        default=paper.FRICTION_COEFFICIENT,
        help="friction coefficient of the validity check",
    )
    p.add_argument("--method", choices=("pinocchio", "reduced"), default="pinocchio", help="impact route")
    p.add_argument("--json", action="store_true", help="print JSON")
