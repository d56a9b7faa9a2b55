"""Measures one reading of the paper's mechanism: its stable speed band and its gait near 0.49 m/s.

At the paper's masses (m_m and m_9 held fixed, as every other mass) and step length (0.245 m),
every evaluation is one real sweep point (:func:`biped_pin.studies.gait_point.gait_point`: h_d
and thetadot^- optimised by eq. (18), the optimum certified on the full-order map):

1. the zero-dynamics family of the reading (:func:`~biped_pin.optimization.discovery.scan_family`)
   gives the walking rates its periodic gaits have on the restricted map, and a start;
2. a grid of walking rates plus the family's slowest, middle and fastest rate (to 0.01 m/s),
   from 0.49 m/s outwards, each point started from the nearest
   solved rate, then (if that solves nothing) the family member nearest its step time, then
   the default start;
3. from the stable rate nearest 0.49 m/s, each end of the band by bisection to +-``tol``
   (:func:`~biped_pin.studies.speed_band.band_end`), with what limits it; past a grid rate that
   is still stable the search goes on to the next one;
4. at the stable rate nearest 0.49 m/s (else the nearest solved one): delta_zero^2 and
   zeta_2* (eq. (9), (12)) of its h_d, and the peak torque and power of its full-order orbit;
5. the shipped default gait (its h_d and stiff controller, no optimisation) certified on the
   reading (:func:`default_gait_check`): the optimisation's controller (the gait problem's
   computed torque, kp = 400 s^-2) is softer than that gait's (2500 s^-2).

A rate the grid finds infeasible means "no feasible gait in ``max_iter`` SLSQP iterations
from that start", not a proof that none exists.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from biped_pin import paper
from biped_pin.dynamics.tabulated import tabulate
from biped_pin.errors import BipedPinError, SweepSpecError
from biped_pin.io.design_toml import save_design
from biped_pin.io.gait_toml import default_gait
from biped_pin.mechanism.design import BipedDesign
from biped_pin.optimization.discovery import FamilyMember, family_start, scan_family
from biped_pin.optimization.problem import GaitPoint
from biped_pin.optimization.shooting import problem_walker
from biped_pin.scratch import owned_folder
from biped_pin.stability.certificate import analyse_gait, stability_report
from biped_pin.stability.zero_dynamics import zero_dynamics
from biped_pin.studies.executors import run_point
from biped_pin.studies.gait_point import gait_point, point_problem
from biped_pin.studies.readings import Reading, leg_inertia_about, reading
from biped_pin.studies.speed_band import BandEnd, band_end, limit_of
from biped_pin.walking.virtual_constraint import crank_progress_constraint

#: The walking rates of the first scan [m/s] (0.1 m/s apart through the paper's 0.49).
DEFAULT_GRID: tuple[float, ...] = (0.19, 0.29, 0.39, 0.49, 0.59, 0.69, 0.79, 0.89, 0.99)


@dataclass(frozen=True)
class ReadingResult:
    """What one reading measures (SI units; NaN where there is nothing to measure).

    Attributes:
        name: The reading.
        description: What it says.
        note: Why nothing was measured (the reading has no design), else empty.
        total_mass: Mass of the biped [kg].
        femur_inertia_hip: The femur's moment of inertia about the hip B [kg m^2].
        tibia_inertia_knee: The tibia's about the knee K [kg m^2].
        family_rates: (slowest, fastest) walking rate of the zero-dynamics family's periodic
            gaits at the paper's step length [m/s].
        slowest: Lower end of the stable band [m/s] (within ``tol``).
        slowest_limit: What fails below it (or why no band).
        fastest: Upper end [m/s].
        fastest_limit: What fails above it.
        rate: The stable rate nearest 0.49 m/s [m/s]; without one, the nearest rate with a
            solved (feasible, not certified stable) gait; NaN without either.
        rate_status: That gait's status and reason.
        delta_zero_sq: delta_zero^2 there [-].
        zeta2_star: zeta_2^{*-} there ((kg m^2/s)^2 / 2).
        peak_torque: Peak actuator torque there [N m] (at 0.49 m/s, of the best infeasible
            point, when nothing is stable).
        peak_power: Peak actuator power there [W] (likewise).
        spectral_radius: Of the full-order return map there [-].
        at_paper_rate: Status and reason of the point at 0.49 m/s.
        default_gait: :func:`default_gait_check` of the reading's design.
        rows: Every evaluation's row.
        wall_time: [s].
    """

    name: str
    description: str
    note: str
    total_mass: float
    femur_inertia_hip: float
    tibia_inertia_knee: float
    family_rates: tuple[float, float]
    slowest: float
    slowest_limit: str
    fastest: float
    fastest_limit: str
    rate: float
    rate_status: str
    delta_zero_sq: float
    zeta2_star: float
    peak_torque: float
    peak_power: float
    spectral_radius: float
    at_paper_rate: str
    default_gait: Mapping[str, Any]
    rows: tuple[Mapping[str, Any], ...]
    wall_time: float

    def summary(self) -> dict[str, Any]:
        """The result without its rows (JSON-able; NaN as None)."""
        out: dict[str, Any] = {}
        for key, value in self.__dict__.items():
            if key == "rows":
                continue
            if key == "default_gait":
                value = {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in value.items()}
            if isinstance(value, tuple):
                value = [None if isinstance(v, float) and not math.isfinite(v) else v for v in value]
            elif isinstance(value, float) and not math.isfinite(value):
                value = None
            out[key] = value
        return out


def _solution(row: Mapping[str, Any]) -> tuple[float, ...] | None:
    text = row.get("solution")
    return tuple(json.loads(text)) if text else None


def _family(base: dict[str, Any], rate: float) -> tuple[tuple[FamilyMember, ...], tuple[float, float]]:
    """The family's members at the paper's request and their walking rates' range [m/s]."""
    problem = point_problem({"walking_rate": rate}, base)
    try:
        members = scan_family(problem)
    except BipedPinError:
        members = ()
    rates = [problem.step_length / m.step_time for m in members]
    return members, ((min(rates), max(rates)) if rates else (math.nan, math.nan))


