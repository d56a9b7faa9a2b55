"""No silent overwrite, by kind and by command, and every output path checked before the work.

issue 12, Deliver 5 and 6: a stamped file is replaced only by the same kind from the same
command (older stamps without a command: by the same kind from any command); every file
biped_pin writes carries its stamp (CSV comment, JSON field, PNG tEXt chunk); every command
refuses a user's file at any of its output paths before its expensive step.
"""

from __future__ import annotations

import shutil
import struct
import zlib
from pathlib import Path

import pytest

from biped_pin.app.cli.main import main
from biped_pin.errors import OutputExistsError
from biped_pin.io.design_toml import save_design
from biped_pin.mechanism.design import paper_design
from biped_pin.output import (
    API_COMMAND,
    check_writable,
    current_command,
    stamp,
    stamp_json,
    stamp_png,
    stamped_origin,
    was_generated,
    write_text_atomic,
    writing_command,
)

COMMITTED_URDF = Path(__file__).resolve().parents[1] / "urdf"


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    """Exit code, stdout and stderr of ``biped-pin argv`` run in-process."""
    try:
        code = main(argv)
    except SystemExit as e:
        code = int(e.code or 0)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _png(width: int = 2, height: int = 2, value: int = 0) -> bytes:
    """A tiny valid grey PNG, built by hand (an independent reference for the chunk parser)."""

    def chunk(kind: bytes, payload: bytes) -> bytes:
        return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload))

    rows = b"".join(b"\0" + bytes([value]) * width for _ in range(height))
    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b"")


# --------------------------------------------------------------------------- the writing command


def test_the_stamp_records_the_writing_command():
    assert current_command() == API_COMMAND
    assert stamped_origin(stamp("x = 1\n", "#", "note", kind="design").encode()) == ("design", API_COMMAND)
    with writing_command("synth"):
        assert stamped_origin(stamp("x = 1\n", "#", "note", kind="design").encode()) == ("design", "synth")
    assert current_command() == API_COMMAND  # restored after the block


def test_a_design_from_optimize_is_not_replaced_by_synth_without_force(tmp_path):
    path = tmp_path / "design.toml"
    with writing_command("optimize"):
        save_design(paper_design(), path)
        save_design(paper_design(), path)  # the same command replaces its own file
    before = path.read_bytes()
    refusal = r"written by `biped-pin optimize`, not by `biped-pin synth`.*--force"
    with writing_command("synth"), pytest.raises(OutputExistsError, match=refusal):
        save_design(paper_design(), path)
    assert path.read_bytes() == before
    with pytest.raises(OutputExistsError, match="optimize"):  # nor by the Python API
        save_design(paper_design(), path)
    with writing_command("synth"):
        save_design(paper_design(), path, force=True)
    assert stamped_origin(path.read_bytes()) == ("design", "synth")


def test_a_stamp_from_before_commands_is_still_ours_and_replaced_by_its_kind(tmp_path):
    # A URDF stamped before commands were recorded: the committed example with its command field taken out.
    old = tmp_path / "paper_biped.urdf"
    old.write_text((COMMITTED_URDF / "paper_biped.urdf").read_text().replace(" command=api", "", 1))
    first_line = old.read_text().splitlines()[0]
    assert "kind=urdf" in first_line and "command=" not in first_line
    assert was_generated(old) and stamped_origin(old.read_bytes()) == ("urdf", None)
    with writing_command("export"):
        check_writable(old, force=False, kind="urdf")  # any command writing a URDF may replace it
    check_writable(old, force=False, kind="urdf")
    with writing_command("export"), pytest.raises(OutputExistsError, match="urdf file"):
        check_writable(old, force=False, kind="mjcf")  # the kind rule still holds


