"""biped_pin: design, simulate and certify single-DOF linkage-coordinated planar bipeds.

Pipeline (one module per stage): :mod:`~biped_pin.target_gait` -> :mod:`~biped_pin.kinematics`
-> :mod:`~biped_pin.synthesis` -> :mod:`~biped_pin.composition` -> :mod:`~biped_pin.urdf`
-> :mod:`~biped_pin.model` -> :mod:`~biped_pin.walker` -> :mod:`~biped_pin.dynamics`
-> :mod:`~biped_pin.impact`. Conventions (axes, signs, coordinates) are in
:mod:`~biped_pin.conventions`. ``import biped_pin`` stays light: Pinocchio-based modules are
imported on use.
"""

__version__ = "0.1.0"

from .design import BipedDesign, LegGeometry, LinkMasses, paper_design  # noqa: E402
from .errors import BipedPinError  # noqa: E402

__all__ = ["__version__", "BipedDesign", "LegGeometry", "LinkMasses", "paper_design", "BipedPinError"]