def _starts(
    base: dict[str, Any], rate: float, members: tuple[FamilyMember, ...], solved: dict[float, Mapping[str, Any]]
) -> list[tuple[float, ...] | None]:
    """Warm starts to try at ``rate``, in order: the nearest solved rate's solution, the family
    member nearest its step time, the default start (None)."""
    starts: list[tuple[float, ...] | None] = []
    if solved:
        starts.append(_solution(solved[min(solved, key=lambda r: abs(r - rate))]))
    start = family_start(point_problem({"walking_rate": rate}, base), members) if members else None
    if start is not None and start.completes_a_step:
        p = start.point
        starts.append((p.femur_mass, p.tibia_mass, *p.crank_progress, p.theta_dot_minus))
    return [*starts, None]


def _scan_rate(
    base: dict[str, Any],
    rate: float,
    starts: list[tuple[float, ...] | None],
    timeout: float | None,
    rows: list[Mapping[str, Any]],
) -> Mapping[str, Any]:
    """The row at ``rate`` from the first start that gives a solved gait (else the first start's row)."""
    first = None
    for warm in starts:
        row = run_point(gait_point, 0, {"walking_rate": rate}, base, warm, timeout)
        rows.append(row)
        first = row if first is None else first
        if _solution(row) is not None:
            return row
    assert first is not None
    return first


def _band_end(
    base: dict[str, Any],
    seed: Mapping[str, Any],
    bounds: list[float],
    tol: float,
    timeout: float | None,
    log: Callable[[float, Mapping[str, Any]], None] | None,
) -> BandEnd:
    """The band's end towards ``bounds`` (grid rates beyond the seed, nearest first)."""
    current = seed
    end = BandEnd(float(seed["walking_rate"]), None, "search bound reached, still stable", seed)
    for bound in bounds:
        end = band_end(gait_point, base, current, bound, tol, {}, timeout, log)
        if end.failing_rate is not None:
            return end
        current = end.row
    return end


def _zero_dynamics_at(base: dict[str, Any], row: Mapping[str, Any]) -> tuple[float, float]:
    """(delta_zero^2, zeta_2*) of a solved row's h_d (the analysis :func:`verify` makes)."""
    problem = point_problem({"walking_rate": float(row["walking_rate"])}, base)
    solution = _solution(row)
    assert solution is not None
    point = GaitPoint(solution[0], solution[1], tuple(solution[2:-1]), solution[-1])
    constraint = crank_progress_constraint(problem.double_support(), point.crank_progress)
    try:
        walker = problem_walker(problem.design, problem.rotor_inertia, problem.motor_mass)
        zd = zero_dynamics(walker, tabulate(walker, samples=problem.samples), constraint, problem.stance)
    except (BipedPinError, ValueError, np.linalg.LinAlgError):
        return math.nan, math.nan
    return zd.delta_zero_sq, zd.zeta2_star


def default_gait_check(design: BipedDesign) -> dict[str, Any]:
    """The shipped default gait (cubic h_d, computed torque kp = 2500 s^-2, made for the rods
    reading of the paper's design) walked and certified on ``design``: verdict, walking rate
    [m/s], delta_zero^2, zeta_2*, spectral radius, peak torque [N m] and power [W], max
    |F_T/F_N|, and why the walk stopped. No optimisation: the same h_d and controller in every
    reading."""
    try:
        analysis = analyse_gait(design, default_gait(), steps=2)
    except BipedPinError as e:
        return {"verdict": "failed", "reason": " ".join(str(e).split())[:200]}
    report, step = stability_report(analysis), analysis.orbit_step
    nan = math.nan
    return {
        "verdict": report["verdict"],
        "walking_rate": report["walking_rate_mps"] if step else report["zero_dynamics_walking_rate_mps"],
        "delta_zero_sq": report["delta_zero_sq"],
        "zeta2_star": report["zeta2_star"],
        "spectral_radius": report["spectral_radius"],
        "peak_torque": step.peak_torque if step else nan,
        "peak_power": step.peak_power if step else nan,
        "max_friction_ratio": step.max_friction_ratio if step else nan,
        "reason": "" if step else f"{report['simulation']['reason']}: {report['simulation']['detail']}",
    }


