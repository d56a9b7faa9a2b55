"""The sweep's gait point on its default route (the kernel's impact) against the reference route,
certified by the existing full-order verification; a failed certificate is never called stable."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest

from biped_pin.optimization.discovery import with_design_bounds
from biped_pin.optimization.find_gait import discover_gait
from biped_pin.optimization.problem import GaitPoint
from biped_pin.optimization.solve import optimize
from biped_pin.optimization.transport_cost import electrical_cost_of_transport, mechanical_cost_of_transport
from biped_pin.optimization.verify import verify
from biped_pin.stability.robustness import REDUCED_ROBUSTNESS, robustness_certificate
from biped_pin.studies import gait_point as gait_point_module
from biped_pin.studies.gait_point import gait_point, point_problem
from biped_pin.studies.table import ROBUSTNESS_COLUMNS

BASE = {"masses": "free", "max_iter": 10, "verify_steps": 2}
PARAMS = {"walking_rate": 0.49, "mu": 0.65}


@pytest.fixture(scope="module")
def rows() -> dict[str, dict]:
    routes = ("kernel", "pinocchio")
    return {route: gait_point(PARAMS, BASE, None, lambda: None, impact_route=route) for route in routes}


def test_the_point_s_optimum_is_certified_on_the_full_order_map_by_verify(rows):
    row = rows["kernel"]
    assert row["status"] == "stable" and row["stable"] and row["reason"] == ""
    # the row's certificate is verify's: redo the optimum and verify it independently
    problem = with_design_bounds(point_problem(PARAMS, BASE))
    result = discover_gait(problem, max_iter=10, continuation=None)
    check = verify(result, steps=2)
    assert check.stable and check.walked
    assert row["spectral_radius"] == pytest.approx(check.fixed_point.spectral_radius, rel=1e-6)
    assert json.loads(row["solution"]) == pytest.approx(
        [result.point.femur_mass, result.point.tibia_mass, *result.point.crank_progress, result.point.theta_dot_minus],
        rel=1e-9,
    )
    # the certified orbit's costs of transport, as the main job computes them from verify's orbit
    assert row["cost_of_transport_mech"] == pytest.approx(mechanical_cost_of_transport(result, check.orbit), rel=1e-6)
    assert row["cost_of_transport_elec"] == pytest.approx(electrical_cost_of_transport(result, check.orbit), rel=1e-6)
    assert 0.0 < row["cost_of_transport_elec"] and 0.0 < row["cost_of_transport_mech"] < 1.0


def test_the_default_route_gives_the_reference_route_s_point(rows):
    # the two impacts agree to ~1e-12; SLSQP's path may move by round-off, far inside its tolerance
    new, old = rows["kernel"], rows["pinocchio"]
    assert new["status"] == old["status"] == "stable"
    assert json.loads(new["solution"]) == pytest.approx(json.loads(old["solution"]), rel=1e-6, abs=1e-8)
    for column in ("cost_int_u4", "spectral_radius", "peak_torque_Nm", "step_time_s", "max_friction_ratio"):
        assert new[column] == pytest.approx(old[column], rel=1e-6), column


@pytest.mark.parametrize(
    ("broken", "reason"),
    [
        ({"fixed_point": None, "fixed_point_error": "Newton did not converge"}, "no full-order fixed point"),
        ("unstable", "unstable: spectral radius"),
    ],
)
def test_a_point_whose_optimum_fails_the_full_order_check_is_reported_so(monkeypatch, broken, reason):
    # the optimum is feasible on the one-step shooting; the full-order map says otherwise: the row
    # carries the full-order verdict, never "stable"
    original = gait_point_module.verify

    def failing(result, steps):
        check = original(result, steps=steps)
        if broken == "unstable":
            eigenvalues = check.fixed_point.eigenvalues * 2.0  # its spectral radius above 1
            return replace(check, fixed_point=replace(check.fixed_point, eigenvalues=eigenvalues))
        return replace(check, **broken)

    monkeypatch.setattr(gait_point_module, "verify", failing)
    row = gait_point(PARAMS, BASE, None, lambda: None)
    assert row["feasible"] and not row["stable"]
    assert row["status"] == "unstable" and row["reason"].startswith(reason), row["reason"]


@pytest.mark.slow
def test_a_point_whose_orbit_slips_between_integrator_steps_is_not_stable_and_says_friction():
    """0.4425 m/s with the 0.49 m/s optimum's masses fixed, warm-started from that optimum: the optimum
    touches mu = 0.65 for ~0.5 ms near the end of the step (|F_T/F_N| 0.6505), between the integrator's
    steps. The row was "stable"; now the walk stops on the summary grid and the row names friction."""
    from biped_pin.studies.speed_band import limit_of

    optimum = (0.3292138159516489, 0.2, 0.01, 0.21393048967265874, 0.5537109796190858, -1.8237032432003586)
    base = {"walking_rate": 0.49, "steps_per_s": 2.0, "mu": 0.65, "degree": 4, "max_iter": 10, "verify_steps": 2}
    params = {"walking_rate": 0.4425, "femur_mass": optimum[0], "tibia_mass": optimum[1]}
    row = gait_point(params, base, optimum, lambda: None)
    assert row["max_friction_ratio"] > 0.65 + 1e-6  # the orbit's own dense extreme says it slips
    assert row["status"] == "unstable" and not row["stable"]
    assert "CG3" in row["reason"] and "summary grid" in row["reason"], row["reason"]
    assert limit_of(row).startswith("friction (CG3")


def test_a_stable_map_whose_orbit_stops_is_no_certified_gait():
    """The verdict needs the orbit step to walk: eigenvalues inside the unit circle are not enough."""
    from types import SimpleNamespace

    from biped_pin.optimization.verify import Verification
    from biped_pin.walking.trajectory import StopReason

    walked = SimpleNamespace(completed=True)
    slipped = SimpleNamespace(completed=False, reason=StopReason.FRICTION, detail="step 0: on the summary grid")
    stable_fp = SimpleNamespace(verdict="stable")
    ok = Verification(walked, stable_fp, None, walked, None, 0.0)  # type: ignore[arg-type]
    assert ok.verdict == "stable" and ok.stable and ok.orbit_failure is None
    bad = Verification(walked, stable_fp, None, slipped, None, 0.0)  # type: ignore[arg-type]
    assert bad.verdict == "orbit stops" and not bad.stable
    assert bad.orbit_failure is not None and bad.orbit_failure.startswith("CG3")
    assert (ok.limit, bad.limit) == ("", "friction")  # the envelope's word for what keeps it out
    unstable = Verification(walked, SimpleNamespace(verdict="unstable"), None, walked, None, 0.0)  # type: ignore[arg-type]
    assert unstable.verdict == "unstable" and not unstable.stable and unstable.limit == "instability"
    assert Verification(walked, None, "Newton failed", None, None, 0.0).verdict == "no fixed point"  # type: ignore[arg-type]


@pytest.mark.slow
def test_a_point_with_robustness_carries_its_certificates_margins():
    """[base] robustness = true: the row's columns are the reduced certificate of the point's gait
    (walked; recomputed here from the row's own solution); without it they are NaN."""
    base = {**BASE, "robustness": True}
    row = gait_point(PARAMS, base, None, lambda: None)
    assert row["status"] == "stable", row["reason"]
    problem = with_design_bounds(point_problem(PARAMS, BASE))
    m_m, m_9, *progress, theta_dot = json.loads(row["solution"])
    result = optimize(problem, x0=GaitPoint(m_m, m_9, tuple(progress), theta_dot), max_iter=1)
    cert = robustness_certificate(result.design(), result.gait, replace(REDUCED_ROBUSTNESS, mu=problem.mu), threads=1)
    limits = {m.kind: m.limit for m in cert.margins}
    assert row["survives_step_down_m"] == pytest.approx(limits["step_down"], rel=1e-6)
    assert row["survives_push_forward_Ns"] == pytest.approx(limits["push_forward"], rel=1e-6)
    assert row["survives_mu_min"] == pytest.approx(limits["friction"], rel=1e-6)
    assert row["gsn_push"] == pytest.approx(cert.sensitivities[1].norm, rel=1e-4)
    assert all(math.isfinite(row[c]) for c in ROBUSTNESS_COLUMNS)
    plain = gait_point(PARAMS, BASE, None, lambda: None)
    assert all(math.isnan(plain[c]) for c in ROBUSTNESS_COLUMNS)
