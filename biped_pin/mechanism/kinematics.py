r"""Analytical position and velocity kinematics of the six-link leg (constraint CK5).

Every joint position and link angle is a closed-form function of the body-relative crank
angle ``q_i`` (two circle-circle intersections, loops (14) and (16) of the paper), with its
first derivative from implicit differentiation of the loop equations. Two parameterisations:

* body-based (:func:`leg_kinematics`): points in the body frame (origin O, +x towards B);
* femur-based (:func:`stance_leg_kinematics`): points in the world frame with the stance foot
  at a given point and the femur at the absolute angle ``q_m``; the body pitch is
  ``q_b = q_m - theta_m(q_i)``.

Functions are vectorised over the crank angle (any shape). Frames and branches are defined
in :mod:`biped_pin.conventions`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from biped_pin._common import readonly
from biped_pin.conventions import rotate
from biped_pin.errors import LinkageAssemblyError, SingularConfigurationError
from biped_pin.mechanism.geometry import LegGeometry

FloatArray = NDArray[np.float64]

#: Joint points of one leg, body frame: O crank pivot, B hip, C and E on the crank, D femur
#: coupler/femur joint, K knee, F tibia coupler/tibia joint, P foot.
POINT_NAMES: tuple[str, ...] = ("O", "B", "C", "D", "E", "F", "K", "P")

#: Link angles of one leg (paper symbols theta_i, theta_5, theta_3, theta_m, theta_6, theta_9).
ANGLE_NAMES: tuple[str, ...] = ("crank", "crank_arm", "femur_coupler", "femur", "tibia_coupler", "tibia")

#: Smallest |sin| of a loop's transmission angle accepted as non-singular.
SINGULAR_SIN_TOL: float = 1e-9


def unit(angle: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(angle), np.sin(angle)], axis=-1)


def _unit_rate(angle: np.ndarray) -> np.ndarray:
    """d/d angle of the unit vector: (-sin, cos)."""
    return np.stack([-np.sin(angle), np.cos(angle)], axis=-1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    result: np.ndarray = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return result


def circle_intersection(
    center1: np.ndarray, radius1: float | np.ndarray, center2: np.ndarray, radius2: float | np.ndarray, branch: int
) -> tuple[np.ndarray, np.ndarray]:
    """Intersection of two circles, vectorised over the centres ``(..., 2)``.

    Args:
        center1: First centre (..., 2) [m].
        radius1: First radius [m].
        center2: Second centre (..., 2) [m].
        radius2: Second radius [m].
        branch: +1 for the point left of the directed line centre1 -> centre2, -1 right.

    Returns:
        The point (..., 2) [m] (NaN where the circles do not meet) and the closure margin
        (...,) [m^2]: ``h^2`` of the intersection's half-chord, negative where they do not meet.
    """
    d = center2 - center1
    dist = np.linalg.norm(d, axis=-1)
    safe = np.where(dist > 0.0, dist, 1.0)
    a = (radius1**2 - radius2**2 + dist**2) / (2.0 * safe)
    h2 = np.where(dist > 0.0, radius1**2 - a**2, -1.0)
    u = d / safe[..., None]
    n = np.stack([-u[..., 1], u[..., 0]], axis=-1)
    with np.errstate(invalid="ignore"):
        h = np.sqrt(h2)
    point = center1 + a[..., None] * u + branch * h[..., None] * n
    return point, h2


@dataclass(frozen=True)
class LegKinematics:
    """Positions, link angles and their crank-angle derivatives of one leg, body frame.

    Attributes:
        crank_angle: Body-relative crank angles q_i, shape S [rad].
        points: Joint positions keyed by :data:`POINT_NAMES`, shape S + (2,) [m].
        point_rates: d point / d q_i, shape S + (2,) [m/rad].
        angles: Link angles keyed by :data:`ANGLE_NAMES`, shape S [rad], body frame.
        angle_rates: d angle / d q_i, shape S [-].
    """

    crank_angle: FloatArray
    points: Mapping[str, FloatArray]
    point_rates: Mapping[str, FloatArray]
    angles: Mapping[str, FloatArray]
    angle_rates: Mapping[str, FloatArray]


#: What to change when a loop does not close (the message of a LinkageAssemblyError).
_FEMUR_LOOP_HINT = (
    "Change r_i, r_3 or r_4 (crank_length, femur_coupler_length, femur_lever_length) so "
    "that |r_3 - r_4| <= |C - B| <= r_3 + r_4 at every crank angle (a Grashof crank needs "
    "r_i + max <= the sum of the other two)."
)
_TIBIA_LOOP_HINT = (
    "Change r_5, r_6, r_7, r_m or alpha_mech (crank_arm_length, tibia_coupler_length, "
    "tibia_lever_length, femur_length) so that |r_6 - r_7| <= |K - E| <= r_6 + r_7 "
    "over the whole crank turn."
)


def solve_loops(
    g: LegGeometry, q: np.ndarray
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """Positions and angles; returns also the two loops' closure margins (h^2)."""
    shape = q.shape
    origin = np.zeros(shape + (2,))
    hip = np.broadcast_to(np.array([g.body_length, 0.0]), shape + (2,))
    crank_arm_angle = q + g.alpha_mech
    c = g.crank_length * unit(q)
    e = g.crank_arm_length * unit(crank_arm_angle)
    d, margin_femur = circle_intersection(hip, g.femur_lever_length, c, g.femur_coupler_length, g.femur_branch)
    femur_angle = np.arctan2(d[..., 1] - hip[..., 1], d[..., 0] - hip[..., 0])
    knee = hip + g.femur_length * unit(femur_angle)
    f, margin_tibia = circle_intersection(knee, g.tibia_lever_length, e, g.tibia_coupler_length, g.tibia_branch)
    tibia_angle = np.arctan2(knee[..., 1] - f[..., 1], knee[..., 0] - f[..., 0])
    foot = knee + g.tibia_length * unit(tibia_angle)
    femur_coupler_angle = np.arctan2(d[..., 1] - c[..., 1], d[..., 0] - c[..., 0])
    tibia_coupler_angle = np.arctan2(f[..., 1] - e[..., 1], f[..., 0] - e[..., 0])
    points = {"O": origin, "B": np.array(hip), "C": c, "D": d, "E": e, "F": f, "K": knee, "P": foot}
    angles = {
        "crank": np.array(q, dtype=float),
        "crank_arm": crank_arm_angle,
        "femur_coupler": femur_coupler_angle,
        "femur": femur_angle,
        "tibia_coupler": tibia_coupler_angle,
        "tibia": tibia_angle,
    }
    return points, angles, margin_femur, margin_tibia


