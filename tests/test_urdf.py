"""URDF + closures sidecar: committed files, parsers, inertials, safe writing, reference configuration."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from biped_pin.errors import OutputExistsError
from biped_pin.mechanism.composition import double_support
from biped_pin.mechanism.design import paper_design
from biped_pin.model import urdf
from biped_pin.output import was_generated

REPO = Path(__file__).resolve().parent.parent
COMMITTED = REPO / "urdf"
REGENERATE = "regenerate with `python scripts/export_example_urdf.py` and commit urdf/"


@pytest.fixture(scope="module")
def texts() -> dict[str, tuple[str, str]]:
    return urdf.model_file_texts(paper_design())


def test_committed_files_match_the_generator(texts):
    for role, (fname, text) in texts.items():
        path = COMMITTED / fname
        assert path.exists(), f"urdf/{fname} ({role}) is missing; {REGENERATE}"
        assert path.read_bytes() == text.encode("utf-8"), (
            f"urdf/{fname} differs from what biped_pin generates; {REGENERATE}"
        )
        assert was_generated(path), f"urdf/{fname} lacks a valid generated-file stamp; {REGENERATE}"


@pytest.mark.parametrize("fname", ["paper_biped.urdf", "paper_biped_leg.urdf"])
def test_urdf_loads_in_yourdfpy(fname):
    # The massless links (base, cut-point frames, feet) have no <inertial>; yourdfpy accepts that.
    robot = yourdfpy.URDF.load(str(COMMITTED / fname), build_scene_graph=True, load_meshes=True)
    assert robot.validate(), f"yourdfpy rejects {fname}"
    assert robot.scene is not None and len(robot.scene.geometry) > 0, f"{fname}: no visual geometry in the scene"
    robot.update_cfg({name: 0.1 for name in robot.actuated_joint_names})
    assert np.all(np.isfinite(robot.get_transform("right_foot", "body")))


def test_urdf_loads_in_pinocchio():
    biped = pin.buildModelFromUrdf(str(COMMITTED / "paper_biped.urdf"))
    leg = pin.buildModelFromUrdf(str(COMMITTED / "paper_biped_leg.urdf"))
    assert (biped.nq, biped.nv) == (17, 12), "biped: 3 base + crank(2) + per leg hip, knee + 2 continuous couplers"
    assert (leg.nq, leg.nv) == (8, 5)
    geom = pin.buildGeomFromUrdf(biped, str(COMMITTED / "paper_biped.urdf"), pin.GeometryType.VISUAL)
    assert geom.ngeoms > 0


def test_names_of_joints_links_and_frames():
    model = pin.buildModelFromXML(urdf.biped_urdf())
    joints = set(model.names[1:])
    expected = {"base_x", "base_z", "base_pitch", "crank"}
    for leg in ("right", "left"):
        expected |= {f"{leg}_hip", f"{leg}_knee", f"{leg}_femur_coupler", f"{leg}_tibia_coupler"}
        for frame in ("femur_coupler_D", "femur_D", "tibia_coupler_F", "tibia_F", "foot"):
            assert model.existFrame(f"{leg}_{frame}"), f"frame {leg}_{frame} missing"
    assert joints == expected
    # One rigid driving body: both legs' couplers hang on the single crank link.
    crank = model.getJointId("crank")
    for leg in ("right", "left"):
        for role in ("femur_coupler", "tibia_coupler"):
            assert model.parents[model.getJointId(f"{leg}_{role}")] == crank
    assert model.joints[crank].nq == 2, "the crank is continuous (cos, sin)"


def test_total_mass_matches_design_and_paper():
    design = paper_design()
    model = pin.buildModelFromXML(urdf.biped_urdf(design))
    mass = pin.computeTotalMass(model)
    assert mass == pytest.approx(design.total_mass(), abs=1e-12)
    assert abs(mass - 6.275) <= 0.01, f"total mass {mass} kg, paper 6.275 kg"


def test_inertias_are_physical_and_planar_moment_is_kept():
    design = paper_design()
    model = pin.buildModelFromXML(urdf.biped_urdf(design))
    planar = design.leg_inertials()
    for name in ("right_femur", "left_tibia", "crank", "body"):
        inertia = model.inertias[model.frames[model.getBodyId(name)].parentJoint]
        i = inertia.inertia
        ixx, iyy, izz = np.diag(i)
        assert np.allclose(i, np.diag(np.diag(i))), f"{name}: inertia must be diagonal"
        assert ixx + iyy > izz and iyy + izz > ixx and ixx + izz > iyy, f"{name}: triangle inequality"
        assert min(ixx, iyy, izz) > 0.0
    femur = model.inertias[model.getJointId("right_hip")]
    assert femur.inertia[1, 1] == pytest.approx(planar.femur.inertia, rel=1e-15)
    assert femur.lever == pytest.approx([planar.femur.com[0], 0.0, planar.femur.com[1]], abs=1e-15)


def test_sidecar_contents(texts):
    sidecar = json.loads(texts["closures"][1])
    assert sidecar["format"] == urdf.SIDECAR_FORMAT
    assert sidecar["actuated_joint"] == "crank"
    assert [c["name"] for c in sidecar["closures"]] == [
        "right_femur_closure",
        "right_tibia_closure",
        "left_femur_closure",
        "left_tibia_closure",
    ]
    assert set(sidecar["feet"]) == {"right", "left"}
    ref = sidecar["reference_configuration"]
    assert ref["step_length"] == pytest.approx(urdf.DEFAULT_STEP_LENGTH, abs=1e-12)
    assert ref["step_length_rule"] == "requested"
    assert ref["stance"] == "right"
    leg = json.loads(texts["leg_closures"][1])
    assert leg["kind"] == "leg" and set(leg["feet"]) == {"right"} and leg["configuration_map"]["base"] == []


def test_reference_configuration_stands_on_the_ground(texts):
    model = pin.buildModelFromXML(texts["urdf"][1])
    ref = json.loads(texts["closures"][1])["reference_configuration"]
    q = pin.neutral(model)
    for name, value in ref["joints"].items():
        j = model.joints[model.getJointId(name)]
        if j.nq == 2:
            q[j.idx_q : j.idx_q + 2] = (math.cos(value), math.sin(value))
        else:
            q[j.idx_q] = value
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    stance = data.oMf[model.getFrameId("right_foot")].translation
    swing = data.oMf[model.getFrameId("left_foot")].translation
    assert abs(stance[0]) < 1e-12 and abs(stance[2]) < 1e-12, f"stance foot at {stance}, expected the origin"
    assert abs(swing[2]) < 1e-12, f"swing foot height {swing[2]} m, expected 0"
    assert swing[0] == pytest.approx(ref["step_length"], abs=1e-12), "swing foot must be one step ahead"
    hip = data.oMf[model.getFrameId("right_hip")].translation
    assert 0.4 < hip[2] < 0.5, f"hip height {hip[2]} m (DESIGN.md: about 0.46 m)"


def test_fallback_step_length_for_a_short_design():
    design = paper_design()
    small = design.replace(geometry=dataclasses.replace(design.geometry, crank_length=0.016), name="small")
    support, note = urdf.reference_double_support(small.geometry)
    grid = np.linspace(0.0, 2.0 * math.pi, 360, endpoint=False)
    coarse = [double_support(small.geometry, float(x)) for x in grid]
    best = max((c for c in coarse if c.is_upright), key=lambda c: c.step_length)
    fine = np.linspace(best.crank_angle_minus - 0.02, best.crank_angle_minus + 0.02, 81)
    reach = max(c.step_length for c in (double_support(small.geometry, float(x)) for x in fine) if c.is_upright)
    assert note.startswith("90%"), note
    assert support.step_length == pytest.approx(0.9 * reach, rel=1e-3), "fallback is 90 % of the largest upright step"
    sidecar = urdf.biped_closures(small)
    assert sidecar["reference_configuration"]["step_length"] == pytest.approx(support.step_length)


def test_write_model_files_fresh_and_rewrite(tmp_path, texts):
    paths = urdf.write_model_files(paper_design(), tmp_path / "out")
    assert {p.name for p in paths.values()} == {fname for fname, _ in texts.values()}
    for role, path in paths.items():
        assert path.read_text(encoding="utf-8") == texts[role][1]
    urdf.write_model_files(paper_design(), tmp_path / "out")  # our own files: replaced silently
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(p.name for p in paths.values())
    assert [p.name for p in tmp_path.iterdir()] == ["out"], "the staging folder must be removed"


def test_write_model_files_refuses_foreign_files(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    foreign = out / "paper_biped.urdf"
    foreign.write_text("<robot name='mine'/>\n")
    with pytest.raises(OutputExistsError, match="paper_biped.urdf"):
        urdf.write_model_files(paper_design(), out)
    assert foreign.read_text() == "<robot name='mine'/>\n"
    assert sorted(p.name for p in out.iterdir()) == ["paper_biped.urdf"], "nothing may be written on refusal"
    urdf.write_model_files(paper_design(), out, force=True)
    assert was_generated(foreign)
    edited = out / "paper_biped.closures.json"
    edited.write_text(edited.read_text().replace('"crank"', '"motor"', 1))
    with pytest.raises(OutputExistsError, match="closures.json"):
        urdf.write_model_files(paper_design(), out)


def test_export_script_smoke(tmp_path, texts):
    import subprocess
    import sys

    script = REPO / "scripts" / "export_example_urdf.py"
    done = subprocess.run([sys.executable, str(script), "--out", str(tmp_path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    for fname, text in texts.values():
        assert (tmp_path / fname).read_text(encoding="utf-8") == text
