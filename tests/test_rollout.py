"""The batched rollout against the walk it batches: N calls of ``simulate`` (the compiled route, and
through it the reference route it is tested against), the same stop reasons (a completed walk, a
fall, a slip), bit-identical records on 1 and 2 threads, disturbances checked against a chain of
single-step simulations and a closed form (the touchdown height), and its one-line input errors.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from biped_pin.errors import RolloutError
from biped_pin.io.gait_toml import default_gait
from biped_pin.mechanism.design import paper_design
from biped_pin.stability.certificate import analyse_gait
from biped_pin.walking import rollout as rollout_module
from biped_pin.walking.rollout import OUT_NOT_WALKED, Disturbances, rollout
from biped_pin.walking.simulation import simulate
from biped_pin.walking.trajectory import StopReason

STATE_TOL = 1e-10  # [rad, rad/s] rollout vs simulate (the same kernel; the extremes' grids agree to ~1e-14 s)


@pytest.fixture(scope="module")
def gait():
    """The default gait's analysis (fixed point) and a batch of starts around it."""
    a = analyse_gait(paper_design(), default_gait(), 1)
    x = np.array(a.fixed_point.state)
    rng = np.random.default_rng(7)
    starts = np.tile(x, (6, 1))
    starts[1:, 2] += rng.normal(0.0, 0.3, 5)  # dq_i errors
    starts[1:, 3] *= 1.0 + rng.normal(0.0, 0.03, 5)
    starts[4, 3] = 0.25 * x[3]  # far too slow a crank: the walker trips (scuffs)
    return a, starts


def _simulate(a, x0, opts):
    return simulate(a.walker, a.model, a.constraint, a.controller, x0, a.stance, opts)


RECORDS = (
    "outcome",
    "post_impact_states",
    "pre_impact_states",
    "step_time",
    "step_length",
    "max_friction_ratio",
    "min_normal_force",
    "peak_torque",
    "peak_power",
    "cost_u4",
)


def _same(one, two) -> bool:
    """Every record equal bit for bit (NaN equal to NaN)."""
    return all(np.array_equal(getattr(one, name), getattr(two, name), equal_nan=True) for name in RECORDS)


def _compare(result, n, traj) -> None:
    k = len(traj.post_impact_states)
    assert result.reasons[n] is traj.reason, n
    assert result.steps_completed[n] == k, n
    np.testing.assert_allclose(result.post_impact_states[n, :k], traj.post_impact_states, atol=STATE_TOL, rtol=0)
    assert np.all(np.isnan(result.post_impact_states[n, k:])), n
    for s in traj.steps:
        i = s.index
        assert result.step_time[n, i] == pytest.approx(s.duration, abs=1e-10), (n, i)
        assert result.max_friction_ratio[n, i] == pytest.approx(s.max_friction_ratio, abs=1e-9), (n, i)
        assert result.min_normal_force[n, i] == pytest.approx(s.min_normal_force, abs=1e-8), (n, i)
        assert result.peak_torque[n, i] == pytest.approx(s.peak_torque, rel=1e-9), (n, i)
        assert result.peak_power[n, i] == pytest.approx(s.peak_power, rel=1e-9), (n, i)
        assert result.cost_u4[n, i] == pytest.approx(s.cost_u4, rel=1e-9), (n, i)
        if np.isfinite(s.length):
            assert result.step_length[n, i] == pytest.approx(s.length, abs=1e-12), (n, i)
    assert np.all(result.outcome[n, len(traj.steps) :] == OUT_NOT_WALKED), n


def test_rollout_is_n_simulations_with_their_stop_reasons(gait) -> None:
    a, starts = gait
    opts = replace(a.options, steps=4)
    mu = np.full((len(starts), 4), opts.mu)
    mu[5] = 0.35  # the last walk on a slippery floor: CG3
    result = rollout(a.model, a.constraint, a.controller, starts, a.stance, opts, Disturbances(mu=mu), threads=1)
    reasons = set()
    for n, x0 in enumerate(starts):
        traj = _simulate(a, x0, replace(opts, mu=float(mu[n, 0])))
        _compare(result, n, traj)
        reasons.add(traj.reason)
    falls = {StopReason.THETA_NOT_MONOTONIC, StopReason.SCUFF, StopReason.BASE_FALL}
    assert {StopReason.COMPLETED, StopReason.FRICTION} <= reasons and reasons & falls, reasons