def _raise_if_open(
    g: LegGeometry, q: np.ndarray, points: dict[str, np.ndarray], margin_femur: np.ndarray, margin_tibia: np.ndarray
) -> None:
    loops = (
        (
            "femur",
            margin_femur,
            ("C", "B"),
            {
                "r_3 (femur_coupler_length)": g.femur_coupler_length,
                "r_4 (femur_lever_length)": g.femur_lever_length,
            },
            {"r_i (crank_length)": g.crank_length, "r_b (body_length)": g.body_length},
            _FEMUR_LOOP_HINT,
        ),
        (
            "tibia",
            margin_tibia,
            ("K", "E"),
            {
                "r_6 (tibia_coupler_length)": g.tibia_coupler_length,
                "r_7 (tibia_lever_length)": g.tibia_lever_length,
            },
            {"r_5 (crank_arm_length)": g.crank_arm_length, "r_m (femur_length)": g.femur_length},
            _TIBIA_LOOP_HINT,
        ),
    )
    for loop, margin, (a, b), sides, drivers, hint in loops:
        bad = ~(margin >= 0.0)
        if np.any(bad):
            k = np.flatnonzero(bad.ravel())[0]
            dist = float(np.linalg.norm((points[a] - points[b]).reshape(-1, 2)[k]))
            lengths = {**sides, f"|{a} - {b}|": dist, **drivers}
            raise LinkageAssemblyError(loop, float(q.ravel()[k]), lengths, hint)


