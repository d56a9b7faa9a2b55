"""The scalar fast path of :func:`~biped_pin.mechanism.kinematics.leg_kinematics`: one crank angle, no arrays.

The same closed form (loops (14) and (16), implicit differentiation) written for a float or a
complex crank angle (complex step), about 30x cheaper per call than the vectorised version.
"""

from __future__ import annotations

import cmath
import math
from typing import NamedTuple

from biped_pin.mechanism.geometry import LegGeometry


class ScalarLeg(NamedTuple):
    """:func:`leg_kinematics` at one crank angle, as plain numbers (float, or complex for a complex step).

    Angles are body-frame link angles [rad], rates their derivatives d/dq_i [-]; ``foot`` and
    ``foot_rate`` are P and dP/dq_i [m, m/rad]; ``sin_femur``, ``sin_tibia`` the loops'
    transmission-angle sines and ``margin_femur``, ``margin_tibia`` their closure margins h^2
    (real parts; negative: the loop is open).
    """

    femur: complex
    femur_coupler: complex
    tibia: complex
    tibia_coupler: complex
    femur_rate: complex
    femur_coupler_rate: complex
    tibia_rate: complex
    tibia_coupler_rate: complex
    foot: tuple[complex, complex]
    foot_rate: tuple[complex, complex]
    sin_femur: float
    sin_tibia: float
    margin_femur: float
    margin_tibia: float


def atan2_c(y: complex, x: complex) -> complex:
    """atan2 continued to complex arguments to first order in their imaginary parts (complex step)."""
    yr, xr = y.real, x.real
    return complex(math.atan2(yr, xr), (xr * y.imag - yr * x.imag) / (xr * xr + yr * yr))


def _circle_point(
    x1: complex, y1: complex, r1: float, x2: complex, y2: complex, r2: float, branch: int
) -> tuple[complex, complex, float]:
    """Scalar :func:`circle_intersection`: the point (x, y) and the margin h^2."""
    dx, dy = x2 - x1, y2 - y1
    dist = cmath.sqrt(dx * dx + dy * dy)
    a = (r1 * r1 - r2 * r2 + dist * dist) / (2.0 * dist)
    h2 = r1 * r1 - a * a
    ux, uy = dx / dist, dy / dist
    h = cmath.sqrt(h2) * branch
    return x1 + a * ux - h * uy, y1 + a * uy + h * ux, h2.real


def leg_kinematics_scalar(g: LegGeometry, q: complex) -> ScalarLeg:
    """:func:`leg_kinematics` at one crank angle ``q`` [rad] without arrays (about 30x cheaper per call, measured).

    The same closed form (loops (14) and (16), implicit differentiation), written for a scalar;
    complex ``q`` gives a complex step: ``Im f(q + i h) / h = f'(q)`` to round-off. It checks
    nothing: the caller inspects the margins and sines (:func:`leg_kinematics` raises instead).
    """
    q = complex(q)
    cq, sq = cmath.cos(q), cmath.sin(q)
    ca, sa = cmath.cos(q + g.alpha_mech), cmath.sin(q + g.alpha_mech)
    cx, cy = g.crank_length * cq, g.crank_length * sq
    ex, ey = g.crank_arm_length * ca, g.crank_arm_length * sa
    rb = g.body_length
    dx, dy, margin_f = _circle_point(rb, 0.0, g.femur_lever_length, cx, cy, g.femur_coupler_length, g.femur_branch)
    femur = atan2_c(dy, dx - rb)
    cf, sf = cmath.cos(femur), cmath.sin(femur)
    kx, ky = rb + g.femur_length * cf, g.femur_length * sf
    fx, fy, margin_t = _circle_point(kx, ky, g.tibia_lever_length, ex, ey, g.tibia_coupler_length, g.tibia_branch)
    tibia = atan2_c(ky - fy, kx - fx)
    ct, st = cmath.cos(tibia), cmath.sin(tibia)
    femur_coupler = atan2_c(dy - cy, dx - cx)
    tibia_coupler = atan2_c(fy - ey, fx - ex)
    # Femur loop: r_4 e'(th_m) dth_m - r_3 e'(th_3) dth_3 = dC/dq (e'(a) = (-sin a, cos a)).
    dcx, dcy = -cy, cx
    dex, dey = -ey, ex
    a1x, a1y = -g.femur_lever_length * sf, g.femur_lever_length * cf
    a2x, a2y = g.femur_coupler_length * cmath.sin(femur_coupler), -g.femur_coupler_length * cmath.cos(femur_coupler)
    det = a1x * a2y - a1y * a2x
    femur_rate = (dcx * a2y - dcy * a2x) / det
    femur_coupler_rate = (a1x * dcy - a1y * dcx) / det
    # Tibia loop: r_6 e'(th_6) dth_6 + r_7 e'(th_9) dth_9 = dK/dq - dE/dq.
    dkx, dky = -g.femur_length * sf * femur_rate, g.femur_length * cf * femur_rate
    b1x, b1y = -g.tibia_coupler_length * cmath.sin(tibia_coupler), g.tibia_coupler_length * cmath.cos(tibia_coupler)
    b2x, b2y = -g.tibia_lever_length * st, g.tibia_lever_length * ct
    rx, ry = dkx - dex, dky - dey
    det_t = b1x * b2y - b1y * b2x
    tibia_coupler_rate = (rx * b2y - ry * b2x) / det_t
    tibia_rate = (b1x * ry - b1y * rx) / det_t
    rt = g.tibia_length
    return ScalarLeg(
        femur=femur,
        femur_coupler=femur_coupler,
        tibia=tibia,
        tibia_coupler=tibia_coupler,
        femur_rate=femur_rate,
        femur_coupler_rate=femur_coupler_rate,
        tibia_rate=tibia_rate,
        tibia_coupler_rate=tibia_coupler_rate,
        foot=(kx + rt * ct, ky + rt * st),
        foot_rate=(dkx - rt * st * tibia_rate, dky + rt * ct * tibia_rate),
        sin_femur=(det / (g.femur_lever_length * g.femur_coupler_length)).real,
        sin_tibia=(det_t / (g.tibia_coupler_length * g.tibia_lever_length)).real,
        margin_femur=margin_f,
        margin_tibia=margin_t,
    )
