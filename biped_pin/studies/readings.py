"""Readings of the paper's mechanism that its text leaves open, each as a design to measure.

The paper gives lengths and masses, says the links are uniform slender rods (Sec. IV-B) and
shows no figure of the mechanism. Three things its text leaves open are built here from the
paper's design (:func:`biped_pin.mechanism.design.paper_design`), masses unchanged:

* where each link's mass sits: a uniform rod (today's default) or concentrated at a joint
  (the femur's m_m at the hip B or the knee K, the tibia's m_9 at the knee K or the foot P),
  written as the design's inertial overrides (:attr:`BipedDesign.inertials`);
* where the body's mass sits: along O-B (a rod, the default), at the crank pivot O (the motor
  shaft) or at the hip B;
* the femur lever r_4 on the other side of the hip (B between D and K, ``theta_4 = theta_m +
  pi``): :func:`mirror_lever_knee` gives its kinematics and :func:`mirror_lever_verdict` what
  it does with the paper's lengths; it has no design (see :data:`MIRROR_LEVER`).

Every builder is pure. :mod:`biped_pin.studies.reading_study` measures a reading.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from biped_pin.errors import DesignError
from biped_pin.mechanism.design import BipedDesign, paper_design
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.inertia import LinkInertial, slender_rod_inertials
from biped_pin.mechanism.kinematics import circle_intersection, unit

#: Name of the reading with the femur lever r_4 on the other side of the hip (no design).
MIRROR_LEVER = "lever_mirror"


@dataclass(frozen=True)
class Reading:
    """One reading of the paper's mechanism.

    Attributes:
        name: Short identifier (file names, the table).
        description: What the reading says, in one sentence.
        design: The biped of this reading (paper lengths and masses), or None when the reading
            gives no walker (``note`` says why, measured).
        note: Why there is no design (empty when there is one).
    """

    name: str
    description: str
    design: BipedDesign | None
    note: str = ""


#: Radius of a mass "concentrated at a joint" [m]: a uniform disc about the joint's axis (a true
#: point makes the open tree's mass matrix singular where the link's only mass sits on its joint).
LUMP_RADIUS: float = 0.02


def lump(mass: float, at: tuple[float, float], radius: float = LUMP_RADIUS) -> LinkInertial:
    """A mass [kg] concentrated at ``at`` (x, y) in the link frame [m]: a uniform disc of ``radius``
    [m] centred there, ``I = m radius^2 / 2`` about its centre."""
    return LinkInertial(mass, (float(at[0]), float(at[1])), 0.5 * mass * radius**2)


def with_inertials(design: BipedDesign, name: str, **links: LinkInertial) -> BipedDesign:
    """``design`` named ``name`` whose inertials are its slender rods with ``links`` replaced.

    Raises:
        DesignError: a replaced link's mass differs from the design's (a reading moves mass,
            it does not add any).
    """
    rods = slender_rod_inertials(design.geometry, design.masses)
    for link, part in links.items():
        if not math.isclose(part.mass, getattr(rods, link).mass, rel_tol=1e-12):
            raise DesignError(f"inertials.{link}", f"a reading keeps the link's mass {getattr(rods, link).mass} kg")
    return design.replace(name=name, inertials=dataclasses.replace(rods, **links))


def _femur_at(design: BipedDesign, where: str) -> LinkInertial:
    x = {"hip": 0.0, "knee": design.geometry.femur_length}[where]
    return lump(design.masses.femur, (x, 0.0))


def _tibia_at(design: BipedDesign, where: str) -> LinkInertial:
    x = {"knee": 0.0, "foot": design.geometry.tibia_length}[where]
    return lump(design.masses.tibia, (x, 0.0))


def _body_at(design: BipedDesign, where: str) -> LinkInertial:
    x = {"O": 0.0, "B": design.geometry.body_length}[where]
    return lump(design.masses.body, (x, 0.0))


#: name -> (description, the paper design's link overrides).
_MASS_READINGS: dict[str, tuple[str, Callable[[BipedDesign], dict[str, LinkInertial]]]] = {
    "rods": ("every link a uniform slender rod, the body a rod O-B (the default reading)", lambda d: {}),
    "femur_at_hip": ("the femur's m_m concentrated at the hip B", lambda d: {"femur": _femur_at(d, "hip")}),
    "femur_at_knee": ("the femur's m_m concentrated at the knee K", lambda d: {"femur": _femur_at(d, "knee")}),
    "tibia_at_knee": ("the tibia's m_9 concentrated at the knee K", lambda d: {"tibia": _tibia_at(d, "knee")}),
    "tibia_at_foot": ("the tibia's m_9 concentrated at the foot P", lambda d: {"tibia": _tibia_at(d, "foot")}),
    "legs_at_knee": (
        "m_m and m_9 both concentrated at the knee K",
        lambda d: {"femur": _femur_at(d, "knee"), "tibia": _tibia_at(d, "knee")},
    ),
    "body_at_O": (
        "the body's mass concentrated at the crank pivot O (the motor shaft)",
        lambda d: {"body": _body_at(d, "O")},
    ),
    "body_at_B": ("the body's mass concentrated at the hip B", lambda d: {"body": _body_at(d, "B")}),
}

#: Every reading's name, the default first.
READING_NAMES: tuple[str, ...] = (*_MASS_READINGS, MIRROR_LEVER)


def mirror_lever_knee(
    geometry: LegGeometry, crank_angle: np.ndarray, femur_branch: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(D, K, valid) of the femur four-bar with r_4 on the other side of the hip, body frame.

    Loop (14) is the same four-bar O-C-D-B, so D is the same circle intersection; the femur
    points from D through B: ``theta_m = theta_4 + pi`` and ``K = B + r_m e(theta_m)``.

    Args:
        geometry: The leg (its ``femur_branch`` is ignored).
        crank_angle: Body-relative crank angles q_i (n,) [rad].
        femur_branch: Assembly branch of D, +1 or -1.

    Returns:
        D and K (n, 2) [m] (NaN where the loop does not close) and where it closes (n,).
    """
    g = geometry
    q = np.asarray(crank_angle, float)
    hip = np.broadcast_to(np.array([g.body_length, 0.0]), q.shape + (2,))
    c = g.crank_length * unit(q)
    d, margin = circle_intersection(hip, g.femur_lever_length, c, g.femur_coupler_length, femur_branch)
    lever = np.arctan2(d[..., 1] - hip[..., 1], d[..., 0] - hip[..., 0])
    knee = hip + g.femur_length * unit(lever + np.pi)
    return d, knee, margin >= 0.0


