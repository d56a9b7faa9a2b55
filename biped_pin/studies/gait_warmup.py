"""Warm-up of a process that will compute gait points (run once before local workers are forked).

A fresh process pays, at its first gait point, for loading the compiled kernels from numba's
cache and for tabulating the design's model (:func:`biped_pin.optimization.shooting.base_models`,
cached per process); :func:`warm_gait_point` pays both once, in the process that forks the
workers (:func:`biped_pin.studies.engine.run_sweep` ``warmup=``), so every worker starts warm.
It is serial time of every parallel run, so it computes as little as loads the most: one
evaluation and one gradient of the [base] point at the default start (the kernels of the
full-order verification, a tenth of a second to load, are left to the workers).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from biped_pin.optimization.shooting import evaluate
from biped_pin.optimization.shooting_gradients import shooting_gradients
from biped_pin.optimization.start import default_start
from biped_pin.studies.gait_point import point_problem


def warm_gait_point(base: Mapping[str, Any]) -> None:
    """Evaluates [base]'s own point and its gradient at the default start (results discarded).

    Raises:
        BipedPinError: [base] describes no valid problem (the points will report it too).
    """
    problem = point_problem({}, base)
    start = default_start(problem)
    evaluate(problem, start)
    shooting_gradients(problem, start)
