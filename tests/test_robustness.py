"""The robustness certificate against independent references: the gait sensitivity norm's core against
its closed form and the explicit series, the MFPT estimator against 1/p of a walk that fails each
step with probability p, a step-down's impact against Pinocchio's impact map at the lowered guard,
a push against angular-momentum balance, the bisection's limits against direct rollouts just inside
and just outside, and the one-line errors of bad input.
"""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from biped_pin.dynamics.impact import impact_map
from biped_pin.dynamics.tabulated import tabulate
from biped_pin.errors import RobustnessError
from biped_pin.io.gait_toml import default_gait
from biped_pin.mechanism.design import paper_design
from biped_pin.model.walker_build import paper_walker
from biped_pin.stability.basin import CONVERGED, basin_slice
from biped_pin.stability.certificate import analyse_gait
from biped_pin.stability.disturbed_walks import WalkSetting, push_velocity_jump, survival
from biped_pin.stability.first_passage import FirstPassage, mfpt_estimate, random_floor, sigma_at_mfpt
from biped_pin.stability.gait_sensitivity import gait_sensitivities, gait_sensitivity_norm
from biped_pin.stability.robustness import RobustnessSettings, floquet_multipliers
from biped_pin.stability.robustness_margins import survivable_margins
from biped_pin.walking.rollout import OUT_TOUCHDOWN, Disturbances, rollout

# -- the gait sensitivity norm's core ------------------------------------------------------------


def test_gsn_of_a_scalar_map_is_its_closed_form() -> None:
    a, b, c, d = 0.6, 2.0, 0.5, 0.3
    norms = gait_sensitivity_norm([[a]], [b], [[c]], [d])
    assert norms[-1] == pytest.approx(math.sqrt(d**2 + (c * b) ** 2 / (1.0 - a**2)), rel=1e-13)
    assert gait_sensitivity_norm([[a]], [b], [[c]])[-1] == pytest.approx(abs(c * b) / math.sqrt(1 - a**2), rel=1e-13)


def test_gsn_of_a_linear_map_is_the_sum_of_its_response() -> None:
    rng = np.random.default_rng(4)
    a = rng.normal(size=(3, 3))
    a *= 0.8 / np.max(np.abs(np.linalg.eigvals(a)))  # spectral radius 0.8, not normal
    b, c, d = rng.normal(size=3), rng.normal(size=(2, 3)), rng.normal(size=2)
    response = [d] + [c @ np.linalg.matrix_power(a, k) @ b for k in range(400)]  # 0.8^400 ~ 1e-39
    per = np.sqrt(np.sum(np.square(response), axis=0))
    norms = gait_sensitivity_norm(a, b, c, d)
    np.testing.assert_allclose(norms[:-1], per, rtol=1e-11)
    assert norms[-1] == pytest.approx(math.sqrt(np.sum(per**2)), rel=1e-11)


def test_gsn_of_an_unstable_map_is_refused() -> None:
    with pytest.raises(RobustnessError, match="spectral radius 1.1 >= 1"):
        gait_sensitivity_norm([[1.1]], [1.0], [[1.0]])
    with pytest.raises(RobustnessError, match="do not fit"):
        gait_sensitivity_norm(np.eye(2), [1.0], [[1.0, 0.0]])


# -- the MFPT estimator ----------------------------------------------------------------------------


def _geometric_walks(rng, p, walks, steps):
    """Walks that fail each step with probability p: steps completed and whether they fell within K."""
    fall_step = rng.geometric(p, size=walks)  # the step that fails, 1, 2, ...
    fell = fall_step <= steps
    return np.where(fell, fall_step - 1, steps), fell


def test_mfpt_of_a_walk_failing_with_probability_p_is_one_over_p() -> None:
    rng = np.random.default_rng(11)
    p, steps = 0.02, 100  # MFPT 50 steps; ~13 % of the walks censored at K = 100
    done, fell = _geometric_walks(rng, p, 4000, steps)
    est = mfpt_estimate(done, fell, steps)
    assert 0.05 < 1.0 - fell.mean() < 0.25  # censoring acts
    assert est.mfpt == pytest.approx(1.0 / p, rel=0.04)
    assert est.mfpt_low < 1.0 / p < est.mfpt_high
    naive = np.mean(done[fell] + 1)  # ignoring the censored walks biases the MFPT low
    assert naive < 0.9 / p


