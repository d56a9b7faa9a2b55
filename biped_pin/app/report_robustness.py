"""The report's robustness section: the nominal and the robust gait side by side, from results.json.

Pure text from the ``robustness`` section of :meth:`biped_pin.app.main_job.MainJobResult.results`
(:mod:`biped_pin.app.main_robust`); no physics here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from biped_pin.app.report_cells import cell as _fmt
from biped_pin.app.report_cells import decade_bound

#: The basin figures of ``biped-pin reproduce`` (file, caption).
ROBUSTNESS_FIGURES = (
    ("fig_basin_nominal.png", "Basin slice of the nominal gait"),
    ("fig_basin_robust.png", "Basin slice of the robust gait"),
)


def _survival(cert: dict[str, Any] | None, kind: str) -> str:
    if cert is None:
        return "-"
    for m in cert["survival"]["margins"]:
        if m["kind"] == kind:
            beyond = "survives the range" if m["beyond"] is None else f"{_fmt(m['beyond'])}: {m['failure']}"
            return f"{_fmt(m['limit'])} ({beyond})"
    return "-"


def _gsn(cert: dict[str, Any] | None, disturbance: str) -> str:
    if cert is None:
        return "-"
    return next((_fmt(g["norm"]) for g in cert["gait_sensitivity"] if g["disturbance"] == disturbance), "-")


def _sigma(cert: dict[str, Any] | None) -> str:
    if cert is None:
        return "-"
    crossing = cert["first_passage"]["sigma_at_level"]
    value = "-" if crossing["sigma"] is None else f"~{crossing['sigma'] * 1e3:.3g} mm"
    return f"{value} ({crossing['note']})"


def _per(unit: str) -> str:
    """A sensitivity's unit in "per ...": a dimensionless one ("-") is per unit."""
    return "unit" if unit == "-" else unit


def _corners(row: dict[str, Any]) -> str:
    corners = row.get("uncertainty_corners")
    if corners is None:
        return f"not walked: {row.get('corners_error')}"
    failed = [c for c in corners["corners"] if not c["certified"]]
    worst = "; ".join(
        f"x{c['mass_factor']:g} mass, {c['first_touchdown_height_m'] * 1e3:+.3g} mm: {c['failure']}" for c in failed
    )
    radii = [c["spectral_radius"] for c in corners["corners"] if c["spectral_radius"] is not None]
    radius = f"; plant spectral radii {_fmt(min(radii), 3)}-{_fmt(max(radii), 3)}" if radii else ""
    return f"{corners['certified']} of {corners['of']}{radius}" + (f" (fails: {worst})" if worst else "")


def _rows(nominal: dict[str, Any], robust: dict[str, Any] | None) -> list[list[str]]:
    gaits = [nominal, robust or {}]

    def row(label: str, get: Callable[[dict[str, Any]], str]) -> list[str]:
        return [label] + [get(g) if g else "-" for g in gaits]

    def cert(g: dict[str, Any]) -> dict[str, Any] | None:
        return g.get("certificate")

    listed = (cert(nominal) or {"survival": {"margins": []}})["survival"]["margins"]
    kinds = [m["kind"] for m in listed]
    quantities = {m["kind"]: m["quantity"] for m in listed}
    sensitivities = (cert(nominal) or {}).get("gait_sensitivity", [])
    others = [(g["disturbance"], g["unit"]) for g in sensitivities if g["disturbance"] not in ("ground_height", "push")]
    rows = [
        row("friction limit enforced (mu - margin)", lambda g: _fmt(g["friction_limit"])),
        row("cost int u^4 [N^4 m^4 s]", lambda g: _fmt(g["cost_int_u4"])),
        row("peak torque [N m]", lambda g: _fmt(g["peak_torque_Nm"])),
        row("max |F_T/F_N| (full-order orbit)", lambda g: _fmt(g["max_friction_ratio"])),
        row("min F_N [N]", lambda g: _fmt(g["min_normal_grf_N"])),
        row("active constraints", lambda g: ", ".join(g["active_constraints"]) or "none"),
        row("verdict, spectral radius", lambda g: f"{g['verdict']}, {_fmt(g['spectral_radius'])}"),
        row(
            "Floquet multipliers: exact vs central differences",
            lambda g: "-" if (c := cert(g)) is None else decade_bound(c["floquet"]["eigenvalue_difference"]),
        ),
    ]

    def survives(kind: str) -> Callable[[dict[str, Any]], str]:
        return lambda g: _survival(cert(g), kind)

    def gsn(disturbance: str) -> Callable[[dict[str, Any]], str]:
        return lambda g: _gsn(cert(g), disturbance)

    rows += [row(f"survives: {quantities[k]}", survives(k)) for k in kinds]
    rows += [
        row("gait sensitivity norm, ground height [per m]", lambda g: _gsn(cert(g), "ground_height")),
        row("gait sensitivity norm, push [per N s]", lambda g: _gsn(cert(g), "push")),
        *(row(f"gait sensitivity norm, {name} [per {_per(unit)}]", gsn(name)) for name, unit in others),
        row("floor roughness where the MFPT drops below 1,000 steps", lambda g: _sigma(cert(g))),
        row(
            "basin slice converged",
            lambda g: "-" if (c := cert(g)) is None else f"{c['basin']['fraction_converged']:.0%}",
        ),
        row("uncertainty corners certified", _corners),
    ]
    return rows


