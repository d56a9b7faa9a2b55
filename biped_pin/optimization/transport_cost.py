r"""Cost of transport of a gait's full-order orbit: mechanical, and electrical with a stated motor model.

Over one step of length L and duration T of a walker of mass M (with the motor's):

.. math:: c_{mt} = \frac{\int_0^T |u\,\dot q_i|\,dt}{M g L}, \qquad
          c_{et} = \frac{\int_0^T \max(u\,\dot q_i + R\,i^2,\ 0)\,dt}{M g L}, \quad i = \frac{u}{N k_t},

u the crank torque and dq_i its rate (one motor: its shaft power is u dq_i). The electrical one is
a DC motor behind a gear of ratio N (torque u / N and speed N dq_i at the motor): the electrical
power is the shaft power plus the copper loss R i^2, and a driver that cannot regenerate spends
it when it is positive and wastes it when it is negative (no credit for braking). Friction in the
gear, iron losses and the electronics are left out: c_et is a lower bound for that motor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import simpson

from biped_pin.errors import OptimizationError
from biped_pin.optimization.solve import OptimizationResult

__all__ = ["DEFAULT_MOTOR", "MotorModel", "electrical_cost_of_transport", "mechanical_cost_of_transport"]


@dataclass(frozen=True)
class MotorModel:
    """A DC motor behind a gear, for the electrical cost of transport (SI).

    Attributes:
        torque_constant: k_t [N m / A] (at the motor shaft).
        resistance: Winding resistance R [ohm].
        gear_ratio: N, motor turns per crank turn [-].
    """

    torque_constant: float = 0.05
    resistance: float = 0.5
    gear_ratio: float = 50.0

    def __post_init__(self) -> None:
        for name in ("torque_constant", "resistance", "gear_ratio"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not (math.isfinite(value) and value > 0)
            ):
                raise OptimizationError(f"motor.{name}: must be a finite number > 0, got {value!r}")

    def current(self, torque: NDArray[np.float64]) -> NDArray[np.float64]:
        """Winding current [A] for a crank torque [N m]."""
        current: NDArray[np.float64] = np.asarray(torque, float) / (self.gear_ratio * self.torque_constant)
        return current


#: The stated motor of the reports: an illustrative small brushed DC motor behind a 50:1 gear
#: (k_t = 0.05 N m/A, R = 0.5 ohm); not a datasheet. Pass your own motor's figures.
DEFAULT_MOTOR = MotorModel()


def _weight_times_length(result: OptimizationResult) -> float:
    problem = result.problem
    return (result.design().total_mass() + problem.motor_mass) * problem.design.gravity * problem.step_length


def _samples(orbit: object) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None:
    t, u, power = (getattr(orbit, name, None) for name in ("t", "u", "power"))
    if t is None or power is None or len(t) < 3:
        return None
    return np.asarray(t, float), np.asarray(u if u is not None else np.zeros(len(t)), float), np.asarray(power, float)


def mechanical_cost_of_transport(result: OptimizationResult, orbit: object) -> float:
    """int |u dq_i| dt / (M g L) over one step of the full-order orbit [-] (NaN without an orbit)."""
    samples = _samples(orbit)
    if samples is None:
        return math.nan
    t, _, power = samples
    return float(simpson(np.abs(power), x=t)) / _weight_times_length(result)


def electrical_cost_of_transport(result: OptimizationResult, orbit: object, motor: MotorModel = DEFAULT_MOTOR) -> float:
    """int max(u dq_i + R i^2, 0) dt / (M g L) over one step, i = u / (N k_t) [-] (NaN without an orbit)."""
    samples = _samples(orbit)
    if samples is None:
        return math.nan
    t, u, power = samples
    electrical = power + motor.resistance * motor.current(u) ** 2
    return float(simpson(np.maximum(electrical, 0.0), x=t)) / _weight_times_length(result)
