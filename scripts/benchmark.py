"""Times the inner loop on this machine: the issue-11 table, today's (reference) route next to the compiled kernel.

Usage: ``python scripts/benchmark.py [--repeat N] [--main-job]``. Headless; prints one table
(per-call times, the reference route, the compiled route and their ratio) and the targets'
ratios. Every row is measured in this one run on this machine; the figures are measurements,
not tests (the README records them with the machine). The first call of the compiled kernel
in a fresh install compiles it (numba, cached on disk afterwards): the script reports that
time separately and measures everything else after a warm-up.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
from numba import njit
from scipy.integrate import solve_ivp

from biped_pin.dynamics.reduced import (
    PROX_ACCURACY,
    PROX_MAX_ITER,
    PROX_MU,
    reduced_dynamics,
    reduced_dynamics_reference,
    stance_contact,
)
from biped_pin.dynamics.tabulated import tabulate
from biped_pin.io.gait_toml import default_gait
from biped_pin.model.mjcf import biped_mjcf
from biped_pin.model.robot import configuration_jacobian
from biped_pin.model.robot_build import build_robot_model
from biped_pin.model.walker_build import paper_walker
from biped_pin.stability.certificate import FIXED_POINT_TOL, analyse_gait
from biped_pin.stability.poincare import find_fixed_point
from biped_pin.stability.start_state import initial_state
from biped_pin.stability.zero_dynamics import zero_dynamics
from biped_pin.walking import kernel as kn
from biped_pin.walking.compiled_simulation import packed_for
from biped_pin.walking.events import StepContext, evaluate_state
from biped_pin.walking.simulation import simulate
from biped_pin.walking.trajectory import SimulationOptions


def per_call(fn, repeat: int, inner: int = 1) -> float:
    """Best-of-``repeat`` wall time of ``fn()`` divided by ``inner`` [s]."""
    best = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best / inner


@njit(cache=True)
def _rhs_loop(re, im, par, alphas, binom, states, n):
    """n closed-loop evaluations inside compiled code (no Python call per evaluation)."""
    work, out = np.empty((3, kn.N_DYN)), np.empty(5)
    acc = 0.0
    for k in range(n):
        kn.closed_loop(re, im, par, alphas, binom, 0, states[k % states.shape[0]], work, out)
        acc += out[0]
    return acc


def _pinned_mujoco(mujoco, mjcf_text: str, dt: float):
    """The MJCF with the right foot pinned to the world, no contacts, stiff equality, RK4 (as tests/test_mjcf.py)."""
    root = ET.fromstring(mjcf_text)
    option = root.find("option")
    option.attrib.update(timestep=repr(dt), integrator="RK4", solver="Newton", tolerance="1e-12", iterations="200")
    ET.SubElement(option, "flag", {"contact": "disable"})
    foot = next(s for s in root.iter("site") if s.get("name") == "right_foot")
    ET.SubElement(
        root.find("equality"), "connect", {"name": "stance", "body1": "right_tibia", "anchor": foot.get("pos")}
    )
    root.find("default").find("equality").attrib.update(solref=f"{2 * dt!r} 1", solimp="0.9999 0.9999 0.001")
    return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))


def mujoco_matched(
    duration: float, tol: float
) -> tuple[float, float, float, int, object, np.ndarray, np.ndarray] | None:
    """(dt, wall time, max error, mj_step count, model, qpos0, qvel0) of MuJoCo's pinned passive
    motion at the largest dt in a halving ladder whose error against biped_pin's reduced dynamics
    is <= tol rad."""
    try:
        import mujoco
    except ImportError:
        return None
    robot = build_robot_model()
    text = biped_mjcf()
    ref = robot.reference
    qd0 = np.array([-0.8, -0.4])
    walker = paper_walker()

    def rhs(_t, x):
        return np.concatenate([x[2:], reduced_dynamics(walker, x[:2], x[2:], "right").acceleration(0.0)])

    sol = solve_ivp(
        rhs, (0.0, duration), [ref.q_i, ref.q_m, *qd0], method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True
    )
    for dt in (4e-4, 2e-4, 1e-4, 5e-5, 2.5e-5):
        m = _pinned_mujoco(mujoco, text, dt)
        d = mujoco.MjData(m)
        v = configuration_jacobian(robot, ref.q_i, ref.q_m) @ qd0
        for name, iv in robot.idx_v.items():
            d.qvel[m.joint(name).dofadr[0]] = v[iv]
        femur, crank = m.body("right_femur").id, m.joint("crank").qposadr[0]
        steps = int(round(duration / dt))
        qpos0, qvel0 = d.qpos.copy(), d.qvel.copy()
        err = 0.0
        for k in range(steps + 1):
            mujoco.mj_kinematics(m, d)
            rot = d.xmat[femur].reshape(3, 3)
            exp = sol.sol(d.time)[:2]
            err = max(err, abs(ref.q_i + d.qpos[crank] - exp[0]), abs(math.atan2(rot[2, 0], rot[0, 0]) - exp[1]))
            if k < steps:
                mujoco.mj_step(m, d)
        if err <= tol:

            def run(m=m, d=d, steps=steps, qpos0=qpos0, qvel0=qvel0):
                mujoco.mj_resetData(m, d)
                d.qpos[:], d.qvel[:] = qpos0, qvel0
                for _ in range(steps):
                    mujoco.mj_step(m, d)

            return dt, per_call(run, 3), err, steps, m, qpos0, qvel0
    return None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="best of N for each timing")
    parser.add_argument("--main-job", action="store_true", help="also time `biped-pin reproduce` (about 15 s)")
    parser.add_argument("--write-docs", action="store_true", help="write the table into docs/speed.md (inner-loop)")
    args = parser.parse_args(argv)
    load_before = os.getloadavg()
    rep = args.repeat
    rows: list[tuple[str, str, float | None, float | None]] = []

    walker = paper_walker()
    t = time.perf_counter()
    model = tabulate(walker)
    tab_time = time.perf_counter() - t
    gait = default_gait()
    constraint = gait.virtual_constraint(walker.design.geometry)
    zd = zero_dynamics(walker, model, constraint, "right")
    x0 = initial_state(model, constraint, gait, "right", zd)
    fast_opts = SimulationOptions(steps=10)
    ref_opts = replace(fast_opts, backend="scipy")

    t = time.perf_counter()
    simulate(walker, model, constraint, gait.controller, x0, "right", replace(fast_opts, steps=1))
    first_call = time.perf_counter() - t

    # pin.constraintDynamics on the full tree (closures + stance contact)
    rng = np.random.default_rng(0)
    states = np.column_stack([rng.uniform(-3, 3, 64), rng.uniform(-2, -1, 64), rng.normal(0, 3, (64, 2))])
    dyn = reduced_dynamics(walker, states[0, :2], states[0, 2:], "right")
    pm, pd = walker.model, walker.model.createData()
    models = pin.StdVec_RigidConstraintModel(list(walker.closures) + [stance_contact(walker, dyn.q_full, "right")])
    datas = pin.StdVec_RigidConstraintData([cm.createData() for cm in models])
    pin.initConstraintDynamics(pm, pd, models, datas)
    settings = pin.ProximalSettings(PROX_ACCURACY, PROX_MU, PROX_MAX_ITER)
    tau = np.zeros(pm.nv)
    t_cd = per_call(
        lambda: [
            pin.constraintDynamics(pm, pd, dyn.q_full, dyn.v_full, tau, models, datas, settings) for _ in range(200)
        ],
        rep,
        200,
    )
    rows.append(("pin.constraintDynamics (full tree, closures + contact)", "9-13 us", t_cd, None))

    mj = mujoco_matched(0.3, 1e-6)
    if mj is not None:
        rows.append((f"MuJoCo mj_step (pinned, RK4, dt = {mj[0]:g} s)", "8-12 us", mj[1] / mj[3], None))

    t_acc = per_call(lambda: [model.acceleration(s[:2], s[2:], 0.0, "right") for s in states], rep, len(states))
    rows.append(("TabulatedModel.acceleration (tabulated, Python)", "~30 us", t_acc, None))

    ctx = StepContext(walker, model, constraint, gait.controller, ref_opts)
    packed = packed_for(model, constraint, gait.controller, ref_opts, x0)
    t_rhs_ref = per_call(lambda: [evaluate_state(ctx, s, "right") for s in states], rep, len(states))
    n = 20000
    _rhs_loop(packed.re, packed.im, packed.par, packed.alphas, packed.binom, states, 10)
    t_rhs = per_call(
        lambda: _rhs_loop(packed.re, packed.im, packed.par, packed.alphas, packed.binom, states, n), rep, n
    )
    rows.append(("closed-loop RHS (controller + Bezier + dynamics + GRF)", "~140 us", t_rhs_ref, t_rhs))

    t_rd = per_call(lambda: [reduced_dynamics(walker, s[:2], s[2:], "right") for s in states[:8]], rep, 8)
    t_rd_ref = per_call(lambda: [reduced_dynamics_reference(walker, s[:2], s[2:], "right") for s in states[:8]], rep, 8)
    rows.append(("dynamics.reduced_dynamics (exact projection route)", "2.4-3.6 ms", t_rd_ref, t_rd))
    rows.append(("tabulated.tabulate (first call in this run)", "0.56-0.59 s", None, tab_time))
    t_tab = per_call(lambda: tabulate(walker), rep)
    # The general route: a walker without its design has no closed-form kinematics (per-sample solves).
    t_tab_ref = per_call(lambda: tabulate(replace(walker, design=None)), 2)
    rows.append(("tabulated.tabulate", "0.56-0.59 s", t_tab_ref, t_tab))

    t_walk_ref = per_call(lambda: simulate(walker, model, constraint, gait.controller, x0, "right", ref_opts), 1) / 10
    t_walk = per_call(lambda: simulate(walker, model, constraint, gait.controller, x0, "right", fast_opts), rep) / 10
    rows.append(("one closed-loop walking step (10-step walk / 10)", "~290 ms", t_walk_ref, t_walk))

    design = walker.design
    t_fp_ref = per_call(lambda: analyse_gait(design, gait, 2, options=SimulationOptions(backend="scipy")), 1)
    t_fp = per_call(lambda: analyse_gait(design, gait, 2), 2)
    rows.append(("analyse_gait: 2 steps + full-order fixed point + eigenvalues", "5.8 s", t_fp_ref, t_fp))
    an_ref = analyse_gait(design, gait, 2, options=SimulationOptions(backend="scipy"))
    an = analyse_gait(design, gait, 2)
    fp_ref = per_call(lambda: find_fixed_point(an_ref.return_map, an_ref.warm_start, tol=FIXED_POINT_TOL), 1)
    fp_only = per_call(lambda: find_fixed_point(an.return_map, an.warm_start, tol=FIXED_POINT_TOL), rep)
    rows.append(("  of which Newton fixed point + eigenvalues (find_fixed_point)", "-", fp_ref, fp_only))

    t_zd = per_call(lambda: zero_dynamics(walker, model, constraint, "right"), rep)
    t_zd_ref = per_call(lambda: zero_dynamics(walker, model, constraint, "right", compiled=False), 1)
    rows.append(("zero dynamics of one h_d (kappa, V_zero, delta_zero, zeta*, T)", "-", t_zd_ref, t_zd))

    if args.main_job:
        from biped_pin.app.cli.main import main as cli_main

        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            cli_main(["-q", "reproduce", "--out", str(Path(tmp) / "out")])
            rows.append(("main job (biped-pin reproduce)", "56 s", None, time.perf_counter() - t))

    def fmt(v: float | None) -> str:
        if v is None:
            return "-"
        return f"{v * 1e6:10.2f} us" if v < 1e-3 else (f"{v * 1e3:10.2f} ms" if v < 1.0 else f"{v:10.2f} s ")

    print(
        f"machine: {platform.processor() or platform.machine()}, {platform.system()} {platform.release()}, python {platform.python_version()}"
    )
    print(f"first compiled call in this process (load or compile of the numba cache): {first_call:.2f} s")
    print("issue: the figure recorded in issue 11 (same machine class, before this work; not measured here)")
    print(
        "reference: the reference route measured now (Python RHS, scipy solve_ivp, Pinocchio impact: backend='scipy'; "
        "reduced_dynamics_reference; tabulate without the closed-form kinematics; zero_dynamics(compiled=False))"
    )
    print("new: the default route now (compiled kernel, vectorised tabulation); ratio = reference / new")
    print(f"{'what':62s} {'issue':>12s} {'reference':>13s} {'new':>13s} {'ratio':>8s}")
    for name, issue, ref, new in rows:
        ratio = f"{ref / new:7.1f}x" if ref and new else ""
        print(f"{name:62s} {issue:>12s} {fmt(ref):>13s} {fmt(new):>13s} {ratio:>8s}")
    if args.write_docs:
        from speed_tables import Table, machine_line, write

        cells = tuple(
            (name.strip(), issue, fmt(ref).strip(), fmt(new).strip(), f"{ref / new:.1f}x" if ref and new else "")
            for name, issue, ref, new in rows
        )
        command = f"python scripts/benchmark.py --repeat {args.repeat}" + (" --main-job" if args.main_job else "")
        header = ("what", "issue", "reference", "new", "ratio")
        write(Table("inner-loop", "benchmark", machine_line(command, load_before), header, cells))
    print("targets (ratios measured above):")
    print(f"  closed-loop RHS / pin.constraintDynamics = {t_rhs / t_cd:.3f} (target <= 2)")
    print(f"  one walking step = {t_walk * 1e3:.2f} ms (target <= 3 ms)")
    if mj is not None:
        print(
            f"  MuJoCo, 0.3 s pinned passive motion at dt = {mj[0]:g} s (max error {mj[2]:.2g} rad <= 1e-6): "
            f"{mj[1] * 1e3:.1f} ms; one walking step / MuJoCo = {t_walk / mj[1]:.3f} (target <= 0.1)"
        )
    print(f"  fixed point + eigenvalues = {fp_only * 1e3:.0f} ms (target <= 100 ms)")
    print(
        f"  reduced_dynamics = {t_rd * 1e6:.0f} us, issue's 2.4-3.6 ms / it = {2.4e-3 / t_rd:.1f}-{3.6e-3 / t_rd:.1f}x (target >= 10x)"
    )
    print(f"  tabulate = {t_tab * 1e3:.0f} ms (target <= 50 ms)")
    print(f"  zero dynamics of one h_d = {t_zd * 1e3:.1f} ms (target <= 1 ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
