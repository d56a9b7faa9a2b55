"""Kinematic synthesis (paper Sec. II-B, IV-A): recovery of a known linkage, the Winter fit,
buildability of every accepted candidate, and the Fig. 3-style plot.

Tolerances: recovered angles within 0.01 deg (observed ~5e-7 deg), lengths within 1e-4 m
(observed ~2e-7 m), offsets within 1e-4 rad. The Winter bounds are the measured fit
(fast settings: femur RMS 0.82 / max 2.03 deg, tibia RMS 5.79 / max 12.6 deg) plus a margin.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from biped_pin.errors import SynthesisError
from biped_pin.mechanism import synthesis as syn
from biped_pin.mechanism import synthesis_objectives as objectives
from biped_pin.mechanism.assembly import check_assembly, closure_margins
from biped_pin.mechanism.design import paper_geometry
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.synthesis import synthesize
from biped_pin.mechanism.synthesis_objectives import (
    PENALTY,
    SynthesisBounds,
    SynthesisSettings,
    generated_angles,
    stride_crank_angle,
)
from biped_pin.mechanism.synthesis_offsets import fit_offsets
from biped_pin.mechanism.synthesis_result import SynthesisResult
from biped_pin.mechanism.target_gait import TargetGait
from biped_pin.mechanism.target_gait_csv import winter_target

LENGTH_TOL = 1e-4  # [m]
ANGLE_FIT_TOL_DEG = 0.01
OFFSET_TOL = 1e-4  # [rad]

# Measured with SynthesisSettings.fast() on the Winter stride, plus a margin [deg].
WINTER_BOUNDS_DEG = {"femur_rms": 1.0, "femur_max": 2.5, "tibia_rms": 6.5, "tibia_max": 14.0}


def _paper_target(phi0: float, pitch: float, n: int = 200) -> TargetGait:
    phase = np.arange(n) / n
    femur, tibia = generated_angles(paper_geometry(), phi0, pitch, phase)
    return TargetGait(phase, femur, tibia, source=f"paper design, phi0={phi0}, pitch={pitch}")


def _angle_dist(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2 * math.pi))


@pytest.fixture(scope="module")
def winter_fit() -> SynthesisResult:
    return synthesize(winter_target(), SynthesisSettings.fast())


# ----------------------------------------------------------------------------- generated angles


def test_generated_angles_close_both_loops_independently() -> None:
    """The generated femur/tibia angles satisfy loops (14) and (16), rebuilt here from scratch."""
    g = paper_geometry()
    phi0, pitch = 0.7, 0.1
    phase = np.linspace(0.0, 1.0, 50)
    femur, tibia = generated_angles(g, phi0, pitch, phase)
    assert np.all((-np.pi <= femur) & (femur < np.pi)) and np.all((-np.pi <= tibia) & (tibia < np.pi))
    q = phi0 - 2 * np.pi * phase  # clockwise crank
    th_m, th_9 = femur - pitch, tibia - pitch  # body frame
    unit = lambda a: np.stack([np.cos(a), np.sin(a)], axis=-1)  # noqa: E731
    b = np.array([g.body_length, 0.0])
    c = g.crank_length * unit(q)
    d = b + g.femur_lever_length * unit(th_m)
    np.testing.assert_allclose(np.linalg.norm(d - c, axis=-1), g.femur_coupler_length, atol=1e-12)
    k = b + g.femur_length * unit(th_m)
    f = k - g.tibia_lever_length * unit(th_9)
    e = g.crank_arm_length * unit(q + g.alpha_mech)
    np.testing.assert_allclose(np.linalg.norm(f - e, axis=-1), g.tibia_coupler_length, atol=1e-12)
    # The paper's branches: D left of B -> C (femur +1), F right of K -> E (tibia -1).
    cross = lambda u, v: u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]  # noqa: E731
    assert np.all(cross(c - b, d - b) > 0)
    assert np.all(cross(e - k, f - k) < 0)


def test_crank_turns_clockwise_one_turn_per_stride() -> None:
    q = stride_crank_angle(1.0, np.array([0.0, 0.25, 0.5, 1.0]))
    np.testing.assert_allclose(q, [1.0, 1.0 - np.pi / 2, 1.0 - np.pi, 1.0 - 2 * np.pi], atol=1e-15)


# ----------------------------------------------------------------------------- recovery


@pytest.mark.parametrize(("phi0", "pitch", "window"), [(4.0, -0.2, "stride"), (1.0, 0.15, "stance")])
def test_synthesis_recovers_the_paper_linkage(phi0: float, pitch: float, window: str) -> None:
    g = paper_geometry()
    result = synthesize(_paper_target(phi0, pitch), SynthesisSettings.fast(window=window))
    assert result.femur_max_deg < ANGLE_FIT_TOL_DEG, result.summary()
    assert result.tibia_max_deg < ANGLE_FIT_TOL_DEG, result.summary()
    for name, value in g.lengths().items():
        got = result.geometry.lengths()[name]
        assert abs(got - value) < LENGTH_TOL, f"{name}: {got} vs paper {value} (window {window})"
    assert _angle_dist(result.geometry.alpha_mech, g.alpha_mech) < OFFSET_TOL
    # No symmetry for a fixed crank direction: the paper's branches are the ones found.
    assert (result.geometry.femur_branch, result.geometry.tibia_branch) == (g.femur_branch, g.tibia_branch)
    assert _angle_dist(result.phi0, phi0) < OFFSET_TOL
    assert 0.0 <= result.phi0 < 2 * np.pi
    assert abs(result.body_pitch0 - pitch) < OFFSET_TOL


def test_fit_offsets_recovers_phase_and_pitch_of_a_known_leg() -> None:
    result = fit_offsets(paper_geometry(), _paper_target(2.5, -0.3))
    assert _angle_dist(result.phi0, 2.5) < 1e-7
    assert abs(result.body_pitch0 + 0.3) < 1e-7
    assert result.femur_max_deg < 1e-5 and result.tibia_max_deg < 1e-5
    assert result.geometry == paper_geometry()


# ----------------------------------------------------------------------------- Winter


def test_winter_fit_errors_finite_and_bounded(winter_fit: SynthesisResult) -> None:
    errors = winter_fit.summary()["errors_deg"]
    for key, bound in WINTER_BOUNDS_DEG.items():
        assert math.isfinite(errors[key]) and 0.0 < errors[key] < bound, (key, errors)


def test_winter_errors_are_dense_grid_errors(winter_fit: SynthesisResult) -> None:
    """Recompute the reported errors on an independent grid from the returned geometry."""
    r = winter_fit
    phase = (np.arange(4000) + 0.5) / 4000
    femur, tibia = generated_angles(r.geometry, r.phi0, r.body_pitch0, phase)
    wrap = lambda a: (a + np.pi) % (2 * np.pi) - np.pi  # noqa: E731
    e_f = np.degrees(wrap(femur - r.target.femur_at(phase)))
    e_t = np.degrees(wrap(tibia - r.target.tibia_at(phase)))
    assert math.sqrt(np.mean(e_f**2)) == pytest.approx(r.femur_rms_deg, abs=1e-3)
    assert math.sqrt(np.mean(e_t**2)) == pytest.approx(r.tibia_rms_deg, abs=1e-3)
    assert np.max(np.abs(e_f)) == pytest.approx(r.femur_max_deg, abs=2e-2)
    assert np.max(np.abs(e_t)) == pytest.approx(r.tibia_max_deg, abs=2e-2)
    # The optimiser's cost is consistent with the dense RMS.
    assert math.degrees(math.sqrt(r.stages[0].cost)) == pytest.approx(r.femur_rms_deg, rel=0.02)
    assert math.degrees(math.sqrt(r.stages[1].cost)) == pytest.approx(r.tibia_rms_deg, rel=0.02)


def test_winter_linkage_is_buildable_and_within_bounds(winter_fit: SynthesisResult) -> None:
    g = winter_fit.geometry
    b = winter_fit.settings.bounds
    for name in (
        "crank_length",
        "femur_coupler_length",
        "femur_lever_length",
        "femur_length",
        "crank_arm_length",
        "tibia_coupler_length",
        "tibia_lever_length",
    ):
        lo, hi = getattr(b, name)
        assert lo - 1e-12 <= getattr(g, name) <= hi + 1e-12, name
    assert g.body_length == winter_fit.settings.body_length
    assert g.tibia_length == g.femur_length  # |r_9| = |r_m| (paper)
    report = check_assembly(g)
    assert report.max_closure_residual < 1e-12
    assert report.grashof.value == "crank-rocker"  # the crank fully rotates
    min_sin = math.sin(math.radians(winter_fit.settings.min_transmission_deg - 0.5))
    assert report.min_transmission_sin_femur >= min_sin
    assert report.min_transmission_sin_tibia >= min_sin
    m_f, m_t = closure_margins(g, np.linspace(0, 2 * np.pi, 20000))
    assert m_f.min() > 0 and m_t.min() > 0


def test_winter_fit_beats_the_paper_design_with_its_best_offsets(winter_fit: SynthesisResult) -> None:
    paper = fit_offsets(paper_geometry(), winter_target())
    assert winter_fit.femur_rms_deg < paper.femur_rms_deg
    assert winter_fit.tibia_rms_deg < paper.tibia_rms_deg


def test_summary_is_json_and_complete(winter_fit: SynthesisResult) -> None:
    summary = json.loads(json.dumps(winter_fit.summary()))
    assert summary["geometry"]["femur_branch"] in (1, -1)
    assert set(summary["errors_deg"]) == set(WINTER_BOUNDS_DEG)
    assert [s["stage"] for s in summary["stages"]] == ["femur", "tibia"]
    for stage in summary["stages"]:
        assert stage["nfev"] > 0 and stage["nit"] > 0
        assert set(stage["branch_costs"]) == {"1", "-1"}
    assert summary["target"].endswith("winter2009_walking_stride.csv")


def test_curves_are_read_only(winter_fit: SynthesisResult) -> None:
    with pytest.raises(ValueError):
        winter_fit.curves.femur[0] = 0.0
    assert winter_fit.curves.phase[0] == 0.0 and winter_fit.curves.phase[-1] == 1.0


def test_same_seed_same_result() -> None:
    quick = SynthesisSettings.fast(maxiter=15, popsize=8, seed=7)
    a = synthesize(winter_target(), quick)
    b = synthesize(winter_target(), quick)
    assert a.geometry == b.geometry and a.phi0 == b.phi0


def test_body_pitch_bounds_are_respected() -> None:
    result = synthesize(winter_target(), SynthesisSettings.fast(maxiter=60, body_pitch_bounds=(-0.2, 0.2)))
    assert -0.2 - 1e-12 <= result.body_pitch0 <= 0.2 + 1e-12


@pytest.mark.slow
def test_default_and_fast_winter_synthesis_agree(winter_fit: SynthesisResult) -> None:
    """The default (thorough) search lands where the fast one does (runtime is a benchmark's job)."""
    full = synthesize(winter_target())
    assert full.femur_rms_deg == pytest.approx(winter_fit.femur_rms_deg, abs=0.01)
    assert full.tibia_rms_deg == pytest.approx(winter_fit.tibia_rms_deg, abs=0.02)


# ----------------------------------------------------------------------------- buildability


def _femur_problem(branch: int) -> objectives.FemurProblem:
    phase, weight = objectives.window_nodes("stride", 32)
    target = winter_target()
    return objectives.FemurProblem(0.08, branch, phase, weight, target.femur_at(phase), math.cos(math.radians(20.0)))


def _geometry(r_i: float, r_3: float, r_4: float, femur_branch: int = 1, **tibia: float) -> LegGeometry:
    g = paper_geometry()
    return replace(
        g,
        crank_length=r_i,
        femur_coupler_length=r_3,
        femur_lever_length=r_4,
        femur_length=max(g.femur_length, r_4),
        femur_branch=femur_branch,
        **tibia,
    )


@settings(max_examples=60, deadline=None)
@given(
    r_i=st.floats(0.005, 0.06),
    r_3=st.floats(0.02, 0.3),
    r_4=st.floats(0.02, 0.2),
    phi0=st.floats(0.0, 2 * math.pi),
    branch=st.sampled_from([1, -1]),
)
def test_femur_cost_is_finite_and_accepts_only_buildable_four_bars(
    r_i: float, r_3: float, r_4: float, phi0: float, branch: int
) -> None:
    cost = _femur_problem(branch).population_cost(np.array([[r_i], [r_3], [r_4], [phi0]]))[0]
    assert math.isfinite(cost) and cost >= 0.0
    m_f, _ = closure_margins(_geometry(r_i, r_3, r_4, branch), np.linspace(0, 2 * np.pi, 2000))
    if cost < PENALTY:
        assert m_f.min() > 0.0, (r_i, r_3, r_4)  # closes on the whole turn: the crank fully rotates
        assert cost < math.pi**2
    elif m_f.min() > 0.0:
        # Rejected but closable: then the transmission angle (r_3, r_4) drops below 20 deg
        # somewhere on the turn (law of cosines on a crank grid).
        q = np.linspace(0, 2 * np.pi, 4000)
        dist = np.hypot(r_i * np.cos(q) - 0.08, r_i * np.sin(q))
        cos_mu = (r_3**2 + r_4**2 - dist**2) / (2 * r_3 * r_4)
        assert np.max(np.abs(cos_mu)) > math.cos(math.radians(20.0)) - 1e-6, (r_i, r_3, r_4)


@settings(max_examples=60, deadline=None)
@given(
    r_m=st.floats(0.1, 0.4),
    r_5=st.floats(0.005, 0.15),
    r_6=st.floats(0.03, 0.4),
    r_7=st.floats(0.02, 0.3),
    alpha=st.floats(0.0, 2 * math.pi),
    branch=st.sampled_from([1, -1]),
)
def test_tibia_cost_is_finite_and_accepts_only_buildable_loops(
    r_m: float, r_5: float, r_6: float, r_7: float, alpha: float, branch: int
) -> None:
    g = paper_geometry()
    femur_x = (g.crank_length, g.femur_coupler_length, g.femur_lever_length, 1.0, 0.0)
    make, _, _ = syn._tibia_setup(winter_target(), SynthesisSettings.fast(), femur_x, 1)
    cost = make(branch).population_cost(np.array([[r_m], [r_5], [r_6], [r_7], [alpha]]))[0]
    assert math.isfinite(cost) and cost >= 0.0
    if cost < PENALTY:
        leg = replace(
            g,
            femur_length=r_m,
            tibia_length=r_m,
            crank_arm_length=r_5,
            tibia_coupler_length=r_6,
            tibia_lever_length=r_7,
            alpha_mech=alpha,
            tibia_branch=branch,
        )
        _, m_t = closure_margins(leg, np.linspace(0, 2 * np.pi, 2000))
        assert m_t.min() > 0.0
        assert check_assembly(leg).min_transmission_sin_tibia > math.sin(math.radians(19.0))


def test_no_buildable_linkage_raises_with_the_best_point() -> None:
    # |C - B| >= 0.08 - 0.006 > r_3 + r_4 <= 0.042: the femur loop can never close.
    tight = SynthesisBounds(
        crank_length=(0.005, 0.006), femur_coupler_length=(0.02, 0.021), femur_lever_length=(0.02, 0.021)
    )
    with pytest.raises(SynthesisError) as info:
        synthesize(winter_target(), SynthesisSettings.fast(bounds=tight, maxiter=10, popsize=5))
    message = str(info.value)
    assert "femur stage" in message and "least-violating point r_i = " in message
    assert "Widen the bounds" in message


@pytest.mark.parametrize(
    "changes",
    [
        {"window": "step"},
        {"femur_branches": (2,)},
        {"tibia_branches": ()},
        {"min_transmission_deg": 95.0},
        {"body_length": -1.0},
        {"maxiter": 0},
        {"body_pitch_bounds": (0.5, 0.1)},
    ],
)
def test_bad_settings_raise(changes: dict) -> None:
    with pytest.raises(SynthesisError):
        SynthesisSettings(**changes)


def test_bad_bounds_raise() -> None:
    with pytest.raises(SynthesisError, match="crank_length"):
        SynthesisBounds(crank_length=(0.05, 0.01))


# ----------------------------------------------------------------------------- figure


def test_plot_writes_a_png(winter_fit: SynthesisResult, tmp_path: Path) -> None:
    path = winter_fit.plot(tmp_path / "sub" / "fig3.png")
    assert path.exists()
    data = path.read_bytes()
    assert len(data) > 10_000
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
