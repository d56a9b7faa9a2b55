"""The real sweep point: optimise the gait (eq. 18) at the point's settings, certify it, one row.

The point's design is the [base] design (default the paper's) with its ``geometry.*`` and
``masses.*`` parameters replaced; the request is [base]'s with the point's walking rate, step
rate, mu, power limit and motor (``rotor_inertia`` [kg m^2] on the crank, ``motor_mass`` [kg]
at O; default none) (a swept walking rate keeps [base]'s step length unless the step rate
is swept too). The femur and tibia masses are held fixed (at the point's ``femur_mass`` /
``tibia_mass`` or the design's) unless [base] says ``masses = "free"`` and neither is swept.
The gait is found by :func:`biped_pin.optimization.find_gait.discover_gait`: first from the
warm start (the nearest solved neighbour's (m_m, m_9, crank_progress..., thetadot^-)) or the
problem's default start (mass bounds per rod length of the design,
:func:`~biped_pin.optimization.discovery.with_design_bounds`), then from the design's
zero-dynamics family, and with [base] ``continuation = true`` the continuations (the paper's
walker morphed into the design, the step rate; off by default: a sweep's bisections walk into
infeasible points on purpose, and each would march for up to a minute). A point with no
feasible gait is
a row with status ``infeasible`` whose reason lists the best point's violations (constraint
and amount, largest first) and then the one-line diagnosis. A feasible optimum is certified by
:func:`biped_pin.optimization.verify.verify` on the full-order map.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

from biped_pin import paper
from biped_pin.errors import NoFeasibleGaitError, OptimizationError
from biped_pin.io.design_toml import load_design
from biped_pin.mechanism.design import BipedDesign, paper_design
from biped_pin.optimization.continuation import DEFAULT_MARCH
from biped_pin.optimization.discovery import with_design_bounds
from biped_pin.optimization.find_gait import discover_gait
from biped_pin.optimization.problem import GaitPoint, GaitProblem
from biped_pin.optimization.solve import OptimizationResult
from biped_pin.optimization.transport_cost import electrical_cost_of_transport, mechanical_cost_of_transport
from biped_pin.optimization.verify import verify
from biped_pin.studies.point_robustness import empty_robustness, robustness_columns


def point_design(params: Mapping[str, float], base: Mapping[str, Any]) -> BipedDesign:
    """The [base] design with the point's ``geometry.*`` / ``masses.*`` values (validated)."""
    path = base.get("design")
    if path:
        design = load_design(str(path))
    else:
        design = paper_design()
    geometry: dict[str, Any] = {k.split(".", 1)[1]: v for k, v in params.items() if k.startswith("geometry.")}
    masses = {k.split(".", 1)[1]: v for k, v in params.items() if k.startswith("masses.")}
    if "femur_mass" in params:
        masses["femur"] = params["femur_mass"]
    if "tibia_mass" in params:
        masses["tibia"] = params["tibia_mass"]
    return replace(design, geometry=replace(design.geometry, **geometry), masses=replace(design.masses, **masses))


def point_problem(params: Mapping[str, float], base: Mapping[str, Any]) -> GaitProblem:
    """The gait problem of a point (see the module docstring)."""
    design = point_design(params, base)
    rate0 = float(base.get("walking_rate", paper.REFERENCE["walking_rate_mps"]))
    steps0 = float(base.get("steps_per_s", paper.REFERENCE["steps_per_s"]))
    rate = float(params.get("walking_rate", rate0))
    steps = float(params.get("steps_per_s", rate / (rate0 / steps0)))
    free = base.get("masses", "fixed") == "free" and not {"femur_mass", "tibia_mass"} & set(params)
    fixed = None if free else (design.masses.femur, design.masses.tibia)
    max_power = params.get("max_power", base.get("max_power"))
    return GaitProblem(
        design=design,
        walking_rate=rate,
        steps_per_s=steps,
        mu=float(params.get("mu", base.get("mu", paper.FRICTION_COEFFICIENT))),
        max_power=None if max_power is None else float(max_power),
        degree=int(base.get("degree", 4)),
        fixed_masses=fixed,
        rotor_inertia=float(params.get("rotor_inertia", 0.0)),
        motor_mass=float(params.get("motor_mass", 0.0)),
    )


def _reason(violations: Mapping[str, float], diagnosis: str = "") -> str:
    worst = sorted(violations.items(), key=lambda kv: -kv[1] if math.isfinite(kv[1]) else -math.inf)
    listed = ", ".join(f"{k} by {v:.3g}" for k, v in worst)
    return "infeasible: " + "; ".join(part for part in (listed, diagnosis) if part)


