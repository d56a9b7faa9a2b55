"""A step's summary (extremes of friction ratio, normal force, torque, power) does not depend on
the output sampling: the return map samples every 0.1 s, and the summary of its orbit step used
to miss the peaks (|F_T/F_N| 0.457 and min F_N 18.73 N for the default gait, where the dense orbit
has 0.598 and 18.57 N). Reference: the same orbit step resampled every 1 ms and every 0.1 ms, the
extremes taken here from the trajectory's own arrays (not through ``step_summary``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from biped_pin.io.gait_toml import default_gait
from biped_pin.mechanism.design import paper_design
from biped_pin.stability.certificate import MAP_SAMPLE_DT, analyse_gait, stability_report
from biped_pin.walking.simulation import simulate
from biped_pin.walking.trajectory import GRID_CONTACT_TOL, SUMMARY_DT, StopReason, grid_contact_breach


@pytest.fixture(scope="module")
def analysis():
    return analyse_gait(paper_design(), default_gait(), 2)


def _resampled(analysis, dt: float, backend: str = "compiled") -> dict[str, float]:
    a = analysis
    opts = replace(a.return_map.options, steps=1, sample_dt=dt, backend=backend)
    traj = simulate(a.walker, a.model, a.constraint, a.controller, a.fixed_point.state, a.stance, opts)
    assert traj.completed, traj.detail
    grf, u = traj.grf, traj.u
    return {
        "friction": float(np.max(np.abs(grf[:, 0] / grf[:, 1]))),
        "normal": float(np.min(grf[:, 1])),
        "torque": float(np.max(np.abs(u))),
        "power": float(np.max(np.abs(traj.power))),
    }


def _summary(step) -> dict[str, float]:
    return {
        "friction": step.max_friction_ratio,
        "normal": step.min_normal_force,
        "torque": step.peak_torque,
        "power": step.peak_power,
    }


def test_the_orbit_summary_is_dense_though_the_map_samples_every_tenth_of_a_second(analysis) -> None:
    assert analysis.return_map.options.sample_dt == MAP_SAMPLE_DT > 100 * SUMMARY_DT
    got = _summary(analysis.orbit_step)
    ms = _resampled(analysis, 1e-3)
    fine = _resampled(analysis, 1e-4)
    # The summary grid (0.5 ms) holds every 1 ms sample: its maxima are at least those of the 1 ms
    # resampling, and its minimum at most; the 1 ms and 0.5 ms grids differ by < 5e-4 in the ratio.
    assert got["friction"] >= ms["friction"] - 1e-12 and got["friction"] == pytest.approx(ms["friction"], abs=5e-4)
    assert got["normal"] <= ms["normal"] + 1e-9 and got["normal"] == pytest.approx(ms["normal"], abs=5e-3)
    # Against 0.1 ms: within 5e-5 in the ratio, 5e-3 N, and 1e-6 relative in torque and power.
    assert got["friction"] == pytest.approx(fine["friction"], abs=5e-5)
    assert got["normal"] == pytest.approx(fine["normal"], abs=5e-3)
    assert got["torque"] == pytest.approx(fine["torque"], rel=1e-6)
    assert got["power"] == pytest.approx(fine["power"], rel=1e-6)


def test_the_stability_report_carries_the_dense_extremes(analysis) -> None:
    report = stability_report(analysis)
    ms = _resampled(analysis, 1e-3)
    assert report["max_friction_ratio"] == pytest.approx(ms["friction"], abs=5e-4)
    assert report["min_normal_grf_N"] == pytest.approx(ms["normal"], abs=5e-3)
    assert report["peak_torque_Nm"] == pytest.approx(ms["torque"], rel=1e-6)


def test_a_walks_summary_is_the_same_at_any_output_sampling(analysis) -> None:
    a = analysis
    x0 = a.fixed_point.state
    coarse, dense = (
        simulate(a.walker, a.model, a.constraint, a.controller, x0, a.stance, replace(a.options, sample_dt=dt))
        for dt in (0.2, SUMMARY_DT)
    )
    assert len(coarse.steps) == len(dense.steps) == a.options.steps
    for c, d in zip(coarse.steps, dense.steps, strict=True):
        for key, value in _summary(c).items():
            assert value == pytest.approx(_summary(d)[key], rel=1e-9, abs=1e-12), (c.index, key)
        assert c.cost_u4 == pytest.approx(d.cost_u4, rel=1e-9), c.index


@pytest.mark.slow
def test_the_reference_route_summarises_on_the_same_grid(analysis) -> None:
    a = analysis
    opts = replace(a.return_map.options, steps=1, backend="scipy")
    traj = simulate(a.walker, a.model, a.constraint, a.controller, a.fixed_point.state, a.stance, opts)
    ref, got = _summary(traj.steps[0]), _summary(a.orbit_step)
    for key in ref:
        assert got[key] == pytest.approx(ref[key], rel=1e-6), key


@pytest.mark.parametrize("backend", ["compiled", "scipy"])
def test_a_friction_excursion_between_integrator_steps_stops_the_walk(analysis, backend) -> None:
    """At rtol 1e-12 the integrator's steps are milliseconds long, and the CG3 event is checked only at
    their ends: with mu 1e-4 below the orbit's peak ratio (an excursion of ~0.6 ms) the events stepped
    over it and the walk "completed". The summary grid catches it, on both routes, naming the grid."""
    a = analysis
    dense = replace(a.return_map.options, steps=1, sample_dt=1e-5, check_contact=False)
    traj = simulate(a.walker, a.model, a.constraint, a.controller, a.fixed_point.state, a.stance, dense)
    peak = float(np.max(np.abs(traj.grf[:, 0] / traj.grf[:, 1])))
    opts = replace(a.return_map.options, steps=1, mu=peak - 1e-4, backend=backend, check_contact=True)
    walk = simulate(a.walker, a.model, a.constraint, a.controller, a.fixed_point.state, a.stance, opts)
    assert walk.reason is StopReason.FRICTION and "summary grid" in walk.detail, walk.detail
    assert len(walk.post_impact_states) == 0  # stopped before the impact
    ok = replace(opts, mu=peak + GRID_CONTACT_TOL)  # inside the check's resolution: walks on
    assert simulate(a.walker, a.model, a.constraint, a.controller, a.fixed_point.state, a.stance, ok).completed


def test_the_grid_check_names_the_first_breach_and_keeps_its_resolution() -> None:
    t = np.array([0.0, 1e-3, 2e-3, 3e-3])
    fine = np.array([[1.0, 10.0], [6.0, 10.0], [6.5, 10.0], [1.0, 10.0]])
    assert grid_contact_breach(t, fine, 0.65) is None  # 0.65 exactly: on the bound, not over it
    assert grid_contact_breach(t, fine + [[0.0, 0.0], [0.0, 0.0], [5e-6, 0.0], [0.0, 0.0]], 0.65) is None
    reason, detail = grid_contact_breach(t, fine + [[0.0, 0.0], [0.0, 0.0], [1e-4, 0.0], [0.0, 0.0]], 0.65)
    assert reason is StopReason.FRICTION and "t = 0.0020 s" in detail
    lifted = fine.copy()
    lifted[1, 1] = -1e-3
    reason, detail = grid_contact_breach(t, lifted, 0.65)
    assert reason is StopReason.NORMAL_FORCE and "t = 0.0010 s" in detail
