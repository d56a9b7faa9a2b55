"""The main job's studies beyond the paper: speed band, motor, femur x tibia mass map.

Every number is a real sweep point (:func:`biped_pin.studies.gait_point.gait_point`: optimise
the gait at the point's settings, certify it on the full-order map, one row), run on a
:class:`~biped_pin.app.study_pool.PointPool` so the studies use every core:

* **speed band** — both ends of the stable band at the optimum's step length, by bisection to
  +-``tol`` (:func:`biped_pin.studies.speed_band.band_end`), with what limits each end, for the
  optimised mechanism with its masses fixed and with the masses re-optimised per speed; the four
  bisections run side by side, each warm-started from its nearest stable rate;
* **motor** — the gait re-optimised (masses free) with a reflected rotor inertia J on the crank
  and the motor's mass at O (``GaitProblem.rotor_inertia`` / ``motor_mass``), against the
  motor-free case computed the same way;
* **mass map** — a log-spaced femur x tibia grid at the design speed (masses fixed per point,
  h_d and thetadot^- re-optimised) plus the paper's masses and the optimised ones, each failing
  point with what limits it (:func:`biped_pin.studies.speed_band.limit_of`).

The bisections start from the main optimum (stable by the main job's own certificate); the main
job reports the bands only when that certificate says stable.
"""

from __future__ import annotations

import json
import math
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from biped_pin import paper
from biped_pin.app.study_pool import PointPool
from biped_pin.app.study_rows import KEEP, BandEndRow, MassMapRow, MotorRow, SpeedBandRow, StudyRow
from biped_pin.studies.speed_band import BandEnd, band_end, limit_of


def trim(row: Mapping[str, Any]) -> StudyRow:
    """The kept columns of a row (:data:`~biped_pin.app.study_rows.KEEP`), plus ``limit`` (what fails,
    empty when stable) and NaN as None."""
    out = {k: row[k] for k in KEEP if k in row}
    out.setdefault("compute_s", row.get("elapsed_s"))
    out["limit"] = "" if row.get("status") == "stable" else limit_of(row)
    return cast(StudyRow, {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()})


def log_grid(bounds: tuple[float, float], num: int) -> tuple[float, ...]:
    """``num`` log-spaced values from bounds[0] to bounds[1] (both included)."""
    return tuple(float(v) for v in np.geomspace(bounds[0], bounds[1], num))


@dataclass(frozen=True)
class StudyPlan:
    """What the studies compute (SI).

    Attributes:
        base: The sweep [base] of every point (request, design, iterations), without ``masses``.
        rate: The design speed, where the bands start [m/s].
        solution: The main optimum (m_m, m_9, crank_progress..., thetadot^-): the warm start.
        bounds: Search bracket of the masses-fixed speed band (low, high) [m/s].
        free_bounds: Search bracket of the masses-optimised band [m/s] (None: ``bounds``).
        tol: Half-width of the bisection's final bracket [m/s].
        motors: (rotor inertia [kg m^2], motor mass [kg]) cases; the first should be (0, 0).
        femur_grid: Femur masses of the map [kg].
        tibia_grid: Tibia masses of the map [kg].
        marked: Extra map points by role, e.g. {"paper": (1.478, 0.468)} [kg].
    """

    base: Mapping[str, Any]
    rate: float
    solution: tuple[float, ...]
    bounds: tuple[float, float]
    tol: float
    motors: tuple[tuple[float, float], ...]
    femur_grid: tuple[float, ...]
    tibia_grid: tuple[float, ...]
    marked: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    free_bounds: tuple[float, float] | None = None

    def band_bounds(self, masses: str) -> tuple[float, float]:
        """The search bracket of the band with ``masses`` "fixed" or "optimised" [m/s]."""
        return self.free_bounds if masses == "optimised" and self.free_bounds is not None else self.bounds


