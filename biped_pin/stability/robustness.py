"""The robustness certificate of a stable gait: what the eigenvalues do not say.

:func:`robustness_certificate` puts together, for one design and gait (every walk through the
batched rollout, starting on the fixed point's post-impact state x*):

1. the Floquet multipliers with their accuracy: the eigenvalues of the exact Jacobian of the
   return map against those of central differences (:func:`floquet_multipliers`);
2. the largest survivable disturbance of each kind and what fails beyond it
   (:mod:`biped_pin.stability.robustness_margins`);
3. the gait sensitivity norm of a ground-height step and of a push
   (:mod:`biped_pin.stability.gait_sensitivity`);
4. the mean first-passage time on random floors against their roughness, and the roughness at
   which it drops below 1,000 steps (:mod:`biped_pin.stability.first_passage`);
5. a basin-of-attraction slice (:mod:`biped_pin.stability.basin`).

Accuracy: the survival, Monte Carlo and basin walks integrate at ``settings.rtol`` (rtol = atol,
default 1e-6: a coarse tolerance, ~1e-7 rad of drift over 20 steps, far inside the 1e-2 of
"back on the orbit") with the extremes on a ``settings.check_dt`` grid (default 2 ms; the contact
checks are exact events whatever the grid). The fixed point, its Jacobians and the GSN's
differences use the return map's 1e-12. :func:`robustness_report` is the JSON-able summary.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from biped_pin.dynamics.impact import DEFAULT_MU
from biped_pin.errors import RobustnessError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.stability.basin import BasinSlice, basin_slice
from biped_pin.stability.certificate import analyse_gait
from biped_pin.stability.disturbed_walks import WalkSetting
from biped_pin.stability.first_passage import FirstPassage, SigmaCrossing, random_floor_mfpt, sigma_at_mfpt
from biped_pin.stability.gait_sensitivity import GaitSensitivity, gait_sensitivities
from biped_pin.stability.poincare import ReturnMap
from biped_pin.stability.robustness_margins import Margin, survivable_margins
from biped_pin.walking.gait import Gait
from biped_pin.walking.rollout import thread_count
from biped_pin.walking.trajectory import SimulationOptions


@dataclass(frozen=True)
class RobustnessSettings:
    """How much a certificate walks, and how accurately (SI units).

    Attributes:
        mu: The floor's friction coefficient [-].
        steps: Steps of a survival or basin walk.
        return_tol: "Back on the orbit": max |x_K - x*| over (q_i, q_m, dq_i, dq_m) [rad, rad/s].
        rtol: Integrator tolerance (rtol = atol) of the survival, Monte Carlo and basin walks.
        check_dt: Grid of those walks' extremes [s].
        candidates, rounds: Magnitudes per bisection round (one rollout), rounds.
        model_candidates, model_rounds: The same for the model-error kinds (one plant per candidate).
        step_up_max, step_down_max: Ground steps tried [m].
        push_max: Pushes tried [N s].
        push_time: When the pushes act, after the first step's start [s] (0: right after the impact).
        push_phases: Phases of the step (fractions of its time, in (0, 1)) of the gait sensitivity
            norm's later pushes (the push right after the impact is always there).
        mu_floor: Smallest mu tried [-].
        mass_error_max: Largest mass error tried, as a fraction (< 1) [-].
        basin_size: Cells of the basin slice a side.
        basin_theta_rate, basin_crank_rate: Half-widths of the basin box, dq_m and dq_i [rad/s].
        sigmas: Floor roughnesses of the MFPT [m].
        mfpt_walks, mfpt_steps: Walks per sigma, and their steps K.
        mfpt_level: The MFPT level whose sigma is reported [steps].
        seed: Seed of the random floors.
    """

    mu: float = DEFAULT_MU
    steps: int = 20
    return_tol: float = 1e-2
    rtol: float = 1e-6
    check_dt: float = 2e-3
    candidates: int = 7
    rounds: int = 3
    model_candidates: int = 3
    model_rounds: int = 4
    step_up_max: float = 0.05
    step_down_max: float = 0.05
    push_max: float = 5.0
    push_time: float = 0.0
    push_phases: tuple[float, ...] = (0.25, 0.5, 0.75)
    mu_floor: float = 0.05
    mass_error_max: float = 0.9
    basin_size: int = 15
    basin_theta_rate: float = 0.5
    basin_crank_rate: float = 5.0
    sigmas: tuple[float, ...] = (0.0002, 0.0003, 0.0004, 0.0006, 0.0008)
    mfpt_walks: int = 16
    mfpt_steps: int = 80
    mfpt_level: float = 1000.0
    seed: int = 0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "sigmas":
                bad = [s for s in value if not (isinstance(s, (int, float)) and math.isfinite(s) and s >= 0.0)]
                if not value or bad:
                    raise RobustnessError(
                        f"settings.sigmas: floor roughnesses must be numbers of metres >= 0, got {value!r}"
                    )
            elif f.name in (
                "steps",
                "candidates",
                "rounds",
                "model_candidates",
                "model_rounds",
                "basin_size",
                "mfpt_walks",
                "mfpt_steps",
            ):
                least = 2 if f.name in ("steps", "basin_size") else 1
                if isinstance(value, bool) or not isinstance(value, int) or value < least:
                    raise RobustnessError(f"settings.{f.name}: must be a whole number >= {least}, got {value!r}")
            elif f.name == "push_phases":
                if not isinstance(value, tuple) or any(
                    not (isinstance(v, (int, float)) and 0.0 < v < 1.0) for v in value
                ):
                    raise RobustnessError(f"settings.push_phases: fractions of the step time in (0, 1), got {value!r}")
            elif f.name == "push_time":
                if not (isinstance(value, (int, float)) and math.isfinite(value) and 0.0 <= value < 2.0):
                    raise RobustnessError(f"settings.push_time: must be a number of seconds in [0, 2), got {value!r}")
            elif f.name != "seed" and not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise RobustnessError(f"settings.{f.name}: must be a number > 0, got {value!r}")
        if self.mass_error_max >= 1.0 or self.mu_floor >= self.mu:
            raise RobustnessError(
                "settings: mass_error_max must be < 1 (a lighter link keeps some mass) and mu_floor < mu"
            )


#: Reduced settings (a population's or a sweep point's certificate): 4 candidates x 2 rounds per
#: bisection (each margin to a twentieth of its range), one model-error candidate, a 3 x 3 basin and
#: a short MFPT at one roughness.
REDUCED_ROBUSTNESS = RobustnessSettings(
    candidates=4, rounds=2, model_candidates=1, model_rounds=1, basin_size=3, mfpt_walks=2, mfpt_steps=20,
    sigmas=(0.0008,),
)  # fmt: skip


@dataclass(frozen=True)
class FloquetMultipliers:
    """The return map's eigenvalues at the fixed point, two ways.

    Attributes:
        exact: Of the exact Jacobian (complex-step sensitivities), largest magnitude first.
        central: Of central differences (step ``step`` relative to max(1, |z_k|)), matched to ``exact``.
        difference: max |exact - central| over the matched pairs.
        jacobian_difference: max |J_exact - J_central|.
        step: The central-difference step.
    """

    exact: tuple[complex, ...]
    central: tuple[complex, ...]
    difference: float
    jacobian_difference: float
    step: float


def floquet_multipliers(return_map: ReturnMap, z: np.ndarray, step: float = 1e-6) -> FloquetMultipliers:
    """The eigenvalues of ``return_map``'s exact and central-difference Jacobians at ``z``, matched."""
    exact_jac = return_map.jacobian(z, method="sensitivity")
    central_jac = return_map.jacobian(z, step, method="central")
    exact = np.linalg.eigvals(exact_jac)
    exact = exact[np.argsort(-np.abs(exact))]
    central = np.linalg.eigvals(central_jac)
    best = min(itertools.permutations(central), key=lambda p: float(np.max(np.abs(exact - np.array(p)))))
    diff = float(np.max(np.abs(exact - np.array(best))))
    return FloquetMultipliers(
        tuple(complex(v) for v in exact),
        tuple(complex(v) for v in best),
        diff,
        float(np.max(np.abs(exact_jac - central_jac))),
        float(step),
    )


