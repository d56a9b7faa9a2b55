"""Warm-up of a process that will compute gait points (run once before local workers are forked).

A fresh process pays, at its first gait point, for loading the compiled kernels from numba's
cache and for tabulating the design's model (:func:`biped_pin.optimization.shooting.base_models`,
cached per process); :func:`warm_gait_point` pays both once, in the process that forks the
workers (:func:`biped_pin.studies.engine.run_sweep` ``warmup=``), so every worker starts warm.
It is serial time of every parallel run, so it computes as little as loads the most: one
evaluation and one gradient of the [base] point at the default start, and one step Jacobian of
the full-order return map from that evaluation's post-impact state (the verification's own
signature of :func:`~biped_pin.walking.kernel_sensitivity.step_derivative`). Every kernel
signature a point uses is then compiled or loaded here, once: on a cold cache, forked workers
would otherwise compile the same kernel at once, and numba's on-disk cache is not safe for
concurrent writers (numba issue #4807).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from biped_pin.optimization.shooting import evaluate, scaled_models
from biped_pin.optimization.shooting_gradients import shooting_gradients
from biped_pin.optimization.start import default_start
from biped_pin.studies.gait_point import point_problem
from biped_pin.walking.compiled_simulation import packed_for
from biped_pin.walking.kernel_sensitivity import step_jacobian
from biped_pin.walking.trajectory import SimulationOptions
from biped_pin.walking.virtual_constraint import crank_progress_constraint


def warm_gait_point(base: Mapping[str, Any]) -> None:
    """Evaluates [base]'s own point and its gradient at the default start (results discarded).

    Raises:
        BipedPinError: [base] describes no valid problem (the points will report it too).
    """
    problem = point_problem({}, base)
    start = default_start(problem)
    evaluation = evaluate(problem, start)
    shooting_gradients(problem, start)
    x0 = np.asarray(evaluation.post_impact_state, dtype=float)
    if not np.all(np.isfinite(x0)):
        return  # no step to differentiate: the workers load that signature themselves
    _, model = scaled_models(problem, start)
    constraint = crank_progress_constraint(problem.double_support(), start.crank_progress)
    options = SimulationOptions(steps=1, mu=problem.mu, check_contact=False, rtol=1e-12, atol=1e-12, sample_dt=0.1)
    packed = packed_for(model, constraint, problem.controller, options, x0)
    try:
        step_jacobian(packed, x0, problem.stance)
    except ValueError:
        pass  # the step ends without a touchdown: nothing was differentiated
