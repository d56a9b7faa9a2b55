"""Readings of the paper's mechanism (biped_pin.studies.readings, reading_study, scripts/reading_study.py).

Each reading's design is checked against independent references: the total mass is the
paper's, each link's centre of mass and inertia about its joint follow the closed forms of a
rod and of a lumped mass, the body's mass moves the biped's centre of mass (from the tabulated
Pinocchio model) by exactly what the kinematics' O and B say, and the mirror lever's knee is the
point reflection of the default knee through the hip.
"""

from __future__ import annotations

import importlib.util
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from biped_pin import paper
from biped_pin.dynamics.tabulated import tabulate
from biped_pin.errors import DesignError, SweepSpecError
from biped_pin.io.design_toml import load_design, save_design
from biped_pin.mechanism.design import paper_design
from biped_pin.mechanism.inertia import LinkMasses
from biped_pin.mechanism.kinematics import solve_loops, stance_leg_kinematics
from biped_pin.model.walker_build import paper_walker
from biped_pin.studies.readings import (
    LUMP_RADIUS,
    MIRROR_LEVER,
    READING_NAMES,
    leg_inertia_about,
    mirror_lever_knee,
    mirror_lever_verdict,
    reading,
)

DESIGN_READINGS = [n for n in READING_NAMES if n != MIRROR_LEVER]
G = paper_design().geometry
M = paper_design().masses


