"""The reduced-to-joint map: (q_i, q_m) to the values and rates of the generated URDF's joints.

The biped's open tree (see :mod:`biped_pin.model.urdf`) has a planar base (x, z, pitch), one
crank joint and per leg a hip, a knee and the two coupler joints at the cuts' far sides; the
leg model has only the right leg's crank and joints. Every joint value is an analytical
function of the crank angle (the loops close by circle intersections) and, for the biped, of
the stance femur's angle: :func:`joint_coordinates` evaluates them with their derivatives.
Names and offsets are written here once, for the exporter and the assembly alike.
"""

from __future__ import annotations

import cmath
import math
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from biped_pin.conventions import LEG_NAMES, wrap_angle
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.kinematics import leg_kinematics, stance_leg_kinematics
from biped_pin.mechanism.kinematics_scalar import leg_kinematics_scalar

Kind = Literal["biped", "leg"]


#: Offset of each leg's crank angle from the ``crank`` joint [rad] (CC3).
LEG_CRANK_OFFSET: dict[str, float] = {"right": 0.0, "left": math.pi}


#: Joints of the planar base, in tree order (biped only).
BASE_JOINTS: tuple[str, str, str] = ("base_x", "base_z", "base_pitch")


#: The motor-driven joint.
ACTUATED_JOINT: str = "crank"


def leg_joint_names(leg: str) -> dict[str, str]:
    """URDF joint names of one leg keyed by role (hip, knee, femur_coupler, tibia_coupler)."""
    return {role: f"{leg}_{role}" for role in ("hip", "knee", "femur_coupler", "tibia_coupler")}


def legs_of(kind: Kind) -> tuple[str, ...]:
    """Legs present in a model: both for a biped, the right one for a leg model."""
    return LEG_NAMES if kind == "biped" else (LEG_NAMES[0],)


def joint_coordinates(
    geometry: LegGeometry,
    q_i: ArrayLike,
    q_m: ArrayLike | None = None,
    *,
    stance: str = "right",
    stance_foot: tuple[float, float] = (0.0, 0.0),
    kind: Kind = "biped",
) -> tuple[dict[str, NDArray[np.float64]], dict[str, NDArray[np.float64]]]:
    """URDF joint values and their derivatives from the reduced coordinates, analytically.

    Vectorised: ``q_i`` and ``q_m`` broadcast to a common shape S.

    Args:
        geometry: The legs.
        q_i: Body-relative crank angle of the stance leg [rad] (for a leg model: of the leg).
        q_m: Absolute angle of the stance femur [rad] (biped only; ignored for a leg).
        stance: Stance leg, "right" or "left". With "left" the crank joint is ``q_i - pi``.
        stance_foot: World (x, z) of the stance foot [m] (biped only).
        kind: "biped" or "leg".

    Returns:
        ``(values, rates)``: joint name -> value, shape S [rad or m] (angles wrapped to
        [-pi, pi)), and joint name -> d value / d(q_i, q_m), shape S + (2,) for a biped,
        S + (1,) for a leg.
    """
    if stance not in LEG_NAMES:
        raise ValueError(f"stance must be one of {LEG_NAMES}, got {stance!r}")
    values: dict[str, NDArray[np.float64]] = {}
    rates: dict[str, NDArray[np.float64]] = {}
    if kind == "biped":
        if q_m is None:
            raise ValueError("a biped configuration needs the stance femur angle q_m")
        q_i, q_m = np.broadcast_arrays(np.asarray(q_i, float), np.asarray(q_m, float))
        st = stance_leg_kinematics(geometry, q_i, q_m, stance_foot)
        origin, jac = st.points["O"], st.point_jacobians["O"]
        values.update(base_x=origin[..., 0], base_z=origin[..., 1], base_pitch=np.asarray(wrap_angle(st.body_pitch)))
        rates.update(base_x=jac[..., 0, :], base_z=jac[..., 1, :], base_pitch=st.body_pitch_gradient)
        crank = q_i - LEG_CRANK_OFFSET[stance]
    elif kind == "leg":
        if stance != LEG_NAMES[0]:
            raise ValueError(f"a leg model has only the {LEG_NAMES[0]!r} leg, got stance={stance!r}")
        crank = np.asarray(q_i, float)
    else:
        raise ValueError(f"kind must be 'biped' or 'leg', got {kind!r}")
    unit = np.eye(2 if kind == "biped" else 1)[0]
    values[ACTUATED_JOINT] = np.asarray(wrap_angle(crank))
    rates[ACTUATED_JOINT] = np.ones_like(crank)[..., None] * unit
    for leg in legs_of(kind):
        lk = leg_kinematics(geometry, crank + LEG_CRANK_OFFSET[leg])
        a, r = lk.angles, lk.angle_rates
        names = leg_joint_names(leg)
        joint_angles = {
            "hip": (a["femur"], r["femur"]),
            "knee": (a["tibia"] - a["femur"], r["tibia"] - r["femur"]),
            "femur_coupler": (a["femur_coupler"] - crank, r["femur_coupler"] - 1.0),
            "tibia_coupler": (a["tibia_coupler"] - crank, r["tibia_coupler"] - 1.0),
        }
        for role, (value, rate) in joint_angles.items():
            values[names[role]] = np.asarray(wrap_angle(value))
            rates[names[role]] = np.asarray(rate)[..., None] * unit
    return values, rates


