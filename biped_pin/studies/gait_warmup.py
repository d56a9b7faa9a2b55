"""Warm-up of a process that will compute gait points (run once before local workers are forked).

A fresh process pays, at its first gait point, for loading the compiled kernels from numba's
cache and for tabulating the design's model (:func:`biped_pin.optimization.shooting.base_models`,
cached per process); :func:`warm_gait_point` pays both once, in the process that forks the
workers (:func:`biped_pin.studies.engine.run_sweep` ``warmup=``), so every worker starts warm.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from biped_pin.optimization.solve import optimize
from biped_pin.optimization.verify import verify
from biped_pin.studies.gait_point import point_problem


def warm_gait_point(base: Mapping[str, Any]) -> None:
    """One SLSQP iteration and a one-step verification of [base]'s own point (results discarded).

    Loads the kernels of the evaluation, of its gradients and of the full-order verification,
    and the [base] design's tabulated model, into this process.

    Raises:
        BipedPinError: [base] describes no valid problem (the points will report it too).
    """
    result = optimize(point_problem({}, base), max_iter=1)
    verify(result, steps=1)
