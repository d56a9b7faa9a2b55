"""The README stays true: its fresh-machine commands (CI runs the test one verbatim) and its script."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    blocks = text.split("```")
    first_block = blocks[1].splitlines()[1:]  # skip the language tag line
    return [line for line in first_block if line.strip()]


def test_readme_opens_with_exactly_two_commands():
    commands = _readme_commands()
    assert len(commands) == 2, commands
    assert "biped-pin reproduce" in commands[0]
    assert "pytest" in commands[1]


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert _readme_commands()[1] in ci, "update .ci/run to run the README's test command verbatim"


def _readme_script() -> str:
    section = (ROOT / "README.md").read_text().split("## A script of your own", 1)[1]
    return section.split("```python", 1)[1].split("```", 1)[0]


@pytest.mark.slow
def test_readme_script_runs_as_written(tmp_path):
    """The API example: load, change a length, certify, export; it prints what the README says."""
    script = _readme_script()
    assert 10 <= len([line for line in script.splitlines() if line.strip()]) <= 20
    result = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    promised = re.search(r"It prints `([^`]+)`", (ROOT / "README.md").read_text()).group(1)
    assert result.stdout.strip() == promised
    names = sorted(p.name for p in (tmp_path / "my_model").iterdir())
    assert names == [
        "my_biped.xml",
        "paper_biped.closures.json",
        "paper_biped.urdf",
        "paper_biped_leg.closures.json",
        "paper_biped_leg.urdf",
    ]
