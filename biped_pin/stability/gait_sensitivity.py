r"""The gait sensitivity norm (Hobbelen & Wisse, IEEE T-RO 23(6), 2007) of a gait, from its linearised map.

Linearised about the fixed point, a step's post-impact deviation z_k (section coordinates
(q_i, dq_i, dq_m)) and a disturbance e_k acting in step k give

.. math:: z_{k+1} = A z_k + B e_k, \qquad y_k = C z_k + D e_k,

with y_k the *gait indicators* of step k, here its step time [s] and step length [m]. A unit
disturbance in step 0 (and none after it) makes y_0 = D, y_k = C A^{k-1} B (k >= 1), and the gait
sensitivity norm is the 2-norm of that whole response,

.. math:: \mathrm{GSN} = \Big(\lVert D\rVert^2 + \sum_{k\ge0} \lVert C A^k B\rVert^2\Big)^{1/2}
          = \big(\lVert D\rVert^2 + \operatorname{tr} C X C^T\big)^{1/2}, \quad X = A X A^T + B B^T,

computed exactly from the discrete Lyapunov equation (:func:`gait_sensitivity_norm`). For the
gait, A is the exact Jacobian of the return map, C the indicators' derivatives along z and (B, D)
the disturbance's, by central differences of one-step rollouts at integrator tolerance 1e-12:

* ``ground_height``: the touchdown height of step k [m] (a step up > 0);
* ``push``: a horizontal impulse [N s] at the body right after step k's impact
  (:func:`~biped_pin.stability.disturbed_walks.push_velocity_jump`, linear in the impulse: it
  changes z by b, so B = A b and D = C b);
* ``push at P % of the step``: the same impulse P % of the orbit's step time after the impact
  (``push_phases``), B and D by central differences of one-step walks pushed at that time (the
  push splits the step's integration there; the step is a different map after it);
* ``mu``: the floor's friction coefficient of step k. It enters the hybrid model only through the
  slip check, so away from a slip its B and D are zero; they are measured (central differences of
  one-step walks at mu +- MU_STEP), not assumed;
* ``femur mass`` / ``tibia mass`` (model error, with ``design`` and a computed torque): the plant's
  group mass factor of step k (plant / model), the controller keeping the nominal model; B and D by
  central differences of one-step walks of plants tabulated at 1 +- MASS_STEP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from biped_pin._common import readonly
from biped_pin.errors import RobustnessError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.stability.disturbed_walks import WalkSetting, push_velocity_jump
from biped_pin.stability.poincare import ReturnMap
from biped_pin.walking.control import ComputedTorque
from biped_pin.walking.disturbances import Disturbances
from biped_pin.walking.rollout import RolloutResult

FloatArray = NDArray[np.float64]

#: The gait indicators of step k, in the order of C's rows.
INDICATORS: tuple[str, ...] = ("step time [s]", "step length [m]")

#: Integrator tolerance (rtol = atol) of the one-step walks of the differences.
LINEARISATION_TOL: float = 1e-12

#: Central-difference steps: of z (relative to max(1, |z_j|)), of the ground height [m] and of a push [N s].
Z_STEP: float = 1e-6
HEIGHT_STEP: float = 1e-5
PUSH_STEP: float = 1e-4
#: Central-difference steps of the friction coefficient [-] and of a mass group's factor [-].
MU_STEP: float = 1e-3
MASS_STEP: float = 1e-4


def gait_sensitivity_norm(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray | None = None) -> FloatArray:
    r"""Per-indicator and total gait sensitivity norm of z+ = A z + B e, y = C z + D e.

    Args:
        a: A (n, n), spectral radius < 1.
        b: B (n,): the state's response to a unit disturbance.
        c: C (m, n): the indicators' derivatives along the state.
        d: D (m,): the indicators' direct response in the disturbed step (None: zero).

    Returns:
        (m + 1,): sqrt(D_i^2 + sum_k (C A^k B)_i^2) for each indicator i, then the GSN itself.

    Raises:
        RobustnessError: shapes that do not fit, or A not stable (the sum diverges).
    """
    a, b, c = np.asarray(a, float), np.asarray(b, float).reshape(-1), np.atleast_2d(np.asarray(c, float))
    n = a.shape[0]
    d = np.zeros(c.shape[0]) if d is None else np.asarray(d, float).reshape(-1)
    if a.shape != (n, n) or b.shape != (n,) or c.shape[1] != n or d.shape != (c.shape[0],):
        raise RobustnessError(
            f"gait sensitivity norm: A {a.shape}, B {b.shape}, C {c.shape}, D {d.shape} do not fit "
            "(A (n, n), B (n,), C (m, n), D (m,))"
        )
    radius = float(np.max(np.abs(np.linalg.eigvals(a)))) if n else 0.0
    if not radius < 1.0:
        raise RobustnessError(
            f"gait sensitivity norm: A has spectral radius {radius:.6g} >= 1; the response never dies out"
        )
    # X = A X A^T + B B^T, row-major vec: (I - A (x) A) vec X = vec(B B^T).
    x = np.linalg.solve(np.eye(n * n) - np.kron(a, a), np.outer(b, b).reshape(-1)).reshape(n, n)
    per = d**2 + np.einsum("ij,jk,ik->i", c, x, c)
    return readonly(np.sqrt(np.append(np.maximum(per, 0.0), max(float(per.sum()), 0.0))))


@dataclass(frozen=True)
class GaitSensitivity:
    """The gait sensitivity norm of one disturbance (see the module docstring).

    Attributes:
        disturbance: ``"ground_height"``, ``"push"``, ``"push at P % of the step"``, ``"mu"``,
            ``"femur mass"`` or ``"tibia mass"``.
        unit: The disturbance's unit.
        indicators: Names of the gait indicators (rows of C).
        norm: The GSN [indicator units per disturbance unit].
        per_indicator: The GSN of each indicator alone (m,).
        b: dz_1/de (3,); d: dy_0/de (m,).
    """

    disturbance: str
    unit: str
    indicators: tuple[str, ...]
    norm: float
    per_indicator: tuple[float, ...]
    b: FloatArray
    d: FloatArray


def _section(x: np.ndarray) -> np.ndarray:
    return np.stack([x[..., 0], x[..., 2], x[..., 3]], axis=-1)


def _pushes_at(
    setting: WalkSetting, phases: tuple[float, ...], step_time: float
) -> list[tuple[FloatArray, FloatArray]]:
    """(B, D) of a unit push at each phase of the step, by central differences (+- PUSH_STEP, one rollout)."""
    n = len(phases)
    if n == 0:
        return []
    push, when = np.zeros((2 * n, 1, 2)), np.zeros((2 * n, 1))
    for k, phase in enumerate(phases):
        push[2 * k : 2 * k + 2, 0, 0] = (PUSH_STEP, -PUSH_STEP)
        when[2 * k : 2 * k + 2, 0] = phase * step_time
    x0 = np.tile(np.asarray(setting.state, float), (2 * n, 1))
    r = setting.walk(x0, Disturbances(push=push, push_time=when), steps=1, rtol=LINEARISATION_TOL)
    return [_difference((r, 2 * k), (r, 2 * k + 1), PUSH_STEP, "a pushed") for k in range(n)]


def _difference(
    plus: tuple[RolloutResult, int], minus: tuple[RolloutResult, int], step: float, what: str
) -> tuple[FloatArray, FloatArray]:
    """(B, D) from the walks ``plus`` and ``minus`` (a rollout and a walk's index), disturbed by +- ``step``."""
    posts, ys = [], []
    for r, k in (plus, minus):
        if r.steps_completed[k] < 1:
            raise RobustnessError(f"gait sensitivity: {what} one-step walk near the fixed point failed ({r.reasons})")
        posts.append(_section(r.post_impact_states[k, 0]))
        ys.append(np.array([r.step_time[k, 0], r.step_length[k, 0]]))
    dz = posts[0] - posts[1]
    dz[0] = math.remainder(dz[0], 2.0 * math.pi)
    return dz / (2.0 * step), (ys[0] - ys[1]) / (2.0 * step)


def _friction(setting: WalkSetting) -> tuple[FloatArray, FloatArray]:
    """(B, D) of the step's friction coefficient."""
    mu = setting.options.mu + np.array([[MU_STEP], [-MU_STEP]])
    x0 = np.tile(np.asarray(setting.state, float), (2, 1))
    r = setting.walk(x0, Disturbances(mu=mu), steps=1, rtol=LINEARISATION_TOL)
    return _difference((r, 0), (r, 1), MU_STEP, "a friction")


def _model_errors(
    setting: WalkSetting, design: BipedDesign, controller: ComputedTorque
) -> list[tuple[str, FloatArray, FloatArray]]:
    """(name, B, D) of each mass group's plant / model factor, the controller keeping the nominal model."""
    x0 = np.asarray([setting.state], float)
    out = []
    for group in ("femur", "tibia"):
        walks = []
        for f in (1.0 + MASS_STEP, 1.0 - MASS_STEP):
            factors = (f, 1.0) if group == "femur" else (1.0, f)
            on_plant = setting.on_plant(design, controller, *factors)
            walks.append((on_plant.walk(x0, steps=1, rtol=LINEARISATION_TOL), 0))
        out.append((f"{group} mass", *_difference(walks[0], walks[1], MASS_STEP, f"a {group}-mass")))
    return out


def gait_sensitivities(
    setting: WalkSetting,
    return_map: ReturnMap,
    z: np.ndarray,
    a: np.ndarray,
    push_phases: tuple[float, ...] = (),
    design: BipedDesign | None = None,
) -> tuple[GaitSensitivity, ...]:
    """The GSN of a ground-height step and of a push at the fixed point ``z`` whose exact Jacobian is ``a``,
    and of a push at each of ``push_phases`` (fractions of the orbit's step time, in (0, 1)).

    One rollout of 8 one-step walks: z +- h e_j (C) and x* with the touchdown at +- HEIGHT_STEP
    (B, D of the ground height); one more of two walks per phase, and of two for mu; with ``design``
    (the plant of ``setting``'s model) and a computed torque, two one-step walks of a plant per mass group.

    Raises:
        RobustnessError: a phase outside (0, 1), or a one-step walk near the fixed point failed.
    """
    bad = [f for f in push_phases if not (isinstance(f, (int, float)) and 0.0 < f < 1.0)]
    if bad:
        raise RobustnessError(f"push_phases: fractions of the step time in (0, 1), got {bad}")
    z = np.asarray(z, float)
    hs = [Z_STEP * max(1.0, abs(v)) for v in z]
    x0 = [return_map.state(z + s * h * e) for h, e in zip(hs, np.eye(3), strict=True) for s in (1.0, -1.0)]
    x0 += [np.asarray(setting.state, float)] * 2
    ground = np.zeros((8, 1))
    ground[6:, 0] = (HEIGHT_STEP, -HEIGHT_STEP)
    r = setting.walk(np.array(x0), Disturbances(ground_height=ground), steps=1, rtol=LINEARISATION_TOL)
    if np.any(r.steps_completed < 1):
        raise RobustnessError(f"gait sensitivity: a one-step walk near the fixed point failed ({r.reasons})")
    y = np.column_stack([r.step_time[:, 0], r.step_length[:, 0]])
    c = np.column_stack([(y[2 * j] - y[2 * j + 1]) / (2.0 * hs[j]) for j in range(3)])
    b_height, d_height = _difference((r, 6), (r, 7), HEIGHT_STEP, "a")
    jump = push_velocity_jump(setting.model, setting.state, setting.stance, 1.0)
    b_push = np.array([0.0, jump[0], jump[1]])
    cases = [("ground_height", "m", b_height, d_height), ("push", "N s", a @ b_push, c @ b_push)]
    step_time = 0.5 * float(y[6, 0] + y[7, 0])  # the orbit's, to O(HEIGHT_STEP^2)
    for phase, (b, d) in zip(push_phases, _pushes_at(setting, tuple(push_phases), step_time), strict=True):
        cases.append((f"push at {100.0 * phase:g} % of the step", "N s", b, d))
    cases.append(("mu", "-", *_friction(setting)))
    if design is not None and design.inertials is None and isinstance(setting.controller, ComputedTorque):
        cases += [(name, "-", b, d) for name, b, d in _model_errors(setting, design, setting.controller)]
    out = []
    for name, unit, b, d in cases:
        norms = gait_sensitivity_norm(a, b, c, d)
        out.append(
            GaitSensitivity(
                name, unit, INDICATORS, float(norms[-1]), tuple(map(float, norms[:-1])), readonly(b), readonly(d)
            )
        )
    return tuple(out)
