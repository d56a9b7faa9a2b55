"""Figures of the main job's studies (speed band, motor, mass map), from results.json's sections.

Same conventions as :mod:`biped_pin.app.figures`: matplotlib's object-oriented API on the Agg
canvas, imported inside the functions; PNGs stamped and written atomically.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from biped_pin.app.figures import _new_figure, _save

#: Marker colour per row status.
_COLOURS = {"stable": "C2", "unstable": "C1", "infeasible": "C3"}

#: (file name, caption) of the studies' figures (the report embeds them).
STUDY_FIGURES = (
    ("fig_speed_band.png", "Stable speed band: every evaluated rate by status, the ends found by bisection"),
    ("fig_motor.png", "Motor study: the gait re-optimised with a rotor inertia and motor mass"),
    ("fig_mass_map.png", "Femur x tibia mass map at the design speed (masses fixed, h_d re-optimised)"),
)


def _colour(row: dict[str, Any]) -> str:
    return _COLOURS.get(str(row.get("status")), "0.4")


def plot_speed_band(band: dict[str, Any], path: str | Path, *, dpi: int = 120) -> Path:
    """Each evaluated rate of both bands (one row each), coloured by status; the bands shaded."""
    fig = _new_figure(7.0, 3.2)
    ax = fig.add_subplot(1, 1, 1)
    labels = []
    for y, key in enumerate(("masses_fixed", "masses_optimised")):
        data = band.get(key) or {}
        labels.append(key.replace("_", " "))
        for row in data.get("points", []):
            ax.plot(row["walking_rate"], y, "o", color=_colour(row), markersize=6)
        lower, upper = data.get("lower"), data.get("upper")
        if lower and upper:
            ax.plot([lower["rate_mps"], upper["rate_mps"]], [y, y], "-", color="C2", linewidth=6, alpha=0.3)
            for end in (lower, upper):
                ax.annotate(
                    f"{end['rate_mps']:.3f}\n{end['limit'].split(' (')[0]}",
                    (end["rate_mps"], y),
                    textcoords="offset points",
                    xytext=(0, 9),
                    ha="center",
                    fontsize=7,
                )
    ax.set_yticks([0, 1], labels)
    ax.set_ylim(-0.6, 1.9)
    ax.set_xlabel("walking rate [m/s] (step length fixed)")
    ax.set_title("stable band (green), failing rates: unstable (orange), infeasible (red)", fontsize=9)
    return _save(fig, path, dpi)


def plot_motor_study(rows: list[dict[str, Any]], path: str | Path, *, dpi: int = 120) -> Path:
    """Peak torque, peak power and cost ratio of the re-optimised gait against the rotor inertia."""
    fig = _new_figure(7.0, 3.2)
    axes = [fig.add_subplot(1, 3, k + 1) for k in range(3)]
    names = [f"J={r['rotor_inertia']:g}\nm={r['motor_mass']:g}" for r in rows]
    for ax, key, title in zip(
        axes,
        ("peak_torque_Nm", "peak_power_W", "cost_vs_bare"),
        ("peak torque [N m]", "peak power [W]", "cost / motor-free"),
        strict=True,
    ):
        values = [r.get(key) if r.get(key) is not None else 0.0 for r in rows]
        ax.bar(range(len(rows)), values, color=[_colour(r) for r in rows])
        ax.set_xticks(range(len(rows)), names, fontsize=7)
        ax.set_title(title, fontsize=9)
    return _save(fig, path, dpi)


def plot_mass_map(mass_map: dict[str, Any], path: str | Path, *, dpi: int = 120) -> Path:
    """The femur x tibia points on log axes, coloured by status, labelled with what limits them."""
    fig = _new_figure(7.0, 5.0)
    ax = fig.add_subplot(1, 1, 1)
    markers = {"grid": "s", "paper": "*", "optimised": "D"}
    for row in mass_map.get("points", []):
        role = row.get("role", "grid")
        ax.plot(row["femur_mass"], row["tibia_mass"], markers.get(role, "o"), color=_colour(row), markersize=14)
        text = row["status"] if not row.get("limit") else row["limit"].split(" (")[0]
        if role != "grid":
            text = f"{role}: {text}"
        ax.annotate(
            text,
            (row["femur_mass"], row["tibia_mass"]),
            textcoords="offset points",
            xytext=(0, 10),
            ha="center",
            fontsize=7,
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.margins(0.15)
    for axis, grid in ((ax.xaxis, mass_map.get("femur_mass_kg", [])), (ax.yaxis, mass_map.get("tibia_mass_kg", []))):
        axis.set_ticks(grid, [f"{v:.3g}" for v in grid])
        axis.set_minor_formatter("")
    ax.set_xlabel("femur mass m_m [kg]")
    ax.set_ylabel("tibia mass m_9 [kg]")
    ax.set_title("green stable, orange unstable, red infeasible; star: paper, diamond: optimum", fontsize=9)
    return _save(fig, path, dpi)


def write_study_figures(results: dict[str, Any], folder: str | Path) -> list[Path]:
    """Writes the studies' figures of ``results`` (nothing when the studies did not run)."""
    folder = Path(folder)
    if "speed_band" not in results:
        return []
    plots: list[tuple[Any, object]] = [
        (plot_speed_band, results["speed_band"]),
        (plot_motor_study, results["motor_study"]),
        (plot_mass_map, results["mass_map"]),
    ]
    return [fn(data, folder / name) for (fn, data), (name, _) in zip(plots, STUDY_FIGURES, strict=True)]
