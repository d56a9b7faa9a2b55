"""A slice of the basin of attraction: which post-impact velocity errors the walker comes back from.

The slice is a grid of post-impact deviations of the fixed point's theta_dot (dq_m, the stance
leg's rate) and crank rate (dq_i), the angles kept at the fixed point's; each cell is one walk of
the batched rollout (all cells in one call), and a cell *converges* when its walk survives
(:func:`biped_pin.stability.disturbed_walks.survival`: every step walked and back within the
stated distance of x*). The library returns the data; the figure is drawn in
:mod:`biped_pin.app.robustness_figure`.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from biped_pin._common import readonly
from biped_pin.errors import RobustnessError
from biped_pin.stability.disturbed_walks import NOT_RETURNED, WalkSetting, survival

#: Cell codes of :attr:`BasinSlice.cells`.
CONVERGED, NOT_BACK, STOPPED = 0, 1, 2


@dataclass(frozen=True)
class BasinSlice:
    """The basin slice (SI units; read-only arrays).

    Attributes:
        theta_rate: Deviations of the post-impact theta_dot (dq_m), the grid's columns (n,) [rad/s].
        crank_rate: Deviations of the post-impact crank rate (dq_i), the grid's rows (m,) [rad/s].
        cells: (m, n) codes: CONVERGED, NOT_BACK (walked every step, not back), STOPPED (fell, slipped, ...).
        fraction: Share of the box's cells that converge.
        failures: How the cells that do not converge fail, by reason, with their counts.
        steps: Steps of each walk.
        tol: The distance of "back" [rad, rad/s].
        center: The fixed point's post-impact state x* (4,).
    """

    theta_rate: NDArray[np.float64]
    crank_rate: NDArray[np.float64]
    cells: NDArray[np.int8]
    fraction: float
    failures: tuple[tuple[str, int], ...]
    steps: int
    tol: float
    center: NDArray[np.float64]


def basin_slice(
    setting: WalkSetting, theta_rate_half_width: float, crank_rate_half_width: float, size: int, tol: float
) -> BasinSlice:
    """The size x size slice over the box |d theta_dot| <= theta half-width, |d crank rate| <= crank half-width.

    Raises:
        RobustnessError: an empty box (a half-width <= 0 or not finite) or fewer than 2 cells a side.
    """
    for name, value in (
        ("theta_rate_half_width", theta_rate_half_width),
        ("crank_rate_half_width", crank_rate_half_width),
    ):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
            raise RobustnessError(
                f"basin box: {name} must be a number of rad/s > 0 (an empty box has no basin), got {value!r}"
            )
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 2:
        raise RobustnessError(f"basin box: size must be a whole number of cells >= 2 a side, got {size!r}")
    theta = np.linspace(-theta_rate_half_width, theta_rate_half_width, size)
    crank = np.linspace(-crank_rate_half_width, crank_rate_half_width, size)
    d_crank, d_theta = np.meshgrid(crank, theta, indexing="ij")
    starts = setting.starts(size * size)
    starts[:, 2] += d_crank.reshape(-1)
    starts[:, 3] += d_theta.reshape(-1)
    s = survival(setting.walk(starts), setting.state, tol, setting.options.mu)
    cells = np.array(
        [
            CONVERGED if ok else NOT_BACK if f == NOT_RETURNED else STOPPED
            for ok, f in zip(s.survived, s.failure, strict=True)
        ]
    )
    failures = Counter(f for f in s.failure if f)
    return BasinSlice(
        theta_rate=readonly(theta),
        crank_rate=readonly(crank),
        cells=_frozen(cells.reshape(size, size).astype(np.int8)),
        fraction=float(np.mean(s.survived)),
        failures=tuple(sorted(failures.items(), key=lambda kv: -kv[1])),
        steps=int(setting.options.steps),
        tol=float(tol),
        center=readonly(setting.state),
    )


def _frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array
