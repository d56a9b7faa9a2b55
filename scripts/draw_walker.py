"""Draws the paper's biped walking its default gait: a strip of poses, one PNG (the README's picture).

Usage: ``python scripts/draw_walker.py [--out docs/walker.png] [--steps 2] [--poses 9]``. Headless.
The poses are the animation's own (the same frames as ``biped-pin animate``: the full URDF tree
placed by Pinocchio), each link's box drawn as a bar in the sagittal plane, stance leg dark and
swing leg light, later poses stronger. Regenerate the committed picture with the default options.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from biped_pin.app.cli.viz import simulate_gait
from biped_pin.app.figures import _new_figure, _save
from biped_pin.app.frames import configurations, frame_schedule
from biped_pin.app.scene import _placements, _tint, robot_shapes
from biped_pin.io.gait_toml import default_gait
from biped_pin.mechanism.design import paper_design
from biped_pin.model.robot_build import build_robot_model


def draw(out: Path, steps: int, poses: int) -> Path:
    """Writes the strip of ``poses`` poses of a ``steps``-step walk to ``out``."""
    import pinocchio as pin

    design = paper_design()
    trajectory = simulate_gait(design, default_gait(), steps)
    robot = build_robot_model(design)
    schedule = frame_schedule(trajectory)
    shapes = robot_shapes(robot)
    data, gdata = robot.model.createData(), pin.GeometryData(robot.visual_model)
    qs = configurations(robot, schedule)
    picks = np.linspace(0, len(qs) - 1, poses).round().astype(int)
    fig = _new_figure(9.0, 2.6)
    ax = fig.add_subplot(111)
    for rank, i in enumerate(picks):
        alpha = 0.25 + 0.75 * (rank + 1) / len(picks)
        stance = schedule.stance[i]
        for shape, placement in zip(shapes, _placements(robot, shapes, qs[i], data, gdata), strict=True):
            if shape.kind != "box":
                continue
            axis = int(np.argmax(shape.size))
            half = 0.5 * shape.size[axis] * placement[:3, axis]
            centre = placement[:3, 3] + np.array([schedule.stance_foot_x[i], 0.0, 0.0])
            ends = np.array([centre - half, centre + half])
            swing = shape.group not in ("common", stance)
            colour = _tint(shape.colour[:3]) if swing else shape.colour[:3]
            width = 2.0 if swing else 3.0
            ax.plot(ends[:, 0], ends[:, 2], color=colour, lw=width, alpha=alpha, solid_capstyle="round")
    ax.axhline(0.0, color="0.55", lw=1.0)
    ax.set_aspect("equal")
    ax.set_axis_off()
    ax.set_title(f"the paper's biped, {steps} steps of its default gait (stance leg dark, swing leg light)", fontsize=9)
    return _save(fig, out, 120)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/walker.png", help="the PNG to write")
    parser.add_argument("--steps", type=int, default=2, help="steps to walk")
    parser.add_argument("--poses", type=int, default=7, help="poses in the strip")
    args = parser.parse_args(argv)
    print(draw(Path(args.out), args.steps, args.poses))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
