"""Writes the worked examples' tables of ``docs/sweeps.md`` from real runs (never typed by hand).

Usage: ``python scripts/sweep_tables.py [--write]``. Runs, in a temporary folder,
``biped-pin sweep scripts/femur_tibia_map.toml --out DIR --processes 2`` and
``python scripts/speed_band.py --masses fixed``, prints the blocks and with ``--write`` replaces the
blocks ``femur-tibia-map`` and ``speed-band-example`` of ``docs/sweeps.md`` (markers:
``scripts/doc_blocks.py``). Every number comes from the rows' columns (``status``,
``spectral_radius``, ``step_time_s``, ``reason``...), rounded to 3 significant digits so that machines
agree. ``tests/test_docs_tables.py`` runs the same computation and fails when the page drifts.
About a minute on 2 cores.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
import subprocess
import sys
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

sys.path.insert(0, str(Path(__file__).resolve().parent))
import doc_blocks  # noqa: E402  (the scripts folder, also when this file is loaded by path)

from biped_pin.mechanism.design import paper_design  # noqa: E402
from biped_pin.studies.speed_band import limit_of  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PAGE = "docs/sweeps.md"
SCRIPT, SOURCE = "sweep_tables.py", "scripts/femur_tibia_map.toml and scripts/speed_band.py"
MAP_SPEC = "scripts/femur_tibia_map.toml"
TIMEOUT_S = 900

Row = Mapping[str, str]


def _g(value: str | float | None) -> str:
    """A number (or a CSV cell) to 3 significant digits; "-" when missing (empty, null or NaN)."""
    number = math.nan if value is None or value == "" else float(value)
    return f"{number:.3g}" if math.isfinite(number) else "-"


def _run(args: Sequence[str], cwd: Path) -> str:
    """The standard output of ``python ARGS`` with this checkout first on the path."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    done = subprocess.run(
        [sys.executable, *args], cwd=cwd, env=env, check=True, capture_output=True, text=True, timeout=TIMEOUT_S
    )
    return done.stdout


def map_rows(folder: Path) -> list[dict[str, str]]:
    """The rows of the femur x tibia sweep, run now into ``folder`` (the CSV's cells, as text)."""
    out = folder / "femur_tibia"
    _run(
        ["-m", "biped_pin.app.cli.main", "-q", "sweep", str(ROOT / MAP_SPEC), "--out", str(out), "--processes", "2"],
        folder,
    )
    with open(out / "femur_tibia.csv", encoding="utf-8", newline="") as f:
        return list(csv.DictReader(line for line in f if not line.startswith("#")))


def violations(reason: str, count: int = 2) -> str:
    """The ``count`` largest violations an infeasible row's reason lists first ("friction by 0.23, ...")."""
    listed = reason.removeprefix("infeasible:").split(";")[0]
    found = re.findall(r"(\w+) by ([-+0-9.eE]+)", listed)[:count]
    return ", ".join(f"{name.replace('_', ' ')} by {_g(value)}" for name, value in found)


def map_cell(row: Row) -> str:
    """One point of the map: its status, then the step time and what it says about itself."""
    status = row["status"]
    if status == "stable":
        return f"**stable**: rho {_g(row['spectral_radius'])}, {_g(row['step_time_s'])} s"
    if status == "unstable":
        return f"unstable: {_g(row['step_time_s'])} s; {limit_of(row)}"
    if status == "infeasible":
        return f"infeasible: {_g(row['step_time_s'])} s; {violations(row['reason'])}"
    return f"{status}: {' '.join(row['reason'].split())[:80]}"


def _is_paper(femur: str | float, tibia: str | float) -> bool:
    """The paper's femur and tibia masses (to round-off)."""
    paper = paper_design().masses
    return math.isclose(float(femur), paper.femur, rel_tol=1e-9) and math.isclose(
        float(tibia), paper.tibia, rel_tol=1e-9
    )