def _script():
    path = Path(__file__).resolve().parents[1] / "scripts" / "reading_study.py"
    spec = importlib.util.spec_from_file_location("reading_study_script", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", DESIGN_READINGS)
def test_reading_keeps_every_mass(name):
    design = reading(name).design
    inertials = design.leg_inertials()
    assert design.total_mass() == pytest.approx(2 * sum(paper.MASSES.values()), abs=1e-12), name
    for link, mass in (("body", M.body), ("femur", M.femur), ("tibia", M.tibia), ("femur_coupler", M.femur_coupler)):
        assert getattr(inertials, link).mass == pytest.approx(mass, abs=1e-12), (name, link)
    assert design.geometry == G and design.masses == M


# Closed forms, link frame at the joint: rod 0..L about its end m L^2 / 3; rod -a..b about the
# origin m (a^3 + b^3) / (3 (a + b)); a lump (disc of radius R) at distance r: m (r^2 + R^2 / 2).
_LUMP = 0.5 * LUMP_RADIUS**2
_A, _B = G.tibia_lever_length, G.tibia_length
_CLOSED_FORMS = {
    "rods": (M.femur * G.femur_length**2 / 3, M.tibia * (_A**3 + _B**3) / (3 * (_A + _B))),
    "femur_at_hip": (M.femur * _LUMP, None),
    "femur_at_knee": (M.femur * (G.femur_length**2 + _LUMP), None),
    "tibia_at_knee": (None, M.tibia * _LUMP),
    "tibia_at_foot": (None, M.tibia * (G.tibia_length**2 + _LUMP)),
    "legs_at_knee": (M.femur * (G.femur_length**2 + _LUMP), M.tibia * _LUMP),
}  # fmt: skip
_COMS = {
    "femur_at_hip": ("femur", 0.0),
    "femur_at_knee": ("femur", G.femur_length),
    "tibia_at_knee": ("tibia", 0.0),
    "tibia_at_foot": ("tibia", G.tibia_length),
    "body_at_O": ("body", 0.0),
    "body_at_B": ("body", G.body_length),
}


@pytest.mark.parametrize("name", list(_CLOSED_FORMS))
def test_leg_inertia_about_its_joint_follows_the_closed_form(name):
    rods = _CLOSED_FORMS["rods"]
    femur_ref, tibia_ref = _CLOSED_FORMS[name]
    inertials = reading(name).design.leg_inertials()
    femur = leg_inertia_about(inertials.femur, (0.0, 0.0))
    tibia = leg_inertia_about(inertials.tibia, (0.0, 0.0))
    assert femur == pytest.approx(rods[0] if femur_ref is None else femur_ref, rel=1e-12), name
    assert tibia == pytest.approx(rods[1] if tibia_ref is None else tibia_ref, rel=1e-12), name


def test_rods_reading_is_the_default_model():
    """The explicit slender-rod override gives the model of the design without one (1e-12)."""
    q = np.array([2.0 * math.pi * 7 / 32, -1.5])
    default = tabulate(paper_walker(paper_design()), samples=32)
    rods = tabulate(paper_walker(reading("rods").design), samples=32)
    assert reading("rods").design.inertials is not None
    for stance in ("right", "left"):
        a, b = default.tables[stance].evaluate(q[0]), rods.tables[stance].evaluate(q[0])
        np.testing.assert_allclose(a.mass_matrix, b.mass_matrix, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(default.com_from_foot(q, stance), rods.com_from_foot(q, stance), atol=1e-14)


@pytest.mark.parametrize("name", list(_COMS))
def test_lumped_mass_sits_at_its_joint(name):
    link, x = _COMS[name]
    part = getattr(reading(name).design.leg_inertials(), link)
    assert part.com == pytest.approx((x, 0.0), abs=1e-15), name
    assert part.inertia == pytest.approx(part.mass * _LUMP, rel=1e-12), name


def test_body_mass_moves_the_biped_com_by_the_kinematics_o_to_b():
    """COM(body at B) - COM(body at O) = 2 m_b (B - O) / M_tot, and the rod's is half of it, with
    O and B from the closed-form kinematics and the COM from the tabulated Pinocchio model."""
    coms = {}
    for name in ("body_at_O", "body_at_B", "rods"):
        design = reading(name).design
        coms[name] = (tabulate(paper_walker(design), samples=32), design.total_mass())
    for q_i, q_m in ((0.0, -1.4), (2.0 * math.pi * 5 / 32, -1.9)):  # on the tabulation grid
        kin = stance_leg_kinematics(G, q_i, q_m)
        shift = 2.0 * M.body * (kin.points["B"] - kin.points["O"]) / coms["rods"][1]
        com = {n: model.com_from_foot(np.array([q_i, q_m]), "right") for n, (model, _) in coms.items()}
        np.testing.assert_allclose(com["body_at_B"] - com["body_at_O"], shift, atol=1e-9, err_msg=f"q={q_i, q_m}")
        np.testing.assert_allclose(com["rods"] - com["body_at_O"], 0.5 * shift, atol=1e-9, err_msg=f"q={q_i, q_m}")


@pytest.mark.parametrize("branch", [1, -1])
def test_mirror_lever_knee_is_the_default_knee_reflected_through_the_hip(branch):
    q = np.linspace(0.0, 2.0 * np.pi, 97)
    d, knee, ok = mirror_lever_knee(G, q, branch)
    assert ok.all()
    points, _, margin, _ = solve_loops(replace(G, femur_branch=branch), q)
    assert np.all(margin >= 0.0)
    hip = points["B"]
    np.testing.assert_allclose(knee, 2.0 * hip - points["K"], atol=1e-14)  # point reflection through B
    np.testing.assert_allclose(np.linalg.norm(d - points["C"], axis=-1), G.femur_coupler_length, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(d - hip, axis=-1), G.femur_lever_length, atol=1e-14)
    # B lies between D and K on the femur line: (D - B).(K - B) = -r_4 r_m.
    dot = np.sum((d - hip) * (knee - hip), axis=-1)
    np.testing.assert_allclose(dot, -G.femur_lever_length * G.femur_length, atol=1e-14)


def test_mirror_lever_verdict_matches_a_direct_tibia_loop_check():
    q = np.linspace(0.0, 2.0 * np.pi, 720, endpoint=False)
    _, knee, _ = mirror_lever_knee(G, q, -1)  # the femur-down branch
    e = G.crank_arm_length * np.stack([np.cos(q + G.alpha_mech), np.sin(q + G.alpha_mech)], axis=-1)
    gap = np.linalg.norm(knee - e, axis=-1)
    opens = (gap > G.tibia_coupler_length + G.tibia_lever_length) | (
        gap < abs(G.tibia_coupler_length - G.tibia_lever_length)
    )
    assert 0.0 < opens.mean() < 1.0
    verdict = mirror_lever_verdict(G)
    assert f"the tibia loop opens over {opens.mean():.0%} of the turn" in verdict
    assert "branch +1" in verdict and "above the hip" in verdict
    r = reading(MIRROR_LEVER)
    assert r.design is None and r.note.endswith(verdict)


def test_reading_design_file_keeps_its_inertials(tmp_path):
    design = reading("femur_at_knee").design
    back = load_design(save_design(design, tmp_path / "d.toml"))
    assert back.inertials is not None
    assert back.inertials.femur.com == pytest.approx(design.inertials.femur.com, abs=0.0)
    assert back.inertials.femur.inertia == design.inertials.femur.inertia


def test_unknown_reading_is_a_one_line_error_listing_the_readings():
    with pytest.raises(DesignError) as info:
        reading("rod")
    message = str(info.value)
    assert "\n" not in message and "unknown reading 'rod'" in message
    assert all(n in message for n in READING_NAMES)


def test_script_refuses_an_unknown_reading_before_any_work(tmp_path, capsys):
    out = tmp_path / "out"
    assert _script().main(["--out", str(out), "--readings", "rods,nope"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "unknown reading 'nope'" in err
    assert not out.exists()


@pytest.mark.parametrize("grid", [(), (0.49, -0.1), (0.49, math.nan)])
def test_measure_reading_refuses_a_bad_grid_before_any_work(grid):
    from biped_pin.studies.reading_study import measure_reading

    with pytest.raises(SweepSpecError, match="grid must be positive walking rates"):
        measure_reading(reading("rods"), grid=grid)


@pytest.mark.slow
def test_measure_reading_end_to_end_on_a_design_that_walks():
    """The optimised light legs (stable at 0.49 m/s in the default reading), as rods:
    both band ends bracketed to +-tol around 0.49 m/s, each with a named limit, and the restricted
    analysis of the gait at 0.49 m/s stable by (11) and (13)."""
    from biped_pin.studies.reading_study import measure_reading

    light = paper_design().replace(masses=LinkMasses(**{**paper.MASSES, "femur": 0.329, "tibia": 0.2}))
    r = measure_reading(reading("rods", light), grid=(0.39, 0.49, 0.59), tol=0.02, max_iter=10)
    assert r.total_mass == pytest.approx(light.total_mass(), abs=1e-12)
    assert r.rate == pytest.approx(0.49, abs=1e-12), r.at_paper_rate
    assert r.slowest <= r.rate <= r.fastest
    assert 0.39 - 0.02 <= r.slowest and r.fastest <= 0.59 + 0.02
    for limit, end in ((r.slowest_limit, r.slowest), (r.fastest_limit, r.fastest)):
        assert limit and math.isfinite(end)
    assert 0.0 < r.delta_zero_sq < 1.0 and r.zeta2_star > 0.0
    assert 0.0 < r.peak_torque < 10.0 and 0.0 < r.peak_power < 100.0 and r.spectral_radius < 1.0
    # Each end is the middle of a bracket no wider than 2 tol: a stable row on the inside, a
    # failing one on the outside (or the search bound, still stable).
    rates = {float(row["walking_rate"]): row["status"] for row in r.rows}
    for end, side in ((r.slowest, -1.0), (r.fastest, 1.0)):
        inside = [v for v, s in rates.items() if s == "stable" and 0.0 <= side * (end - v) <= 0.02 + 1e-9]
        outside = [v for v, s in rates.items() if s != "stable" and 0.0 <= side * (v - end) <= 0.02 + 1e-9]
        assert inside and (outside or end in (0.39, 0.59)), (end, rates)


def test_script_writes_table_json_and_figure(tmp_path, capsys):
    """The output path, on the one reading that needs no gait search (the mirror lever)."""
    out = tmp_path / "out"
    assert _script().main(["--out", str(out), "--readings", MIRROR_LEVER, "--processes", "1"]) == 0
    lines = [line for line in (out / "readings.csv").read_text().splitlines() if not line.startswith("#")]
    assert len(lines) == 2 and lines[1].startswith(f"{MIRROR_LEVER},") and "tibia loop opens" in lines[1]
    data = json.loads((out / "readings.json").read_text())
    assert [r["name"] for r in data["readings"]] == [MIRROR_LEVER] and data["readings"][0]["rate"] is None
    assert (out / "readings.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert MIRROR_LEVER in capsys.readouterr().out


# The readings by envelope (biped_pin.studies.reading_envelopes).


def test_a_readings_envelope_problem_fixes_the_papers_masses_at_the_papers_request():
    from biped_pin.studies.reading_envelopes import reading_problem

    problem = reading_problem("body_at_O")
    assert problem is not None
    assert problem.fixed_masses == (1.478, 0.468)
    assert math.isclose(problem.walking_rate, 0.49, rel_tol=1e-12) and math.isclose(problem.steps_per_s, 2.0)
    assert problem.design == reading("body_at_O").design
    assert reading_problem("lever_mirror") is None


def test_reading_envelopes_refuse_an_unknown_reading_before_any_work():
    from biped_pin.studies.reading_envelopes import reading_envelope, reading_envelopes

    with pytest.raises(DesignError, match="rods"):
        reading_envelopes(["rods", "nope"], processes=1)
    row = reading_envelope("lever_mirror")  # no design: a row with its note, no envelope traced
    assert row.status == "no design" and "tibia loop opens" in row.diagnosis


@pytest.mark.slow
def test_a_readings_envelope_with_small_settings_marks_the_papers_request():
    from biped_pin.optimization.envelope import EnvelopeSettings
    from biped_pin.optimization.envelope_cells import LIMITS
    from biped_pin.optimization.global_search import SearchSpace
    from biped_pin.studies.reading_envelopes import reading_envelope

    space = SearchSpace(cubic_points=7, samples_per_degree=2, step_lengths=2, shortest_step=0.9, samples=101)
    settings = EnvelopeSettings(search=space, rate_cells=2, bisections=0, max_iter=2, tries=1, workers=0,
                                step_range=(0.24, 0.25))  # fmt: skip
    row = reading_envelope("rods", settings)
    assert row.request == "0.49 m/s at 2 steps/s" and row.cubic_fraction == 1.0
    assert row.status in ("certified", "no certified gait", "no periodic gait"), row
    limits = {*LIMITS.values(), "instability", "no periodic gait", "inside"}
    assert row.verdict.split(" (")[0] in limits, row
