"""The largest disturbance of each kind that a gait survives, by batched bisection, and what fails beyond it.

A walk starts on the fixed point's post-impact state x* with the disturbance in its first step
and *survives* when it walks every step and comes back within the stated distance
(:func:`~biped_pin.stability.disturbed_walks.survival`). The kinds:

* ``step_up`` / ``step_down``: the first touchdown this much above / below the stance foot [m];
* ``push_forward`` / ``push_backward``: a horizontal impulse at the body along +x (the walking
  direction) / -x [N s], ``settings.push_time`` into the first step: at 0 (the default) right after
  the impact, as the velocity jump of the start state it equals
  (:func:`~biped_pin.stability.disturbed_walks.push_velocity_jump`); later, the walk's true push in
  mid-step (:class:`~biped_pin.walking.disturbances.Disturbances` ``push``, ``push_time``);
* ``friction``: the floor's mu lowered by this much for every step (reported as the smallest mu
  that still walks);
* ``mass_heavier`` / ``mass_lighter``: the plant's femur and tibia masses times 1 +- this, the
  computed torque built from the nominal design (model error; a plant's orbit is its own, so "back"
  is measured against the walk's previous post-impact state), reported as the mass factor.

Bisection in batches: each round evaluates ``candidates`` magnitudes of every open kind in one
rollout (the model-error kinds: one tabulated plant per candidate) and keeps the bracket between
the last survivor and the first failure (the first round's m candidates span the range up to its
end, later rounds the bracket's inside): after r rounds the bracket is range / (m (m + 1)^(r - 1)).
Survival is assumed monotonic in the magnitude; the first failure found is reported.
"""

from __future__ import annotations

import concurrent.futures as cf
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from biped_pin.mechanism.design import BipedDesign
from biped_pin.stability.disturbed_walks import Survival, WalkSetting, push_velocity_jump, survival
from biped_pin.walking.control import ComputedTorque, Controller
from biped_pin.walking.disturbances import Disturbances

#: One walk's start, floor and pushes: (x0 (4,), mu (S,), ground height (S,), push impulse (S, 2)).
_Rows = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


class MarginSettings(Protocol):
    """What the bisection reads of :class:`~biped_pin.stability.robustness.RobustnessSettings`
    (a protocol: that module imports this one)."""

    @property
    def return_tol(self) -> float: ...
    @property
    def candidates(self) -> int: ...
    @property
    def rounds(self) -> int: ...
    @property
    def model_candidates(self) -> int: ...
    @property
    def model_rounds(self) -> int: ...
    @property
    def step_up_max(self) -> float: ...
    @property
    def step_down_max(self) -> float: ...
    @property
    def push_max(self) -> float: ...
    @property
    def mu_floor(self) -> float: ...
    @property
    def mass_error_max(self) -> float: ...
    @property
    def push_time(self) -> float: ...


@dataclass(frozen=True)
class Margin:
    """The survivable limit of one kind of disturbance.

    Attributes:
        kind: The kind (see the module docstring).
        quantity: What ``limit`` and ``beyond`` measure, with its unit.
        limit: The quantity at the largest magnitude that survived (the nominal value when none did).
        beyond: The quantity at the smallest magnitude found to fail (None: the whole range survived).
        failure: What fails there (a stop reason or "did not return to the orbit"; "" when none).
        magnitude: The largest magnitude survived, in the kind's unit.
        range_max: The largest magnitude tried.
        walks: Walks spent.
    """

    kind: str
    quantity: str
    limit: float
    beyond: float | None
    failure: str
    magnitude: float
    range_max: float
    walks: int


@dataclass(frozen=True)
class _Kind:
    name: str
    quantity: str
    range_max: float
    value: Callable[[float], float]
    rows: Callable[[float], _Rows] | None = None  # magnitude -> (x0 (4,), mu (S,), ground (S,), push (S, 2))
    plant: Callable[[float], WalkSetting] | None = None  # magnitude -> the plant's setting


class _Bracket:
    """[lo, hi]: lo survived (0 at first), hi failed (or the range end, not yet tried)."""

    def __init__(self, kind: _Kind) -> None:
        self.kind, self.lo, self.hi, self.hi_fails, self.failure, self.walks = kind, 0.0, kind.range_max, False, "", 0
        self.done = False

    def candidates(self, m: int) -> np.ndarray:
        span = self.hi - self.lo
        return self.lo + span * (np.arange(1, m + 1) / (m + 1) if self.hi_fails else np.arange(1, m + 1) / m)

    def update(self, magnitudes: np.ndarray, survived: np.ndarray, failures: tuple[str, ...]) -> None:
        self.walks += len(magnitudes)
        bad = np.flatnonzero(~survived)
        if bad.size == 0:
            self.lo = float(magnitudes[-1])
            self.done = not self.hi_fails  # the whole range survived
            return
        i = int(bad[0])
        self.hi, self.hi_fails, self.failure = float(magnitudes[i]), True, failures[i]
        if i > 0:
            self.lo = float(magnitudes[i - 1])

    def margin(self) -> Margin:
        k = self.kind
        beyond = k.value(self.hi) if self.hi_fails else None
        return Margin(k.name, k.quantity, k.value(self.lo), beyond, self.failure, self.lo, k.range_max, self.walks)


