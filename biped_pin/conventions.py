r"""Frames, signs and coordinates used everywhere in biped_pin (written once, here).

Plane and axes
--------------
The robot moves in the sagittal plane. The paper's 2-D ``(x, y)`` is ``(x, z)`` in 3-D
(URDF / Pinocchio / meshcat): world ``x`` points forward (the walking direction), ``z`` up.
Every revolute joint of the generated URDFs turns about the **-y axis** (``axis="0 -1 0"``),
so a positive joint angle is a counter-clockwise rotation in the (x, z) plane seen with x to
the right and z up — the paper's sign. Hence *paper angle = Pinocchio joint angle*, no sign
flip; a rotation about +y (Pinocchio's ``RY``) by ``a`` equals a paper rotation by ``-a``.

Link angles
-----------
All link angles are measured counter-clockwise from the +x axis of the frame they are given
in. :mod:`biped_pin.mechanism.kinematics` returns them in the **body frame** (origin at the crank pivot
O, +x from O to the hip pivot B); world angles add the body pitch ``q_b``.

The leg (docs: *The mechanism and its conventions*): O crank pivot, B hip pivot (both on the body), C and E on the
driving link (crank), D where the femur coupler meets the femur lever, K the knee, F the top
of the tibia, P the foot. ``theta_5 = q_i + alpha_mech``; the femur is the rigid line B-D-K
(``theta_4 = theta_m``); the tibia is the rigid line F-K-P (``theta_7 = theta_9``).

Generalised coordinates
-----------------------
``q = (q_i, q_m)``:

* ``q_i`` — crank angle **relative to the body** (the motor shaft angle): the angle of O->C
  measured from O->B. The paper measures its ``q_i`` from the world x axis; the two differ by
  the body pitch, ``q_i_paper = q_i + q_b``. The body-relative choice makes the input matrix
  ``B = [1, 0]^T`` (the motor torque acts on the crank relative to the body) and keeps ``q_m``
  cyclic. Both choices describe the same physics (a change of coordinates with unit Jacobian
  determinant).
* ``q_m`` — absolute angle of the **stance femur** (B->K) in the world frame.

Given ``(q_i, q_m)``, the body pitch is ``q_b = q_m - theta_m_body(q_i)`` and every point
follows from the stance foot's position (the femur-based parameterisation of the paper).

Branches
--------
Each loop closes by a circle-circle intersection with two solutions. A branch ``+1`` puts the
solved joint to the *left* of the directed line between the two circle centres, ``-1`` to the
right (left = counter-clockwise side in the body frame):

* femur loop (14): point D, centres B (radius r_4) -> C (radius r_3);
* tibia loop (16): point F, centres K (radius r_7) -> E (radius r_6).

The paper's design uses femur branch ``+1`` (femur pointing down) and tibia branch ``-1``
(knee bending like a human's: femur angle minus tibia angle is positive).

Gait, steps and relabeling
--------------------------
The crank turns **clockwise** (``q_i`` decreases) for forward (+x) walking with the paper's
design; a step is ``pi`` of crank rotation (paper, footnote 3). The two legs are ``pi`` apart
(CC3): the *right* leg's crank angle is ``q_i`` when it is the stance leg, the other leg's
is ``q_i + pi``. At impact the swing leg becomes the stance leg:
``q_i -> q_i + pi (mod 2 pi)`` and ``q_m -> `` the old swing femur's absolute angle.
"""

from __future__ import annotations

import math

import numpy as np

#: Standard gravity used by the paper [m/s^2].
GRAVITY: float = 9.81

#: Revolute joint axis of every generated URDF joint (turns counter-clockwise in (x, z)).
JOINT_AXIS: tuple[float, float, float] = (0.0, -1.0, 0.0)

#: Names of the two physical legs of a biped; ``LEG_NAMES[1]`` is driven at crank + pi.
LEG_NAMES: tuple[str, str] = ("right", "left")


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wraps an angle to ``[-pi, pi)`` [rad]."""
    wrapped: np.ndarray | float = (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi
    return wrapped


def rotate(angle: np.ndarray | float, vector: np.ndarray) -> np.ndarray:
    """Rotates planar vectors (..., 2) counter-clockwise by ``angle`` (...,) [rad].

    A scalar (non-array) angle with one vector (2,) takes a scalar route, ten times cheaper per
    call: the simulator's tabulated model rotates single vectors in its inner loop.
    """
    if not isinstance(angle, np.ndarray) and len(vector) == 2 and np.ndim(vector) == 1:
        c, s = math.cos(angle), math.sin(angle)
        return np.array([c * vector[0] - s * vector[1], s * vector[0] + c * vector[1]])
    ca, sa = np.cos(angle), np.sin(angle)
    x, y = vector[..., 0], vector[..., 1]
    return np.stack([ca * x - sa * y, sa * x + ca * y], axis=-1)
