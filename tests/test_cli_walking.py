"""The walking subcommands (simulate, stability) and the stability glue behind them.

The passive compass gait's fixed point is checked against an independent closed-form model
(textbook point-mass equations of motion and Goswami's angular-momentum impact, written here
from scratch), not only against the numbers the code printed once. The default gait is
provisional, so nothing here assumes it walks: walking outcomes are asserted through the
reported stop reason.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace

import numpy as np
import pytest
from compass_closed_form import ClosedFormCompassGait, de, e
from scipy.integrate import solve_ivp

from biped_pin.app.cli.main import main
from biped_pin.app.cli.walking_commands import TRAJECTORY_COLUMNS
from biped_pin.errors import NoZeroDynamicsFixedPointError, OffSurfaceError, StabilityError
from biped_pin.io.gait_toml import default_gait, gait_to_toml
from biped_pin.mechanism.design import paper_design
from biped_pin.stability.start_state import check_on_surface, initial_state
from biped_pin.stability.zero_dynamics import zero_dynamics
from biped_pin.walking.control import ComputedTorque
from biped_pin.walking.gait import Gait

# Measured once (stability --model compass-gait --slope-deg 3 --passive): the stable gait.
COMPASS_Z = np.array([-0.54205736, 0.71500964, -1.09238359])
COMPASS_EIGENVALUES = [(-0.199726126, 0.544476065), (-0.199726126, -0.544476065), (0.131572620, 0.0)]


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    return lines[0]


def test_closed_form_reference_conserves_energy_between_impacts():
    model = ClosedFormCompassGait(math.radians(3.0))
    x0 = np.array([-1.3, -1.3 - 0.54, -1.09, -1.09 + 0.72])

    def energy(x):
        ts, tw, dts, dtw = x
        kin = sum(0.5 * m * float(np.sum((A * de(ts) * dts + B * de(tw) * dtw) ** 2)) for m, A, B in model.points)
        pot = -sum(m * float(model.g_vec @ (A * e(ts) + B * e(tw))) for m, A, B in model.points)
        return kin + pot

    sol = solve_ivp(model.rhs, (0.0, 0.5), x0, method="DOP853", rtol=1e-12, atol=1e-12)
    assert abs(energy(sol.y[:, -1]) - energy(x0)) <= 1e-9  # [J]: the closed form is a Lagrangian system


def test_stability_compass_gait_json_matches_the_closed_form_model(capsys):
    argv = ["-q", "stability", "--model", "compass-gait", "--slope-deg", "3", "--passive", "--json"]
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["verdict"] == "stable"
    assert report["fixed_point_residual"] <= 1e-10
    z = np.array(report["fixed_point"])
    assert z == pytest.approx(COMPASS_Z, abs=1e-6)
    eig = np.array(report["eigenvalues"])
    assert eig == pytest.approx(np.array(COMPASS_EIGENVALUES), abs=1e-6)
    assert report["spectral_radius"] == pytest.approx(math.hypot(*COMPASS_EIGENVALUES[0]), abs=1e-6)
    assert report["delta_zero_sq"] is None and report["condition_11"] is None and report["paper"] is None
    assert report["fixed_point_state"][1] == pytest.approx(-0.5 * (math.pi + z[0]), abs=1e-9)

    # Independent route: the closed-form model maps the reported z to itself ...
    reference = ClosedFormCompassGait(math.radians(3.0))
    assert np.abs(reference.step(z) - z).max() <= 1e-8, "closed-form P(z*) != z*"
    # ... and its central-difference Jacobian has the reported eigenvalues (1e-5: two FD Jacobians).
    h = 1e-6
    jac = np.column_stack([(reference.step(z + h * e) - reference.step(z - h * e)) / (2 * h) for e in np.eye(3)])
    mine = sorted(np.linalg.eigvals(jac), key=lambda v: (-abs(v), v.imag))
    reported = sorted((complex(re, im) for re, im in eig), key=lambda v: (-abs(v), v.imag))
    assert np.abs(np.array(mine) - np.array(reported)).max() <= 1e-5
    # The orbit's step: duration and length, and length / duration.
    assert report["walking_rate_mps"] == pytest.approx(report["step_length_m"] / report["step_time_s"], rel=1e-12)
    assert report["step_length_m"] == pytest.approx(2.0 * math.sin(-0.5 * z[0]), abs=1e-9)  # chord of 2 legs


def test_stability_table_and_bad_combinations(capsys):
    assert main(["-q", "stability", "--model", "compass-gait"]) == 1
    assert "--passive" in _one_line_error(capsys)
    assert main(["-q", "stability", "--model", "compass-gait", "--passive", "--gait", "g.toml"]) == 1
    assert "--model biped" in _one_line_error(capsys)
    with pytest.raises(SystemExit):  # outside the documented slope range: argparse's one-line usage error
        main(["-q", "stability", "--slope-deg", "40"])
    assert "slope" in capsys.readouterr().err


# --------------------------------------------------------------------------- gait files


def _gait_file(tmp_path, old: str, new: str, name: str = "gait.toml"):
    """A gait file (fixed content, not the provisional default gait) with one edit."""
    text = gait_to_toml(Gait("edited", 0.245, (0.1, 0.66), ComputedTorque(400.0, 40.0)))
    assert old in text, text
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize("command", ["simulate", "stability"])
@pytest.mark.parametrize(
    "old, new, field",
    [
        ("crank_progress = [0.1, 0.66]", "crank_progress = [0.66, 0.1]", "crank_progress"),  # h_d not monotonic
        ("step_length = 0.245", "", "step_length"),  # missing field
        ("kp = 400.0", 'kp = "stiff"', "kp"),  # non-numeric gain
    ],
    ids=["non-monotonic", "missing-field", "non-numeric-kp"],
)
def test_malformed_gait_is_a_one_line_error_naming_the_field(tmp_path, capsys, command, old, new, field):
    gait = _gait_file(tmp_path, old, new)
    out = tmp_path / "walk"
    argv = ["-q", command, "--gait", str(gait)] + (["--steps", "1", "--out", str(out)] if command == "simulate" else [])
    assert main(argv) == 1
    line = _one_line_error(capsys)
    assert field in line and "gait.toml" in line, line
    assert not out.exists()


# --------------------------------------------------------------------------- simulate

FILES = ["trajectory.csv", "steps.json", "fig4_joint_angles.png", "fig5_torque_power.png", "fig6_grf.png"]


def _read_csv(path):
    with open(path, newline="") as f:
        rows = [row for row in csv.reader(f) if not row[0].startswith("#")]  # the stamp is a '#' comment
    return rows[0], rows[1:]


def test_simulate_two_steps_writes_every_file(tmp_path, capsys):
    out = tmp_path / "walk"
    code = main(["-q", "simulate", "--steps", "2", "--out", str(out)])
    captured = capsys.readouterr()
    for name in FILES:
        assert (out / name).is_file(), name
    for name in FILES[2:]:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    summary = json.loads((out / "steps.json").read_text())
    assert summary["gait"] == default_gait().name and summary["design"] == paper_design().name
    # Exit 0 exactly when both steps were walked; otherwise one line on stderr with the reason.
    assert (code == 0) == (summary["reason"] == "COMPLETED")
    if code == 1:
        assert summary["reason_text"] in captured.err and "Traceback" not in captured.err
    header, rows = _read_csv(out / "trajectory.csv")
    assert tuple(header) == TRAJECTORY_COLUMNS
    assert len(rows) > 10 and all(len(r) == len(header) for r in rows)
    col = {name: k for k, name in enumerate(header)}
    t = np.array([float(r[col["t_s"]]) for r in rows])
    assert np.all(np.diff(t) >= 0.0)
    assert {r[col["stance"]] for r in rows} <= {"right", "left"}
    assert {int(r[col["step"]]) for r in rows} <= {0, 1}
    assert len(summary["steps"]) == len({int(r[col["step"]]) for r in rows})
    # CG3 is enforced during the walk, so the recorded friction ratio never exceeds mu (1e-6: event location).
    ratio = np.array([float(r[col["friction_ratio"]]) for r in rows])
    assert np.nanmax(ratio) <= summary["mu"] + 1e-6
    # Power is u * qd_i sample by sample.
    u, qd_i, power = (np.array([float(r[col[c]]) for r in rows]) for c in ("u_Nm", "qd_i_radps", "power_W"))
    assert power == pytest.approx(u * qd_i, rel=1e-9, abs=1e-9)


def test_simulate_failure_still_writes_the_partial_walk(tmp_path, capsys):
    out = tmp_path / "walk"
    # No gait walks on ice: with friction 0.01 the walk fails (CG3 or an impact outside the cone).
    assert main(["-q", "simulate", "--steps", "2", "--mu", "0.01", "--out", str(out)]) == 1
    line = _one_line_error(capsys)

    def no_nan(name):
        raise AssertionError(f"steps.json holds {name}: not strict JSON")

    summary = json.loads((out / "steps.json").read_text(), parse_constant=no_nan)
    assert summary["reason"] != "COMPLETED" and summary["mu"] == 0.01
    assert summary["reason_text"] in line and str(out) in line
    for name in FILES:
        assert (out / name).is_file(), name
    assert not any(p.name.startswith(".walk") for p in tmp_path.iterdir())  # no staging left over


def test_simulate_rejects_bad_arguments(tmp_path, capsys):
    for argv in (["--steps", "0"], ["--steps", "two"], ["--steps", "1", "--mu", "-1"]):
        with pytest.raises(SystemExit) as info:
            main(["simulate", "--out", str(tmp_path / "w"), *argv])
        assert info.value.code == 2, argv
    capsys.readouterr()


def test_help_of_the_walking_subcommands(capsys):
    for name in ("simulate", "stability"):
        with pytest.raises(SystemExit) as info:
            main([name, "--help"])
        assert info.value.code == 0
        out = capsys.readouterr().out
        assert "Example:" in out and f"biped-pin {name}" in out, name


# --------------------------------------------------------------------------- start states


@pytest.fixture(scope="module")
def paper_gait_setup(paper_models):
    walker, model = paper_models
    constraint = default_gait().virtual_constraint(paper_design().geometry)
    return walker, model, constraint, zero_dynamics(walker, model, constraint, "right")


def test_initial_state_is_on_the_surface_with_the_fixed_point_momentum(paper_gait_setup):
    from biped_pin.walking.control import output

    _, model, constraint, zd = paper_gait_setup
    assert zd.condition_11, "the default gait's zero dynamics should have a fixed point"
    x0 = initial_state(model, constraint, None, "right", zd)
    y, dy, _, _ = output(constraint, x0[:2], x0[2:])
    assert abs(y) <= 1e-12 and abs(dy) <= 1e-12
    assert x0[1] == constraint.theta_plus
    # sigma_2 = D_21 dq_i + D_22 dq_m at the start equals the restricted fixed point's
    # post-impact momentum, sqrt(2 delta^2 zeta2*) (1e-9 relative).
    sigma = model.angular_momentum(x0[:2], x0[2:], "right")
    assert abs(sigma) == pytest.approx(math.sqrt(2.0 * zd.delta_zero_sq * zd.zeta2_star), rel=1e-9)
    # A gait's own theta_dot wins; a number is used as is.
    gait = replace(default_gait(), initial_theta_dot=-2.0)
    assert initial_state(model, constraint, gait, "right", zd)[3] == -2.0
    assert initial_state(model, constraint, -3.0, "right")[3] == -3.0
    assert check_on_surface(constraint, x0) == pytest.approx(x0)


def test_initial_state_errors_name_the_problem(paper_gait_setup):
    _, model, constraint, zd = paper_gait_setup
    x0 = initial_state(model, constraint, None, "right", zd)
    with pytest.raises(OffSurfaceError, match="q_i") as info:
        initial_state(model, constraint, x0 + np.array([1e-6, 0, 0, 0]), "right")
    assert info.value.field == "q_i"
    with pytest.raises(OffSurfaceError, match="qd_i") as info:
        check_on_surface(constraint, x0 + np.array([0, 0, 1e-6, 0]))
    assert info.value.field == "qd_i"
    with pytest.raises(NoZeroDynamicsFixedPointError, match="condition \\(11\\)"):
        initial_state(model, constraint, None, "right", replace(zd, condition_11=False))


@pytest.mark.slow
def test_stability_of_the_default_gait_reports_every_key(capsys, paper_gait_setup):
    """Whatever the provisional default gait does, the report is complete and strict JSON (~30 s)."""
    _, _, _, zd = paper_gait_setup
    assert main(["-q", "stability", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    for key in (
        "delta_zero_sq",
        "zeta2_star",
        "v_zero_minus",
        "condition_11",
        "condition_13",
        "impact_invariance_defect",
        "zero_dynamics_step_time_s",
        "zero_dynamics_walking_rate_mps",
        "fixed_point",
        "fixed_point_residual",
        "eigenvalues",
        "spectral_radius",
        "step_time_s",
        "step_length_m",
        "walking_rate_mps",
        "verdict",
    ):
        assert key in report, key
    assert report["paper"] == {"delta_zero_sq": 0.60, "zeta2_star": 0.76, "walking_rate_mps": 0.49, "steps_per_s": 2.0}
    assert report["delta_zero_sq"] == pytest.approx(zd.delta_zero_sq, rel=1e-12)
    assert report["condition_11"] is zd.condition_11 and report["condition_13"] is zd.condition_13
    assert report["verdict"] in ("stable", "unstable", "no fixed point")
    if report["fixed_point"] is None:
        assert report["verdict"] == "no fixed point" and report["fixed_point_error"]
    else:
        assert len(report["eigenvalues"]) == 3
        if report["verdict"] != "no fixed point":
            assert report["fixed_point_residual"] <= 1e-10


def test_the_biped_is_certified_on_a_slope_in_the_slope_s_frame(capsys):
    """`stability --slope-deg` for the biped: the model's gravity in the ground frame. Uphill the same gait
    steps more slowly than on level ground; the analysis and a direct walk on the sloped model agree."""
    from biped_pin.stability.certificate import analyse_gait

    runs = {}
    for slope in ("0", "-1"):
        assert main(["-q", "stability", "--slope-deg", slope, "--json"]) == 0
        runs[slope] = json.loads(capsys.readouterr().out)
    level, uphill = runs["0"], runs["-1"]
    assert uphill["slope_rad"] == pytest.approx(math.radians(-1.0), rel=1e-12) and level["slope_rad"] == 0.0
    assert uphill["verdict"] == "stable"
    assert uphill["step_time_s"] > level["step_time_s"] * 1.05  # climbing: a slower step (measured +14 %)
    direct = analyse_gait(paper_design(), default_gait(), 3, slope=math.radians(-1.0))
    assert direct.model.slope == pytest.approx(math.radians(-1.0), rel=1e-12)
    assert direct.orbit_step is not None
    assert direct.orbit_step.duration == pytest.approx(uphill["step_time_s"], rel=1e-9)
    with pytest.raises(StabilityError, match="slope"):
        analyse_gait(paper_design(), default_gait(), 1, slope=math.nan)