def test_the_mfpt_interval_covers_one_over_p_about_95_percent_of_the_time() -> None:
    rng = np.random.default_rng(12)
    p, steps = 0.05, 30
    hits = [mfpt_estimate(*_geometric_walks(rng, p, 60, steps), steps).mfpt_low <= 1 / p for _ in range(400)]
    hits2 = [mfpt_estimate(*_geometric_walks(rng, p, 60, steps), steps) for _ in range(400)]
    cover = np.mean([e.mfpt_low <= 1 / p <= e.mfpt_high for e in hits2])
    assert 0.92 <= cover <= 0.98, cover
    assert np.mean(hits) > 0.95


def test_no_fall_gives_an_unbounded_mfpt_with_the_one_sided_bound() -> None:
    est = mfpt_estimate(np.full(10, 30), np.zeros(10, bool), 30)
    assert est.mfpt == math.inf and est.failures == 0
    assert est.mfpt_low == pytest.approx(1.0 / (1.0 - 0.05 ** (1.0 / 300)), rel=1e-12)  # ~100 steps


def test_the_sigma_at_the_level_is_interpolated_in_log_mfpt() -> None:
    def row(sigma, mfpt):
        return FirstPassage(sigma, 10, 100, 5, 100, 1 / mfpt, mfpt, mfpt / 2, mfpt * 2)

    crossing = sigma_at_mfpt((row(0.002, 100.0), row(0.001, 10_000.0)), 1000.0)
    assert crossing.sigma == pytest.approx(0.0015, rel=1e-12)
    assert sigma_at_mfpt((row(0.001, 10.0),), 1000.0).sigma is None


# -- bad input ---------------------------------------------------------------------------------------


def test_bad_input_is_a_one_line_named_error() -> None:
    with pytest.raises(RobustnessError, match="sigma: the floor's roughness must be .* >= 0, got -0.001"):
        random_floor(np.random.default_rng(0), -0.001, 2, 3)
    with pytest.raises(RobustnessError, match="settings.sigmas"):
        RobustnessSettings(sigmas=(0.001, -0.002))
    with pytest.raises(RobustnessError, match="settings.basin_theta_rate: must be a number > 0"):
        RobustnessSettings(basin_theta_rate=0.0)
    with pytest.raises(RobustnessError, match="settings: mass_error_max must be < 1"):
        RobustnessSettings(mass_error_max=1.0)
    with pytest.raises(RobustnessError, match="MFPT: expected one step count and one fall flag per walk"):
        mfpt_estimate(np.zeros(0), np.zeros(0, bool), 10)


# -- the default gait ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def gait():
    """The default gait's analysis and its survival setting (20 steps at rtol 1e-6, extremes every 2 ms)."""
    a = analyse_gait(paper_design(), default_gait(), 1)
    opts = replace(a.options, steps=20, rtol=1e-6, atol=1e-6)
    setting = WalkSetting(a.model, a.constraint, a.controller, a.stance, a.fixed_point.state, opts, 2e-3)
    return a, setting


def test_an_empty_basin_box_is_refused(gait) -> None:
    _, setting = gait
    with pytest.raises(RobustnessError, match="basin box: crank_rate_half_width must be .* > 0 .*got 0.0"):
        basin_slice(setting, 0.1, 0.0, 5, 1e-2)
    with pytest.raises(RobustnessError, match="basin box: size must be"):
        basin_slice(setting, 0.1, 0.1, 1, 1e-2)


def test_the_fixed_point_converges_in_its_basin_slice(gait) -> None:
    _, setting = gait
    b = basin_slice(setting, 0.2, 2.0, 3, 1e-2)
    assert b.cells.shape == (3, 3) and b.cells[1, 1] == CONVERGED
    assert 0.0 < b.fraction <= 1.0 and b.fraction == pytest.approx(np.mean(b.cells == CONVERGED))


def test_floquet_multipliers_exact_and_central_agree(gait) -> None:
    a, _ = gait
    f = floquet_multipliers(a.return_map, a.fixed_point.z)
    assert abs(f.exact[0]) == pytest.approx(a.fixed_point.spectral_radius, rel=1e-12)
    assert f.difference < 1e-6 and f.jacobian_difference < 1e-5, (f.difference, f.jacobian_difference)
    assert f.difference == pytest.approx(max(abs(x - y) for x, y in zip(f.exact, f.central, strict=True)), rel=1e-12)