def _outcome_columns(res: OptimizationResult | None) -> dict[str, Any]:
    """The row's measured columns of the best point (NaN when no optimisation ran)."""
    nan = math.nan
    if res is None:
        measured = dict.fromkeys(
            ("cost_int_u4", "peak_torque_Nm", "peak_power_W", "max_friction_ratio", "min_normal_grf_N"), nan
        )
        measured |= {"cost_of_transport_mech": nan, "cost_of_transport_elec": nan}
        measured |= {"step_time_s": nan, "walking_rate_mps": nan, "femur_mass_kg": nan, "tibia_mass_kg": nan}
        return {
            "feasible": False,
            "stable": False,
            "spectral_radius": nan,
            **measured,
            "solution": "",
            **empty_robustness(),
        }
    ev, point = res.evaluation, res.point
    return {
        "feasible": bool(res.success),
        "stable": False,
        "spectral_radius": nan,
        "cost_int_u4": ev.cost,
        "cost_of_transport_mech": nan,  # measured on the certified orbit only (gait_point)
        "cost_of_transport_elec": nan,
        "peak_torque_Nm": ev.peak_torque,
        "peak_power_W": ev.peak_power,
        "max_friction_ratio": ev.max_friction_ratio,
        "min_normal_grf_N": ev.min_normal_force,
        "step_time_s": ev.step_time,
        "walking_rate_mps": ev.speed,
        "femur_mass_kg": point.femur_mass,
        "tibia_mass_kg": point.tibia_mass,
        **empty_robustness(),
        "solution": "",
    }


def gait_point(
    params: Mapping[str, float],
    base: Mapping[str, Any],
    warm: tuple[float, ...] | None,
    check: Callable[[], None],
    impact_route: str = "kernel",
) -> dict[str, Any]:
    """Optimises and certifies one point; returns its outcome columns (see
    :data:`biped_pin.studies.table.OUTCOME_COLUMNS`). ``impact_route="pinocchio"`` is the
    reference route of the shooting's impact (:attr:`GaitProblem.impact_route`; what the point
    took before the kernel's impact; ``scripts/benchmark_sweep.py`` times both)."""
    problem = replace(point_problem(params, base), impact_route=impact_route)
    x0 = None
    if warm is not None:
        m_m, m_9, *progress, theta_dot = warm
        if problem.fixed_masses is not None:  # the neighbour's h_d and thetadot^-, this point's masses
            m_m, m_9 = problem.fixed_masses
        if len(progress) == problem.degree - 1:
            x0 = GaitPoint(m_m, m_9, tuple(progress), theta_dot)
    try:
        res = discover_gait(
            with_design_bounds(problem),
            max_iter=int(base.get("max_iter", 10)),
            x0=x0,
            progress=lambda _k, _i: check(),
            continuation=DEFAULT_MARCH if base.get("continuation", False) else None,
        )
    except NoFeasibleGaitError as e:
        best = e.best if isinstance(e.best, OptimizationResult) else None
        violations = best.violations if best is not None else {}
        return {**_outcome_columns(best), "status": "infeasible", "reason": _reason(violations, str(e))}
    except OptimizationError as e:  # a step beyond the leg's reach: nothing was optimised
        return {**_outcome_columns(None), "status": "infeasible", "reason": _reason({}, str(e))}
    point = res.point
    row = _outcome_columns(res)
    check()
    checked: Any = verify(res, steps=int(base.get("verify_steps", 2)))  # Verification types its parts as object
    fp = checked.fixed_point
    stable = bool(checked.stable and checked.walked)
    solution = [point.femur_mass, point.tibia_mass, *point.crank_progress, point.theta_dot_minus]
    if fp is not None:
        row["spectral_radius"] = fp.spectral_radius
    if checked.orbit is not None and checked.orbit.steps:
        step = checked.orbit.steps[0]
        row.update(
            peak_torque_Nm=step.peak_torque,
            peak_power_W=step.peak_power,
            max_friction_ratio=step.max_friction_ratio,
            min_normal_grf_N=step.min_normal_force,
            step_time_s=step.duration,
            walking_rate_mps=step.speed,
            cost_int_u4=step.cost_u4,
            cost_of_transport_mech=mechanical_cost_of_transport(res, checked.orbit),
            cost_of_transport_elec=electrical_cost_of_transport(res, checked.orbit),
        )
    if stable and base.get("robustness", False):
        check()
        figures, why = robustness_columns(res, problem.mu)
        row.update(figures)
        row["robustness_error"] = why
    if stable:
        reason = ""
    elif fp is None:
        reason = f"no full-order fixed point: {checked.fixed_point_error}"
    elif not checked.walked:
        reason = f"verification walk stopped: {checked.walk.reason.value} ({checked.walk.detail})"
    elif checked.orbit_failure is not None:
        reason = f"the orbit stops: {checked.orbit_failure}"
    else:
        reason = f"unstable: spectral radius {fp.spectral_radius:.3g} >= 1"
    why = row.pop("robustness_error", "")
    return {
        **row,
        "stable": stable,
        "status": "stable" if stable else "unstable",
        "reason": f"robustness certificate: {why}" if why else reason,
        "solution": json.dumps(solution),
    }