@dataclass(frozen=True)
class RobustnessCertificate:
    """Every robustness figure of one gait (see the module docstring).

    Attributes:
        name: Gait and design.
        settings: How it was walked.
        fixed_point_state: x* (4,) [rad, rad/s].
        spectral_radius: Of the exact Jacobian.
        floquet, margins, sensitivities, first_passage, sigma_crossing, basin: The figures.
        seconds: Wall time of each part, the total, and the process's CPU time over all threads [s]
            (on a shared machine the wall time can be well above CPU / threads; not part of the figures).
    """

    name: str
    settings: RobustnessSettings
    fixed_point_state: tuple[float, ...]
    spectral_radius: float
    floquet: FloquetMultipliers
    margins: tuple[Margin, ...]
    sensitivities: tuple[GaitSensitivity, ...]
    first_passage: tuple[FirstPassage, ...]
    sigma_crossing: SigmaCrossing
    basin: BasinSlice
    seconds: tuple[tuple[str, float], ...]


def robustness_certificate(
    design: BipedDesign, gait: Gait, settings: RobustnessSettings | None = None, *, threads: int | None = None
) -> RobustnessCertificate:
    """The robustness certificate of ``gait`` on ``design`` (a stable fixed point is required).

    Raises:
        RobustnessError: the gait has no stable fixed point (no certificate to extend).
    """
    s = settings or RobustnessSettings()
    n_threads = thread_count(threads)
    clock = [("start", time.perf_counter())]
    cpu0 = time.process_time()

    def lap(name: str) -> None:
        clock.append((name, time.perf_counter()))

    a = analyse_gait(design, gait, 1, SimulationOptions(mu=s.mu))
    fp = a.fixed_point
    if fp is None or a.verdict != "stable":
        detail = a.fixed_point_error or (f"spectral radius {fp.spectral_radius:.4g}" if fp else "no fixed point")
        raise RobustnessError(
            f"{a.name} is not certified stable ({a.verdict}: {detail}); "
            "a robustness certificate needs a stable fixed point (`biped-pin stability`)"
        )
    lap("fixed point")
    assert a.return_map is not None  # analyse_gait(fixed_point=True) found fp on it
    floquet = floquet_multipliers(a.return_map, fp.z)
    lap("floquet")
    opts = replace(a.options, steps=s.steps, rtol=s.rtol, atol=s.rtol, mu=s.mu)
    setting = WalkSetting(a.model, a.constraint, a.controller, a.stance, fp.state, opts, s.check_dt, n_threads)
    margins = survivable_margins(setting, s, design, gait.controller, n_threads)
    lap("margins")
    sens = gait_sensitivities(setting, a.return_map, fp.z, np.asarray(fp.jacobian), s.push_phases, design)
    lap("gait sensitivity")
    passages = random_floor_mfpt(setting, tuple(s.sigmas), s.mfpt_walks, s.mfpt_steps, np.random.default_rng(s.seed))
    lap("first passage")
    basin = basin_slice(setting, s.basin_theta_rate, s.basin_crank_rate, s.basin_size, s.return_tol)
    lap("basin")
    seconds = tuple((name, t - clock[k][1]) for k, (name, t) in enumerate(clock[1:]))
    seconds += (("total", clock[-1][1] - clock[0][1]), ("cpu, all threads", time.process_time() - cpu0))
    return RobustnessCertificate(
        name=a.name,
        settings=s,
        fixed_point_state=tuple(map(float, fp.state)),
        spectral_radius=fp.spectral_radius,
        floquet=floquet,
        margins=margins,
        sensitivities=sens,
        first_passage=passages,
        sigma_crossing=sigma_at_mfpt(passages, s.mfpt_level),
        basin=basin,
        seconds=seconds,
    )