def test_the_gait_sensitivity_of_a_push_at_a_phase(gait) -> None:
    """A push at a phase of the step: as the phase goes to 0 its (B, D) tend to the at-impact push's
    (A b, C b: the analytical route); at mid-step B predicts a real pushed walk's next post-impact
    deviation (linear to O(impulse^2)); a phase outside (0, 1) is refused."""
    a, setting = gait
    fp = a.fixed_point
    tight = replace(setting, options=replace(setting.options, rtol=1e-12, atol=1e-12))
    sens = gait_sensitivities(tight, a.return_map, fp.z, np.asarray(fp.jacobian), (1e-4, 0.5))
    names = [g.disturbance for g in sens]
    assert names == ["ground_height", "push", "push at 0.01 % of the step", "push at 50 % of the step", "mu"]
    at_impact, early, middle = sens[1], sens[2], sens[3]
    np.testing.assert_allclose(early.b, at_impact.b, rtol=2e-3, atol=1e-6)
    np.testing.assert_allclose(early.d, at_impact.d, rtol=2e-3, atol=1e-7)
    assert early.norm == pytest.approx(at_impact.norm, rel=2e-3)
    impulse, step_time = 0.01, float(a.orbit.steps[0].duration)
    r = tight.walk(
        np.asarray([fp.state]), Disturbances(push=[[[impulse, 0.0]]], push_time=[[0.5 * step_time]]), steps=1
    )
    post = r.post_impact_states[0, 0]
    dz = np.array([math.remainder(post[0] - fp.z[0], 2 * math.pi), post[2] - fp.z[1], post[3] - fp.z[2]])
    np.testing.assert_allclose(dz, impulse * middle.b, rtol=0.05, atol=1e-5)
    assert np.abs(middle.b - at_impact.b).max() > 1e-2  # a later push is another map
    with pytest.raises(RobustnessError, match="push_phases"):
        gait_sensitivities(tight, a.return_map, fp.z, np.asarray(fp.jacobian), (1.0,))
    with pytest.raises(RobustnessError, match="settings.push_phases"):
        RobustnessSettings(push_phases=(0.0, 0.5))


def test_the_gait_sensitivity_of_mu_and_of_each_mass_group(gait) -> None:
    """mu enters only the slip check: its B and D are measured zero. A mass group's model error (the
    plant's femur or tibia mass, the computed torque keeping the nominal model): B predicts the next
    post-impact deviation of a real one-step walk on a plant 1 % off (linear to O(1e-4))."""
    a, setting = gait
    fp = a.fixed_point
    tight = replace(setting, options=replace(setting.options, rtol=1e-12, atol=1e-12))
    design = paper_design()
    sens = {
        g.disturbance: g for g in gait_sensitivities(tight, a.return_map, fp.z, np.asarray(fp.jacobian), (), design)
    }
    assert list(sens) == ["ground_height", "push", "mu", "femur mass", "tibia mass"]
    assert sens["mu"].norm == 0.0 and not np.any(sens["mu"].b) and not np.any(sens["mu"].d)
    without = gait_sensitivities(tight, a.return_map, fp.z, np.asarray(fp.jacobian))
    assert [g.disturbance for g in without] == ["ground_height", "push", "mu"]  # no design: no plant to perturb
    for group in ("femur", "tibia"):
        m = design.masses
        plant = replace(design, masses=replace(m, **{group: 1.01 * getattr(m, group)}))
        own = replace(a.controller, model=a.model)
        walks = replace(tight, model=tabulate(paper_walker(plant)), controller=own)
        post = walks.walk(np.asarray([fp.state]), steps=1).post_impact_states[0, 0]
        dz = np.array([math.remainder(post[0] - fp.z[0], 2 * math.pi), post[2] - fp.z[1], post[3] - fp.z[2]])
        np.testing.assert_allclose(dz, 0.01 * sens[f"{group} mass"].b, rtol=0.05, atol=1e-6)
        assert sens[f"{group} mass"].norm > 0.0


def test_a_step_down_impact_is_pinocchios_impact_at_the_lowered_guard(gait) -> None:
    a, _ = gait
    depth = 0.004
    opts = replace(a.options, steps=1)
    r = rollout(
        a.model, a.constraint, a.controller, a.fixed_point.state, a.stance, opts, Disturbances(ground_height=-depth)
    )
    assert r.outcome[0, 0] == OUT_TOUCHDOWN
    pre, post = r.pre_impact_states[0, 0], r.post_impact_states[0, 0]
    foot, _ = a.model.point_state("swing_foot", pre[:2], pre[2:], None, a.stance)
    assert foot[1] == pytest.approx(-depth, abs=1e-9)  # touched down on the lowered guard
    ref = impact_map(a.walker, pre[:2], pre[2:], a.stance, method="pinocchio")
    np.testing.assert_allclose(post[:2], ref.q_after, atol=1e-8, rtol=0)
    np.testing.assert_allclose(post[2:], ref.qd_after, atol=1e-7, rtol=0)
    level = rollout(a.model, a.constraint, a.controller, a.fixed_point.state, a.stance, opts)
    assert np.max(np.abs(level.post_impact_states[0, 0] - post)) > 1e-3  # the step down acts


