"""The walking MJCF and a certified gait walked in MuJoCo with a controller built from MuJoCo's own dynamics.

References are biped_pin's own certificate of the gait (the full-order fixed point, its step time,
speed and dominant eigenvalue), computed here, never typed in. MuJoCo is part of the test extra.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

import biped_pin as bp
from biped_pin.app.mujoco_walk import per_step_contraction, walk_in_mujoco
from biped_pin.dynamics.tabulated import tabulate
from biped_pin.errors import MjcfError, MujocoWalkError
from biped_pin.model.mjcf import FOOT_RADIUS, biped_mjcf
from biped_pin.model.mjcf_walking import WalkingContact
from biped_pin.model.walker_build import paper_walker
from biped_pin.walking.control import PDControl
from biped_pin.walking.simulation import simulate
from biped_pin.walking.trajectory import SimulationOptions


def test_walking_mjcf_has_point_feet_plastic_contact_and_implicitfast():
    settings = WalkingContact()
    text = biped_mjcf(walking=settings)
    m = mujoco.MjModel.from_xml_string(text)
    assert m.opt.timestep == 1e-4 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and m.npair == 2 and m.nu == 1
    assert not m.actuator_ctrllimited[0] and m.actuator_trnid[0, 0] == m.joint("crank").id
    np.testing.assert_array_equal(m.pair_solref[:, 1], settings.damping_ratio)
    assert settings.damping_ratio > 1.0  # plastic: over-damped, no rebound
    np.testing.assert_array_equal(m.pair_friction[:, 0], 0.65)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for leg in ("right", "left"):  # the foot point (sphere centre) is the contact point: dist = foot z
        geom = m.geom(f"{leg}_foot_geom_0")
        assert geom.size[0] == settings.foot_radius
        np.testing.assert_allclose(d.geom_xpos[geom.id], d.site(f"{leg}_foot").xpos, atol=1e-15)
    assert d.ncon == 2 and np.all(np.abs(d.contact.dist) < 1e-9)  # both feet touch at the reference pose
    # Only the pairs collide: no geom generates contacts dynamically.
    floor = ET.fromstring(text).find(".//geom[@name='floor']")
    assert floor.get("conaffinity") == "0"


def test_plain_export_is_unchanged_by_the_walking_variant():
    m = mujoco.MjModel.from_xml_string(biped_mjcf())
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and m.npair == 0
    assert m.geom("right_foot_geom_0").size[0] == FOOT_RADIUS and m.actuator_ctrllimited[0]


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [("damping_ratio", 0.0, "damping_ratio must be a positive"), ("time_constant", 1e-4, "below 2 time steps")],
)
def test_bad_walking_settings_are_named(field, value, message):
    with pytest.raises(MjcfError, match=message):
        WalkingContact(**{field: value})


#: The main job's gait: ``biped-pin optimize --out DIR --rate 0.49 --steps-per-s 2`` (the paper's
#: request; femur 0.329 kg, tibia 0.200 kg), copied from DIR; its certificate is recomputed below.
MAIN_JOB_GAIT = Path(__file__).resolve().parent / "data" / "main_job_gait"


@pytest.fixture(scope="module")
def certified():
    design = bp.load_design(MAIN_JOB_GAIT / "design.toml")
    gait = bp.load_gait(MAIN_JOB_GAIT / "gait.toml")
    analysis = bp.analyse_gait(design, gait, steps=3)
    assert analysis.verdict == "stable"
    return design, gait, analysis


def _walk(certified, scale: float, steps: int):
    design, gait, analysis = certified
    x0 = np.array(analysis.fixed_point.state, float)
    x0[2:] *= scale
    return walk_in_mujoco(design, gait.virtual_constraint(design.geometry), gait.controller, x0, steps=steps)


@pytest.fixture(scope="module")
def nominal(certified):
    return _walk(certified, 1.0, 20)


@pytest.mark.slow
def test_the_certified_gait_walks_20_steps_at_its_step_time_and_speed(certified, nominal):
    """Every one of 20 MuJoCo steps within 0.5 % of biped_pin's certified step time and speed.

    Measured (MuJoCo 4.2.0, the shipped contact): step time -0.25 % .. +0.23 %, speed -0.22 % ..
    +0.24 %; the stance foot never loses contact and its largest |F_T/F_N| is 0.32 (biped_pin: 0.30).
    """
    step = certified[2].orbit_step
    assert nominal.completed, f"MuJoCo walk stopped: {nominal.reason} after {len(nominal.steps)} steps"
    times = np.array([s.duration for s in nominal.steps])
    speeds = np.array([s.speed for s in nominal.steps])
    worst_t, worst_v = np.abs(times / step.duration - 1).max(), np.abs(speeds / step.speed - 1).max()
    assert worst_t < 0.005, f"step times {times} s vs certified {step.duration:.5f} s"
    assert worst_v < 0.005, f"speeds {speeds} m/s vs certified {step.speed:.5f} m/s"
    assert nominal.contact_lost == 0
    assert max(s.max_friction_ratio for s in nominal.steps) < 0.65  # never slips


def _biped_pin_contraction(certified, scale: float, steady: float) -> float:
    """The same measurement on biped_pin's own hybrid simulation (its orbit's step time as the steady one)."""
    design, gait, analysis = certified
    walker = paper_walker(design)
    x0 = np.array(analysis.fixed_point.state, float)
    x0[2:] *= scale
    traj = simulate(
        walker,
        tabulate(walker),
        gait.virtual_constraint(design.geometry),
        gait.controller,
        x0,
        "right",
        SimulationOptions(steps=6),
    )
    assert traj.completed, traj.detail
    e = np.array([s.duration for s in traj.steps]) - steady
    return float(np.exp(np.mean(np.log(np.abs(e[1:] / e[:-1])))))


@pytest.fixture(scope="module")
def contractions(certified, nominal):
    """Per-step contraction of the step-time error after +-5 % of the post-impact velocities (MuJoCo, biped_pin)."""
    steady = float(np.mean([s.duration for s in nominal.steps[5:]]))  # MuJoCo's own orbit
    out = {}
    for scale in (0.95, 1.05):
        perturbed = _walk(certified, scale, 6)
        assert perturbed.completed, f"{scale}: {perturbed.reason}"
        assert max(s.max_friction_ratio for s in perturbed.steps) < 0.65, f"{scale}: the stance foot slips"
        out[scale] = (
            per_step_contraction(perturbed, steady, first=0, count=5),
            _biped_pin_contraction(certified, scale, certified[2].orbit_step.duration),
        )
    return out


@pytest.mark.slow
def test_a_five_percent_velocity_perturbation_contracts_as_in_biped_pin(contractions):
    """Each sign: MuJoCo's per-step contraction (steps 1-6) against biped_pin's simulation of the same start.

    A 5 % perturbation is not small: biped_pin's own walk contracts by 0.634 (-5 %) and 0.669 (+5 %)
    over the first steps, approaching the eigenvalue only later. Measured in MuJoCo: 0.618 and 0.669.
    """
    for scale, (mujoco_rate, biped_pin_rate) in contractions.items():
        message = f"{scale}: MuJoCo {mujoco_rate:.4f}, biped_pin {biped_pin_rate:.4f}"
        assert abs(mujoco_rate - biped_pin_rate) < 0.02, message


@pytest.mark.slow
def test_the_contraction_of_five_percent_perturbations_is_the_dominant_eigenvalue(certified, contractions):
    """The mean over +5 % and -5 % (a central difference: the second-order term cancels) vs the eigenvalue.

    Measured: (0.618 + 0.669) / 2 = 0.644 against 0.653; biped_pin's own walks give 0.652. One sign
    alone is 0.035 (-5 %) or 0.016 (+5 %) from the eigenvalue, in biped_pin's simulation as in MuJoCo
    (-5 %: 0.019 and 0.035).
    """
    eigenvalue = float(np.max(np.abs(certified[2].fixed_point.eigenvalues)))
    rate = float(np.mean([c[0] for c in contractions.values()]))
    assert abs(rate - eigenvalue) < 0.02, f"MuJoCo contraction {rate:.4f} vs dominant eigenvalue {eigenvalue:.4f}"


def test_export_walking_writes_the_walking_model_beside_the_plain_one(tmp_path, capsys):
    from biped_pin.app.cli.main import main

    assert main(["-q", "export", "--out", str(tmp_path / "plain")]) == 0
    assert not (tmp_path / "plain" / "paper_biped_walking.xml").exists()
    assert main(["-q", "export", "--out", str(tmp_path / "walk"), "--walking"]) == 0
    walking = tmp_path / "walk" / "paper_biped_walking.xml"
    m = mujoco.MjModel.from_xml_path(str(walking))
    assert m.npair == 2 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    plain = mujoco.MjModel.from_xml_path(str(tmp_path / "walk" / "paper_biped.xml"))
    assert plain.npair == 0 and plain.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert str(walking) in capsys.readouterr().out


@pytest.mark.slow
def test_the_script_walks_and_prints_each_step_beside_the_certificate():
    import subprocess
    import sys

    script = Path(__file__).resolve().parent.parent / "scripts" / "walk_in_mujoco.py"
    done = subprocess.run(
        [sys.executable, str(script), "--steps", "2"], capture_output=True, text=True, timeout=600, check=False
    )
    assert done.returncode == 0, done.stderr
    assert "certified: step time 0.49" in done.stdout and "MuJoCo: completed after 2 steps" in done.stdout


def test_a_walk_without_computed_torque_is_refused_in_one_line():
    design, gait = bp.paper_design(), bp.default_gait()
    constraint = gait.virtual_constraint(design.geometry)
    with pytest.raises(MujocoWalkError, match="computed-torque"):
        walk_in_mujoco(design, constraint, PDControl(), np.zeros(4))
    with pytest.raises(MujocoWalkError, match="steps >= 1"):
        walk_in_mujoco(design, constraint, gait.controller, np.zeros(4), steps=0)
    with pytest.raises(MujocoWalkError, match="RK4"):
        walk_in_mujoco(design, constraint, gait.controller, np.zeros(4), contact=WalkingContact(integrator="RK4"))


@pytest.mark.slow
def test_the_interop_page_holds_the_walk_the_script_measures_now():
    """docs/interop.md's MuJoCo table is scripts/walk_in_mujoco.py's (regenerate with ``--write``)."""
    import importlib.util
    import sys

    root = Path(__file__).resolve().parent.parent
    sys.path.insert(0, str(root / "scripts"))
    spec = importlib.util.spec_from_file_location("walk_in_mujoco", root / "scripts" / "walk_in_mujoco.py")
    assert spec is not None and spec.loader is not None
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    import doc_blocks

    expected = doc_blocks.block_text("mujoco-walk", script.agreement_table(), script.SCRIPT, script.SOURCE)
    assert expected in script.PAGE.read_text(encoding="utf-8"), "python scripts/walk_in_mujoco.py --write"
