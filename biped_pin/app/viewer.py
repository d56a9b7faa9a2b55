"""See it walk: meshcat scene, animation frames, a self-contained HTML export and a live server.

The scene is built from the URDF's visual geometry (:attr:`biped_pin.model.robot.RobotModel.visual_model`:
boxes, cylinders, spheres) placed by Pinocchio forward kinematics, with a ground plane, a marker
under the stance foot and a footprint where each stance foot was planted. The stance leg is
drawn in its URDF colour (right orange, left blue) and the swing leg in a pale tint of it, so the
relabelling at each impact is visible.

Layers:

* :func:`frame_schedule` / :func:`animation_frames` — pure: a :class:`~biped_pin.walking.simulation.Trajectory`
  resampled at ``fps`` and assembled into full tree configurations with
  :func:`biped_pin.model.robot.assemble_configuration` (loops closed, stance foot on the ground).
* :func:`write_static_html` — meshcat's static export: the scene and a ``meshcat.animation.Animation``
  go into a :class:`meshcat.Visualizer` whose "window" keeps the scene in memory (no server, no
  socket), and ``vis.static_html()`` renders meshcat's standalone page (its JavaScript inlined,
  so the file opens offline). Written atomically; a user's file is never replaced without ``force``.
* :func:`serve` — a meshcat server on 127.0.0.1 that loops the gait until Ctrl-C.

meshcat is imported only inside functions; without it they raise ImportError with the pip command.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import subprocess
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from biped_pin import __version__
from biped_pin._common import readonly
from biped_pin.errors import BipedPinError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.model.robot import assemble_configuration, build_robot_model
from biped_pin.output import stamp, write_text_atomic

if TYPE_CHECKING:
    from biped_pin.model.robot import RobotModel
    from biped_pin.walking.simulation import Trajectory

__all__ = [
    "ViewerError",
    "DEFAULT_FPS",
    "FrameSchedule",
    "frame_schedule",
    "animation_frames",
    "static_html",
    "write_static_html",
    "serve",
]

FloatArray = NDArray[np.float64]

#: Frames per second of the animation.
DEFAULT_FPS: float = 30.0

_INSTALL = "pip install meshcat"
_GROUND_COLOUR = 0xD8D8D0
_STANCE_MARKER_COLOUR = 0x1AB233
_FOOTPRINT_COLOUR = 0x707070
_SWING_TINT = 0.6  # swing-leg colour = (1 - tint) * URDF colour + tint * white
_SERVER_START_TIMEOUT = 20.0  # [s]
_CAMERA_TARGET_HEIGHT = 0.22  # [m] roughly the hip


class ViewerError(BipedPinError, RuntimeError):
    """The viewer cannot show the walk (empty trajectory, port in use, server failure, ...)."""


def _meshcat() -> Any:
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
    return _configurations(robot, frame_schedule(trajectory, fps))


def _configurations(robot: RobotModel, schedule: FrameSchedule) -> list[FloatArray]:

    return [
        assemble_configuration(robot, float(q[0]), float(q[1]), stance=stance, stance_foot=(float(x), 0.0))
        for q, stance, x in zip(schedule.q, schedule.stance, schedule.stance_foot_x, strict=True)
    ]


# --------------------------------------------------------------------------- scene


@dataclass(frozen=True)
class _Shape:
    """One visual geometry of the robot as meshcat draws it."""

    name: str
    group: str  # "common", "right", "left"
    index: int  # in robot.visual_model
    kind: str  # "box" | "cylinder" | "sphere"
    size: tuple[float, ...]
    colour: tuple[float, float, float, float]


def _shapes(robot: RobotModel) -> list[_Shape]:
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
        shapes.append(_Shape(g.name, group, k, kind, size, colour))  # type: ignore[arg-type]
    return shapes


def _hex(rgb: tuple[float, ...]) -> int:
    r, g, b = (min(255, max(0, int(round(255 * c)))) for c in rgb[:3])
    return (r << 16) + (g << 8) + b


def _tint(rgb: tuple[float, ...]) -> tuple[float, ...]:
    return tuple((1.0 - _SWING_TINT) * c + _SWING_TINT for c in rgb[:3])


def _geometry(mc: Any, shape: _Shape) -> Any:
    mg = mc.geometry
    if shape.kind == "box":
        return mg.Box(list(shape.size))
    if shape.kind == "cylinder":
        return mg.Cylinder(shape.size[1], shape.size[0])
    return mg.Sphere(shape.size[0])


#: meshcat's cylinders run along y, Pinocchio's (coal's) along z.
_CYLINDER_FIX = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])


def _node(shape: _Shape, swing: bool = False) -> str:
    group = f"{shape.group}_swing" if swing else shape.group
    return f"biped/{group}/{shape.name}"


def _load_scene(top: Any, robot: RobotModel, schedule: FrameSchedule | None) -> tuple[Any, list[_Shape]]:
    """Static scene: robot geometry (stance and swing colours), ground, markers, footprints, camera.

    Everything lives under the node ``walk``, shifted so that the middle of the walk at hip
    height sits at the world origin, the point meshcat's camera orbits (meshcat 0.3.2 cannot
    move that target); meshcat's own grid and axes, which would mark the wrong ground, are hidden.

    Returns:
        The ``walk`` visualizer (paths of the animation are relative to it) and the shapes.
    """
    mc = _meshcat()
    mg, tf = mc.geometry, mc.transformations
    vis = top["walk"]
    shapes = _shapes(robot)
    for shape in shapes:
        variants = [False] + ([True] if shape.group != "common" else [])
        for swing in variants:
            rgb = _tint(shape.colour) if swing else shape.colour
            vis[_node(shape, swing)].set_object(_geometry(mc, shape), mg.MeshLambertMaterial(color=_hex(rgb)))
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
        _set_stance(vis, robot, schedule.stance[0])
    centre = 0.5 * (float(xs.min()) + float(xs.max())) + 0.1
    vis.set_transform(tf.translation_matrix([-centre, 0.0, -_CAMERA_TARGET_HEIGHT]))
    top["/Grid"].set_property("visible", False)
    top["/Axes"].set_property("visible", False)
    # Side view from -y, a little from the front and above. The camera's position is in meshcat's
    # y-up "rotated" frame: (a, b, c) there is (a, -c, b) in the world.
    distance = max(0.8, 0.45 * (float(xs.max()) - float(xs.min()) + 1.0))
    top["/Cameras/default/rotated/<object>"].set_property("position", [0.15 * distance, 0.15, distance])
    return vis, shapes


def _set_stance(vis: Any, robot: RobotModel, stance: str) -> None:
    for leg in robot.legs:
        vis[f"biped/{leg}"].set_property("visible", leg == stance)
        vis[f"biped/{leg}_swing"].set_property("visible", leg != stance)


def _placements(robot: RobotModel, shapes: list[_Shape], q: FloatArray, data: Any, gdata: Any) -> list[FloatArray]:
    import pinocchio as pin

    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, robot.visual_model, gdata)
    out = []
    for shape in shapes:
        t = gdata.oMg[shape.index].homogeneous
        out.append(t @ _CYLINDER_FIX if shape.kind == "cylinder" else t)
    return out


def _frames(
    robot: RobotModel, schedule: FrameSchedule, shapes: list[_Shape]
) -> Iterator[tuple[list[FloatArray], FloatArray]]:
    """(geometry placements, stance-foot marker pose) per frame."""
    import pinocchio as pin

    data, gdata = robot.model.createData(), pin.GeometryData(robot.visual_model)
    for q, x in zip(_configurations(robot, schedule), schedule.stance_foot_x, strict=True):
        marker = _CYLINDER_FIX.copy()
        marker[:3, 3] = (float(x), 0.0, 0.0)
        yield _placements(robot, shapes, q, data, gdata), marker


def _animation(vis: Any, robot: RobotModel, schedule: FrameSchedule, shapes: list[_Shape]) -> Any:
    mc = _meshcat()
    anim = mc.animation.Animation(default_framerate=schedule.fps)
    previous = None
    for k, (placements, marker) in enumerate(_frames(robot, schedule, shapes)):
        with anim.at_frame(vis, k) as frame:
            for shape, t in zip(shapes, placements, strict=True):
                frame[_node(shape)].set_transform(t)
                if shape.group != "common":
                    frame[_node(shape, swing=True)].set_transform(t)
            frame["markers/stance_foot"].set_transform(marker)
            stance = schedule.stance[k]
            if stance != previous or k == len(schedule) - 1:
                for leg in robot.legs:
                    frame[f"biped/{leg}"].set_property("visible", "boolean", leg == stance)
                    frame[f"biped/{leg}_swing"].set_property("visible", "boolean", leg != stance)
            previous = stance
    return anim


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
    mc = _meshcat()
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
        scene, shapes = _load_scene(vis, robot, schedule)
        vis.set_animation(_animation(scene, robot, schedule, shapes), play=True, repetitions=1_000_000)
    return vis.static_html()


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


# --------------------------------------------------------------------------- live server

# meshcat's own server (ZMQ + web), bound to 127.0.0.1 only and with the requested web port:
# meshcat 0.3.2's command-line server has no port option and its web server listens on every
# interface, so the script subclasses its bridge to pass both.
_SERVER_SCRIPT = """
import os
import sys
import threading
from meshcat.servers.zmqserver import ZMQWebSocketBridge


