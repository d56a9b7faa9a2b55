"""The settings of the linkage synthesis (eqs. (15), (17)): the variables' bounds and the search's settings."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Literal

from biped_pin.errors import SynthesisError
from biped_pin.mechanism.synthesis_walker import WalkerConstraints

#: The stretch of the stride the fit is measured over.
Window = Literal["stride", "stance"]

#: One crank turn [rad].
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class SynthesisBounds:
    """Lower and upper bounds of the synthesis variables (paper: "upper and lower bounds").

    Defaults suit ``|r_b| = 0.080 m`` (the paper's body link) and contain the paper's design.

    Attributes:
        crank_length: (min, max) of |r_i| [m].
        femur_coupler_length: (min, max) of |r_3| [m].
        femur_lever_length: (min, max) of |r_4| [m].
        femur_length: (min, max) of |r_m| = |r_9| [m] (the lower bound is raised to |r_4|).
        crank_arm_length: (min, max) of |r_5| [m].
        tibia_coupler_length: (min, max) of |r_6| [m].
        tibia_lever_length: (min, max) of |r_7| [m].
        alpha_mech: (min, max) of the driving link's internal angle [rad].
    """

    crank_length: tuple[float, float] = (0.005, 0.060)
    femur_coupler_length: tuple[float, float] = (0.020, 0.300)
    femur_lever_length: tuple[float, float] = (0.020, 0.200)
    femur_length: tuple[float, float] = (0.100, 0.400)
    crank_arm_length: tuple[float, float] = (0.005, 0.150)
    tibia_coupler_length: tuple[float, float] = (0.030, 0.400)
    tibia_lever_length: tuple[float, float] = (0.020, 0.300)
    alpha_mech: tuple[float, float] = (0.0, TWO_PI)

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            lo, hi = (float(v) for v in getattr(self, name))
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise SynthesisError(f"bounds.{name}: need finite min < max, got ({lo}, {hi})")
            if name != "alpha_mech" and lo <= 0.0:
                raise SynthesisError(f"bounds.{name}: lengths must be positive, got min {lo}")
            object.__setattr__(self, name, (lo, hi))


@dataclass(frozen=True)
class SynthesisSettings:
    """Knobs of :func:`synthesize`. Variants with :func:`dataclasses.replace`.

    Attributes:
        window: ``"stride"`` (default: stance step + matching swing) or ``"stance"`` (the
            paper's eq. (15) over the stance step only).
        body_length: |r_b|, held fixed [m].
        bounds: Bounds of the lengths and of alpha_mech.
        femur_branches: Femur (D) assembly branches to search, subset of (+1, -1).
        tibia_branches: Tibia (F) assembly branches to search.
        body_pitch_bounds: (min, max) of body_pitch0 in [rad] within -pi..pi, or None (free).
            E.g. (-0.3, 0.3) keeps O -> B near horizontal like the paper's design.
        min_transmission_deg: Smallest accepted transmission angle of either loop over the
            whole crank turn [deg] (0 would allow toggles).
        samples: Quadrature nodes of the cost over the window.
        check_samples: Crank angles of the tibia loop's buildability grid over a turn.
        eval_samples: Dense phase grid of the reported errors over the window.
        maxiter: Differential-evolution generations per stage and branch.
        popsize: Differential-evolution population size multiplier (members = popsize * dim).
        tol: Differential-evolution relative convergence tolerance (std of the population's
            costs <= atol + tol * |mean cost|).
        atol: Differential-evolution absolute convergence tolerance [rad^2].
        restarts: Independent differential-evolution runs per stage and branch (best kept).
        seed: Seed of the :class:`numpy.random.Generator` of the global search.
        polish_tol: ``xtol = ftol = gtol`` of the least-squares polish.
        walker: Walker requirements the tibia stage must meet (level double support at the
            step length with a reach margin, swing clearance, body pitch at double support; see
            :mod:`~biped_pin.mechanism.synthesis_walker`), or None: the unconstrained fit (the
            reference route). With them, ``body_pitch_bounds`` None means +-``walker.max_body_pitch``.
    """

    window: Window = "stride"
    body_length: float = 0.080
    bounds: SynthesisBounds = field(default_factory=SynthesisBounds)
    femur_branches: tuple[int, ...] = (1, -1)
    tibia_branches: tuple[int, ...] = (1, -1)
    body_pitch_bounds: tuple[float, float] | None = None
    min_transmission_deg: float = 20.0
    samples: int = 128
    check_samples: int = 360
    eval_samples: int = 2000
    maxiter: int = 1000
    popsize: int = 30
    tol: float = 1e-6
    atol: float = 1e-12
    restarts: int = 2
    seed: int = 0
    polish_tol: float = 1e-14
    walker: WalkerConstraints | None = None

    def __post_init__(self) -> None:
        if self.window not in ("stride", "stance"):
            raise SynthesisError(f"settings.window: must be 'stride' or 'stance', got {self.window!r}")
        if not (math.isfinite(self.body_length) and self.body_length > 0.0):
            raise SynthesisError(f"settings.body_length: must be positive, got {self.body_length!r}")
        for name in ("femur_branches", "tibia_branches"):
            value = tuple(getattr(self, name))
            if not value or any(b not in (1, -1) for b in value):
                raise SynthesisError(f"settings.{name}: must be a non-empty subset of (1, -1), got {value!r}")
            object.__setattr__(self, name, value)
        if self.body_pitch_bounds is not None:
            lo, hi = (float(v) for v in self.body_pitch_bounds)
            if not -math.pi <= lo < hi <= math.pi:
                raise SynthesisError(
                    f"settings.body_pitch_bounds: need -pi <= min < max <= pi [rad], got {self.body_pitch_bounds!r}"
                )
            object.__setattr__(self, "body_pitch_bounds", (lo, hi))
        if self.walker is not None and not isinstance(self.walker, WalkerConstraints):
            raise SynthesisError(f"settings.walker: must be a WalkerConstraints or None, got {self.walker!r}")
        if not 0.0 <= self.min_transmission_deg < 90.0:
            raise SynthesisError(
                f"settings.min_transmission_deg: must be in [0, 90), got {self.min_transmission_deg!r}"
            )
        for name in ("samples", "check_samples", "eval_samples", "maxiter", "popsize", "restarts"):
            if int(getattr(self, name)) < 1:
                raise SynthesisError(f"settings.{name}: must be a positive integer, got {getattr(self, name)!r}")

    @classmethod
    def fast(cls, **changes: Any) -> SynthesisSettings:
        """Cheaper settings for tests and previews (one restart, smaller population and grids)."""
        base = cls(samples=64, check_samples=180, eval_samples=1000, maxiter=400, popsize=20, tol=1e-8, restarts=1)
        return replace(base, **changes)
