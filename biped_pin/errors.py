"""Exceptions raised by biped_pin.

Every error a user can trigger derives from :class:`BipedPinError`, carries the data that
identifies the problem (lengths, crank angle, file and row, ...) and says how to fix it.
The CLI turns any :class:`BipedPinError` into a one-line message and exit code 1.
"""

from __future__ import annotations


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


class OutputError(BipedPinError, OSError):
    """An output path cannot be written (names the path, the reason and the remedy)."""


class StateError(BipedPinError, ValueError):
    """A state or an argument of a physics function is malformed (wrong shape, not finite, ...)."""


class NonFiniteResultError(BipedPinError, ArithmeticError):
    """A computed result is not a finite number (it is never printed or written as one)."""