@dataclass(frozen=True)
class SpeedBand:
    """One stable band: its ends (None when not computed) and every rate evaluated."""

    masses: str
    lower: BandEnd | None
    upper: BandEnd | None
    rows: tuple[StudyRow, ...]
    bounds: tuple[float, float] = (math.nan, math.nan)

    def as_dict(self) -> SpeedBandRow:
        """results.json form."""

        def end(e: BandEnd | None) -> BandEndRow | None:
            if e is None:
                return None
            return {
                "rate_mps": e.rate,
                "stable_rate_mps": e.stable_rate,
                "failing_rate_mps": e.failing_rate,
                "limit": e.limit,
                "reason": str(e.row.get("reason", "")),
            }

        rows = sorted(self.rows, key=lambda r: r["walking_rate"])  # every band row has its rate
        return {
            "masses": self.masses,
            "search_bounds_mps": list(self.bounds),
            "lower": end(self.lower),
            "upper": end(self.upper),
            "points": rows,
        }


class _Band:
    """Both ends of one band, each bisection in its own thread on the pool."""

    def __init__(self, pool: PointPool, plan: StudyPlan, masses: str) -> None:
        self.masses = masses
        self.bounds = plan.band_bounds(masses)
        self.rows: list[StudyRow] = []
        self.ends: dict[float, BandEnd] = {}
        self._lock = threading.Lock()
        base = {**plan.base, "masses": "free" if masses == "optimised" else "fixed"}
        params = {} if masses == "optimised" else {"femur_mass": plan.solution[0], "tibia_mass": plan.solution[1]}
        start = {"walking_rate": plan.rate, "status": "stable", "solution": json.dumps(list(plan.solution))}
        self.threads = [
            threading.Thread(target=self._end, args=(pool, base, start, bound, plan.tol, params), daemon=True)
            for bound in self.bounds
        ]
        for t in self.threads:
            t.start()

    def _end(
        self,
        pool: PointPool,
        base: dict[str, Any],
        start: dict[str, Any],
        bound: float,
        tol: float,
        params: dict[str, float],
    ) -> None:
        end = band_end(pool.remote(), base, start, bound, tol, params, log=self._log)
        with self._lock:
            self.ends[bound] = end

    def _log(self, rate: float, row: Mapping[str, Any]) -> None:
        with self._lock:
            self.rows.append(trim({**row, "walking_rate": rate}))

    def result(self, keep: bool) -> SpeedBand:
        for t in self.threads:
            t.join()
        if not keep:
            return SpeedBand(self.masses, None, None, tuple(self.rows), self.bounds)
        lower, upper = self.ends.get(self.bounds[0]), self.ends.get(self.bounds[1])
        return SpeedBand(self.masses, lower, upper, tuple(self.rows), self.bounds)


@dataclass(frozen=True)
class StudyResults:
    """The studies' outcome (see the module docstring).

    Attributes:
        bands: The masses-fixed and the masses-optimised band.
        motor: One trimmed row per motor case, with ``cost_vs_bare`` (cost / the first case's).
        mass_map: One trimmed row per map point, with ``role`` ("grid" or a marked role).
        femur_grid: The map's femur masses [kg].
        tibia_grid: The map's tibia masses [kg].
        workers: Processes (0: one thread).
        wall_time: From the first submission to the last row [s].
        point_seconds: Each point's own compute (wall) time in its worker [s].
        point_cpu_seconds: Each point's CPU time in its worker [s].
        bounds: The masses-fixed speed band's search bracket [m/s] (each band's is in its own).
        tol: The band ends' tolerance [m/s].
        note: Why the bands were not reported (empty when they are).
    """

    bands: tuple[SpeedBand, ...]
    motor: tuple[MotorRow, ...]
    mass_map: tuple[MassMapRow, ...]
    femur_grid: tuple[float, ...]
    tibia_grid: tuple[float, ...]
    workers: int
    wall_time: float
    point_seconds: tuple[float, ...]
    point_cpu_seconds: tuple[float, ...] = ()
    bounds: tuple[float, float] = (math.nan, math.nan)
    tol: float = math.nan
    note: str = ""

    def as_dict(self) -> dict[str, Any]:
        """The results.json sections ``speed_band``, ``motor_study``, ``mass_map``, ``studies``."""
        work = float(sum(self.point_seconds))
        return {
            "speed_band": {
                "search_bounds_mps": list(self.bounds),
                "tol_mps": self.tol,
                "note": self.note,
                **{f"masses_{b.masses}": b.as_dict() for b in self.bands},
            },
            "motor_study": list(self.motor),
            "mass_map": {
                "femur_mass_kg": list(self.femur_grid),
                "tibia_mass_kg": list(self.tibia_grid),
                "points": list(self.mass_map),
            },
            "studies": {
                "workers": self.workers,
                "points": len(self.point_seconds),
                "wall_time_s": self.wall_time,
                "point_seconds_sum": work,
                "point_cpu_seconds_sum": float(sum(self.point_cpu_seconds)),
                "serial_equivalent_ratio": work / self.wall_time if self.wall_time > 0 else math.nan,
            },
        }


