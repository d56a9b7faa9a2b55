r"""A global search of the zero-dynamics gait family: every monotone cubic h_d, seeded higher degrees.

The family scan of :mod:`~biped_pin.optimization.discovery` tries five h_d shapes; this module
covers the whole set. A cubic h_d of crank progress (0, f_1, f_2, 1) is monotone exactly when its
derivative, the quadratic Bezier of (f_1, f_2 - f_1, 1 - f_2), is >= 0 on [0, 1]; with
a = f_1, b = 1 - f_2 that is

.. math:: a \ge 0, \quad b \ge 0, \quad a + b - \sqrt{ab} \le 1,

a compact set inside [0, 4/3]^2 (larger than the ordered set 0 < f_1 < f_2 < 1 of the gait
problem's monotonicity constraint). A square grid of it is evaluated whole, with seeded
samples of degrees 4-6 (ordered crank progress, a sufficient condition), at each step length
of a grid up to the leg's reach and each femur/tibia mass of a log grid inside the bounds (the
problem's fixed masses when it has them).

Vectorised: the model's tables are linear in the mass groups' factors, so 1/kappa and
d sigma_2/dt on the surface are affine in (m_m, m_9). Per step length the compiled
zero-dynamics loop (:func:`biped_pin.walking.kernel.zero_dynamics_integrands`) runs three times
per shape (three mass settings, threads over shapes, GIL released) and numpy combines them for
every mass: V_zero (eq. (8)), delta_zero (eq. (9)) from the impact per mass, the fixed point (12)
with condition (11), and the step time. :func:`family_grid` equals
:func:`biped_pin.stability.zero_dynamics.zero_dynamics` member by member (tests).

The controller's gains do not enter the zero dynamics (on the surface the output is zero); they
are variables of the full-order stage (:mod:`~biped_pin.optimization.envelope`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from biped_pin.errors import BipedPinError, EnvelopeError, OptimizationError
from biped_pin.mechanism.composition import design_double_support, upright_step_lengths
from biped_pin.optimization.family_grid import clearance_of, family_grid, other_leg
from biped_pin.optimization.problem import GaitProblem

FloatArray = NDArray[np.float64]

#: Upper end of a and b over the monotone cubic set (a = b / 4 ... 4 / 3 at the corner).
CUBIC_BOX: float = 4.0 / 3.0


@dataclass(frozen=True)
class SearchSpace:
    """What the global search covers.

    Attributes:
        cubic_points: Grid points per axis of (a, b) = (f_1, 1 - f_2) over [0, 4/3]^2; those in
            the monotone set are evaluated.
        degrees: The higher degrees sampled (seeded, ordered crank progress).
        samples_per_degree: Samples of each higher degree.
        mass_points: Points per mass axis (log grid inside the problem's bounds) when the masses
            are free.
        step_lengths: Step lengths of the grid, from ``shortest_step`` x reach to 0.99 x reach (the
            problem's own step length is added to them).
        shortest_step: The shortest step of the grid as a fraction of the leg's reach.
        samples: theta samples of each zero-dynamics integral (Simpson).
        seed: Seed of the higher-degree samples.
        threads: Threads of the compiled loop (None: the CPUs this process may use).
    """

    cubic_points: int = 25
    degrees: tuple[int, ...] = (4, 5, 6)
    samples_per_degree: int = 24
    mass_points: int = 4
    step_lengths: int = 7
    shortest_step: float = 0.35
    samples: int = 301
    seed: int = 0
    threads: int | None = None

    def __post_init__(self) -> None:
        for name in ("cubic_points", "mass_points", "step_lengths", "samples"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 2:
                raise OptimizationError(f"search.{name}: must be an integer >= 2, got {value!r}")
        if self.samples < 11 or self.samples % 2 == 0:
            raise OptimizationError(f"search.samples: must be an odd integer >= 11 (Simpson), got {self.samples!r}")
        if not 0.0 < self.shortest_step < 0.99:
            raise OptimizationError(
                f"search.shortest_step: must be in (0, 0.99) of the reach, got {self.shortest_step!r}"
            )
        if any(isinstance(d, bool) or not isinstance(d, int) or d < 4 for d in self.degrees):
            raise OptimizationError(f"search.degrees: must be integers >= 4, got {self.degrees!r}")


@dataclass(frozen=True)
class FamilyGait:
    """One periodic gait of the zero-dynamics family (SI).

    Attributes:
        step_length: [m].
        femur_mass: m_m [kg].
        tibia_mass: m_9 [kg].
        crank_progress: Interior Bezier points of h_d as crank-turn fractions (degree - 1 values).
        step_time: Step time on the restricted fixed point (12) [s].
        theta_dot_minus: thetadot^- on the fixed point [rad/s].
        delta_zero_sq: delta_zero^2 of (9), the restricted map's multiplier [-].
        clearance: Lowest swing-foot height over s in [0.03, 0.97] [m].
    """

    step_length: float
    femur_mass: float
    tibia_mass: float
    crank_progress: tuple[float, ...]
    step_time: float
    theta_dot_minus: float
    delta_zero_sq: float
    clearance: float

    @property
    def step_rate(self) -> float:
        """1 / step_time [1/s]."""
        return 1.0 / self.step_time

    @property
    def walking_rate(self) -> float:
        """step_length / step_time [m/s]."""
        return self.step_length / self.step_time


@dataclass(frozen=True)
class Coverage:
    """How much of the family the search evaluated.

    Attributes:
        cubic_in_set: Grid points of the monotone cubic set.
        cubic_evaluated: Of them, those evaluated at every step length and mass.
        covering_radius: Largest distance of a point of the set from the grid, in (f_1, f_2) [-].
        higher_samples: Samples of degrees 4-6 evaluated.
        evaluations: Zero-dynamics evaluations (shape x mass x step length).
        wall_time: [s].
    """

    cubic_in_set: int
    cubic_evaluated: int
    covering_radius: float
    higher_samples: int
    evaluations: int
    wall_time: float

    @property
    def cubic_fraction(self) -> float:
        """Fraction of the monotone cubic set's grid evaluated [-]."""
        return self.cubic_evaluated / self.cubic_in_set if self.cubic_in_set else 0.0


@dataclass(frozen=True)
class GlobalSearch:
    """The periodic gaits the search found, and its coverage.

    Attributes:
        step_lengths: The step lengths searched [m].
        reach: The leg's largest level step [m].
        gaits: Periodic gaits (condition (11)) whose swing foot clears the ground and whose
            thetadot^- is inside the problem's bounds.
        coverage: See :class:`Coverage`.
    """

    step_lengths: tuple[float, ...]
    reach: float
    gaits: tuple[FamilyGait, ...]
    coverage: Coverage

    def at(self, step_length: float) -> tuple[FamilyGait, ...]:
        """The gaits at the searched step length nearest ``step_length``."""
        nearest = min(self.step_lengths, key=lambda s: abs(s - step_length))
        return tuple(g for g in self.gaits if g.step_length == nearest)

    def slowest(self) -> FamilyGait | None:
        """The periodic gait of lowest walking rate (None without gaits)."""
        return min(self.gaits, key=lambda g: g.walking_rate, default=None)

    def fastest(self) -> FamilyGait | None:
        """The periodic gait of highest walking rate (None without gaits)."""
        return max(self.gaits, key=lambda g: g.walking_rate, default=None)


def monotone_cubic_grid(points: int) -> tuple[FloatArray, float]:
    """The crank progress (f_1, f_2) of the grid points of the monotone cubic set (P, 2), and the
    grid's covering radius in (f_1, f_2) (half the diagonal of a cell)."""
    axis = np.linspace(0.0, CUBIC_BOX, points)
    a, b = (v.ravel() for v in np.meshgrid(axis, axis, indexing="ij"))
    inside = a + b - np.sqrt(a * b) <= 1.0 - 1e-9
    spacing = CUBIC_BOX / (points - 1)
    return np.column_stack([a[inside], 1.0 - b[inside]]), spacing / math.sqrt(2.0)


def seeded_progress(degree: int, count: int, rng: np.random.Generator) -> FloatArray:
    """``count`` ordered crank progress vectors of ``degree`` (uniform increments; monotone h_d) (count, degree - 1)."""
    steps = rng.dirichlet(np.ones(degree), size=count)
    return np.cumsum(steps, axis=1)[:, :-1]


def _mass_grid(problem: GaitProblem, points: int) -> FloatArray:
    if problem.fixed_masses is not None:
        return np.array([problem.fixed_masses], float)
    axes = [np.geomspace(lo, hi, points) for lo, hi in (problem.femur_mass_bounds, problem.tibia_mass_bounds)]
    return np.array([(f, t) for f in axes[0] for t in axes[1]], float)


def search_family(
    problem: GaitProblem, space: SearchSpace = SearchSpace(), step_range: tuple[float, float] | None = None
) -> GlobalSearch:
    """Every shape of ``space`` at every step length (those in ``step_range`` [m] when given) and
    mass; the periodic gaits and the coverage.

    Uses the problem's design, mass bounds (or fixed masses), motor, clearance limit and stance
    (the family is evaluated on the post-impact stance, as :func:`~biped_pin.optimization.discovery.scan_family`).

    Raises:
        OptimizationError: the design has no level step at all.
        EnvelopeError: ``step_range`` holds no step length of the grid.
    """
    start = time.perf_counter()
    reach = float(upright_step_lengths(problem.design.geometry).max())
    if not reach > 0.0:
        raise OptimizationError("the design has no level double support at any step length; check the geometry")
    spread = np.linspace(space.shortest_step * reach, 0.99 * reach, space.step_lengths)
    own = {problem.step_length} if problem.step_length < reach else set()
    lengths = tuple(sorted({float(v) for v in spread} | own))
    if step_range is not None:
        kept = tuple(v for v in lengths if step_range[0] <= v <= step_range[1])
        if not kept:
            raise EnvelopeError(
                f"step range {step_range[0]:g}-{step_range[1]:g} m holds no step length of the search's grid "
                f"({lengths[0]:.3g}-{lengths[-1]:.3g} m: {space.shortest_step:g}-0.99 of the leg's reach "
                f"{reach:.3g} m, and the request's); widen it"
            )
        lengths = kept
    cubic, radius = monotone_cubic_grid(space.cubic_points)
    rng = np.random.default_rng(space.seed)
    shapes = [cubic, *(seeded_progress(d, space.samples_per_degree, rng) for d in space.degrees)]
    masses = _mass_grid(problem, space.mass_points)
    stance = other_leg(problem.stance)
    gaits: list[FamilyGait] = []
    evaluated_cubic = np.ones(len(cubic), bool)
    evaluations = 0
    for length in lengths:
        try:
            support = design_double_support(problem.design.geometry, length)
        except BipedPinError:
            evaluated_cubic[:] = False
            continue
        for progress in shapes:
            grid = family_grid(problem, support, progress, masses, stance, space.samples, space.threads)
            clear = clearance_of(problem, support, progress)
            evaluations += grid.step_time.size
            if progress is cubic:
                evaluated_cubic &= np.all(np.isfinite(grid.delta_zero_sq), axis=1)
            for s, k in zip(*np.nonzero(np.isfinite(grid.step_time) & (grid.step_time > 0.0)), strict=True):
                lo, hi = problem.theta_dot_bounds
                if clear[s] <= problem.clearance_limit or not lo <= grid.theta_dot_minus[s, k] <= hi:
                    continue  # the swing foot scuffs, or thetadot^- is outside the problem's bounds
                gaits.append(
                    FamilyGait(
                        length,
                        float(masses[k, 0]),
                        float(masses[k, 1]),
                        tuple(float(f) for f in progress[s]),
                        float(grid.step_time[s, k]),
                        float(grid.theta_dot_minus[s, k]),
                        float(grid.delta_zero_sq[s, k]),
                        float(clear[s]),
                    )
                )
    coverage = Coverage(
        len(cubic),
        int(evaluated_cubic.sum()),
        radius,
        sum(len(p) for p in shapes[1:]),
        evaluations,
        time.perf_counter() - start,
    )
    return GlobalSearch(lengths, reach, tuple(gaits), coverage)
