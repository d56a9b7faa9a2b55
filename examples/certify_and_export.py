"""Certify the paper's biped with the default gait, then export its model files.

Writes ``certify_and_export/`` with the URDFs, the loop-closure sidecars and an MJCF.

    python examples/certify_and_export.py
"""

from __future__ import annotations

from pathlib import Path

import biped_pin as bp

design = bp.paper_design()
gait = bp.default_gait()  # cubic h_d, computed torque; made for the paper's design
analysis = bp.analyse_gait(design, gait, steps=2)  # zero dynamics, 2 steps, full-order fixed point
report = bp.stability_report(analysis)
fp = analysis.fixed_point
print(f"{analysis.verdict}: spectral radius {fp.spectral_radius:.3f}, delta_zero^2 {report['delta_zero_sq']:.3f}")
print("full-order eigenvalue moduli:", ", ".join(f"{abs(e):.2e}" for e in fp.eigenvalues))

out = Path("certify_and_export")
bp.write_model_files(design, out, force=True)  # URDFs + closures sidecars
bp.write_mjcf(design, out / "paper_biped.xml", force=True)  # the loops as <connect> constraints
print("wrote", ", ".join(sorted(p.name for p in out.iterdir())))
