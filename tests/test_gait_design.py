"""Gaits belong to designs: the content hash a gait file records, and the commands that use it.

The hash is checked against properties (name-blind, sensitive to any number, stable through
a save/load round trip), the shipped gait against the paper's design computed here, and the
commands' choice of gait through what they print and exit with.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import pytest

from biped_pin.app.cli._args import load_gait_for
from biped_pin.app.cli.main import main
from biped_pin.errors import GaitFileError, GaitNeededError
from biped_pin.io.design_toml import design_hash, load_design, save_design
from biped_pin.io.gait_toml import default_gait, gait_to_toml, load_gait, save_gait
from biped_pin.mechanism.design import paper_design


def _heavier(design):
    return replace(design, masses=replace(design.masses, femur=design.masses.femur * 1.1))


def test_design_hash_ignores_the_name_and_sees_every_number(tmp_path):
    paper = paper_design()
    h = design_hash(paper)
    assert len(h) == 64 and int(h, 16) >= 0
    assert design_hash(replace(paper, name="renamed")) == h
    assert design_hash(_heavier(paper)) != h
    moved = replace(paper, geometry=replace(paper.geometry, tibia_length=paper.geometry.tibia_length + 1e-9))
    assert design_hash(moved) != h
    path = save_design(paper, tmp_path / "d.toml")
    assert design_hash(load_design(path)) == h  # floats are written by repr: exact round trip


def test_the_shipped_gait_records_the_paper_design():
    assert default_gait().design_hash == design_hash(paper_design())


def test_gait_file_round_trips_its_design_hash(tmp_path):
    gait = replace(default_gait(), design_hash=design_hash(_heavier(paper_design())))
    assert load_gait(save_gait(gait, tmp_path / "g.toml")) == gait
    assert "design_hash" not in gait_to_toml(replace(gait, design_hash=None))


@pytest.mark.parametrize("value", ['"abc"', "3", '"' + "G" * 64 + '"'])
def test_malformed_design_hash_names_the_field(tmp_path, value):
    text = gait_to_toml(default_gait()).replace('design_hash = "', 'design_hash_was = "')
    text = text.replace("design_hash_was = ", f"design_hash = {value} # ", 1)
    path = tmp_path / "g.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(GaitFileError, match="design_hash"):
        load_gait(path)


def test_without_gait_a_design_uses_its_own_or_says_which_command_makes_one(tmp_path):
    paper = paper_design()
    assert load_gait_for(None, paper, None) == default_gait()
    other = _heavier(paper)
    design_path = save_design(other, tmp_path / "design.toml")
    with pytest.raises(GaitNeededError, match="biped-pin optimize --design") as err:
        load_gait_for(None, other, str(design_path))
    assert "\n" not in str(err.value)
    # a gait made for another design next to it is not taken
    save_gait(default_gait(), tmp_path / "gait.toml")
    with pytest.raises(GaitNeededError):
        load_gait_for(None, other, str(design_path))
    own = replace(default_gait(), name="own", design_hash=design_hash(other))
    save_gait(own, tmp_path / "gait.toml", force=True)
    assert load_gait_for(None, other, str(design_path)) == own


def test_a_gait_of_another_design_warns(tmp_path, caplog):
    path = save_gait(default_gait(), tmp_path / "g.toml")
    with caplog.at_level(logging.WARNING, logger="biped_pin"):
        assert load_gait_for(str(path), paper_design(), None) == default_gait()
    assert not caplog.records
    with caplog.at_level(logging.WARNING, logger="biped_pin"):
        load_gait_for(str(path), _heavier(paper_design()), None)
    assert "made for another design" in caplog.text


@pytest.mark.parametrize("command", ["simulate", "stability", "animate"])
def test_commands_on_a_design_without_gait_fail_in_one_line_and_write_nothing(tmp_path, capsys, command):
    design_path = save_design(_heavier(paper_design()), tmp_path / "design.toml")
    out = tmp_path / ("walk.html" if command == "animate" else "walk")
    args = [command, "--design", str(design_path)]
    args += [] if command == "stability" else ["--out", str(out)]
    args += ["--steps", "2"]
    assert main(args) == 1
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "no gait of its own" in err[0] and "biped-pin optimize" in err[0], err
    assert not out.exists()
