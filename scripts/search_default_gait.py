#!/usr/bin/env python3
"""Re-finds and verifies the default gait of the paper's biped (biped_pin/data/paper_gait.toml).

    python scripts/search_default_gait.py                 # search (seeded) + verify, prints everything
    python scripts/search_default_gait.py --write         # ... and writes the gait into the package data
    python scripts/search_default_gait.py --verify-only   # only verify the shipped default gait

Headless, deterministic for a given ``--seed``, about 4 minutes on one core. Stages:

0. Impact physics at the step length (default the paper's 0.245 m): the impact matrix on the
   zero-dynamics surface, and why the surface cannot be impact-invariant with a monotonic h_d of
   degree <= 6 (the crank velocity is reversed by the impact).
1. Shape: seeded random Bezier shapes (degree 2..6, crank_progress strictly increasing), filtered
   by the zero dynamics (conditions (11), (13)) and one step exactly on the surface (computed
   torque from the fixed point); the score is the step's max |F_T/F_N| (its friction need
   without any post-impact transient). The best is polished by Nelder-Mead.
2. Controller: computed-torque gains (kp <= 2500) scanned on 6 steps; every step after the first
   carries the post-impact transient (y_dot^+ ~ 10 rad/s). Keep the gait with the lowest peak
   torque whose max |F_T/F_N| stays <= mu - margin.
3. Verification: ``--steps`` (35) steps at mu = 0.65 from the zero-dynamics fixed point: per-step
   speed, peak torque/power, max friction ratio, min normal force, convergence of the post-impact
   states to a period-one orbit; and the old provisional gait (cubic [0.1, 0.66], CT 400/40) for
   comparison.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from biped_pin.dynamics.tabulated import tabulate  # noqa: E402
from biped_pin.errors import BipedPinError  # noqa: E402
from biped_pin.io.gait_toml import default_gait  # noqa: E402
from biped_pin.mechanism.design import paper_design  # noqa: E402
from biped_pin.model.walker_build import paper_walker  # noqa: E402
from biped_pin.stability.zero_dynamics import impact_matrix, zero_dynamics  # noqa: E402
from biped_pin.walking.control import ComputedTorque  # noqa: E402
from biped_pin.walking.gait import Gait  # noqa: E402
from biped_pin.walking.simulation import simulate  # noqa: E402
from biped_pin.walking.trajectory import SimulationOptions  # noqa: E402

MU = 0.65
KP = 2500.0  # [1/s^2]: the top of the explored range; faster correction = less friction
KD0 = 150.0  # [1/s]: the shape-screening damping
GAIT_FILE = REPO / "biped_pin" / "data" / "paper_gait.toml"


class Setup:
    def __init__(self) -> None:
        self.design = paper_design()
        self.walker = paper_walker(self.design)
        self.model = tabulate(self.walker)
        self.geometry = self.design.geometry
        self.stance = self.walker.legs[0]

    def start_state(self, vc, z, theta_dot=None) -> np.ndarray:
        """On the surface y = 0, dy/dt = 0 at theta+; theta_dot from the zero-dynamics fixed point."""
        h, dh, _ = vc.evaluate(vc.theta_plus)
        if theta_dot is None:
            theta_dot = float(z.kappa[0] * z.sigma2()[0])
        return np.array([h, vc.theta_plus, dh * theta_dot, theta_dot])

    def run(self, gait: Gait, steps: int, mu: float = MU, samples: int = 401):
        vc = gait.virtual_constraint(self.geometry)
        z = zero_dynamics(self.walker, self.model, vc, samples=samples)
        if not (z.stable and math.isfinite(z.step_time)):
            return vc, z, None
        x0 = self.start_state(vc, z, gait.initial_theta_dot)
        tr = simulate(self.walker, self.model, vc, gait.controller, x0, options=SimulationOptions(steps=steps, mu=mu))
        return vc, z, tr


def steady_ratio(tr) -> float:
    return max(s.max_friction_ratio for s in tr.steps)


def nominal(setup: Setup, length: float, progress) -> dict | None:
    """One step exactly on the surface (CT from the fixed point): the gait's friction need."""
    progress = tuple(float(f) for f in progress)
    if any(not (0.0 < f < 1.0) for f in progress) or any(b <= a for a, b in zip(progress, progress[1:], strict=False)):
        return None
    gait = Gait("candidate", length, progress, ComputedTorque(400.0, 40.0))
    try:
        vc = gait.virtual_constraint(setup.geometry)
        if vc.monotonicity() <= 0.0:
            return None
        vc, z, tr = setup.run(gait, 1, mu=50.0)
    except BipedPinError:
        return None
    if tr is None or not tr.completed:
        return None
    s = tr.steps[0]
    return {
        "ratio": s.max_friction_ratio,
        "fn": s.min_normal_force,
        "T": z.step_time,
        "v": z.walking_rate,
        "d2": z.delta_zero_sq,
        "torque": s.peak_torque,
    }


