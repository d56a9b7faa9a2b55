r"""The start of a walk: the post-impact state on the zero-dynamics surface (the one start state).

A step starts at ``theta = theta^+`` on ``y = q_i - h_d(theta) = 0, dy/dt = 0``; its speed is the
gait's theta_dot or, without one, the restricted fixed point's (eq. (12)) through kappa (eq. (5)).
``biped-pin simulate``, ``view``, ``animate``, ``stability`` and the API all start here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from biped_pin._checks import door
from biped_pin._common import readonly
from biped_pin.dynamics.tabulated import TabulatedModel
from biped_pin.errors import NoZeroDynamicsFixedPointError, OffSurfaceError, StabilityError
from biped_pin.stability.zero_dynamics import ZeroDynamics
from biped_pin.walking.virtual_constraint import VirtualConstraint

FloatArray = NDArray[np.float64]

#: Largest |y| [rad] and |dy/dt| [rad/s] of a start state that counts as on the surface.
SURFACE_TOL: float = 1e-9


def check_on_surface(constraint: VirtualConstraint, x0: Sequence[float] | np.ndarray) -> FloatArray:
    """Checks that a start state lies on the zero-dynamics surface y = 0, dy/dt = 0.

    Args:
        constraint: The virtual constraint h_d.
        x0: State (q_i, q_m, dq_i, dq_m) (4,) [rad, rad/s].

    Returns:
        The state as a read-only float array (4,).

    Raises:
        StabilityError: ``x0`` is not four finite numbers.
        OffSurfaceError: |y| > 1e-9 rad (field ``q_i``) or |dy/dt| > 1e-9 rad/s (field ``qd_i``).
    """
    x = np.asarray(x0, dtype=float)
    if x.shape != (4,) or not np.all(np.isfinite(x)):
        raise StabilityError(f"initial state: expected four finite numbers (q_i, q_m, qd_i, qd_m), got {x0!r}")
    h, dh, _ = constraint.evaluate(float(x[1]))
    y = math.remainder(float(x[0]) - h, 2.0 * math.pi)
    dy = float(x[2] - dh * x[3])
    if abs(y) > SURFACE_TOL:
        raise OffSurfaceError(
            "q_i",
            y,
            f"the start state is off the surface y = q_i - h_d(q_m) = 0 (y = {y:.3g} rad); "
            f"use q_i = h_d({x[1]:.6g}) = {h:.10g} rad",
        )
    if abs(dy) > SURFACE_TOL:
        raise OffSurfaceError(
            "qd_i",
            dy,
            f"the start velocity is off the surface dy/dt = qd_i - h_d'(q_m) qd_m = 0 (dy/dt = {dy:.3g} rad/s); "
            f"use qd_i = h_d'({x[1]:.6g}) qd_m = {dh * x[3]:.10g} rad/s",
        )
    return readonly(x)


@door(model=TabulatedModel, constraint=VirtualConstraint, stance=str, zd=(ZeroDynamics, None))
def initial_state(
    model: TabulatedModel,
    constraint: VirtualConstraint,
    gait_or_theta_dot: object,
    stance: str,
    zd: ZeroDynamics | None = None,
) -> FloatArray:
    r"""The post-impact start state on the surface y = 0 at theta^+ (4,).

    :math:`q = (h_d(\theta^+), \theta^+)`, :math:`\dot q = (h_d'(\theta^+), 1)\,\dot\theta` with
    :math:`\dot\theta` given, or from the restricted fixed point (12):
    :math:`\dot\theta = \kappa(\theta^+)\,\sigma_2(\theta^+)` (eq. (5)).

    Args:
        model: The tabulated model (checks ``stance``).
        constraint: The virtual constraint h_d.
        gait_or_theta_dot: A :class:`~biped_pin.walking.gait.Gait` (its ``initial_theta_dot``, or the
            fixed point when that is None), a theta_dot [rad/s], None (the fixed point), or an
            explicit state (q_i, q_m, dq_i, dq_m), which must be on the surface.
        stance: Stance leg.
        zd: The gait's zero dynamics (needed when theta_dot comes from the fixed point).

    Raises:
        NoZeroDynamicsFixedPointError: the fixed point is needed and condition (11) fails.
        OffSurfaceError: an explicit state is off the surface (names the field).
        StabilityError: the stance is unknown, theta_dot is not finite, or ``zd`` is missing.
    """
    if stance not in model.tables:
        raise StabilityError(f"stance: must be one of {tuple(model.tables)}, got {stance!r}")
    value: Any = getattr(gait_or_theta_dot, "initial_theta_dot", gait_or_theta_dot)
    if value is not None and np.ndim(value) == 1:
        return check_on_surface(constraint, value)
    if value is None:
        if zd is None:
            raise StabilityError("initial_state: no theta_dot given and no zero dynamics (zd) to take it from")
        if not zd.condition_11:
            raise NoZeroDynamicsFixedPointError(zd)
        theta_dot = zd.theta_dot_plus
    else:
        theta_dot = float(value)
    if not math.isfinite(theta_dot):
        raise StabilityError(f"initial.theta_dot: must be a finite number, got {theta_dot!r}")
    h, dh, _ = constraint.evaluate(constraint.theta_plus)
    return readonly([h, constraint.theta_plus, dh * theta_dot, theta_dot])
