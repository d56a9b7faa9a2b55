"""The result of a kinematic synthesis: fit errors per stage, curves for Fig. 3, the fitted design."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from biped_pin.mechanism.assembly import AssemblyReport
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.synthesis_objectives import SynthesisSettings, Window
from biped_pin.mechanism.target_gait import TargetGait

FloatArray = NDArray[np.float64]

# ---------------------------------------------------------------------------------------------
# Result objects


@dataclass(frozen=True)
class StageStats:
    """Optimiser statistics of one synthesis stage.

    Attributes:
        stage: ``"femur"`` or ``"tibia"``.
        branch: Assembly branch of the best solution.
        cost: Final cost (mean-square angle error over the window) [rad^2].
        branch_costs: Best cost per searched branch [rad^2]: the global search's, polished for
            the winning branch (>= PENALTY: nothing buildable on that branch).
        nfev: Cost evaluations (candidates) of the global search, all branches and restarts.
        nit: Differential-evolution generations, all branches and restarts.
        polish_nfev: Residual evaluations of the least-squares polish.
        message: Message of the best branch's least-squares polish.
    """

    stage: str
    branch: int
    cost: float
    branch_costs: tuple[tuple[int, float], ...]
    nfev: int
    nit: int
    polish_nfev: int
    message: str


@dataclass(frozen=True, eq=False)
class SynthesisCurves:
    """Sampled curves over one stride, for plots (all shape (n,)).

    Attributes:
        phase: Stride phase [-], 0 = touchdown; the step boundary is 0.5.
        femur: Mechanism-generated femur angle [rad].
        tibia: Mechanism-generated tibia angle [rad].
        femur_target: Target femur angle [rad].
        tibia_target: Target tibia angle [rad].
    """

    phase: FloatArray
    femur: FloatArray
    tibia: FloatArray
    femur_target: FloatArray
    tibia_target: FloatArray


@dataclass(frozen=True, eq=False)
class SynthesisResult:
    """Outcome of :func:`synthesize` (or :func:`~biped_pin.mechanism.synthesis_offsets.fit_offsets`).

    Attributes:
        geometry: The fitted leg (lengths [m], alpha_mech [rad], branches).
        phi0: Body-relative crank angle at stride phase 0, in [0, 2 pi) [rad].
        body_pitch0: Constant body mounting pitch used during design [rad].
        window: ``"stride"`` or ``"stance"``: where the errors below (and the fit) apply.
        femur_rms_deg: RMS femur-angle error over the window, dense grid [deg].
        femur_max_deg: Largest |femur-angle error| over the window [deg].
        tibia_rms_deg: RMS tibia-angle error over the window [deg].
        tibia_max_deg: Largest |tibia-angle error| over the window [deg].
        target: The target gait fitted.
        curves: Generated and target angles over the whole stride.
        assembly: :func:`biped_pin.mechanism.assembly.check_assembly` of the geometry.
        stages: Optimiser statistics of the femur and the tibia stage.
        wall_time_s: Wall-clock time of the synthesis [s].
        settings: The settings used.
    """

    geometry: LegGeometry
    phi0: float
    body_pitch0: float
    window: Window
    femur_rms_deg: float
    femur_max_deg: float
    tibia_rms_deg: float
    tibia_max_deg: float
    target: TargetGait
    curves: SynthesisCurves
    assembly: AssemblyReport
    stages: tuple[StageStats, ...]
    wall_time_s: float
    settings: SynthesisSettings

    def summary(self) -> dict[str, Any]:
        """JSON-serialisable summary (lengths [m], angles [rad] and ``*_deg``)."""
        g = self.geometry
        a = self.assembly
        return {
            "target": self.target.source,
            "window": self.window,
            "geometry": {
                **g.lengths(),
                "alpha_mech": float(g.alpha_mech),
                "femur_branch": int(g.femur_branch),
                "tibia_branch": int(g.tibia_branch),
            },
            "phi0": float(self.phi0),
            "phi0_deg": math.degrees(self.phi0),
            "body_pitch0": float(self.body_pitch0),
            "body_pitch0_deg": math.degrees(self.body_pitch0),
            "errors_deg": {
                "femur_rms": self.femur_rms_deg,
                "femur_max": self.femur_max_deg,
                "tibia_rms": self.tibia_rms_deg,
                "tibia_max": self.tibia_max_deg,
            },
            "assembly": {
                "grashof": a.grashof.value,
                "min_transmission_deg_femur": math.degrees(math.asin(min(1.0, a.min_transmission_sin_femur))),
                "min_transmission_deg_tibia": math.degrees(math.asin(min(1.0, a.min_transmission_sin_tibia))),
                "max_closure_residual": a.max_closure_residual,
            },
            "stages": [
                {
                    "stage": s.stage,
                    "branch": s.branch,
                    "cost": s.cost,
                    "branch_costs": {str(b): c for b, c in s.branch_costs},
                    "nfev": s.nfev,
                    "nit": s.nit,
                    "polish_nfev": s.polish_nfev,
                    "message": s.message,
                }
                for s in self.stages
            ],
            "wall_time_s": self.wall_time_s,
            "settings": {
                "maxiter": self.settings.maxiter,
                "popsize": self.settings.popsize,
                "restarts": self.settings.restarts,
                "seed": self.settings.seed,
                "samples": self.settings.samples,
                "min_transmission_deg": self.settings.min_transmission_deg,
                "walker": None if self.settings.walker is None else asdict(self.settings.walker),
            },
        }

    def plot(self, path: str | Path) -> Path:
        """Writes a Fig. 3-style PNG of generated vs target angles (see :mod:`biped_pin.app.figures`)."""
        # Lazy on purpose: drawing lives in the app layer and matplotlib loads only for a figure
        # (the one allowed upward import, listed in tests/test_imports.py).
        from biped_pin.app.figures import plot_synthesis

        return plot_synthesis(self, path)