def stage0(setup: Setup, length: float) -> None:
    gait = Gait("probe", length, (0.1, 0.66), ComputedTorque())
    vc = gait.virtual_constraint(setup.geometry)
    q_minus = np.array([vc.coefficients[-1], vc.theta_minus])
    delta, _ = impact_matrix(setup.walker, q_minus, setup.stance)
    span = abs(vc.span)
    need = -delta[0, 1] / delta[0, 0]
    print(f"== stage 0: impact physics at step length {length} m")
    print(f"theta+ = {vc.theta_plus:.4f} rad, theta- = {vc.theta_minus:.4f} rad, |span| = {span:.4f} rad")
    print(f"impact matrix (qd+ = Delta qd-): {np.array2string(delta, precision=4)}")
    print(
        f"on the surface qd- = (h'(theta-), 1) theta_dot-: dq_i+ = ({delta[0, 0]:.3f} h'- {delta[0, 1]:+.3f}) theta_dot-;"
        f" the crank keeps turning forwards after the impact only if h'(theta-) > {need:.1f}"
    )
    print(
        f"a monotonic Bezier of degree M has h'(theta-) = M pi (1 - f_last)/|span| < {math.pi / span:.2f} M"
        f" (<= {6 * math.pi / span:.1f} for M = 6): the post-impact velocity ratio dq_i+/dq_m+ is negative,"
        " h'(theta+) > 0, so the surface is never impact-invariant and every step starts with y_dot != 0."
    )


def transient_ratio(setup: Setup, length: float, progress, kd: float, steps: int) -> tuple[float, float]:
    """(max |F_T/F_N|, peak torque) over ``steps`` steps with CT(2500, kd); inf if it stops."""
    progress = tuple(float(f) for f in progress)
    if any(not (0.0 < f < 1.0) for f in progress) or any(
        b <= a + 1e-3 for a, b in zip(progress, progress[1:], strict=False)
    ):
        return math.inf, math.inf
    gait = Gait("candidate", length, progress, ComputedTorque(KP, float(kd)))
    try:
        _, _, tr = setup.run(gait, steps, mu=50.0)
    except BipedPinError:
        return math.inf, math.inf
    if tr is None or not tr.completed or min(s.min_normal_force for s in tr.steps) <= 0.0:
        return math.inf, math.inf
    return steady_ratio(tr), max(s.peak_torque for s in tr.steps)


def stage1(setup: Setup, length: float, rng: np.random.Generator, n_random: int, polish: int):
    print(f"\n== stage 1: shape search ({n_random} seeded random shapes, degree 2..6, then Nelder-Mead)")
    print(f"   score: max |F_T/F_N| over 3 steps with CT({KP:.0f}, {KD0:.0f}) (steps 2, 3 carry the impact transient)")
    scored = []
    times = []
    for _ in range(n_random):
        m = int(rng.integers(2, 7))
        progress = tuple(float(f) for f in np.round(np.sort(rng.uniform(0.01, 0.99, m - 1)), 3))
        r = nominal(setup, length, progress)
        if r is None or r["fn"] <= 0.0:
            continue
        times.append(r["T"])
        ratio, _ = transient_ratio(setup, length, progress, KD0, 3)
        scored.append((ratio, progress, r))
        print(f"   {str(list(progress)):42s} nominal {r['ratio']:.3f}  with transient {ratio:.3f}")
    if not scored:
        raise SystemExit("no shape walks one step on the surface")
    print(
        f"{len(times)} of {n_random} shapes walk one step on the surface; zero-dynamics step time "
        f"{min(times):.3f}..{max(times):.3f} s (the paper's 0.5 s is out of reach at this step length)"
    )
    ratio, progress, r = min(scored, key=lambda t: t[0])
    print(f"best random: crank_progress {list(progress)}: max |F_T/F_N| {ratio:.3f} (nominal {r['ratio']:.3f})")
    res = minimize(
        lambda x: transient_ratio(setup, length, x, KD0, 3)[0],
        np.array(progress),
        method="Nelder-Mead",
        options={"maxfev": polish, "xatol": 1e-3, "fatol": 1e-4},
    )
    polished = tuple(round(float(f), 3) for f in res.x)
    pr, _ = transient_ratio(setup, length, polished, KD0, 3)
    if pr < ratio:
        progress, ratio = polished, pr
    r = nominal(setup, length, progress)
    print(
        f"polished: crank_progress {list(progress)}: max |F_T/F_N| {ratio:.3f}; on the surface: nominal "
        f"{r['ratio']:.3f}, min F_N {r['fn']:.1f} N, T {r['T']:.3f} s, v {r['v']:.3f} m/s, delta_zero^2 {r['d2']:.4f}"
    )
    return progress


