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
    cases += synthesized_designs([winter_target(), paper_motion_target(), stiff_knee_target()], seed=0)
    assert len(cases) >= 20 and len({p for _, p, _ in cases if p.startswith("synth")}) == 3
    outcomes = run_population(cases, MainJobSettings(max_iter=2))
    assert len(outcomes) == len(cases)
    for o in outcomes:
        assert o.status in ("certified", "diagnosed"), o
        assert o.message and "\n" not in o.message, o
        assert not any(t in o.message for t in INTERNAL_TEXT), o
        if o.status == "diagnosed":
            assert o.binding, o
