"""Figures like the paper's (Figs. 3-6), written to files.

Matplotlib is imported only inside the functions, through the object-oriented API with the Agg
canvas (no pyplot, no global backend switch, never a window), so ``import biped_pin`` stays light.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from biped_pin.walking.trajectory import Trajectory

__all__ = ["plot_synthesis", "plot_joint_trajectories", "plot_torque_power", "plot_ground_reaction"]


class _Curves(Protocol):
    """Generated and target angles (n,) [rad] over the stride phase (n,) [-]."""

    @property
    def phase(self) -> NDArray[np.float64]: ...
    @property
    def femur(self) -> NDArray[np.float64]: ...
    @property
    def tibia(self) -> NDArray[np.float64]: ...
    @property
    def femur_target(self) -> NDArray[np.float64]: ...
    @property
    def tibia_target(self) -> NDArray[np.float64]: ...


class _Source(Protocol):
    @property
    def source(self) -> str: ...


class SynthesisFit(Protocol):
    """What :func:`plot_synthesis` draws of a :class:`~biped_pin.mechanism.synthesis_result.SynthesisResult`
    (a protocol: that module imports this one for its lazy ``.plot()``, so this one cannot import it)."""

    @property
    def curves(self) -> _Curves: ...
    @property
    def target(self) -> _Source: ...
    @property
    def window(self) -> str: ...
    @property
    def femur_rms_deg(self) -> float: ...
    @property
    def tibia_rms_deg(self) -> float: ...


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


def plot_synthesis(result: SynthesisFit, path: str | Path, *, dpi: int = 150) -> Path:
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
    return _write_png(fig, out, dpi)


def _write_png(fig: Any, out: Path, dpi: int) -> Path:
    """Saves ``fig`` as a PNG stamped as biped_pin's ``figure`` (the caller has checked ``out``)."""
    import io

    from biped_pin.output import generator_version, stamp_png, write_bytes_atomic

    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=dpi, format="png", metadata={"Software": f"biped_pin {generator_version()}"})
    write_bytes_atomic(out, stamp_png(buffer.getvalue(), f"biped_pin {generator_version()}", kind="figure"), force=True)
    return out


# --------------------------------------------------------------------------- walking (Figs. 4-6)


def impact_times(traj: Trajectory) -> list[float]:
    """Times of the touchdown impacts of a trajectory [s] (where the step index changes)."""
    changes = [k for k in range(1, traj.step.size) if traj.step[k] != traj.step[k - 1]]
    return [float(traj.t[k]) for k in changes]


