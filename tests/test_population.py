"""A population of >= 20 designs through the whole chain: each ends certified or diagnosed.

The perturbation is checked against its definition (every perturbed length within +-15 % of
the paper's, seeded); the outcomes against the house rule: certified (a stable full-order
fixed point) or a one-line diagnosis that names what binds, never an optimiser's internal text.
"""

from __future__ import annotations

import pytest

from biped_pin.app.main_job import MainJobSettings
from biped_pin.app.population import (
    PERTURBED_LENGTHS,
    paper_motion_target,
    perturbed_designs,
    run_population,
    stiff_knee_target,
    synthesized_designs,
)
from biped_pin.mechanism.design import BipedDesign, paper_geometry
from biped_pin.mechanism.target_gait_csv import winter_target

INTERNAL_TEXT = ("LSQ", "Singular matrix", "Traceback", "Iteration limit", "Positive directional derivative")


def test_perturbed_designs_are_seeded_and_within_fifteen_percent():
    a, b = perturbed_designs(17, seed=3), perturbed_designs(17, seed=3)
    assert [x[2] for x in a] == [x[2] for x in b]
    assert [x[2] for x in perturbed_designs(17, seed=4)] != [x[2] for x in a]
    ref = paper_geometry()
    built = [d for _, _, d in a if isinstance(d, BipedDesign)]
    assert built, "no perturbed design assembles"
    for design in built:
        for name in PERTURBED_LENGTHS:
            ratio = getattr(design.geometry, name) / getattr(ref, name)
            assert 0.85 <= ratio <= 1.15, (name, ratio)
    assert all(isinstance(d, str) and d for _, _, d in a if not isinstance(d, BipedDesign))


def test_the_stiff_knee_target_scales_the_knee_flexion():
    w, s = winter_target(), stiff_knee_target(0.8)
    knee_w, knee_s = w.tibia - w.femur, s.tibia - s.femur
    assert abs((knee_s.max() - knee_s.min()) / (knee_w.max() - knee_w.min()) - 0.8) < 1e-12
    assert "Winter" in s.source and "0.8" in s.source


@pytest.mark.slow
def test_population_each_design_ends_certified_or_diagnosed():
    cases = perturbed_designs(17, seed=0)
    settings = MainJobSettings(max_iter=2)
    step = settings.walking_rate / settings.steps_per_s
    cases += synthesized_designs([winter_target(), paper_motion_target(), stiff_knee_target()], 0, step_length=step)
    assert len(cases) >= 20 and len({p for _, p, _ in cases if p.startswith("synth")}) == 3
    outcomes = run_population(cases, settings)
    assert len(outcomes) == len(cases)
    for o in outcomes:
        assert o.status in ("certified", "diagnosed"), o
        assert o.message and "\n" not in o.message, o
        assert not any(t in o.message for t in INTERNAL_TEXT), o
        if o.status == "diagnosed":
            assert o.binding, o


def test_a_short_leg_is_asked_for_a_step_inside_its_reach_and_says_so():
    from biped_pin.app.population import fitted_request
    from biped_pin.mechanism.composition import upright_step_lengths
    from biped_pin.mechanism.design import paper_design

    settings = MainJobSettings()  # 0.49 m/s at 2 steps/s: 0.245 m steps
    same, asked = fitted_request(paper_design(), settings)  # the paper leg reaches 0.2565 m
    assert same == settings and not asked.startswith("adapted")
    short = next(d for n, _, d in perturbed_designs(17, seed=0) if n == "perturbed_8")
    reach = float(upright_step_lengths(short.geometry).max())
    assert reach < 0.245  # README: perturbed_8 reaches 0.178 m
    fitted, text = fitted_request(short, settings)
    step = fitted.walking_rate / fitted.steps_per_s
    paper_fraction = 0.245 / float(upright_step_lengths(paper_geometry()).max())
    assert fitted.steps_per_s == settings.steps_per_s
    assert abs(step - paper_fraction * reach) < 1e-12 and step < reach
    assert text.startswith("adapted") and f"{reach:.4g} m" in text
