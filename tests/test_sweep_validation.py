"""Validation of issue 23: a sweep spec cannot write outside ``--out``, its [base] values and
seed go through the same ranges as parameters, and a huge spec is refused before it is built.

Every test here failed on the code before issue 23: files planted beside ``--out``, a numpy
ValueError traceback, mu = 50 accepted in [base], or a MemoryError.
"""

from __future__ import annotations

import os
import tracemalloc
from pathlib import Path

import pytest

from biped_pin.app.cli.main import main
from biped_pin.errors import BipedPinError, OutputError, SweepSpecError
from biped_pin.output import path_inside, stem_violation
from biped_pin.studies.engine import run_sweep
from biped_pin.studies.spec import BYTES_PER_POINT, load_spec, parse_spec
from biped_pin.studies.toy_point import toy_point

ONE_POINT = {"parameters": {"mu": {"values": [0.5]}}}

#: Names that are not a plain file name inside the output folder.
HOSTILE_NAMES = [
    "../escaped",
    "/tmp/biped_pin_planted",
    "a\0b",
    "x" * 300,
    "..",
    ".hidden",
    "-rf",
    "a/b",
    "a\\b",
    "tab\there",
    "rtl\u202eexe",
    "",
    "é" * 101,
]


def _surroundings(folder: Path) -> set[str]:
    """Every path under ``folder``'s parent, except those under ``folder`` itself."""
    parent = folder.parent
    return {str(p.relative_to(parent)) for p in parent.rglob("*") if folder not in (p, *p.parents)}


def _one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert "Traceback" not in err and len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_a_hostile_sweep_name_writes_nothing_outside_out(tmp_path: Path, name: str) -> None:
    out = tmp_path / "work" / "out"
    out.parent.mkdir()
    (out.parent / "keep.txt").write_text("a user's file")
    before = _surroundings(out)
    planted = Path("/tmp/biped_pin_planted.csv")
    assert not planted.exists()
    with pytest.raises(SweepSpecError, match=r"\[sweep\] name"):
        run_sweep(parse_spec({"sweep": {"name": name}, **ONE_POINT}), out, toy_point, "serial")
    assert _surroundings(out) == before and not out.exists() and not planted.exists()


def test_the_cli_refuses_a_hostile_name_and_export_a_hostile_design_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "work" / "out"
    out.parent.mkdir()
    spec = out.parent / "spec.toml"
    spec.write_text('[sweep]\nname = "../escaped"\n[parameters.mu]\nvalues = [0.5]\n')
    design = out.parent / "design.toml"
    design.write_text(_paper_design_text().replace('name = "', 'name = "../', 1))
    before = _surroundings(out)
    assert main(["sweep", str(spec), "--out", str(out), "--serial"]) == 1
    assert "[sweep] name must be a plain file name" in _one_line(capsys.readouterr().err)
    assert main(["export", "--design", str(design), "--out", str(out)]) == 1
    assert "name" in _one_line(capsys.readouterr().err)
    assert _surroundings(out) == before and not out.exists()


def _paper_design_text() -> str:
    from biped_pin.io.design_toml import design_to_toml
    from biped_pin.mechanism.design import paper_design

    return design_to_toml(paper_design())


def test_the_stem_rule_and_the_path_check(tmp_path: Path) -> None:
    for name in ("speed_map", "femur x tibia", "vitesse_é", "a" * 100, "2024-05"):
        assert stem_violation(name) is None, name
    for name in HOSTILE_NAMES:
        assert stem_violation(name) is not None, name
    assert path_inside(tmp_path, "a.csv") == tmp_path / "a.csv"
    (tmp_path / "link").symlink_to(tmp_path.parent)
    for name in ("../a.csv", "/etc/a.csv", "link/a.csv", ".."):
        with pytest.raises(OutputError, match="outside the output folder"):
            path_inside(tmp_path, name)


@pytest.mark.parametrize(
    ("base", "message"),
    [
        ({"mu": 50.0}, "base.mu: 50.0 is outside the accepted range [0.01, 10]"),
        ({"walking_rate": 500.0}, "base.walking_rate: 500.0 is outside the accepted range [0.001, 10] m/s"),
        ({"steps_per_s": 1e-9}, "base.steps_per_s: 1e-09 is outside the accepted range [0.1, 20] 1/s"),
        ({"max_power": 1e9}, "base.max_power: 1000000000.0 is outside the accepted range [0.01, 100000] W"),
        ({"max_iter": 10**9}, "base.max_iter: 1000000000 is outside the accepted range [1, 10000]"),
        ({"degree": 40}, "base.degree: 40 is outside the accepted range [1, 12]"),
        ({"verify_steps": 10**6}, "base.verify_steps: 1000000 is outside the accepted range [1, 1000]"),
        ({"degree": 4.0}, "base.degree: must be a whole number, got 4.0"),
    ],
)
def test_base_values_go_through_the_parameter_ranges(base: dict, message: str) -> None:
    with pytest.raises(SweepSpecError) as info:
        parse_spec({"base": base, **ONE_POINT})
    assert message in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("seed", [-1, 2**32, 2**70, 1.5, True, "0"])
def test_a_seed_outside_its_range_is_a_one_line_error(seed: object) -> None:
    spec = {"sweep": {"seed": seed, "samples": 2}, "parameters": {"mu": {"random": {"low": 0.1, "high": 0.5}}}}
    with pytest.raises(SweepSpecError, match=r"\[sweep\] seed .*\(random seed\)"):
        parse_spec(spec).points()


