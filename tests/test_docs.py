"""The docs site stays true: it builds strictly, its API page lists biped_pin.__all__, and every code
block marked runnable (``<!-- runnable -->`` on the line before a fenced ``python`` or ``bash`` block)
runs as written.

A page's runnable blocks run in order in one fresh folder, as a reader would type them; a python
block followed by "It prints `...`" must print exactly that. Some pages start from files a
previous step wrote (``SETUP``) and promise files or figures (``CHECKS``).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import pytest
from _command_lines import run_line

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
BLOCK = re.compile(r"<!-- runnable -->\n```(python|bash)\n(.*?)\n```\n(?:\n(It prints `([^`]+)`))?", re.S)


def runnable_blocks(text: str) -> list[tuple[str, str, str | None]]:
    """(language, code, promised output or None) of every block marked runnable, in page order."""
    return [(m.group(1), m.group(2), m.group(4)) for m in BLOCK.finditer(text)]


def _pages() -> list[str]:
    return sorted(str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md") if "<!-- runnable -->" in p.read_text())


def _results_of_the_main_job(folder: Path) -> None:
    """What `biped-pin reproduce --out results` writes that the walk-through reads: the design and its gait."""
    from biped_pin.io.design_toml import design_hash, save_design
    from biped_pin.io.gait_toml import default_gait, save_gait
    from biped_pin.mechanism.design import paper_design

    save_design(paper_design(), folder / "results" / "design.toml")
    save_gait(replace(default_gait(), design_hash=design_hash(paper_design())), folder / "results" / "gait.toml")


def _your_own_biped(folder: Path) -> None:
    from biped_pin.io.design_toml import load_design

    assert load_design(folder / "my_biped.toml").geometry.femur_length == 0.25
    assert (folder / "my_model" / "paper_biped.xml").is_file()
    assert (folder / "my_walk" / "trajectory.csv").is_file()
    assert (folder / "my_walk.html").stat().st_size > 10_000


def _your_own_target_gait(folder: Path) -> None:
    results = json.loads((folder / "my_results" / "results.json").read_text())
    assert results["verdict"] == "stable"
    assert abs(results["walking_rate_mps"] - 0.49) < 0.005 and abs(results["steps_per_s"] - 2.0) < 0.02
    assert (folder / "my_results" / "report.md").read_text().strip()


def _a_script_of_your_own(folder: Path) -> None:
    assert sorted(p.name for p in (folder / "my_model").iterdir()) == [
        "my_biped.xml",
        "paper_biped.closures.json",
        "paper_biped.urdf",
        "paper_biped_leg.closures.json",
        "paper_biped_leg.urdf",
    ]


SETUP: dict[str, Callable[[Path], None]] = {"tutorials/your-own-biped.md": _results_of_the_main_job}
CHECKS: dict[str, Callable[[Path], None]] = {
    "tutorials/your-own-biped.md": _your_own_biped,
    "tutorials/your-own-target-gait.md": _your_own_target_gait,
    "tutorials/a-script-of-your-own.md": _a_script_of_your_own,
}


def test_the_tutorials_have_runnable_blocks_and_nothing_else_is_marked():
    """The walk-throughs are the runnable pages; a marker before anything but python or bash is an error."""
    assert set(CHECKS) <= set(_pages())
    for page in _pages():
        text = (DOCS / page).read_text()
        assert text.count("<!-- runnable -->") == len(runnable_blocks(text)), f"{page}: a marker before no block"


def test_the_block_reader_takes_the_promised_output():
    text = "<!-- runnable -->\n```python\nprint(1)\n```\n\nIt prints `1` (computed).\n\n```bash\nls\n```\n"
    assert runnable_blocks(text) == [("python", "print(1)", "1")]


@pytest.mark.slow
@pytest.mark.parametrize("page", _pages())
def test_runnable_blocks_run_as_written(page, tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    if page in SETUP:
        SETUP[page](tmp_path)
    for language, code, promised in runnable_blocks((DOCS / page).read_text()):
        if language == "python":
            result = subprocess.run(
                [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600
            )
            assert result.returncode == 0, f"{page}\n{code}\n{result.stderr[-2000:]}"
            if promised is not None:
                assert result.stdout.strip() == promised, page
        else:
            for line in (line for line in code.splitlines() if line.strip()):
                run_line(line, tmp_path, env)
    if page in CHECKS:
        CHECKS[page](tmp_path)


def test_the_site_builds_with_warnings_as_errors(tmp_path):
    """`mkdocs build --strict`: a broken link, a missing page or a docstring mkdocstrings cannot read fails."""
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    assert "analyse_gait" in api and "BipedDesign" in api


def test_the_api_page_is_what_its_script_writes_and_lists_all_of_biped_pin():
    import biped_pin

    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "write_api_page.py"), "--check"], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    listed = re.findall(r"^::: [\w.]+\.(\w+)$", (DOCS / "api.md").read_text(), re.M)
    assert sorted(listed) == sorted(n for n in biped_pin.__all__ if n != "__version__")


def test_nothing_cites_a_file_outside_the_repository():
    pattern = re.compile("|".join(["DESIGN" + r"\.md", "STYLE" + r"\.md", r"\.\./" + "shared"]))
    found = [
        f"{path.relative_to(ROOT)}:{n}"
        for folder in ("biped_pin", "docs", "tests", "examples", "scripts")
        for path in sorted((ROOT / folder).rglob("*"))
        if path.suffix in {".py", ".md", ".toml", ".ipynb"}
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if pattern.search(line)
    ]
    readme = (ROOT / "README.md").read_text().splitlines()
    found += [f"README.md:{n}" for n, line in enumerate(readme, 1) if pattern.search(line)]
    assert not found, found


@pytest.mark.slow
def test_the_walker_picture_script_draws_the_picture(tmp_path: Path) -> None:
    """scripts/draw_walker.py (the README's picture) runs and writes a PNG."""
    out = tmp_path / "walker.png"
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "draw_walker.py"), "--out", str(out), "--poses", "3"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert out.read_bytes().startswith(b"\x89PNG") and (ROOT / "docs" / "walker.png").exists()


def test_the_readme_is_a_front_door() -> None:
    """At most 200 lines; the picture and the links into the docs resolve to files in the repository."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 200
    targets = re.findall(r"\]\(([^)#]+)\)", text)
    assert "docs/walker.png" in targets
    missing = [t for t in targets if not (ROOT / t).exists()]
    assert not missing, missing
