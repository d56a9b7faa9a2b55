"""Writes the docs' tables of the default gait on the paper's design (never typed by hand).

Usage: ``python scripts/default_gait_tables.py [--write]``. Runs ``biped-pin stability --json`` and
``biped-pin robustness --json`` on the paper's design with the shipped default gait, prints the two
tables and with ``--write`` replaces the blocks ``default-gait`` of ``docs/walking-and-stability.md``
and ``default-gait-robustness`` of ``docs/robustness.md`` (markers: ``scripts/doc_blocks.py``).
``tests/test_docs_tables.py`` runs the same commands and fails when a page drifts from them. Numbers
are rounded to 3-4 significant digits; eigenvalues below 1e-12 are round-off and written as such.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import doc_blocks  # noqa: E402  (the scripts folder, also when this file is loaded by path)

from biped_pin import paper  # noqa: E402
from biped_pin.app.report_cells import decade_bound  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SCRIPT, SOURCE = "default_gait_tables.py", "biped-pin stability/robustness --json"
FILES = {"default-gait": "docs/walking-and-stability.md", "default-gait-robustness": "docs/robustness.md"}


def run_json(*args: str) -> dict:
    """``biped-pin ARGS --json`` of this checkout, parsed."""
    out = subprocess.run(
        [sys.executable, "-m", "biped_pin.app.cli.main", "-q", *args, "--json"],
        check=True,
        capture_output=True,
        text=True,
        timeout=600,
    )
    return json.loads(out.stdout)


def _g(value: float, digits: int = 3) -> str:
    return f"{value:.{digits}g}"


def _moduli(eigenvalues: list[list[float]]) -> str:
    """Eigenvalue moduli, those below 1e-12 written as round-off (they differ between machines)."""
    radii = sorted((math.hypot(a, b) for a, b in eigenvalues), reverse=True)
    return ", ".join("< 1e-12 (round-off)" if v < 1e-12 else (_g(v) if v >= 1e-3 else f"{v:.1e}") for v in radii)


def stability_table(s: dict) -> str:
    """The paper vs the default gait: restricted numbers, the full-order certificate, the walk's checks."""
    ref = paper.REFERENCE
    sigma = math.sqrt(2.0 * s["zeta2_star"])
    residual = "below 1e-10" if s["fixed_point_residual"] < 1e-10 else _g(s["fixed_point_residual"])
    rows = [
        ("quantity", "paper", "biped_pin (default gait)"),
        ("---", "---", "---"),
        ("delta_zero^2", f"{ref['delta_zero_sq']:.2f}", _g(s["delta_zero_sq"])),
        (
            "zeta_2*-",
            f'{ref["zeta2_star"]:.2f} (printed "N-m-s")',
            f"{_g(s['zeta2_star'])} (kg m^2/s)^2 / 2 (sigma = {_g(sigma, 2)} kg m^2/s)",
        ),
        ("conditions (11), (13)", "met", "met" if s["condition_11"] and s["condition_13"] else "**not met**"),
        ("impact-invariance defect", "not reported", _g(s["impact_invariance_defect"])),
        ("full-order fixed point", "-", f"residual {residual}, eigenvalue moduli {_moduli(s['eigenvalues'])}"),
        ("verdict", "stable", f"**{s['verdict']}**"),
        (
            "step time, walking rate",
            f"{1.0 / ref['steps_per_s']:g} s, {ref['walking_rate_mps']:g} m/s",
            f"{_g(s['step_time_s'])} s, {_g(s['walking_rate_mps'])} m/s (zero dynamics: "
            f"{_g(s['zero_dynamics_step_time_s'])} s, {_g(s['zero_dynamics_walking_rate_mps'])} m/s)",
        ),
        (
            "peak torque, power",
            f"{ref['peak_torque_Nm']:g} N m, {ref['peak_power_W']:g} W",
            f"{_g(s['peak_torque_Nm'])} N m, {_g(s['peak_power_W'])} W",
        ),
        (
            "max \\|F_T/F_N\\|, min F_N",
            f"<= {ref['friction_coefficient']:g}, > 0",
            f"{_g(s['max_friction_ratio'])}, {_g(s['min_normal_grf_N'])} N",
        ),
    ]
    return "\n".join("| " + " | ".join(row) + " |" for row in rows)


def _mm(metres: float | None) -> str:
    return "-" if metres is None else f"{metres * 1e3:.3g} mm"


def _mfpt(row: dict) -> str:
    walked = f"{row['failures']} of {row['walks']} walks of {row['max_steps']} steps fell"
    if row["mfpt"] is None:
        return f"{_mm(row['sigma'])}: no fall in {row['steps_walked']:,} steps (MFPT > {row['mfpt_low']:.0f}, 95 %)"
    high = "inf" if row["mfpt_high"] is None else f"{row['mfpt_high']:,.0f}"
    return f"{_mm(row['sigma'])}: {row['mfpt']:,.0f} [{row['mfpt_low']:,.0f}, {high}] steps ({walked})"


def robustness_table(r: dict) -> str:
    """The default gait's robustness certificate as one table."""
    fl = r["floquet"]
    rows = [
        ("figure", "default gait"),
        ("---", "---"),
        (
            "Floquet multipliers (moduli), exact Jacobian",
            f"{_moduli(fl['exact'])} (central differences, step {fl['central_step']:g}: "
            f"{decade_bound(fl['eigenvalue_difference'])})",
        ),
    ]
    for m in r["survival"]["margins"]:
        beyond = "-" if m["beyond"] is None else f"{m['beyond']:.4g}"
        rows.append((f"survives ({m['kind']}): {m['quantity']}", f"{m['limit']:.4g} (at {beyond}: {m['failure']})"))
    for g in r["gait_sensitivity"]:
        parts = ", ".join(f"{name} {v:.3g}" for name, v in zip(g["indicators"], g["per_indicator"], strict=True))
        per = "unit" if g["unit"] == "-" else g["unit"]
        rows.append((f"gait sensitivity norm, {g['disturbance']} [per {per}]", f"{g['norm']:.3g} ({parts})"))
    fp = r["first_passage"]
    rows += [("MFPT, touchdown heights ~ N(0, sigma^2)", _mfpt(row)) for row in fp["rows"]]
    level = fp["sigma_at_level"]
    rows.append(
        (
            f"sigma where the MFPT drops below {level['level']:,.0f} steps",
            "-" if level["sigma"] is None else f"~{_mm(level['sigma'])} ({level['note']})",
        )
    )
    b = r["basin"]
    rows.append(
        (
            "basin slice converging",
            f"{b['fraction_converged'] * 100:.0f} % of theta_dot (dq_m) +-{r['settings']['basin_theta_rate']:g} rad/s x "
            f"crank rate (dq_i) +-{r['settings']['basin_crank_rate']:g} rad/s, {r['settings']['basin_size']} x "
            f"{r['settings']['basin_size']}",
        )
    )
    return "\n".join("| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in rows)


def blocks() -> dict[str, str]:
    """Every block of this script, computed now."""
    return {
        "default-gait": stability_table(run_json("stability")),
        "default-gait-robustness": robustness_table(run_json("robustness")),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="replace the blocks in the docs pages")
    args = parser.parse_args(argv)
    generated = blocks()
    for name, body in generated.items():
        print(f"{name} ({FILES[name]}):\n{body}\n")
    if args.write:
        for rel in sorted(set(FILES.values())):
            doc_blocks.rewrite(ROOT / rel, generated, SCRIPT, SOURCE)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
