r"""The walking envelope of a design: where in (step length, step rate) a certified gait exists.

The global search (:mod:`~biped_pin.optimization.global_search`) gives, at each step length of its
grid, the step rates of the design's periodic zero-dynamics gaits. Each row of the envelope takes
``rate_cells`` step rates across that range (log-spaced) and, at each, solves eq. (18) at the
request (L f, f) from the family's best member (:func:`~biped_pin.optimization.discovery.family_start`)
or its certified neighbour, with each controller setting in turn; a solved gait is certified on the
full-order map (:func:`~biped_pin.optimization.verify.verify`: stable). Along the row the ends of the
certified cells are refined by bisection (geometric midpoints) against their failing neighbours;
each boundary point keeps what fails just beyond it
(:data:`~biped_pin.optimization.envelope_cells.LIMITS`): ``reach``, ``step time``
(the family has no slower or faster periodic gait), ``friction``, ``normal force``,
``torque/power``, ``clearance``, ``instability`` (the solved gait is unstable), ``no full-order
step`` (the step cannot be simulated) or ``no periodic gait`` (the row's family is empty).
Rows run side by side on processes.

Each certified point carries its cost J = int u^4 dt and its mechanical cost of transport

.. math:: c_{mt} = \frac{\int_0^T |u\,\dot q_i|\,dt}{M g L},

on the full-order orbit (one motor: its shaft power is u dq_i).
"""

from __future__ import annotations

import math
import multiprocessing
import time
from dataclasses import dataclass, replace

import numpy as np

from biped_pin._checks import door
from biped_pin.errors import EnvelopeError
from biped_pin.optimization.envelope_cells import EnvelopePoint, EnvelopeSettings, envelope_row
from biped_pin.optimization.global_search import FamilyGait, GlobalSearch, search_family
from biped_pin.optimization.problem import GaitPoint, GaitProblem
from biped_pin.optimization.start import fit_progress
from biped_pin.walking.rollout import thread_count

__all__ = ["Envelope", "EnvelopePoint", "EnvelopeSettings", "walking_envelope"]


def _row_job(
    args: tuple[GaitProblem, float, tuple[FamilyGait, ...], EnvelopeSettings, tuple[EnvelopePoint, ...]],
) -> tuple[EnvelopePoint, ...]:
    return envelope_row(*args)


def _checked_anchors(anchors: tuple[EnvelopePoint, ...], lengths: list[float]) -> tuple[EnvelopePoint, ...]:
    for a in anchors:
        if not isinstance(a, EnvelopePoint) or not a.certified or a.point is None:
            raise EnvelopeError(f"anchors: need certified EnvelopePoints with their gait (certified_point), got {a!r}")
        if not any(math.isclose(a.step_length, v, rel_tol=1e-9) for v in lengths):
            raise EnvelopeError(
                f"anchors: the step length {a.step_length:.6g} m is not a row of the envelope (rows "
                f"{', '.join(f'{v:.4g}' for v in lengths)} m; the problem's own step length is one)"
            )
    return tuple(anchors)


def _edge_points(points: list[EnvelopePoint], search: GlobalSearch) -> list[EnvelopePoint]:
    """The long and short boundaries: the certified points of the longest and shortest certified rows."""
    rows = sorted({p.step_length for p in points if p.certified})
    if not rows:
        return []
    out = []
    for side, length in (("long", rows[-1]), ("short", rows[0])):
        at_reach = side == "long" and length >= 0.98 * search.reach
        limit = "reach" if at_reach else "search bound"
        out += [
            replace(p, kind="boundary", side=side, limit=limit)
            for p in points
            if p.certified and p.step_length == length and p.kind == "cell"
        ]
    return out


@door(problem=GaitProblem, settings=(EnvelopeSettings, None), anchors=tuple)
def walking_envelope(
    problem: GaitProblem, settings: EnvelopeSettings | None = None, anchors: tuple[EnvelopePoint, ...] = ()
) -> Envelope:
    """The region of (step length, step rate) where ``problem``'s design has a certified gait.

    ``problem`` gives the design, the masses (fixed, or free in its bounds), the limits (mu,
    power, clearance, ...) and the degree of h_d; its own request is marked, not imposed.
    ``anchors``: gaits of this problem certified elsewhere
    (:func:`~biped_pin.optimization.envelope_cells.certified_point`, e.g. the main job's optimum at
    the request), each a certified cell of its row and the start of its failed neighbours.

    A design that does not assemble cannot be made (:class:`~biped_pin.mechanism.design.BipedDesign`
    checks its loops; a design file that does not is refused by its loader, in one line).

    Raises:
        EnvelopeError: ``settings.step_range`` holds no step length of the search's grid (before
            any work), or an anchor is not certified or not on a row (before any row is traced).
    """
    settings = settings or EnvelopeSettings()
    start = time.perf_counter()
    search = search_family(problem, settings.search, settings.step_range)
    lengths = list(search.step_lengths)
    anchors = _checked_anchors(anchors, lengths)

    def on_row(length: float) -> tuple[EnvelopePoint, ...]:
        return tuple(a for a in anchors if math.isclose(a.step_length, length, rel_tol=1e-9))

    # longest steps first: their rows certify most, so they take longest (two processes stay busy)
    jobs = [(problem, length, search.at(length), settings, on_row(length)) for length in sorted(lengths, reverse=True)]
    workers = min(len(jobs), thread_count(None) if settings.workers is None else settings.workers)
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            rows = list(pool.map(_row_job, jobs))
    else:
        rows = [_row_job(job) for job in jobs]
    points = sorted((p for row in rows for p in row), key=lambda p: p.step_length)
    points += _edge_points(points, search)
    return Envelope(problem, search, tuple(points), time.perf_counter() - start)