def test_one_thread_and_two_give_the_same_records_bit_for_bit(gait) -> None:
    a, starts = gait
    many = np.repeat(starts, 6, axis=0)  # 36 walks: three blocks of 16
    opts = replace(a.options, steps=3)
    one, two = (rollout(a.model, a.constraint, a.controller, many, a.stance, opts, threads=t) for t in (1, 2))
    assert (one.threads, two.threads) == (1, 2)
    assert _same(one, two)


def test_a_velocity_jump_is_a_restart_from_the_jumped_state(gait) -> None:
    a, starts = gait
    opts = replace(a.options, steps=3)
    jump = np.zeros((1, 3, 2))
    jump[0, 0] = (-0.2, -0.02)  # after the first impact
    result = rollout(a.model, a.constraint, a.controller, starts[0], a.stance, opts, Disturbances(velocity_jump=jump))
    first = _simulate(a, starts[0], replace(opts, steps=1))
    x1 = np.array(first.post_impact_states[0])
    np.testing.assert_allclose(result.post_impact_states[0, 0], x1, atol=STATE_TOL, rtol=0)
    x1[2:] += jump[0, 0]
    stance = a.walker.other(a.stance)
    rest = simulate(a.walker, a.model, a.constraint, a.controller, x1, stance, replace(opts, steps=2))
    assert rest.completed and result.reasons[0] is StopReason.COMPLETED, rest.detail
    np.testing.assert_allclose(result.post_impact_states[0, 1:], rest.post_impact_states, atol=1e-9, rtol=0)
    assert np.max(np.abs(result.post_impact_states[0, 1] - first_undisturbed_step(a, opts))) > 1e-3  # it did act


def first_undisturbed_step(a, opts) -> np.ndarray:
    return np.array(_simulate(a, np.array(a.fixed_point.state), replace(opts, steps=2)).post_impact_states[1])


def test_the_swing_foot_touches_down_at_the_ground_height(gait) -> None:
    a, starts = gait
    opts = replace(a.options, steps=2)
    level = rollout(a.model, a.constraint, a.controller, starts[0], a.stance, opts)
    zero = rollout(a.model, a.constraint, a.controller, starts[0], a.stance, opts, Disturbances(ground_height=0.0))
    assert _same(level, zero)
    for height in (0.01, -0.01):
        r = rollout(a.model, a.constraint, a.controller, starts[0], a.stance, opts, Disturbances(ground_height=height))
        assert r.outcome[0, 0] == rollout_module.OUT_TOUCHDOWN, height
        # After the impact the old stance foot is the swing foot: it sits `height` below the new stance foot.
        x = r.post_impact_states[0, 0]
        new_stance = a.walker.other(a.stance)
        foot, _ = a.model.point_state("swing_foot", x[:2], x[2:], None, new_stance)
        assert foot[1] == pytest.approx(-height, abs=1e-9), height
        assert r.step_time[0, 0] != pytest.approx(level.step_time[0, 0], abs=1e-4), height  # earlier up, later down
    up = rollout(a.model, a.constraint, a.controller, starts[0], a.stance, opts, Disturbances(ground_height=0.01))
    assert up.step_time[0, 0] < level.step_time[0, 0]


def test_bad_input_is_one_line(gait, monkeypatch: pytest.MonkeyPatch) -> None:
    a, starts = gait
    opts = replace(a.options, steps=3)

    def run(x0, disturbances=None, **kw):
        return rollout(a.model, a.constraint, a.controller, x0, a.stance, opts, disturbances, **kw)

    with pytest.raises(RolloutError, match="N = 0"):
        run(np.zeros((0, 4)))
    bad = starts.copy()
    bad[2, 1] = np.nan
    with pytest.raises(RolloutError, match="walk 2 has a non-finite start"):
        run(bad)
    with pytest.raises(RolloutError, match=r"disturbances.mu: expected numbers of shape \(6, 3\)"):
        run(starts, Disturbances(mu=np.full(4, 0.6)))  # a schedule of the wrong length
    with pytest.raises(RolloutError, match="ground_height: non-finite value at walk 0, step 1"):
        run(starts, Disturbances(ground_height=[0.0, np.inf, 0.0]))
    with pytest.raises(RolloutError, match="threads"):
        run(starts, threads=0)
    monkeypatch.setattr(rollout_module, "MAX_BYTES", 1000)
    with pytest.raises(RolloutError, match="split the study"):
        run(starts)
