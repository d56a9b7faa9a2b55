"""The main job's report: Markdown and a self-contained HTML page (figures embedded), from results.

Pure text generation from the ``results.json`` dictionary of
:meth:`biped_pin.app.main_job.MainJobResult.results` and the figure files; no physics here.
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any

from biped_pin.app.report_cells import cell as _fmt
from biped_pin.app.study_figures import STUDY_FIGURES

#: (key in results, label, unit, paper key or None, explanation of a difference)
_TABLE = [
    ("walking_rate_mps", "walking rate", "m/s", "walking_rate_mps", "EQ1, imposed"),
    ("steps_per_s", "step rate", "1/s", "steps_per_s", "EQ1, imposed"),
    (
        "delta_zero_sq",
        "delta_zero^2",
        "-",
        "delta_zero_sq",
        "impact loss of the restricted map; with the paper's masses ours is 0.59",
    ),
    (
        "zeta2_star",
        "zeta_2*-",
        "(kg m^2/s)^2/2",
        "zeta2_star",
        "sigma^2/2 of the angular momentum about the foot; the paper prints N-m-s, so its number may be sigma",
    ),
    (
        "peak_torque_Nm",
        "peak actuator torque",
        "N m",
        "peak_torque_Nm",
        "lighter legs than the paper's (the optimum moves the masses) and no motor inertia",
    ),
    ("peak_power_W", "peak mechanical power", "W", "peak_power_W", "as above"),
    ("cost_of_transport_mech", "cost of transport, mechanical", "-", "", "int abs(u dq_i) dt / (M g L)"),
    ("cost_of_transport_elec", "cost of transport, electrical", "-", "", "results.json motor_model, no regeneration"),
    ("max_friction_ratio", "max |F_T/F_N|", "-", "friction_coefficient", "IN1 limit {mu}"),
    (
        "total_mass_kg",
        "total mass",
        "kg",
        "total_mass_kg",
        "the optimum's m_m and m_9 are far lighter than the paper's 1.478 and 0.468 kg",
    ),
]


def _comparison_rows(results: dict[str, Any]) -> list[list[str]]:
    paper = results.get("paper", {})
    rows = []
    for key, label, unit, paper_key, why in _TABLE:
        if key == "max_friction_ratio":  # the request's own mu, and whether the orbit reaches it
            mu, ratio = results.get("requested", {}).get("mu"), results.get(key)
            if isinstance(mu, (int, float)):
                active = isinstance(ratio, (int, float)) and math.isfinite(ratio) and ratio >= mu - 1e-3
                why = f"IN1 limit {mu:g} (the request's mu); {'active' if active else 'not active'}"
            else:
                why = "IN1 limit: the request's mu"
        rows.append([label, unit, _fmt(paper.get(paper_key) if paper_key else None), _fmt(results.get(key)), why])
    return rows


def _checks(results: dict[str, Any]) -> list[list[str]]:
    mu = results["requested"]["mu"]
    rate = results["requested"]["walking_rate_mps"]
    eig = results.get("full_order_eigenvalues") or []
    radius = max((math.hypot(a, b) for a, b in eig), default=math.nan)
    res = results.get("fixed_point_residual")
    checks = [
        ("condition (11): fixed point of the restricted map exists", results["condition_11"]),
        ("condition (13): delta_zero^2 < 1", results["condition_13"]),
        ("all full-order eigenvalues inside the unit circle", bool(radius < 1.0)),
        ("fixed-point residual <= 1e-9", bool(res is not None and res <= 1e-9)),
        ("walking rate within 1 % of the request", abs(results["walking_rate_mps"] - rate) <= 0.01 * rate),
        (f"max |F_T/F_N| <= mu = {mu:g} (CG3)", results["max_friction_ratio"] <= mu),
        ("min normal GRF > 0 (CG2)", results["min_normal_grf_N"] > 0.0),
    ]
    return [[text, "pass" if ok else "FAIL"] for text, ok in checks]


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(h.replace("|", "\\|") for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in rows]
    return "\n".join(lines)


Section = tuple[str, str, list[str], list[list[str]]]

_BAND_COLUMNS = (
    ("masses", "masses"),
    ("walking rate [m/s]", "walking_rate"),
    ("status", "status"),
    ("spectral radius", "spectral_radius"),
    ("peak torque [N m]", "peak_torque_Nm"),
    ("max |F_T/F_N|", "max_friction_ratio"),
    ("femur, tibia [kg]", "masses_kg"),
    ("what limits it", "limit"),
)

_MOTOR_COLUMNS = (
    ("rotor inertia [kg m^2]", "rotor_inertia"),
    ("motor mass [kg]", "motor_mass"),
    ("status", "status"),
    ("spectral radius", "spectral_radius"),
    ("peak torque [N m]", "peak_torque_Nm"),
    ("peak power [W]", "peak_power_W"),
    ("max |F_T/F_N|", "max_friction_ratio"),
    ("cost [N^4 m^4 s]", "cost_int_u4"),
    ("cost / motor-free", "cost_vs_bare"),
    ("femur, tibia [kg]", "masses_kg"),
    ("what limits it", "limit"),
)

_MAP_COLUMNS = (
    ("point", "role"),
    ("femur m_m [kg]", "femur_mass"),
    ("tibia m_9 [kg]", "tibia_mass"),
    ("status", "status"),
    ("step time [s]", "step_time_s"),
    ("spectral radius", "spectral_radius"),
    ("what limits it", "limit"),
    ("largest violations", "reason"),
)

_TEXT = {"masses", "status", "limit", "role", "reason", "masses_kg"}


def _study_table(
    cases: list[dict[str, Any]], columns: tuple[tuple[str, str], ...]
) -> tuple[list[str], list[list[str]]]:
    """Header and rows of a study: text columns as they are, numbers formatted."""
    rows = []
    for c in cases:
        c = {**c, "masses_kg": f"{_fmt(c.get('femur_mass_kg'), 3)}, {_fmt(c.get('tibia_mass_kg'), 3)}"}
        rows.append([str(c.get(key, "")) if key in _TEXT else _fmt(c.get(key)) for _, key in columns])
    return [title for title, _ in columns], rows


def _end_text(end: dict[str, Any] | None, side: str) -> str:
    if end is None:
        return f"{side} end: not computed"
    failing = (
        "the search bound is still stable"
        if end["failing_rate_mps"] is None
        else (f"fails at {_fmt(end['failing_rate_mps'])}: {end['limit']}")
    )
    return f"{side} end {_fmt(end['rate_mps'])} m/s (stable at {_fmt(end['stable_rate_mps'])}, {failing})"


def _band_section(results: dict[str, Any]) -> Section:
    band = results["speed_band"]
    parts = []
    rows = []
    for key, label in (("masses_fixed", "masses fixed at the optimum"), ("masses_optimised", "masses re-optimised")):
        data = band.get(key, {})
        bounds = data.get("search_bounds_mps") or band.get("search_bounds_mps") or [None, None]
        parts.append(
            f"With the {label} (searched in {_fmt(bounds[0])}-{_fmt(bounds[1])} m/s): "
            f"{_end_text(data.get('lower'), 'lower')}; {_end_text(data.get('upper'), 'upper')}."
        )
        rows += [{**r, "masses": key.split("_")[1]} for r in data.get("points", [])]
    note = f" {band['note']}." if band.get("note") else ""
    text = (
        "Both ends of the stable band at the optimum's step length, by bisection (each end within "
        f"{_fmt(band['tol_mps'])} m/s of the middle of its last bracket); h_d and "
        "theta_dot^- re-optimised at every rate. " + " ".join(parts) + note
    )
    return ("Beyond the paper: stable speed band", text, *_study_table(rows, _BAND_COLUMNS))


def _motor_section(results: dict[str, Any]) -> Section:
    text = (
        "The gait re-optimised (masses free) with a reflected rotor inertia J N^2 on the crank (armature) and the "
        "motor's mass at the crank pivot O, both in the gait problem and in the full-order certificate; the "
        "motor-free case is computed the same way."
    )
    return (
        "Beyond the paper: motor and gearhead (footnote 4)",
        text,
        *_study_table(results["motor_study"], _MOTOR_COLUMNS),
    )


def _map_section(results: dict[str, Any]) -> Section:
    points = results["mass_map"]["points"]
    marked = []
    for row in points:
        if row.get("role") != "grid":
            why = "passes (stable)" if row["status"] == "stable" else f"fails, {row['limit']}"
            masses = f"{_fmt(row['femur_mass'])}/{_fmt(row['tibia_mass'])} kg"
            marked.append(f"{row['role']} masses {masses}: {why}")
    counts: dict[str, int] = {}
    for row in points:
        key = "stable" if row["status"] == "stable" else row["limit"]
        counts[key] = counts.get(key, 0) + 1
    tally = ", ".join(f"{n} {k}" for k, n in sorted(counts.items(), key=lambda kv: -kv[1]))
    text = (
        "A log-spaced femur x tibia grid at the design speed, masses fixed per point, h_d and theta_dot^- "
        f"re-optimised: {'; '.join(marked)}. Points by outcome: {tally}. An infeasible point means no feasible gait "
        "found within the study's iterations from the optimum's h_d, not a proof that none exists."
    )
    return ("Beyond the paper: femur x tibia mass map", text, *_study_table(points, _MAP_COLUMNS))


def _timing_section(results: dict[str, Any]) -> Section:
    t = results["studies"]
    text = (
        f"{t['points']} study points on {t['workers']} worker process(es): {_fmt(t['wall_time_s'], 3)} s wall, "
        f"{_fmt(t['point_seconds_sum'], 3)} s summed over the points in their workers, "
        f"{_fmt(t['point_cpu_seconds_sum'], 3)} CPU s (serial-equivalent ratio "
        f"{_fmt(t['serial_equivalent_ratio'], 3)}: summed point time / wall)."
    )
    return ("Beyond the paper: how the studies ran", text, [], [])


def _envelope_section(results: dict[str, Any]) -> Section:
    """The design's walking envelope (reduced settings): where it walks, and the request's verdict."""
    env = results["envelope"]
    title = "Beyond the paper: where the design walks (walking envelope, reduced settings)"
    row = env.get("row")
    if row is None:
        return (title, f"No envelope: {env.get('error')}", [], [])
    text = (
        f"{row['certified_points']} certified points (masses free, the reduced settings of "
        "`biped_pin.studies.envelope_summary.REDUCED_ENVELOPE`: a coarser grid than `biped-pin envelope`, so a "
        "narrow band can fall between its cells; the main job's certified optimum is a cell of the request's "
        f"row); speeds {_fmt(row['slowest'])}-{_fmt(row['fastest'])} m/s, area "
        f"{_fmt(row['area'])} m/s in (step length, step rate), best mechanical cost of transport "
        f"{_fmt(row['best_cost_of_transport'])} at {_fmt(row['best_step_length'])} m and "
        f"{_fmt(row['best_step_rate'])} steps/s; the request ({row['request']}): {row['verdict'] or '-'}"
    )
    if row["verdict"] != "inside" and results.get("verdict") == "stable":
        text += " (the main job's own gait above is certified at the request, yet not inside: see its row below)"
    text += f". {_fmt(row['seconds'])} s."
    rows = []
    for b in env["bands"]:
        lo, hi, length = b["slow_rate"], b["fast_rate"], b["step_length"]
        finite = lo is not None and hi is not None and math.isfinite(lo) and math.isfinite(hi)
        rates = "none" if not finite else _fmt(lo) if lo == hi else f"{_fmt(lo)}-{_fmt(hi)}"
        speeds = "-" if not finite else _fmt(length * lo) if lo == hi else f"{_fmt(length * lo)}-{_fmt(length * hi)}"
        rows.append([_fmt(length), rates, speeds, b["slow_limit"], b["fast_limit"]])
    return (
        title,
        text,
        ["step [m]", "step rates [1/s]", "speeds [m/s]", "slow end: beyond it", "fast end: beyond it"],
        rows,
    )


def _certificate_text(results: dict[str, Any]) -> str:
    eig = results.get("full_order_eigenvalues") or []
    eig_text = ", ".join(f"{a:.4g}{b:+.3g}i" if b else f"{a:.4g}" for a, b in eig) or "none"
    return (
        f"Restricted map: delta_zero^2 = {_fmt(results['delta_zero_sq'])}, zeta_2* = {_fmt(results['zeta2_star'])}, "
        f"V_zero(theta-) = {_fmt(results['v_zero_minus'])}; the zero-dynamics surface is not impact-invariant "
        f"(defect {_fmt(results['impact_invariance_defect'])}), so the full-order map decides: fixed point residual "
        f"{_fmt(results.get('fixed_point_residual'))}, eigenvalues {eig_text}; verdict: "
        f"**{results['verdict']}**."
    )


def _sections(results: dict[str, Any]) -> list[Section]:
    """(title, text, table header, rows) of the report, shared by Markdown and HTML."""
    syn = results["synthesis_check"]
    variables = [
        ["femur mass m_m [kg]", _fmt(results["femur_mass_kg"])],
        ["tibia mass m_9 [kg]", _fmt(results["tibia_mass_kg"])],
        ["h_d crank progress", ", ".join(_fmt(v) for v in results["crank_progress"])],
        ["theta_dot^- [rad/s]", _fmt(results["theta_dot_minus_rad_s"])],
    ]
    synthesis_text = (
        f"The design's own linkage against {syn['target']} with its best crank phase and body pitch: femur "
        f"{_fmt(syn['femur_rms_deg'])} deg RMS ({_fmt(syn['femur_max_deg'])} max), tibia {_fmt(syn['tibia_rms_deg'])} "
        "deg RMS (" + _fmt(syn["tibia_max_deg"]) + " max)."
    )
    sections: list[Section] = [
        (
            "Ours vs the paper",
            "Every number of ours is computed by this run; the paper's are references.",
            ["quantity", "unit", "paper", "biped_pin", "why they differ"],
            _comparison_rows(results),
        ),
        (
            "Constraint checks",
            "The optimised gait on the full-order closed loop (Pinocchio impacts).",
            ["check", "result"],
            _checks(results),
        ),
        ("Stability certificate", _certificate_text(results), [], []),
        (
            "Optimised variables",
            f"Cost: integral of u^4 over a step = {_fmt(results['cost_int_u4'])} N^4 m^4 s.",
            ["variable", "value"],
            variables,
        ),
        ("Synthesis check", synthesis_text, [], []),
    ]
    if "speed_band" in results:
        sections += [_band_section(results), _motor_section(results), _map_section(results), _timing_section(results)]
    if "robustness" in results:
        from biped_pin.app.report_robustness import robustness_section

        sections.append(robustness_section(results))
    if "envelope" in results:
        sections.append(_envelope_section(results))
    return sections


def study_blocks(results: dict[str, Any]) -> dict[str, str]:
    """The studies' and the robustness section's Markdown (text and table, no timings), by block name.

    ``scripts/results_table.py`` writes these into the docs (the docs' numbers are never typed by hand).
    Empty when the run had no studies.
    """
    if "speed_band" not in results:
        return {}
    blocks = {}
    for name, (_, text, header, rows) in (
        ("speed-band", _band_section(results)),
        ("motor", _motor_section(results)),
        ("mass-map", _map_section(results)),
    ):
        blocks[name] = f"{text}\n\n{_md_table(header, rows)}"
    if "robustness" in results:
        from biped_pin.app.report_robustness import robustness_section

        _, _, header, rows = robustness_section(results)
        blocks["robustness"] = _md_table(header, rows)
    return blocks


FIGURES = [
    ("fig3_synthesis.png", "Fig. 3: the design's linkage vs the target gait"),
    ("fig4_joint_angles.png", "Fig. 4: joint angles and velocities"),
    ("fig5_torque_power.png", "Fig. 5: actuator torque and power"),
    ("fig6_grf.png", "Fig. 6: ground reaction and friction ratio"),
]


def _figures(results: dict[str, Any]) -> list[tuple[str, str]]:
    from biped_pin.app.report_robustness import ROBUSTNESS_FIGURES

    robust = results.get("robustness") or {}
    labels = ("nominal", "robust")
    basins = [f for f, k in zip(ROBUSTNESS_FIGURES, labels, strict=True) if (robust.get(k) or {}).get("certificate")]
    return FIGURES + (list(STUDY_FIGURES) if "speed_band" in results else []) + basins


def report_markdown(results: dict[str, Any]) -> str:
    """report.md text (figures referenced by file name)."""
    parts = [f"# biped_pin report: {results['design']}", ""]
    for title, text, header, rows in _sections(results):
        parts += [f"## {title}", "", text, ""]
        if header:
            parts += [_md_table(header, rows), ""]
    parts += ["## Figures", ""]
    parts += [f"![{caption}]({name})" for name, caption in _figures(results)]
    return "\n".join(parts) + "\n"


def report_html(results: dict[str, Any], figure_dir: Path) -> str:
    """Self-contained report.html: the same content, figures embedded as base64 PNG."""
    esc = html.escape
    body = [f"<h1>biped_pin report: {esc(str(results['design']))}</h1>"]
    for title, text, header, rows in _sections(results):
        body.append(f"<h2>{esc(title)}</h2><p>{esc(text).replace('**', '')}</p>")
        if header:
            body.append("<table><tr>" + "".join(f"<th>{esc(h)}</th>" for h in header) + "</tr>")
            body += ["<tr>" + "".join(f"<td>{esc(c)}</td>" for c in row) + "</tr>" for row in rows]
            body.append("</table>")
    body.append("<h2>Figures</h2>")
    for name, caption in _figures(results):
        path = Path(figure_dir) / name
        if path.is_file():
            data = base64.b64encode(path.read_bytes()).decode("ascii")
            body.append(
                f'<figure><img alt="{esc(caption)}" src="data:image/png;base64,{data}">'
                f"<figcaption>{esc(caption)}</figcaption></figure>"
            )
    style = (
        "body{font-family:sans-serif;max-width:1100px;margin:2em auto}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:4px 8px;font-size:90%}img{max-width:100%}"
    )
    return (
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>biped_pin report</title>"
        f"<style>{style}</style></head><body>" + "\n".join(body) + "</body></html>\n"
    )
