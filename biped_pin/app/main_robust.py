"""The main job's robust gait: optimised with margins beside the nominal one, both certified and walked.

:func:`robust_gaits` takes the main job's nominal optimum and

1. computes the nominal gait's robustness certificate
   (:func:`biped_pin.stability.robustness.robustness_certificate`) with :data:`MAIN_JOB_ROBUSTNESS`,
   reduced settings that keep the main job's added time small (stated in results.json and the report);
2. re-optimises the same request with the robust preset's margins and push scenarios just beyond the
   nominal gait's own survivable pushes (:func:`biped_pin.optimization.robust.push_scenarios_from` of
   its certificate: constraints inside SLSQP), warm-started from the nominal optimum;
3. verifies the robust gait on the full-order closed loop like the nominal one and certifies it too;
4. walks both at every corner of the uncertainty set with the controller built from the nominal
   design (:func:`biped_pin.optimization.robust.corner_checks`: a check after the optimisation,
   not a constraint inside SLSQP).

When every margin and scenario is inactive at the nominal optimum, the robust optimum is the nominal
point itself (SLSQP stops at once); the certificate is then computed once and reported for both. No
feasible robust gait is a result (``robust_error`` says why), not an error.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from biped_pin.errors import BipedPinError, OptimizationError
from biped_pin.optimization.find_gait import discover_gait
from biped_pin.optimization.robust import (
    PUSH_FACTORS,
    ROBUST_MARGINS,
    CornerCheck,
    UncertaintySet,
    corner_checks,
    corners_summary,
    push_scenarios_from,
    robust_problem,
)
from biped_pin.optimization.solve import OptimizationResult
from biped_pin.optimization.verify import Verification, verify
from biped_pin.stability.robustness import RobustnessCertificate, RobustnessSettings, robustness_report

#: The certificate's settings in the main job (the full ``biped-pin robustness`` defaults walk about
#: three times as much): 5 candidates x 2 rounds per bisection (bracket range / 30), the model-error
#: kinds 2 x 3 (range / 18), a 9 x 9 basin slice, 8 walks of 60 steps per floor roughness.
MAIN_JOB_ROBUSTNESS = RobustnessSettings(
    candidates=5,
    rounds=2,
    model_candidates=2,
    model_rounds=3,
    basin_size=9,
    mfpt_walks=8,
    mfpt_steps=60,
    sigmas=(0.0004, 0.0008, 0.0016, 0.0032),
)


@dataclass(frozen=True)
class GaitRobustness:
    """One gait of the comparison.

    Attributes:
        label: "nominal" or "robust".
        optimization: Its optimum.
        verification: Its full-order verification.
        certificate: Its robustness certificate (None when it could not be made).
        certificate_error: Why not (None otherwise).
        corners: The uncertainty set's corners walked.
        corners_error: Why they could not be walked (None otherwise).
    """

    label: str
    optimization: OptimizationResult
    verification: Verification
    certificate: RobustnessCertificate | None
    certificate_error: str | None
    corners: tuple[CornerCheck, ...]
    corners_error: str | None

    def as_dict(self, mu: float) -> dict[str, Any]:
        """JSON-able: the gait's figures, its certificate and its corners (SI units in the key names)."""
        ev, fp = self.optimization.evaluation, self.verification.fixed_point
        orbit = self.verification.orbit
        step = orbit.steps[0] if orbit is not None and orbit.steps else None
        problem = self.optimization.problem
        return {
            "success": self.optimization.success,
            "active_constraints": list(self.optimization.active_constraints()),
            "friction_limit": problem.friction_limit,
            "requested_mu": mu,
            "point": self.optimization.point.as_dict(),
            "cost_int_u4": step.cost_u4 if step else ev.cost,
            "peak_torque_Nm": step.peak_torque if step else ev.peak_torque,
            "max_friction_ratio": step.max_friction_ratio if step else ev.max_friction_ratio,
            "min_normal_grf_N": step.min_normal_force if step else ev.min_normal_force,
            "shooting_max_friction_ratio": ev.max_friction_ratio,
            "spectral_radius": fp.spectral_radius if fp is not None else None,
            "verdict": self.verification.verdict,
            "certificate": robustness_report(self.certificate) if self.certificate is not None else None,
            "certificate_error": self.certificate_error,
            "uncertainty_corners": corners_summary(self.corners) if not self.corners_error else None,
            "corners_error": self.corners_error,
        }