def _pushes_text(r: dict[str, Any]) -> str:
    """The robust problem's push scenarios in words (none without a nominal certificate)."""
    pushes = r.get("push_scenarios_Ns") or []
    if not pushes:
        return "no push scenario (the nominal gait has no certificate to take them from)"
    factors = r["push_rule"]["factors_of_nominal_limit"]
    listed = " and ".join(f"{_fmt(p, 3)} N s" for p in pushes)
    return (
        f"the push scenarios {listed} at the body right after the impact ({_fmt(factors['push_forward'])} x and "
        f"{_fmt(factors['push_backward'])} x the nominal gait's own survivable forward / backward push; each "
        "pushed step must touch down without slipping, loaded, theta monotonic)"
    )


def robustness_section(results: dict[str, Any]) -> tuple[str, str, list[str], list[list[str]]]:
    """(title, text, header, rows) of the report's robustness section."""
    r = results["robustness"]
    u, s = r["uncertainty_set"], r["settings"]
    margins = ", ".join(f"{k} {_fmt(v)}" for k, v in r["margins"].items())
    same = (
        " Every margin is inactive at the nominal optimum, so the robust optimum is the nominal point itself and its "
        "figures are the nominal ones (computed once)."
        if r["robust_is_nominal"]
        else ""
    )
    missing = f" No robust gait: {r['robust_error']}." if r.get("robust") is None else ""
    heights = u["first_touchdown_height_m"]
    text = (
        f"The robust gait solves eq. (18) with the margins {margins} and {_pushes_text(r)} (SLSQP enforces them on "
        f"the nominal plant); then both gaits are walked at every corner of the uncertainty set: femur and tibia "
        f"masses x(1 +- {_fmt(u['femur_tibia_mass_error'])}) with the computed torque built from the nominal design, "
        f"mu = "
        f"{_fmt(u['mu_low'])} (the lowest of the set; a walk that holds there holds at any larger mu), first touchdown "
        f"{_fmt(heights[0] * 1e3)} / {_fmt(heights[1] * 1e3)} mm. A corner is certified when the plant's own fixed "
        "point is stable, its orbit stays inside the corner's mu and the disturbed walk of "
        f"{u['steps']} steps comes back to that orbit. The corners are a check after the optimisation, not a "
        f"constraint inside SLSQP.{same}{missing} Certificate settings (reduced for the main job): bisection "
        f"{s['candidates']} candidates x {s['rounds']} rounds (model error {s['model_candidates']} x "
        f"{s['model_rounds']}), basin "
        f"{s['basin_size']} x {s['basin_size']}, MFPT {s['mfpt_walks']} walks of {s['mfpt_steps']} steps per sigma "
        f"({', '.join(_fmt(x * 1e3) for x in s['sigmas'])} mm), walks at rtol {_fmt(s['rtol'])}. "
        f"Time: {_fmt(r['wall_time_s'], 3)} s."
    )
    return (
        "Beyond the paper: robustness, nominal vs robust gait",
        text,
        ["figure", "nominal", "robust"],
        _rows(r["nominal"], r.get("robust")),
    )
