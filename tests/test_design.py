"""Design data model and TOML files."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from biped_pin.errors import DesignError, DesignFileError, LinkageAssemblyError, OutputExistsError
from biped_pin.io.design_toml import design_to_toml, load_design, save_design
from biped_pin.mechanism.design import BipedDesign, paper_design, replace_geometry
from biped_pin.mechanism.inertia import LinkInertial, slender_rod_inertials

PAPER_TOTAL_MASS = 6.275  # [kg], paper Sec. IV-B


def test_total_mass_counts_the_body_once_per_mechanism():
    design = paper_design()
    assert design.total_mass() == pytest.approx(PAPER_TOTAL_MASS, abs=0.01)
    assert design.total_mass() == pytest.approx(2 * design.masses.per_mechanism(), abs=1e-12)


def test_slender_rod_inertia_closed_form():
    design = paper_design()
    inertials = slender_rod_inertials(design.geometry, design.masses)
    femur = inertials.femur
    L = design.geometry.femur_length
    assert femur.com == pytest.approx((L / 2, 0.0))
    assert femur.inertia == pytest.approx(design.masses.femur * L**2 / 12)
    tibia = inertials.tibia  # rod F-P, frame at the knee
    g = design.geometry
    assert tibia.com[0] == pytest.approx((g.tibia_length - g.tibia_lever_length) / 2)
    assert tibia.inertia == pytest.approx(design.masses.tibia * (g.tibia_length + g.tibia_lever_length) ** 2 / 12)
    crank = inertials.crank  # triangle of three rods: mass adds up
    assert crank.mass == pytest.approx(design.masses.crank + design.masses.crank_arm + design.masses.crank_web)


def test_toml_round_trip(tmp_path: Path):
    design = paper_design()
    path = save_design(design, tmp_path / "d.toml")
    assert load_design(path) == design
    inertials = dataclasses.replace(design.leg_inertials(), femur=LinkInertial(1.5, (0.1, 0.0), 0.01))
    custom = dataclasses.replace(design, inertials=inertials, name="custom")
    assert load_design(save_design(custom, tmp_path / "c.toml")) == custom


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "design.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "edit,expected",
    [
        (lambda t: t.replace("crank_length = 0.021", ""), "missing key"),
        (lambda t: t.replace("crank_length = 0.021", "crank_lenght = 0.021"), "crank_lenght"),
        (lambda t: t.replace("femur = 1.478", 'femur = "heavy"'), "masses.femur"),
        (lambda t: t.replace("tibia_branch = -1", "tibia_branch = 2"), "geometry.tibia_branch"),
        (lambda t: t.replace("femur_coupler_length = 0.108", "femur_coupler_length = -0.1"), "femur_coupler_length"),
        (lambda t: t.replace("[masses]", "[masses"), "not valid TOML"),
        (lambda t: t.replace('format = "biped_pin.design/1"', 'format = "other"'), "format"),
    ],
)
def test_malformed_design_file_names_file_and_key(tmp_path, edit, expected):
    path = _write(tmp_path, edit(design_to_toml(paper_design())))
    with pytest.raises(DesignFileError) as info:
        load_design(path)
    assert str(path) in str(info.value)
    assert expected in str(info.value)


def test_unbuildable_design_file_names_the_loop(tmp_path):
    text = design_to_toml(paper_design()).replace("crank_length = 0.021", "crank_length = 0.06")
    with pytest.raises(DesignFileError, match="femur loop cannot close"):
        load_design(_write(tmp_path, text))


def test_unbuildable_design_object_raises_assembly_error():
    with pytest.raises(LinkageAssemblyError):
        replace_geometry(paper_design(), crank_length=0.06)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(DesignFileError, match="cannot read"):
        load_design(tmp_path / "nope.toml")


def test_save_never_overwrites_a_users_file(tmp_path):
    user = tmp_path / "mine.toml"
    user.write_text("# my notes\n")
    with pytest.raises(OutputExistsError, match="--force"):
        save_design(paper_design(), user)
    assert user.read_text() == "# my notes\n"
    save_design(paper_design(), user, force=True)
    assert load_design(user) == paper_design()


def test_save_replaces_its_own_file_but_not_an_edited_copy(tmp_path):
    path = save_design(paper_design(), tmp_path / "d.toml")
    save_design(paper_design(), path)  # ours, unedited: replaced silently
    edited = path.read_text().replace("crank_length = 0.021", "crank_length = 0.022")
    path.write_text(edited)
    with pytest.raises(OutputExistsError):
        save_design(paper_design(), path)
    assert path.read_text() == edited


def test_design_validates_fields():
    with pytest.raises(DesignError, match="masses.femur"):
        dataclasses.replace(paper_design().masses, femur=0.0)
    with pytest.raises(DesignError, match="name"):
        BipedDesign(paper_design().geometry, paper_design().masses, name="bad name!")
