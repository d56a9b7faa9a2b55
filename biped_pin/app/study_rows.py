"""The rows of the main job's studies as typed dicts (the shapes results.json stores).

Every row is a sweep point's row trimmed to the columns the studies keep (:data:`KEEP`, see
:func:`biped_pin.app.main_studies.trim`): the swept parameters present in the study, the point's
outcome and its compute times, plus ``limit``. Numbers are SI; a non-finite number is None (the
no-NaN rule of results.json).
"""

from __future__ import annotations

from typing import TypedDict

from biped_pin.studies.table import OUTCOME_COLUMNS, ROBUSTNESS_COLUMNS

#: Row columns the studies keep (results.json): the swept parameters, the sweep row's outcome
#: columns without the bookkeeping ones (and without the robustness figures, which the studies do
#: not compute), and the point's compute times.
KEEP = (
    "walking_rate",
    "femur_mass",
    "tibia_mass",
    "rotor_inertia",
    "motor_mass",
    *(c for c in OUTCOME_COLUMNS if c not in ("feasible", "stable", "warm_from", "solution", *ROBUSTNESS_COLUMNS)),
    "compute_s",
    "cpu_s",
)


class StudyRow(TypedDict, total=False):
    """One study point (a swept parameter is present only when its study sweeps it)."""

    walking_rate: float
    femur_mass: float
    tibia_mass: float
    rotor_inertia: float
    motor_mass: float
    status: str
    spectral_radius: float | None
    cost_int_u4: float | None
    cost_of_transport_mech: float | None
    cost_of_transport_elec: float | None
    peak_torque_Nm: float | None
    peak_power_W: float | None
    max_friction_ratio: float | None
    min_normal_grf_N: float | None
    step_time_s: float | None
    walking_rate_mps: float | None
    femur_mass_kg: float | None
    tibia_mass_kg: float | None
    reason: str
    compute_s: float | None
    cpu_s: float | None
    #: What fails at the point (empty when stable; :func:`biped_pin.studies.speed_band.limit_of`).
    limit: str


class MotorRow(StudyRow, total=False):
    """A motor case: its cost over the motor-free case's (None when either has no cost)."""

    cost_vs_bare: float | None


class MassMapRow(StudyRow, total=False):
    """A mass-map point: ``"grid"`` or the marked point's role (``"paper"``, ``"optimised"``)."""

    role: str


class BandEndRow(TypedDict):
    """One end of a speed band [m/s]: the estimate, the bracket and what limits it."""

    rate_mps: float
    stable_rate_mps: float
    failing_rate_mps: float | None
    limit: str
    reason: str


class SpeedBandRow(TypedDict):
    """One speed band in results.json: its bracket, ends (None: not computed) and points."""

    masses: str
    search_bounds_mps: list[float]
    lower: BandEndRow | None
    upper: BandEndRow | None
    points: list[StudyRow]


__all__ = ["KEEP", "BandEndRow", "MassMapRow", "MotorRow", "SpeedBandRow", "StudyRow"]
