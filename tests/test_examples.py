"""Every script in examples/ runs as a user would run it, and the notebook executes headless.

Each example runs in a fresh folder (they write beside themselves in the current directory) and
must print what it promises; the notebook runs through nbclient on this Python's kernel and must
show the meshcat animation inline.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

#: What each script prints: a line it must contain (a regular expression).
PROMISES = {
    "design_from_csv_stride.py": r"femur RMS \d+\.\d+ deg, tibia RMS \d+\.\d+ deg",
    "certify_and_export.py": r"stable: spectral radius 0\.59\d",
    "small_sweep.py": r"0\.49 m/s: stable, spectral radius 0\.6\d\d",
    "robustness_study.py": r"step_down: step down \[m\] 0\.00\d+",
    "load_in_mujoco_and_pybullet.py": r"PyBullet: \d+ joints, mass 6\.276 kg",
}


def test_every_example_has_a_promise():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(PROMISES)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(PROMISES))
def test_example_runs_and_prints_what_it_promises(name, tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    result = subprocess.run(
        [sys.executable, str(EXAMPLES / name)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert re.search(PROMISES[name], result.stdout), result.stdout
    assert "Traceback" not in result.stderr


def test_the_notebook_is_committed_without_outputs():
    import nbformat

    notebook = nbformat.read(EXAMPLES / "walk_the_paper_biped.ipynb", as_version=4)
    code = [cell for cell in notebook.cells if cell.cell_type == "code"]
    assert code and all(not cell.outputs and cell.execution_count is None for cell in code)


@pytest.mark.slow
def test_the_notebook_runs_headless_and_shows_the_walk_inline(tmp_path):
    import nbclient
    import nbformat

    notebook = nbformat.read(EXAMPLES / "walk_the_paper_biped.ipynb", as_version=4)
    client = nbclient.NotebookClient(
        notebook, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()  # raises CellExecutionError naming the cell on any error
    outputs = [o for cell in notebook.cells if cell.cell_type == "code" for o in cell.outputs]
    text = "".join(o.get("text", "") for o in outputs)
    assert "verdict: stable" in text
    assert any("image/png" in o.get("data", {}) for o in outputs)  # the torque and force plots
    frames = [o["data"]["text/html"] for o in outputs if "text/html" in o.get("data", {})]
    assert frames and "iframe srcdoc" in frames[-1] and "meshcat" in frames[-1].lower()
