"""The paper biped's tangent map from its closed-form kinematics: the fast path of the projection.

:func:`analytical_tangent` gives q, S, S qd and gamma = dS/dt qd for one state without a Pinocchio
call or a linear solve, :func:`analytical_tangent_grid` q and S over a q_i grid (tabulation). Both
return None for any walker that is not the paper biped with its own (q_i, q_m); the callers then
take the reference route (:func:`biped_pin.model.walker.tangent_map`), which
``tests/test_fast_dynamics.py`` compares with this one to 1e-12.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from biped_pin.mechanism.joint_map import (
    ACTUATED_JOINT,
    BASE_JOINTS,
    LEG_CRANK_OFFSET,
    biped_joint_coordinates_scalar,
    joint_coordinates,
    leg_joint_names,
)
from biped_pin.model.walker import FloatArray, Walker

#: Complex-step size of :func:`analytical_tangent`'s gamma (any tiny number: no subtraction).
COMPLEX_STEP: float = 1e-30


@dataclass(frozen=True)
class _JointLayout:
    """Where each joint of the paper biped sits in q and v (for :func:`analytical_tangent`)."""

    names: tuple[str, ...]
    idx_v: np.ndarray  # v index of each joint, in ``names`` order
    one: np.ndarray  # positions (in ``names``) of the nq = 1 joints
    q_one: np.ndarray  # their q indices
    two: np.ndarray  # positions of the nq = 2 (cos, sin) joints
    q_cos: np.ndarray  # their q index of the cosine
    wrapped: np.ndarray  # positions of the angles wrapped to [-pi, pi) (all but base x, z)
    neutral: FloatArray


def _joint_layout(walker: Walker) -> _JointLayout | None:
    """The layout when ``walker`` is the paper biped with its own coordinates (else None: no fast path)."""
    if walker.design is None or walker.actuated_joint != ACTUATED_JOINT or set(walker.legs) != set(LEG_CRANK_OFFSET):
        return None
    for leg, cmap in walker.coordinates.items():
        if (cmap.actuated_joint, cmap.q_i_sign, cmap.q_i_offset, cmap.stance_link, cmap.q_m_offset) != (
            ACTUATED_JOINT,
            1.0,
            LEG_CRANK_OFFSET[leg],
            f"{leg}_femur",
            0.0,
        ):
            return None
    model = walker.model
    leg_joints = tuple(n for leg in LEG_CRANK_OFFSET for n in leg_joint_names(leg).values())
    names = BASE_JOINTS + (ACTUATED_JOINT,) + leg_joints
    if not all(model.existJointName(n) for n in names):
        return None
    joints = [model.joints[model.getJointId(n)] for n in names]
    if model.nv != len(names) or any(j.nv != 1 or j.nq not in (1, 2) for j in joints):
        return None
    neutral = pin.neutral(model)
    neutral.setflags(write=False)
    one = np.array([k for k, j in enumerate(joints) if j.nq == 1], dtype=int)
    two = np.array([k for k, j in enumerate(joints) if j.nq == 2], dtype=int)
    idx_q = np.array([j.idx_q for j in joints], dtype=int)
    return _JointLayout(
        names=names,
        idx_v=np.array([j.idx_v for j in joints], dtype=int),
        one=one,
        q_one=idx_q[one],
        two=two,
        q_cos=idx_q[two],
        wrapped=np.arange(2, len(names)),
        neutral=neutral,
    )


def _layout(walker: Walker) -> _JointLayout | None:
    """The walker's joint layout, found once and kept in its private cache."""
    if "layout" not in walker._fast:
        walker._fast["layout"] = _joint_layout(walker)
    result: _JointLayout | None = walker._fast["layout"]
    return result


def analytical_tangent(
    walker: Walker, q: FloatArray, qd: FloatArray, stance: str, stance_foot: tuple[float, float] = (0.0, 0.0)
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None:
    r"""q (nq,), S (nv, 2), v = S qd and gamma = dS/dt qd of the paper biped from its closed-form kinematics.

    The fast path of :func:`tangent_map` (with ``walker.configuration``): no Pinocchio call and
    no linear solve. S is the kinematics' rates; gamma, the directional derivative of S qd along
    qd, comes from one complex-step evaluation (:data:`COMPLEX_STEP`), exact to round-off.
    Returns None when the walker is not the paper biped with its own (q_i, q_m) (any other
    walker), or near a singular or open loop (|sin| of a transmission angle < 1e-6): the
    reference route then gives the result or the error. ``tests/test_fast_dynamics.py`` compares
    both routes to 1e-12 at random states of both stance legs.
    """
    layout = _layout(walker)
    if layout is None or walker.design is None:  # _layout is None without a design
        return None
    h = COMPLEX_STEP
    jm = biped_joint_coordinates_scalar(
        walker.design.geometry, complex(q[0], h * qd[0]), complex(q[1], h * qd[1]), stance, stance_foot
    )
    if not jm.regular:
        return None
    values = [jm.values[name].real for name in layout.names]
    rates = [jm.rates[name] for name in layout.names]
    q_full = layout.neutral.copy()
    angles = np.array(values)
    angles[layout.wrapped] = (angles[layout.wrapped] + math.pi) % (2.0 * math.pi) - math.pi
    q_full[layout.q_one] = angles[layout.one]
    q_full[layout.q_cos] = np.cos(angles[layout.two])
    q_full[layout.q_cos + 1] = np.sin(angles[layout.two])
    r = np.array(rates, dtype=complex)  # (joints, 2), rows in layout order
    s = np.empty((walker.model.nv, 2))
    s[layout.idx_v] = r.real
    gamma = np.empty(walker.model.nv)
    gamma[layout.idx_v] = (r.imag @ qd) / h
    return q_full, s, s @ qd, gamma


def analytical_tangent_grid(
    walker: Walker, q_i: FloatArray, q_m: float, stance: str
) -> tuple[FloatArray, FloatArray] | None:
    """q (n, nq) and S (n, nv, 2) of the paper biped over a q_i grid (n,), stance foot at the origin.

    The vectorised closed form (:func:`~biped_pin.mechanism.joint_map.joint_coordinates`, one call)
    instead of one ``walker.configuration`` and one [J_c; P] solve per sample: the fast path of
    tabulation. None for any other walker (as :func:`analytical_tangent`). Raises what
    ``joint_coordinates`` raises (an open loop, a toggle).
    """
    layout = _layout(walker)
    if layout is None or walker.design is None:  # _layout is None without a design
        return None
    q_i = np.asarray(q_i, dtype=float)
    values, rates = joint_coordinates(walker.design.geometry, q_i, q_m, stance=stance)
    angles = np.stack([np.broadcast_to(values[name], q_i.shape) for name in layout.names], axis=-1)
    qs = np.broadcast_to(layout.neutral, q_i.shape + layout.neutral.shape).copy()
    qs[:, layout.q_one] = angles[:, layout.one]
    qs[:, layout.q_cos] = np.cos(angles[:, layout.two])
    qs[:, layout.q_cos + 1] = np.sin(angles[:, layout.two])
    s = np.empty(q_i.shape + (walker.model.nv, 2))
    s[:, layout.idx_v] = np.stack([np.broadcast_to(rates[name], q_i.shape + (2,)) for name in layout.names], axis=1)
    return qs, s
