r"""What disturbs a walk, step by step: one type for :func:`~biped_pin.walking.simulation.simulate` and
:func:`~biped_pin.walking.rollout.rollout`.

:class:`Disturbances` holds, per walk and per step k (None: none, today's walk bit for bit):

* ``mu``: the friction coefficient of step k (its CG3 check and its touchdown's friction cone);
* ``ground_height``: the height of the ground where step k touches down, above its stance foot's
  ground [m] (a step up > 0 or down < 0): the touchdown guard is the swing foot at that height and
  the impact acts at that configuration; the next step is measured from the new stance foot;
* ``velocity_jump``: a change of (dq_i, dq_m) right after step k's impact [rad/s] (an error of the
  post-impact velocities; the recorded post-impact state is the one before it);
* ``push`` and ``push_time``: an impulse (x, z) [N s] at the body (the base origin), ground frame,
  ``push_time`` after step k began (its previous impact, or the walk's start) [s]. The velocity
  jump follows from the impulse-momentum balance with the stance foot pinned (and the loop
  closures closed): :math:`M\,\Delta v = J_b^T \iota + J_c^T \lambda`, :math:`J_c v^+ = 0`, i.e.
  :math:`D(q)\,\Delta\dot q = J_b(q)^T\iota` in the reduced coordinates. The robot's momentum
  changes by :math:`\iota + \Lambda` (:math:`\Lambda` the ground's impulse on the pinned stance
  foot) and its angular momentum about the stance foot by exactly the moment of :math:`\iota`.
  After a push the contact limits (CG1-CG3, base) are checked at once; a push due after the step
  has ended (touchdown or a stop first) is not applied.

Documented ranges (:func:`schedule` raises :class:`~biped_pin.errors.DisturbanceError` outside them):
mu finite and > 0; |ground height| below the swing foot's reach (the largest distance between the
feet over the crank's turn: no touchdown is possible beyond it); velocity jumps and pushes finite;
push times in [0, options.max_step_time].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from biped_pin.dynamics.tabulated import TabulatedModel
from biped_pin.errors import DisturbanceError
from biped_pin.walking.trajectory import SimulationOptions

FloatArray = NDArray[np.float64]

# Rows of the swing foot (x, z) in the tabulated model's coefficient tables.
_SWING_X, _SWING_Z = 7, 8


@dataclass(frozen=True)
class Disturbances:
    """Per-walk, per-step disturbances of N walks of S steps (None: none); see the module docstring.

    Each field takes the full (N, S[, 2]) array or anything that broadcasts to it (a scalar, one
    row per walk (N, 1), one schedule for all walks (S,); a pair (2,) of ``push`` or
    ``velocity_jump`` acts in every step: give (S, 2) with zeros for one step only); ``simulate``
    walks one walk (N = 1).

    Attributes:
        velocity_jump: Change of (dq_i, dq_m) right after step k's impact (N, S, 2) [rad/s].
        mu: Friction coefficient of step k (N, S) [-]; default the options' mu.
        ground_height: Height of step k's touchdown point above its stance foot's ground (N, S) [m].
        push: Impulse (x, z) at the base origin during step k, ground frame (N, S, 2) [N s].
        push_time: When step k's push acts, after the step's start (N, S) [s]; default 0 (at once).
    """

    velocity_jump: ArrayLike | None = None
    mu: ArrayLike | None = None
    ground_height: ArrayLike | None = None
    push: ArrayLike | None = None
    push_time: ArrayLike | None = None


@dataclass(frozen=True, eq=False)
class Schedule:
    """:class:`Disturbances` broadcast to N walks of S steps and checked (float arrays, SI units).

    Attributes:
        mu: (N, S) [-].
        ground_height: (N, S) [m].
        velocity_jump: (N, S, 2) [rad/s].
        push: (N, S, 2) [N s].
        push_time: (N, S) [s].
    """

    mu: FloatArray
    ground_height: FloatArray
    velocity_jump: FloatArray
    push: FloatArray
    push_time: FloatArray


def _broadcast(name: str, value: ArrayLike | None, shape: tuple[int, ...], default: float) -> FloatArray:
    """A disturbance broadcast to ``shape`` (finite floats), or a one-line error naming it."""
    if value is None:
        return np.full(shape, default)
    try:
        array = np.asarray(value, dtype=float)
        out = np.ascontiguousarray(np.broadcast_to(array if array.ndim else array[()], shape), dtype=float)
    except (TypeError, ValueError) as e:
        got = np.shape(value) if not isinstance(value, str) else "a string"
        raise DisturbanceError(
            f"disturbances.{name}: expected numbers of shape {shape} (or broadcastable to it), got {got}"
        ) from e
    if not np.all(np.isfinite(out)):
        walk, step = np.argwhere(~np.isfinite(out))[0][:2]
        raise DisturbanceError(f"disturbances.{name}: non-finite value at walk {walk}, step {step}")
    return out


def swing_reach(model: TabulatedModel) -> float:
    """The largest distance between the feet over a turn of the crank [m] (the tables on 512 q_i)."""
    grid = np.linspace(0.0, 2.0 * np.pi, 512, endpoint=False)
    reach = 0.0
    for table in model.tables.values():
        e = np.exp(1j * np.outer(table.orders, grid))
        foot = (table.coefficients[[_SWING_X, _SWING_Z]] @ e).real
        reach = max(reach, float(np.max(np.hypot(foot[0], foot[1]))))
    return reach


def _first(mask: np.ndarray) -> tuple[int, int]:
    walk, step = np.argwhere(mask)[0][:2]
    return int(walk), int(step)


def schedule(
    disturbances: Disturbances | None, walks: int, steps: int, options: SimulationOptions, model: TabulatedModel
) -> Schedule:
    """``disturbances`` (None: none) as the arrays of :class:`Schedule`, checked against their ranges.

    Raises:
        DisturbanceError: not a Disturbances, a malformed or non-finite field, or a value outside its
            documented range (the message names the field, the walk and the step).
    """
    dist = Disturbances() if disturbances is None else disturbances
    if not isinstance(dist, Disturbances):
        raise DisturbanceError(f"disturbances: expected a Disturbances, got {type(dist).__name__}")
    shape = (walks, steps)
    mu = _broadcast("mu", dist.mu, shape, options.mu)
    if np.any(mu <= 0.0):
        walk, step = _first(mu <= 0.0)
        raise DisturbanceError(
            f"disturbances.mu: friction coefficients must be > 0, got {float(mu[walk, step])!r} "
            f"at walk {walk}, step {step}"
        )
    ground = _broadcast("ground_height", dist.ground_height, shape, 0.0)
    if np.any(ground != 0.0):
        reach = swing_reach(model)
        if np.any(np.abs(ground) >= reach):
            walk, step = _first(np.abs(ground) >= reach)
            raise DisturbanceError(
                f"disturbances.ground_height: {float(ground[walk, step])!r} m at walk {walk}, step {step} is "
                f"beyond the swing foot's reach (|height| < {reach:.4f} m, the largest distance between the feet)"
            )
    jump = _broadcast("velocity_jump", dist.velocity_jump, (*shape, 2), 0.0)
    push = _broadcast("push", dist.push, (*shape, 2), 0.0)
    push_time = _broadcast("push_time", dist.push_time, shape, 0.0)
    late = (push_time < 0.0) | (push_time > options.max_step_time)
    if np.any(late):
        walk, step = _first(late)
        raise DisturbanceError(
            f"disturbances.push_time: {float(push_time[walk, step])!r} s at walk {walk}, step {step} is outside "
            f"[0, options.max_step_time = {options.max_step_time:g} s]"
        )
    return Schedule(mu, ground, jump, push, push_time)
