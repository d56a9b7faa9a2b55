"""The figure of a sweep: a line plot over one parameter, a map over two.

Statuses are marked the same way everywhere: stable (filled green), feasible but not stable
(orange), infeasible (grey cross), failed / timed out / worker died (red x).
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from biped_pin.app.figures import _new_figure
from biped_pin.output import generator_version, stamp_png, write_bytes_atomic

if TYPE_CHECKING:  # pragma: no cover - matplotlib is imported when a figure is drawn
    from matplotlib.figure import Figure

#: status -> (marker, colour, label, map level)
_STYLE = {
    "stable": ("o", "tab:green", "stable", 3),
    "unstable": ("s", "tab:orange", "feasible, not stable", 2),
    "infeasible": ("x", "0.5", "infeasible", 1),
    "failed": ("X", "tab:red", "failed / timeout", 0),
}


def _style(status: object) -> tuple[str, str, str, int]:
    return _STYLE.get(str(status), _STYLE["failed"])


def _num(v: object) -> float:
    try:
        return float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan


def _line(fig: Figure, rows: Sequence[Mapping[str, object]], name: str) -> None:
    top, bottom = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2, sharex=None)
    rows = sorted(rows, key=lambda r: _num(r[name]))
    x = np.array([_num(r[name]) for r in rows])
    top.plot(x, [_num(r.get("spectral_radius")) for r in rows], "-", color="0.7", zorder=1)
    bottom.plot(x, [_num(r.get("peak_torque_Nm")) for r in rows], "-", color="0.7", zorder=1)
    for status in _STYLE:
        pick = [r for r in rows if _style(r.get("status"))[2] == _STYLE[status][2]]
        if not pick:
            continue
        marker, colour, label, _ = _STYLE[status]
        xs = [_num(r[name]) for r in pick]
        top.scatter(xs, [_num(r.get("spectral_radius")) for r in pick], marker=marker, c=colour, label=label, zorder=2)
        bottom.scatter(xs, [_num(r.get("peak_torque_Nm")) for r in pick], marker=marker, c=colour, zorder=2)
        for xv in xs if status != "stable" else ():
            top.axvline(xv, color=colour, alpha=0.15, lw=6)
    top.axhline(1.0, color="k", ls=":", lw=0.8)
    top.set_ylabel("spectral radius")
    top.legend(fontsize=7)
    bottom.set_ylabel("peak torque [N m]")
    bottom.set_xlabel(name)


def _map(fig: Figure, rows: Sequence[Mapping[str, object]], xname: str, yname: str) -> None:
    ax = fig.add_subplot(1, 1, 1)
    xs = sorted({_num(r[xname]) for r in rows})
    ys = sorted({_num(r[yname]) for r in rows})
    if len(xs) * len(ys) == len(rows) and len(xs) > 1 and len(ys) > 1:
        grid = np.full((len(ys), len(xs)), np.nan)
        for r in rows:
            grid[ys.index(_num(r[yname])), xs.index(_num(r[xname]))] = _style(r.get("status"))[3]
        ax.pcolormesh(xs, ys, grid, shading="nearest", cmap="RdYlGn", vmin=0, vmax=3, alpha=0.6)
    for status, (marker, colour, label, _) in _STYLE.items():
        pick = [r for r in rows if _style(r.get("status"))[2] == _STYLE[status][2]]
        if pick:
            ax.scatter(
                [_num(r[xname]) for r in pick], [_num(r[yname]) for r in pick], marker=marker, c=colour, label=label
            )
    ax.set_xlabel(xname)
    ax.set_ylabel(yname)
    ax.legend(fontsize=7, loc="best")


def plot_sweep(
    rows: Sequence[Mapping[str, object]],
    parameter_names: Sequence[str],
    path: str | Path,
    title: str = "",
    marks: Sequence[tuple[float, float, str]] = (),
    *,
    dpi: int = 120,
) -> Path:
    """Draws the sweep's figure to ``path`` (PNG, written atomically).

    Args:
        rows: The rows (parameter and outcome columns).
        parameter_names: The swept parameters; the first two are drawn.
        path: Output PNG.
        title: Figure title.
        marks: Points to annotate on a two-parameter map: (x, y, label).
        dpi: Resolution.
    """
    fig = _new_figure(6.4, 5.0)
    if len(parameter_names) == 1:
        _line(fig, rows, parameter_names[0])
    else:
        _map(fig, rows, parameter_names[0], parameter_names[1])
        ax = fig.axes[0]
        for x, y, label in marks:
            ax.plot([x], [y], marker="*", ms=14, color="k")
            ax.annotate(label, (x, y), textcoords="offset points", xytext=(6, 6), fontsize=8)
    fig.suptitle(title or f"sweep over {', '.join(parameter_names)}", fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format="png")
    data = stamp_png(buf.getvalue(), f"biped_pin {generator_version()} sweep figure", kind="figure")
    return write_bytes_atomic(Path(path), data, force=True)  # the CLI checks the path before the sweep
