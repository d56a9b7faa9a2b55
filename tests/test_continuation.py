"""Continuation to the request (homotopy in the step rate and friction, and in the design).

References: the stage schedule's definition (geometric step rate at the request's step length,
linear mu, linear lengths and masses), checked by hand at lambda = 1/2; feasibility of every
stage the march calls feasible, re-measured by an independent one-step evaluation; and the
full-order certificate (:func:`~biped_pin.optimization.verify.verify`) of a gait that only the
continuation finds.
"""

from __future__ import annotations

import math
import re
from dataclasses import replace

import pytest

from biped_pin.app.population import perturbed_designs
from biped_pin.mechanism.design import BipedDesign, paper_design
from biped_pin.optimization.continuation import (
    MarchSettings,
    anchors,
    continue_to_request,
    stage_problem,
)
from biped_pin.optimization.continuation_design import morph_design
from biped_pin.optimization.discovery import scan_family, with_design_bounds
from biped_pin.optimization.problem import GaitProblem
from biped_pin.optimization.shooting import evaluate


def test_a_stage_keeps_the_step_length_and_a_morph_is_linear():
    p = GaitProblem()  # 0.49 m/s at 2 steps/s: 0.245 m per step
    s = stage_problem(p, 3.0, 0.8)
    assert math.isclose(s.step_length, 0.245, rel_tol=1e-12) and math.isclose(s.walking_rate, 0.735, rel_tol=1e-12)
    assert s.mu == 0.8 and stage_problem(p, 2.0) is p
    paper = paper_design()
    g = paper.geometry
    target = replace(
        paper,
        geometry=replace(g, femur_length=g.femur_length * 1.1),
        masses=replace(paper.masses, femur=paper.masses.femur + 0.2),
    )
    half = morph_design(paper, target, 0.5)
    assert half is not None
    assert math.isclose(half.geometry.femur_length, 1.05 * g.femur_length, rel_tol=1e-12)
    assert math.isclose(half.masses.femur, paper.masses.femur + 0.1, rel_tol=1e-12)
    assert half.geometry.tibia_length == g.tibia_length
    flipped = replace(target, geometry=replace(target.geometry, tibia_branch=-g.tibia_branch))
    assert morph_design(paper, flipped, 0.5) is None  # other assembly branch: no path


def _perturbed(k: int) -> BipedDesign:
    design = perturbed_designs(17, seed=0)[k][2]
    assert isinstance(design, BipedDesign)
    return design


@pytest.mark.slow
def test_a_continuation_that_stops_short_says_how_far_it_got_measured():
    """Population leg perturbed_9 (measured: its periodic gaits take 0.22-0.31 s per step and
    none is feasible at 0.5 s): the march from its best family gait stops short of 2 steps/s."""
    problem = with_design_bounds(GaitProblem(design=_perturbed(9)))
    members = scan_family(problem)
    start = anchors(problem, members, count=1)[0]
    run = continue_to_request(problem, start, MarchSettings(max_stages=4))
    assert not run.reached and run.result is not None and run.blocked is not None
    # what the march calls feasible is feasible: re-measured by one independent step
    last = run.result.problem
    assert evaluate(last, run.result.point).feasible(last)
    assert last.steps_per_s == pytest.approx(run.reached_steps_per_s, rel=1e-12)
    assert math.isclose(last.step_length, problem.step_length, rel_tol=1e-12)
    assert last.steps_per_s > problem.steps_per_s  # the leg walks faster than asked
    line = run.diagnosis()
    named = re.search(r"reached ([0-9.]+) steps/s", line)
    assert named and float(named.group(1)) == pytest.approx(last.steps_per_s, rel=1e-3), line
    assert f"walks at >= {float(named.group(1)):.4g} steps/s" in line
    assert "binds, by" in line and "\n" not in line


@pytest.mark.slow
def test_the_nearest_request_the_continuation_names_is_a_gait_when_asked():
    """The paper leg with its masses fixed at 0.329 / 0.2 kg: its family's step times
    (0.37-0.54 s) put 2.7 steps/s inside its range, but no gait exists there (measured: the
    step-rate march stops near 2.46 steps/s, step_time binding). The request the diagnosis names
    is then asked by an independent route (no continuation) and is a feasible gait of eq. (18)
    (measured: its full-order walk then slips, CG3, so it is not certified: the diagnosis
    promises a feasible gait, not a stable one)."""
    from biped_pin.errors import NoFeasibleGaitError
    from biped_pin.optimization.find_gait import discover_gait

    fixed = (0.329, 0.2)
    with pytest.raises(NoFeasibleGaitError) as err:
        discover_gait(GaitProblem(walking_rate=0.245 * 2.7, steps_per_s=2.7, fixed_masses=fixed), max_iter=12)
    line = str(err.value)
    assert "this leg walks at <= " in line and "\n" not in line, line
    named = re.search(r"a feasible gait there\): --rate ([0-9.]+) --steps-per-s ([0-9.]+)", line)
    assert named, line
    rate, steps = float(named.group(1)), float(named.group(2))
    assert 2.0 < steps < 2.7 and rate == pytest.approx(0.245 * steps, rel=1e-3)
    found = discover_gait(GaitProblem(walking_rate=rate, steps_per_s=steps, fixed_masses=fixed), continuation=None)
    assert found.success and evaluate(found.problem, found.point).feasible(found.problem)