def test_export_twice_replaces_its_own_files_and_not_another_commands(tmp_path, capsys):
    out = tmp_path / "m"
    assert run(["export", "--out", str(out)], capsys)[0] == 0
    assert run(["export", "--out", str(out)], capsys)[0] == 0
    for path in out.iterdir():
        assert stamped_origin(path.read_bytes())[1] == "export", path.name
    write_text_atomic(out / "paper_biped.urdf", stamp("<robot/>\n", "<!--", "api", "-->", kind="urdf"), force=True)
    code, _, err = run(["export", "--out", str(out)], capsys)
    assert code == 1 and "Python API" in err and "--force" in err


# --------------------------------------------------------------------------- stamps of every format


def test_a_json_stamp_is_a_top_level_field_and_an_edit_voids_it():
    import json

    text = stamp_json('{\n  "a": 1\n}\n', "note", kind="steps")
    assert json.loads(text)["a"] == 1 and "kind=steps" in json.loads(text)["_generated"]
    assert stamped_origin(text.encode()) == ("steps", API_COMMAND)
    assert stamped_origin(text.replace('"a": 1', '"a": 2').encode()) is None


def test_a_png_stamp_is_a_text_chunk_hashing_the_pixels():
    from PIL import Image

    data = stamp_png(_png(), "note", kind="figure")
    assert stamped_origin(data) == ("figure", API_COMMAND)
    import io

    image = Image.open(io.BytesIO(data))
    image.load()
    assert "kind=figure" in image.text["biped_pin"]
    assert stamped_origin(_png()) is None  # no stamp: a user's image
    original, iend = _png(value=7), _png()[-12:]
    text_chunk = stamp_png(original, "note", kind="figure")[len(original) - 12 : -12]
    edited = _png(value=9)[:-12] + text_chunk + iend  # other pixels under the original's stamp
    assert stamped_origin(_png(value=7)[:-12] + text_chunk + iend) == ("figure", API_COMMAND)
    assert stamped_origin(edited) is None


def test_simulate_stamps_every_output_and_replaces_its_own_on_a_rerun(tmp_path, capsys):
    import csv

    import numpy as np

    out = tmp_path / "walk"
    assert run(["-q", "simulate", "--steps", "1", "--out", str(out)], capsys)[0] == 0
    kinds = {
        "trajectory.csv": "trajectory",
        "steps.json": "steps",
        "fig4_joint_angles.png": "figure",
        "fig5_torque_power.png": "figure",
        "fig6_grf.png": "figure",
    }
    assert sorted(p.name for p in out.iterdir()) == sorted(kinds)
    for name, kind in kinds.items():
        assert stamped_origin((out / name).read_bytes()) == (kind, "simulate"), name
    # Readers of trajectory.csv skip the stamp: numpy's loadtxt with '#' comments (skiprows counts
    # the comment too: the stamp and the column row) and csv without the '#' lines.
    with open(out / "trajectory.csv", newline="") as f:
        rows = [row for row in csv.reader(f) if not row[0].startswith("#")]
    assert rows[0][0] == "t_s" and len(rows) > 10
    t = np.loadtxt(out / "trajectory.csv", delimiter=",", comments="#", skiprows=2, usecols=(0, 3, 4))
    assert t.shape == (len(rows) - 1, 3)
    np.testing.assert_allclose(t[:, 1], [float(r[3]) for r in rows[1:]], rtol=0, atol=0)
    assert run(["-q", "simulate", "--steps", "1", "--out", str(out)], capsys)[0] == 0  # no --force needed
    (out / "steps.json").write_text(
        (out / "steps.json").read_text().replace('"steps_requested": 1', '"steps_requested": 9')
    )
    code, _, err = run(["-q", "simulate", "--steps", "1", "--out", str(out)], capsys)
    assert code == 1 and "steps.json" in err and "edited" in err


# --------------------------------------------------------------------------- every output path before the work


def _forbid(monkeypatch, module, name: str) -> None:
    def expensive(*args, **kwargs):
        raise AssertionError(f"{name} ran before the output paths were checked")

    monkeypatch.setattr(module, name, expensive)


