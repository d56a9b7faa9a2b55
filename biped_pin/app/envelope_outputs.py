"""A walking envelope's files: its table (the sweep table's format, read back by :func:`envelope_from_csv`) and
its figure."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from biped_pin.app.figures import _new_figure, _save
from biped_pin.errors import EnvelopeError
from biped_pin.optimization.envelope import Envelope, EnvelopePoint
from biped_pin.optimization.global_search import Coverage, GlobalSearch
from biped_pin.optimization.problem import GaitPoint, GaitProblem
from biped_pin.studies.table import csv_text, empty_outcome

#: The table's parameter columns (before the sweep table's outcome columns).
PARAMETERS: tuple[str, ...] = (
    "step_length_m",
    "steps_per_s",
    "kind",
    "side",
    "limit",
    "beyond_steps_per_s",
    "kp",
    "kd",
)

#: Files ``biped-pin envelope --out DIR`` writes, with their kinds.
ENVELOPE_FILES: tuple[tuple[str, str], ...] = (("envelope.csv", "sweep"), ("envelope.png", "figure"))


def _status(p: EnvelopePoint) -> str:
    if p.certified:
        return "stable"
    return "unstable" if p.limit == "instability" else "infeasible"


def envelope_rows(envelope: Envelope) -> list[dict[str, Any]]:
    """One row per point: the request, what limits it, the cost of transport, the gait (SI)."""
    rows = []
    for k, p in enumerate(envelope.points):
        row = empty_outcome(_status(p), p.limit)
        row.update(
            point=k, step_length_m=p.step_length, steps_per_s=p.step_rate, kind=p.kind, side=p.side,
            limit=p.limit, beyond_steps_per_s=p.beyond_rate, cost_of_transport_mech=p.cost_of_transport,
            cost_of_transport_elec=p.electrical_cost_of_transport, kp=p.kp,
            kd=p.kd, feasible=p.certified, stable=p.certified, spectral_radius=p.spectral_radius,
            cost_int_u4=p.cost, walking_rate_mps=p.walking_rate, step_time_s=1.0 / p.step_rate,
        )  # fmt: skip
        if p.point is not None:
            row.update(
                femur_mass_kg=p.point.femur_mass,
                tibia_mass_kg=p.point.tibia_mass,
                solution=json.dumps([*p.point.crank_progress, p.point.theta_dot_minus]),
            )
        rows.append(row)
    return rows


def envelope_csv(envelope: Envelope, name: str) -> str:
    """The stamped CSV of :func:`envelope_rows` (read with ``pandas.read_csv(path, comment="#")``)."""
    return csv_text(envelope_rows(envelope), PARAMETERS, f"envelope {name}")


def plot_envelope(envelope: Envelope, path: str | Path, *, title: str = "", dpi: int = 150) -> Path:
    """The envelope over (walking rate, step rate): certified points coloured by the cost of
    transport, failing ones as crosses, the boundary with its limits, the problem's request marked."""
    fig = _new_figure(7.0, 5.0)
    ax = fig.add_subplot(1, 1, 1)
    good = [p for p in envelope.certified if math.isfinite(p.cost_of_transport)]
    bad = [p for p in envelope.points if not p.certified and math.isfinite(p.step_rate)]
    if good:
        cot = np.array([p.cost_of_transport for p in good])
        dots = ax.scatter(
            [p.walking_rate for p in good], [p.step_rate for p in good], c=cot, cmap="viridis", s=40, zorder=3
        )
        fig.colorbar(dots, ax=ax, label="mechanical cost of transport [-]")
    if bad:
        ax.plot([p.walking_rate for p in bad], [p.step_rate for p in bad], "x", color="0.55", label="no certified gait")
    for side, marker in (("slow", "v"), ("fast", "^")):
        ends = sorted((p for p in envelope.boundary if p.side == side), key=lambda p: p.step_length)
        if ends:
            ax.plot([p.walking_rate for p in ends], [p.step_rate for p in ends], marker + "-", color="k", lw=0.8,
                    mfc="none", label=f"{side} boundary")  # fmt: skip
            for p in ends:
                ax.annotate(p.limit, (p.walking_rate, p.step_rate), fontsize=6, xytext=(4, -8 if side == "slow" else 4),
                            textcoords="offset points")  # fmt: skip
    request = envelope.problem
    if good:  # the certified region and the request, with a margin (failing points far beyond are clipped)
        top = 1.5 * max(max(p.step_rate for p in good), request.steps_per_s)
        ax.set_ylim(0.0, top)
        ax.set_xlim(0.0, 1.5 * max(max(p.walking_rate for p in good), request.walking_rate))
    ax.plot([request.walking_rate], [request.steps_per_s], "r*", markersize=14, label="request", zorder=4)
    lengths = sorted({p.step_length for p in envelope.points})
    low, high = ax.get_xlim()
    v = np.array([float(low), float(high)])
    for length in (lengths[0], lengths[-1]):
        ax.plot(v, v / length, ":", color="0.7", lw=0.8)
    ax.set_xlabel("walking rate [m/s]")
    ax.set_ylabel("step rate [steps/s]")
    head = f"{title}\n" if title else ""
    ax.set_title(f"{head}walking envelope: {len(envelope.certified)} certified points, step "
                 f"{lengths[0]:.3g}-{lengths[-1]:.3g} m (dotted)", fontsize=9)  # fmt: skip
    ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    return _save(fig, path, dpi)


def _number(text: str) -> float:
    return float(text) if text not in ("", None) else math.nan


def envelope_from_csv(path: str | Path, problem: GaitProblem) -> Envelope:
    """The envelope of a table written by ``biped-pin envelope`` (its points and gaits; no search).

    Raises:
        EnvelopeError: the file is missing or is not an envelope table.
    """
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except OSError as e:
        raise EnvelopeError(f"{path}: cannot read the envelope table ({e.strerror}); give envelope.csv") from e
    rows = list(csv.DictReader(line for line in lines if not line.startswith("#")))
    if not rows or not set(PARAMETERS) <= set(rows[0]):
        raise EnvelopeError(f"{path}: not an envelope table (write one with biped-pin envelope --out DIR)")
    points = []
    for r in rows:
        gait = None
        if r["solution"]:
            *progress, theta_dot = json.loads(r["solution"])
            gait = GaitPoint(float(r["femur_mass_kg"]), float(r["tibia_mass_kg"]), tuple(progress), theta_dot)
        points.append(
            EnvelopePoint(
                _number(r["step_length_m"]),
                _number(r["steps_per_s"]),
                r["status"] == "stable",
                r["limit"],
                kind=r["kind"],
                side=r["side"],
                beyond_rate=_number(r["beyond_steps_per_s"]),
                cost=_number(r["cost_int_u4"]),
                # (tables written before the sweep rows had their cost-of-transport columns: "cost_of_transport")
                cost_of_transport=_number(r.get("cost_of_transport_mech") or r.get("cost_of_transport", "")),
                electrical_cost_of_transport=_number(r.get("cost_of_transport_elec", "")),
                spectral_radius=_number(r["spectral_radius"]),
                point=gait,
                kp=_number(r["kp"]),
                kd=_number(r["kd"]),
            )  # fmt: skip
        )
    lengths = tuple(sorted({p.step_length for p in points}))
    search = GlobalSearch(lengths, math.nan, (), Coverage(0, 0, math.nan, 0, 0, 0.0))
    return Envelope(problem, search, tuple(points), 0.0)
