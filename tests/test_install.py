"""An installed biped_pin runs where it cannot write: where numba caches the compiled kernels.

The kernels are cached in the first writable folder of: the user's ``NUMBA_CACHE_DIR``, the
package's ``__pycache__``, a per-user cache folder; with none they are compiled in memory and one
stderr line says what that costs (``biped_pin.walking._kernel_cache``).
"""

from __future__ import annotations

import ctypes
import os
import shutil
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "biped_pin"


def test_the_cache_folder_is_the_first_writable_of_numba_cache_dir_the_package_the_user_cache(tmp_path):
    """A folder below a regular file cannot be made, even by root: that is the unwritable case here."""
    from biped_pin.walking._kernel_cache import CacheChoice, choose, numba_subfolder

    blocked = tmp_path / "a_file"
    blocked.write_text("")
    package = tmp_path / "site" / "walking"
    package.mkdir(parents=True)
    user, xdg = tmp_path / "numba_cache", tmp_path / "xdg"
    sub = numba_subfolder(package)

    assert choose(package, {"NUMBA_CACHE_DIR": str(user)}) == CacheChoice(user / sub, user)
    assert choose(package, {"NUMBA_CACHE_DIR": str(blocked / "x")}) == CacheChoice(package / "__pycache__", None)
    installed = blocked / "walking"  # a package whose __pycache__ cannot be made
    sub = numba_subfolder(installed)
    xdg_folder = xdg / "biped_pin" / "numba"
    assert choose(installed, {"XDG_CACHE_HOME": str(xdg), "HOME": str(blocked)}) == CacheChoice(
        xdg_folder / sub, xdg_folder
    )
    home_folder = tmp_path / ".cache" / "biped_pin" / "numba"
    assert choose(installed, {"HOME": str(tmp_path)}) == CacheChoice(home_folder / sub, home_folder)
    assert choose(installed, {"HOME": str(blocked), "NUMBA_CACHE_DIR": str(blocked)}) == CacheChoice(None, None)


def _obey_file_permissions() -> None:  # pragma: no cover - runs in the child between fork and exec
    """Root ignores file modes through CAP_DAC_OVERRIDE (and kin): drop them for the child's program."""
    if os.geteuid() != 0:
        return
    libc = ctypes.CDLL(None, use_errno=True)
    pr_capbset_drop = 24
    for cap in (1, 2, 3):  # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH, CAP_FOWNER
        if libc.prctl(pr_capbset_drop, cap, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP) failed")


def _set_tree_mode(root: Path, writable: bool) -> None:
    for path in [root, *root.rglob("*")]:
        mode = path.stat().st_mode
        bits = stat.S_IWUSR if writable else 0
        os.chmod(path, (mode & ~0o222) | bits)


@pytest.mark.slow
def test_a_read_only_install_with_an_unwritable_home_runs_stability_compiling_in_memory():
    """site-packages and HOME read-only (the child drops root's override of file modes): exit 0, one line.

    The package is copied as a wheel installs it (its sources and data, no caches) into a
    site-packages folder of its own; the child imports it from there only.
    """
    top = Path(tempfile.mkdtemp(prefix="biped_pin_install_"))
    site, home = top / "site-packages", top / "home"
    try:
        shutil.copytree(PACKAGE, site / "biped_pin", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        home.mkdir()
        _set_tree_mode(site, writable=False)
        _set_tree_mode(home, writable=False)
        env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "XDG_", "PYTHON", "BIPED_PIN_"))}
        env.update(HOME=str(home), PYTHONPATH=str(site))
        result = subprocess.run(
            [sys.executable, "-m", "biped_pin.app.cli.main", "stability"],
            cwd=home,
            env=env,
            capture_output=True,
            text=True,
            timeout=900,
            preexec_fn=_obey_file_permissions,
        )
        assert result.returncode == 0, result.stderr[-3000:]
        lines = [line for line in result.stderr.splitlines() if "compiled kernels" in line]
        assert len(lines) == 1, result.stderr[-3000:]  # stated once (beside the command's own progress lines)
        assert "Traceback" not in result.stderr
        assert all(words in lines[0] for words in ("compiling them in memory", "every process", "NUMBA_CACHE_DIR"))
        assert not list(site.rglob("*.nbi")), "nothing is written into the read-only install"
        assert "verdict: stable" in result.stdout, result.stdout
    finally:
        _set_tree_mode(top, writable=True)
        shutil.rmtree(top, ignore_errors=True)
