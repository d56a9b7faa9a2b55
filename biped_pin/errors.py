"""Exceptions raised by biped_pin.

Every error a user can trigger derives from :class:`BipedPinError`, carries the data that
identifies the problem (lengths, crank angle, file and row, ...) and says how to fix it.
The CLI turns any :class:`BipedPinError` into a one-line message and exit code 1.
"""

from __future__ import annotations

from typing import Protocol


class ZeroDynamicsNumbers(Protocol):
    """What :class:`NoZeroDynamicsFixedPointError` reads of a
    :class:`~biped_pin.stability.zero_dynamics.ZeroDynamics` (a protocol: errors import nothing
    from the pipeline, every layer imports them)."""

    @property
    def delta_zero_sq(self) -> float: ...
    @property
    def v_zero_minus(self) -> float: ...
    @property
    def v_zero_max(self) -> float: ...
    @property
    def zeta2_star(self) -> float: ...


class BipedPinError(Exception):
    """Base class of every error raised on purpose by biped_pin."""


class DesignError(BipedPinError, ValueError):
    """A design parameter is invalid (non-positive length or mass, bad branch, ...).

    Attributes:
        field: Name of the offending field, e.g. ``"geometry.femur_coupler"``.
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.reason = message
        super().__init__(f"{field}: {message}")


class LinkageAssemblyError(BipedPinError, ValueError):
    """A loop of the leg linkage cannot close (or is singular) at some crank angle.

    Attributes:
        loop: ``"femur"`` (loop (14): O-C-D-B) or ``"tibia"`` (loop (16): O-E-F-K-B).
        crank_angle: Body-relative crank angle q_i at which it fails [rad].
        lengths: The lengths of the two sides that must meet and the distance between
            their pivots [m], keyed by name.
    """

    def __init__(self, loop: str, crank_angle: float, lengths: dict[str, float], hint: str) -> None:
        self.loop = loop
        self.crank_angle = float(crank_angle)
        self.lengths = dict(lengths)
        detail = ", ".join(f"{k} = {v:.6g} m" for k, v in lengths.items())
        super().__init__(
            f"{loop} loop cannot close at crank angle q_i = {crank_angle:.6g} rad "
            f"({crank_angle * 180.0 / 3.141592653589793:.2f} deg): {detail}. {hint}"
        )


class SingularConfigurationError(BipedPinError, ValueError):
    """The linkage is at (or too close to) a toggle position: its Jacobian is rank deficient."""


class TargetGaitError(BipedPinError, ValueError):
    """A target-gait file or array is malformed (names the file and row)."""


class GaitFileError(BipedPinError, ValueError):
    """A gait (or gait file) is malformed (names the file and the field)."""


class GaitNeededError(BipedPinError, ValueError):
    """A command needs a gait made for this design and none was given (says which command makes one)."""


class DesignFileError(BipedPinError, ValueError):
    """A design TOML file is malformed (names the file and key)."""


class ModelFileError(BipedPinError, ValueError):
    """The URDF and the closures sidecar of a model disagree, or a file is malformed."""


class ProjectionError(BipedPinError, RuntimeError):
    """Newton projection onto the constraint manifold did not converge."""


class SynthesisError(BipedPinError, RuntimeError):
    """Kinematic synthesis found no buildable linkage within the bounds."""


class OutputExistsError(BipedPinError, FileExistsError):
    """An output file exists and was not created by biped_pin; pass ``--force`` to replace it."""


class OptimizationError(BipedPinError, ValueError):
    """A gait problem or point is malformed (names the field and the remedy)."""


class EnvelopeError(OptimizationError):
    """A walking-envelope request is malformed (an empty or inverted range, a bad setting)."""


class NoFeasibleGaitError(OptimizationError):
    """No feasible gait was found for a request (the message is the measured diagnosis).

    Attributes:
        best: The least violating optimisation result found (an
            :class:`~biped_pin.optimization.solve.OptimizationResult`), or None when none ran.
    """

    def __init__(self, message: str, best: object = None) -> None:
        self.best = best
        super().__init__(message)


class MjcfError(BipedPinError, ValueError):
    """The model cannot be written as MJCF that MuJoCo would accept (names the link or closure)."""


class MujocoWalkError(BipedPinError, ValueError):
    """A walk in MuJoCo cannot start (MuJoCo missing, a controller other than computed torque, a bad argument)."""


class ViewerError(BipedPinError, RuntimeError):
    """The viewer cannot show the walk (empty trajectory, port in use, server failure, ...)."""


class StabilityError(BipedPinError, ValueError):
    """A stability analysis cannot be set up (bad start state, no restricted fixed point)."""


class OffSurfaceError(StabilityError):
    """An explicit start state is not on the zero-dynamics surface.

    Attributes:
        field: ``"q_i"`` (y != 0) or ``"qd_i"`` (dy/dt != 0).
        value: The offending y [rad] or dy/dt [rad/s].
    """

    def __init__(self, field: str, value: float, message: str) -> None:
        self.field = field
        self.value = float(value)
        super().__init__(f"{field}: {message}")


class NoZeroDynamicsFixedPointError(StabilityError):
    """The restricted map has no fixed point (condition (11) fails), so there is no start speed.

    Attributes:
        zero_dynamics: The analysis that failed.
    """

    def __init__(self, zd: ZeroDynamicsNumbers) -> None:
        self.zero_dynamics = zd
        super().__init__(
            "the zero dynamics has no fixed point (condition (11) fails: "
            f"delta_zero^2 = {zd.delta_zero_sq:.4g}, V_zero(theta-) = {zd.v_zero_minus:.4g}, "
            f"max V_zero = {zd.v_zero_max:.4g}, zeta2* = {zd.zeta2_star:.4g}); "
            "give the start speed as initial.theta_dot in the gait file or change h_d"
        )


class PoincareError(BipedPinError, RuntimeError):
    """The return map cannot be evaluated (the step fails) or Newton did not converge."""


class RolloutError(BipedPinError, ValueError):
    """A rollout's inputs are malformed (shapes, non-finite values, too large a batch)."""


