"""Push scenarios of eq. (18): the push's velocity jump against the walks' own and the Python route, the
scenario margins' exact gradients against central differences of evaluate(), the CG1 margin continued
through a reversal, the nominal problem unchanged without scenarios, the one-line errors, and the
robust preset's rule for its pushes."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from biped_pin.errors import OptimizationError
from biped_pin.optimization.problem import INEQUALITIES, GaitProblem
from biped_pin.optimization.push_scenarios import scenario_names
from biped_pin.optimization.robust import PUSH_FACTORS, ROBUST_MARGINS, push_scenarios_from, robust_problem
from biped_pin.optimization.scenarios import pushed_steps
from biped_pin.optimization.shooting import evaluate, scaled_models, step_options
from biped_pin.optimization.shooting_gradients import output_names, shooting_gradients
from biped_pin.optimization.start import default_start
from biped_pin.stability.disturbed_walks import push_velocity_jump
from biped_pin.walking.compiled_simulation import packed_for
from biped_pin.walking.kernel_door import push_jump_of
from biped_pin.walking.kernel_step import OUT_THETA, OUT_TOUCHDOWN
from biped_pin.walking.virtual_constraint import crank_progress_constraint

# Tight inner tolerances so that central differences resolve 1e-6 relative (as in test_shooting_gradients).
PROBLEM = GaitProblem(rtol=1e-12, atol=1e-12)
#: A forward and a backward push that the default start's pushed steps survive (both touch down).
PUSHES = (0.3, -0.4)


def _packed_post(problem: GaitProblem):
    point = default_start(problem)
    ev = evaluate(problem, point)
    constraint = crank_progress_constraint(problem.double_support(), point.crank_progress)
    _, model = scaled_models(problem, point)
    post = np.array(ev.post_impact_state)
    return packed_for(model, constraint, problem.controller, step_options(problem), post), model, post


def test_push_jump_door_is_the_kernel_jump_and_the_python_route_and_its_complex_step_is_its_derivative():
    packed, model, post = _packed_post(PROBLEM)
    real = push_jump_of(packed, PROBLEM.stance, post, (0.5, 0.0))
    cplx = push_jump_of(packed, PROBLEM.stance, post.astype(complex), (0.5, 0.0))  # the formula on complex numbers
    np.testing.assert_allclose(cplx.real, real, rtol=0.0, atol=1e-12)
    np.testing.assert_array_equal(real[:2], post[:2])
    jump = push_velocity_jump(model, post, PROBLEM.stance, 0.5)  # D^-1 J_b^T from the tables, in Python
    np.testing.assert_allclose(real[2:] - post[2:], jump, rtol=1e-9, atol=1e-12)
    direction = np.array([0.3, -0.2, 1.0, 0.5])
    eps, h = 1e-30, 1e-6
    d_cs = push_jump_of(packed, PROBLEM.stance, post + 1j * eps * direction, (0.5, 0.0)).imag / eps
    up = push_jump_of(packed, PROBLEM.stance, post + h * direction, (0.5, 0.0))
    down = push_jump_of(packed, PROBLEM.stance, post - h * direction, (0.5, 0.0))
    np.testing.assert_allclose(d_cs, (up - down) / (2 * h), rtol=1e-6, atol=1e-8)


def _outputs(problem: GaitProblem, x: np.ndarray, names: list[str]) -> np.ndarray:
    ev = evaluate(problem, x)
    merged = {"cost": ev.cost, **ev.residuals, **ev.margins}
    return np.array([merged[name] for name in names])


@pytest.mark.parametrize("moved", [False, True])
def test_scenario_gradients_equal_central_differences(moved):
    problem = replace(PROBLEM, push_scenarios=PUSHES)
    point = default_start(problem)
    if moved:
        point = replace(point, femur_mass=0.40, tibia_mass=0.25, theta_dot_minus=point.theta_dot_minus * 0.97)
    values, jac = shooting_gradients(problem, point)
    names = list(scenario_names(PUSHES))
    rows = [output_names(problem).index(n) for n in names]
    values, jac = values[rows], jac[rows]
    x = point.vector(problem)
    ref = _outputs(problem, x, names)
    np.testing.assert_allclose(values, ref, rtol=1e-9, atol=1e-9)  # evaluate()'s pushed steps

    def central(step: np.ndarray, h: float) -> np.ndarray:
        return (_outputs(problem, x + step, names) - _outputs(problem, x - step, names)) / (2 * h)

    for j in range(x.size):
        e = np.zeros(x.size)
        e[j] = 1e-5 * max(abs(x[j]), 0.1)
        fd = (4.0 * central(e / 2, e[j] / 2) - central(e, e[j])) / 3.0  # Richardson: a pushed F_N's h^2 term ~1e-5
        for row, name in enumerate(names):
            scale = np.abs(jac[row]).max()
            assert scale > 0.0, name
            assert abs(jac[row, j] - fd[row]) <= 1e-6 * scale, (name, j, jac[row, j], fd[row])


def test_cg1_margin_goes_on_linearly_through_the_reversal():
    """Backward pushes from just inside to well past the reversal of the pushed step (theta_dot reaches 0 and
    the kernel stops there): the margin keeps its slope (the zero dynamics' deficit), not a wall at -f^2/2."""
    pushes = tuple(-np.round(np.arange(0.52, 0.64, 0.02), 3))
    problem = replace(PROBLEM, push_scenarios=pushes)
    packed, _, post = _packed_post(problem)
    outcomes = [run.step.outcome for run in pushed_steps(problem, packed, post)]
    assert outcomes[0] == OUT_TOUCHDOWN and outcomes[-1] == OUT_THETA  # the range straddles the reversal
    ev = evaluate(problem, default_start(problem))
    cg1 = np.array([ev.margins[f"push{k}_cg1"] for k in range(len(pushes))])
    slopes = np.diff(cg1)
    assert np.all(slopes < 0.0)
    assert np.ptp(slopes) <= 0.1 * np.abs(slopes).mean(), slopes  # linear within 10 % across the reversal
    assert cg1[-1] < -0.5 * (0.2**2) - 2 * np.abs(slopes).mean()  # well below the floor's own -f^2/2


def test_no_scenarios_is_the_nominal_problem():
    point = default_start(PROBLEM)
    ev = evaluate(PROBLEM, point)
    assert tuple(ev.margins) == INEQUALITIES
    pushed = evaluate(replace(PROBLEM, push_scenarios=PUSHES), point)
    for name in INEQUALITIES:  # the scenarios add margins, they change none of the nominal step's
        assert pushed.margins[name] == ev.margins[name]
    assert pushed.cost == ev.cost
    assert set(pushed.margins) - set(ev.margins) == set(scenario_names(PUSHES))
    assert output_names(PROBLEM) == output_names(replace(PROBLEM, push_scenarios=()))


@pytest.mark.parametrize(
    ("pushes", "match"),
    [((0.0,), r"push_scenarios\[0\]: 0.0"), ((0.3, -12.0), r"push_scenarios\[1\]"), ("0.3", "tuple of impulses")],
)
def test_bad_push_scenarios_are_named_errors(pushes, match):
    with pytest.raises(OptimizationError, match=match):
        GaitProblem(push_scenarios=pushes)


def test_the_robust_presets_pushes_are_factors_of_the_nominal_brackets_middles():
    brackets = {"push_forward": (0.76, 0.78), "push_backward": (0.42, 0.44), "step_up": (0.01, 0.02)}
    forward, backward = push_scenarios_from(brackets)
    assert forward == pytest.approx(PUSH_FACTORS["push_forward"] * 0.77, rel=1e-12)
    assert backward == pytest.approx(-PUSH_FACTORS["push_backward"] * 0.43, rel=1e-12)
    # a direction whose whole range survived (no failure found) or that was not walked gets no scenario
    assert push_scenarios_from({"push_forward": (5.0, None), "push_backward": (0.42, 0.44)}) == (backward,)
    assert push_scenarios_from({}) == ()
    robust = robust_problem(PROBLEM, (forward, backward))
    assert robust.push_scenarios == (forward, backward) and robust.friction_margin == ROBUST_MARGINS["friction_margin"]
    assert robust_problem(PROBLEM).push_scenarios == ()