def _pairs(values: tuple[complex, ...]) -> list[list[float]]:
    return [[v.real, v.imag] for v in values]


def robustness_report(cert: RobustnessCertificate) -> dict[str, Any]:
    """JSON-able summary of a certificate (infinities and NaN as given; the JSON writer nulls them)."""
    f = cert.floquet
    b = cert.basin
    return {
        "name": cert.name,
        "settings": {**asdict(cert.settings), "sigmas": list(cert.settings.sigmas)},
        "accuracy": (
            f"survival, Monte Carlo and basin walks at rtol = atol = {cert.settings.rtol:g}, extremes every "
            f"{cert.settings.check_dt * 1e3:g} ms; fixed point, Jacobians and GSN differences at 1e-12"
        ),
        "fixed_point_state": list(cert.fixed_point_state),
        "spectral_radius": cert.spectral_radius,
        "floquet": {
            "exact": _pairs(f.exact),
            "central_differences": _pairs(f.central),
            "eigenvalue_difference": f.difference,
            "jacobian_difference": f.jacobian_difference,
            "central_step": f.step,
        },
        "survival": {
            "definition": (
                f"{cert.settings.steps} steps from x* with the disturbance in the first step, and the last "
                f"post-impact state within {cert.settings.return_tol:g} (max over q_i, q_m, dq_i, dq_m) of x* "
                "(model error: of the walk's previous post-impact state, the plant's own orbit)"
            ),
            "margins": [asdict(m) for m in cert.margins],
        },
        "gait_sensitivity": [
            {
                "disturbance": g.disturbance,
                "unit": g.unit,
                "indicators": list(g.indicators),
                "norm": g.norm,
                "per_indicator": list(g.per_indicator),
            }
            for g in cert.sensitivities
        ],
        "first_passage": {
            "estimator": "geometric failure-rate MLE with censored walks, p = falls / (falls + steps walked), "
            "MFPT = 1/p steps, 95 % Wald interval of log p",
            "rows": [asdict(p) for p in cert.first_passage],
            "sigma_at_level": asdict(cert.sigma_crossing),
        },
        "basin": {
            "theta_rate_deviation": b.theta_rate.tolist(),
            "crank_rate_deviation": b.crank_rate.tolist(),
            "cells": b.cells.tolist(),
            "cell_codes": {"0": "converged", "1": "not back", "2": "stopped"},
            "fraction_converged": b.fraction,
            "failures": dict(b.failures),
            "steps": b.steps,
            "tol": b.tol,
        },
        "seconds": dict(cert.seconds),
    }
