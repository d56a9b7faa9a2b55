"""Disturbances of a walk (biped_pin.walking.disturbances) on both routes and in the rollout, against
independent references: the rollout against ``simulate`` (compiled and scipy) with the same stop
reasons; a step-down's touchdown on the lowered guard and its post-impact state against Pinocchio's
impact map there; a push against the impulse-momentum balance (Pinocchio's centroidal momentum) and
a push in mid-step against the walk to that time, Pinocchio's push and a walk on; bad input.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from biped_pin.dynamics.impact import impact_map, push_map
from biped_pin.dynamics.reduced import angular_momentum_about
from biped_pin.errors import DisturbanceError, RobustnessError
from biped_pin.io.gait_toml import default_gait
from biped_pin.mechanism.design import paper_design
from biped_pin.stability.certificate import analyse_gait
from biped_pin.stability.disturbed_walks import WalkSetting, push_velocity_jump, survival
from biped_pin.stability.robustness import RobustnessSettings
from biped_pin.stability.robustness_margins import survivable_margins
from biped_pin.walking.disturbances import Disturbances, swing_reach
from biped_pin.walking.rollout import rollout
from biped_pin.walking.simulation import simulate
from biped_pin.walking.trajectory import StopReason

STATE_TOL = 1e-10  # [rad, rad/s] the routes and the rollout (the kernel's tables agree with Pinocchio to ~1e-12)
MOMENTUM_TOL = 1e-10  # [kg m/s, kg m^2/s] Pinocchio's momenta before and after a push

# Three steps each: (name, disturbances, expected stop).
CASES = (
    (
        "a push in mid-step, then a step down",
        Disturbances(push=[(0.02, 0.0), (0, 0), (0, 0)], push_time=[0.1, 0, 0], ground_height=[0, -0.004, 0]),
        StopReason.COMPLETED,
    ),
    (
        "a push backwards that unloads the foot",
        Disturbances(push=[(-1.5, 0.0)], push_time=0.05),
        StopReason.NORMAL_FORCE,
    ),
    ("a push backwards that slips", Disturbances(push=[(-3.0, 0.0)], push_time=0.2), StopReason.FRICTION),
    ("a push downwards at the second step's start", Disturbances(push=[(0, 0), (0.0, -3.0), (0, 0)]), None),
    (
        "a step down, a step up, mu per step and a velocity jump",
        Disturbances(
            ground_height=[-0.01, 0.005, 0.0], mu=[0.7, 0.65, 0.66], velocity_jump=[(0.05, 0.01), (0, 0), (0, 0)]
        ),
        StopReason.FRICTION,
    ),
    ("a slippery second step", Disturbances(mu=[0.65, 0.35, 0.65]), StopReason.FRICTION),
)


@pytest.fixture(scope="module")
def gait():
    """The default gait's analysis (plant, controller, fixed point x*)."""
    return analyse_gait(paper_design(), default_gait(), 1)


def _walk(a, disturbances, steps, backend="compiled", x0=None, stance=None):
    opts = replace(a.options, steps=steps, backend=backend)
    x = np.array(a.fixed_point.state) if x0 is None else x0
    return simulate(
        a.walker, a.model, a.constraint, a.controller, x, stance or a.stance, opts, disturbances=disturbances
    )


def _stacked(field: str, walks: int, steps: int, width: int | None) -> np.ndarray:
    """The CASES' ``field`` stacked into one rollout's (N, S[, 2]) schedule."""
    shape = (steps,) if width is None else (steps, width)
    default = 0.65 if field == "mu" else 0.0
    rows = [np.broadcast_to(np.asarray(getattr(d, field) or default, dtype=float), shape) for _, d, _ in CASES]
    assert len(rows) == walks
    return np.array(rows)


def _batch() -> Disturbances:
    n = len(CASES)
    return Disturbances(
        velocity_jump=_stacked("velocity_jump", n, 3, 2),
        mu=_stacked("mu", n, 3, None),
        ground_height=_stacked("ground_height", n, 3, None),
        push=_stacked("push", n, 3, 2),
        push_time=_stacked("push_time", n, 3, None),
    )


