"""The population by envelope: where each design walks, and how robust its best gait is.

Each design of :mod:`biped_pin.app.population` gets its walking envelope
(:func:`~biped_pin.optimization.envelope.walking_envelope`, masses free in the design's density
bounds, the population's request marked -- :func:`~biped_pin.app.population.fitted_request` for a
short leg) with :data:`POPULATION_ENVELOPE`, reduced settings that let 20 designs run in minutes on
two cores; it is summarised as an :class:`~biped_pin.studies.envelope_summary.EnvelopeRow`. A
design certified somewhere gets a reduced robustness certificate
(:func:`~biped_pin.stability.robustness.robustness_certificate`, :data:`POPULATION_ROBUSTNESS`) of
its best gait (the lowest mechanical cost of transport): the survivable step down and up, the
pushes, the smallest mu, the spectral radius (:class:`GaitMargins`).
"""

from __future__ import annotations

import math
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace

from biped_pin.app.main_job import MainJobSettings, gait_problem
from biped_pin.app.population import fitted_request
from biped_pin.errors import BipedPinError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.optimization.envelope import Envelope, EnvelopePoint, EnvelopeSettings, walking_envelope
from biped_pin.optimization.solve import optimize
from biped_pin.stability.robustness import REDUCED_ROBUSTNESS, RobustnessSettings, robustness_certificate
from biped_pin.studies.envelope_summary import REDUCED_ENVELOPE, EnvelopeRow, envelope_row
from biped_pin.walking.control import ComputedTorque

#: The population's envelope: the reduced settings (see there); designs run side by side.
POPULATION_ENVELOPE = REDUCED_ENVELOPE

#: The population's certificate: 4 candidates x 2 rounds per bisection (bracket range / 20), the
#: model-error kinds 1 x 1, a 3 x 3 basin slice, 2 walks of 20 steps at one floor roughness.
POPULATION_ROBUSTNESS = REDUCED_ROBUSTNESS


@dataclass(frozen=True)
class GaitMargins:
    """The robustness columns of one gait (SI; NaN when a margin could not be measured).

    Attributes:
        spectral_radius: Of the full-order fixed point [-].
        step_down, step_up: Largest survivable ground step at the first touchdown [m].
        push_forward, push_backward: Largest survivable push at the body, along +x / -x [N s].
        smallest_mu: Smallest floor friction coefficient it still walks on [-].
        seconds: Wall time of the certificate [s].
    """

    spectral_radius: float
    step_down: float
    step_up: float
    push_forward: float
    push_backward: float
    smallest_mu: float
    seconds: float


@dataclass(frozen=True)
class DesignEnvelope:
    """One population design by envelope: its row and, when certified somewhere, its best gait's margins."""

    row: EnvelopeRow
    margins: GaitMargins | None = None
    margins_error: str = ""


def best_gait_margins(
    envelope: Envelope, best: EnvelopePoint, settings: RobustnessSettings, threads: int | None = 1
) -> GaitMargins:
    """The reduced certificate of ``best`` (re-solved from its own gait with its controller).

    Raises:
        BipedPinError: the point has no gait, or its gait is not certified again (a one-line reason).
    """
    if best.point is None:
        raise BipedPinError("the best point has no gait")
    controller = ComputedTorque(kp=best.kp, kd=best.kd)
    request = replace(
        envelope.problem, walking_rate=best.walking_rate, steps_per_s=best.step_rate, controller=controller
    )
    result = optimize(request, x0=best.point, max_iter=2)
    if result.gait is None:
        raise BipedPinError("the best point's re-solved optimum has no gait")
    start = time.perf_counter()
    cert = robustness_certificate(result.design(), result.gait, settings, threads=threads)
    by_kind = {m.kind: m for m in cert.margins}

    def limit(kind: str) -> float:
        m = by_kind.get(kind)
        return float(m.limit) if m is not None else math.nan

    return GaitMargins(
        cert.spectral_radius,
        limit("step_down"),
        limit("step_up"),
        limit("push_forward"),
        limit("push_backward"),
        limit("friction"),
        time.perf_counter() - start,
    )


def design_envelope(
    name: str,
    provenance: str,
    design: BipedDesign | str,
    settings: MainJobSettings | None = None,
    envelope_settings: EnvelopeSettings = POPULATION_ENVELOPE,
    robustness: RobustnessSettings | None = POPULATION_ROBUSTNESS,
) -> DesignEnvelope:
    """One design's envelope row and its best gait's margins (``robustness`` None: no certificate).
    Never raises for the design's own failure: an unbuildable design or one with no level step is a row."""
    s = settings or MainJobSettings()
    request = f"{s.walking_rate:.4g} m/s at {s.steps_per_s:g} steps/s"
    if isinstance(design, str):
        return DesignEnvelope(EnvelopeRow(name, provenance, request, "not buildable", design))
    fitted, _ = fitted_request(design, s)
    start = time.perf_counter()
    try:
        envelope = walking_envelope(gait_problem(design, fitted), envelope_settings)
    except BipedPinError as e:
        seconds = time.perf_counter() - start
        return DesignEnvelope(EnvelopeRow(name, provenance, request, "no level step", str(e), seconds=seconds))
    row = envelope_row(name, provenance, envelope)
    best = next((p for p in envelope.certified if p.step_length == row.best_step_length
                 and p.step_rate == row.best_step_rate), None)  # fmt: skip
    if best is None or robustness is None:
        return DesignEnvelope(row)
    try:
        return DesignEnvelope(row, best_gait_margins(envelope, best, robustness))
    except BipedPinError as e:
        return DesignEnvelope(row, None, str(e))


def _job(case: tuple[str, str, BipedDesign | str]) -> DesignEnvelope:
    return design_envelope(*case)


def population_envelopes(cases: list[tuple[str, str, BipedDesign | str]], processes: int = 2) -> list[DesignEnvelope]:
    """:func:`design_envelope` of every case (default settings), ``processes`` designs side by side."""
    if processes <= 1:
        return [_job(c) for c in cases]
    with ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(pool.map(_job, cases))
