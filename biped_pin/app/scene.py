"""The meshcat scene of a walk: the URDF's visuals (stance and swing colours), ground, markers, animation.

meshcat is imported only inside functions; without it they raise ImportError with the pip command.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from biped_pin.errors import ViewerError

if TYPE_CHECKING:
    from biped_pin.model.robot import RobotModel

from biped_pin.app.frames import FrameSchedule, configurations

FloatArray = NDArray[np.float64]

_INSTALL = "pip install meshcat"
_GROUND_COLOUR = 0xD8D8D0
_STANCE_MARKER_COLOUR = 0x1AB233
_FOOTPRINT_COLOUR = 0x707070
_SWING_TINT = 0.6  # swing-leg colour = (1 - tint) * URDF colour + tint * white
_CAMERA_TARGET_HEIGHT = 0.22  # [m] roughly the hip


def meshcat_modules() -> Any:
    try:
        with warnings.catch_warnings():  # meshcat's server module imports a deprecated pyzmq module
            warnings.simplefilter("ignore", DeprecationWarning)
            import meshcat
        import meshcat.animation
        import meshcat.geometry
        import meshcat.transformations
    except ImportError as e:
        raise ImportError(f"the biped_pin viewer needs meshcat: {_INSTALL}") from e
    return meshcat


# --------------------------------------------------------------------------- scene


@dataclass(frozen=True)
class Shape:
    """One visual geometry of the robot as meshcat draws it."""

    name: str
    group: str  # "common", "right", "left"
    index: int  # in robot.visual_model
    kind: str  # "box" | "cylinder" | "sphere"
    size: tuple[float, ...]
    colour: tuple[float, float, float, float]


def robot_shapes(robot: RobotModel) -> list[Shape]:
    import coal

    shapes = []
    for k, g in enumerate(robot.visual_model.geometryObjects):
        joint = robot.model.names[g.parentJoint]
        group = next((leg for leg in robot.legs if joint.startswith(f"{leg}_")), "common")
        geom = g.geometry
        if isinstance(geom, coal.Box):
            kind, size = "box", tuple(float(2.0 * h) for h in geom.halfSide)
        elif isinstance(geom, coal.Cylinder):
            kind, size = "cylinder", (float(geom.radius), float(2.0 * geom.halfLength))
        elif isinstance(geom, coal.Sphere):
            kind, size = "sphere", (float(geom.radius),)
        else:
            raise ViewerError(
                f"visual {g.name!r} is a {type(geom).__name__}; the viewer draws boxes, cylinders, spheres"
            )
        colour = tuple(float(c) for c in g.meshColor)
        shapes.append(Shape(g.name, group, k, kind, size, colour))  # type: ignore[arg-type]
    return shapes


def _hex(rgb: tuple[float, ...]) -> int:
    r, g, b = (min(255, max(0, int(round(255 * c)))) for c in rgb[:3])
    return (r << 16) + (g << 8) + b


def _tint(rgb: tuple[float, ...]) -> tuple[float, ...]:
    return tuple((1.0 - _SWING_TINT) * c + _SWING_TINT for c in rgb[:3])


def _geometry(mc: Any, shape: Shape) -> Any:
    mg = mc.geometry
    if shape.kind == "box":
        return mg.Box(list(shape.size))
    if shape.kind == "cylinder":
        return mg.Cylinder(shape.size[1], shape.size[0])
    return mg.Sphere(shape.size[0])


#: meshcat's cylinders run along y, Pinocchio's (coal's) along z.
_CYLINDER_FIX = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])


def node_path(shape: Shape, swing: bool = False) -> str:
    group = f"{shape.group}_swing" if swing else shape.group
    return f"biped/{group}/{shape.name}"


def load_scene(top: Any, robot: RobotModel, schedule: FrameSchedule | None) -> tuple[Any, list[Shape]]:
    """Static scene: robot geometry (stance and swing colours), ground, markers, footprints, camera.

    Everything lives under the node ``walk``, shifted so that the middle of the walk at hip
    height sits at the world origin, the point meshcat's camera orbits (meshcat 0.3.2 cannot
    move that target); meshcat's own grid and axes, which would mark the wrong ground, are hidden.

    Returns:
        The ``walk`` visualizer (paths of the animation are relative to it) and the shapes.
    """
    mc = meshcat_modules()
    mg, tf = mc.geometry, mc.transformations
    vis = top["walk"]
    shapes = robot_shapes(robot)
    for shape in shapes:
        variants = [False] + ([True] if shape.group != "common" else [])
        for swing in variants:
            rgb = _tint(shape.colour) if swing else shape.colour
            vis[node_path(shape, swing)].set_object(_geometry(mc, shape), mg.MeshLambertMaterial(color=_hex(rgb)))
    xs = np.asarray(schedule.stance_foot_x if schedule is not None else [0.0])
    lo, hi = float(xs.min()) - 0.6, float(xs.max()) + 0.9
    vis["ground"].set_object(mg.Box([hi - lo, 0.5, 0.002]), mg.MeshLambertMaterial(color=_GROUND_COLOUR))
    vis["ground"].set_transform(tf.translation_matrix([0.5 * (lo + hi), 0.0, -0.0011]))
    disc = _CYLINDER_FIX.copy()
    vis["markers/stance_foot"].set_object(
        mg.Cylinder(0.003, 0.03), mg.MeshLambertMaterial(color=_STANCE_MARKER_COLOUR, opacity=0.8)
    )
    if schedule is not None:
        for k, x in enumerate(sorted(set(np.round(schedule.stance_foot_x, 9)))):
            node = vis[f"footprints/{k}"]
            node.set_object(mg.Cylinder(0.001, 0.02), mg.MeshLambertMaterial(color=_FOOTPRINT_COLOUR))
            node.set_transform(tf.translation_matrix([x, 0.0, 0.0]) @ disc)
        set_stance(vis, robot, schedule.stance[0])
    centre = 0.5 * (float(xs.min()) + float(xs.max())) + 0.1
    vis.set_transform(tf.translation_matrix([-centre, 0.0, -_CAMERA_TARGET_HEIGHT]))
    top["/Grid"].set_property("visible", False)
    top["/Axes"].set_property("visible", False)
    # Side view from -y, a little from the front and above. The camera's position is in meshcat's
    # y-up "rotated" frame: (a, b, c) there is (a, -c, b) in the world.
    distance = max(0.8, 0.45 * (float(xs.max()) - float(xs.min()) + 1.0))
    top["/Cameras/default/rotated/<object>"].set_property("position", [0.15 * distance, 0.15, distance])
    return vis, shapes


def set_stance(vis: Any, robot: RobotModel, stance: str) -> None:
    for leg in robot.legs:
        vis[f"biped/{leg}"].set_property("visible", leg == stance)
        vis[f"biped/{leg}_swing"].set_property("visible", leg != stance)


def _placements(robot: RobotModel, shapes: list[Shape], q: FloatArray, data: Any, gdata: Any) -> list[FloatArray]:
    import pinocchio as pin

    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, robot.visual_model, gdata)
    out = []
    for shape in shapes:
        t = gdata.oMg[shape.index].homogeneous
        out.append(t @ _CYLINDER_FIX if shape.kind == "cylinder" else t)
    return out


def placement_frames(
    robot: RobotModel, schedule: FrameSchedule, shapes: list[Shape]
) -> Iterator[tuple[list[FloatArray], FloatArray]]:
    """(geometry placements, stance-foot marker pose) per frame."""
    import pinocchio as pin

    data, gdata = robot.model.createData(), pin.GeometryData(robot.visual_model)
    for q, x in zip(configurations(robot, schedule), schedule.stance_foot_x, strict=True):
        marker = _CYLINDER_FIX.copy()
        marker[:3, 3] = (float(x), 0.0, 0.0)
        yield _placements(robot, shapes, q, data, gdata), marker


def animation(vis: Any, robot: RobotModel, schedule: FrameSchedule, shapes: list[Shape]) -> Any:
    mc = meshcat_modules()
    anim = mc.animation.Animation(default_framerate=schedule.fps)
    previous = None
    for k, (placements, marker) in enumerate(placement_frames(robot, schedule, shapes)):
        with anim.at_frame(vis, k) as frame:
            for shape, t in zip(shapes, placements, strict=True):
                frame[node_path(shape)].set_transform(t)
                if shape.group != "common":
                    frame[node_path(shape, swing=True)].set_transform(t)
            frame["markers/stance_foot"].set_transform(marker)
            stance = schedule.stance[k]
            if stance != previous or k == len(schedule) - 1:
                for leg in robot.legs:
                    frame[f"biped/{leg}"].set_property("visible", "boolean", leg == stance)
                    frame[f"biped/{leg}_swing"].set_property("visible", "boolean", leg != stance)
            previous = stance
    return anim
