"""Walk a certified gait in MuJoCo (the walking MJCF, computed torque from MuJoCo's own dynamics).

Usage: ``python scripts/walk_in_mujoco.py [--design design.toml --gait gait.toml] [--steps 20] [--scale 0.95]``,
or ``python scripts/walk_in_mujoco.py --write`` (the main job's gait: 20 steps, then +-5 % of the
post-impact velocities; the table ``mujoco-walk`` of docs/interop.md, markers of scripts/doc_blocks.py;
``tests/test_mujoco_walk.py`` checks the page against :func:`agreement_table`).
Certifies the gait with biped_pin (the full-order fixed point), starts MuJoCo at that fixed point
with its post-impact velocities times ``--scale``, walks ``--steps`` steps and prints each step
beside the certified step time and speed, and the per-step contraction of the step-time error
beside the dominant eigenvalue when ``--scale`` is not 1. Default: the main job's gait
(``tests/data/main_job_gait``, from ``biped-pin optimize --rate 0.49 --steps-per-s 2``). Headless,
writes nothing; needs the ``interop`` extra (mujoco).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

import biped_pin as bp
from biped_pin.app.mujoco_walk import per_step_contraction, walk_in_mujoco

MAIN_JOB_GAIT = Path(__file__).resolve().parent.parent / "tests" / "data" / "main_job_gait"
PAGE = Path(__file__).resolve().parent.parent / "docs" / "interop.md"
SCRIPT, SOURCE = "walk_in_mujoco.py", "tests/data/main_job_gait"


def _percent_bound(errors: list[float]) -> str:
    """The largest |error| [%] rounded up to 0.1 % (its digits differ between machines, the bound not)."""
    return f"+-{math.ceil(max(abs(e) for e in errors) * 10.0) / 10.0:.1f} %"


def agreement_table(
    design_path: Path = MAIN_JOB_GAIT / "design.toml", gait_path: Path = MAIN_JOB_GAIT / "gait.toml"
) -> str:
    """The gait walked in MuJoCo against its certificate: 20 steps, then +-5 % velocity errors (a table)."""
    design, gait = bp.load_design(design_path), bp.load_gait(gait_path)
    analysis = bp.analyse_gait(design, gait, steps=3)
    if analysis.fixed_point is None or analysis.orbit_step is None:
        raise SystemExit(f"no certified orbit: {analysis.verdict}")
    step, eigenvalue = analysis.orbit_step, analysis.fixed_point.spectral_radius
    constraint = gait.virtual_constraint(design.geometry)

    def walk(scale: float):  # type: ignore[no-untyped-def]
        x0 = np.array(analysis.fixed_point.state, float)
        x0[2:] *= scale
        return walk_in_mujoco(design, constraint, gait.controller, x0, steps=20)

    nominal = walk(1.0)
    times = [(s.duration / step.duration - 1.0) * 100.0 for s in nominal.steps]
    speeds = [(s.speed / step.speed - 1.0) * 100.0 for s in nominal.steps]
    rates = {}
    for scale in (0.95, 1.05):
        w = walk(scale)
        steady = float(np.mean([s.duration for s in w.steps[-5:]]))
        rates[scale] = per_step_contraction(w, steady, first=0, count=5)
    rows = [
        ("quantity", "MuJoCo", "biped_pin's certificate"),
        ("---", "---", "---"),
        ("steps walked", f"{len(nominal.steps)} ({nominal.reason})", "-"),
        ("step time, every step within", _percent_bound(times), f"{step.duration:.3f} s"),
        ("speed, every step within", _percent_bound(speeds), f"{step.speed:.3f} m/s"),
        (
            "largest \\|F_T/F_N\\|",
            f"{max(s.max_friction_ratio for s in nominal.steps):.2f}",
            f"{step.max_friction_ratio:.2f}",
        ),
        ("peak torque", f"{max(s.peak_torque for s in nominal.steps):.2f} N m", f"{step.peak_torque:.2f} N m"),
        ("contraction per step, -5 % / +5 %", f"{rates[0.95]:.2f} / {rates[1.05]:.2f}", "-"),
        ("their mean", f"{(rates[0.95] + rates[1.05]) / 2:.2f}", f"dominant eigenvalue {eigenvalue:.2f}"),
    ]
    return "\n".join("| " + " | ".join(r) + " |" for r in rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", default=str(MAIN_JOB_GAIT / "design.toml"), help="design TOML")
    parser.add_argument("--gait", default=str(MAIN_JOB_GAIT / "gait.toml"), help="gait TOML")
    parser.add_argument("--steps", type=int, default=20, help="steps to walk in MuJoCo")
    parser.add_argument("--scale", type=float, default=1.0, help="factor on the fixed point's post-impact velocities")
    parser.add_argument("--write", action="store_true", help="write the agreement table into docs/interop.md")
    args = parser.parse_args(argv)
    if args.write:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import doc_blocks

        print(doc_blocks.rewrite(PAGE, {"mujoco-walk": agreement_table()}, SCRIPT, SOURCE))
        return 0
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
