"""The paper's example design and its reported figures, written once (Sec. IV-B, IV-C, Fig. 6).

These are *references*: biped_pin computes every result and shows these numbers beside its
own, never in their place. :func:`biped_pin.mechanism.design.paper_design` builds the design
from :data:`GEOMETRY` and :data:`MASSES`.
"""

from __future__ import annotations

from types import MappingProxyType

#: File-name identifier of the paper's design.
DESIGN_NAME: str = "paper_biped"

#: Leg geometry of the paper's design (Sec. IV-B), keyed like :class:`~biped_pin.mechanism.geometry.LegGeometry`
#: [m, rad; branches +-1].
GEOMETRY = MappingProxyType(
    {
        "body_length": 0.080,
        "crank_length": 0.021,
        "crank_arm_length": 0.056,
        "alpha_mech": 5.97,
        "femur_coupler_length": 0.108,
        "femur_lever_length": 0.074,
        "femur_length": 0.248,
        "tibia_coupler_length": 0.192,
        "tibia_lever_length": 0.128,
        "tibia_length": 0.248,
        "femur_branch": 1,
        "tibia_branch": -1,
    }
)

#: Link masses of one mechanism of the paper's design (Sec. IV-B) [kg].
MASSES = MappingProxyType(
    {
        "body": 0.500,
        "crank": 0.130,
        "crank_arm": 0.350,
        "crank_web": 0.024,
        "femur_coupler": 0.068,
        "femur": 1.478,
        "tibia_coupler": 0.120,
        "tibia": 0.468,
    }
)

#: Friction coefficient of the paper's ground (IN1, Fig. 6) [-]; the default everywhere.
FRICTION_COEFFICIENT: float = 0.65

#: The paper's reported figures (Sec. IV-C) in SI units, keyed by what they measure.
REFERENCE = MappingProxyType(
    {
        "walking_rate_mps": 0.49,
        "steps_per_s": 2.0,
        "delta_zero_sq": 0.60,
        "zeta2_star": 0.76,
        "peak_torque_Nm": 3.6,
        "peak_power_W": 31.5,
        "friction_coefficient": FRICTION_COEFFICIENT,
        "total_mass_kg": 6.275,
    }
)

#: The paper's step length: walking rate / step rate = 0.245 m [m].
STEP_LENGTH: float = REFERENCE["walking_rate_mps"] / REFERENCE["steps_per_s"]


def reference(*keys: str) -> dict[str, float]:
    """The paper's figures named by ``keys`` (all of them when none is given), as a new dict."""
    return {k: REFERENCE[k] for k in keys or REFERENCE}