@dataclass(frozen=True)
class Envelope:
    """The walking envelope of a design (see :func:`walking_envelope`).

    Attributes:
        problem: The problem it was traced for (its request is the one marked).
        search: The global search it came from.
        points: Cells, bisection points and boundary points.
        wall_time: [s].
    """

    problem: GaitProblem
    search: GlobalSearch
    points: tuple[EnvelopePoint, ...]
    wall_time: float

    @property
    def boundary(self) -> tuple[EnvelopePoint, ...]:
        """The boundary points, each with what fails beyond it."""
        return tuple(p for p in self.points if p.kind == "boundary")

    @property
    def certified(self) -> tuple[EnvelopePoint, ...]:
        """The certified cells and bisection points (no boundary copies)."""
        return tuple(p for p in self.points if p.certified and p.kind == "cell")

    def band(self, step_length: float) -> tuple[float, float] | None:
        """The certified step rates (low, high) [1/s] of the row nearest ``step_length``, or None."""
        rows = sorted({p.step_length for p in self.points})
        row = min(rows, key=lambda v: abs(v - step_length))
        rates = [p.step_rate for p in self.certified if p.step_length == row]
        return (min(rates), max(rates)) if rates else None

    def contains(self, walking_rate: float, steps_per_s: float) -> bool:
        """The request lies between two certified points of one row, with no failing point between
        them, on a row within the grid's spacing of its step length."""
        length = walking_rate / steps_per_s
        rows = sorted({p.step_length for p in self.points})
        row = min(rows, key=lambda v: abs(v - length))
        spacing = max(np.diff(rows).max(initial=0.0), 1e-3)
        if abs(row - length) > 0.5 * spacing:
            return False
        cells = (p for p in self.points if p.step_length == row and p.kind == "cell")
        on_row = sorted(cells, key=lambda p: p.step_rate)
        for a, b in zip(on_row, on_row[1:], strict=False):
            if a.certified and b.certified and a.step_rate <= steps_per_s <= b.step_rate:
                return True
        return any(p.certified and math.isclose(p.step_rate, steps_per_s, rel_tol=1e-3) for p in on_row)

    def nearest(self, walking_rate: float, steps_per_s: float) -> EnvelopePoint | None:
        """The boundary point nearest a request, in log step length and log step rate (None when empty)."""
        length = walking_rate / steps_per_s

        def distance(p: EnvelopePoint) -> float:
            return math.hypot(math.log(p.step_length / length), math.log(p.step_rate / steps_per_s))

        candidates = self.boundary or self.certified
        return min(candidates, key=distance, default=None)

    def nearest_certified(self, walking_rate: float, steps_per_s: float) -> EnvelopePoint | None:
        """The certified point nearest a request, in log step length and log step rate (None when none)."""
        length = walking_rate / steps_per_s
        return min(
            self.certified,
            key=lambda p: math.hypot(math.log(p.step_length / length), math.log(p.step_rate / steps_per_s)),
            default=None,
        )

    def start_for(self, problem: GaitProblem) -> GaitPoint | None:
        """The gait of the certified point nearest ``problem``'s request, as its start (None when empty)."""
        best = self.nearest_certified(problem.walking_rate, problem.steps_per_s)
        if best is None or best.point is None:
            return None
        g = best.point
        masses = problem.fixed_masses or (
            float(np.clip(g.femur_mass, *problem.femur_mass_bounds)),
            float(np.clip(g.tibia_mass, *problem.tibia_mass_bounds)),
        )
        progress = fit_progress(g.crank_progress, problem.degree, problem.min_progress_gap)
        return GaitPoint(*masses, progress, float(np.clip(g.theta_dot_minus, *problem.theta_dot_bounds)))
