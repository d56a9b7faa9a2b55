#!/usr/bin/env python3
"""Times the default gait optimisation (paper eq. (18)) on this machine and prints the optimum.

    python scripts/benchmark_optimization.py                  # default problem, 1 start, verified
    python scripts/benchmark_optimization.py --starts 3       # seeded multi-start
    python scripts/benchmark_optimization.py --quick          # reduced problem (fixed masses, cubic h_d)
    python scripts/benchmark_optimization.py --json out.json  # also write the numbers

Headless. Prints one line per SLSQP iteration, then the optimum next to the paper's values
(Sec. IV-B/IV-C: 0.49 m/s at 2 steps/s, peak torque 3.6 N m, peak power 31.5 W, delta_zero^2
0.60, zeta2* 0.76, mu 0.65), then the full-order verification: a walk with the contact checks
on, the closed-loop fixed point (residual, eigenvalues) and the orbit's numbers.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from biped_pin.optimization.problem import GaitProblem  # noqa: E402
from biped_pin.optimization.solve import optimize  # noqa: E402
from biped_pin.optimization.verify import verify  # noqa: E402

PAPER = {
    "walking_rate_mps": 0.49,
    "steps_per_s": 2.0,
    "peak_torque_Nm": 3.6,
    "peak_power_W": 31.5,
    "delta_zero_sq": 0.60,
    "zeta2_star": 0.76,
    "mu": 0.65,
    "femur_mass_kg": 1.478,
    "tibia_mass_kg": 0.468,
    "total_mass_kg": 6.275,
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=1, help="number of seeded starts (default 1)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random starts")
    parser.add_argument("--max-iter", type=int, default=40, help="SLSQP iterations per start")
    parser.add_argument("--quick", action="store_true", help="reduced problem: masses fixed, cubic h_d")
    parser.add_argument("--steps", type=int, default=6, help="steps of the verification walk")
    parser.add_argument("--no-verify", action="store_true", help="skip the full-order verification")
    parser.add_argument("--json", type=Path, help="write the numbers to this file")
    return parser


def _row(name: str, ours: float | None, paper: float | None, unit: str) -> str:
    def fmt(v: float | None) -> str:
        return "-" if v is None or not math.isfinite(v) else f"{v:.5g}"

    return f"  {name:<28} {fmt(ours):>12} {fmt(paper):>10}  {unit}"


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    problem = GaitProblem(fixed_masses=(0.333, 0.2), degree=3) if args.quick else GaitProblem()
    print(f"machine: {platform.machine()} {platform.processor() or ''} python {platform.python_version()}")
    print(f"problem: variables {', '.join(problem.variable_names)}")

    def progress(k: int, info: dict) -> None:
        p = info["point"]
        print(
            f"  it {k:3d} start {info['start']} J = {info['cost']:.6g} max viol = {info['max_violation']:.2e} "
            f"m_m = {p['femur_mass_kg']:.4f} m_9 = {p['tibia_mass_kg']:.4f} "
            f"f = {[round(f, 4) for f in p['crank_progress']]} thetadot- = {p['theta_dot_minus_rad_s']:.5f} "
            f"evals = {info['evaluations']} t = {info['elapsed_s']:.1f} s",
            flush=True,
        )

    t0 = time.perf_counter()
    result = optimize(problem, progress=progress, max_iter=args.max_iter, starts=args.starts, seed=args.seed)
    e = result.evaluation
    print(f"\noptimisation: {'success' if result.success else 'FAILED'}; {result.message}")
    print(
        f"  wall time {result.wall_time:.1f} s (incl. model tabulation), {result.iterations} iterations, "
        f"{result.evaluations} one-step evaluations ({result.wall_time / max(result.evaluations, 1):.2f} s each)"
    )
    print("  active at the optimum: " + (", ".join(result.active_constraints()) or "none") + " (+ EQ1, EQ2)")
    if result.violations:
        print("  violated: " + ", ".join(f"{k} by {v:.3g}" for k, v in result.violations.items()))
    pt = result.point
    design = result.design()
    print("\noptimum (one-step shooting)            ours      paper")
    print(_row("m_m (one femur)", pt.femur_mass, PAPER["femur_mass_kg"], "kg"))
    print(_row("m_9 (one tibia)", pt.tibia_mass, PAPER["tibia_mass_kg"], "kg"))
    print(_row("M_tot", design.total_mass(), PAPER["total_mass_kg"], "kg"))
    print(f"  crank_progress               {[round(f, 5) for f in pt.crank_progress]}")
    print(_row("thetadot^-", pt.theta_dot_minus, None, "rad/s"))
    print(_row("cost int u^4 dt", e.cost, None, "N^4 m^4 s"))
    print(_row("walking rate", e.speed, PAPER["walking_rate_mps"], "m/s"))
    print(_row("step rate", 1.0 / e.step_time if e.step_time > 0 else None, PAPER["steps_per_s"], "1/s"))
    print(_row("peak torque", e.peak_torque, PAPER["peak_torque_Nm"], "N m"))
    print(_row("peak power", e.peak_power, PAPER["peak_power_W"], "W"))
    print(_row("max |F_T/F_N| (<= mu)", e.max_friction_ratio, PAPER["mu"], "-"))
    print(_row("min F_N", e.min_normal_force, None, "N"))
    print(_row("min swing clearance", e.min_clearance, None, "m"))
    print(f"  output error at next impact  y = {e.output_error[0]:.3g} rad, dy/dt = {e.output_error[1]:.3g} rad/s")
    print("  margins: " + ", ".join(f"{k} {v:.4g}" for k, v in e.margins.items()))
    out = {"result": result.summary(), "paper": PAPER}
    if not args.no_verify and result.evaluation.failure is None:
        t1 = time.perf_counter()
        v = verify(result, steps=args.steps)
        print(f"\nverification ({time.perf_counter() - t1:.1f} s, fresh model of the optimised design):")
        print(f"  walk of {args.steps} steps, contact checks on at mu = {problem.mu}: {v.walk.reason.value}")
        zd = v.zero_dynamics
        print(_row("delta_zero^2", zd.delta_zero_sq, PAPER["delta_zero_sq"], "-"))
        print(_row("zeta2*", zd.zeta2_star, PAPER["zeta2_star"], "(kg m^2/s)^2/2"))
        print(_row("zero-dynamics step time", zd.step_time, None, "s"))
        print(_row("impact invariance defect", zd.impact_invariance_defect, None, "-"))
        fp = v.fixed_point
        if fp is not None:
            eig = ", ".join(f"{abs(x):.4g}" for x in sorted(fp.eigenvalues, key=abs, reverse=True))
            print(f"  full-order fixed point: residual {fp.residual:.2e}, |eigenvalues| {eig} -> {fp.verdict}")
            print(f"  shooting vs fixed point: max |dz| = {v.shooting_offset:.3g}")
        else:
            print(f"  full-order fixed point: none ({v.fixed_point_error})")
        if v.orbit is not None and v.orbit.steps:
            s = v.orbit.steps[0]
            print(_row("orbit walking rate", s.speed, PAPER["walking_rate_mps"], "m/s"))
            print(_row("orbit step rate", 1.0 / s.duration, PAPER["steps_per_s"], "1/s"))
            print(_row("orbit peak torque", s.peak_torque, PAPER["peak_torque_Nm"], "N m"))
            print(_row("orbit peak power", s.peak_power, PAPER["peak_power_W"], "W"))
            print(_row("orbit max |F_T/F_N|", s.max_friction_ratio, PAPER["mu"], "-"))
        out["verification"] = {
            "walk": v.walk.summary(),
            "delta_zero_sq": zd.delta_zero_sq,
            "zeta2_star": zd.zeta2_star,
            "fixed_point_residual": None if fp is None else fp.residual,
            "eigenvalues": None if fp is None else fp.eigenvalue_pairs(),
            "orbit": None if v.orbit is None else v.orbit.summary(),
        }
    print(f"\ntotal {time.perf_counter() - t0:.1f} s")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2, default=lambda o: None), encoding="utf-8")
    return 0 if result.success else 1


if __name__ == "__main__":
    sys.exit(main())
