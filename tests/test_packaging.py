"""The package as users get it: one version, a license, a changelog, py.typed, and a wheel that
carries its data files and installs and runs in a fresh virtual environment.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def _version() -> str:
    return re.search(r'^__version__ = "([^"]+)"$', (ROOT / "biped_pin" / "__init__.py").read_text(), re.M).group(1)


def test_the_version_is_written_once_in_the_package():
    project = PYPROJECT["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "biped_pin.__version__"}
    import biped_pin

    assert biped_pin.__version__ == _version()


def test_license_changelog_and_typing_marker_ship():
    assert PYPROJECT["project"]["license"] == {"text": "BSD-3-Clause"}
    assert (ROOT / "LICENSE").read_text().startswith("BSD 3-Clause License")
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert "## [Unreleased]" in changelog and "keepachangelog.com" in changelog
    assert (ROOT / "biped_pin" / "py.typed").is_file()
    assert "py.typed" in PYPROJECT["tool"]["setuptools"]["package-data"]["biped_pin"]


def test_the_extras_users_install():
    extras = PYPROJECT["project"]["optional-dependencies"]
    assert {"cluster", "interop", "docs", "test", "dev"} <= set(extras)
    names = {name: {re.split(r"[<>=\[;]", req)[0] for req in reqs} for name, reqs in extras.items()}
    assert {"mujoco", "pybullet", "drake", "urchin"} <= names["interop"]
    assert "biped_pin[cluster,interop,docs]" in extras["test"]  # CI installs what the docs build and interop need
    assert {"nbclient", "ipykernel", "pytest"} <= names["test"]


def _source_copy(folder: Path) -> Path:
    """What a source distribution holds (no caches, no build folders in the working tree)."""
    src = folder / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, src / name)
    shutil.copytree(ROOT / "biped_pin", src / "biped_pin", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return src


@pytest.mark.slow
def test_the_wheel_carries_its_data_and_runs_stability_from_a_fresh_venv(tmp_path):
    """pip builds the wheel (build isolation: setuptools from the package index), a new venv installs it.

    The venv takes the dependencies from this interpreter's site-packages (a .pth line), so the
    test needs no download of Pinocchio or numba; biped_pin itself must come from the wheel.
    """
    src = _source_copy(tmp_path)
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-w", str(tmp_path / "dist")],
        capture_output=True,
        text=True,
        timeout=600,
    )
    if build.returncode != 0 and "Could not find a version that satisfies" in build.stderr:
        message = "no package index: the isolated build cannot fetch setuptools"
        if os.environ.get("CI", "").lower() == "true":  # CI reaches the registries: there it is a failure
            pytest.fail(message)
        pytest.skip(message)
    assert build.returncode == 0, build.stderr[-3000:]
    (wheel,) = (tmp_path / "dist").glob("biped_pin-*.whl")
    assert wheel.name.startswith(f"biped_pin-{_version()}-")
    names = set(zipfile.ZipFile(wheel).namelist())
    for data in ("py.typed", "data/paper_gait.toml", "data/winter2009_walking_stride.csv", "data/README.md"):
        assert f"biped_pin/{data}" in names, data
    assert any(n.endswith("licenses/LICENSE") or n.endswith(".dist-info/LICENSE") for n in names)

    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=False)
    python = env_dir / "bin" / "python"
    site = subprocess.run(
        [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], capture_output=True, text=True
    ).stdout.strip()
    parent = sysconfig.get_paths()["purelib"]
    (Path(site) / "_parent_dependencies.pth").write_text(f"import site; site.addsitedir({parent!r})\n")
    install = subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", str(wheel)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    if install.returncode != 0 and "no such option: --python" in install.stderr:
        install = subprocess.run(
            [sys.executable, "-m", "pip", "install", "--no-deps", "--target", site, str(wheel)],
            capture_output=True,
            text=True,
            timeout=600,
        )
    assert install.returncode == 0, install.stderr[-3000:]
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba")  # the installed copy's kernels compile once, here
    code = "import biped_pin; print(biped_pin.__file__)"
    where = subprocess.run([python, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert where.stdout.strip().startswith(site), where.stdout + where.stderr
    entry = env_dir / "bin" / "biped-pin"
    assert entry.is_file(), "the wheel's console script"
    result = subprocess.run([entry, "stability"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "verdict: stable" in result.stdout, result.stdout
