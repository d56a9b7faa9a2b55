"""URDF + closures sidecar: committed files, parsers, inertials, safe writing, reference configuration."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from biped_pin.errors import OutputExistsError
from biped_pin.mechanism.composition import double_support
from biped_pin.mechanism.design import paper_design
from biped_pin.model import sidecar as sidecar_module
from biped_pin.model import urdf
from biped_pin.output import was_generated

REPO = Path(__file__).resolve().parent.parent
COMMITTED = REPO / "urdf"
REGENERATE = "regenerate with `python scripts/export_example_urdf.py` and commit urdf/"
SCRIPT = REPO / "scripts" / "export_example_urdf.py"

#: Numbers in a committed file may differ from the generator's on another CPU: numpy's SIMD
#: kernels (sin, cos, ...) differ by a few ulps (~1e-16 relative), which the Newton solves of the
#: reference configuration keep at that level. Allowed: |a - b| <= NUMBER_TOL * max(1, |a|).
NUMBER_TOL = 1e-12
_NUMBER = re.compile(r"-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")


def assert_same_file_text(committed: str, generated: str, label: str) -> None:
    """Same text with every number replaced by a placeholder, and the numbers within NUMBER_TOL.

    The first line (the generated-file stamp with its content hash) is left out: the hash covers
    the digits; the stamp's validity is checked with ``was_generated`` instead.
    """
    a_body, b_body = committed.split("\n", 1)[1], generated.split("\n", 1)[1]
    a_skeleton, b_skeleton = _NUMBER.sub("#", a_body), _NUMBER.sub("#", b_body)
    assert a_skeleton == b_skeleton, f"{label}: the structure differs from what biped_pin generates; {REGENERATE}"
    a_nums = np.array([float(x) for x in _NUMBER.findall(a_body)])
    b_nums = np.array([float(x) for x in _NUMBER.findall(b_body)])
    worst = np.abs(a_nums - b_nums) / np.maximum(1.0, np.abs(a_nums))
    k = int(np.argmax(worst)) if worst.size else 0
    assert worst.size == 0 or worst[k] <= NUMBER_TOL, (
        f"{label}: number {a_nums[k]!r} differs from the generator's {b_nums[k]!r} by more than "
        f"{NUMBER_TOL:g} (relative); {REGENERATE}"
    )


@pytest.fixture(scope="module")
def texts() -> dict[str, tuple[str, str]]:
    return urdf.model_file_texts(paper_design())


def test_committed_files_match_the_generator(texts):
    for role, (fname, text) in texts.items():
        path = COMMITTED / fname
        assert path.exists(), f"urdf/{fname} ({role}) is missing; {REGENERATE}"
        assert_same_file_text(path.read_text(encoding="utf-8"), text, f"urdf/{fname}")
        assert was_generated(path), f"urdf/{fname} lacks a valid generated-file stamp; {REGENERATE}"


@pytest.mark.parametrize("fname", ["paper_biped.urdf", "paper_biped_leg.urdf"])
def test_urdf_loads_in_yourdfpy(fname):
    # The massless links (base, cut-point frames, feet) carry an explicit zero <inertial>.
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
    assert sidecar["format"] == sidecar_module.SIDECAR_FORMAT
    assert sidecar["actuated_joint"] == "crank"
    assert [c["name"] for c in sidecar["closures"]] == [
        "right_femur_closure",
        "right_tibia_closure",
        "left_femur_closure",
        "left_tibia_closure",
    ]
    assert set(sidecar["feet"]) == {"right", "left"}
    ref = sidecar["reference_configuration"]
    assert ref["step_length"] == pytest.approx(sidecar_module.DEFAULT_STEP_LENGTH, abs=1e-12)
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
    assert 0.4 < hip[2] < 0.5, f"hip height {hip[2]} m (the paper's reading: about 0.46 m)"


def test_fallback_step_length_for_a_short_design():
    design = paper_design()
    small = design.replace(geometry=dataclasses.replace(design.geometry, crank_length=0.016), name="small")
    support, note = sidecar_module.reference_double_support(small.geometry)
    grid = np.linspace(0.0, 2.0 * math.pi, 360, endpoint=False)
    coarse = [double_support(small.geometry, float(x)) for x in grid]
    best = max((c for c in coarse if c.is_upright), key=lambda c: c.step_length)
    fine = np.linspace(best.crank_angle_minus - 0.02, best.crank_angle_minus + 0.02, 81)
    reach = max(c.step_length for c in (double_support(small.geometry, float(x)) for x in fine) if c.is_upright)
    assert note.startswith("90%"), note
    assert support.step_length == pytest.approx(0.9 * reach, rel=1e-3), "fallback is 90 % of the largest upright step"
    sidecar = sidecar_module.biped_closures(small)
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
    # Same code, same machine, same numpy dispatch: the script's output is this process's, bit for bit.
    done = subprocess.run([sys.executable, str(SCRIPT), "--out", str(tmp_path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    for fname, text in texts.values():
        assert (tmp_path / fname).read_text(encoding="utf-8") == text


def test_the_comparison_catches_a_changed_number_and_a_changed_structure(texts):
    _, text = texts["closures"]
    with pytest.raises(AssertionError, match="differs from the generator"):
        assert_same_file_text(text.replace("0.248", "0.2480000001", 1), text, "edited")
    with pytest.raises(AssertionError, match="structure differs"):
        assert_same_file_text(text.replace('"crank"', '"motor"', 1), text, "edited")


@pytest.mark.slow
@pytest.mark.parametrize("disabled", ["X86_V4", "X86_V3"])
def test_committed_files_match_the_generator_under_other_simd_kernels(tmp_path, disabled):
    # numpy dispatches sin, cos, ... to per-CPU SIMD kernels; disabling a group switches kernels on a CPU
    # that has it (on one that lacks it numpy only warns, and the run is the default one).
    env = {**os.environ, "NPY_DISABLE_CPU_FEATURES": disabled}
    probe = f"from numpy._core._multiarray_umath import __cpu_features__ as f; print(f.get({disabled!r}, False))"
    active = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True)
    assert active.stdout.strip() == "False", f"NPY_DISABLE_CPU_FEATURES={disabled} did not take effect"
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--out", str(tmp_path)], env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    for fname in sorted(p.name for p in COMMITTED.iterdir()):
        generated = (tmp_path / fname).read_text(encoding="utf-8")
        assert_same_file_text((COMMITTED / fname).read_text(encoding="utf-8"), generated, f"urdf/{fname} ({disabled})")