def _by_step(traj: Trajectory, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t, values) with a NaN between steps, so a plotted line jumps at an impact."""
    cuts = np.flatnonzero(np.diff(traj.step)) + 1
    return np.insert(np.asarray(traj.t, float), cuts, np.nan), np.insert(np.asarray(values, float), cuts, np.nan)


def _plot(ax: Any, traj: Trajectory, values: np.ndarray, *args: Any, **kwargs: Any) -> None:
    ax.plot(*_by_step(traj, values), *args, **kwargs)


def _mark_steps(axes: list[Any], traj: Trajectory) -> None:
    """Dotted grey lines at the impacts; a dashed red line where a walk that failed stopped."""
    t0, t1 = float(traj.t[0]), float(traj.t[-1])
    for ax in axes:
        for t in impact_times(traj):
            ax.axvline(t, color="0.55", linestyle=":", linewidth=0.9)
        if not traj.completed:
            ax.axvline(t1, color="C3", linestyle="--", linewidth=1.0)
        ax.grid(True, linewidth=0.3)
        ax.set_xlim(t0, t1 + 0.02 * max(t1 - t0, 1e-9))


def _title(traj: Trajectory, what: str) -> str:
    steps = len(traj.post_impact_states)
    impacts = f"{steps} impact{'s' if steps != 1 else ''}"
    if traj.completed:
        return f"{what}: {impacts}, completed (dotted: impacts)"
    return f"{what}: {impacts}, stopped by {traj.reason.name} (dotted: impacts, dashed: stop)"


def _save(fig: Any, path: str | Path, dpi: int) -> Path:
    fig.tight_layout()
    out = Path(path)
    return _write_png(fig, out, dpi)


def _two_panels(height: float) -> tuple[Any, Any, Any]:
    """A 7-inch-wide figure of two stacked panels sharing the time axis."""
    fig = _new_figure(7.0, height)
    top = fig.add_subplot(2, 1, 1)
    return fig, top, fig.add_subplot(2, 1, 2, sharex=top)


def _finish(
    fig: Figure, top: Axes, bottom: Axes, traj: Trajectory, what: str, path: str | Path, dpi: int, *, legends: bool
) -> Path:
    """Time label, title, step marks (and legends) of a two-panel walk figure; writes it."""
    bottom.set_xlabel("time [s]")
    top.set_title(_title(traj, what), fontsize=9)
    _mark_steps([top, bottom], traj)
    if legends:
        top.legend(fontsize=8, loc="best")
        bottom.legend(fontsize=8, loc="best")
    return _save(fig, path, dpi)


def plot_joint_trajectories(traj: Trajectory, path: str | Path, *, dpi: int = 150) -> Path:
    """Fig. 4 of the paper: q_i and q_m against time (top), their velocities (bottom).

    The coordinates are the stance leg's of the moment, so q_i jumps by pi and q_m to the new
    stance femur at each impact (dotted lines); a walk that failed ends at a dashed red line.

    Args:
        traj: A simulated walk.
        path: Output PNG file (parent directories are created).
        dpi: Resolution [dots per inch].

    Returns:
        The path written.
    """
    fig, top, bottom = _two_panels(5.6)
    _plot(top, traj, traj.q[:, 0], color="C0", label="$q_i$ (crank, body-relative)")
    _plot(top, traj, traj.q[:, 1], color="C1", label="$q_m$ (stance femur, absolute)")
    _plot(bottom, traj, traj.qd[:, 0], color="C0", label=r"$\dot q_i$")
    _plot(bottom, traj, traj.qd[:, 1], color="C1", label=r"$\dot q_m$")
    top.set_ylabel("angle [rad]")
    bottom.set_ylabel("angular velocity [rad/s]")
    return _finish(fig, top, bottom, traj, "joint angles", path, dpi, legends=True)


def plot_torque_power(traj: Trajectory, path: str | Path, *, dpi: int = 150) -> Path:
    """Fig. 5 of the paper: motor torque u (top) and mechanical power |u dq_i| (bottom).

    Args:
        traj: A simulated walk.
        path: Output PNG file (parent directories are created).
        dpi: Resolution [dots per inch].

    Returns:
        The path written.
    """
    fig, top, bottom = _two_panels(5.0)
    _plot(top, traj, traj.u, color="C2")
    top.axhline(0.0, color="0.3", linewidth=0.6)
    _plot(bottom, traj, np.abs(traj.power), color="C4")
    top.set_ylabel("motor torque u [N m]")
    bottom.set_ylabel(r"power $|u\,\dot q_i|$ [W]")
    return _finish(fig, top, bottom, traj, "motor torque and power", path, dpi, legends=False)


def plot_ground_reaction(traj: Trajectory, mu: float, path: str | Path, *, dpi: int = 150) -> Path:
    """Fig. 6 of the paper: F_N and F_T at the stance foot (top), |F_T / F_N| against mu (bottom).

    Args:
        traj: A simulated walk (ground frame: F_T along the ground, F_N normal to it).
        mu: Friction coefficient drawn as the CG3 limit [-].
        path: Output PNG file (parent directories are created).
        dpi: Resolution [dots per inch].

    Returns:
        The path written.
    """
    fig, top, bottom = _two_panels(5.0)
    f_t, f_n = traj.grf[:, 0], traj.grf[:, 1]
    _plot(top, traj, f_n, color="C0", label="$F_N$ (normal)")
    _plot(top, traj, f_t, color="C1", label="$F_T$ (tangential)")
    top.axhline(0.0, color="0.3", linewidth=0.6)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(f_n > 0.0, np.abs(f_t) / f_n, np.nan)
    _plot(bottom, traj, ratio, color="C2", label="$|F_T / F_N|$")
    bottom.axhline(mu, color="C3", linestyle="--", linewidth=1.0, label=f"$\\mu$ = {mu:g}")
    top.set_ylabel("ground reaction [N]")
    bottom.set_ylabel("friction ratio [-]")
    peak = float(np.nanmax(ratio)) if np.any(np.isfinite(ratio)) else 0.0
    bottom.set_ylim(0.0, max(1.15 * mu, min(1.05 * peak, 3.0 * mu)))  # a spike as F_N -> 0 is clipped
    return _finish(fig, top, bottom, traj, "ground reaction at the stance foot", path, dpi, legends=True)
