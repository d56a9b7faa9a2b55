"""The readings by envelope: each reading's walking envelope with the paper's masses fixed.

Each reading of :mod:`biped_pin.studies.readings` with a design is traced by
:func:`~biped_pin.optimization.envelope.walking_envelope` with its femur and tibia masses fixed at
the paper's (1.478, 0.468 kg), the paper's request (0.49 m/s at 2 steps/s) marked: the row says
whether the envelope contains that request and, when not, what keeps it out
(:func:`~biped_pin.studies.envelope_summary.request_verdict`). A reading without a design is a row
with its note.
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

from biped_pin import paper
from biped_pin.errors import BipedPinError
from biped_pin.optimization.discovery import with_design_bounds
from biped_pin.optimization.envelope import EnvelopeSettings, walking_envelope
from biped_pin.optimization.problem import GaitProblem
from biped_pin.studies.envelope_summary import EnvelopeRow, envelope_row
from biped_pin.studies.readings import reading

#: The readings' envelope: the default settings with two bisections per end (the settings of the record
#: docs/data/envelope_tables.json; the default has four since), rows in the calling process (readings run
#: side by side instead).
READING_ENVELOPE = EnvelopeSettings(workers=0, bisections=2)

#: The paper's request.
PAPER_REQUEST: str = f"{paper.REFERENCE['walking_rate_mps']:g} m/s at {paper.REFERENCE['steps_per_s']:g} steps/s"


def reading_problem(name: str) -> GaitProblem | None:
    """The gait problem of reading ``name`` at the paper's request, its masses fixed at the design's (the
    paper's); None when the reading has no design.

    Raises:
        DesignError: ``name`` is not a reading.
    """
    design = reading(name).design
    if design is None:
        return None
    problem = with_design_bounds(
        GaitProblem(
            design=design,
            walking_rate=paper.REFERENCE["walking_rate_mps"],
            steps_per_s=paper.REFERENCE["steps_per_s"],
        )
    )
    return replace(problem, fixed_masses=(design.masses.femur, design.masses.tibia))


def reading_envelope(name: str, settings: EnvelopeSettings | None = None) -> EnvelopeRow:
    """Reading ``name``'s envelope as a row (the paper's masses fixed, the paper's request marked).

    Raises:
        DesignError: ``name`` is not a reading (before any work).
    """
    r = reading(name)
    problem = reading_problem(name)
    if problem is None:
        return EnvelopeRow(name, r.description, PAPER_REQUEST, "no design", r.note.removeprefix("no design: "))
    try:
        envelope = walking_envelope(problem, settings)
    except BipedPinError as e:
        return EnvelopeRow(name, r.description, PAPER_REQUEST, "no level step", str(e))
    return envelope_row(name, r.description, envelope)


def reading_envelopes(names: list[str], processes: int = 2) -> list[EnvelopeRow]:
    """:func:`reading_envelope` of each name with :data:`READING_ENVELOPE`, ``processes`` readings side by side.

    Raises:
        DesignError: a name is not a reading (before any work).
    """
    for name in names:
        reading(name)
    if processes <= 1:
        return [reading_envelope(n, READING_ENVELOPE) for n in names]
    with ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(pool.map(reading_envelope, names, [READING_ENVELOPE] * len(names)))