class DisturbanceError(RolloutError):
    """A walk's disturbance is malformed or outside its documented range (names the field, walk and step).

    A :class:`RolloutError` because the rollout takes the same disturbances as ``simulate``.
    """


class RobustnessError(BipedPinError, ValueError):
    """A robustness study cannot run: a bad setting (negative sigma, an empty box) or no stable fixed point."""


class VirtualConstraintError(BipedPinError, ValueError):
    """A virtual constraint is invalid (degree too low, not monotonic, bad endpoints)."""


class UrdfExportError(BipedPinError, ValueError):
    """The URDF would be rejected or silently changed by a consumer (names the link and the bound)."""


class OutputError(BipedPinError, OSError):
    """An output path cannot be written (names the path, the reason and the remedy)."""


class StateError(BipedPinError, ValueError):
    """A state or an argument of a physics function is malformed (wrong shape, not finite, ...)."""


class ArgumentError(BipedPinError, ValueError):
    """An argument of a public function is outside its accepted range (names the parameter and the range)."""


class NonFiniteResultError(BipedPinError, ArithmeticError):
    """A computed result is not a finite number (it is never printed or written as one)."""


class SweepSpecError(BipedPinError, ValueError):
    """A sweep spec (SPEC.toml) is malformed: unknown parameter, empty or inverted range, too many points."""


class SchedulerError(BipedPinError, RuntimeError):
    """The Dask scheduler of a sweep cannot be reached or started (names the address and the remedy)."""


class SweepFolderBusyError(SweepSpecError):
    """Another sweep client holds the output folder's lock.

    Attributes:
        pid: Process id of the client holding it (None when it has not written it yet).
    """

    def __init__(self, message: str, pid: int | None) -> None:
        self.pid = pid
        super().__init__(message)


class SweepJournalError(SweepSpecError):
    """A line of a sweep's journal (``rows.jsonl``) is not a row.

    Attributes:
        line: The line number (1 for the first line).
    """

    def __init__(self, message: str, line: int) -> None:
        self.line = line
        super().__init__(message)


def in_chain(error: BaseException, kind: type[BaseException] | tuple[type[BaseException], ...]) -> BaseException | None:
    """The first exception of type ``kind`` among ``error`` and its causes and contexts, or None.

    An exception raised by a signal handler while an extension runs Python code of its own
    comes back wrapped: numba, boxing a compiled function's result, turns it into a
    ``SystemError`` whose context is the original (a ``KeyboardInterrupt``, a point's timeout).
    """
    seen: set[int] = set()
    current: BaseException | None = error
    while current is not None and id(current) not in seen:
        if isinstance(current, kind):
            return current
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None