def mirror_lever_verdict(geometry: LegGeometry, samples: int = 720) -> str:
    """What the mirror-lever reading does with ``geometry``, per femur branch (measured).

    For each branch of D: whether the tibia loop (16) closes over the whole crank turn (else
    over what share of it it opens) and the femur's sweep; where it closes, whether the foot
    stays below the hip.
    """
    g = geometry
    q = np.linspace(0.0, 2.0 * np.pi, samples, endpoint=False)
    parts = []
    for branch in (1, -1):
        _, knee, ok = mirror_lever_knee(g, q, branch)
        femur_deg = np.degrees(np.arctan2(knee[:, 1], knee[:, 0] - g.body_length))
        sweep = f"femur {femur_deg.min():.0f} to {femur_deg.max():.0f} deg"
        e = g.crank_arm_length * unit(q + g.alpha_mech)
        f, margin = circle_intersection(knee, g.tibia_lever_length, e, g.tibia_coupler_length, g.tibia_branch)
        closes = ok & (margin >= 0.0)
        if not np.all(closes):
            parts.append(f"branch {branch:+d}: {sweep}, the tibia loop opens over {np.mean(~closes):.0%} of the turn")
            continue
        tibia = np.arctan2(knee[:, 1] - f[:, 1], knee[:, 0] - f[:, 0])
        foot_below = -(knee[:, 1] + g.tibia_length * np.sin(tibia))  # depth of the foot below the hip
        if foot_below.max() <= 0.0:
            parts.append(f"branch {branch:+d}: {sweep}, the foot stays {-foot_below.max():.3f} m or more above the hip")
        else:
            depth = f"{foot_below.min():.3f} to {foot_below.max():.3f} m"
            parts.append(f"branch {branch:+d}: {sweep}, the foot {depth} below the hip")
    return "; ".join(parts)


def reading(name: str, design: BipedDesign | None = None) -> Reading:
    """The reading ``name`` of ``design`` (default: the paper's).

    Raises:
        DesignError: ``name`` is not a reading (the message lists them).
    """
    base = paper_design() if design is None else design
    if name == MIRROR_LEVER:
        return Reading(
            name,
            "the femur lever r_4 on the other side of the hip (B between D and K, theta_4 = theta_m + pi)",
            None,
            "no design: " + mirror_lever_verdict(base.geometry),
        )
    if name not in _MASS_READINGS:
        raise DesignError("reading", f"unknown reading {name!r}; the readings are: {', '.join(READING_NAMES)}")
    description, overrides = _MASS_READINGS[name]
    return Reading(name, description, with_inertials(base, f"{base.name}_{name}"[:64], **overrides(base)))


def leg_inertia_about(part: LinkInertial, point: tuple[float, float]) -> float:
    """Moment of inertia of ``part`` about ``point`` (link frame) [kg m^2] (parallel axes)."""
    dx, dy = part.com[0] - point[0], part.com[1] - point[1]
    return part.inertia + part.mass * (dx * dx + dy * dy)
