"""Design-agnostic gait discovery, density mass bounds and the explained infeasibility.

References: the README's measurement that every periodic gait of the paper's masses takes
0.28-0.31 s per step (here with a stated +-0.015 s for the scan's other shapes), the paper
leg's largest level step 0.2565 m, and the identity of the density bounds on the paper's leg.
The end-to-end test runs the issue's commands: synth -> reproduce -> certified or diagnosed.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest

from biped_pin.app.cli.main import main
from biped_pin.mechanism.design import paper_design
from biped_pin.optimization.discovery import (
    SCAN_SHAPES,
    density_mass_bounds,
    family_start,
    scan_family,
    with_design_bounds,
)
from biped_pin.optimization.problem import GaitProblem


def test_density_bounds_are_the_paper_bounds_on_the_paper_leg_and_follow_the_lengths():
    paper = paper_design()
    assert density_mass_bounds(paper) == ((0.2, 4.0), (0.2, 4.0))
    assert with_design_bounds(GaitProblem()) == GaitProblem()  # the paper's optimisation is unchanged
    g = paper.geometry
    longer = replace(paper, geometry=replace(g, femur_length=g.femur_length * 1.1))
    (f_lo, f_hi), tibia = density_mass_bounds(longer)
    assert math.isclose(f_lo, 0.22, rel_tol=1e-12) and math.isclose(f_hi, 4.4, rel_tol=1e-12)
    assert tibia == (0.2, 4.0)
    problem = with_design_bounds(GaitProblem(design=longer))
    assert problem.femur_mass_bounds == (f_lo, f_hi)


def test_the_paper_masses_family_takes_the_readme_step_times():
    paper = paper_design()
    problem = GaitProblem(design=paper, fixed_masses=(paper.masses.femur, paper.masses.tibia))
    members = scan_family(problem)
    assert len(members) == len(SCAN_SHAPES)  # the paper leg clears the ground with every shape
    times = [m.step_time for m in members]
    assert 0.28 - 0.015 <= min(times) and max(times) <= 0.31 + 0.015, times
    start = family_start(problem, members, tries=2)
    assert start is not None and start.tries == 2
    nearest = min(times, key=lambda t: abs(math.log(t * problem.steps_per_s)))
    assert any(m.step_time == nearest and m.crank_progress == start.point.crank_progress for m in members)


def test_a_step_beyond_reach_names_the_largest_level_step(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["-q", "optimize", "--out", str(out), "--rate", "0.6"]) == 1  # 0.3 m steps
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "step length 0.3 m" in err[0] and "largest level step 0.2565 m" in err[0], err
    assert not out.exists()


def _certified_or_diagnosed(code: int, out, capsys) -> str:
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip() and not line.startswith("[")]
    if code == 0:
        results = json.loads((out / "results.json").read_text())
        assert results["verdict"] == "stable"
        return "certified"
    assert code == 1 and len(err) == 1, err
    line = err[0]
    if "not certified" in line:  # a gait was found but the full-order check refused it: report written
        assert json.loads((out / "results.json").read_text())["verdict"] != "stable"
        return "diagnosed"
    assert not out.exists()
    assert "Traceback" not in line and "LSQ" not in line and "Singular matrix" not in line
    assert "binding" in line and ("steps/s" in line or "largest level step" in line), line
    return "diagnosed"


@pytest.mark.slow
@pytest.mark.parametrize("pitch", [None, "15"])
def test_synth_then_reproduce_ends_certified_or_diagnosed(tmp_path, capsys, pitch):
    synth = tmp_path / "s"
    args = ["-q", "synth", "--fast", "--out", str(synth)] + ([] if pitch is None else ["--max-body-pitch-deg", pitch])
    assert main(args) == 0
    out = tmp_path / "r"
    code = main(
        [
            "-q",
            "reproduce",
            "--design",
            str(synth / "design.toml"),
            "--out",
            str(out),
            "--no-studies",
            "--max-iter",
            "12",
        ]
    )
    outcome = _certified_or_diagnosed(code, out, capsys)
    # measured: the unbounded Winter leg (body at ~123 deg) scuffs on every family gait
    if pitch is None:
        assert outcome == "diagnosed"


def test_the_diagnosis_names_the_binding_constraint_the_reachable_rates_and_the_friction():
    from types import MappingProxyType, SimpleNamespace

    from biped_pin.optimization.diagnosis import explain_infeasible
    from biped_pin.optimization.discovery import FamilyMember

    problem = GaitProblem()  # 0.49 m/s at 2 steps/s: 0.245 m steps, 0.5 s per step
    evaluation = SimpleNamespace(failure=None, failure_constraint=None, margins={"friction": -0.1}, impulse=(0.3, 1.0))
    result = SimpleNamespace(
        problem=problem, violations=MappingProxyType({"step_time": 0.2, "friction": 0.1}), evaluation=evaluation
    )
    members = tuple(FamilyMember(1.0, 0.5, (0.3, 0.6, 0.8), t, -2.0) for t in (0.2, 0.25, 0.3))
    line = explain_infeasible(problem, result, members)
    # by hand: step_time 0.2/0.5 s outweighs friction 0.1/1; 1/0.3..1/0.2 = 3.33..5 steps/s; x 0.245 m
    assert "binding constraint step_time, violated by 0.2 s" in line
    assert "take 0.2-0.3 s per step" in line and "3.33-5 steps/s, 0.817-1.23 m/s" in line
    assert "--rate 0.817 --steps-per-s 3.33" in line
    assert "friction needs mu >= 0.75" in line  # 0.65 + 0.1 (stance) > 0.3 (impact |f_T|/f_N)
    assert "\n" not in line
