"""Times the batched rollout on this machine: walking steps per second per core, 1 vs all threads, vs MuJoCo.

Usage: ``python scripts/benchmark_rollout.py [--walks N] [--steps S] [--repeat R] [--json PATH]``.
Headless; every figure is measured in this one run (the README records them with the machine).

* The walks: N starts around the paper gait's fixed point (seeded; small velocity errors, so that
  they all walk), S steps each, on level ground.
* Tolerances: the certificate's (integrator rtol = atol = 1e-12) and a *Monte Carlo* one, the
  loosest rtol of a ladder whose walk stays within 1e-6 (rad, rad/s) of the certificate-tolerance
  walk over S steps. Each at the step summaries' extremes grid (0.5 ms) and at a 2 ms grid.
* MuJoCo: its ``rollout`` (threads releasing the GIL) on the exported MJCF, the paper's biped with
  a foot pinned (no contact events: a cheaper problem than a walk), at the largest time step whose
  motion stays within 1e-6 rad of biped_pin's dynamics (as ``scripts/benchmark.py``), for the same
  seconds of motion as the rollout's walks, with the same number of threads.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
from dataclasses import replace
from pathlib import Path

import numpy as np
from benchmark import mujoco_matched, per_call
from speed_tables import Table, machine_line, write

from biped_pin.io.gait_toml import default_gait
from biped_pin.mechanism.design import paper_design
from biped_pin.stability.certificate import analyse_gait
from biped_pin.walking.rollout import rollout

MC_ERROR = 1e-6  # [rad, rad/s] the Monte Carlo tolerance's largest deviation over the walk


def _starts(state: np.ndarray, walks: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    starts = np.tile(state, (walks, 1))
    starts[:, 2] += rng.normal(0.0, 0.02, walks)
    starts[:, 3] *= 1.0 + rng.normal(0.0, 0.002, walks)
    return starts


def rollout_table(rows: list[dict], mujoco_row: dict | None, cores: int, machine: str) -> Table:
    """docs/speed.md's ``rollout`` table: each tolerance and extremes grid on 1 and on all threads,
    then MuJoCo's rollout of the same seconds of motion (when MuJoCo is installed)."""
    cells = [
        (
            r["tolerance"],
            f"{r['check_dt_s'] * 1e3:g} ms",
            f"{r['one_thread_s']:.2f} s",
            f"{r['all_threads_s']:.2f} s",
            f"{r['steps_per_s_per_core_all']:,.0f} ({r['steps_per_s_per_core_1']:,.0f})",
            f"{r['parallel_efficiency'] * 100:.0f} %",
        )
        for r in rows
    ]
    if mujoco_row is not None:
        cells.append(
            (
                f"MuJoCo `rollout`, foot pinned, dt = {mujoco_row['dt_s']:g} s",
                "",
                "",
                f"{mujoco_row['wall_s']:.2f} s",
                f"Monte Carlo, 2 ms grid / MuJoCo = {mujoco_row['ratio']:.3f}",
                "",
            )
        )
    header = (
        "tolerance",
        "extremes grid",
        "1 thread",
        f"{cores} threads",
        f"steps/s per core, {cores} threads (1 thread)",
        "efficiency",
    )
    return Table("rollout", "benchmark_rollout", machine, header, tuple(cells))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--walks", type=int, default=64, help="walks per batch")
    parser.add_argument("--steps", type=int, default=20, help="steps per walk")
    parser.add_argument("--repeat", type=int, default=3, help="best of N for each timing")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    parser.add_argument("--write-docs", action="store_true", help="write the rollout table into docs/speed.md")
    args = parser.parse_args(argv)
    load_before = os.getloadavg()
    cores = len(os.sched_getaffinity(0))
    a = analyse_gait(paper_design(), default_gait(), 1)
    starts = _starts(np.array(a.fixed_point.state), args.walks)
    base = replace(a.options, steps=args.steps)

    def run(opts, threads, check_dt=5e-4, x0=starts):
        return rollout(a.model, a.constraint, a.controller, x0, a.stance, opts, threads=threads, check_dt=check_dt)

    run(base, 1, x0=starts[:1])  # load (or compile) the kernel
    certificate = replace(base, rtol=1e-12, atol=1e-12)
    reference = run(certificate, 1, x0=starts[:2]).post_impact_states
    ladder = []
    for rtol in (1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5):
        got = run(replace(base, rtol=rtol, atol=rtol / 10), 1, x0=starts[:2]).post_impact_states
        ladder.append((rtol, float(np.nanmax(np.abs(got - reference))) if got.shape == reference.shape else math.inf))
    mc_rtol = max((r for r, e in ladder if e <= MC_ERROR), default=1e-10)
    monte_carlo = replace(base, rtol=mc_rtol, atol=mc_rtol / 10)

    rows = []
    for label, opts in (("certificate (rtol 1e-12)", certificate), (f"Monte Carlo (rtol {mc_rtol:g})", monte_carlo)):
        for check_dt in (5e-4, 2e-3):
            result = run(opts, 1, check_dt)
            walked = int(np.sum(result.outcome >= 0))
            seconds = float(np.nansum(result.step_time))
            one = per_call(lambda o=opts, c=check_dt: run(o, 1, c), args.repeat)
            many = per_call(lambda o=opts, c=check_dt: run(o, cores, c), args.repeat)
            rows.append(
                {
                    "tolerance": label,
                    "check_dt_s": check_dt,
                    "steps_walked": walked,
                    "seconds_of_motion": seconds,
                    "one_thread_s": one,
                    "all_threads_s": many,
                    "steps_per_s_per_core_1": walked / one,
                    "steps_per_s_per_core_all": walked / many / cores,
                    "parallel_efficiency": one / many / cores,
                }
            )

    mujoco_row = None
    mj = mujoco_matched(0.3, MC_ERROR)
    if mj is not None:
        import mujoco
        from mujoco import rollout as mj_rollout

        dt, model = mj[0], mj[4]
        seconds = rows[-1]["seconds_of_motion"]
        nstep = int(round(seconds / args.walks / dt))
        data = mujoco.MjData(model)
        data.qpos[:], data.qvel[:] = mj[5], mj[6]
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        state = np.empty(mujoco.mj_stateSize(model, spec))
        mujoco.mj_getState(model, data, state, spec)
        initial = np.tile(state, (args.walks, 1))
        datas = [mujoco.MjData(model) for _ in range(cores)]
        with mj_rollout.Rollout(nthread=cores) as pool:
            pool.rollout(model, datas, initial, nstep=nstep)
            t_mj = per_call(lambda: pool.rollout(model, datas, initial, nstep=nstep), args.repeat)
        ours = min(r["all_threads_s"] for r in rows if r["tolerance"].startswith("Monte") and r["check_dt_s"] == 2e-3)
        mujoco_row = {
            "dt_s": dt,
            "steps": nstep,
            "walks": args.walks,
            "threads": cores,
            "wall_s": t_mj,
            "ratio": ours / t_mj,
        }

    load = os.getloadavg()
    print(f"machine: {platform.processor() or platform.machine()}, {cores} cores, load {load[0]:.2f} {load[1]:.2f}")
    print(f"{args.walks} walks x {args.steps} steps of the paper's default gait (starts around its fixed point)")
    print("integrator tolerance ladder (largest deviation from the rtol 1e-12 walk over the walk):")
    for rtol, err in ladder:
        print(f"  rtol {rtol:7.0e}: {err:9.2e}{'  <- Monte Carlo tolerance' if rtol == mc_rtol else ''}")
    print(
        f"{'tolerance':28s} {'grid':>6s} {'1 thread':>10s} {f'{cores} threads':>10s} {'steps/s/core':>13s} {'(1)':>8s} {'eff.':>6s}"
    )
    for r in rows:
        print(
            f"{r['tolerance']:28s} {r['check_dt_s'] * 1e3:4.1f}ms {r['one_thread_s'] * 1e3:8.1f}ms "
            f"{r['all_threads_s'] * 1e3:8.1f}ms {r['steps_per_s_per_core_all']:13.0f} "
            f"{r['steps_per_s_per_core_1']:8.0f} {r['parallel_efficiency'] * 100:5.0f}%"
        )
    if mujoco_row is not None:
        print(
            f"MuJoCo rollout, same seconds of motion ({args.walks} x {mujoco_row['steps']} steps at dt = "
            f"{mujoco_row['dt_s']:g} s, {cores} threads, foot pinned): {mujoco_row['wall_s'] * 1e3:.1f} ms; "
            f"biped_pin (Monte Carlo, 2 ms grid) / MuJoCo = {mujoco_row['ratio']:.3f} (target <= 0.1)"
        )
    if args.write_docs:
        command = (
            f"python scripts/benchmark_rollout.py --walks {args.walks} --steps {args.steps} --repeat {args.repeat}"
        )
        write(rollout_table(rows, mujoco_row, cores, machine_line(command, load_before)))
    if args.json:
        record = {"cores": cores, "load": load, "ladder": ladder, "rows": rows, "mujoco": mujoco_row}
        Path(args.json).write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
