"""CI's lint step fails on a lint, a format or a type error.

``.ci/run`` runs ``.ci/lint`` (ruff check, ruff format --check, mypy, configured by pyproject.toml)
before the tests. Here the same script checks a small tree with this repository's pyproject.toml
and one file: clean, it passes; with one error of each kind, it fails and names the error.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: A file for each check: (source, expected exit code, text the tools' output must hold).
CASES = {
    "clean": ('"""Clean."""\n\n\ndef twice(x: int) -> int:\n    return 2 * x\n', 0, "Success: no issues found"),
    "ruff check": ('"""An unused import."""\n\nimport os\n', 1, "F401"),
    "ruff format": (
        '"""Single quotes, which ruff format makes double."""\n\nX = {\'a\': 1}\n',
        1,
        "would be reformatted",
    ),
    "mypy": ('"""An unannotated function."""\n\n\ndef twice(x):\n    return 2 * x\n', 1, "[no-untyped-def]"),
}


def _tools_installed() -> bool:
    return all(importlib.util.find_spec(name) is not None for name in ("ruff", "mypy"))


@pytest.fixture(scope="module")
def tools() -> None:
    if not _tools_installed():
        if os.environ.get("CI") == "true":
            pytest.fail("ruff and mypy are missing: .ci/run installs them with pip install -e '.[dev]'")
        pytest.skip("ruff and mypy are not installed (pip install -e '.[dev]')")


@pytest.mark.parametrize("case", list(CASES))
def test_lint_step_fails_on_each_kind_of_error(case: str, tmp_path: Path, tools: None) -> None:
    source, code, expected = CASES[case]
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    package = tmp_path / "biped_pin"
    package.mkdir()
    (package / "__init__.py").write_text('"""A package of one module."""\n')
    (package / "case.py").write_text(source)
    env = {**os.environ, "PYTHON": sys.executable}
    result = subprocess.run(
        ["bash", str(ROOT / ".ci" / "lint"), str(tmp_path)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        stdin=subprocess.DEVNULL,
    )
    output = result.stdout + result.stderr
    assert result.returncode == code, f"{case}: exit {result.returncode}, expected {code}\n{output[-2000:]}"
    assert expected in output, f"{case}: {expected!r} not in the output\n{output[-2000:]}"


def test_ci_runs_the_lint_step_before_the_tests() -> None:
    run = (ROOT / ".ci" / "run").read_text().splitlines()
    lines = [line for line in run if "pytest" in line and not line.startswith("#")]
    assert len(lines) == 1 and "bash .ci/lint &&" in lines[0], lines
    assert lines[0].index(".ci/lint") < lines[0].index("pytest")
    assert "pip install -e '.[dev]'" in lines[0], "CI must install the dev extra (the pinned ruff and mypy)"
    hooks = (ROOT / ".pre-commit-config.yaml").read_text()
    assert "entry: bash .ci/lint" in hooks, "the pre-commit hook runs the same script as CI"


def test_the_dev_extra_pins_the_installed_tools(tools: None) -> None:
    """The pins are exact and are what this environment runs (a tool upgraded by hand shows here)."""
    dev = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]["dev"]
    pins = dict(re.fullmatch(r"([a-z]+)==([0-9.]+)", d).groups() for d in dev if "==" in d)
    assert set(pins) == {"ruff", "mypy"}, dev
    for name, version in pins.items():
        assert importlib.metadata.version(name) == version, f"{name} {importlib.metadata.version(name)} != {version}"