def _agree(result, n: int, traj) -> None:
    k = len(traj.post_impact_states)
    assert result.reasons[n] is traj.reason, (CASES[n][0], traj.detail)
    np.testing.assert_allclose(result.post_impact_states[n, :k], traj.post_impact_states, atol=STATE_TOL, rtol=0)
    for s in traj.steps:
        assert result.step_time[n, s.index] == pytest.approx(s.duration, abs=1e-10), (CASES[n][0], s.index)


def test_rollout_is_simulate_under_every_disturbance(gait) -> None:
    a = gait
    starts = np.tile(np.array(a.fixed_point.state), (len(CASES), 1))
    result = rollout(a.model, a.constraint, a.controller, starts, a.stance, replace(a.options, steps=3), _batch())
    for n, (name, dist, expected) in enumerate(CASES):
        traj = _walk(a, dist, 3)
        _agree(result, n, traj)
        if expected is not None:
            assert traj.reason is expected, (name, traj.detail)


@pytest.mark.parametrize("case", [0, 1, 4], ids=lambda n: CASES[n][0])
def test_the_reference_route_walks_the_same_disturbed_walk(gait, case: int) -> None:
    """scipy's solve_ivp, Pinocchio's impact and Pinocchio's push against the compiled kernel."""
    name, dist, expected = CASES[case]
    reference, compiled = _walk(gait, dist, 3, "scipy"), _walk(gait, dist, 3)
    assert reference.reason is compiled.reason is expected, (name, reference.detail, compiled.detail)
    assert len(reference.post_impact_states) == len(compiled.post_impact_states)
    np.testing.assert_allclose(reference.post_impact_states, compiled.post_impact_states, atol=STATE_TOL, rtol=0)
    for r, c in zip(reference.steps, compiled.steps, strict=True):
        assert r.duration == pytest.approx(c.duration, abs=1e-10), (name, r.index)
    heights = np.broadcast_to(np.asarray(dist.ground_height or 0.0, dtype=float), (3,))
    for walk in (reference, compiled):  # each stance foot stands on the ground its step touched down on
        for k in range(len(walk.steps)):
            z = walk.stance_foot_z[walk.step == k]
            assert np.all(z == pytest.approx(float(np.sum(heights[:k])), abs=1e-15)), (name, k)


def test_no_disturbance_is_todays_walk_bit_for_bit(gait) -> None:
    today = _walk(gait, None, 2)
    for none in (Disturbances(), Disturbances(push=0.0, push_time=0.3, ground_height=0.0, velocity_jump=0.0)):
        walked = _walk(gait, none, 2)
        assert np.array_equal(walked.post_impact_states, today.post_impact_states)
        assert np.array_equal(walked.t, today.t) and np.array_equal(walked.qd, today.qd)


def _swing_foot_world(walker, q: np.ndarray, stance: str) -> np.ndarray:
    model = walker.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, walker.configuration(float(q[0]), float(q[1]), stance))
    return np.array(data.oMf[walker.foot_frames[walker.other(stance)]].translation)[[0, 2]]


@pytest.mark.parametrize("backend", ["compiled", "scipy"])
def test_a_step_down_touches_down_on_the_lowered_guard_with_pinocchios_impact(gait, backend: str) -> None:
    a, height = gait, -0.01
    level = _walk(a, None, 1, backend)
    down = _walk(a, Disturbances(ground_height=height), 1, backend)
    assert down.completed and level.completed, down.detail
    pre = down.pre_impact_states[0]
    foot = _swing_foot_world(a.walker, pre[:2], a.stance)  # Pinocchio's forward kinematics, not the tables
    assert foot[1] == pytest.approx(height, abs=1e-9)
    assert np.max(np.abs(pre - level.pre_impact_states[0])) > 1e-3  # the guard did move
    assert down.steps[0].duration > level.steps[0].duration  # a lower floor is reached later
    direct = impact_map(a.walker, pre[:2], pre[2:], a.stance, method="pinocchio")
    assert direct.valid
    np.testing.assert_allclose(
        down.post_impact_states[0], np.concatenate([direct.q_after, direct.qd_after]), atol=1e-10
    )


