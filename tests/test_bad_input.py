"""One test per class of bad input of issue 12: each is a one-line named error, never a traceback.

Every test here failed on the code as the issue found it (commit 76fe788): a traceback, a NaN
printed with exit 0, an absurd value accepted, a user's file replaced, or an option checked
only after the expensive work.
"""

from __future__ import annotations

import errno
import json
import math
import re

import numpy as np
import pytest

from biped_pin.app.cli.main import main
from biped_pin.errors import BipedPinError
from biped_pin.io.design_toml import design_from_dict, design_to_toml, load_design, save_design
from biped_pin.io.gait_toml import load_gait
from biped_pin.mechanism.design import paper_design

NOT_UTF8 = b'format = "\xff"\n'


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    """Exit code, stdout and stderr of ``biped-pin argv`` run in-process (argparse exits too)."""
    try:
        code = main(argv)
    except SystemExit as e:  # argparse: usage errors exit with 2
        code = int(e.code or 0)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def one_line(err: str) -> str:
    """The one line of ``err``; fails on a traceback or on several lines."""
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    return lines[0]


# --------------------------------------------------------------------------- files that are not UTF-8


@pytest.mark.parametrize(
    "argv",
    [
        ["export", "--out", "{tmp}/m", "--design", "{bad}"],
        ["dynamics", "--q-i", "2", "--q-m", "-1.6", "--design", "{bad}"],
        ["impact", "--design", "{bad}"],
        ["simulate", "--steps", "1", "--out", "{tmp}/w", "--gait", "{bad}"],
        ["stability", "--gait", "{bad}"],
        ["animate", "--out", "{tmp}/a.html", "--design", "{bad}"],
        ["synth", "--out", "{tmp}/s", "--target", "{bad}"],
    ],
)
def test_a_file_that_is_not_utf8_is_a_one_line_error_naming_it(tmp_path, capsys, argv):
    bad = tmp_path / "bad.toml"
    bad.write_bytes(NOT_UTF8)
    argv = [a.format(tmp=tmp_path, bad=bad) for a in argv]
    code, _, err = run(argv, capsys)
    line = one_line(err)
    assert code == 1 and str(bad) in line and "UTF-8" in line
    assert line.count(str(bad)) == 1  # the file is named once