def _femur_loop_rates(
    g: LegGeometry, q: np.ndarray, angles: dict[str, np.ndarray]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(dC/dq, dth_m/dq, dth_3/dq) from the femur loop: r_4 e'(th_m) dth_m - r_3 e'(th_3) dth_3 = dC/dq.

    Raises:
        SingularConfigurationError: The loop is at a toggle (r_3 and r_4 collinear).
    """
    dc = g.crank_length * _unit_rate(q)
    a1 = g.femur_lever_length * _unit_rate(angles["femur"])
    a2 = -g.femur_coupler_length * _unit_rate(angles["femur_coupler"])
    det = _cross(a1, a2)
    sin_femur = det / (g.femur_lever_length * g.femur_coupler_length)
    if np.any(np.abs(sin_femur) < SINGULAR_SIN_TOL):
        k = int(np.argmin(np.abs(sin_femur).ravel()))
        raise SingularConfigurationError(
            f"femur loop at a toggle position at crank angle q_i = {q.ravel()[k]:.6g} rad: r_3 and r_4 "
            "are collinear, the crank cannot drive the femur there. Change r_i, r_3 or r_4."
        )
    return dc, _cross(dc, a2) / det, _cross(a1, dc) / det


def leg_kinematics(geometry: LegGeometry, crank_angle: ArrayLike) -> LegKinematics:
    r"""Body-frame kinematics of one leg at the crank angle(s) ``q_i``.

    Rates follow from differentiating loop (14), ``r_b + r_4 = r_i + r_3``:
    :math:`r_4 \dot e(\theta_4) \dot\theta_4 - r_3 \dot e(\theta_3)\dot\theta_3 = \dot C`,
    and loop (16), ``r_5 + r_6 + r_7 = r_b + r_m``, each a 2x2 linear system whose
    determinant is ``r r' sin`` of the loop's transmission angle.

    Args:
        geometry: The leg.
        crank_angle: Body-relative crank angle(s) q_i [rad], any shape S.

    Returns:
        The leg's points, angles and their derivatives with respect to q_i.

    Raises:
        LinkageAssemblyError: A loop cannot close at some crank angle (names it and the lengths).
        SingularConfigurationError: A loop is at a toggle (transmission angle 0 or pi).
    """
    g = geometry
    q = np.asarray(crank_angle, dtype=float)
    if not np.all(np.isfinite(q)):
        raise ValueError(f"crank angle must be finite, got {crank_angle!r}")
    points, angles, margin_femur, margin_tibia = solve_loops(g, q)
    _raise_if_open(g, q, points, margin_femur, margin_tibia)

    dc, femur_rate, femur_coupler_rate = _femur_loop_rates(g, q, angles)
    de = g.crank_arm_length * _unit_rate(q + g.alpha_mech)

    # Tibia loop: r_6 e'(th_6) dth_6 + r_7 e'(th_9) dth_9 = dK/dq - dE/dq.
    dk = g.femur_length * _unit_rate(angles["femur"]) * femur_rate[..., None]
    b1 = g.tibia_coupler_length * _unit_rate(angles["tibia_coupler"])
    b2 = g.tibia_lever_length * _unit_rate(angles["tibia"])
    rhs = dk - de
    det_t = _cross(b1, b2)
    sin_tibia = det_t / (g.tibia_coupler_length * g.tibia_lever_length)
    if np.any(np.abs(sin_tibia) < SINGULAR_SIN_TOL):
        k = int(np.argmin(np.abs(sin_tibia).ravel()))
        raise SingularConfigurationError(
            f"tibia loop at a toggle position at crank angle q_i = {q.ravel()[k]:.6g} rad: r_6 and r_7 "
            "are collinear. Change r_5, r_6, r_7 or alpha_mech."
        )
    tibia_coupler_rate = _cross(rhs, b2) / det_t
    tibia_rate = _cross(b1, rhs) / det_t

    ones = np.ones_like(q)
    angle_rates = {
        "crank": ones,
        "crank_arm": ones,
        "femur_coupler": femur_coupler_rate,
        "femur": femur_rate,
        "tibia_coupler": tibia_coupler_rate,
        "tibia": tibia_rate,
    }
    zeros2 = np.zeros(q.shape + (2,))
    point_rates = {
        "O": zeros2,
        "B": zeros2,
        "C": dc,
        "D": g.femur_lever_length * _unit_rate(angles["femur"]) * femur_rate[..., None],
        "E": de,
        "F": dk - g.tibia_lever_length * _unit_rate(angles["tibia"]) * tibia_rate[..., None],
        "K": dk,
        "P": dk + g.tibia_length * _unit_rate(angles["tibia"]) * tibia_rate[..., None],
    }
    return LegKinematics(
        crank_angle=readonly(q),
        points=MappingProxyType({k: readonly(v) for k, v in points.items()}),
        point_rates=MappingProxyType({k: readonly(v) for k, v in point_rates.items()}),
        angles=MappingProxyType({k: readonly(v) for k, v in angles.items()}),
        angle_rates=MappingProxyType({k: readonly(v) for k, v in angle_rates.items()}),
    )


@dataclass(frozen=True)
class StanceLegKinematics:
    """World-frame kinematics of the stance leg in the femur-based parameterisation.

    Attributes:
        crank_angle: q_i, shape S [rad].
        femur_angle: q_m, the femur's absolute angle, shape S [rad].
        body_pitch: q_b = q_m - theta_m(q_i), the angle of O->B in the world, shape S [rad].
        body_pitch_gradient: d q_b / d(q_i, q_m), shape S + (2,).
        points: World joint positions, shape S + (2,) [m] (paper (x, y) = 3-D (x, z)).
        point_jacobians: d point / d(q_i, q_m), shape S + (2, 2): [..., row xy, column q].
        angles: World link angles, shape S [rad].
    """

    crank_angle: FloatArray
    femur_angle: FloatArray
    body_pitch: FloatArray
    body_pitch_gradient: FloatArray
    points: Mapping[str, FloatArray]
    point_jacobians: Mapping[str, FloatArray]
    angles: Mapping[str, FloatArray]


def stance_leg_kinematics(
    geometry: LegGeometry, crank_angle: ArrayLike, femur_angle: ArrayLike, foot_position: ArrayLike = (0.0, 0.0)
) -> StanceLegKinematics:
    """World kinematics of a leg standing on ``foot_position`` with femur angle ``q_m``.

    Args:
        geometry: The leg.
        crank_angle: Body-relative crank angle(s) q_i [rad].
        femur_angle: Absolute femur angle(s) q_m [rad], broadcastable with ``crank_angle``.
        foot_position: World position (x, y) of the stance foot [m].

    Returns:
        World points and their Jacobians with respect to (q_i, q_m).
    """
    q_i, q_m = np.broadcast_arrays(np.asarray(crank_angle, float), np.asarray(femur_angle, float))
    leg = leg_kinematics(geometry, q_i)
    pitch = q_m - leg.angles["femur"]
    pitch_grad = np.stack([-leg.angle_rates["femur"], np.ones_like(q_m)], axis=-1)
    foot = np.asarray(foot_position, float)
    points, jacobians = {}, {}
    for name in POINT_NAMES:
        rel = leg.points[name] - leg.points["P"]
        rel_rate = leg.point_rates[name] - leg.point_rates["P"]
        world = foot + rotate(pitch, rel)
        # d/dq_b of R(q_b) v = R(q_b + pi/2) v.
        d_pitch = rotate(pitch + 0.5 * np.pi, rel)
        jac = d_pitch[..., :, None] * pitch_grad[..., None, :]
        jac[..., :, 0] += rotate(pitch, rel_rate)
        points[name] = readonly(world)
        jacobians[name] = readonly(jac)
    angles = {k: readonly(v + pitch) for k, v in leg.angles.items()}
    return StanceLegKinematics(
        crank_angle=readonly(q_i),
        femur_angle=readonly(q_m),
        body_pitch=readonly(pitch),
        body_pitch_gradient=readonly(pitch_grad),
        points=MappingProxyType(points),
        point_jacobians=MappingProxyType(jacobians),
        angles=MappingProxyType(angles),
    )
