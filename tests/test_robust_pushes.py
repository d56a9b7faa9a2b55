"""The robust preset's push scenarios walked, not extrapolated (slow): at the paper's request the robust gait,
solved with the scenarios just beyond the nominal gait's own survivable pushes, survives 20-step walks
from its fixed point with pushes the nominal gait does not survive, with the computed torque built from
the nominal model, and is still certified stable."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from biped_pin.app.main_job import MainJobSettings, solve_gait
from biped_pin.app.main_robust import robust_solve
from biped_pin.mechanism.design import paper_design
from biped_pin.optimization.find_gait import discover_gait
from biped_pin.optimization.robust import push_scenarios_from, robust_problem
from biped_pin.optimization.solve import OptimizationResult
from biped_pin.optimization.verify import verify
from biped_pin.stability.certificate import analyse_gait
from biped_pin.stability.disturbed_walks import WalkSetting, push_velocity_jump, survival
from biped_pin.stability.robustness import RobustnessSettings
from biped_pin.stability.robustness_margins import Margin, survivable_margins
from biped_pin.walking.trajectory import SimulationOptions

pytestmark = pytest.mark.slow

#: The certificate's walks (20 steps, back within 1e-2, rtol 1e-6), a bisection fine enough to
#: resolve the pushes to 2.5 mN s (1.6 N s / (8 x 9 x 9)).
SETTINGS = RobustnessSettings(candidates=8, rounds=3, push_max=1.6, step_up_max=0.03, step_down_max=0.08)


def _setting(result: OptimizationResult) -> WalkSetting:
    """The certificate's walks from the optimum's fixed point x*, its controller built from the nominal model."""
    assert result.gait is not None
    a = analyse_gait(result.design(), result.gait, 1, SimulationOptions(mu=result.problem.mu))
    assert a.fixed_point is not None and a.verdict == "stable", a.fixed_point_error
    opts = replace(a.options, steps=SETTINGS.steps, rtol=SETTINGS.rtol, atol=SETTINGS.rtol, mu=result.problem.mu)
    return WalkSetting(a.model, a.constraint, a.controller, a.stance, a.fixed_point.state, opts, SETTINGS.check_dt, 2)


def _pushes(setting: WalkSetting) -> dict[str, Margin]:
    return {m.kind: m for m in survivable_margins(setting, SETTINGS) if m.kind.startswith("push_")}


def _walk(setting: WalkSetting, push: float) -> str:
    """ "" when the 20-step walk with ``push`` [N s] at the body right after the first impact survives,
    else what failed."""
    x0 = np.asarray(setting.state, float).copy()
    x0[2:] += push_velocity_jump(setting.model, x0, setting.stance, push)
    walked = survival(setting.walk(x0[None, :]), setting.state, SETTINGS.return_tol, setting.options.mu)
    return walked.failure[0]


@pytest.fixture(scope="module")
def gaits() -> dict:
    settings = MainJobSettings()
    nominal = solve_gait(paper_design(), settings)
    assert nominal.success
    nominal_walks = _setting(nominal)
    limits = _pushes(nominal_walks)
    pushes = push_scenarios_from({k: (m.magnitude, m.beyond) for k, m in limits.items()})
    robust = discover_gait(robust_problem(nominal.problem, pushes), None, settings.max_iter, x0=nominal.point)
    return {
        "nominal": nominal,
        "nominal_walks": nominal_walks,
        "limits": limits,
        "pushes": pushes,
        "robust": robust,
        "robust_walks": _setting(robust),
    }


def test_the_robust_gait_is_certified_and_its_forward_scenario_binds(gaits):
    robust, pushes = gaits["robust"], gaits["pushes"]
    assert len(pushes) == 2 and pushes[0] > gaits["limits"]["push_forward"].beyond  # beyond the nominal's push
    assert robust.success
    assert "push0_friction" in robust.active_constraints()  # the pushed step slips at mu - margin without it
    assert verify(robust, steps=3).stable
    assert robust.evaluation.max_friction_ratio <= robust.problem.friction_limit + 1e-9
    assert robust.evaluation.cost > gaits["nominal"].evaluation.cost  # robustness is not free


def test_the_robust_gait_survives_a_forward_push_the_nominal_gait_does_not(gaits):
    push = gaits["limits"]["push_forward"].beyond  # the nominal's first failure of the bisection
    assert "CG3" in _walk(gaits["nominal_walks"], push)  # the pushed step slips
    assert _walk(gaits["robust_walks"], push) == ""
    assert _walk(gaits["robust_walks"], 1.1 * push) == ""  # and well beyond it


def test_the_backward_guard_keeps_the_nominal_gaits_backward_push(gaits):
    """The backward scenario is a guard, not an improvement: at this request no gait of the family near the
    nominal survives a backward push beyond the nominal's (measured by the helper's search: the largest
    backward CG1 margin at 0.44 N s over the feasible set is -0.028 with the forward scenario, -0.033 at the
    nominal; see docs/robustness.md). What the guard promises is walked: the robust gait survives the
    guard's push, and the nominal's last survivable backward push within 5 % of it."""
    guard = gaits["pushes"][1]
    assert guard < 0.0
    assert _walk(gaits["robust_walks"], guard) == ""
    nominal_limit = gaits["limits"]["push_backward"].magnitude
    assert _walk(gaits["robust_walks"], -0.95 * nominal_limit) == ""
    assert "CG1" in _walk(gaits["nominal_walks"], -gaits["limits"]["push_backward"].beyond)


def test_a_robust_problem_without_a_feasible_gait_says_so(gaits):
    """A push no gait of the request survives: no robust gait, and the reason names the scenarios and what binds."""
    robust, why = robust_solve(gaits["nominal"], (5.0,), max_iter=3)
    assert robust is None and why is not None
    assert why.startswith("no feasible gait with the margins and the push scenarios [5.0] N s") and "push0_" in why