def stage2(setup: Setup, length: float, progress, margin: float, polish: int):
    cap = MU - margin
    print(
        f"\n== stage 2: controller. Peak torque ~ kd * y_dot+ / (b_1 - h' b_2) right after the impact, so find the"
        f" least kd (kp = {KP:.0f}) with max |F_T/F_N| <= {cap:.2f} over 6 steps (bisection), then polish shape and kd"
    )
    print("   kd     max|FT/FN|  peak torque [N m]")
    lo, hi = 40.0, 300.0
    r_hi = transient_ratio(setup, length, progress, hi, 6)
    print(f"   {hi:6.1f} {r_hi[0]:9.4f} {r_hi[1]:9.3f}")
    if r_hi[0] > cap:
        raise SystemExit(f"even kd = {hi} exceeds |F_T/F_N| = {cap}")
    for _ in range(7):
        mid = 0.5 * (lo + hi)
        r = transient_ratio(setup, length, progress, mid, 6)
        print(f"   {mid:6.1f} {r[0]:9.4f} {r[1]:9.3f}")
        lo, hi = (lo, mid) if r[0] <= cap else (mid, hi)
    kd = hi

    def cost(x):
        ratio, torque = transient_ratio(setup, length, x[:-1], math.exp(x[-1]), 6)
        return torque + 100.0 * max(0.0, ratio - cap) if math.isfinite(ratio) else 1e3

    x0 = np.array([*progress, math.log(kd)])
    res = minimize(cost, x0, method="Nelder-Mead", options={"maxfev": polish, "xatol": 1e-3, "fatol": 1e-3})
    cand = (tuple(round(float(f), 3) for f in res.x[:-1]), round(math.exp(float(res.x[-1])), 1))
    r = transient_ratio(setup, length, *cand, 6)
    base = transient_ratio(setup, length, progress, kd, 6)
    print(f"bisection: kd = {kd:.1f}: max |F_T/F_N| {base[0]:.4f}, peak torque {base[1]:.3f} N m")
    print(
        f"joint polish: crank_progress {list(cand[0])}, kd = {cand[1]}: max |F_T/F_N| {r[0]:.4f}, peak torque {r[1]:.3f} N m"
    )
    if r[0] <= cap and r[1] < base[1]:
        progress, kd = cand
    else:
        kd = round(kd, 1)
    print(f"chosen: crank_progress {list(progress)}, computed torque kp = {KP}, kd = {kd}")
    return progress, ComputedTorque(KP, kd)


