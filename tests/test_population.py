"""A population of >= 20 designs through the whole chain: each ends certified or diagnosed.

The perturbation is checked against its definition (every perturbed length within +-15 % of
the paper's, seeded); the outcomes against the house rule: certified (a stable full-order
fixed point) or a one-line diagnosis that names what binds, never an optimiser's internal text.
"""

from __future__ import annotations

import math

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


# The population by envelope (biped_pin.app.population_envelope, biped_pin.studies.envelope_summary).


def _envelope(points, gaits=1):
    """An envelope of ``points`` (the paper's problem at 0.49 m/s and 2 steps/s; ``gaits`` stand-in family gaits)."""
    from biped_pin.optimization.envelope import Envelope
    from biped_pin.optimization.global_search import Coverage, GlobalSearch
    from biped_pin.optimization.problem import GaitProblem

    rows = tuple(sorted({p.step_length for p in points}))
    search = GlobalSearch(rows, 0.2565, (None,) * gaits, Coverage(486, 486, 0.039, 72, 1000, 1.0))
    return Envelope(GaitProblem(), search, tuple(points), 1.0)


def _cell(length, rate, certified, limit="", **kw):
    from biped_pin.optimization.envelope import EnvelopePoint

    return EnvelopePoint(length, rate, certified, limit, **kw)


def test_the_envelope_area_is_each_rows_certified_span_over_its_strip():
    from biped_pin.studies.envelope_summary import envelope_area, summarize

    points = [
        _cell(0.20, 1.0, False, "friction"), _cell(0.20, 1.5, True, cost_of_transport=0.3),
        _cell(0.20, 2.5, True, cost_of_transport=0.2), _cell(0.25, 2.0, True, cost_of_transport=0.4),
        _cell(0.30, 1.0, True), _cell(0.30, 3.0, True), _cell(0.30, 4.0, False, "step time"),
    ]  # fmt: skip
    # rows 0.20, 0.25, 0.30: strips 0.05 each; spans 1.0, 0 (one point), 2.0 steps/s
    assert math.isclose(envelope_area(_envelope(points)), 0.05 * 1.0 + 0.05 * 2.0, rel_tol=1e-12)
    s = summarize(_envelope(points))
    assert s.certified_points == 5 and s.rows == 3
    assert math.isclose(s.slowest, 0.3, rel_tol=1e-12) and math.isclose(s.fastest, 0.9, rel_tol=1e-12)
    assert s.best is not None and s.best.cost_of_transport == 0.2 and s.best.step_rate == 2.5


def test_a_requests_verdict_names_what_keeps_it_out():
    from dataclasses import replace

    from biped_pin.studies.envelope_summary import request_verdict

    fast_end = _cell(0.245, 1.8, True, kind="boundary", side="fast", limit="friction", beyond_rate=1.9)
    points = [_cell(0.245, 1.5, True), _cell(0.245, 1.8, True), _cell(0.245, 2.2, False, "friction"), fast_end]
    env = _envelope(points)
    assert request_verdict(env, 0.245 * 1.6, 1.6) == "inside"
    assert request_verdict(env, 0.49, 2.0).startswith("friction (beyond the fast end 1.8 steps/s of the 0.245 m row")
    empty = _envelope([_cell(0.245, 1.0, False, "normal force"), _cell(0.245, 2.1, False, "instability")])
    assert request_verdict(empty, 0.49, 2.0) == "instability (at the 0.245 m row)"
    slow = [replace(fast_end, side="slow", limit="step time", step_rate=2.5), _cell(0.245, 2.5, True)]
    assert request_verdict(_envelope(slow), 0.49, 2.0).startswith("step time (beyond the slow end")


def test_an_envelope_row_says_certified_or_why_not():
    from biped_pin.studies.envelope_summary import envelope_row

    row = envelope_row("a", "here", _envelope([_cell(0.245, 2.0, True, cost_of_transport=0.1, spectral_radius=0.5)]))
    assert (row.status, row.verdict, row.best_spectral_radius) == ("certified", "inside", 0.5)
    assert row.request == "0.49 m/s at 2 steps/s"
    none = envelope_row("b", "here", _envelope([_cell(0.245, math.nan, False, "no periodic gait")], gaits=0))
    assert none.status == "no periodic gait" and "full coverage found no periodic gait" in none.diagnosis
    slips = envelope_row("c", "here", _envelope([_cell(0.245, 2.0, False, "friction")], gaits=3))
    assert slips.status == "no certified gait" and slips.diagnosis.endswith("mostly friction")


def test_an_unbuildable_design_is_a_row_without_work():
    from biped_pin.app.population_envelope import design_envelope

    out = design_envelope("x", "made up", "the femur loop does not close")
    assert out.row.status == "not buildable" and out.row.diagnosis == "the femur loop does not close"
    assert out.margins is None


