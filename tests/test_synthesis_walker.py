"""Walker requirements as constraints of the synthesis fit (mechanism.synthesis_walker).

Independent references: every requirement of a fitted leg is recomputed from its geometry with
:mod:`biped_pin.mechanism.composition` (largest upright level step, the design double support,
the swing clearance along it) and :func:`biped_pin.mechanism.assembly.check_assembly`
(transmission angles), never from the fit's own grid numbers. The grid evaluation itself is
compared with composition on the paper's leg.

Measured (fast settings, seed 0): the unconstrained Winter fit mounts the body at 126 deg (body
pitch at double support 123 deg, limit 15) with the tibia transmission at 19.98 deg (limit 20);
the constrained one meets every requirement. On the paper linkage's own motion the
unconstrained fit recovers the paper leg, which reaches 0.2565 m: short of a 0.253 m step with
the 2 % reach margin (0.258 m), which the constrained fit reaches.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from biped_pin.errors import SynthesisError
from biped_pin.mechanism.assembly import check_assembly
from biped_pin.mechanism.composition import design_double_support, swing_clearance, upright_step_lengths
from biped_pin.mechanism.design import paper_geometry
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.kinematics import leg_kinematics
from biped_pin.mechanism.synthesis import synthesize
from biped_pin.mechanism.synthesis_objectives import SynthesisSettings, generated_angles
from biped_pin.mechanism.synthesis_walker import WalkerConstraints, walker_measures
from biped_pin.mechanism.target_gait import TargetGait
from biped_pin.mechanism.target_gait_csv import winter_target


def _recomputed(geometry: LegGeometry, step: float) -> dict[str, float]:
    """Each walker quantity of a leg, straight from composition and the assembly check."""
    support = design_double_support(geometry, step)
    report = check_assembly(geometry)
    return {
        "largest_step": float(upright_step_lengths(geometry).max()),
        "clearance": swing_clearance(geometry, support).min_interior_height,
        "body_pitch_deg": abs(math.degrees(support.body_pitch)),
        "transmission_deg": math.degrees(
            math.asin(min(1.0, report.min_transmission_sin_femur, report.min_transmission_sin_tibia))
        ),
    }


def _meets(q: dict[str, float], walker: WalkerConstraints, min_transmission_deg: float = 20.0) -> dict[str, bool]:
    return {
        "reach": q["largest_step"] >= walker.step_length * (1.0 + walker.reach_margin),
        "clearance": q["clearance"] >= walker.min_clearance,
        "body_pitch": q["body_pitch_deg"] <= math.degrees(walker.max_body_pitch),
        "transmission": q["transmission_deg"] >= min_transmission_deg,
    }


def _paper_motion() -> TargetGait:
    phase = np.arange(200) / 200
    femur, tibia = generated_angles(paper_geometry(), 2.5, 0.0, phase)
    return TargetGait(phase, femur, tibia, source="paper linkage, phi0 = 2.5, body level")


def test_grid_measures_match_composition_on_the_paper_leg() -> None:
    g, step = paper_geometry(), 0.245
    walker = WalkerConstraints(step)
    q = np.linspace(0.0, 2.0 * math.pi, walker.samples, endpoint=False)
    leg = leg_kinematics(g, q)
    m = walker_measures(g.body_length, leg.angles["femur"], leg.points["P"][None], step)
    exact = _recomputed(g, step)
    # grid of 3 deg: the largest step is a grid sample (never above the exact one); the
    # clearance within the fit's clearance margin; the pitch within its pitch margin.
    assert exact["largest_step"] - 1e-3 <= m.largest_step[0] <= exact["largest_step"] + 1e-12
    assert abs(m.clearance[0] - exact["clearance"]) < walker.clearance_margin
    assert abs(abs(math.degrees(m.body_pitch[0])) - exact["body_pitch_deg"]) < math.degrees(walker.pitch_margin)


def test_walker_measures_of_a_leg_without_the_step_report_no_support() -> None:
    g = paper_geometry()
    q = np.linspace(0.0, 2.0 * math.pi, 120, endpoint=False)
    leg = leg_kinematics(g, q)
    m = walker_measures(g.body_length, leg.angles["femur"], leg.points["P"][None], 0.40)  # beyond 0.2565 m
    assert m.clearance[0] == -np.inf and np.isnan(m.body_pitch[0]) and m.largest_step[0] < 0.40


def test_constrained_winter_fit_meets_every_requirement_the_unconstrained_misses() -> None:
    walker = WalkerConstraints(0.245)
    free = synthesize(winter_target(), SynthesisSettings.fast())
    fit = synthesize(winter_target(), SynthesisSettings.fast(walker=walker))
    free_ok = _meets(_recomputed(free.geometry, 0.245), walker)
    fit_ok = _meets(_recomputed(fit.geometry, 0.245), walker)
    assert all(fit_ok.values()), (fit_ok, _recomputed(fit.geometry, 0.245))
    assert not free_ok["body_pitch"], free_ok  # measured: 123 deg at double support
    assert abs(fit.body_pitch0) <= walker.max_body_pitch + 1e-12  # the mounting pitch is bounded too
    # the price: a looser femur fit (measured 0.82 -> 3.4 deg RMS), a tibia as good (5.8 -> 5.3)
    assert fit.femur_rms_deg < 4.0 and fit.tibia_rms_deg < 6.0
    assert fit.summary()["settings"]["walker"]["step_length"] == 0.245


@pytest.mark.slow
def test_constrained_fit_of_the_paper_motion_reaches_a_step_the_paper_leg_cannot() -> None:
    walker = WalkerConstraints(0.253)  # reach needed 0.258 m; the paper leg reaches 0.2565 m
    free = synthesize(_paper_motion(), SynthesisSettings.fast())
    fit = synthesize(_paper_motion(), SynthesisSettings.fast(walker=walker))
    free_ok = _meets(_recomputed(free.geometry, walker.step_length), walker)
    fit_ok = _meets(_recomputed(fit.geometry, walker.step_length), walker)
    assert free_ok == {"reach": False, "clearance": True, "body_pitch": True, "transmission": True}, free_ok
    assert all(fit_ok.values()), (fit_ok, _recomputed(fit.geometry, walker.step_length))
    assert fit.femur_max_deg < 0.01 and fit.tibia_rms_deg < 0.01  # measured 1e-7 and 9e-4 deg


@pytest.mark.slow
def test_a_step_no_leg_following_the_target_reaches_names_the_reach_and_its_limit() -> None:
    with pytest.raises(SynthesisError) as info:
        synthesize(winter_target(), SynthesisSettings.fast(walker=WalkerConstraints(1.0)))
    message = str(info.value)
    assert "\n" not in message
    assert "largest level double-support step" in message and "required 1.02 m" in message, message


def test_a_step_beyond_every_leg_in_the_bounds_is_refused_before_the_fit() -> None:
    with pytest.raises(SynthesisError, match=r"1\.8 m .* at most 4 x the largest femur length 0\.4 m = 1\.6 m"):
        synthesize(winter_target(), SynthesisSettings.fast(walker=WalkerConstraints(1.8)))


@pytest.mark.parametrize(
    "changes",
    [
        {"step_length": -0.1},
        {"reach_margin": 1.5},
        {"max_body_pitch": 0.0},
        {"samples": 33},
        {"min_clearance": math.nan},
    ],
)
def test_bad_walker_constraints_raise(changes: dict) -> None:
    with pytest.raises(SynthesisError, match="walker"):
        WalkerConstraints(**{"step_length": 0.245, **changes})


def test_the_unconstrained_fit_stays_the_default() -> None:
    assert SynthesisSettings().walker is None and SynthesisSettings.fast().walker is None
    with pytest.raises(SynthesisError, match="settings.walker"):
        SynthesisSettings(walker=0.245)  # type: ignore[arg-type]


@pytest.mark.parametrize("step", [0.245, 0.30])
def test_the_penalty_ranks_unbuildable_above_non_walkers_above_walkers(step: float) -> None:
    from biped_pin.mechanism.synthesis import _tibia_setup
    from biped_pin.mechanism.synthesis_objectives import PENALTY, WALKER_SPAN

    g = paper_geometry()
    femur_x = (g.crank_length, g.femur_coupler_length, g.femur_lever_length, 2.5, 0.0)
    settings = SynthesisSettings.fast(walker=WalkerConstraints(step))
    make, _, _ = _tibia_setup(_paper_motion(), settings, femur_x, g.femur_branch)
    problem = make(g.tibia_branch)
    paper = [g.femur_length, g.crank_arm_length, g.tibia_coupler_length, g.tibia_lever_length, g.alpha_mech]
    unbuildable = [g.femur_length, g.crank_arm_length, 0.01, 0.01, g.alpha_mech]  # the tibia loop cannot close
    cost = problem.population_cost(np.array([paper, unbuildable]).T)
    assert cost[1] >= PENALTY + WALKER_SPAN
    if step == 0.245:  # the paper leg is a walker at its own step: it costs its fit error (~0)
        assert cost[0] < 1e-12
    else:  # it reaches 0.2565 m < 0.30 m: penalised, but below every unbuildable candidate
        assert PENALTY < cost[0] < PENALTY + WALKER_SPAN
