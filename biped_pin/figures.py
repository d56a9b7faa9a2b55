"""Figures like the paper's (Figs. 3-6), written to files.

Matplotlib is imported only inside the functions, through the object-oriented API with the Agg
canvas (no pyplot, no global backend switch, never a window), so ``import biped_pin`` stays light.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from .synthesis import SynthesisResult

__all__ = ["plot_synthesis"]

_INSTALL_HINT = "plotting needs matplotlib: pip install 'matplotlib>=3.8'"


def _new_figure(width_in: float, height_in: float) -> Any:
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(_INSTALL_HINT) from e
    fig = Figure(figsize=(width_in, height_in))
    FigureCanvasAgg(fig)
    return fig


def plot_synthesis(result: SynthesisResult, path: str | Path, *, dpi: int = 150) -> Path:
    """Fig. 3 of the paper: mechanism-generated vs target femur and tibia angles over a stride.

    Generated femur dash-dot, generated tibia dashed, target femur solid, target tibia dotted;
    the stance step is stride phase 0 .. 0.5 and the step boundary (touchdown of the other leg)
    is marked with a vertical line.

    Args:
        result: A synthesis result (its ``curves`` are drawn).
        path: Output PNG file (parent directories are created).
        dpi: Resolution [dots per inch].

    Returns:
        The path written.
    """
    curves = result.curves
    fig = _new_figure(7.0, 4.2)
    ax = fig.add_subplot(1, 1, 1)
    deg = 180.0 / math.pi
    ax.plot(curves.phase, curves.femur_target * deg, "-", color="C0", label="femur target")
    ax.plot(curves.phase, curves.femur * deg, "-.", color="C0", label="femur mechanism")
    ax.plot(curves.phase, curves.tibia_target * deg, ":", color="C3", label="tibia target")
    ax.plot(curves.phase, curves.tibia * deg, "--", color="C3", label="tibia mechanism")
    ax.axvline(0.5, color="0.5", linewidth=0.8)
    ymin, ymax = ax.get_ylim()
    ax.text(0.25, ymax, "stance step", ha="center", va="top", fontsize=8, color="0.4")
    ax.text(0.75, ymax, "swing (same leg, next step)", ha="center", va="top", fontsize=8, color="0.4")
    ax.set_ylim(ymin, ymax + 0.06 * (ymax - ymin))
    ax.set_xlim(0.0, 1.0)
    ax.set_xlabel("stride phase [-] (0 = touchdown)")
    ax.set_ylabel("absolute angle from +x [deg]")
    ax.set_title(
        f"{Path(result.target.source).name}: femur RMS {result.femur_rms_deg:.2f} deg, "
        f"tibia RMS {result.tibia_rms_deg:.2f} deg ({result.window})",
        fontsize=9,
    )
    ax.grid(True, linewidth=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi, format="png")
    return out