def _script(name):
    import importlib.util
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    sys.path.insert(0, str(root / "scripts"))
    spec = importlib.util.spec_from_file_location(name, root / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module, root


def test_the_envelope_tables_in_the_docs_are_the_records_rendering():
    """docs/designs-of-your-own.md and docs/readings.md hold what scripts/envelope_tables.py renders from its
    record (regenerate both with ``python scripts/envelope_tables.py --write``)."""
    script, root = _script("envelope_tables")
    population, readings, meta = script.read_record((root / script.RECORD).read_text(encoding="utf-8"))
    assert len(population) == 20 and {r.name for r in readings} >= {"rods", "body_at_O", "lever_mirror"}
    for name, body in script.blocks(population, readings, meta).items():
        page = script.PAGES[name]
        text = (root / page).read_text(encoding="utf-8")
        expected = script.doc_blocks.block_text(name, body, script.SCRIPT, script.SOURCE)
        assert expected in text, f"{page}: block {name} drifted from {script.RECORD}"


@pytest.mark.slow
def test_a_reduced_population_case_goes_through_the_envelope_tables_script():
    """One certified design (perturbed #3) with small settings: envelope, margins, record, rendering."""
    from dataclasses import replace

    from biped_pin.app.population_envelope import POPULATION_ENVELOPE, POPULATION_ROBUSTNESS, design_envelope

    script, _ = _script("envelope_tables")
    name, provenance, design = next(c for c in perturbed_designs(17, seed=0) if c[0] == "perturbed_3")
    # the population's settings on the request's row only, at the step rates where its gait is certified
    settings = replace(POPULATION_ENVELOPE, step_range=(0.24, 0.25), rate_range=(2.15, 2.35), bisections=0)
    out = design_envelope(name, provenance, design, envelope_settings=settings, robustness=POPULATION_ROBUSTNESS)
    assert out.row.status == "certified" and out.row.certified_points >= 1, out
    m = out.margins
    assert m is not None, out.margins_error
    assert math.isclose(m.spectral_radius, out.row.best_spectral_radius, abs_tol=1e-6)
    assert 0.0 <= m.step_down <= 0.05 and 0.0 <= m.step_up <= 0.05 and 0.05 <= m.smallest_mu <= 0.65
    meta = {"processes": 1, "population_wall_time_s": 1.0, "readings_wall_time_s": 1.0}
    population, readings, meta = script.read_record(script.record_of([out], [], meta))
    back = population[0]
    assert back.row.name == name and back.row.status == "certified" and back.margins is not None
    assert back.margins.step_down == m.step_down and back.row.best_step_rate == out.row.best_step_rate
    table = script.population_block(population, meta)
    assert "| perturbed_3 | **certified**" in table and "**1 of the 1** designs" in table


def test_an_envelopes_bands_and_its_report_section():
    """The main job's envelope section: each step length's certified rates and end limits, from results.json."""
    import json

    from biped_pin.app.report import _envelope_section
    from biped_pin.studies.envelope_summary import EnvelopeReport, envelope_row, row_bands

    points = [
        _cell(0.20, 1.0, False, "friction"), _cell(0.20, 3.0, False, "friction"),
        _cell(0.245, 1.5, True, cost_of_transport=0.2), _cell(0.245, 2.5, True, cost_of_transport=0.3),
        _cell(0.245, 1.5, True, kind="boundary", side="slow", limit="step time"),
        _cell(0.245, 2.5, True, kind="boundary", side="fast", limit="instability"),
    ]  # fmt: skip
    env = _envelope(points)
    bands = row_bands(env)
    assert [(b.step_length, b.slow_limit, b.fast_limit) for b in bands] == [
        (0.20, "friction", "friction"), (0.245, "step time", "instability")]  # fmt: skip
    assert math.isnan(bands[0].slow_rate) and (bands[1].slow_rate, bands[1].fast_rate) == (1.5, 2.5)
    report = EnvelopeReport(envelope_row("paper", "", env), bands, None).as_dict()
    results = {"envelope": json.loads(json.dumps(report).replace("NaN", "null"))}  # as results.json holds it
    title, text, header, rows = _envelope_section(results)
    assert "walking envelope" in title and "the request (0.49 m/s at 2 steps/s): inside" in text
    assert rows == [
        ["0.2", "none", "-", "friction", "friction"],
        ["0.245", "1.5-2.5", "0.3675-0.6125", "step time", "instability"],
    ]
    failed = _envelope_section({"envelope": EnvelopeReport(None, (), "no level step").as_dict()})
    assert failed[1] == "No envelope: no level step" and failed[3] == []