class LoopbackBridge(ZMQWebSocketBridge):
    def make_app(self):
        app = super().make_app()
        listen = app.listen
        app.listen = lambda port, **kwargs: listen(port, address="127.0.0.1", **kwargs)
        return app


def exit_with_parent():  # stdin is a pipe from biped_pin: EOF means it is gone (even after SIGKILL)
    sys.stdin.read()
    os._exit(0)


threading.Thread(target=exit_with_parent, daemon=True).start()
port = int(sys.argv[1]) if len(sys.argv) > 1 else None
bridge = LoopbackBridge(host="127.0.0.1", port=port)
print("zmq_url=" + bridge.zmq_url, flush=True)
print("web_url=" + bridge.web_url, flush=True)
try:
    bridge.run()
except KeyboardInterrupt:
    pass
"""


@dataclass
class _Server:
    process: subprocess.Popen
    zmq_url: str
    web_url: str

    def stop(self) -> None:
        if self.process.stdin is not None:
            self.process.stdin.close()
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def _start_server(port: int | None) -> _Server:
    if port is not None and not (0 < int(port) < 65536):
        raise ViewerError(f"port must be in 1..65535, got {port!r}")
    args = [sys.executable, "-u", "-c", _SERVER_SCRIPT] + ([str(int(port))] if port is not None else [])
    process = subprocess.Popen(
        args,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.PIPE,  # the server exits when this pipe closes: no server outlives biped_pin
        text=True,
        start_new_session=True,
    )
    try:
        return _await_urls(process, port)
    except BaseException:  # an error, Ctrl-C or SIGTERM while starting: never leave the server behind
        _Server(process, "", "").stop()
        raise


def _await_urls(process: subprocess.Popen, port: int | None) -> _Server:
    urls: dict[str, str] = {}
    deadline = time.monotonic() + _SERVER_START_TIMEOUT
    assert process.stdout is not None
    while len(urls) < 2:
        line = process.stdout.readline()
        if not line:  # the server exited
            process.wait()
            err = process.stderr.read() if process.stderr else ""
            if port is not None and ("Address already in use" in err or "Errno 98" in err or "EADDRINUSE" in err):
                raise ViewerError(
                    f"port {port} on 127.0.0.1 is in use: free port {port} (stop what listens there) or pass another "
                    "--port (or none: meshcat then picks a free one from 7000 up)"
                )
            raise ViewerError(
                f"the meshcat server did not start (exit code {process.returncode}): {err.strip()[-500:]}"
            )
        key, _, value = line.strip().partition("=")
        if key in ("zmq_url", "web_url"):
            urls[key] = value
        if time.monotonic() > deadline:
            process.kill()
            raise ViewerError(f"the meshcat server did not report its URLs within {_SERVER_START_TIMEOUT:g} s")
    return _Server(process, urls["zmq_url"], urls["web_url"])


def serve(
    design: BipedDesign | None,
    trajectory: Trajectory,
    port: int | None = None,
    open_browser: bool = False,
    *,
    fps: float = DEFAULT_FPS,
    loops: int | None = None,
    echo: Callable[[str], None] = print,
) -> str:
    """Shows the walk in a meshcat server on 127.0.0.1, looping the gait until Ctrl-C.

    Args:
        design: The biped (None: the paper's design).
        trajectory: The walk to show.
        port: Web port of the viewer; None lets meshcat pick a free one (7000 and up).
        open_browser: Also open the URL in the default browser.
        fps: Playback frame rate [1/s].
        loops: Stop after this many passes through the gait (None: until KeyboardInterrupt, which
            stops the server and is re-raised).
        echo: Where the URL and the stop hint are printed.

    Returns:
        The viewer URL (after the server has been stopped).

    Raises:
        ViewerError: ``port`` is in use (names it) or the server cannot start.
    """
    mc = _meshcat()

    robot = build_robot_model(design)
    schedule = frame_schedule(trajectory, fps)
    frames = list(_frames(robot, schedule, _shapes(robot)))
    server = _start_server(port)
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL itself; we print it once
            window = mc.visualizer.ViewerWindow(zmq_url=server.zmq_url, start_server=False, server_args=[])
        vis, shapes = _load_scene(mc.Visualizer(window=window), robot, schedule)
        echo(f"meshcat viewer: {server.web_url} (serving on 127.0.0.1; Ctrl-C to stop)")
        if open_browser:
            import webbrowser

            webbrowser.open(server.web_url, new=2)
        passes = 0
        try:
            while loops is None or passes < loops:
                previous = None
                for k, (placements, marker) in enumerate(frames):
                    start = time.monotonic()
                    for shape, t in zip(shapes, placements, strict=True):
                        vis[_node(shape)].set_transform(t)
                        if shape.group != "common":
                            vis[_node(shape, swing=True)].set_transform(t)
                    vis["markers/stance_foot"].set_transform(marker)
                    if schedule.stance[k] != previous:
                        _set_stance(vis, robot, schedule.stance[k])
                        previous = schedule.stance[k]
                    time.sleep(max(0.0, 1.0 / fps - (time.monotonic() - start)))
                passes += 1
        except KeyboardInterrupt:  # Ctrl-C, or SIGTERM under the CLI: stop, then let the caller exit 130/143
            echo("meshcat viewer: stopped")
            raise
        finally:
            window.zmq_socket.close(linger=0)
    finally:
        server.stop()
    return server.web_url
