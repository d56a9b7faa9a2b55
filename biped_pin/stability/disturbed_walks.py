r"""Walks from a gait's fixed point under disturbances: the setting, "survives", and a push.

Every robustness figure (:mod:`biped_pin.stability.robustness`) is made of walks of the batched
rollout (:func:`biped_pin.walking.rollout.rollout`) that start on the fixed point's post-impact
state x*; this module holds what they share:

* :class:`WalkSetting`: the plant, controller and fixed point, and the accuracy of the walks
  (integrator tolerance, grid of the extremes, steps walked);
* :func:`survival`: a walk *survives* when it walks every step (no slip on the extremes' grid
  either) and its last post-impact state is
  within ``tol`` of a reference (x*, or for a plant with model error the walk's previous
  post-impact state: the plant has an orbit of its own), in max |.| over (q_i, q_m, dq_i, dq_m)
  [rad, rad/s]; otherwise it says what failed (the rollout's stop reason, or "did not return");
* :func:`push_velocity_jump`: a push, a horizontal impulse iota [N s] at the body (the base origin)
  right after an impact with the stance foot pinned: :math:`\Delta\dot q = D^{-1} J_b^T (\iota, 0)`,
  which changes the angular momentum about the stance foot by the impulse's moment, -z_b iota.
  Added to x* it is exactly the walk's push at the step's start; a push in mid-step is the
  rollout's own (:class:`~biped_pin.walking.disturbances.Disturbances` ``push``, ``push_time``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from biped_pin._common import readonly
from biped_pin.dynamics.tabulated import TabulatedModel, tabulate
from biped_pin.errors import RobustnessError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.model.walker_build import paper_walker
from biped_pin.walking.control import ComputedTorque, Controller
from biped_pin.walking.disturbances import Disturbances
from biped_pin.walking.rollout import RolloutResult, rollout
from biped_pin.walking.trajectory import SimulationOptions, StopReason
from biped_pin.walking.virtual_constraint import VirtualConstraint

FloatArray = NDArray[np.float64]

#: What a walk that completes every step but does not come back reports as its failure.
NOT_RETURNED = "did not return to the orbit"

#: What a walk that slipped on the extremes' grid between the integrator's event checks reports.
GRID_SLIP = f"{StopReason.FRICTION.value}, on the extremes' grid"


@dataclass(frozen=True, eq=False)
class WalkSetting:
    """A gait's plant, controller and fixed point, and how its disturbed walks are walked.

    Attributes:
        model: The plant's tabulated model.
        constraint: h_d (None: passive).
        controller: The controller (its own model may be another design's: model error).
        stance: Stance leg of the fixed point's step.
        state: The fixed point's post-impact state x* (q_i, q_m, dq_i, dq_m) (4,) [rad, rad/s].
        options: Simulation options of the walks (``steps``, mu, integrator tolerances).
        check_dt: Grid of the walks' extremes [s] (the contact checks are exact events anyway).
        threads: Rollout threads (None: every CPU this process may use).
    """

    model: TabulatedModel
    constraint: VirtualConstraint | None
    controller: Controller
    stance: str
    state: FloatArray
    options: SimulationOptions
    check_dt: float = 2e-3
    threads: int | None = field(default=None, compare=False)

    def walk(
        self,
        x0: np.ndarray,
        disturbances: Disturbances | None = None,
        *,
        steps: int | None = None,
        rtol: float | None = None,
    ) -> RolloutResult:
        """The rollout of start states ``x0`` (N, 4) with ``disturbances`` (optionally another number
        of steps or integrator tolerance, rtol = atol)."""
        opts = self.options if steps is None else replace(self.options, steps=int(steps))
        if rtol is not None:
            opts = replace(opts, rtol=rtol, atol=rtol)
        return rollout(
            self.model,
            self.constraint,
            self.controller,
            x0,
            self.stance,
            opts,
            disturbances,
            threads=self.threads,
            check_dt=self.check_dt,
        )

    def starts(self, n: int) -> FloatArray:
        """n copies of x* (n, 4), to be changed in place."""
        return np.tile(np.asarray(self.state, dtype=float), (n, 1))

    def on_plant(self, design: BipedDesign, controller: ComputedTorque, femur: float, tibia: float) -> WalkSetting:
        """These walks on a plant with ``design``'s femur and tibia masses times ``femur`` and ``tibia``,
        the computed torque keeping this setting's model (model error: the plant's orbit is its own)."""
        m = design.masses
        plant = replace(design, masses=replace(m, femur=femur * m.femur, tibia=tibia * m.tibia))
        return replace(self, model=tabulate(paper_walker(plant)), controller=replace(controller, model=self.model))


@dataclass(frozen=True)
class Survival:
    """Which walks of a rollout survived (see the module docstring).

    Attributes:
        survived: Per walk (N,).
        distance: max |x_K - reference| of each walk that walked every step (N,) (NaN otherwise).
        failure: What failed, per walk ("" for a survivor): a stop reason's text or :data:`NOT_RETURNED`.
    """

    survived: NDArray[np.bool_]
    distance: FloatArray
    failure: tuple[str, ...]


def survival(result: RolloutResult, reference: np.ndarray | None, tol: float, mu: ArrayLike) -> Survival:
    """Survivors of ``result``: every step walked, no slip on the extremes' grid, the last post-impact
    state within ``tol``.

    A coarse integrator tolerance can step over a brief excursion of |F_T / F_N| above mu that the
    exact event would stop at (measured: the default gait's orbit peaks at 0.598 and walks at
    mu = 0.57 with rtol 1e-6); so a walked step whose largest ratio on the extremes' grid exceeds
    its mu counts as a slip too.

    Args:
        result: The rollout.
        reference: x* (4,); None: each walk's previous post-impact state (a plant's own orbit).
        tol: Largest max |x_K - reference| of a survivor [rad, rad/s].
        mu: Friction coefficient of each step, broadcastable to (N, S).
    """
    steps = result.outcome.shape[1]
    last = result.post_impact_states[:, -1]
    if reference is None:
        if steps < 2:
            raise RobustnessError("survival against the walk's own orbit needs walks of 2 steps or more")
        ref = result.post_impact_states[:, -2]
    else:
        ref = np.broadcast_to(np.asarray(reference, dtype=float), last.shape)
    slipped = np.any(result.max_friction_ratio > np.broadcast_to(mu, result.outcome.shape), axis=1)
    completed = result.steps_completed == steps
    distance = np.where(completed, np.max(np.abs(last - ref), axis=1), np.nan)
    ok = completed & (distance <= tol) & ~slipped
    reasons = result.reasons
    failure = tuple(
        ""
        if ok[n]
        else GRID_SLIP
        if slipped[n] and reasons[n] is StopReason.COMPLETED
        else NOT_RETURNED
        if reasons[n] is StopReason.COMPLETED
        else reasons[n].value
        for n in range(len(ok))
    )
    ok.setflags(write=False)
    return Survival(ok, readonly(distance), failure)


def push_velocity_jump(model: TabulatedModel, state: np.ndarray, stance: str, impulse: float) -> FloatArray:
    """(dq_i, dq_m) change (2,) [rad/s] of a horizontal impulse ``impulse`` [N s] at the base origin.

    The stance foot stays pinned (its ground impulse does no work and has no moment about it):
    :math:`\\Delta\\dot q = D(q)^{-1} J_b(q)^T (\\iota, 0)` with D the single-support mass matrix
    and J_b the base origin's Jacobian (ground frame).
    """
    q = np.asarray(state[:2], dtype=float)
    jac = np.column_stack([model.point_state("base", q, e, None, stance)[1] for e in np.eye(2)])
    mass = model.terms(q, np.zeros(2), stance).sample.mass_matrix
    return readonly(np.linalg.solve(mass, jac.T @ np.array([float(impulse), 0.0])))
