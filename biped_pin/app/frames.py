"""Animation frames (pure): a walk resampled at a frame rate and assembled into tree configurations."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from biped_pin._common import readonly
from biped_pin.errors import ViewerError
from biped_pin.model.robot import assemble_configuration

if TYPE_CHECKING:
    from biped_pin.model.robot import RobotModel
    from biped_pin.walking.trajectory import Trajectory

FloatArray = NDArray[np.float64]

#: Frames per second of the animation.
DEFAULT_FPS: float = 30.0


# --------------------------------------------------------------------------- frames (pure)


@dataclass(frozen=True)
class FrameSchedule:
    """A trajectory resampled at a fixed frame rate.

    Attributes:
        fps: Frames per second [1/s].
        t: Frame times (n,) [s] (the last frame is the trajectory's end).
        q: (q_i, q_m) of the stance leg of the moment (n, 2) [rad].
        step: Step index of each frame (n,).
        stance: Stance leg of each frame.
        stance_foot_x: Ground x of the stance foot (n,) [m].
    """

    fps: float
    t: FloatArray
    q: FloatArray
    step: NDArray[np.int64]
    stance: tuple[str, ...]
    stance_foot_x: FloatArray

    def __len__(self) -> int:
        return int(self.t.size)


def frame_schedule(trajectory: Trajectory, fps: float = DEFAULT_FPS) -> FrameSchedule:
    """Resamples ``trajectory`` at ``fps``, interpolating (q_i, q_m) linearly within each step.

    A frame at an impact instant shows the post-impact labels (the new stance leg).

    Raises:
        ViewerError: ``fps`` is not positive or the trajectory has no samples.
    """
    if not (math.isfinite(fps) and fps > 0.0):
        raise ViewerError(f"fps must be a positive number, got {fps!r}")
    t = np.asarray(trajectory.t, float)
    if t.size == 0:
        raise ViewerError("the trajectory has no samples to animate")
    steps = np.asarray(trajectory.step, int)
    count = int(math.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    times = t[0] + np.arange(count) / fps
    if t[-1] - times[-1] > 1e-9:
        times = np.append(times, t[-1])
    ids = np.unique(steps)
    starts = np.array([t[steps == k][0] for k in ids])
    frame_step = ids[np.clip(np.searchsorted(starts, times + 1e-12, side="right") - 1, 0, ids.size - 1)]
    q = np.empty((times.size, 2))
    foot = np.empty(times.size)
    for k in ids:
        rows, where = steps == k, frame_step == k
        ts = t[rows]
        for j in range(2):
            q[where, j] = np.interp(times[where], ts, trajectory.q[rows, j])
        foot[where] = trajectory.stance_foot_x[rows][0]
    stances = tuple(trajectory.stances[int(k)] for k in frame_step)
    return FrameSchedule(float(fps), readonly(times), readonly(q), frame_step.astype(np.int64), stances, readonly(foot))


def animation_frames(robot: RobotModel, trajectory: Trajectory, fps: float = DEFAULT_FPS) -> list[FloatArray]:
    """Full tree configurations (nq,) of the walk at ``fps`` (loops closed, stance foot on the ground).

    Each frame is :func:`biped_pin.model.robot.assemble_configuration` of the interpolated
    (q_i, q_m) with that frame's stance leg and its foot at ``(stance_foot_x, 0)``.
    """
    return configurations(robot, frame_schedule(trajectory, fps))


def configurations(robot: RobotModel, schedule: FrameSchedule) -> list[FloatArray]:

    return [
        assemble_configuration(robot, float(q[0]), float(q[1]), stance=stance, stance_foot=(float(x), 0.0))
        for q, stance, x in zip(schedule.q, schedule.stance, schedule.stance_foot_x, strict=True)
    ]
