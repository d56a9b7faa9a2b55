"""The basin-of-attraction slice of a robustness certificate, as a figure (the library returns its data)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from biped_pin.app.figures import _new_figure, _save

if TYPE_CHECKING:  # pragma: no cover
    from biped_pin.stability.basin import BasinSlice


def plot_basin(basin: BasinSlice, path: str | Path, *, title: str = "", dpi: int = 150) -> Path:
    """The slice's cells (converged, walked but not back, stopped) over the post-impact rate deviations.

    Args:
        basin: From :func:`~biped_pin.stability.basin.basin_slice`.
        path: Output PNG file (parent directories are created).
        title: First line of the title (e.g. the gait's name).
        dpi: Resolution [dots per inch].

    Returns:
        The path written.
    """
    from matplotlib.colors import ListedColormap

    fig = _new_figure(6.0, 5.0)
    ax = fig.add_subplot(1, 1, 1)
    dt, dc = basin.theta_rate, basin.crank_rate
    half_t = 0.5 * (dt[1] - dt[0])
    half_c = 0.5 * (dc[1] - dc[0])
    palette = ["#4daf4a", "#ff7f00", "#e41a1c"]
    colours = ListedColormap(palette)
    ax.imshow(
        np.asarray(basin.cells),
        origin="lower",
        cmap=colours,
        vmin=-0.5,
        vmax=2.5,
        aspect="auto",
        extent=(dt[0] - half_t, dt[-1] + half_t, dc[0] - half_c, dc[-1] + half_c),
        interpolation="nearest",
    )
    ax.plot([0.0], [0.0], "k+", markersize=12, label="fixed point")
    labels = ("converged", "walked, not back", "stopped (fall, slip, ...)")
    for colour, label in zip(palette, labels, strict=True):
        ax.plot([], [], "s", color=colour, label=label)
    ax.set_xlabel("post-impact theta_dot deviation [rad/s]")
    ax.set_ylabel("post-impact crank-rate deviation [rad/s]")
    head = f"{title}\n" if title else ""
    ax.set_title(
        f"{head}basin slice: {basin.fraction:.0%} of the box back within {basin.tol:g} after {basin.steps} steps",
        fontsize=9,
    )
    ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    return _save(fig, path, dpi)
