"""docs/speed.md's tables are the benchmark scripts' (scripts/speed_tables.py), never typed by hand."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _script(name: str):
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # a dataclass resolves its annotations through its module
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(ROOT / "scripts"))


TABLES = _script("speed_tables")

#: The tables the scripts write into docs/speed.md, by name: (script, header).
EXPECTED = {
    "inner-loop": ("benchmark", ("what", "issue", "reference", "new", "ratio")),
    "sweep-point": ("benchmark_sweep", ("route", "point mean", "point p95", "stable")),
    "main-job": ("benchmark_main_job", ("main job", "median", "min", "max", "studies")),
    "rollout": (
        "benchmark_rollout",
        ("tolerance", "extremes grid", "1 thread", "N threads", "steps/s per core, N threads (1 thread)", "efficiency"),
    ),
}


def test_a_block_reads_back_as_written_and_replaces_only_its_own():
    machine = TABLES.machine_line("python scripts/benchmark_sweep.py --real", (1.0, 2.0, 3.0))
    table = TABLES.Table("sweep-point", "benchmark_sweep", machine, ("a", "b"), (("1 ms", "2 ms"), ("x", "")))
    other = TABLES.Table("main-job", "benchmark_main_job", machine, ("c",), (("3 s",),))
    page = f"# Speed\n\ntext\n\n{TABLES.block(table)}\n\nmore\n\n{TABLES.block(other)}\n"
    assert TABLES.parse(page, "sweep-point") == table
    assert TABLES.names(page) == ("sweep-point", "main-job")
    newer = TABLES.Table("sweep-point", "benchmark_sweep", machine, ("a", "b"), (("9 ms", "8 ms"),))
    again = TABLES.replaced(page, newer)
    assert TABLES.parse(again, "sweep-point") == newer and TABLES.parse(again, "main-job") == other
    assert again.startswith("# Speed\n\ntext\n\n") and again.endswith("\n\nmore\n\n" + TABLES.block(other) + "\n")
    assert "load average 1.00 2.00 3.00" in machine


def test_write_replaces_the_page_completely_and_refuses_a_page_without_markers(tmp_path):
    machine = TABLES.machine_line("python scripts/benchmark_main_job.py --both")
    table = TABLES.Table("main-job", "benchmark_main_job", machine, ("c",), (("3 s",),))
    page = tmp_path / "speed.md"
    page.write_text(f"intro\n{TABLES.block(TABLES.Table('main-job', 'benchmark_main_job', machine, ('c',), ()))}\n")
    TABLES.write(table, page)
    assert TABLES.parse(page.read_text(), "main-job") == table
    bare = tmp_path / "bare.md"
    bare.write_text("no tables here\n")
    with pytest.raises(ValueError, match="no speed table 'main-job'"):
        TABLES.write(table, bare)
    assert bare.read_text() == "no tables here\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bare.md", "speed.md"]  # no temporary file left


@pytest.mark.parametrize("broken", ["| a | b |\n|---|\n", "no machine line\n\n| a |\n|---|\n"])
def test_a_hand_edited_block_is_refused(broken):
    page = "<!-- speed-table x: written by scripts/s.py -->\n" + broken + "<!-- end speed-table x -->\n"
    with pytest.raises(ValueError, match="speed table 'x'"):
        TABLES.parse(page, "x")


def test_docs_speed_holds_the_tables_in_the_form_the_scripts_write():
    page = (ROOT / "docs" / "speed.md").read_text(encoding="utf-8")
    assert set(EXPECTED) <= set(TABLES.names(page))
    for name, (script, header) in EXPECTED.items():
        table = TABLES.parse(page, name)
        # the machine's core count names the all-threads columns
        cores = tuple(re.sub(r"\b\d+ threads", "N threads", cell) for cell in table.header)
        assert (table.script, cores) == (script, header), name
        assert table.rows, f"{name}: no rows (run scripts/{script}.py with --write-docs)"
        assert TABLES.block(table) in page  # byte for byte what block() writes
    for script in {s for s, _ in EXPECTED.values()}:
        assert "write(" in (ROOT / "scripts" / f"{script}.py").read_text(encoding="utf-8")
