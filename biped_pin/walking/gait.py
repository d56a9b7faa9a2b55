"""A gait: the virtual constraint's shape, the controller and the initial state (SI).

The endpoints of h_d are not part of a gait: they follow from the design's double support
of the gait's step length. Gait files are read and written by :mod:`biped_pin.io.gait_toml`.
"""

from __future__ import annotations

from dataclasses import dataclass

from biped_pin import ranges
from biped_pin.errors import GaitFileError
from biped_pin.mechanism.composition import DoubleSupport, design_double_support
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.walking.control import Controller
from biped_pin.walking.virtual_constraint import VirtualConstraint, crank_progress_constraint


@dataclass(frozen=True)
class Gait:
    """Gait parameters (SI).

    Attributes:
        name: Label.
        step_length: Step length selecting the level double support [m].
        crank_progress: Interior Bezier control points as fractions of the step's crank turn,
            strictly increasing in (0, 1) (alpha_k = q_i^+ - pi f_k); empty = straight line.
        controller: ComputedTorque, PDControl or Passive.
        initial_theta_dot: theta_dot at the start of the first step [rad/s], or None for the
            zero-dynamics fixed point.
        design_hash: Content hash of the design the gait was made for
            (:func:`biped_pin.io.design_toml.design_hash`), or None when unknown.
    """

    name: str
    step_length: float
    crank_progress: tuple[float, ...]
    controller: Controller
    initial_theta_dot: float | None = None
    design_hash: str | None = None

    def __post_init__(self) -> None:
        reason = ranges.STEP_LENGTH.violation(self.step_length)
        if reason is not None:
            raise GaitFileError(f"step_length: {reason}")
        progress = tuple(float(f) for f in self.crank_progress)
        object.__setattr__(self, "crank_progress", progress)
        if any(not (0.0 < f < 1.0) for f in progress):
            raise GaitFileError(f"virtual_constraint.crank_progress: every value must be in (0, 1), got {progress}")
        if any(b <= a for a, b in zip(progress, progress[1:], strict=False)):
            raise GaitFileError(
                f"virtual_constraint.crank_progress: must be strictly increasing (h_d monotonic), got {progress}"
            )
        reason = None if self.initial_theta_dot is None else ranges.JOINT_VELOCITY.violation(self.initial_theta_dot)
        if reason is not None:
            raise GaitFileError(f"initial.theta_dot: {reason}")

    def double_support(self, geometry: LegGeometry) -> DoubleSupport:
        """The level double support of this gait's step length."""
        return design_double_support(geometry, self.step_length)

    def virtual_constraint(self, geometry: LegGeometry) -> VirtualConstraint:
        """h_d for ``geometry``: endpoints from the double support, interior from crank_progress."""
        return crank_progress_constraint(self.double_support(geometry), self.crank_progress)
