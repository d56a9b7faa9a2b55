"""How much disturbance the default gait survives: a robustness certificate on a small budget.

``biped-pin robustness --out DIR`` runs the full certificate (about 12 s); these settings walk
far fewer starts, so the limits are coarser. Writes nothing.

    python examples/robustness_study.py
"""

from __future__ import annotations

import biped_pin as bp
from biped_pin.stability.robustness import RobustnessSettings, robustness_certificate

settings = RobustnessSettings(
    steps=12,
    candidates=5,
    rounds=2,
    model_candidates=2,
    model_rounds=2,
    basin_size=3,
    sigmas=(0.0003,),
    mfpt_walks=4,
    mfpt_steps=10,
)
cert = robustness_certificate(bp.paper_design(), bp.default_gait(), settings)
print(f"spectral radius {cert.spectral_radius:.3f}")
for m in cert.margins:  # the largest disturbance of each kind that the gait survives
    beyond = "" if m.beyond is None else f" ({m.beyond:.4g} fails: {m.failure})"
    print(f"{m.kind}: {m.quantity} {m.limit:.4g}{beyond}")
print(f"basin slice: {100 * cert.basin.fraction:.0f} % of {settings.basin_size}^2 starts return to the orbit")