def map_block(rows: Sequence[Row]) -> str:
    """The femur x tibia grid (femur down, tibia across) and one sentence on the stable and the paper's points."""
    femurs = sorted({float(r["femur_mass"]) for r in rows})
    tibias = sorted({float(r["tibia_mass"]) for r in rows})
    paper = paper_design().masses
    cell = {(float(r["femur_mass"]), float(r["tibia_mass"])): r for r in rows}
    lines = ["| m_m \\ m_9 [kg] | " + " | ".join(f"{t:g}" for t in tibias) + " |", "|---" * (len(tibias) + 1) + "|"]
    for m in femurs:
        cells = []
        for t in tibias:
            row = cell.get((m, t))
            text = "-" if row is None else map_cell(row).replace("|", "\\|")
            if _is_paper(m, t):
                text = f"paper's masses, {text}"
            cells.append(text)
        lines.append(f"| {m:g} | " + " | ".join(cells) + " |")
    stable = [r for r in rows if r["status"] == "stable"]
    found = "; ".join(
        f"{_g(r['femur_mass'])}/{_g(r['tibia_mass'])} kg (rho {_g(r['spectral_radius'])})" for r in stable
    )
    paper_rows = [r for r in rows if _is_paper(r["femur_mass"], r["tibia_mass"])]
    summary = f"{len(stable)} of {len(rows)} points stable" + (f": {found}." if stable else ".")
    if paper_rows:
        summary += (
            f" The paper's {paper.femur:g}/{paper.tibia:g} kg: {paper_rows[0]['status']}, {limit_of(paper_rows[0])}."
        )
    return "\n".join(lines) + "\n\n" + summary


class BandEnd(NamedTuple):
    """One end of the band as ``scripts/speed_band.py`` prints it [m/s] (a tuple: this file is loaded by path)."""

    side: str
    rate: float
    stable: float
    fails: float | None
    limit: str


_END = re.compile(
    r"^(lower|upper) end \((\w+) masses\): ([0-9.]+) m/s \(stable ([0-9.]+), fails ([0-9.]+|None)\): (.*)$"
)


def band_run(folder: Path) -> tuple[list[dict], list[BandEnd]]:
    """Every evaluation (the JSON lines; the first is the masses-free start) and both ends, run now."""
    text = _run([str(ROOT / "scripts" / "speed_band.py"), "--masses", "fixed"], folder)
    rows = [json.loads(line) for line in text.splitlines() if line.startswith("{")]
    ends = []
    for line in text.splitlines():
        m = _END.match(line)
        if m is not None:
            fails = None if m[5] == "None" else float(m[5])
            ends.append(BandEnd(m[1], float(m[3]), float(m[4]), fails, m[6]))
    return rows, ends


def band_block(rows: Sequence[Mapping], ends: Sequence[BandEnd]) -> str:
    """The band's ends in one sentence, then every rate evaluated (sorted by rate)."""
    start = rows[0]
    parts = []
    for e in ends:
        failing = "the search bound is still stable" if e.fails is None else f"fails at {_g(e.fails)}: {e.limit}"
        parts.append(f"{e.side} end {_g(e.rate)} m/s (stable at {_g(e.stable)}, {failing})")
    text = (
        f"Masses fixed at the {_g(start['walking_rate'])} m/s optimum's m_m = {_g(start['femur_mass_kg'])} kg, "
        f"m_9 = {_g(start['tibia_mass_kg'])} kg: " + "; ".join(parts) + "."
    )
    lines = [
        "| walking rate [m/s] | masses | status | spectral radius | peak torque [N m] | max \\|F_T/F_N\\| | what limits it |",
        "|---|---|---|---|---|---|---|",
    ]
    for k, row in sorted(enumerate(rows), key=lambda kr: (kr[1]["walking_rate"], kr[0])):
        masses = "optimised (start)" if k == 0 else "fixed"
        limit = "" if row["status"] == "stable" else limit_of(row).replace("|", "\\|")
        numbers = [_g(row.get(c)) for c in ("spectral_radius", "peak_torque_Nm", "max_friction_ratio")]
        cells = [_g(row["walking_rate"]), masses, row["status"], *numbers, limit]
        lines.append("| " + " | ".join(cells) + " |")
    return text + "\n\n" + "\n".join(lines)


def blocks() -> dict[str, str]:
    """Every block of this script, computed now (about a minute on 2 cores)."""
    with tempfile.TemporaryDirectory(prefix="sweep_tables_") as tmp:
        folder = Path(tmp)
        return {"femur-tibia-map": map_block(map_rows(folder)), "speed-band-example": band_block(*band_run(folder))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help=f"replace the blocks in {PAGE}")
    args = parser.parse_args(argv)
    generated = blocks()
    for name, body in generated.items():
        print(f"{name} ({PAGE}):\n{body}\n")
    if args.write:
        print(f"{PAGE}: {', '.join(doc_blocks.rewrite(ROOT / PAGE, generated, SCRIPT, SOURCE))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
