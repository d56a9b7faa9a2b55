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


# docs/sweeps.md: the worked examples' tables (scripts/sweep_tables.py) and the row columns it describes.


def test_the_sweep_page_describes_every_column_of_a_row():
    """A column added to (or renamed in) a sweep's rows must be described on the sweeps page."""
    from biped_pin.studies.table import OUTCOME_COLUMNS, RUN_COLUMNS

    text = (ROOT / "docs" / "sweeps.md").read_text(encoding="utf-8")
    missing = [c for c in ("point", *OUTCOME_COLUMNS, *RUN_COLUMNS) if f"`{c}`" not in text]
    assert not missing, f"docs/sweeps.md does not describe the row columns {missing}"


def test_the_sweep_tables_are_rendered_from_the_rows_columns():
    """The map's cells come from the rows (status, rho, step time, the reason's two largest violations)."""
    script = _script("sweep_tables")
    reason = "infeasible: normal_force by 3.4012, friction by 0.46712, step_time by 0.2; no feasible gait"
    rows = [
        {"femur_mass": "0.33", "tibia_mass": "0.2", "status": "stable", "spectral_radius": "0.65262",
         "step_time_s": "0.49995", "reason": ""},
        {"femur_mass": "1.478", "tibia_mass": "0.468", "status": "infeasible", "spectral_radius": "",
         "step_time_s": "0.28790", "reason": reason},
    ]  # fmt: skip
    table = script.map_block(rows)
    assert "| 0.33 | **stable**: rho 0.653, 0.5 s | - |" in table
    assert "| 1.478 | - | paper's masses, infeasible: 0.288 s; normal force by 3.4, friction by 0.467 |" in table
    assert "1 of 2 points stable: 0.33/0.2 kg (rho 0.653). The paper's 1.478/0.468 kg: infeasible, normal" in table
    end = script._END.match("upper end (fixed masses): 0.588 m/s (stable 0.582, fails 0.595): friction (CG3)")
    assert end is not None and end.groups()[2:] == ("0.588", "0.582", "0.595", "friction (CG3)")


@pytest.mark.slow
def test_the_sweep_examples_in_the_docs_are_computed_now():
    """docs/sweeps.md holds the tables of the femur x tibia sweep and the speed band run now (about a minute)."""
    script = _script("sweep_tables")
    generated = script.blocks()
    text = (ROOT / script.PAGE).read_text(encoding="utf-8")
    assert script.doc_blocks.present(text, script.SCRIPT) == list(generated), f"{script.PAGE}: blocks missing"
    for name, body in generated.items():
        expected = script.doc_blocks.block_text(name, body, script.SCRIPT, script.SOURCE)
        assert expected in text, f"{script.PAGE}: block {name} drifted (python scripts/sweep_tables.py --write)"


# docs/designs-of-your-own.md: the population at the fixed request (scripts/population.py, from its record).


def test_the_population_table_is_the_records_rendering():
    """The page holds what scripts/population.py renders from docs/data/population.json (regenerate both with
    ``python scripts/population.py --max-iter 40 --write``)."""
    script = _script("population")
    outcomes, meta = script.read_record((ROOT / script.RECORD).read_text(encoding="utf-8"))
    assert len(outcomes) == 20 and meta["max_iter"] == 40
    text = (ROOT / script.PAGE).read_text(encoding="utf-8")
    expected = script.doc_blocks.block_text(
        script.BLOCK, script.request_block(outcomes, meta), script.SCRIPT, script.SOURCE
    )
    assert expected in text, f"{script.PAGE}: block {script.BLOCK} drifted from {script.RECORD}"


def test_the_population_table_counts_every_design_once():
    """Certified designs with their spectral radius, each diagnosis kind with its count and names."""
    script = _script("population")
    from biped_pin.app.population import Outcome

    outcomes = [
        Outcome("a", "", "certified", "", "stable, spectral radius 0.699", 1.0, "0.49 m/s at 2 steps/s"),
        Outcome("b", "", "diagnosed", "step_time", "no feasible gait", 1.0, "adapted: 0.17 m"),
        Outcome("c", "", "diagnosed", "step_time", "no feasible gait", 1.0, "0.49 m/s at 2 steps/s"),
        Outcome("d", "", "diagnosed", "friction", "no feasible gait", 1.0, "0.49 m/s at 2 steps/s"),
    ]
    meta = {"max_iter": 40, "fit_reach": True, "unconstrained_synthesis": False, "wall_time_s": 12.3}
    table = script.request_block(outcomes, meta)
    assert "| **1 of 4**: a (spectral radius 0.699) |" in table
    assert "| 2: b (adapted request), c |" in table.splitlines()[3]  # the largest group first
    assert "| `friction` binds | 1: d |" in table
    assert table.endswith("`python scripts/population.py --max-iter 40 --write`: certified 1 of 4 in 12 s.")


# docs/readings.md: the readings study's tables (scripts/reading_study.py, from its record).


def test_the_readings_tables_are_the_records_rendering():
    """The page holds what scripts/reading_study.py renders from docs/data/readings.json (regenerate both with
    ``python scripts/reading_study.py --out DIR --write``)."""
    script = _script("reading_study")
    summaries, meta = script.read_record((ROOT / script.RECORD).read_text(encoding="utf-8"))
    assert {s["name"] for s in summaries} >= {"rods", "tibia_at_foot", "lever_mirror"} and meta["max_iter"] == 10
    text = (ROOT / script.PAGE).read_text(encoding="utf-8")
    generated = script.blocks(summaries, meta)
    assert script.doc_blocks.present(text, script.SCRIPT) == list(generated), f"{script.PAGE}: blocks missing"
    for name, body in generated.items():
        expected = script.doc_blocks.block_text(name, body, script.SCRIPT, script.SOURCE)
        assert expected in text, f"{script.PAGE}: block {name} drifted from {script.RECORD}"


def test_a_readings_reason_is_shortened_for_its_cell():
    """Numbers to 3 significant digits, constraint names in words, a long reason cut at a word."""
    script = _script("reading_study")
    assert script._brief("infeasible: normal_force by 3.40123, step_time by 0.2077") == (
        "infeasible: normal force by 3.4, step time by 0.208"
    )
    cut = script._brief("word " * 60, 40)
    assert cut.endswith(" ...") and len(cut) <= 44