def _user_file(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("mine\n")
    return path


def _refused(argv: list[str], user: Path, capsys) -> None:
    code, _, err = run(argv, capsys)
    assert code == 1 and str(user) in err and "--force" in err, err
    assert user.read_text() == "mine\n"


def test_export_checks_every_output_before_building_the_model(tmp_path, capsys, monkeypatch):
    from biped_pin.model import urdf

    _forbid(monkeypatch, urdf, "write_model_files")
    user = _user_file(tmp_path / "m" / "paper_biped.xml")
    _refused(["export", "--out", str(tmp_path / "m")], user, capsys)


def test_synth_checks_every_output_before_synthesising(tmp_path, capsys, monkeypatch):
    from biped_pin.mechanism import synthesis

    _forbid(monkeypatch, synthesis, "synthesize")
    user = _user_file(tmp_path / "s" / "synthesis.json")
    _refused(["synth", "--fast", "--out", str(tmp_path / "s")], user, capsys)


def test_simulate_checks_every_output_before_walking(tmp_path, capsys, monkeypatch):
    from biped_pin.stability import certificate

    _forbid(monkeypatch, certificate, "analyse_gait")
    user = _user_file(tmp_path / "w" / "fig6_grf.png")
    _refused(["simulate", "--steps", "1", "--out", str(tmp_path / "w")], user, capsys)


def test_optimize_refuses_a_design_from_synth_before_optimising(tmp_path, capsys, monkeypatch):
    from biped_pin.app import main_job

    _forbid(monkeypatch, main_job, "solve_gait")
    out = tmp_path / "o"
    with writing_command("synth"):
        save_design(paper_design(), out / "design.toml")
    before = (out / "design.toml").read_bytes()
    code, _, err = run(["optimize", "--out", str(out)], capsys)
    assert code == 1 and "written by `biped-pin synth`" in err and "--force" in err, err
    assert (out / "design.toml").read_bytes() == before


def test_reproduce_checks_its_urdf_files_before_the_main_job(tmp_path, capsys, monkeypatch):
    from biped_pin.app import main_job

    _forbid(monkeypatch, main_job, "run_main_job")
    user = _user_file(tmp_path / "r" / "urdf" / "paper_biped.closures.json")
    _refused(["reproduce", "--out", str(tmp_path / "r")], user, capsys)
    shutil.rmtree(tmp_path / "r")
    _user_file(tmp_path / "r" / "urdf")  # a file where the urdf/ folder goes
    code, _, err = run(["reproduce", "--out", str(tmp_path / "r")], capsys)
    assert code == 1 and "is a file, not a folder" in err, err


def test_animate_checks_its_output_before_walking(tmp_path, capsys, monkeypatch):
    from biped_pin.app.cli import viz

    _forbid(monkeypatch, viz, "simulate_gait")
    user = _user_file(tmp_path / "walk.html")
    _refused(["animate", "--steps", "1", "--out", str(user)], user, capsys)


@pytest.mark.parametrize("command", ["dynamics", "impact", "stability", "view"])
def test_commands_without_output_files_take_no_output_option(command):
    """Audit: these print to stdout or serve a page; a file output would need a test above."""
    from biped_pin.app.cli.main import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")  # noqa: SLF001 (argparse has no public API)
    options = {o for action in sub.choices[command]._actions for o in action.option_strings}
    assert not options & {"--out", "--output", "-o"}, command


def test_sweep_checks_its_table_and_figure_before_any_point(tmp_path, capsys, monkeypatch):
    from biped_pin.studies import engine
    from biped_pin.studies.spec import load_spec

    spec_path = Path(__file__).resolve().parents[1] / "scripts" / "sweep_example.toml"
    _forbid(monkeypatch, engine, "run_sweep")
    user = _user_file(tmp_path / "s" / f"{load_spec(spec_path).name}.png")
    code, _, err = run(["sweep", str(spec_path), "--serial", "--out", str(tmp_path / "s")], capsys)
    assert code == 1 and str(user) in err, err
    assert user.read_text() == "mine\n"
