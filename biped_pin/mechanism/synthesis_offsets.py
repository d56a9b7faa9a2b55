"""The crank phase and body pitch of a *given* leg for a target gait (eqs. (15) + (17) over the offsets only)."""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import least_squares

from biped_pin.mechanism.assembly import check_assembly
from biped_pin.mechanism.geometry import LegGeometry
from biped_pin.mechanism.synthesis import fit_result
from biped_pin.mechanism.synthesis_objectives import (
    TWO_PI,
    SynthesisSettings,
    aligned,
    generated_angles,
    window_nodes,
)
from biped_pin.mechanism.synthesis_result import StageStats, SynthesisResult
from biped_pin.mechanism.target_gait import TargetGait


def fit_offsets(
    geometry: LegGeometry, target: TargetGait, settings: SynthesisSettings | None = None
) -> SynthesisResult:
    """Best crank phase ``phi0`` and body pitch ``body_pitch0`` of a *given* leg for ``target``.

    Minimises ``f_fem + f_tib`` (eqs. (15) + (17)) over the two offsets only: a scan of ``phi0``
    over a full turn with ``body_pitch0`` eliminated in closed form, then a least-squares polish.
    Useful to ask how well an existing design (e.g. the paper's) follows a target.

    Args:
        geometry: The leg (must assemble over the whole turn).
        target: The target gait.
        settings: ``window``, ``samples``, ``eval_samples`` and ``polish_tol`` are used.

    Returns:
        A result with the unchanged geometry (``stages`` holds one ``"offsets"`` entry).
    """
    settings = settings if settings is not None else SynthesisSettings()
    started = time.perf_counter()
    check_assembly(geometry)
    phase, weight = window_nodes(settings.window, settings.samples)
    targets = np.concatenate([target.femur_at(phase), target.tibia_at(phase)])
    w2 = np.concatenate([weight, weight])

    def errors(phi0: np.ndarray) -> np.ndarray:
        femur, tibia = generated_angles(geometry, 0.0, 0.0, phase[None, :] - phi0[:, None] / TWO_PI)
        return aligned(targets[None, :] - np.concatenate([femur, tibia], axis=1))

    scan = np.linspace(0.0, TWO_PI, 720, endpoint=False)
    err = errors(scan)
    err = err - (err @ w2 / w2.sum())[:, None]
    k = int(np.argmin((err**2) @ w2))

    def residuals(y: np.ndarray) -> np.ndarray:
        result: np.ndarray = np.sqrt(w2) * (errors(np.array([y[0]]))[0] - y[1])
        return result

    e0 = errors(scan[k : k + 1])[0]
    y0 = np.array([scan[k], float(e0 @ w2 / w2.sum())])
    tol = settings.polish_tol
    sol = least_squares(residuals, y0, xtol=tol, ftol=tol, gtol=tol, method="lm")
    cost = float(np.sum(sol.fun**2))
    stats = StageStats(
        stage="offsets",
        branch=int(geometry.femur_branch),
        cost=cost,
        branch_costs=((int(geometry.femur_branch), cost),),
        nfev=scan.size,
        nit=1,
        polish_nfev=int(sol.nfev),
        message=str(sol.message),
    )
    return fit_result(geometry, float(sol.x[0]), float(sol.x[1]), target, settings, (stats,), started)
