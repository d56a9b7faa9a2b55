"""The README's walk-through works as written (copy a design, change a length, export, simulate, view)."""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from biped_pin.io.design_toml import design_hash, load_design, save_design
from biped_pin.io.gait_toml import default_gait, save_gait
from biped_pin.mechanism.design import paper_design

ROOT = Path(__file__).resolve().parent.parent


def _walkthrough_lines(title: str = "## Walk-through") -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split(title, 1)[1]
    block = section.split("```bash", 1)[1].split("```", 1)[0]
    return [line for line in block.strip().splitlines() if line.strip()]


def _as_local(line: str) -> list[str]:
    """The line as an argument list, with the README's venv entry point replaced by this Python."""
    args = shlex.split(line)
    if args[0] == ".venv/bin/biped-pin":
        args = [sys.executable, "-m", "biped_pin.app.cli.main", *args[1:]]
    elif args[0] == ".venv/bin/python":
        args = [sys.executable, *args[1:]]
    return args


@pytest.mark.slow
def test_readme_walkthrough_runs_as_written(tmp_path):
    lines = _walkthrough_lines()
    assert any("export" in line for line in lines) and any(" view " in f" {line} " for line in lines)
    save_design(paper_design(), tmp_path / "results" / "design.toml")  # what the README's first command writes
    made_for = replace(default_gait(), design_hash=design_hash(paper_design()))
    save_gait(made_for, tmp_path / "results" / "gait.toml")
    env = dict(os.environ, MPLBACKEND="Agg")
    for line in lines:
        command = _as_local(line)
        if " view " in f"{line} ":
            # view loops until Ctrl-C: wait for its URL, then interrupt it like a user would.
            proc = subprocess.Popen(
                command,
                cwd=tmp_path,
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
                start_new_session=True,  # its own process group: the cleanup below reaches the meshcat child too
            )
            try:
                deadline, seen = time.time() + 120, ""
                while time.time() < deadline:
                    out = proc.stdout.readline()
                    seen += out
                    if "http://127.0.0.1:" in out or proc.poll() is not None:
                        break
                assert "http://127.0.0.1:" in seen, seen
                proc.send_signal(signal.SIGINT)
                # A loaded 2-core machine can take a while to tear the meshcat server down.
                code = proc.wait(timeout=90)
                rest = proc.stdout.read()
            finally:
                with contextlib.suppress(ProcessLookupError):  # never leave a server behind
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=30)
            assert code in (0, 130), seen + rest
            assert "Traceback" not in rest, rest
            continue
        result = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
        assert result.returncode == 0, f"{line}\n{result.stdout}\n{result.stderr}"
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
        result = subprocess.run(_as_local(line), cwd=tmp_path, env=env, capture_output=True, text=True, timeout=1800)
        assert result.returncode == 0, f"{line}\n{result.stdout}\n{result.stderr}"
    results = json.loads((tmp_path / "my_results" / "results.json").read_text())
    assert results["verdict"] == "stable"
    assert abs(results["walking_rate_mps"] - 0.49) < 0.005 and abs(results["steps_per_s"] - 2.0) < 0.02
    assert (tmp_path / "my_results" / "report.md").read_text().strip()
