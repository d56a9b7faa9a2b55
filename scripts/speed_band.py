"""Both ends of the stable speed band of the paper's design, by bisection to +-0.01 m/s.

Usage: ``python scripts/speed_band.py [--masses fixed|free] [--low 0.30] [--high 0.70]``.
First the gait at the paper's request (0.49 m/s, 2 steps/s) is optimised with the femur and
tibia masses free; then, at the same step length, each end of the band is bracketed with those
masses held fixed (``--masses fixed``) or re-optimised at every rate (``--masses free``). Every
evaluation is a real sweep point (:func:`biped_pin.studies.gait_point.gait_point`). Prints
one JSON line per evaluation and a summary; headless, writes nothing.
"""

from __future__ import annotations

import argparse
import json
import time

from biped_pin import paper
from biped_pin.studies.executors import run_point
from biped_pin.studies.gait_point import gait_point
from biped_pin.studies.speed_band import band_end

_KEEP = (
    "walking_rate",
    "status",
    "reason",
    "spectral_radius",
    "peak_torque_Nm",
    "max_friction_ratio",
    "femur_mass_kg",
    "tibia_mass_kg",
    "elapsed_s",
)


def _log(rate: float, row: dict) -> None:
    print(json.dumps({k: row.get(k) for k in _KEEP}), flush=True)


def main_band(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--masses", choices=("fixed", "free"), default="fixed")
    parser.add_argument("--low", type=float, default=0.30)
    parser.add_argument("--high", type=float, default=0.70)
    parser.add_argument("--tol", type=float, default=0.01)
    parser.add_argument("--max-iter", type=int, default=10)
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    rate = paper.REFERENCE["walking_rate_mps"]
    start = run_point(gait_point, 0, {"walking_rate": rate}, {"masses": "free", "max_iter": args.max_iter}, None, None)
    _log(rate, start)
    params: dict[str, float] = {}
    base: dict[str, object] = {"masses": args.masses, "max_iter": args.max_iter}
    if args.masses == "fixed":
        params = {"femur_mass": start["femur_mass_kg"], "tibia_mass": start["tibia_mass_kg"]}
    ends = [band_end(gait_point, base, start, bound, args.tol, params, log=_log) for bound in (args.low, args.high)]
    for name, end in zip(("lower", "upper"), ends, strict=True):
        print(
            f"{name} end ({args.masses} masses): {end.rate:.3f} m/s (stable {end.stable_rate:.3f}, fails {end.failing_rate}): {end.limit}"
        )
    print(f"wall time {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main_band())
