"""biped_pin: design, simulate and certify single-DOF linkage-coordinated planar bipeds.

The package is laid out like the pipeline, one subpackage per layer, each importing only
from the layers before it (the order is ``_LAYERS`` below; ``tests/test_imports.py`` checks the
imports, this list and the docs against it):

* :mod:`biped_pin.mechanism` — target gait, leg geometry and inertia, kinematics, synthesis,
  biped composition (double support);
* :mod:`biped_pin.model` — URDF + closures sidecar, MJCF, the Pinocchio model, walkers;
* :mod:`biped_pin.dynamics` — reduced dynamics of eq. (1), ground reaction, impact map,
  the tabulated fast model;
* :mod:`biped_pin.walking` — virtual constraint, controllers, gaits, hybrid simulation;
* :mod:`biped_pin.stability` — zero dynamics, Poincare map, the gait certificate;
* :mod:`biped_pin.optimization` — the u^4 gait optimisation (eq. 18) and its verification;
* :mod:`biped_pin.io` — design and gait files;
* :mod:`biped_pin.studies` — sweeps, their journal and executors, the speed band and readings;
* :mod:`biped_pin.app` — the main job, report, figures, viewer and the ``biped-pin`` CLI.

Conventions (axes, signs, coordinates) are in :mod:`biped_pin.conventions`, the paper's
numbers in :mod:`biped_pin.paper`, every exception in :mod:`biped_pin.errors`.

The names below are the public API. They are resolved on first use (PEP 562), so
``import biped_pin`` stays light: Pinocchio, SciPy and matplotlib load only when needed.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

#: The layers in pipeline order, written once: a module belongs to the first entry it starts with
#: and imports only from its own layer or earlier ones. The first is the base (no pipeline imports).
_LAYERS: tuple[tuple[str, ...], ...] = (
    (
        "biped_pin.conventions",
        "biped_pin.errors",
        "biped_pin.paper",
        "biped_pin._common",
        "biped_pin.output_stamps",
        "biped_pin.output",
        "biped_pin.scratch",
        "biped_pin.ranges",
        "biped_pin._checks",
    ),
    ("biped_pin.mechanism",),
    ("biped_pin.model",),
    ("biped_pin.dynamics",),
    ("biped_pin.walking",),
    ("biped_pin.stability",),
    ("biped_pin.optimization",),
    ("biped_pin.io",),
    ("biped_pin.studies",),
    ("biped_pin.app",),
)

#: Public name -> module that defines it.
_API: dict[str, str] = {
    # designs and the paper's example
    "BipedDesign": "biped_pin.mechanism.design",
    "LegGeometry": "biped_pin.mechanism.geometry",
    "LinkMasses": "biped_pin.mechanism.inertia",
    "paper_design": "biped_pin.mechanism.design",
    "load_design": "biped_pin.io.design_toml",
    "save_design": "biped_pin.io.design_toml",
    "replace_geometry": "biped_pin.mechanism.design",
    # target gaits and synthesis
    "TargetGait": "biped_pin.mechanism.target_gait",
    "winter_target": "biped_pin.mechanism.target_gait_csv",
    "load_target_csv": "biped_pin.mechanism.target_gait_csv",
    "SynthesisSettings": "biped_pin.mechanism.synthesis_objectives",
    "synthesize": "biped_pin.mechanism.synthesis",
    "design_double_support": "biped_pin.mechanism.composition",
    # model export
    "write_model_files": "biped_pin.model.urdf",
    "write_mjcf": "biped_pin.model.mjcf",
    "build_robot_model": "biped_pin.model.robot_build",
    "paper_walker": "biped_pin.model.walker_build",
    "walker_from_files": "biped_pin.model.walker_build",
    # dynamics and impact
    "reduced_dynamics": "biped_pin.dynamics.reduced",
    "ground_reaction": "biped_pin.dynamics.reduced",
    "mass_properties": "biped_pin.dynamics.reduced",
    "impact_map": "biped_pin.dynamics.impact",
    "tabulate": "biped_pin.dynamics.tabulated",
    # gaits and simulation
    "Gait": "biped_pin.walking.gait",
    "load_gait": "biped_pin.io.gait_toml",
    "save_gait": "biped_pin.io.gait_toml",
    "default_gait": "biped_pin.io.gait_toml",
    "VirtualConstraint": "biped_pin.walking.virtual_constraint",
    "ComputedTorque": "biped_pin.walking.control",
    "PDControl": "biped_pin.walking.control",
    "Passive": "biped_pin.walking.control",
    "SimulationOptions": "biped_pin.walking.trajectory",
    "simulate": "biped_pin.walking.simulation",
    "rollout": "biped_pin.walking.rollout",
    "Disturbances": "biped_pin.walking.disturbances",
    "RolloutResult": "biped_pin.walking.rollout",
    # stability
    "zero_dynamics": "biped_pin.stability.zero_dynamics",
    "analyse_gait": "biped_pin.stability.certificate",
    "stability_report": "biped_pin.stability.certificate",
    "initial_state": "biped_pin.stability.start_state",
    "compass_envelope": "biped_pin.stability.compass_envelope",
    # optimisation
    "GaitProblem": "biped_pin.optimization.problem",
    "optimize": "biped_pin.optimization.solve",
    "verify": "biped_pin.optimization.verify",
    "walking_envelope": "biped_pin.optimization.envelope",
    "EnvelopeSettings": "biped_pin.optimization.envelope",
    "solve_in_envelope": "biped_pin.optimization.envelope_request",
    # errors
    "BipedPinError": "biped_pin.errors",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str) -> Any:
    """Imports a public name's module on first use (PEP 562)."""
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'biped_pin' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
