"""See it walk: meshcat scene, animation frames, a self-contained HTML export and a live server.

The scene is built from the URDF's visual geometry (:attr:`biped_pin.model.robot.RobotModel.visual_model`:
boxes, cylinders, spheres) placed by Pinocchio forward kinematics, with a ground plane, a marker
under the stance foot and a footprint where each stance foot was planted. The stance leg is
drawn in its URDF colour (right orange, left blue) and the swing leg in a pale tint of it, so the
relabelling at each impact is visible.

Layers:

* :func:`biped_pin.app.frames.frame_schedule` / :func:`~biped_pin.app.frames.animation_frames` — pure: a
  :class:`~biped_pin.walking.trajectory.Trajectory`
  resampled at ``fps`` and assembled into full tree configurations with
  :func:`biped_pin.model.robot.assemble_configuration` (loops closed, stance foot on the ground).
* :func:`write_static_html` — meshcat's static export: the scene and a ``meshcat.animation.Animation``
  go into a :class:`meshcat.Visualizer` whose "window" keeps the scene in memory (no server, no
  socket), and ``vis.static_html()`` renders meshcat's standalone page (its JavaScript inlined,
  so the file opens offline). Written atomically; a user's file is never replaced without ``force``.
* :func:`serve` (:mod:`biped_pin.app.viewer_server`) — a meshcat server on 127.0.0.1 that loops the
  gait until Ctrl-C; every wait for the server (its start, each reply) has a time limit and ends in
  a one-line ViewerError.

meshcat is imported only inside functions; without it they raise ImportError with the pip command.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from biped_pin import __version__
from biped_pin.errors import ViewerError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.model.robot_build import build_robot_model
from biped_pin.output import stamp, write_text_atomic

if TYPE_CHECKING:
    from biped_pin.model.robot import RobotModel
    from biped_pin.walking.trajectory import Trajectory

from biped_pin.app.frames import DEFAULT_FPS, frame_schedule
from biped_pin.app.scene import (
    animation,
    load_scene,
    meshcat_modules,
)
from biped_pin.app.viewer_server import serve  # re-exported: the live server has its own module

FloatArray = NDArray[np.float64]


class _InMemoryWindow:
    """A meshcat window that keeps the scene tree itself instead of sending it to a server.

    It stores each command exactly as meshcat's ZMQ server does (msgpack blobs in a
    ``SceneTree``) and renders the same standalone HTML as the server's ``get_scene``, so
    ``Visualizer.static_html()`` works without a server process or a socket.
    """

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()

    def send(self, command: Any) -> None:
        import umsgpack
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        packed = umsgpack.packb(data)
        path = [p for p in data["path"].split("/") if p]
        kind = data["type"]
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object, node.properties = packed, []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "set_animation":
            node.animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
        else:
            raise ViewerError(f"meshcat command {kind!r} is not supported by the static export")

    def get_scene(self) -> str:
        from meshcat.servers.tree import walk
        from meshcat.servers.zmqserver import VIEWER_ROOT, create_command

        commands = ""
        for node in walk(self.tree):
            if node.object is not None:
                commands += create_command(node.object)
            for p in node.properties:
                commands += create_command(p)
            if node.transform is not None:
                commands += create_command(node.transform)
            if node.animation is not None:
                commands += create_command(node.animation)
        with open(os.path.join(VIEWER_ROOT, "main.min.js"), encoding="utf-8") as f:
            script = f.read()
        return _STATIC_TEMPLATE.format(mainminjs=script, commands=commands)


# meshcat 0.3.2's static page (meshcat/servers/zmqserver.py, ``get_scene``), verbatim.
_STATIC_TEMPLATE = """
                <!DOCTYPE html>
                <html>
                    <head> <meta charset=utf-8> <title>MeshCat</title> </head>
                    <body>
                        <div id="meshcat-pane">
                        </div>
                        <script>
                            {mainminjs}
                        </script>
                        <script>
                            var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
                            {commands}
                        </script>
                         <style>
                            body {{margin: 0; }}
                            #meshcat-pane {{
                                width: 100vw;
                                height: 100vh;
                                overflow: hidden;
                            }}
                        </style>
                        <script id="embedded-json"></script>
                    </body>
                </html>
            """


def _offline_visualizer() -> Any:
    mc = meshcat_modules()
    return mc.Visualizer(window=_InMemoryWindow())


def static_html(robot: RobotModel | None, trajectory: Trajectory | None, fps: float = DEFAULT_FPS) -> str:
    """meshcat's standalone HTML of the animated walk (no header stamp; nothing is written).

    Args:
        robot: The model (None with ``trajectory=None``: meshcat's empty scene, the browser
            test's reference).
        trajectory: The walk to animate; None draws nothing but the default scene.
        fps: Animation frame rate [1/s].
    """
    vis = _offline_visualizer()
    if robot is not None and trajectory is not None:
        schedule = frame_schedule(trajectory, fps)
        scene, shapes = load_scene(vis, robot, schedule)
        vis.set_animation(animation(scene, robot, schedule, shapes), play=True, repetitions=1_000_000)
    result: str = vis.static_html()
    return result


def write_static_html(
    design: BipedDesign | None, trajectory: Trajectory, path: str | os.PathLike[str], force: bool = False
) -> Path:
    """Writes the animated walk as one self-contained HTML file (opens offline, loops the gait).

    Raises:
        ViewerError: The trajectory is empty.
        OutputExistsError: ``path`` exists, was not written by biped_pin and ``force`` is False.
    """

    robot = build_robot_model(design)
    html = static_html(robot, trajectory)
    note = f"biped_pin {_version()}, biped_pin.app.viewer: meshcat animation of {robot.model.name}; open in a browser"
    return write_text_atomic(Path(path), stamp(html, "<!--", note, "-->", kind="animation"), force=force)


def _version() -> str:

    return __version__


__all__ = ["serve", "static_html", "write_static_html"]
