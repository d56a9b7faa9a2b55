"""Walking figures (Figs. 4-6): valid, non-blank PNGs drawn from a trajectory's data."""

from __future__ import annotations

import numpy as np
import pytest

from biped_pin.app.figures import (
    _by_step,
    impact_times,
    plot_ground_reaction,
    plot_joint_trajectories,
    plot_torque_power,
)
from biped_pin.walking.trajectory import StepSummary, StopReason, Trajectory

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _summary(k: int, stance: str) -> StepSummary:
    nan = float("nan")
    return StepSummary(k, stance, 0.3, 0.245, 0.8, 2.0, 20.0, 0.5, 20.0, 1.0, (nan, nan))


def _trajectory(reason: StopReason = StopReason.FRICTION) -> Trajectory:
    """Two synthetic steps (0.3 s, then a partial 0.1 s) with a jump at the impact, t = 0.3 s."""
    t0 = np.linspace(0.0, 0.3, 151)
    t1 = np.linspace(0.3, 0.4, 51)
    t = np.concatenate([t0, t1])
    step = np.concatenate([np.zeros(t0.size, int), np.ones(t1.size, int)])
    phase = np.concatenate([t0 / 0.3, (t1 - 0.3) / 0.3])
    q = np.column_stack([-0.58 - np.pi * phase, -1.07 - 0.77 * phase])
    qd = np.column_stack([-np.pi / 0.3 + np.sin(7 * t), -2.6 + np.cos(5 * t)])
    u = 2.0 * np.sin(2 * np.pi * phase)
    grf = np.column_stack([10.0 * np.sin(2 * np.pi * phase), 60.0 + 20.0 * np.cos(2 * np.pi * phase)])
    grf[-1, 1] = 0.0  # F_N reaching zero at the end: the ratio must not blow the axis up
    return Trajectory(
        t=t,
        q=q,
        qd=qd,
        u=u,
        power=u * qd[:, 0],
        grf=grf,
        step=step,
        stance_foot_x=np.where(step == 0, 0.0, 0.245),
        steps=(_summary(0, "right"), _summary(1, "left")),
        reason=reason,
        detail="synthetic",
        post_impact_states=np.zeros((1, 4)),
        pre_impact_states=np.zeros((1, 4)),
        stances=("right", "left"),
    )


def _distinct_colours(path) -> int:
    from PIL import Image

    with Image.open(path) as image:
        assert image.format == "PNG"
        rgb = np.asarray(image.convert("RGB")).reshape(-1, 3)
    return len(np.unique(rgb, axis=0))


PLOTS = {
    "fig4": lambda traj, path: plot_joint_trajectories(traj, path, dpi=72),
    "fig5": lambda traj, path: plot_torque_power(traj, path, dpi=72),
    "fig6": lambda traj, path: plot_ground_reaction(traj, 0.65, path, dpi=72),
}


@pytest.mark.parametrize("plot", PLOTS.values(), ids=PLOTS.keys())
@pytest.mark.parametrize("reason", [StopReason.COMPLETED, StopReason.FRICTION], ids=["completed", "failed"])
def test_walking_figures_are_valid_and_not_blank(tmp_path, plot, reason):
    path = plot(_trajectory(reason), tmp_path / "sub" / "fig.png")
    assert path == tmp_path / "sub" / "fig.png"
    assert path.read_bytes()[:8] == PNG_MAGIC
    # Curves, text and grid lines give antialiased colours; a blank canvas has one or two.
    assert _distinct_colours(path) > 50, f"{path.name} of a {reason.name} walk looks blank"


def test_impacts_are_where_the_step_index_changes():
    traj = _trajectory()
    assert impact_times(traj) == [pytest.approx(0.3)]
    t, values = _by_step(traj, traj.q[:, 0])
    # One NaN between the steps: the line jumps at the impact instead of drawing a vertical stroke.
    assert t.size == traj.t.size + 1 and np.isnan(values).sum() == 1
    cut = int(np.flatnonzero(np.isnan(values))[0])
    assert t[cut - 1] == pytest.approx(0.3) and t[cut + 1] == pytest.approx(0.3)