def test_points_are_made_on_demand(tmp_path: Path) -> None:
    # 900,000 points: the sequence costs its random draws, not 900,000 dicts (400 MB before).
    huge = {
        "sweep": {"samples": 3},
        "parameters": {
            "mu": {"grid": {"start": 0.1, "stop": 0.9, "num": 1000}},
            "walking_rate": {"grid": {"start": 0.2, "stop": 0.6, "num": 300}},
            "steps_per_s": {"random": {"low": 0.5, "high": 2.5}},
        },
    }
    spec = parse_spec(huge)
    tracemalloc.start()
    points = spec.points()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert len(points) == spec.size() == 900_000 and peak < 2**20
    last = points[-1]
    assert last["mu"] == 0.9 and last["walking_rate"] == 0.6 and 0.5 <= last["steps_per_s"] <= 2.5
    assert (
        points[5]["steps_per_s"] == points[-1]["steps_per_s"] and points[3]["walking_rate"] > points[0]["walking_rate"]
    )
    small = parse_spec({**huge, "parameters": {**huge["parameters"], "walking_rate": {"values": [0.3, 0.4]}}})
    assert list(small.points()) == small.points()[:] and len(small.points()[1:4]) == 3


def test_a_spec_that_does_not_fit_in_memory_is_refused_before_it_is_built(tmp_path: Path) -> None:
    gib = 2**30
    huge = {"parameters": {"mu": {"grid": {"start": 0.1, "stop": 0.9, "num": 30_000_000}}}}
    with pytest.raises(SweepSpecError, match=r"30000000 points need about 229 GiB \(8 KiB a point\) and 1 GiB"):
        parse_spec(huge, max_points=10**8, memory=gib)
    grid = {
        "parameters": {
            "mu": {"grid": {"start": 0.1, "stop": 0.9, "num": 3000}},
            "walking_rate": {"values": [0.3] * 10_000},
        }
    }
    with pytest.raises(SweepSpecError, match=f"room for {gib // BYTES_PER_POINT} points"):
        parse_spec(grid, max_points=10**8, memory=gib)
    spec = tmp_path / "s.toml"  # the CLI checks the memory available: 10^8 points need 763 GiB
    spec.write_text("[parameters.mu]\ngrid = { start = 0.1, stop = 0.9, num = 100000000 }\n")
    with pytest.raises(SweepSpecError, match="763 GiB"):
        load_spec(spec, max_points=10**8, memory=64 * gib)


def test_the_cli_checks_the_memory_available(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "s.toml"
    spec.write_text("[parameters.mu]\ngrid = { start = 0.1, stop = 0.9, num = 100000000 }\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--max-points", "100000000"]) == 1
    assert "GiB is available" in _one_line(capsys.readouterr().err)
    assert not (tmp_path / "o").exists()


def test_a_point_timeout_below_10_ms_is_a_usage_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "s.toml"
    spec.write_text("[parameters.mu]\nvalues = [0.5]\n")
    with pytest.raises(SystemExit) as info:
        main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--point-timeout", "1e-300"])
    assert info.value.code == 2 and "[0.01, 1e+06] s" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("what", ["spec", "design", "gait"])
def test_toml_nested_100000_deep_is_a_named_error(tmp_path: Path, what: str) -> None:
    from biped_pin.io.design_toml import load_design
    from biped_pin.io.gait_toml import load_gait

    path = tmp_path / f"{what}.toml"
    path.write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\nb = " + "{c = " * 50_000 + "1" + "}" * 50_000)
    with pytest.raises(BipedPinError, match=r"nested 100000 deep \(at most 32\)"):
        {"spec": load_spec, "design": load_design, "gait": load_gait}[what](path)


_READ_DEVICES = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (3 * 2**30, 3 * 2**30))  # the old reader filled memory from /dev/zero
from biped_pin.errors import BipedPinError
from biped_pin.io.design_toml import load_design
from biped_pin.studies.spec import load_spec
for read in (load_spec, load_design):
    for device in ("/dev/zero", "/dev/null", sys.argv[1]):
        try:
            read(device)
        except BipedPinError as e:
            print(e)
"""


def test_a_toml_input_that_is_a_device_or_too_big_is_a_named_error(tmp_path: Path) -> None:
    import subprocess
    import sys

    from biped_pin.io.design_toml import load_design

    done = subprocess.run(
        [sys.executable, "-c", _READ_DEVICES, str(tmp_path)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stderr
    lines = done.stdout.splitlines()
    assert len(lines) == 6 and all("is not a regular file" in line for line in lines), done.stdout
    big = tmp_path / "big.toml"
    with open(big, "wb") as f:
        f.truncate(17 * 2**20)  # sparse: 17 MiB of NUL
    with pytest.raises(BipedPinError, match="larger than 16 MiB"):
        load_design(big)
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    with pytest.raises(BipedPinError, match="is not a regular file"):
        load_design(fifo)  # not opened: a pipe without a writer would block


def test_the_engine_refuses_a_table_outside_its_folder_even_past_the_spec(tmp_path: Path) -> None:
    """Defence in depth: a spec whose name escaped validation still cannot place the CSV outside --out."""
    from biped_pin.studies.table import write_tables

    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(OutputError, match="outside the output folder"):
        write_tables(out, {0: {"point": 0}}, (), "../escaped")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
