"""A leg fitted to a stride given as a CSV file, with the walker requirements as constraints.

Writes ``design_from_csv_stride/my_stride.csv`` (Winter's stride stands in for yours: columns
``phase,femur_deg,tibia_deg``) and ``design_from_csv_stride/design.toml``, the design to pass to
``biped-pin optimize --design`` or ``biped-pin reproduce --design``.

    python examples/design_from_csv_stride.py
"""

from __future__ import annotations

from pathlib import Path

import biped_pin as bp
from biped_pin.mechanism.design import paper_geometry, paper_masses
from biped_pin.mechanism.synthesis_walker import WalkerConstraints
from biped_pin.mechanism.target_gait_csv import save_target_csv
from biped_pin.mechanism.walker_requirements import length_scaled_masses

out = Path("design_from_csv_stride")
out.mkdir(exist_ok=True)
save_target_csv(bp.winter_target(), out / "my_stride.csv")  # your stride goes here

target = bp.load_target_csv(out / "my_stride.csv")
settings = bp.SynthesisSettings.fast(seed=0, walker=WalkerConstraints(step_length=0.245))
fit = bp.synthesize(target, settings)  # femur stage (eq. 15), then tibia stage (eq. 17)
print(f"femur RMS {fit.femur_rms_deg:.2f} deg, tibia RMS {fit.tibia_rms_deg:.2f} deg")

masses = length_scaled_masses(fit.geometry, paper_geometry(), paper_masses())  # mass per length kept
design = bp.BipedDesign(geometry=fit.geometry, masses=masses, name="my_stride_biped")
bp.save_design(design, out / "design.toml", force=True)
g = design.geometry
print(f"femur {g.femur_length:.3f} m, tibia {g.tibia_length:.3f} m -> {out / 'design.toml'}")
