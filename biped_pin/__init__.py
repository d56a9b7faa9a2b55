"""biped_pin: design, simulate and certify single-DOF linkage-coordinated planar bipeds.

Pipeline (one module per stage): :mod:`~biped_pin.mechanism.target_gait` -> :mod:`~biped_pin.mechanism.kinematics`
-> :mod:`~biped_pin.mechanism.synthesis` -> :mod:`~biped_pin.mechanism.composition` -> :mod:`~biped_pin.model.urdf`
-> :mod:`~biped_pin.model.robot` -> :mod:`~biped_pin.model.walker` -> :mod:`~biped_pin.dynamics.reduced`
-> :mod:`~biped_pin.dynamics.impact`. Conventions (axes, signs, coordinates) are in
:mod:`~biped_pin.conventions`. ``import biped_pin`` stays light: Pinocchio-based modules are
imported on use.
"""

__version__ = "0.1.0"

from biped_pin.errors import BipedPinError  # noqa: E402
from biped_pin.mechanism.design import BipedDesign, paper_design
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.inertia import LinkMasses

__all__ = ["__version__", "BipedDesign", "LegGeometry", "LinkMasses", "paper_design", "BipedPinError"]
