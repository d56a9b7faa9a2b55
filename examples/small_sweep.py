"""A small sweep: one optimised and certified gait per walking rate, in this process.

The same spec as a TOML file runs with ``biped-pin sweep SPEC.toml --out DIR`` on local
processes or a Dask cluster (docs: *Sweeps and the cluster*). Writes ``small_sweep/``: the
journal ``rows.jsonl``, ``rates.csv`` and ``sweep.json``; rerunning skips the done points.

    python examples/small_sweep.py
"""

from __future__ import annotations

import math

from biped_pin.studies.engine import run_sweep
from biped_pin.studies.gait_point import gait_point
from biped_pin.studies.spec import parse_spec

spec = parse_spec(
    {
        "sweep": {"name": "rates"},
        "base": {"steps_per_s": 2.0, "mu": 0.65, "masses": "free", "max_iter": 10, "verify_steps": 2},
        "parameters": {"walking_rate": {"values": [0.47, 0.49, 0.51]}},
    },
    source="small_sweep.py",
)
result = run_sweep(spec, "small_sweep", gait_point, executor="serial")
for row in result.rows.values():
    radius = row["spectral_radius"]  # NaN when the point has no certified gait
    shown = f"{radius:.3f}" if math.isfinite(radius) else "-"
    print(f"{row['walking_rate']:.2f} m/s: {row['status']}, spectral radius {shown}")
print("table:", result.csv_path)