def verify(setup: Setup, gait: Gait, steps: int, label: str) -> bool:
    print(
        f"\n== verify {label}: {gait.name}, step {gait.step_length} m, crank_progress {list(gait.crank_progress)},"
        f" {type(gait.controller).__name__}({gait.controller.kp}, {gait.controller.kd}), {steps} steps, mu = {MU}"
    )
    vc, z, tr = setup.run(gait, steps, samples=2001)
    print(
        f"zero dynamics: delta_zero^2 = {z.delta_zero_sq:.4f}, zeta2* = {z.zeta2_star:.4f}, step time {z.step_time:.4f} s,"
        f" speed {z.walking_rate:.4f} m/s, (11) {z.condition_11}, (13) {z.condition_13},"
        f" impact-invariance defect h'(theta+) - dq_i+/dq_m+ = {z.impact_invariance_defect:.3f}"
    )
    print(f"stop: {tr.reason.name} ({tr.reason.value}) {tr.detail}")
    n = len(tr.post_impact_states)
    print(f"steps walked: {n}")
    print("per step:  k  duration[s] speed[m/s] peak_u[N m] peak_P[W] max|FT/FN| min_FN[N] |impulse f_T/f_N|")
    for s in tr.steps:
        imp = abs(s.impulse[0] / s.impulse[1]) if math.isfinite(s.impulse[1]) else math.nan
        print(
            f"          {s.index:2d}  {s.duration:9.4f} {s.speed:9.4f} {s.peak_torque:10.3f} {s.peak_power:9.2f}"
            f" {s.max_friction_ratio:9.4f} {s.min_normal_force:9.3f} {imp:9.4f}"
        )
    diffs = np.max(np.abs(np.diff(tr.post_impact_states, axis=0)), axis=1) if n >= 2 else np.array([math.nan])
    if n >= 2:
        tail = diffs[-8:]
        rate = float(np.exp(np.mean(np.log(tail[1:] / tail[:-1])))) if np.all(tail > 0) else math.nan
        print("post-impact |x+_k - x+_(k-1)|: " + " ".join(f"{d:.1e}" for d in diffs))
        print(
            f"contraction per step ~ {rate:.3f}; fixed point x+* = {np.array2string(tr.post_impact_states[-1], precision=6)}"
        )
    converged = bool(n >= 2 and diffs[-1] < 1e-6)
    walks = tr.completed and n >= 30
    if tr.steps:
        print(
            f"totals: max |F_T/F_N| {max(s.max_friction_ratio for s in tr.steps):.4f}, min F_N "
            f"{min(s.min_normal_force for s in tr.steps):.3f} N, peak torque {max(s.peak_torque for s in tr.steps):.3f} N m,"
            f" peak power {max(s.peak_power for s in tr.steps):.2f} W; steady step {tr.steps[-1].duration:.4f} s at "
            f"{tr.steps[-1].speed:.4f} m/s"
        )
    print(f"RESULT {label}: walks {n} steps without a stop: {walks}; period-one convergence (< 1e-6): {converged}")
    return walks and converged


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--step-length", type=float, default=0.245)
    parser.add_argument("--random", type=int, default=60, help="random shapes in stage 1")
    parser.add_argument("--polish", type=int, default=25, help="Nelder-Mead evaluations in stage 1")
    parser.add_argument("--polish2", type=int, default=20, help="Nelder-Mead evaluations in stage 2")
    parser.add_argument("--margin", type=float, default=0.05, help="friction margin below mu in stage 2")
    parser.add_argument("--steps", type=int, default=35, help="steps of the verification")
    parser.add_argument("--write", action="store_true", help="write the found gait to biped_pin/data/paper_gait.toml")
    parser.add_argument("--verify-only", action="store_true", help="only verify the shipped default gait")
    args = parser.parse_args(argv)
    t0 = time.time()
    setup = Setup()
    if args.verify_only:
        ok = verify(setup, default_gait(), args.steps, "shipped default")
        print(f"({time.time() - t0:.0f} s)")
        return 0 if ok else 1
    rng = np.random.default_rng(args.seed)
    stage0(setup, args.step_length)
    progress = stage1(setup, args.step_length, rng, args.random, args.polish)
    progress, controller = stage2(setup, args.step_length, progress, args.margin, args.polish2)
    gait = Gait("paper_default", args.step_length, progress, controller)
    ok = verify(setup, gait, args.steps, "found gait")
    verify(setup, Gait("old_provisional", 0.245, (0.1, 0.66), ComputedTorque(400.0, 40.0)), 5, "old provisional gait")
    if args.write and ok:
        c = gait.controller
        GAIT_FILE.write_text(
            f"# Default gait of the paper's biped: found by scripts/search_default_gait.py (seed {args.seed}); "
            f"walks >= {args.steps} steps at mu = {MU} and converges to a period-one orbit.\n"
            'format = "biped_pin.gait/1"\n'
            'name = "paper_default"\n'
            f"step_length = {gait.step_length!r}  # [m]: the paper's step (its 0.49 m/s at 2 steps/s)\n\n"
            "[virtual_constraint]\n"
            f"crank_progress = [{', '.join(repr(f) for f in gait.crank_progress)}]\n\n"
            "[controller]\n"
            'type = "computed_torque"\n'
            f"kp = {c.kp!r}  # [1/s^2]\n"
            f"kd = {c.kd!r}  # [1/s]\n",
            encoding="utf-8",
        )
        print(f"wrote {GAIT_FILE}")
    print(f"({time.time() - t0:.0f} s)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
