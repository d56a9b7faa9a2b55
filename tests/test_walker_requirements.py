"""Walker requirements of a leg and the length-scaled masses a synthesised design gets.

References: the paper design's own double support and body pitch (README table: largest level
step 0.2565 m, body pitch 4.8 deg) and the mass-per-length rule checked link by link.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

from biped_pin.app.cli.main import main
from biped_pin.io.design_toml import load_design
from biped_pin.mechanism.design import paper_geometry, paper_masses
from biped_pin.mechanism.walker_requirements import length_scaled_masses, rod_lengths, walker_requirements


def test_paper_leg_meets_every_requirement_at_its_step():
    reqs = {r.name: r for r in walker_requirements(paper_geometry(), 0.245)}
    assert all(r.holds for r in reqs.values()), reqs
    assert abs(reqs["double_support"].value - 0.2565) < 5e-4  # README: largest level step
    assert abs(reqs["body_pitch_deg"].value - 4.8) < 0.05  # README: +4.8 deg at double support
    # margins: how far inside the limit (a lower bound: value - limit; the pitch bound: limit - |value|)
    assert abs(reqs["body_pitch_deg"].margin - (15.0 - 4.8)) < 0.05
    assert abs(reqs["double_support"].margin - (0.2565 - 0.245)) < 5e-4
    assert all(r.margin > 0 for r in reqs.values())


def test_the_reach_margin_raises_the_double_support_limit():
    # the paper leg reaches 0.2565 m: 0.25 m with a 2 % margin needs 0.255 m (holds), 3 % 0.2575 m (fails)
    ok = walker_requirements(paper_geometry(), 0.25, reach_margin=0.02)[0]
    short = walker_requirements(paper_geometry(), 0.25, reach_margin=0.03)[0]
    assert ok.holds and abs(ok.limit - 0.255) < 1e-12
    assert not short.holds and short.margin < 0


def test_a_step_beyond_the_legs_reach_fails_double_support_without_raising():
    reqs = walker_requirements(paper_geometry(), 0.30)
    assert len(reqs) == 1 and reqs[0].name == "double_support" and not reqs[0].holds
    assert reqs[0].value < 0.30


def test_masses_keep_the_reference_mass_per_length():
    ref = paper_geometry()
    assert length_scaled_masses(ref, ref, paper_masses()) == paper_masses()
    longer = replace(ref, femur_length=ref.femur_length * 1.2, tibia_length=ref.tibia_length * 0.9)
    masses = length_scaled_masses(longer, ref, paper_masses())
    new, old = rod_lengths(longer), rod_lengths(ref)
    for link in new:
        per_length = getattr(masses, link) / new[link], getattr(paper_masses(), link) / old[link]
        if link == "body":
            assert getattr(masses, link) == paper_masses().body
        else:
            assert math.isclose(*per_length, rel_tol=1e-12), link
    assert math.isclose(masses.femur, paper_masses().femur * 1.2, rel_tol=1e-12)
    web = math.dist(
        (ref.crank_length, 0.0),
        (ref.crank_arm_length * math.cos(ref.alpha_mech), ref.crank_arm_length * math.sin(ref.alpha_mech)),
    )
    assert math.isclose(old["crank_web"], web, rel_tol=1e-12)


def test_synth_writes_scaled_masses_and_reports_each_requirement(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["-q", "synth", "--fast", "--out", str(out)]) == 0
    summary = json.loads((out / "synthesis.json").read_text())
    reqs = summary["walker_requirements"]
    for name in ("double_support", "swing_clearance_m", "body_pitch_deg", "transmission_femur_deg"):
        assert isinstance(reqs[name]["holds"], bool)
    design = load_design(out / "design.toml")
    expected = length_scaled_masses(design.geometry, paper_geometry(), paper_masses())
    assert design.masses == expected and design.masses != paper_masses()
    # measured: the unconstrained Winter leg's body is mounted at ~123 deg (limit 15)
    assert not reqs["body_pitch_deg"]["holds"] and not reqs["all_hold"]
    assert reqs["constrained_fit"] is False
    # --require-walker makes them constraints of the fit: recomputed here from the written design
    assert main(["-q", "synth", "--fast", "--require-walker", "--out", str(tmp_path / "r")]) == 0
    walker = load_design(tmp_path / "r" / "design.toml").geometry
    recomputed = walker_requirements(walker, 0.245, reach_margin=0.02)
    assert all(r.holds for r in recomputed), recomputed
    written = json.loads((tmp_path / "r" / "synthesis.json").read_text())["walker_requirements"]
    assert written["all_hold"] and written["constrained_fit"]


def test_a_step_no_leg_within_the_bounds_makes_is_refused_in_one_line(tmp_path, capsys):
    out = tmp_path / "s"
    capsys.readouterr()
    assert main(["-q", "synth", "--fast", "--require-walker", "--step-length", "1.8", "--out", str(out)]) == 1
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "step length 1.8 m" in err[0] and "1.6 m" in err[0], err
    assert not out.exists()


def test_a_stride_no_linkage_can_follow_is_refused_in_one_line(tmp_path, capsys):
    import numpy as np

    from biped_pin.mechanism.target_gait import TargetGait
    from biped_pin.mechanism.target_gait_csv import save_target_csv

    phase = np.arange(100) / 100  # femur sweeping 170 deg, knee oscillating twice per stride
    femur = np.radians(-90 + 85 * np.sin(2 * np.pi * phase))
    tibia = femur + np.radians(-20 + 60 * np.sin(4 * np.pi * phase))
    target = save_target_csv(TargetGait(phase, femur, tibia, source="impossible"), tmp_path / "t.csv")
    out = tmp_path / "s"
    capsys.readouterr()
    assert main(["-q", "synth", "--fast", "--target", str(target), "--out", str(out)]) == 1
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "RMS error" in err[0] and "limit 15 deg" in err[0], err
    assert not out.exists()