def _walk_kinds(setting: WalkSetting, settings: MarginSettings) -> list[_Kind]:
    steps = int(setting.options.steps)
    mu0 = float(setting.options.mu)
    x_star = np.asarray(setting.state, float)
    push = push_velocity_jump(setting.model, x_star, setting.stance, 1.0)
    none = np.zeros((steps, 2))

    def ground(sign: float) -> Callable[[float], _Rows]:
        def rows(s: float) -> _Rows:
            g = np.zeros(steps)
            g[0] = sign * s
            return x_star, np.full(steps, mu0), g, none

        return rows

    def pushed(sign: float) -> Callable[[float], _Rows]:
        def rows(s: float) -> _Rows:
            if settings.push_time > 0.0:  # the true push, in mid-step
                impulse = np.zeros((steps, 2))
                impulse[0, 0] = sign * s
                return x_star, np.full(steps, mu0), np.zeros(steps), impulse
            x = x_star.copy()
            x[2:] += sign * s * push
            return x, np.full(steps, mu0), np.zeros(steps), none

        return rows

    return [
        _Kind("step_up", "step up [m]", settings.step_up_max, lambda s: s, rows=ground(1.0)),
        _Kind("step_down", "step down [m]", settings.step_down_max, lambda s: s, rows=ground(-1.0)),
        _Kind("push_forward", "push along +x at the body [N s]", settings.push_max, lambda s: s, rows=pushed(1.0)),
        _Kind("push_backward", "push along -x at the body [N s]", settings.push_max, lambda s: s, rows=pushed(-1.0)),
        _Kind(
            "friction",
            "smallest friction coefficient mu [-]",
            mu0 - settings.mu_floor,
            lambda s: mu0 - s,
            rows=lambda s: (x_star, np.full(steps, mu0 - s), np.zeros(steps), none),
        ),
    ]


def _model_kinds(setting: WalkSetting, design: BipedDesign, controller: Controller | None) -> list[_Kind]:
    """The model-error kinds (none for a controller without a model, or a design with its own inertials)."""
    if not isinstance(controller, ComputedTorque) or design.inertials is not None:
        return []

    def plant(sign: float) -> Callable[[float], WalkSetting]:
        def build(s: float) -> WalkSetting:
            f = 1.0 + sign * s
            return replace(setting.on_plant(design, controller, f, f), threads=1)

        return build

    return [
        _Kind(
            "mass_heavier", "femur and tibia mass factor, plant / model [-]", 0.0, lambda s: 1.0 + s, plant=plant(1.0)
        ),
        _Kind(
            "mass_lighter", "femur and tibia mass factor, plant / model [-]", 0.0, lambda s: 1.0 - s, plant=plant(-1.0)
        ),
    ]


def _batched_round(setting: WalkSetting, brackets: list[_Bracket], m: int, tol: float, push_time: float) -> None:
    """One round of every open walk kind in one rollout (pushes ``push_time`` into the first step)."""
    open_ = [b for b in brackets if not b.done]
    if not open_:
        return
    cands = [b.candidates(m) for b in open_]
    rows: list[_Rows] = []
    for b, c in zip(open_, cands, strict=True):
        assert b.kind.rows is not None  # the walk kinds (_walk_kinds) all have rows
        rows += [b.kind.rows(float(s)) for s in c]
    x0 = np.array([r[0] for r in rows])
    mu = np.array([r[1] for r in rows])
    pushes = np.array([r[3] for r in rows])
    dist = Disturbances(mu=mu, ground_height=np.array([r[2] for r in rows]), push=pushes, push_time=push_time)
    s = survival(setting.walk(x0, dist), setting.state, tol, mu)
    for k, (b, c) in enumerate(zip(open_, cands, strict=True)):
        sl = slice(k * m, (k + 1) * m)
        b.update(c, s.survived[sl], s.failure[sl])


def _plant_round(brackets: list[_Bracket], m: int, tol: float, threads: int) -> None:
    """One round of the model-error kinds: one plant per candidate, walked on a pool of threads."""
    jobs = [(b, float(s)) for b in brackets if not b.done for s in b.candidates(m)]

    def walk(job: tuple[_Bracket, float]) -> Survival:
        b, s = job
        assert b.kind.plant is not None  # the model-error kinds (_model_kinds) all have a plant
        plant = b.kind.plant(s)
        return survival(plant.walk(plant.starts(1)), None, tol, plant.options.mu)

    with cf.ThreadPoolExecutor(max(1, threads), thread_name_prefix="biped_pin-plants") as pool:
        results = list(pool.map(walk, jobs))
    for b in {id(b): b for b, _ in jobs}.values():
        mine = [(s, r) for (bb, s), r in zip(jobs, results, strict=True) if bb is b]
        b.update(
            np.array([s for s, _ in mine]),
            np.array([bool(r.survived[0]) for _, r in mine]),
            tuple(r.failure[0] for _, r in mine),
        )


def survivable_margins(
    setting: WalkSetting,
    settings: MarginSettings,
    design: BipedDesign | None = None,
    controller: Controller | None = None,
    threads: int = 1,
) -> tuple[Margin, ...]:
    """The :class:`Margin` of every kind (model error only with ``design`` and a computed torque).

    Args:
        setting: The nominal plant and fixed point, walks of ``settings.steps`` steps.
        settings: A :class:`~biped_pin.stability.robustness.RobustnessSettings`.
        design: The nominal design (for the model-error plants), or None.
        controller: The gait's controller (its model is set to the nominal one), or None.
        threads: Threads for the plants of the model-error kinds.
    """
    walks = [_Bracket(k) for k in _walk_kinds(setting, settings)]
    for _ in range(settings.rounds):
        _batched_round(setting, walks, settings.candidates, settings.return_tol, settings.push_time)
    kinds = _model_kinds(setting, design, controller) if design is not None else []
    plants = [_Bracket(replace(k, range_max=settings.mass_error_max)) for k in kinds]
    for _ in range(settings.model_rounds if plants else 0):
        _plant_round(plants, settings.model_candidates, settings.return_tol, threads)
    return tuple(b.margin() for b in walks + plants)
