"""The rows of a walking envelope: its settings, its points, one request solved and certified, one row traced.

See :mod:`biped_pin.optimization.envelope` for the method.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from biped_pin.errors import BipedPinError, EnvelopeError
from biped_pin.optimization.diagnosis import binding_constraint
from biped_pin.optimization.discovery import FamilyMember, family_start
from biped_pin.optimization.global_search import FamilyGait, SearchSpace
from biped_pin.optimization.problem import GaitPoint, GaitProblem
from biped_pin.optimization.shooting import evaluate
from biped_pin.optimization.solve import OptimizationResult, optimize
from biped_pin.optimization.start import default_start, fit_progress
from biped_pin.optimization.transport_cost import electrical_cost_of_transport, mechanical_cost_of_transport
from biped_pin.optimization.verify import Verification, verify
from biped_pin.walking.control import ComputedTorque

#: The problem's constraint names -> the envelope's limit classes.
LIMITS: dict[str, str] = {
    "walking_rate": "reach",
    "step_time": "step time",
    "periodicity": "step time",
    "theta_dot": "step time",
    "friction": "friction",
    "impact_friction": "friction",
    "normal_force": "normal force",
    "impact_normal_impulse": "normal force",
    "impact_lift_off": "normal force",
    "power": "torque/power",
    "clearance": "clearance",
    "monotonicity": "step time",
    "femur_mass": "step time",
    "tibia_mass": "step time",
    "step": "no full-order step",
}


def _check_range(name: str, value: Sequence[float] | None, unit: str) -> tuple[float, float] | None:
    if value is None:
        return None
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError) as e:
        raise EnvelopeError(f"{name}: must be two numbers (low, high) in {unit}, got {value!r}") from e
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
        raise EnvelopeError(f"{name}: need 0 < low < high in {unit} (an empty or inverted range), got {value!r}")
    return lo, hi


@dataclass(frozen=True)
class EnvelopeSettings:
    """How the envelope is traced.

    Attributes:
        search: The global search of the family.
        rate_cells: Step rates per row (log-spaced over the family's range).
        bisections: Bisections of each end of each row.
        max_iter: SLSQP iterations per solve.
        tries: Family members tried by one-step shooting for a start.
        controllers: The controller settings tried in turn at each cell (the gains are
            variables of the search: the zero dynamics do not see them).
        workers: Processes (None: all cores; 0: in this process).
        step_range: Step lengths kept (low, high) [m], or None for the search's grid.
        rate_range: Step rates kept (low, high) [1/s], or None for the family's range.
    """

    search: SearchSpace = field(default_factory=lambda: SearchSpace(step_lengths=3, shortest_step=0.8))
    rate_cells: int = 4
    bisections: int = 4
    max_iter: int = 10
    tries: int = 6
    controllers: tuple[ComputedTorque, ...] = (ComputedTorque(), ComputedTorque(kp=1600.0, kd=80.0))
    workers: int | None = None
    step_range: tuple[float, float] | None = None
    rate_range: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name, low in (("rate_cells", 2), ("bisections", 0), ("max_iter", 1), ("tries", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise EnvelopeError(f"envelope.{name}: must be an integer >= {low}, got {value!r}")
        if not self.controllers or not all(isinstance(c, ComputedTorque) for c in self.controllers):
            raise EnvelopeError(f"envelope.controllers: need one or more ComputedTorque, got {self.controllers!r}")
        if self.workers is not None and (
            isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 0
        ):
            raise EnvelopeError(f"envelope.workers: must be an integer >= 0 or None, got {self.workers!r}")
        object.__setattr__(self, "step_range", _check_range("step_range", self.step_range, "m"))
        object.__setattr__(self, "rate_range", _check_range("rate_range", self.rate_range, "steps/s"))


@dataclass(frozen=True)
class EnvelopePoint:
    """One evaluated request of the envelope (SI).

    Attributes:
        step_length: [m].
        step_rate: [1/s].
        certified: A gait solved there is stable on the full-order map.
        limit: What fails there (a :data:`LIMITS` class; "" when certified) or, for a boundary
            point, what fails just beyond it.
        kind: ``"cell"`` or ``"boundary"``.
        side: A boundary's side: ``"slow"``, ``"fast"``, ``"long"``, ``"short"`` ("" for a cell).
        beyond_rate: A slow/fast boundary's first failing step rate [1/s] (NaN otherwise).
        cost: J = int u^4 dt [N^4 m^4 s] (NaN when not certified).
        cost_of_transport: Mechanical cost of transport [-] (NaN when not certified).
        electrical_cost_of_transport: With the stated motor
            (:data:`~biped_pin.optimization.transport_cost.DEFAULT_MOTOR`) [-] (NaN when not certified).
        spectral_radius: Of the full-order fixed point [-] (NaN without one).
        point: The gait (masses, crank progress, thetadot^-), None when nothing was solved.
        kp: Output stiffness of the controller of the gait [1/s^2].
        kd: Output damping [1/s].
    """

    step_length: float
    step_rate: float
    certified: bool
    limit: str
    kind: str = "cell"
    side: str = ""
    beyond_rate: float = math.nan
    cost: float = math.nan
    cost_of_transport: float = math.nan
    electrical_cost_of_transport: float = math.nan
    spectral_radius: float = math.nan
    point: GaitPoint | None = None
    kp: float = math.nan
    kd: float = math.nan

    @property
    def walking_rate(self) -> float:
        """step_length x step_rate [m/s]."""
        return self.step_length * self.step_rate


def certified_point(result: OptimizationResult, check: Verification) -> EnvelopePoint:
    """The envelope point of a gait solved at its problem's request and certified by ``check``
    (``verify(result)``: walked and stable), with its cost, cost of transport and controller.

    Raises:
        EnvelopeError: ``check`` did not certify the gait.
    """
    if not (check.walked and check.stable):
        raise EnvelopeError(f"an envelope point needs a certified gait; this one's verdict is {check.verdict!r}")
    problem = result.problem
    return EnvelopePoint(
        problem.step_length, problem.steps_per_s, True, "",
        cost=result.evaluation.cost, cost_of_transport=mechanical_cost_of_transport(result, check.orbit),
        electrical_cost_of_transport=electrical_cost_of_transport(result, check.orbit),
        spectral_radius=float(getattr(check.fixed_point, "spectral_radius", math.nan)), point=result.point,
        kp=getattr(problem.controller, "kp", math.nan), kd=getattr(problem.controller, "kd", math.nan),
    )  # fmt: skip


def _limit_of(result: OptimizationResult) -> str:
    binding = binding_constraint(result)
    if binding is None:
        return "no full-order step" if result.evaluation.failure is not None else "step time"
    return LIMITS.get(binding[0], binding[0])


def _members(problem: GaitProblem, gaits: Sequence[FamilyGait]) -> tuple[FamilyMember, ...]:
    """The family's gaits as starts of ``problem`` (crank progress fitted to its degree, masses fixed)."""
    fixed = problem.fixed_masses
    return tuple(
        FamilyMember(
            *(fixed or (g.femur_mass, g.tibia_mass)),
            fit_progress(g.crank_progress, problem.degree, problem.min_progress_gap),
            g.step_time,
            g.theta_dot_minus,
        )
        for g in gaits
    )


#: A cell whose best family start needs more than this multiple of mu is friction-limited without SLSQP.
HOPELESS_FRICTION: float = 2.0


def _screened(request: GaitProblem, start: GaitPoint) -> bool:
    """The start's one-step shooting needs |F_T/F_N| > HOPELESS_FRICTION x mu (or F_N <= 0 somewhere)."""
    ratio = evaluate(request, start).max_friction_ratio
    return not ratio <= HOPELESS_FRICTION * request.mu


def solve_cell(
    base: GaitProblem,
    step_length: float,
    step_rate: float,
    members: tuple[FamilyMember, ...],
    settings: EnvelopeSettings,
    warm: GaitPoint | None = None,
    quick: bool = False,
) -> EnvelopePoint:
    """eq. (18) at (step_length x step_rate, step_rate) from ``warm`` or the family, each controller in
    turn, certified on the full-order map; the first certified gait, else what fails.

    The starts: ``warm``, the family's best member (one-step shooting of ``settings.tries``) and,
    without ``warm``, the default start; the controllers after the first are tried from the first
    start only. ``quick`` (with ``warm``): the warm start and the first controller only. A cell
    whose best family start needs more than :data:`HOPELESS_FRICTION` x mu, with no warm start,
    is friction-limited without a solve."""
    request = replace(base, walking_rate=step_length * step_rate, steps_per_s=step_rate)
    limit = "step time"
    starts: list[GaitPoint] = [warm] if warm is not None else []
    if not (quick and starts):
        found = family_start(request, members, settings.tries)
        if found is not None and found.completes_a_step:
            if warm is None and _screened(request, found.point):
                return EnvelopePoint(step_length, step_rate, False, "friction")
            starts.append(found.point)
        if warm is None:
            starts.append(default_start(request))
    controllers = settings.controllers[:1] if quick and warm is not None else settings.controllers
    for n, controller in enumerate(controllers):
        for x0 in starts if n == 0 else starts[:1]:  # the other gains from the first start only
            problem = replace(request, controller=controller)
            try:
                result = optimize(problem, x0=x0, max_iter=settings.max_iter)
            except BipedPinError:
                continue
            if not result.success:
                limit = _limit_of(result)
                continue
            check = verify(result)
            if not (check.walked and check.stable):
                limit = check.limit or "instability"
                continue
            # the row's own numbers: (L f) / f can differ from L in its last bit, and rows are matched exactly
            return replace(certified_point(result, check), step_length=step_length, step_rate=step_rate)
    return EnvelopePoint(step_length, step_rate, False, limit)


def _refine(
    base: GaitProblem,
    good: EnvelopePoint,
    bad: EnvelopePoint,
    side: str,
    members: tuple[FamilyMember, ...],
    settings: EnvelopeSettings,
) -> tuple[EnvelopePoint, list[EnvelopePoint]]:
    """Bisects between a certified and a failing step rate; the boundary point and the points solved."""
    solved = []
    for _ in range(settings.bisections):
        mid = math.sqrt(good.step_rate * bad.step_rate)
        cell = solve_cell(base, good.step_length, mid, members, settings, good.point, quick=True)
        solved.append(cell)
        good, bad = (cell, bad) if cell.certified else (good, cell)
    return replace(good, kind="boundary", side=side, limit=bad.limit, beyond_rate=bad.step_rate), solved


def envelope_row(
    base: GaitProblem,
    step_length: float,
    gaits: tuple[FamilyGait, ...],
    settings: EnvelopeSettings,
    anchors: tuple[EnvelopePoint, ...] = (),
) -> tuple[EnvelopePoint, ...]:
    """The cells of one step length and its refined slow and fast boundary points.

    ``anchors``: certified points of this step length found elsewhere (a main job's optimum, see
    :func:`certified_point`), taken as cells; a failed cell next to one is solved once more from it."""
    if not gaits and not anchors:
        return (EnvelopePoint(step_length, math.nan, False, "no periodic gait"),)
    rates = [g.step_rate for g in gaits] or [a.step_rate for a in anchors]
    lo, hi = min(rates), max(rates)
    if settings.rate_range is not None:
        lo, hi = max(lo, settings.rate_range[0]), min(hi, settings.rate_range[1])
        if not lo < hi and not anchors:
            return (EnvelopePoint(step_length, math.nan, False, "step time"),)
    members = _members(base, gaits)
    cells: list[EnvelopePoint] = []
    warm: GaitPoint | None = None
    for rate in np.geomspace(lo, hi, settings.rate_cells) if gaits and lo < hi else ():
        cell = solve_cell(base, step_length, float(rate), members, settings, warm)
        warm = cell.point if cell.certified else warm
        cells.append(cell)
    cells = sorted([*cells, *anchors], key=lambda c: c.step_rate)
    for k in range(len(cells) - 2, -1, -1):  # a failed cell below a certified one: once more, warm from it
        if not cells[k].certified and cells[k + 1].certified:
            cells[k] = solve_cell(base, step_length, cells[k].step_rate, members, settings, cells[k + 1].point, True)
    for k in range(1, len(cells)):  # and a failed cell above an anchor
        if not cells[k].certified and cells[k - 1] in anchors:
            cells[k] = solve_cell(base, step_length, cells[k].step_rate, members, settings, cells[k - 1].point, True)
    good = [k for k, c in enumerate(cells) if c.certified]
    extra: list[EnvelopePoint] = []
    if good:
        for side, k, step in (("slow", good[0], -1), ("fast", good[-1], 1)):
            neighbour = k + step
            if 0 <= neighbour < len(cells):
                boundary, solved = _refine(base, cells[k], cells[neighbour], side, members, settings)
            else:  # the family's own end: no slower (faster) periodic gait
                boundary, solved = replace(cells[k], kind="boundary", side=side, limit="step time"), []
            extra += [*solved, boundary]
    return (*cells, *extra)
