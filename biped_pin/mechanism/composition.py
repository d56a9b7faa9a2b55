r"""Biped composition (paper Sec. II-B.2, CC1-CC5): two identical legs pi apart, one body.

The stance leg is parameterised by ``(q_i, q_m)`` (CC4); the swing leg by ``q_i + pi`` and
the shared body (CC5), whose pitch is ``q_b = q_m - theta_m(q_i)``. The biped's world
configuration is therefore a function of the stance leg's ``(q_i, q_m)`` only.

Level double support: at the end of a step both feet touch level ground, the stance foot
behind and the swing foot ahead. For a pre-impact crank angle ``q_i^-`` the body pitch that
levels the feet, the step length, ``theta^-`` (stance femur) and ``theta^+`` (swing femur,
the next step's stance femur) follow in closed form. A step runs from
``(q_i^+, theta^+) = (q_i^- + pi, theta^+)`` to ``(q_i^-, theta^-)`` with the crank turning
clockwise (q_i decreasing by pi) and ``theta`` decreasing for forward (+x) walking.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from biped_pin import ranges
from biped_pin._checks import NUMBER, door
from biped_pin._common import readonly
from biped_pin.conventions import rotate
from biped_pin.errors import BipedPinError
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.kinematics import POINT_NAMES, StanceLegKinematics, leg_kinematics, stance_leg_kinematics

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BipedKinematics:
    """World kinematics of both legs for the stance leg's ``(q_i, q_m)``.

    Attributes:
        stance: The stance leg (femur-based parameterisation, foot at ``stance_foot``).
        swing_points: Swing-leg joint positions, world, shape S + (2,) [m].
        swing_point_jacobians: d swing point / d(q_i, q_m), shape S + (2, 2).
        swing_angles: Swing-leg world link angles, shape S [rad].
    """

    stance: StanceLegKinematics
    swing_points: Mapping[str, FloatArray]
    swing_point_jacobians: Mapping[str, FloatArray]
    swing_angles: Mapping[str, FloatArray]

    @property
    def body_pitch(self) -> FloatArray:
        """Body pitch q_b (angle of O->B in the world) [rad]."""
        return self.stance.body_pitch

    @property
    def swing_foot(self) -> FloatArray:
        """Swing foot position (..., 2) [m]."""
        return self.swing_points["P"]


def biped_kinematics(
    geometry: LegGeometry, crank_angle: ArrayLike, femur_angle: ArrayLike, stance_foot: ArrayLike = (0.0, 0.0)
) -> BipedKinematics:
    """Both legs in the world for the stance leg's crank angle ``q_i`` and femur angle ``q_m``.

    Args:
        geometry: The (identical) legs.
        crank_angle: Stance-leg body-relative crank angle q_i [rad]; the swing leg's is q_i + pi.
        femur_angle: Stance femur absolute angle q_m [rad].
        stance_foot: World position of the stance foot (x, y) [m].
    """
    stance = stance_leg_kinematics(geometry, crank_angle, femur_angle, stance_foot)
    q_i = stance.crank_angle
    swing = leg_kinematics(geometry, q_i + math.pi)
    pitch = stance.body_pitch
    origin = stance.points["O"]
    origin_jac = stance.point_jacobians["O"]
    points, jacobians = {}, {}
    for name in POINT_NAMES:
        p = swing.points[name]
        points[name] = readonly(origin + rotate(pitch, p))
        d_pitch = rotate(pitch + 0.5 * math.pi, p)
        jac = origin_jac + d_pitch[..., :, None] * stance.body_pitch_gradient[..., None, :]
        jac[..., :, 0] += rotate(pitch, swing.point_rates[name])
        jacobians[name] = readonly(jac)
    angles = {k: readonly(v + pitch) for k, v in swing.angles.items()}
    return BipedKinematics(stance, MappingProxyType(points), MappingProxyType(jacobians), MappingProxyType(angles))


@dataclass(frozen=True)
class DoubleSupport:
    """The level double-support configuration at the end of a step (pre-impact labels).

    Attributes:
        crank_angle_minus: Stance crank angle at impact q_i^- [rad].
        crank_angle_plus: Next step's initial stance crank angle q_i^+ = q_i^- + pi (wrapped) [rad].
        theta_minus: Stance femur absolute angle at impact theta^- [rad].
        theta_plus: Swing femur absolute angle at impact = next stance femur's theta^+ [rad].
        body_pitch: Body pitch q_b levelling the feet [rad].
        step_length: Horizontal distance from the stance foot to the swing foot [m] (> 0).
        hip_height: Height of the hip pivot B above the ground [m].
        crank_height: Height of the crank pivot O above the ground [m].
    """

    crank_angle_minus: float
    crank_angle_plus: float
    theta_minus: float
    theta_plus: float
    body_pitch: float
    step_length: float
    hip_height: float
    crank_height: float

    @property
    def is_upright(self) -> bool:
        """True when the body is above both feet (hip and crank pivot above the ground)."""
        return self.hip_height > 0.0 and self.crank_height > 0.0


def double_support(geometry: LegGeometry, crank_angle_minus: float) -> DoubleSupport:
    """Level double support with the stance crank at ``q_i^-``: both feet on the ground.

    The body pitch rotates the body-frame vector from the stance foot to the swing foot onto
    the world +x axis (swing foot ahead).
    """
    q = float(crank_angle_minus)
    stance = leg_kinematics(geometry, q)
    swing = leg_kinematics(geometry, q + math.pi)
    d = swing.points["P"] - stance.points["P"]
    pitch = -math.atan2(d[1], d[0])
    rel_hip = rotate(np.asarray(pitch), stance.points["B"] - stance.points["P"])
    rel_crank = rotate(np.asarray(pitch), stance.points["O"] - stance.points["P"])
    q_plus = math.remainder(q + math.pi, 2.0 * math.pi)
    return DoubleSupport(
        crank_angle_minus=q,
        crank_angle_plus=q_plus,
        theta_minus=float(stance.angles["femur"] + pitch),
        theta_plus=float(swing.angles["femur"] + pitch),
        body_pitch=float(pitch),
        step_length=float(np.hypot(d[0], d[1])),
        hip_height=float(rel_hip[1]),
        crank_height=float(rel_crank[1]),
    )


@functools.lru_cache(maxsize=64)
def upright_step_lengths(geometry: LegGeometry, samples: int = 720) -> FloatArray:
    """Step lengths [m] of the upright level double supports (hip and crank pivot above the
    ground) at ``samples`` crank angles over one turn (:func:`double_support` at each).

    Memoised per (frozen) geometry: every gait search asks for its design's reach first (about
    0.2 s a call), and a study asks again for every point. The result is read-only.
    """
    supports = (double_support(geometry, q) for q in np.linspace(0.0, 2.0 * math.pi, samples, endpoint=False))
    return readonly([d.step_length for d in supports if d.hip_height > 0.0 and d.crank_height > 0.0])


def step_length(geometry: LegGeometry, crank_angle_minus: ArrayLike) -> FloatArray:
    """Foot-to-foot distance |P(q_i + pi) - P(q_i)| [m], vectorised over q_i^-."""
    q = np.asarray(crank_angle_minus, float)
    a = leg_kinematics(geometry, q).points["P"]
    b = leg_kinematics(geometry, q + math.pi).points["P"]
    return readonly(np.linalg.norm(b - a, axis=-1))


def crank_angles_for_step_length(geometry: LegGeometry, length: float, samples: int = 720) -> list[DoubleSupport]:
    """All upright level double-support configurations whose step length is ``length`` [m].

    Returns them sorted by crank angle in [0, 2 pi). The step length is pi-periodic in the
    crank angle with the two legs swapped, so only configurations with the body upright
    (hip above the ground) are kept.

    Raises:
        BipedPinError: ``length`` is outside the range the mechanism reaches upright.
    """
    if not (math.isfinite(length) and length > 0.0):
        raise BipedPinError(f"step length must be a positive number of metres, got {length!r}")
    grid = np.linspace(0.0, 2.0 * math.pi, samples + 1)
    f = step_length(geometry, grid) - length
    roots = []
    for k in range(samples):
        if f[k] == 0.0:
            roots.append(float(grid[k]))
        elif f[k] * f[k + 1] < 0.0:
            roots.append(brentq(lambda x: float(step_length(geometry, x)) - length, grid[k], grid[k + 1], xtol=1e-14))
    configs = [double_support(geometry, r) for r in roots]
    upright = [c for c in configs if c.is_upright]
    if not upright:
        reach = [double_support(geometry, float(x)) for x in grid[:-1]]
        lengths = [c.step_length for c in reach if c.is_upright]
        lo, hi = (min(lengths), max(lengths)) if lengths else (float("nan"), float("nan"))
        raise BipedPinError(
            f"no upright level double support has step length {length:.4g} m; this mechanism reaches "
            f"{lo:.4g} m to {hi:.4g} m. Ask for a step length in that range or change the leg geometry."
        )
    return sorted(upright, key=lambda c: c.crank_angle_minus % (2.0 * math.pi))


@dataclass(frozen=True)
class SwingClearance:
    """Swing-foot height above level ground over one step.

    Attributes:
        s: Step progression (samples,) in [0, 1].
        crank_angle: Stance crank angle along the path (samples,) [rad].
        femur_angle: Stance femur angle along the path (samples,) [rad].
        height: Swing-foot height above the ground (samples,) [m] (0 at both ends).
        min_interior_height: Smallest height for s in [margin, 1 - margin] [m].
        s_at_min: s where it occurs.
        margin: Ends of the step excluded from the minimum (the foot touches down at both).
    """

    s: FloatArray
    crank_angle: FloatArray
    femur_angle: FloatArray
    height: FloatArray
    min_interior_height: float
    s_at_min: float
    margin: float

    @property
    def clears(self) -> bool:
        """True when the swing foot stays above the ground inside the step."""
        return self.min_interior_height > 0.0


def swing_clearance(
    geometry: LegGeometry,
    support: DoubleSupport,
    femur_path: ArrayLike | None = None,
    samples: int = 201,
    margin: float = 0.05,
) -> SwingClearance:
    """Swing-foot clearance over the step that ends in ``support``.

    The crank turns clockwise from q_i^+ = q_i^- + pi to q_i^- linearly in s. The stance femur
    follows ``femur_path`` (samples,) if given, else the straight line theta^+ -> theta^- (the
    degree-one virtual constraint); the stance foot is at the origin on level ground.
    """
    s = np.linspace(0.0, 1.0, samples)
    q_i = support.crank_angle_minus + math.pi * (1.0 - s)
    if femur_path is None:
        q_m = support.theta_plus + (support.theta_minus - support.theta_plus) * s
    else:
        q_m = np.asarray(femur_path, float)
        if q_m.shape != s.shape:
            raise BipedPinError(f"femur_path must have shape ({samples},), got {q_m.shape}")
    kin = biped_kinematics(geometry, q_i, q_m)
    height = kin.swing_foot[:, 1]
    inside = (s >= margin) & (s <= 1.0 - margin)
    k = int(np.argmin(np.where(inside, height, np.inf)))
    return SwingClearance(
        s=readonly(s),
        crank_angle=readonly(q_i),
        femur_angle=readonly(q_m),
        height=readonly(height),
        min_interior_height=float(height[k]),
        s_at_min=float(s[k]),
        margin=margin,
    )


@door(geometry=LegGeometry, length=ranges.STEP_LENGTH, margin=NUMBER)
@functools.lru_cache(maxsize=64)
def design_double_support(geometry: LegGeometry, length: float, margin: float = 0.1) -> DoubleSupport:
    """The level double support used as the design's gait: step length ``length`` [m].

    Memoised per (frozen) geometry and length (a pure function of them, about 0.1 s a call):
    every evaluation of a gait problem and every walker built for a design (its URDF sidecar's
    reference pose) asks for it again; designs that differ only in their masses share it.

    Of the upright solutions of :func:`crank_angles_for_step_length` (usually two), picks the
    one whose swing foot clears the ground best over ``s`` in ``[margin, 1 - margin]`` along
    the straight-line path theta^+ -> theta^- (a foot that barely lifts off would scuff).

    Raises:
        BipedPinError: No upright solution, or none whose swing foot clears the ground.
    """
    candidates = crank_angles_for_step_length(geometry, length)
    scored = [(swing_clearance(geometry, c, margin=margin).min_interior_height, c) for c in candidates]
    best_clearance, best = max(scored, key=lambda t: t[0])
    if best_clearance <= 0.0:
        angles = ", ".join(f"{c.crank_angle_minus:.4f} rad" for _, c in scored)
        raise BipedPinError(
            f"the swing foot hits the ground during every step of length {length:.4g} m "
            f"(pre-impact crank angles {angles}); choose another step length or change the tibia loop."
        )
    return best