def _momentum(walker, q_full: np.ndarray, v: np.ndarray) -> np.ndarray:
    model = walker.model
    data = model.createData()
    pin.centerOfMass(model, data, q_full, v)
    return float(data.mass[0]) * np.array(data.vcom[0])[[0, 2]]


def test_a_push_obeys_the_impulse_momentum_balance(gait) -> None:
    """Delta p = iota + Lambda (Lambda: the ground's impulse on the pinned stance foot) and
    Delta L about the stance foot = the moment of iota there (x_b iota_z - z_b iota_x, CCW), exactly."""
    a = gait
    x = np.array(a.fixed_point.state)
    iota = np.array([0.7, -0.4])
    r = push_map(a.walker, x[:2], x[2:], a.stance, iota)
    np.testing.assert_allclose(
        _momentum(a.walker, r.q_full, r.v_after) - _momentum(a.walker, r.q_full, r.v_before),
        iota + r.stance_impulse,
        atol=MOMENTUM_TOL,
    )
    moment = r.point[0] * iota[1] - r.point[1] * iota[0]
    change = angular_momentum_about(a.walker, r.q_full, r.v_after, (0.0, 0.0)) - angular_momentum_about(
        a.walker, r.q_full, r.v_before, (0.0, 0.0)
    )
    assert change == pytest.approx(moment, abs=MOMENTUM_TOL)
    assert np.linalg.norm(r.stance_impulse) > 0.1  # the foot's reaction is not negligible: the balance needs it
    # The tables' base point and angular momentum (sigma_2 = D_2 qd) tell the same story.
    base, _ = a.model.point_state("base", x[:2], x[2:], None, a.stance)
    np.testing.assert_allclose(r.point, base, atol=1e-10)
    sigma = a.model.angular_momentum(x[:2], r.qd_after, a.stance) - a.model.angular_momentum(x[:2], x[2:], a.stance)
    assert sigma == pytest.approx(moment, abs=MOMENTUM_TOL)
    # The kernel's push at the step's start (the trajectory's first sample) is Pinocchio's.
    walked = _walk(a, Disturbances(push=iota), 1)
    np.testing.assert_allclose(walked.qd[0], r.qd_after, atol=1e-10)
    horizontal = push_map(a.walker, x[:2], x[2:], a.stance, (1.0, 0.0)).qd_after - x[2:]
    np.testing.assert_allclose(horizontal, push_velocity_jump(a.model, x, a.stance, 1.0), atol=1e-10)


def test_a_push_in_mid_step_is_a_walk_to_it_the_push_and_a_walk_on(gait) -> None:
    a = gait
    at, iota = 0.1, np.array([0.02, 0.01])  # 0.1 s = 50 samples of 2 ms: on the undisturbed walk's grid
    undisturbed = _walk(a, None, 1)
    i = int(np.argmin(np.abs(undisturbed.t - at)))
    assert undisturbed.t[i] == at
    before = np.concatenate([undisturbed.q[i], undisturbed.qd[i]])
    after = np.concatenate([before[:2], push_map(a.walker, before[:2], before[2:], a.stance, iota).qd_after])
    rest = _walk(a, None, 1, x0=after)
    pushed = _walk(a, Disturbances(push=iota, push_time=at), 1)
    assert pushed.completed and rest.completed, pushed.detail
    np.testing.assert_allclose(pushed.post_impact_states[0], rest.post_impact_states[0], atol=1e-8)
    assert pushed.steps[0].duration == pytest.approx(at + rest.steps[0].duration, abs=1e-9)
    assert np.max(np.abs(pushed.post_impact_states[0] - undisturbed.post_impact_states[0])) > 1e-3  # it acted
    late = _walk(a, Disturbances(push=iota, push_time=1.0), 1)  # due after the touchdown: not applied
    assert np.array_equal(late.post_impact_states, undisturbed.post_impact_states)


def _one_line_error(run, match: str) -> None:
    with pytest.raises(DisturbanceError, match=match) as e:
        run()
    assert "\n" not in str(e.value)


