"""The README's and the docs' generated blocks checked against a main job's ``results.json``.

``scripts/results_table.py`` writes them; these checks fail when a file drifts from what the run computed
(regenerate with ``python scripts/results_table.py results/results.json --write README.md docs/main-job.md``).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parent.parent


def results_table_script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("results_table", ROOT / "scripts" / "results_table.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def assert_blocks_in_sync(results: dict, only: set[str] | None = None) -> int:
    """Every generated block of the checked files (those named in ``only``, if given) equals the script's.

    Returns the number of blocks checked.
    """
    script = results_table_script()
    generated = script.blocks(results)
    checked = 0
    for rel in script.FILES:
        text = (ROOT / rel).read_text(encoding="utf-8")
        for name in script.present(text):
            if only is not None and name not in only:
                continue
            assert name in generated, f"{rel}: block {name} is not produced by this run"
            assert script.block_text(name, generated[name]) in text, f"{rel}: block {name} drifted from results.json"
            checked += 1
    return checked