class ScalarJointMap(NamedTuple):
    """:func:`joint_coordinates` of a biped at one state, as plain numbers (see :func:`biped_joint_coordinates_scalar`).

    Attributes:
        values: Joint name -> value [rad or m]; real parts are the values (angles *not* wrapped).
        rates: Joint name -> (d/dq_i, d/dq_m) of the value.
        regular: Both loops of both legs close with transmission-angle sines >= ``min_sin``
            (else the values are meaningless: use :func:`joint_coordinates`, which raises).
    """

    values: dict[str, complex]
    rates: dict[str, tuple[complex, complex]]
    regular: bool


def biped_joint_coordinates_scalar(
    geometry: LegGeometry,
    q_i: complex,
    q_m: complex,
    stance: str = "right",
    stance_foot: tuple[float, float] = (0.0, 0.0),
    min_sin: float = 1e-6,
) -> ScalarJointMap:
    """:func:`joint_coordinates` (biped) at one state without arrays: the fast path of the exact dynamics.

    Same formulas on :func:`~biped_pin.mechanism.kinematics_scalar.leg_kinematics_scalar`; complex
    (q_i, q_m) give a complex step of the values and rates (``tests/test_fast_dynamics.py``
    compares both with :func:`joint_coordinates` to 1e-12).
    """
    offset = LEG_CRANK_OFFSET[stance]
    crank = q_i - offset
    legs = {leg: leg_kinematics_scalar(geometry, crank + LEG_CRANK_OFFSET[leg]) for leg in LEG_NAMES}
    st = legs[stance]
    pitch = q_m - st.femur
    gi = -st.femur_rate  # d pitch / d q_i (d pitch / d q_m = 1)
    c, s = cmath.cos(pitch), cmath.sin(pitch)
    # O = foot + R(pitch) (-P); d/dpitch R v = R(pitch + pi/2) v.
    px, py = -st.foot[0], -st.foot[1]
    rx, ry = c * px - s * py, s * px + c * py
    dpx, dpy = -st.foot_rate[0], -st.foot_rate[1]
    values: dict[str, complex] = {
        BASE_JOINTS[0]: stance_foot[0] + rx,
        BASE_JOINTS[1]: stance_foot[1] + ry,
        BASE_JOINTS[2]: pitch,
        ACTUATED_JOINT: crank,
    }
    rates: dict[str, tuple[complex, complex]] = {
        BASE_JOINTS[0]: (-ry * gi + c * dpx - s * dpy, -ry),
        BASE_JOINTS[1]: (rx * gi + s * dpx + c * dpy, rx),
        BASE_JOINTS[2]: (gi, 1.0),
        ACTUATED_JOINT: (1.0, 0.0),
    }
    regular = True
    for leg, lk in legs.items():
        regular = regular and min(lk.margin_femur, lk.margin_tibia) > 0.0
        regular = regular and min(abs(lk.sin_femur), abs(lk.sin_tibia)) >= min_sin
        names = leg_joint_names(leg)
        values[names["hip"]] = lk.femur
        values[names["knee"]] = lk.tibia - lk.femur
        values[names["femur_coupler"]] = lk.femur_coupler - crank
        values[names["tibia_coupler"]] = lk.tibia_coupler - crank
        rates[names["hip"]] = (lk.femur_rate, 0.0)
        rates[names["knee"]] = (lk.tibia_rate - lk.femur_rate, 0.0)
        rates[names["femur_coupler"]] = (lk.femur_coupler_rate - 1.0, 0.0)
        rates[names["tibia_coupler"]] = (lk.tibia_coupler_rate - 1.0, 0.0)
    return ScalarJointMap(values, rates, regular)