def test_a_disturbance_outside_its_range_is_a_one_line_named_error(gait) -> None:
    a = gait
    reach = swing_reach(a.model)
    assert 0.2 < reach < 2.0  # the feet of a ~0.5 m leg
    x = np.array(a.fixed_point.state)
    bad = {
        "mu": (Disturbances(mu=[0.65, 0.0]), r"disturbances.mu: friction coefficients must be > 0, got 0.0 at walk 0"),
        "height": (
            Disturbances(ground_height=[0.0, -1.01 * reach]),
            r"ground_height: .* beyond the swing foot's reach",
        ),
        "push": (Disturbances(push=[(np.nan, 0.0), (0, 0)]), r"disturbances.push: non-finite value at walk 0, step 0"),
        "early": (Disturbances(push=(1.0, 0.0), push_time=-0.1), r"push_time: -0.1 s at walk 0, step 0 is outside"),
        "late": (Disturbances(push=(1.0, 0.0), push_time=[0.0, 2.5]), r"push_time: 2.5 s at walk 0, step 1"),
        "shape": (Disturbances(push=[1.0, 0.0, 0.0]), r"disturbances.push: expected numbers of shape \(1, 2, 2\)"),
    }
    for dist, match in bad.values():
        _one_line_error(lambda dist=dist: _walk(a, dist, 2), match)
        _one_line_error(lambda dist=dist: _walk(a, dist, 2, "scipy"), match)
    opts = replace(a.options, steps=2)
    _one_line_error(
        lambda: rollout(a.model, a.constraint, a.controller, np.tile(x, (3, 1)), a.stance, opts, Disturbances(mu=-0.1)),
        "mu: friction coefficients must be > 0",
    )


def test_the_biped_walks_a_slope_alike_on_both_routes(gait) -> None:
    """A slope is the model's (gravity in the ground frame: the guard, the friction cone and the
    impact stay in the slope's frame); both routes walk it alike, and downhill the steps are quicker."""
    a = gait
    opts = replace(a.options, steps=2)
    x = np.array(a.fixed_point.state)
    walks = {}
    for gamma_deg in (-1.0, 1.0):
        model = a.model.with_slope(np.radians(gamma_deg))
        pair = [
            simulate(a.walker, model, a.constraint, a.controller, x, a.stance, replace(opts, backend=b))
            for b in ("compiled", "scipy")
        ]
        assert pair[0].reason is pair[1].reason, [p.detail for p in pair]
        np.testing.assert_allclose(pair[0].post_impact_states, pair[1].post_impact_states, atol=STATE_TOL, rtol=0)
        walks[gamma_deg] = pair[0]
    assert walks[1.0].steps[0].duration < walks[-1.0].steps[0].duration


def test_the_push_margins_push_in_mid_step_when_asked(gait) -> None:
    """``RobustnessSettings.push_time`` > 0: the bisection's pushes are true pushes that far into the
    first step; its limits survive just inside and fail just outside in direct walks of such a push."""
    a = gait
    opts = replace(a.options, steps=8, rtol=1e-6, atol=1e-6)
    setting = WalkSetting(a.model, a.constraint, a.controller, a.stance, a.fixed_point.state, opts, 2e-3)
    at = 0.1
    settings = RobustnessSettings(
        push_time=at, push_max=0.5, step_up_max=0.01, step_down_max=0.01, rounds=3, candidates=4
    )
    margins = {m.kind: m for m in survivable_margins(setting, settings)}
    at_impact = {m.kind: m for m in survivable_margins(setting, replace(settings, push_time=0.0))}

    def walk(sign: float, s: float):
        push = np.zeros((1, 8, 2))
        push[0, 0, 0] = sign * s
        r = setting.walk(setting.starts(1), Disturbances(push=push, push_time=at))
        return survival(r, setting.state, settings.return_tol, opts.mu)

    for kind, sign in (("push_forward", 1.0), ("push_backward", -1.0)):
        m = margins[kind]
        assert m.beyond is not None and m.magnitude > 0.0, m
        assert m.magnitude != at_impact[kind].magnitude  # a push in mid-step is another disturbance
        inside, outside = walk(sign, m.magnitude), walk(sign, m.beyond)
        assert inside.survived[0], (kind, m, inside.failure)
        assert not outside.survived[0] and outside.failure[0] == m.failure, (kind, m, outside.failure)
    with pytest.raises(RobustnessError, match="settings.push_time: must be a number of seconds in"):
        RobustnessSettings(push_time=-0.1)
