"""One envelope in a table row: its area, speed range, best cost of transport, and a request's verdict.

:func:`summarize` reduces a :class:`~biped_pin.optimization.envelope.Envelope` to the figures the
population and reading tables show (:mod:`biped_pin.app.population_envelope`,
:mod:`biped_pin.studies.reading_envelopes`):

* the **area** in (step length [m], step rate [1/s]) -- so in m/s -- of the certified region: each
  searched step length holds its certified step rates' span (fast end - slow end), over a strip
  reaching half way to its neighbouring rows (half a spacing beyond the first and last);
* the **speed range**: the slowest and fastest certified walking rate;
* the **best** certified point: the lowest mechanical cost of transport;
* a **request's verdict** (:func:`request_verdict`): inside the envelope, or what keeps it out --
  the limit of the row's failing point nearest it (the row nearest the request's step length).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from biped_pin.errors import BipedPinError
from biped_pin.optimization.envelope import Envelope, EnvelopePoint, EnvelopeSettings, walking_envelope
from biped_pin.optimization.global_search import SearchSpace
from biped_pin.optimization.problem import GaitProblem


@dataclass(frozen=True)
class EnvelopeSummary:
    """An envelope's table figures (SI; NaN where nothing is certified).

    Attributes:
        certified_points: Certified cells and bisection points.
        area: Certified area in (step length, step rate) [m/s] (see the module docstring).
        slowest, fastest: Certified walking rates [m/s].
        best: The certified point of the lowest mechanical cost of transport (None when none).
        rows: Step lengths searched.
        periodic_gaits: Periodic gaits of the global search (0: its whole coverage found none).
        cubic_fraction: Fraction of the monotone cubic grid the search evaluated [-].
        wall_time: Of the envelope [s].
    """

    certified_points: int
    area: float
    slowest: float
    fastest: float
    best: EnvelopePoint | None
    rows: int
    periodic_gaits: int
    cubic_fraction: float
    wall_time: float

    @property
    def best_cost_of_transport(self) -> float:
        """The best point's mechanical cost of transport [-] (NaN when none)."""
        return self.best.cost_of_transport if self.best is not None else math.nan


def envelope_area(envelope: Envelope) -> float:
    """The certified area in (step length [m], step rate [1/s]) [m/s]: each row's certified span over
    its strip (half way to each neighbouring row; half a spacing beyond the first and last)."""
    rows = np.array(sorted({p.step_length for p in envelope.points}))
    if rows.size == 0:
        return 0.0
    spacing = float(np.diff(rows).mean()) if rows.size > 1 else 0.0
    edges = np.concatenate(([rows[0] - 0.5 * spacing], 0.5 * (rows[1:] + rows[:-1]), [rows[-1] + 0.5 * spacing]))
    area = 0.0
    for k, length in enumerate(rows):
        band = envelope.band(float(length))
        if band is not None:
            area += (band[1] - band[0]) * float(edges[k + 1] - edges[k])
    return area


def summarize(envelope: Envelope) -> EnvelopeSummary:
    """The table figures of ``envelope``."""
    certified = envelope.certified
    speeds = [p.walking_rate for p in certified]
    costs = [p for p in certified if math.isfinite(p.cost_of_transport)]
    best = min(costs, key=lambda p: p.cost_of_transport) if costs else (certified[0] if certified else None)
    return EnvelopeSummary(
        certified_points=len(certified),
        area=envelope_area(envelope),
        slowest=min(speeds, default=math.nan),
        fastest=max(speeds, default=math.nan),
        best=best,
        rows=len({p.step_length for p in envelope.points}),
        periodic_gaits=len(envelope.search.gaits),
        cubic_fraction=envelope.search.coverage.cubic_fraction,
        wall_time=envelope.wall_time,
    )


def request_verdict(envelope: Envelope, walking_rate: float, steps_per_s: float) -> str:
    """``"inside"`` when the envelope contains the request, else what keeps it out: the limit of the
    failing point nearest it in step rate on the row nearest its step length (a boundary's "beyond
    it" limit when the request lies past the row's certified band), with the row's step length."""
    if envelope.contains(walking_rate, steps_per_s):
        return "inside"
    length = walking_rate / steps_per_s
    row = min({p.step_length for p in envelope.points}, key=lambda v: abs(v - length))
    on_row = [p for p in envelope.points if p.step_length == row]
    band = envelope.band(row)
    if band is not None and not band[0] <= steps_per_s <= band[1]:
        side = "slow" if steps_per_s < band[0] else "fast"
        ends = [p for p in on_row if p.kind == "boundary" and p.side == side]
        if ends:
            return f"{ends[0].limit} (beyond the {side} end {ends[0].step_rate:.3g} steps/s of the {row:.3f} m row)"
    failing = [p for p in on_row if not p.certified and p.kind == "cell"]
    if not failing:
        return f"no point of the {row:.3f} m row"
    finite = [p for p in failing if math.isfinite(p.step_rate)]
    nearest = min(finite, key=lambda p: abs(math.log(p.step_rate / steps_per_s))) if finite else failing[0]
    return f"{nearest.limit} (at the {row:.3f} m row)"


