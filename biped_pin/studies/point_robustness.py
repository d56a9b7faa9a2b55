"""A sweep point's robustness figures: a reduced robustness certificate of its certified gait, as row columns.

With ``robustness = true`` in a sweep's [base], every stable point's gait gets
:func:`~biped_pin.stability.robustness.robustness_certificate` at
:data:`~biped_pin.stability.robustness.REDUCED_ROBUSTNESS` (the population's reduced settings: each
survivable margin resolved to a twentieth of its range) on the point's floor mu, and its row the
columns of :data:`ROBUSTNESS_COLUMNS`: the survivable step down and up at the first touchdown [m],
the survivable pushes at the body along +x and -x [N s], the smallest mu it walks on, and the gait
sensitivity norms of a ground step [per m] and of a push [per N s]. Every walk is walked, with the
controller built from the point's model. A point that is not stable, or whose certificate fails,
keeps NaN there (the certificate's error is appended to the row's reason).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from biped_pin.errors import BipedPinError
from biped_pin.optimization.solve import OptimizationResult
from biped_pin.stability.robustness import REDUCED_ROBUSTNESS, robustness_certificate
from biped_pin.studies.table import ROBUSTNESS_COLUMNS

#: The columns (kind of the certificate's margin or sensitivity, the column).
_MARGINS: tuple[tuple[str, str], ...] = (
    ("step_down", "survives_step_down_m"),
    ("step_up", "survives_step_up_m"),
    ("push_forward", "survives_push_forward_Ns"),
    ("push_backward", "survives_push_backward_Ns"),
    ("friction", "survives_mu_min"),
)
_SENSITIVITIES: tuple[tuple[str, str], ...] = (("ground_height", "gsn_ground_height"), ("push", "gsn_push"))

if tuple(c for _, c in _MARGINS + _SENSITIVITIES) != ROBUSTNESS_COLUMNS:
    raise AssertionError("point_robustness: the columns must be studies.table.ROBUSTNESS_COLUMNS, in order")


def empty_robustness() -> dict[str, float]:
    """The columns of a point without a certificate."""
    return dict.fromkeys(ROBUSTNESS_COLUMNS, math.nan)


def robustness_columns(result: OptimizationResult, mu: float) -> tuple[dict[str, float], str]:
    """The columns of ``result``'s gait on a floor of friction ``mu``, and "" or why they are NaN."""
    if result.gait is None:
        return empty_robustness(), "no gait to certify"
    try:
        cert = robustness_certificate(result.design(), result.gait, replace(REDUCED_ROBUSTNESS, mu=mu), threads=1)
    except BipedPinError as e:
        return empty_robustness(), str(e)
    out: dict[str, Any] = empty_robustness()
    margins = {m.kind: m for m in cert.margins}
    for kind, column in _MARGINS:
        if kind in margins:
            out[column] = float(margins[kind].limit)
    sensitivities = {g.disturbance: g for g in cert.sensitivities}
    for name, column in _SENSITIVITIES:
        if name in sensitivities:
            out[column] = float(sensitivities[name].norm)
    return out, ""
