"""The README's walk-through works as written (copy a design, change a length, export, simulate, view)."""

from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path

import pytest
from _command_lines import run_line

from biped_pin.io.design_toml import design_hash, load_design, save_design
from biped_pin.io.gait_toml import default_gait, save_gait
from biped_pin.mechanism.design import paper_design

ROOT = Path(__file__).resolve().parent.parent


def _walkthrough_lines(title: str = "## Walk-through") -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split(title, 1)[1]
    block = section.split("```bash", 1)[1].split("```", 1)[0]
    return [line for line in block.strip().splitlines() if line.strip()]


@pytest.mark.slow
def test_readme_walkthrough_runs_as_written(tmp_path):
    lines = _walkthrough_lines()
    assert any("export" in line for line in lines) and any(" view " in f" {line} " for line in lines)
    save_design(paper_design(), tmp_path / "results" / "design.toml")  # what the README's first command writes
    made_for = replace(default_gait(), design_hash=design_hash(paper_design()))
    save_gait(made_for, tmp_path / "results" / "gait.toml")
    env = dict(os.environ, MPLBACKEND="Agg")
    for line in lines:
        run_line(line, tmp_path, env, timeout=600)
    assert load_design(tmp_path / "my_biped.toml").geometry.femur_length == 0.25
    assert (tmp_path / "my_model" / "paper_biped.xml").is_file()
    assert (tmp_path / "my_walk" / "trajectory.csv").is_file()
    assert (tmp_path / "my_walk.html").stat().st_size > 10_000


@pytest.mark.slow
def test_readme_target_walkthrough_runs_as_written(tmp_path):
    lines = _walkthrough_lines("### Walk-through: your own target gait")
    assert [line.split()[1] for line in lines[1:]] == ["synth", "reproduce"]
    env = dict(os.environ, MPLBACKEND="Agg")
    for line in lines:
        run_line(line, tmp_path, env)
    results = json.loads((tmp_path / "my_results" / "results.json").read_text())
    assert results["verdict"] == "stable"
    assert abs(results["walking_rate_mps"] - 0.49) < 0.005 and abs(results["steps_per_s"] - 2.0) < 0.02
    assert (tmp_path / "my_results" / "report.md").read_text().strip()