def test_a_push_changes_the_angular_momentum_by_its_moment(gait) -> None:
    a, _ = gait
    x = np.array(a.fixed_point.state)
    for impulse in (0.3, -0.7):
        jump = push_velocity_jump(a.model, x, a.stance, impulse)
        base, _ = a.model.point_state("base", x[:2], x[2:], None, a.stance)
        before = a.model.angular_momentum(x[:2], x[2:], a.stance)
        after = a.model.angular_momentum(x[:2], x[2:] + jump, a.stance)
        # r x iota about the stance foot, iota = (impulse, 0): x_b * 0 - z_b * impulse.
        assert after - before == pytest.approx(-base[1] * impulse, rel=1e-10), impulse


@pytest.mark.slow
def test_the_bisection_limits_survive_just_inside_and_fail_just_outside(gait) -> None:
    a, setting = gait
    settings = RobustnessSettings()
    margins = {m.kind: m for m in survivable_margins(setting, settings)}
    x = np.array(setting.state)
    push = push_velocity_jump(a.model, x, a.stance, 1.0)
    steps, mu0 = settings.steps, setting.options.mu

    def walk(kind: str, s: float):
        x0, ground, mu = x.copy(), np.zeros(steps), np.full(steps, mu0)
        if kind in ("step_up", "step_down"):
            ground[0] = s if kind == "step_up" else -s
        elif kind.startswith("push"):
            x0[2:] += (s if kind == "push_forward" else -s) * push
        else:
            mu[:] = mu0 - s
        r = setting.walk(x0, Disturbances(ground_height=ground[None], mu=mu[None]))
        return survival(r, x, settings.return_tol, mu[None])

    for kind in ("step_up", "step_down", "push_forward", "push_backward", "friction"):
        m = margins[kind]
        assert m.beyond is not None and m.failure, kind
        beyond = m.beyond if kind != "friction" else mu0 - m.beyond
        bracket = m.range_max / settings.candidates / (settings.candidates + 1) ** (settings.rounds - 1)
        assert 0.0 < beyond - m.magnitude <= bracket * (1 + 1e-9), (kind, m)
        inside, outside = walk(kind, m.magnitude), walk(kind, beyond)
        assert inside.survived[0], (kind, m, inside.failure)
        assert not outside.survived[0] and outside.failure[0] == m.failure, (kind, m, outside.failure)


@pytest.mark.slow
def test_the_robustness_command_writes_its_json_and_figure(tmp_path) -> None:
    import json

    out = tmp_path / "robust"
    proc = subprocess.run(
        [sys.executable, "-m", "biped_pin.app.cli.main", "robustness", "--out", str(out), "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    written = json.loads((out / "robustness.json").read_text())
    assert written["_generated"].startswith("generated by biped_pin") and "kind=robustness" in written["_generated"]
    assert (out / "basin.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    kinds = {m["kind"] for m in report["survival"]["margins"]}
    assert kinds == {
        "step_up",
        "step_down",
        "push_forward",
        "push_backward",
        "friction",
        "mass_heavier",
        "mass_lighter",
    }
    assert report["floquet"]["eigenvalue_difference"] < 1e-6
    assert 0.0 < report["basin"]["fraction_converged"] < 1.0
    assert [g["disturbance"] for g in report["gait_sensitivity"]] == [
        "ground_height",
        "push",
        *(f"push at {p:g} % of the step" for p in (25, 50, 75)),
        "mu",
        "femur mass",
        "tibia mass",
    ]


def test_the_robustness_command_checks_its_output_before_any_walk(tmp_path, capsys, monkeypatch) -> None:
    from biped_pin.app.cli.main import main
    from biped_pin.stability import robustness

    def forbidden(*args, **kwargs):
        raise AssertionError("the certificate ran although its output is refused")

    monkeypatch.setattr(robustness, "robustness_certificate", forbidden)
    user = tmp_path / "r" / "robustness.json"
    user.parent.mkdir()
    user.write_text("mine\n")
    assert main(["robustness", "--out", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(user) in err, err
    assert user.read_text() == "mine\n"