def test_api_loaders_raise_named_errors_on_non_utf8(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_bytes(NOT_UTF8)
    for loader in (load_design, load_gait):
        with pytest.raises(BipedPinError, match="UTF-8"):
            loader(bad)


# --------------------------------------------------------------------------- output paths that cannot be written


def test_output_under_a_regular_file_is_a_one_line_error(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("mine\n")
    for argv in (
        ["export", "--out", str(afile / "sub")],
        ["animate", "--out", str(afile / "a.html"), "--steps", "1"],
        ["simulate", "--steps", "1", "--out", str(afile / "w")],
    ):
        code, _, err = run(argv, capsys)
        line = one_line(err)
        assert code == 1 and str(afile) in line and "not a folder" in line, line
    assert afile.read_text() == "mine\n"


def test_an_unwritable_output_folder_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    # The suite runs as root in CI, where chmod cannot deny a write: the OS refusal is simulated
    # at the one call every output goes through (a temporary file in the target's folder).
    import tempfile

    def refuse(*args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", kwargs.get("dir"))

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    monkeypatch.setattr(tempfile, "mkdtemp", refuse)
    out = tmp_path / "out"
    for argv in (["export", "--out", str(out)], ["animate", "--out", str(out / "a.html"), "--steps", "1"]):
        code, _, err = run(argv, capsys)
        line = one_line(err)
        assert code == 1 and "permission denied" in line.lower() and str(out) in line, line


# --------------------------------------------------------------------------- options outside their range


@pytest.mark.parametrize(
    "argv, option",
    [
        (["impact", "--mu", "-1"], "--mu"),
        (["synth", "--seed", "-1", "--out", "{tmp}/s"], "--seed"),
        (["optimize", "--seed", "-1", "--out", "{tmp}/o"], "--seed"),
        (["dynamics", "--q-i", "2", "--q-m", "-1.6", "--qd-i", "1e200", "--qd-m", "1e200"], "--qd-i"),
        (["impact", "--step-length", "1e9"], "--step-length"),
        (["simulate", "--steps", "100000000", "--out", "{tmp}/w"], "--steps"),
        (["reproduce", "--speed-bounds=-0.45", "--out", "{tmp}/r"], "--speed-bounds"),
        (["reproduce", "--motor-mass", "-3", "--out", "{tmp}/r"], "--motor-mass"),
        (["stability", "--model", "compass-gait", "--passive", "--slope-deg", "89"], "--slope-deg"),
        (["view", "--port", "0"], "--port"),
    ],
)
def test_an_option_outside_its_range_is_a_usage_error_stating_the_range(tmp_path, capsys, argv, option):
    argv = [a.format(tmp=tmp_path) for a in argv]
    code, _, err = run(argv, capsys)
    assert code == 2, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert option in last and ("range" in last or "at least" in last or "at most" in last), last
    assert not any(tmp_path.iterdir())  # nothing was started, nothing written


# --------------------------------------------------------------------------- non-finite results


def test_strict_json_has_null_and_a_reason_for_unavailable_numbers():
    from biped_pin.app.cli._args import json_dump

    text = json_dump({"a": 1.0, "b": [math.nan, 2.0], "c": {"d": math.inf}, "e": np.float64("nan")})
    data = json.loads(text, parse_constant=lambda name: pytest.fail(f"bare {name} in JSON"))
    assert data["a"] == 1.0 and data["b"] == [None, 2.0] and data["c"]["d"] is None and data["e"] is None
    assert set(data["unavailable"]) == {"b[0]", "c.d", "e"}
    assert all("not a finite number" in why for why in data["unavailable"].values())


def test_text_output_never_shows_nan(capsys, monkeypatch):
    # A state whose dynamics are not finite (forced: the input ranges keep real states finite).
    from biped_pin.dynamics import reduced

    real = reduced.ground_reaction

    def nan_grf(*args, **kwargs):
        grf = real(*args, **kwargs)
        return type(grf)(tangential=math.nan, normal=grf.normal)

    monkeypatch.setattr(reduced, "ground_reaction", nan_grf)
    code, out, err = run(["dynamics", "--q-i", "2", "--q-m", "-1.6"], capsys)
    assert "nan" not in out.lower()
    assert code == 1 and "not finite" in one_line(err)
    code, out, err = run(["dynamics", "--q-i", "2", "--q-m", "-1.6", "--json"], capsys)
    assert code == 0
    assert json.loads(out)["grf_zero_input_N"]["tangential"] is None


# --------------------------------------------------------------------------- absurd but finite values


@pytest.mark.parametrize(
    "section, key, value",
    [
        ("geometry", "femur_length", 1.0e6),
        ("geometry", "crank_length", 1.0e-9),
        ("masses", "femur", 1.0e9),
        ("top", "gravity", 1.0e6),
        ("geometry", "alpha_mech", 1.0e6),
    ],
)
def test_a_design_value_outside_the_physical_range_is_rejected_with_the_range(tmp_path, section, key, value):
    text = design_to_toml(paper_design())
    lines = []
    for line in text.splitlines():
        if line.startswith(f"{key} ="):
            line = f"{key} = {value!r}"
        lines.append(line)
    path = tmp_path / "d.toml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(BipedPinError, match=rf"{re.escape(str(path))}.*{key}.*range") as info:
        load_design(path)
    assert str(info.value).count(str(path)) == 1


@pytest.mark.parametrize(
    "old, new",
    [("kp = 2500.0", "kp = 1e30"), ("step_length = 0.245", "step_length = 1e6")],
)
def test_a_gait_value_outside_the_physical_range_is_rejected(tmp_path, old, new):
    from biped_pin.io.gait_toml import default_gait, gait_to_toml

    text = gait_to_toml(default_gait())
    key = old.split(" ")[0]
    assert any(line.startswith(f"{key} =") for line in text.splitlines())
    lines = [f"{key} = {new.split('= ')[1]}" if line.startswith(f"{key} =") else line for line in text.splitlines()]
    path = tmp_path / "g.toml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(BipedPinError, match=rf"{re.escape(str(path))}.*{key}.*range"):
        load_gait(path)


def test_a_link_mass_below_the_range_is_refused_by_the_design_before_any_export():
    from biped_pin.mechanism.inertia import LinkInertial

    with pytest.raises(BipedPinError, match=r"inertial.mass: 5e-10 is outside the accepted range \[0.0001, 1000\] kg"):
        LinkInertial(5e-10, (0.1, 0.0), 1e-6)


# --------------------------------------------------------------------------- no silent overwrite


def test_a_stamped_file_is_not_replaced_by_another_kind_of_output(tmp_path, capsys):
    design = save_design(paper_design(), tmp_path / "design.toml")
    before = design.read_bytes()
    code, _, err = run(["animate", "--out", str(design), "--steps", "1"], capsys)
    line = one_line(err)
    assert code == 1 and "--force" in line and "design" in line
    assert design.read_bytes() == before
    assert save_design(paper_design(), design) == design  # the same kind still replaces it


def test_a_symlink_at_the_output_path_is_not_replaced(tmp_path, capsys):
    target = save_design(paper_design(), tmp_path / "real.toml")
    link = tmp_path / "link.toml"
    link.symlink_to(target)
    with pytest.raises(BipedPinError, match="symbolic link"):
        save_design(paper_design(), link)
    assert link.is_symlink()
    save_design(paper_design(), link, force=True)  # with --force: explicit


# --------------------------------------------------------------------------- early validation


def test_simulate_checks_its_output_folder_before_simulating(tmp_path, capsys, monkeypatch):
    from biped_pin.stability import certificate

    def no_walk(*args, **kwargs):
        raise AssertionError("simulated before checking the output folder")

    monkeypatch.setattr(certificate, "analyse_gait", no_walk)
    out = tmp_path / "walk"
    out.mkdir()
    (out / "trajectory.csv").write_text("my data\n")
    code, _, err = run(["simulate", "--steps", "1", "--out", str(out)], capsys)
    assert code == 1 and "--force" in one_line(err)
    assert (out / "trajectory.csv").read_text() == "my data\n"


# --------------------------------------------------------------------------- messages keep the place


def test_an_inertials_error_names_the_file_and_the_link(tmp_path):
    text = design_to_toml(paper_design())
    rows = [
        "",
        *(
            f"[inertials.{link}]\nmass = 0.1\ncom = [0.0, 0.0]\ninertia = 0.001"
            for link in ("body", "crank", "femur_coupler", "femur", "tibia_coupler")
        ),
    ]
    rows.append("[inertials.tibia]\nmass = -0.1\ncom = [0.0, 0.0]\ninertia = 0.001")
    path = tmp_path / "d.toml"
    path.write_text(text + "\n".join(rows) + "\n")
    with pytest.raises(BipedPinError) as info:
        load_design(path)
    message = str(info.value)
    assert "inertials.tibia.mass" in message and message.count(str(path)) == 1, message


# --------------------------------------------------------------------------- typed API errors


def test_api_errors_on_bad_arguments_are_biped_pin_errors():
    from biped_pin.dynamics.impact import impact_map
    from biped_pin.dynamics.reduced import reduced_dynamics
    from biped_pin.model.walker_build import paper_walker

    with pytest.raises(BipedPinError, match="table"):
        design_from_dict(None)  # type: ignore[arg-type]
    walker = paper_walker()
    for q, qd in (([math.nan, -1.6], [0.0, 0.0]), ([2.0, -1.6, 0.0], [0.0, 0.0]), ([2.0, -1.6], [math.inf, 0])):
        with pytest.raises(BipedPinError, match="q|qd"):
            reduced_dynamics(walker, q, qd)
    for mu in (-1.0, math.nan, "x"):
        with pytest.raises(BipedPinError, match="mu"):
            impact_map(walker, [2.5, -1.8], [-6.0, -1.0], "right", mu=mu)  # type: ignore[arg-type]


def test_the_docs_table_of_ranges_is_biped_pin_ranges():
    from pathlib import Path

    from biped_pin import ranges

    section = (Path(__file__).resolve().parent.parent / "docs" / "guarantees.md").read_text(encoding="utf-8")
    rows = [line.strip() for line in section.splitlines() if line.strip().startswith("| ") and "`" in line]
    assert len(rows) == len(ranges.ALL)
    for row, accepted in zip(rows, ranges.ALL.values(), strict=True):
        assert row.startswith(f"| {accepted.what} |") and row.endswith(f"| `{accepted.text()}` |"), row


def test_a_carriage_return_inside_a_target_row_is_a_named_error(tmp_path):
    # Found by scripts/fuzz.py: a bit flip turned a digit into "\r" and csv raised _csv.Error.
    from biped_pin.errors import TargetGaitError
    from biped_pin.mechanism.target_gait_csv import load_target_csv

    path = tmp_path / "t.csv"
    path.write_bytes(b'phase,femur_deg,tibia_deg\n0.0,-70.4,-69.8\n0.5,-105.0000\r.0001,-132.8\n0.7,"1\n')
    with pytest.raises(TargetGaitError, match=rf"{re.escape(str(path))}, row \d+"):
        load_target_csv(path)


def test_no_range_has_an_open_zero_bound_and_a_tiny_step_time_is_refused(capsys):
    # Issue 23: (0, 10] s let `impact --step-time 1e-300` through, and it overflowed.
    from biped_pin import ranges

    open_zero = [name for name, r in ranges.ALL.items() if r.low_open]  # each had low = 0
    assert not open_zero, open_zero
    code, _, err = run(["impact", "--step-time", "1e-300"], capsys)
    assert code == 2 and "[0.05, 10] s" in err and "Traceback" not in err


def test_a_gain_the_controller_refuses_is_outside_the_documented_range():
    # Issue 24: kd = 0 was inside the table's [0, 10000] but refused as "must be a positive number".
    from biped_pin import ranges
    from biped_pin._common import parse_toml
    from biped_pin.errors import GaitFileError
    from biped_pin.io.gait_toml import default_gait, gait_from_dict, gait_to_toml

    data = parse_toml(gait_to_toml(default_gait()), "<gait>", GaitFileError)
    for kind in ("computed_torque", "pd"):
        with pytest.raises(GaitFileError, match=re.escape(ranges.GAIN_KD.text())):
            gait_from_dict({**data, "controller": {"type": kind, "kp": 400.0, "kd": 0.0}})
