"""Walk a certified gait in MuJoCo (the walking MJCF, computed torque from MuJoCo's own dynamics).

Usage: ``python scripts/walk_in_mujoco.py [--design design.toml --gait gait.toml] [--steps 20] [--scale 0.95]``.
Certifies the gait with biped_pin (the full-order fixed point), starts MuJoCo at that fixed point
with its post-impact velocities times ``--scale``, walks ``--steps`` steps and prints each step
beside the certified step time and speed, and the per-step contraction of the step-time error
beside the dominant eigenvalue when ``--scale`` is not 1. Default: the main job's gait
(``tests/data/main_job_gait``, from ``biped-pin optimize --rate 0.49 --steps-per-s 2``). Headless,
writes nothing; needs the ``interop`` extra (mujoco).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import biped_pin as bp
from biped_pin.app.mujoco_walk import per_step_contraction, walk_in_mujoco

MAIN_JOB_GAIT = Path(__file__).resolve().parent.parent / "tests" / "data" / "main_job_gait"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", default=str(MAIN_JOB_GAIT / "design.toml"), help="design TOML")
    parser.add_argument("--gait", default=str(MAIN_JOB_GAIT / "gait.toml"), help="gait TOML")
    parser.add_argument("--steps", type=int, default=20, help="steps to walk in MuJoCo")
    parser.add_argument("--scale", type=float, default=1.0, help="factor on the fixed point's post-impact velocities")
    args = parser.parse_args(argv)
    design, gait = bp.load_design(args.design), bp.load_gait(args.gait)
    analysis = bp.analyse_gait(design, gait, steps=3)
    if analysis.fixed_point is None or analysis.orbit_step is None:
        print(f"no certified orbit: {analysis.verdict}")
        return 1
    step, eigenvalue = analysis.orbit_step, analysis.fixed_point.spectral_radius
    print(
        f"certified: step time {step.duration:.5f} s, speed {step.speed:.5f} m/s, dominant eigenvalue {eigenvalue:.4f}"
    )
    x0 = np.array(analysis.fixed_point.state, float)
    x0[2:] *= args.scale
    walk = walk_in_mujoco(design, gait.virtual_constraint(design.geometry), gait.controller, x0, steps=args.steps)
    print(
        f"MuJoCo: {walk.reason} after {len(walk.steps)} steps (stance contact lost in {walk.contact_lost} time steps)"
    )
    print("step  stance  time [s]  (err %)  speed [m/s]  (err %)  peak |u| [N m]  max |F_T/F_N|")
    for k, s in enumerate(walk.steps):
        print(
            f"{k:4d}  {s.stance:6s}  {s.duration:.5f}  ({(s.duration / step.duration - 1) * 100:+.2f})  "
            f"{s.speed:.5f}  ({(s.speed / step.speed - 1) * 100:+.2f})  {s.peak_torque:.3f}  {s.max_friction_ratio:.3f}"
        )
    if args.scale != 1.0 and walk.completed and len(walk.steps) >= 12:
        steady = float(np.mean([s.duration for s in walk.steps[-5:]]))
        rate = per_step_contraction(walk, steady, first=0, count=5)
        print(f"per-step contraction {rate:.4f} (dominant eigenvalue {eigenvalue:.4f})")
    return 0 if walk.completed else 1


if __name__ == "__main__":
    raise SystemExit(main())
