"""The docs' default-gait tables are what ``scripts/default_gait_tables.py`` computes now.

The script runs ``biped-pin stability --json`` and ``biped-pin robustness --json`` on the paper's design and
the shipped gait; a page whose block differs from it fails here (regenerate with
``python scripts/default_gait_tables.py --write``). The marker helpers are checked on a small text.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _script(name: str) -> ModuleType:
    sys.path.insert(0, str(ROOT / "scripts"))
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_blocks_are_found_replaced_and_refused_when_missing(tmp_path):
    blocks = _script("doc_blocks")
    page = tmp_path / "page.md"
    a, b = blocks.block_text("a", "old", "x.py", "src"), blocks.block_text("b", "", "x.py", "src")
    text = f"intro\n{a}\nmiddle\n{b}"
    page.write_text(text + "\n" + blocks.block_text("c", "other", "y.py", "src") + "\n")
    assert blocks.present(page.read_text(), "x.py") == ["a", "b"]
    assert blocks.rewrite(page, {"a": "new A", "b": "new B"}, "x.py", "src") == ["a", "b"]
    out = page.read_text()
    assert blocks.block_text("a", "new A", "x.py", "src") in out and "old" not in out
    assert blocks.block_text("c", "other", "y.py", "src") in out  # another script's block untouched
    before = page.read_text()
    with pytest.raises(SystemExit, match=r"blocks \['b'\] were not produced"):
        blocks.rewrite(page, {"a": "A"}, "x.py", "src")
    assert page.read_text() == before  # nothing half written


@pytest.mark.slow
def test_the_default_gait_tables_in_the_docs_are_computed_now():
    script = _script("default_gait_tables")
    generated = script.blocks()
    for name, rel in script.FILES.items():
        text = (ROOT / rel).read_text(encoding="utf-8")
        assert name in script.doc_blocks.present(text, script.SCRIPT), f"{rel} has no block {name}"
        expected = script.doc_blocks.block_text(name, generated[name], script.SCRIPT, script.SOURCE)
        assert expected in text, f"{rel}: block {name} drifted (python scripts/default_gait_tables.py --write)"
