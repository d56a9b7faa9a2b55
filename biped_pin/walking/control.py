r"""Controllers that slave the crank to the stance femur: y = q_i - h_d(theta) -> 0 (Sec. III-E).

* :class:`ComputedTorque` (exact feedback linearisation of the output): with
  :math:`\ddot q = a_0 + b\,u` from eq. (1),
  :math:`\ddot y = (a_{0,1} - h_d' a_{0,2} - h_d''\dot\theta^2) + (b_1 - h_d' b_2)\,u`, and u is
  chosen so that :math:`\ddot y = -k_p y - k_d \dot y`; on the surface it is exact.
* :class:`PDControl`: :math:`u = -K_p y - K_d \dot y` (high gain, paper's alternative).
* :class:`Passive`: u = 0.

Gains are SI: ComputedTorque's kp [1/s^2] and kd [1/s] shape the output error; PDControl's
Kp [N m/rad] and Kd [N m s/rad] are torques. Power is the mechanical power ``u * qd_i`` [W].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from biped_pin.dynamics.tabulated import Sample, TabulatedModel
from biped_pin.errors import BipedPinError
from biped_pin.walking.virtual_constraint import VirtualConstraint


@dataclass(frozen=True)
class ComputedTorque:
    """Computed torque on the output y: y'' = -kp y - kd y' (exactly, when ``model`` is the plant).

    Attributes:
        kp: Output stiffness [1/s^2] (> 0).
        kd: Output damping [1/s] (> 0).
        model: The controller's own model of the robot (the nominal design a builder believes in,
            from :func:`~biped_pin.dynamics.tabulated.tabulate`), or None for the plant's model
            (no model error, the default). With a model, the torque cancels that model's dynamics,
            not the plant's: y'' = -kp y - kd y' + (the model error's residual).
    """

    kp: float = 400.0
    kd: float = 40.0
    model: TabulatedModel | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("kp", "kd"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise BipedPinError(f"controller.{name}: must be a positive number, got {value!r}")
        if self.model is not None and not isinstance(self.model, TabulatedModel):
            raise TypeError(f"controller.model: expected a TabulatedModel (tabulate(walker)), got {self.model!r}")


@dataclass(frozen=True)
class PDControl:
    """u = -Kp y - Kd y' (no model).

    Attributes:
        kp: Proportional gain [N m/rad] (> 0).
        kd: Derivative gain [N m s/rad] (>= 0).
    """

    kp: float = 50.0
    kd: float = 2.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.kp) and self.kp > 0.0):
            raise BipedPinError(f"controller.kp: must be a positive number, got {self.kp!r}")
        if not (math.isfinite(self.kd) and self.kd >= 0.0):
            raise BipedPinError(f"controller.kd: must be a non-negative number, got {self.kd!r}")


@dataclass(frozen=True)
class Passive:
    """No actuation (u = 0), e.g. the passive compass gait."""


Controller = ComputedTorque | PDControl | Passive


def output(constraint: VirtualConstraint, q: np.ndarray, qd: np.ndarray) -> tuple[float, float, float, float]:
    """(y, dy/dt, h_d', h_d'') with y wrapped to [-pi, pi) (q_i is an angle)."""
    h, dh, ddh = constraint.evaluate(float(q[1]))
    y = math.remainder(float(q[0]) - h, 2.0 * math.pi)
    return y, float(qd[0] - dh * qd[1]), dh, ddh


def _affine_terms(
    model: TabulatedModel, q: np.ndarray, qd: np.ndarray, stance: str
) -> tuple[np.ndarray, np.ndarray, Sample]:
    """(a0, b, sample) of qdd = a0 + b u in ``model`` at the state."""
    sample, c_qd, grav, b = model.terms(q, qd, stance)
    d_inv = np.linalg.inv(sample.mass_matrix)
    return -d_inv @ (c_qd + grav), d_inv @ b, sample


def control_torque(
    model: TabulatedModel,
    constraint: VirtualConstraint | None,
    controller: Controller,
    q: np.ndarray,
    qd: np.ndarray,
    stance: str,
) -> tuple[float, np.ndarray, Sample]:
    """Motor torque u [N m], the resulting qdd (2,) and the model sample at the state.

    Raises:
        BipedPinError: the decoupling term (b_1 - h_d' b_2) vanishes (the crank cannot move y).
    """
    a0, bu, sample = _affine_terms(model, q, qd, stance)
    if isinstance(controller, Passive) or constraint is None:
        u = 0.0
    else:
        y, yd, dh, ddh = output(constraint, q, qd)
        if isinstance(controller, PDControl):
            u = -controller.kp * y - controller.kd * yd
        else:
            ca0, cbu = (a0, bu) if controller.model is None else _affine_terms(controller.model, q, qd, stance)[:2]
            lg = cbu[0] - dh * cbu[1]
            if abs(lg) < 1e-12:
                raise BipedPinError(
                    f"computed torque: decoupling term b_1 - h_d' b_2 = {lg:.3g} vanishes at q = {q}; "
                    "the crank cannot steer the output here"
                )
            lf = ca0[0] - dh * ca0[1] - ddh * qd[1] ** 2
            u = (-controller.kp * y - controller.kd * yd - lf) / lg
    return float(u), a0 + bu * u, sample