@dataclass(frozen=True)
class RobustGaits:
    """The nominal and the robust gait side by side (see the module docstring).

    Attributes:
        nominal, robust: The two gaits (robust None: no feasible gait with the margins).
        robust_error: Why there is no robust gait (None otherwise).
        uncertainty: The set the corners come from.
        settings: The certificate's settings.
        robust_is_nominal: The robust optimum is the nominal point (every margin inactive there).
        seconds: Wall time of the robust part [s].
        push_scenarios: The robust problem's pushes [N s] (+ forward, - backward; () without a
            nominal certificate to take them from).
    """

    nominal: GaitRobustness
    robust: GaitRobustness | None
    robust_error: str | None
    uncertainty: UncertaintySet
    settings: RobustnessSettings
    robust_is_nominal: bool
    seconds: float
    push_scenarios: tuple[float, ...] = ()

    def as_dict(self, mu: float) -> dict[str, Any]:
        """The results.json "robustness" section."""
        return {
            "method": (
                "the robust gait is eq. (18) with the margins and push scenarios below (constraints inside SLSQP, "
                "on the nominal plant: each pushed step touches down inside mu - friction_margin, loaded, theta "
                "monotonic), then checked at every corner of the uncertainty set with the controller built from "
                "the nominal design (a check after the optimisation)"
            ),
            "margins": dict(ROBUST_MARGINS),
            "push_scenarios_Ns": list(self.push_scenarios),
            "push_rule": {
                "factors_of_nominal_limit": dict(PUSH_FACTORS),
                "nominal_limit": "the middle of the nominal certificate's bisection bracket (survived, failed)",
            },
            "uncertainty_set": self.uncertainty.as_dict(),
            "settings": {**asdict(self.settings), "sigmas": list(self.settings.sigmas)},
            "settings_note": "reduced certificate settings of the main job (biped-pin robustness walks more)",
            "robust_is_nominal": self.robust_is_nominal,
            "nominal": self.nominal.as_dict(mu),
            "robust": self.robust.as_dict(mu) if self.robust is not None else None,
            "robust_error": self.robust_error,
            "wall_time_s": self.seconds,
        }


def _certificate(
    result: OptimizationResult, settings: RobustnessSettings, threads: int | None
) -> tuple[RobustnessCertificate | None, str | None]:
    from biped_pin.stability.robustness import robustness_certificate

    if result.gait is None:
        return None, "the optimum has no gait (crank_progress not increasing)"
    try:
        return robustness_certificate(result.design(), result.gait, settings, threads=threads), None
    except BipedPinError as e:
        return None, str(e)


def _corners(
    result: OptimizationResult, uncertainty: UncertaintySet, threads: int | None
) -> tuple[tuple[CornerCheck, ...], str | None]:
    if result.gait is None:
        return (), "the optimum has no gait"
    try:
        return corner_checks(result.design(), result.gait, uncertainty, threads=threads), None
    except BipedPinError as e:
        return (), str(e)


def _pushes(cert: RobustnessCertificate | None) -> tuple[float, ...]:
    """The robust problem's push scenarios from the nominal certificate's push brackets (() without one)."""
    if cert is None:
        return ()
    brackets = {m.kind: (m.magnitude, m.beyond) for m in cert.margins if m.kind.startswith("push_")}
    return push_scenarios_from(brackets)


def _same_point(a: OptimizationResult, b: OptimizationResult) -> bool:
    x, y = a.point.vector(a.problem), b.point.vector(b.problem)
    return x.shape == y.shape and bool(np.allclose(x, y, rtol=1e-9, atol=1e-12))


def robust_solve(
    nominal: OptimizationResult, pushes: tuple[float, ...], max_iter: int
) -> tuple[OptimizationResult | None, str | None]:
    """The robust optimum (the robust preset with the push scenarios ``pushes``) from the nominal one, or
    None and why: no feasible gait is a result, named with the scenarios, not an error."""
    try:  # the nominal problem's design bounds are kept (nominal.problem has them)
        return discover_gait(robust_problem(nominal.problem, pushes), None, max_iter, x0=nominal.point), None
    except OptimizationError as e:
        return None, f"no feasible gait with the margins and the push scenarios {list(pushes)} N s: {e}"


def robust_gaits(
    nominal: OptimizationResult,
    nominal_check: Verification,
    max_iter: int,
    verify_steps: int,
    *,
    uncertainty: UncertaintySet | None = None,
    settings: RobustnessSettings | None = None,
    threads: int | None = 1,
) -> RobustGaits:
    """The robust gait beside ``nominal`` (see the module docstring); never prints. No feasible gait
    with the robust preset's margins is a result (``robust`` None, ``robust_error`` says why), not an error."""
    start = time.perf_counter()
    mu = nominal.problem.mu
    u = uncertainty or UncertaintySet(mu_low=mu - ROBUST_MARGINS["friction_margin"])
    s = settings or RobustnessSettings(**{**asdict(MAIN_JOB_ROBUSTNESS), "mu": mu})
    cert, why = _certificate(nominal, s, threads)
    corners, corners_why = _corners(nominal, u, threads)
    first = GaitRobustness("nominal", nominal, nominal_check, cert, why, corners, corners_why)
    pushes = _pushes(cert)  # the nominal certificate comes first: the scenarios are beyond its pushes
    robust, why_not = robust_solve(nominal, pushes, max_iter)
    if robust is None:
        return RobustGaits(first, None, why_not, u, s, False, time.perf_counter() - start, pushes)
    same = _same_point(nominal, robust)
    if same:
        second = replace(first, label="robust", optimization=robust)
    else:
        r_cert, r_why = _certificate(robust, s, threads)
        r_corners, r_corners_why = _corners(robust, u, threads)
        second = GaitRobustness(
            "robust", robust, verify(robust, steps=verify_steps), r_cert, r_why, r_corners, r_corners_why
        )
    return RobustGaits(first, second, None, u, s, same, time.perf_counter() - start, pushes)


def survival_limits(section: dict[str, Any], label: str) -> dict[str, float | None]:
    """kind -> survived limit of one gait of a results.json "robustness" section (None: no certificate)."""
    cert = section[label]["certificate"]
    if cert is None:
        return {}
    return {m["kind"]: m["limit"] for m in cert["survival"]["margins"]}