@dataclass(frozen=True)
class EnvelopeRow:
    """One design's envelope as a table row (SI; NaN where nothing is certified; plain values only, so
    a record of rows is JSON).

    Attributes:
        name: The design's name.
        provenance: Where it comes from (or what the reading says).
        request: The request marked (the row's verdict is about it).
        status: ``"certified"`` (some request of the envelope), ``"no certified gait"`` (periodic gaits
            found, none certified), ``"no periodic gait"`` (the search's whole coverage found none),
            ``"no level step"`` or ``"not buildable"``.
        diagnosis: Why nothing is certified ("" when something is).
        verdict: :func:`request_verdict` of the request ("" without an envelope).
        certified_points, area, slowest, fastest, periodic_gaits, cubic_fraction: See :class:`EnvelopeSummary`.
        best_cost_of_transport, best_step_length, best_step_rate, best_spectral_radius: The best point's.
        seconds: Wall time of the envelope [s].
    """

    name: str
    provenance: str
    request: str
    status: str
    diagnosis: str = ""
    verdict: str = ""
    certified_points: int = 0
    area: float = math.nan
    slowest: float = math.nan
    fastest: float = math.nan
    periodic_gaits: int = 0
    cubic_fraction: float = math.nan
    best_cost_of_transport: float = math.nan
    best_step_length: float = math.nan
    best_step_rate: float = math.nan
    best_spectral_radius: float = math.nan
    seconds: float = math.nan


def _most_common_limit(envelope: Envelope, length: float | None = None) -> str:
    """The limit most failing cells hit (on the row ``length`` when given)."""
    limits = [
        p.limit
        for p in envelope.points
        if not p.certified and p.kind == "cell" and p.limit and (length is None or p.step_length == length)
    ]
    return max(sorted(set(limits)), key=limits.count) if limits else "no point solved"


def envelope_row(name: str, provenance: str, envelope: Envelope) -> EnvelopeRow:
    """``envelope`` as a row; its problem's request is the one marked."""
    s = summarize(envelope)
    problem = envelope.problem
    request = f"{problem.walking_rate:.4g} m/s at {problem.steps_per_s:.4g} steps/s"
    if s.certified_points:
        status, diagnosis = "certified", ""
    elif s.periodic_gaits == 0:
        status = "no periodic gait"
        diagnosis = (
            f"the family's full coverage found no periodic gait ({s.cubic_fraction:.0%} of the monotone cubic "
            f"grid and {envelope.search.coverage.higher_samples} higher-degree samples at {s.rows} step lengths)"
        )
    else:
        status = "no certified gait"
        diagnosis = f"{s.periodic_gaits} periodic family gaits, none certified; mostly {_most_common_limit(envelope)}"
    best = s.best
    return EnvelopeRow(
        name, provenance, request, status, diagnosis,
        request_verdict(envelope, problem.walking_rate, problem.steps_per_s),
        s.certified_points, s.area, s.slowest, s.fastest, s.periodic_gaits, s.cubic_fraction,
        s.best_cost_of_transport,
        best.step_length if best else math.nan, best.step_rate if best else math.nan,
        best.spectral_radius if best else math.nan, s.wall_time,
    )  # fmt: skip


#: Reduced envelope settings (the population's, the main job's section): a 13 x 13 cubic grid (the whole
#: monotone set at covering radius ~0.08), 8 samples per higher degree, 3 x 3 masses, 3 step lengths from
#: 0.8 of the reach (and the request's), 3 step rates a row, one bisection per end, 8 SLSQP iterations,
#: both controller settings, in the calling process.
REDUCED_ENVELOPE = EnvelopeSettings(
    search=SearchSpace(
        cubic_points=13, samples_per_degree=8, mass_points=3, step_lengths=3, shortest_step=0.8, samples=151
    ),
    rate_cells=3,
    bisections=1,
    max_iter=8,
    tries=4,
    workers=0,
)


@dataclass(frozen=True)
class RowBand:
    """One step length of an envelope (SI; NaN rates when none is certified).

    Attributes:
        step_length: [m].
        slow_rate, fast_rate: The certified step rates' ends [1/s].
        slow_limit, fast_limit: What fails beyond each end (the row's most common limit when none is certified).
    """

    step_length: float
    slow_rate: float
    fast_rate: float
    slow_limit: str
    fast_limit: str


def row_bands(envelope: Envelope) -> tuple[RowBand, ...]:
    """Each step length's certified step rates and what limits each end."""
    out = []
    for length in sorted({p.step_length for p in envelope.points}):
        band = envelope.band(length)
        if band is None:
            common = _most_common_limit(envelope, length)
            out.append(RowBand(length, math.nan, math.nan, common, common))
            continue
        ends = {p.side: p.limit for p in envelope.boundary if p.step_length == length and p.side in ("slow", "fast")}
        out.append(RowBand(length, band[0], band[1], ends.get("slow", "-"), ends.get("fast", "-")))
    return tuple(out)


@dataclass(frozen=True)
class EnvelopeReport:
    """A design's envelope for a report: its row and its step lengths' bands, or why it could not be traced.

    Attributes:
        row: The envelope's row (None when it could not be traced).
        bands: Its step lengths (:func:`row_bands`).
        error: Why there is no envelope (None otherwise).
    """

    row: EnvelopeRow | None
    bands: tuple[RowBand, ...]
    error: str | None

    def as_dict(self) -> dict[str, Any]:
        """JSON-able (SI units in the key names of the row; NaN as given)."""
        return {
            "row": asdict(self.row) if self.row is not None else None,
            "bands": [asdict(b) for b in self.bands],
            "error": self.error,
        }


def envelope_report(
    name: str,
    problem: GaitProblem,
    settings: EnvelopeSettings = REDUCED_ENVELOPE,
    anchors: tuple[EnvelopePoint, ...] = (),
) -> EnvelopeReport:
    """``problem``'s envelope (its request marked; ``anchors``: gaits certified elsewhere, see
    :func:`~biped_pin.optimization.envelope.walking_envelope`) as a report section's figures; never
    raises for the design."""
    try:
        envelope = walking_envelope(problem, settings, anchors)
    except BipedPinError as e:
        return EnvelopeReport(None, (), str(e))
    return EnvelopeReport(envelope_row(name, "", envelope), row_bands(envelope), None)
