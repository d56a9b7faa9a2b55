"""Accepted physical ranges of every design, gait and command-line quantity (one table).

A value outside its range is not buildable or not meaningful for a planar biped of this kind
(a 10 km link, a negative friction coefficient, a 1e200 rad/s state): it is rejected where it
enters (design and gait files, dataclasses, CLI options) with a one-line error stating the
range, instead of failing later deep in the physics or not at all. The docs' table
"Guarantees" is this table (``tests/test_readme.py`` checks it).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Range:
    """A closed or half-open interval of accepted values.

    Attributes:
        low: Lower bound.
        high: Upper bound.
        unit: SI unit as printed (``""`` for dimensionless).
        what: What the quantity is (for the README table).
        low_open: True when ``low`` itself is excluded.
        integer: True for whole numbers (seeds, counts).
    """

    low: float
    high: float
    unit: str
    what: str
    low_open: bool = False
    integer: bool = False

    def contains(self, value: float) -> bool:
        """True when ``value`` is a finite number inside the range."""
        if not math.isfinite(value):
            return False
        above = value > self.low if self.low_open else value >= self.low
        return above and value <= self.high

    def text(self) -> str:
        """The range as written in messages, e.g. ``(0, 10]`` or ``[0.001, 10] m``."""
        fmt: Callable[[float], str] = (lambda x: f"{int(x)}") if self.integer else (lambda x: f"{x:g}")
        interval = f"{'(' if self.low_open else '['}{fmt(self.low)}, {fmt(self.high)}]"
        return f"{interval} {self.unit}".rstrip()

    def violation(self, value: object) -> str | None:
        """None when ``value`` is accepted, else the reason (for a one-line message)."""
        if isinstance(value, bool) or not isinstance(value, numbers.Real):  # numpy's numbers are Real, its bool not
            return f"must be a number in the range {self.text()}, got {value!r}"
        if self.integer and not float(value).is_integer():
            return f"must be a whole number in the range {self.text()}, got {value!r}"
        if not self.contains(float(value)):
            return f"{value!r} is outside the accepted range {self.text()}"
        return None


#: Every link length of the leg (r_b, r_i, r_5, r_3, r_4, r_m, r_6, r_7, r_9).
LENGTH = Range(1e-3, 10.0, "m", "link length (geometry.*_length)")
#: The driving link's internal angle.
ANGLE = Range(-2 * math.pi, 2 * math.pi, "rad", "alpha_mech")
#: Every link mass ([masses], [inertials.*].mass).
MASS = Range(1e-4, 1000.0, "kg", "link mass")
#: Moment of inertia of a link about its centre of mass.
INERTIA = Range(0.0, 100.0, "kg m^2", "link inertia about its CoM")
#: Each coordinate of a link's centre of mass in its link frame.
COM = Range(-10.0, 10.0, "m", "CoM coordinate in the link frame")
#: Gravitational acceleration.
GRAVITY = Range(0.1, 100.0, "m/s^2", "gravity")
#: Step length of a gait or of ``impact --step-length``.
STEP_LENGTH = Range(0.01, 2.0, "m", "step length")  # a centimetre: below it no step clears the ground
#: Controller gains: kp of computed torque [1/s^2] or PD [N m/rad].
GAIN_KP = Range(0.01, 1e6, "1/s^2 or N m/rad", "controller kp")  # 0.01 1/s^2: a 60 s period, no control
#: Controller gains: kd of computed torque [1/s] or PD [N m s/rad].
GAIN_KD = Range(0.01, 1e4, "1/s or N m s/rad", "controller kd")  # computed torque needs kd > 0
#: Joint angle of a state (q_i, q_m).
JOINT_ANGLE = Range(-100.0, 100.0, "rad", "joint angle of a state")
#: Joint velocity of a state, initial theta_dot.
JOINT_VELOCITY = Range(-1000.0, 1000.0, "rad/s", "joint velocity of a state, initial theta_dot")
#: Coulomb friction coefficient.
FRICTION = Range(0.01, 10.0, "", "friction coefficient mu")  # 0.01: wet ice; below it nothing walks
#: Walking rate (EQ1, speed study).
SPEED = Range(0.001, 10.0, "m/s", "walking rate")  # 1 mm/s: the shortest step at the slowest step rate
#: Step rate (EQ1).
STEP_RATE = Range(0.1, 20.0, "1/s", "step rate")  # a step in at most 10 s (STEP_TIME's top)
#: Step time of ``impact --step-time``.
STEP_TIME = Range(0.05, 10.0, "s", "step time")  # at least 1/20 s (STEP_RATE's top)
#: Peak mechanical power bound (IN2).
POWER = Range(0.01, 1e5, "W", "peak power bound")  # 10 mW
#: Motor + gearhead mass of the motor study.
MOTOR_MASS = Range(0.0, 100.0, "kg", "motor + gearhead mass")
#: Reflected rotor inertia of the motor study.
ROTOR_INERTIA = Range(0.0, 1.0, "kg m^2", "reflected rotor inertia")
#: Margins of the gait problem (``GaitProblem.*_margin``; 0 in the nominal problem).
FRICTION_MARGIN = Range(0.0, 1.0, "", "gait friction margin (of mu)")
NORMAL_FORCE_MARGIN = Range(0.0, 1.0, "", "gait normal-force margin (of the weight)")
IMPULSE_MARGIN = Range(0.0, 1.0, "", "gait impact-impulse margin (of M v)")
CLEARANCE_MARGIN = Range(0.0, 0.1, "m", "gait swing-clearance margin")
POWER_MARGIN = Range(0.0, 0.9, "", "gait power margin (of max_power)")
#: Ground slope of the compass gait.
SLOPE_DEG = Range(-30.0, 30.0, "deg", "ground slope")
#: Random seeds (numpy accepts 0 .. 2^32 - 1 everywhere).
SEED = Range(0, 2**32 - 1, "", "random seed", integer=True)
#: Steps of a walk (simulate, stability, view, animate).
STEPS = Range(1, 1000, "", "steps walked", integer=True)
#: SLSQP iterations per start.
ITERATIONS = Range(1, 10000, "", "optimiser iterations per start", integer=True)
#: Seeded starts of the optimiser.
STARTS = Range(1, 100, "", "optimiser starts", integer=True)
#: Bezier degree of h_d in the optimiser.
DEGREE = Range(1, 12, "", "Bezier degree of h_d", integer=True)
#: TCP port of the live viewer.
PORT = Range(1, 65535, "", "viewer web port", integer=True)

#: Limit on a synthesis fit's RMS angle error (``synth --max-rms-deg``).
FIT_ERROR_DEG = Range(0.001, 180.0, "deg", "synthesis RMS error limit")  # below a fit's resolution
#: Bound on the body's mounting pitch in synthesis (``synth --max-body-pitch-deg``).
BODY_PITCH_DEG = Range(0.01, 180.0, "deg", "body mounting pitch bound")

#: Every range, in the docs' order.
ALL: dict[str, Range] = {
    name: value for name, value in dict(globals()).items() if isinstance(value, Range) and name.isupper()
}