def _status(row: Mapping[str, Any]) -> str:
    """A row's status with its reason ("stable", "infeasible: friction by 0.3, ...")."""
    status, reason = str(row.get("status")), str(row.get("reason") or "")
    return reason if reason.startswith(status) else f"{status}: {reason}".rstrip(": ")


def _no_design(reading: Reading) -> ReadingResult:
    nan = math.nan
    return ReadingResult(
        reading.name, reading.description, reading.note, nan, nan, nan, (nan, nan), nan,
        reading.note, nan, reading.note, nan, "", nan, nan, nan, nan, nan, reading.note, {}, (), 0.0,
    )  # fmt: skip


def measure_reading(
    reading: Reading,
    grid: tuple[float, ...] = DEFAULT_GRID,
    tol: float = 0.01,
    max_iter: int = 10,
    timeout: float | None = 120.0,
) -> ReadingResult:
    """Measures ``reading`` (see the module docstring); never raises for a failing point.

    Raises:
        SweepSpecError: ``grid`` is empty or holds a rate that is not a positive number [m/s]
            (``tol`` not positive is refused by the bisection).
    """
    t0 = time.perf_counter()
    if not grid or not all(isinstance(r, (int, float)) and math.isfinite(r) and r > 0.0 for r in grid):
        raise SweepSpecError(f"reading study: the grid must be positive walking rates [m/s], got {grid!r}")
    if reading.design is None:
        return _no_design(reading)
    design = reading.design
    ref = paper.REFERENCE["walking_rate_mps"]
    rows: list[Mapping[str, Any]] = []
    with owned_folder("biped_pin_reading_") as folder:
        path = save_design(design, Path(folder) / f"{design.name}.toml")
        base = {"design": str(path), "masses": "fixed", "max_iter": int(max_iter)}
        members, family_rates = _family(base, ref)
        solved: dict[float, Mapping[str, Any]] = {}
        scanned: dict[float, Mapping[str, Any]] = {}
        rates = set(grid) | {round(r, 2) for r in (*family_rates, sum(family_rates) / 2) if math.isfinite(r)}
        for rate in sorted(rates, key=lambda r: abs(r - ref)):
            row = _scan_rate(base, rate, _starts(base, rate, members, solved), timeout, rows)
            scanned[rate] = row
            if _solution(row) is not None:
                solved[rate] = row
        stable = [r for r, row in scanned.items() if row.get("status") == "stable"]
        paper_row = scanned[min(scanned, key=lambda r: abs(r - ref))]
        if not stable:
            limit = f"no stable rate on the grid; at {paper_row['walking_rate']:g} m/s: {limit_of(paper_row)}"
            lower = upper = None
        else:
            seed = scanned[min(stable, key=lambda r: abs(r - ref))]
            rate0 = float(seed["walking_rate"])
            log = lambda _rate, row: rows.append(row)  # noqa: E731
            below = sorted((r for r in rates if r < rate0), reverse=True)
            lower = _band_end(base, seed, below, tol, timeout, log)
            upper = _band_end(base, seed, sorted(r for r in rates if r > rate0), tol, timeout, log)
            limit = ""
        # The stable rows, else the solved (unstable) ones: the gait nearest 0.49 m/s among them.
        best = [row for row in rows if row.get("status") == "stable"] or [r for r in rows if _solution(r)]
        nearest = min(best, key=lambda row: abs(float(row["walking_rate"]) - ref)) if best else paper_row
        dz2, zeta = _zero_dynamics_at(base, nearest) if best else (math.nan, math.nan)
    inertials = design.leg_inertials()
    nan = math.nan
    return ReadingResult(
        name=reading.name,
        description=reading.description,
        note="",
        total_mass=design.total_mass(),
        femur_inertia_hip=leg_inertia_about(inertials.femur, (0.0, 0.0)),
        tibia_inertia_knee=leg_inertia_about(inertials.tibia, (0.0, 0.0)),
        family_rates=family_rates,
        slowest=lower.rate if lower else nan,
        slowest_limit=lower.limit if lower else limit,
        fastest=upper.rate if upper else nan,
        fastest_limit=upper.limit if upper else limit,
        rate=float(nearest["walking_rate"]) if best else nan,
        rate_status=_status(nearest) if best else "",
        delta_zero_sq=dz2,
        zeta2_star=zeta,
        peak_torque=float(nearest["peak_torque_Nm"]),
        peak_power=float(nearest["peak_power_W"]),
        spectral_radius=float(nearest["spectral_radius"]),
        at_paper_rate=_status(paper_row),
        default_gait=default_gait_check(design),
        rows=tuple(rows),
        wall_time=time.perf_counter() - t0,
    )


def measure_named(name: str, max_iter: int = 10, tol: float = 0.01) -> ReadingResult:
    """:func:`measure_reading` of the paper design's reading ``name`` (a picklable task for a pool)."""
    return measure_reading(reading(name), tol=tol, max_iter=max_iter)
