r"""Zero dynamics and the restricted Poincare map (paper Sec. III-G, eqs. (5)-(13)).

On the surface y = q_i - h_d(theta) = 0, dy/dt = 0 the walker's motion reduces to

.. math:: \dot\theta = \kappa(\theta)\,\sigma_2, \qquad \dot\sigma_2 = -G_2(h_d(\theta), \theta),
          \qquad \kappa = \frac{1}{D_{21} h_d' + D_{22}},

with :math:`\sigma_2 = D_{21}\dot q_i + D_{22}\dot q_m` the angular momentum about the stance foot
(q_m is cyclic, so the unactuated row of eq. (1) is :math:`\dot\sigma_2 = -\partial V/\partial q_m`).
In the paper's notation :math:`-G_2 = M_{tot} g_0 x_{com}` with its sign of x_com; here x is
forward and :math:`-G_2 = -M g\,x_{com}` on level ground. Integrating,

.. math:: \zeta_2(\theta) = \zeta_2^+ - V_{zero}(\theta), \qquad
          V_{zero}(\theta) = -\int_{\theta^+}^{\theta} \frac{\dot\sigma_2}{\kappa}\,d\xi \quad (7), (8)

with :math:`\zeta_2 = \sigma_2^2/2`. The impact maps :math:`\sigma_2^+ = \delta_{zero}\sigma_2^-`
(9) on the surface, giving the restricted map (10)
:math:`\zeta_{2,k+1}^- = \delta_{zero}^2 \zeta_{2,k}^- - V_{zero}(\theta^-)`, its fixed point (12),
the existence condition (11) and the stability condition (13).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import cumulative_simpson, simpson

from biped_pin._checks import FLAG, INTEGER, door
from biped_pin._common import readonly
from biped_pin.dynamics.impact import impact_map
from biped_pin.dynamics.tabulated import TabulatedModel
from biped_pin.errors import BipedPinError
from biped_pin.model.walker import Walker
from biped_pin.walking.control import Passive
from biped_pin.walking.kernel import Packed, pack
from biped_pin.walking.kernel_door import impact_velocity_map
from biped_pin.walking.kernel_surface import zero_dynamics_integrands
from biped_pin.walking.virtual_constraint import VirtualConstraint

FloatArray = NDArray[np.float64]


def impact_matrix(walker: Walker, q_minus: np.ndarray, stance: str) -> tuple[FloatArray, FloatArray]:
    """The impact's velocity map at the pre-impact configuration: qd+ = Delta qd- (relabelled).

    Returns:
        (Delta (2, 2), q+ (2,)): the impact is linear in the velocity, so two unit velocities
        give it exactly.
    """
    maps = [impact_map(walker, q_minus, e, stance) for e in np.eye(2)]
    return readonly(np.column_stack([r.qd_after for r in maps])), readonly(maps[-1].q_after)


def invariant_start_slope(walker: Walker, q_minus: np.ndarray, end_slope: float, stance: str) -> float:
    """The h_d'(theta^+) that makes the zero-dynamics surface impact-invariant, given h_d'(theta^-).

    The pre-impact velocity on the surface is (h_d'(theta^-), 1) theta_dot^-; the impact maps
    it to (dq_i^+, dq_m^+), and invariance needs h_d'(theta^+) = dq_i^+ / dq_m^+.
    """
    delta, _ = impact_matrix(walker, q_minus, stance)
    after = delta @ np.array([end_slope, 1.0])
    return float(after[0] / after[1])


def invariant_end_slope(walker: Walker, q_minus: np.ndarray, start_slope: float, stance: str) -> float:
    """The h_d'(theta^-) that makes the surface impact-invariant, given h_d'(theta^+).

    Inverts the Mobius relation r = (D11 e + D12) / (D21 e + D22) of :func:`invariant_start_slope`.

    Raises:
        BipedPinError: no finite end slope gives that start slope.
    """
    d, _ = impact_matrix(walker, q_minus, stance)
    denom = start_slope * d[1, 0] - d[0, 0]
    if abs(denom) < 1e-12:
        raise BipedPinError(f"no finite end slope makes the surface invariant with start slope {start_slope:.6g}")
    return float((d[0, 1] - start_slope * d[1, 1]) / denom)


def make_impact_invariant(walker: Walker, constraint: VirtualConstraint, stance: str) -> VirtualConstraint:
    """The same h_d with alpha_1 moved so that the surface is impact-invariant (end slope kept).

    Needs degree >= 2 so that alpha_1 is free of the endpoints and the end slope.

    Raises:
        BipedPinError: the degree is too low.
    """
    if constraint.degree < 3:
        raise BipedPinError(
            f"degree {constraint.degree} is too low: the endpoints and both end slopes need degree >= 3"
        )
    q_minus = np.array([constraint.coefficients[-1], constraint.theta_minus])
    slope = invariant_start_slope(walker, q_minus, constraint.end_slope, stance)
    alphas = list(constraint.coefficients)
    alphas[1] = alphas[0] + slope * constraint.span / constraint.degree
    return VirtualConstraint(constraint.theta_plus, constraint.theta_minus, tuple(alphas))


def impact_invariance_defect(walker: Walker, constraint: VirtualConstraint, stance: str) -> float:
    """h_d'(theta^+) minus the post-impact velocity ratio dq_i^+/dq_m^+ [-] (0 = invariant)."""
    q_minus = np.array([constraint.coefficients[-1], constraint.theta_minus])
    return constraint.start_slope - invariant_start_slope(walker, q_minus, constraint.end_slope, stance)


def _kappa_and_rate(
    model: TabulatedModel, constraint: VirtualConstraint, theta: float, stance: str
) -> tuple[float, float]:
    """kappa(theta) [1/(kg m^2)] and dsigma_2/dt = -dV/dq_m [N m] on the surface at ``theta``."""
    h, dh, _ = constraint.evaluate(float(theta))
    sample, _, grav, _ = model.terms(np.array([h, theta]), np.zeros(2), stance)
    d = sample.mass_matrix
    return 1.0 / (d[1, 0] * dh + d[1, 1]), -grav[1]


def kappa(model: TabulatedModel, constraint: VirtualConstraint, theta: float, stance: str) -> float:
    r"""kappa(theta) = 1 / (D_21 h_d'(theta) + D_22) on the surface y = 0 [1/(kg m^2)] (eqs. (5)-(6)).

    On the surface :math:`\dot\theta = \kappa(\theta)\,\sigma_2`, sigma_2 the angular momentum
    about the stance foot.
    """
    return float(_kappa_and_rate(model, constraint, theta, stance)[0])


@dataclass(frozen=True)
class ZeroDynamics:
    """The restricted (zero-dynamics) analysis of one gait.

    Attributes:
        theta: Grid from theta^+ to theta^- (n,) [rad].
        kappa: kappa(theta) (n,) [1/(kg m^2)].
        sigma2_rate_over_kappa: dsigma_2/dt / kappa (n,) [kg m^2 N m] (integrand of (8)).
        v_zero: V_zero(theta) (n,) (same units as zeta_2).
        v_zero_minus: V_zero(theta^-).
        v_zero_max: max of V_zero over the step.
        delta_zero: delta_zero of (9) [-].
        zeta2_star: zeta_2^{*-} of (12) ((kg m^2/s)^2 / 2), NaN when 1 - delta^2 <= 0.
        condition_11: zeta2_star > max V_zero / delta^2 (the fixed point exists and sigma_2
            keeps its sign over the step).
        condition_13: delta_zero^2 < 1.
        step_time: Time of a step on the fixed point [s] (NaN when there is none).
        step_length: Foot-to-foot distance at theta^- [m].
        walking_rate: step_length / step_time [m/s].
        impact_invariance_defect: See :func:`impact_invariance_defect`.
    """

    theta: FloatArray
    kappa: FloatArray
    sigma2_rate_over_kappa: FloatArray
    v_zero: FloatArray
    v_zero_minus: float
    v_zero_max: float
    delta_zero: float
    zeta2_star: float
    condition_11: bool
    condition_13: bool
    step_time: float
    step_length: float
    walking_rate: float
    impact_invariance_defect: float

    @property
    def delta_zero_sq(self) -> float:
        """delta_zero^2, the restricted map's multiplier."""
        return self.delta_zero**2

    @property
    def stable(self) -> bool:
        """Conditions (11) and (13) both hold."""
        return self.condition_11 and self.condition_13

    @property
    def theta_dot_plus(self) -> float:
        """theta_dot at theta^+ on the restricted fixed point [rad/s] (NaN when there is none)."""
        return float(self.kappa[0] * self.sigma2()[0]) if self.condition_11 else math.nan

    @property
    def theta_dot_minus(self) -> float:
        """theta_dot at theta^- on the restricted fixed point [rad/s] (NaN when there is none)."""
        return float(self.kappa[-1] * self.sigma2()[-1]) if self.condition_11 else math.nan

    def sigma2(self, zeta2_minus: float | None = None) -> FloatArray:
        """sigma_2 along the grid for a step starting from zeta_2^- (default: the fixed point)."""
        z = self.zeta2_star if zeta2_minus is None else zeta2_minus
        zeta = self.delta_zero_sq * z - self.v_zero
        sign = math.copysign(1.0, self.theta[-1] - self.theta[0]) * math.copysign(1.0, float(np.mean(self.kappa)))
        return sign * np.sqrt(2.0 * np.maximum(zeta, 0.0))


def _packed(model: TabulatedModel, constraint: VirtualConstraint) -> Packed | None:
    """The kernel's arrays of the model and h_d (passive controller), or None without relabel tables."""
    if set(model.relabel) != set(model.tables):
        return None
    return pack(model, constraint, Passive())


def _tabulated_impact_matrix(packed: Packed, q_minus: np.ndarray, stance: str) -> tuple[FloatArray, FloatArray]:
    """:func:`impact_matrix` from the tabulated model (kernel.impact: the reduced block system,
    equal to Pinocchio's to ~1e-12)."""
    return impact_velocity_map(packed, stance, q_minus)


def _integrands(
    model: TabulatedModel, constraint: VirtualConstraint, stance: str, theta: np.ndarray, packed: Packed | None
) -> tuple[FloatArray, FloatArray]:
    """kappa and dsigma_2/dt over theta: the compiled loop (kernel.zero_dynamics_integrands) with
    ``packed``, else the reference Python loop (:func:`_kappa_and_rate`)."""
    if packed is not None:
        return zero_dynamics_integrands(packed, stance, theta)
    kappas = np.empty(theta.size)
    rate = np.empty(theta.size)
    for k, th in enumerate(theta):
        kappas[k], rate[k] = _kappa_and_rate(model, constraint, th, stance)
    return kappas, rate


@door(
    walker=Walker,
    model=TabulatedModel,
    constraint=VirtualConstraint,
    stance=(str, None),
    samples=INTEGER,
    compiled=FLAG,
)
def zero_dynamics(
    walker: Walker,
    model: TabulatedModel,
    constraint: VirtualConstraint,
    stance: str | None = None,
    samples: int = 2001,
    compiled: bool = True,
) -> ZeroDynamics:
    """kappa, V_zero (cumulative Simpson on ``samples`` points), delta_zero, (11)-(13), step time.

    ``compiled=False`` evaluates the integrands with the reference Python loop and the impact
    with Pinocchio (``impact_map``); by default both come from the tabulated model's kernel.

    Raises:
        ValueError: ``samples`` is below 11.
    """
    if samples < 11:
        raise ValueError(f"samples must be >= 11, got {samples}")
    stance = walker.legs[0] if stance is None else stance
    theta = np.linspace(constraint.theta_plus, constraint.theta_minus, samples)
    packed = _packed(model, constraint) if compiled else None
    kappas, rate = _integrands(model, constraint, stance, theta, packed)
    integrand = rate / kappas
    # V_zero(theta) = -int_{theta+}^{theta} integrand; in t = (theta - theta+) / span (increasing).
    span = constraint.span
    dt = 1.0 / (samples - 1)  # t = (theta - theta+) / span is equispaced: the equal-interval rules
    v_zero = -span * cumulative_simpson(integrand, dx=dt, initial=0.0)

    # delta_zero: sigma_2 after / before on the surface (unit theta_dot^-).
    h_minus, dh_minus, _ = constraint.evaluate(constraint.theta_minus)
    q_minus = np.array([h_minus, constraint.theta_minus])
    qd_minus = np.array([dh_minus, 1.0])
    sigma_minus = model.angular_momentum(q_minus, qd_minus, stance)
    if packed is not None:
        impact_delta, q_after = _tabulated_impact_matrix(packed, q_minus, stance)
        sigma_plus = model.angular_momentum(q_after, impact_delta @ qd_minus, walker.other(stance))
        after = impact_delta @ np.array([constraint.end_slope, 1.0])
        defect = constraint.start_slope - float(after[0] / after[1])
    else:
        r = impact_map(walker, q_minus, qd_minus, stance)
        sigma_plus = model.angular_momentum(r.q_after, r.qd_after, r.stance_after)
        defect = impact_invariance_defect(walker, constraint, stance)
    delta = sigma_plus / sigma_minus
    delta_sq = delta**2
    v_minus, v_max = float(v_zero[-1]), float(v_zero.max())
    zeta_star = -v_minus / (1.0 - delta_sq) if delta_sq < 1.0 else math.nan
    cond_11 = bool(math.isfinite(zeta_star) and zeta_star > 0.0 and zeta_star > v_max / delta_sq)
    step_time = math.nan
    if cond_11:
        # |theta_dot| = |kappa| sqrt(2 zeta_2); T = int |dtheta| / |theta_dot| (Simpson).
        zeta = delta_sq * zeta_star - v_zero
        speed = np.abs(kappas) * np.sqrt(2.0 * np.maximum(zeta, 0.0))
        if np.all(speed > 0.0):
            step_time = float(abs(span) * simpson(1.0 / speed, dx=dt))
    swing, _ = model.point_state("swing_foot", q_minus, np.zeros(2), None, stance)
    step_length = float(abs(swing[0]))
    return ZeroDynamics(
        theta=readonly(theta),
        kappa=readonly(kappas),
        sigma2_rate_over_kappa=readonly(integrand),
        v_zero=readonly(v_zero),
        v_zero_minus=v_minus,
        v_zero_max=v_max,
        delta_zero=float(delta),
        zeta2_star=float(zeta_star),
        condition_11=cond_11,
        condition_13=bool(delta_sq < 1.0),
        step_time=step_time,
        step_length=step_length,
        walking_rate=step_length / step_time if math.isfinite(step_time) else math.nan,
        impact_invariance_defect=float(defect),
    )