def _ratio(cost: float | None, bare: float | None) -> float | None:
    """cost / bare, None when either is missing (or bare is 0)."""
    return cost / bare if bare and cost is not None else None


class PendingStudies:
    """The studies running on a pool; :meth:`collect` waits for them."""

    def __init__(self, pool: PointPool, plan: StudyPlan, clock: Any) -> None:
        self.pool, self.plan, self.clock, self.t0 = pool, plan, clock, clock()
        warm = plan.solution
        self.bands = [_Band(pool, plan, masses) for masses in ("fixed", "optimised")]
        free = {**plan.base, "masses": "free"}
        self.motor = [pool.submit({"rotor_inertia": j, "motor_mass": m}, free, warm) for j, m in plan.motors]
        fixed = {**plan.base, "masses": "fixed"}
        self.map_points = [("grid", f, t) for f in plan.femur_grid for t in plan.tibia_grid]
        self.map_points += [(role, f, t) for role, (f, t) in plan.marked.items()]
        self.map = [pool.submit({"femur_mass": f, "tibia_mass": t}, fixed, warm) for _, f, t in self.map_points]

    def collect(self, design_stable: bool) -> StudyResults:
        """Waits for every point; the bands are kept only when the design speed is ``design_stable``."""
        bands = tuple(b.result(design_stable) for b in self.bands)
        trimmed = [trim(self.pool.row(f)) for f in self.motor]
        bare = trimmed[0].get("cost_int_u4") if trimmed else None
        motor = [MotorRow(**row, cost_vs_bare=_ratio(row.get("cost_int_u4"), bare)) for row in trimmed]
        roles = [role for role, _, _ in self.map_points]
        mass_map = [MassMapRow(**trim(self.pool.row(f)), role=role) for f, role in zip(self.map, roles, strict=True)]
        note = "" if design_stable else "the design speed itself is not certified stable: no band"
        return StudyResults(
            bands,
            tuple(motor),
            tuple(mass_map),
            self.plan.femur_grid,
            self.plan.tibia_grid,
            self.pool.workers,
            self.clock() - self.t0,
            self.pool.point_seconds,
            self.pool.point_cpu_seconds,
            self.plan.bounds,
            self.plan.tol,
            note,
        )


def paper_masses() -> tuple[float, float]:
    """The paper's (m_m, m_9) [kg] (a reference, :mod:`biped_pin.paper`)."""
    return paper.MASSES["femur"], paper.MASSES["tibia"]


def marked_points(optimised: Sequence[float]) -> dict[str, tuple[float, float]]:
    """The map's marked points: the paper's masses and the optimised ones [kg]."""
    return {"paper": paper_masses(), "optimised": (float(optimised[0]), float(optimised[1]))}
