"""The live viewer: a meshcat server on 127.0.0.1 that loops a gait until Ctrl-C (``biped-pin view``).

meshcat's own server runs in a child process bound to the loopback interface; every wait for it
(its start, each reply) has a time limit and ends in a one-line :class:`~biped_pin.errors.ViewerError`,
and the server exits with its parent. The scene is :mod:`biped_pin.app.scene`'s, as in the static
export of :mod:`biped_pin.app.viewer`.
"""

from __future__ import annotations

import contextlib
import io
import os
import select
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from biped_pin.errors import ViewerError
from biped_pin.mechanism.design import BipedDesign
from biped_pin.model.robot_build import build_robot_model

if TYPE_CHECKING:
    from biped_pin.model.robot import RobotModel
    from biped_pin.walking.trajectory import Trajectory

from biped_pin.app.frames import DEFAULT_FPS, frame_schedule
from biped_pin.app.scene import (
    load_scene,
    meshcat_modules,
    node_path,
    placement_frames,
    robot_shapes,
    set_stance,
)

FloatArray = NDArray[np.float64]

_SERVER_START_TIMEOUT = 20.0  # [s] for the server process to report its URLs
_REPLY_TIMEOUT = 10.0  # [s] for each reply of the server to a request (the web URL, a scene command)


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
    process: subprocess.Popen[str]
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


def _await_urls(process: subprocess.Popen[str], port: int | None) -> _Server:
    """The server's URLs from its first lines, waiting at most :data:`_SERVER_START_TIMEOUT` in all."""
    deadline = time.monotonic() + _SERVER_START_TIMEOUT
    assert process.stdout is not None
    fd, received = process.stdout.fileno(), b""  # read the pipe itself: select() cannot see a reader's buffer
    while True:
        lines = (line.strip().partition("=") for line in received.decode("utf-8", "replace").splitlines())
        urls = {key: value for key, _, value in lines if key in ("zmq_url", "web_url")}
        if len(urls) == 2 and received.endswith(b"\n"):
            return _Server(process, urls["zmq_url"], urls["web_url"])
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise ViewerError(
                f"the meshcat server did not report its URLs within {_SERVER_START_TIMEOUT:g} s; "
                "check that 127.0.0.1 (loopback) is usable, or write a file with `biped-pin animate`"
            )
        if not select.select([fd], [], [], remaining)[0]:
            continue
        chunk = os.read(fd, 4096)
        if chunk:
            received += chunk
            continue
        process.wait()  # end of file: the server exited
        err = process.stderr.read() if process.stderr else ""
        if port is not None and ("Address already in use" in err or "Errno 98" in err or "EADDRINUSE" in err):
            raise ViewerError(
                f"port {port} on 127.0.0.1 is in use: free port {port} (stop what listens there) or pass another "
                "--port (or none: meshcat then picks a free one from 7000 up)"
            )
        raise ViewerError(f"the meshcat server did not start (exit code {process.returncode}): {err.strip()[-500:]}")


def _window(mc: Any, zmq_url: str) -> Any:
    """meshcat's window on the server at ``zmq_url``, each request failing after :data:`_REPLY_TIMEOUT`.

    meshcat's own window waits for every reply without a limit (a server that accepts but never
    answers would hang ``view`` for ever); a late reply raises ``zmq.Again`` here instead.
    """
    import zmq

    class TimedWindow(mc.visualizer.ViewerWindow):  # type: ignore[misc]  # meshcat has no types: its class is Any
        def connect_zmq(self) -> None:
            super().connect_zmq()
            for option in (zmq.RCVTIMEO, zmq.SNDTIMEO):
                self.zmq_socket.setsockopt(option, int(_REPLY_TIMEOUT * 1000))
            self.zmq_socket.setsockopt(zmq.LINGER, 0)

    with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL itself; we print it once
        return TimedWindow(zmq_url=zmq_url, start_server=False, server_args=[])


@contextlib.contextmanager
def _replies_in_time(server: _Server) -> Iterator[None]:
    """Turns a request of the meshcat server that got no reply in time into a one-line ViewerError."""
    import zmq

    try:
        yield
    except zmq.Again as e:
        raise ViewerError(
            f"the meshcat server ({server.zmq_url}) did not answer within {_REPLY_TIMEOUT:g} s; "
            "check that 127.0.0.1 (loopback) is usable, or write a file with `biped-pin animate`"
        ) from e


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
        ViewerError: ``port`` is in use (names it), the server cannot start, does not report its
            URLs within 20 s or does not answer a request within 10 s (no usable loopback).
    """
    mc = meshcat_modules()

    robot = build_robot_model(design)
    schedule = frame_schedule(trajectory, fps)
    frames = list(placement_frames(robot, schedule, robot_shapes(robot)))
    server = _start_server(port)
    try:
        with _replies_in_time(server):
            window = _window(mc, server.zmq_url)
            try:
                vis, shapes = load_scene(mc.Visualizer(window=window), robot, schedule)
                echo(f"meshcat viewer: {server.web_url} (serving on 127.0.0.1; Ctrl-C to stop)")
                if open_browser:
                    import webbrowser

                    webbrowser.open(server.web_url, new=2)
                _play(vis, shapes, robot, schedule, frames, fps, loops)
            except KeyboardInterrupt:  # Ctrl-C, or SIGTERM under the CLI: stop, then let the caller exit 130/143
                echo("meshcat viewer: stopped")
                raise
            finally:
                window.zmq_socket.close(linger=0)
    finally:
        server.stop()
    return server.web_url


def _play(
    vis: Any, shapes: Any, robot: RobotModel, schedule: Any, frames: list[Any], fps: float, loops: int | None
) -> None:
    """Sends ``frames`` to the viewer at ``fps``, ``loops`` times (None: until KeyboardInterrupt)."""
    passes = 0
    while loops is None or passes < loops:
        previous = None
        for k, (placements, marker) in enumerate(frames):
            start = time.monotonic()
            for shape, t in zip(shapes, placements, strict=True):
                vis[node_path(shape)].set_transform(t)
                if shape.group != "common":
                    vis[node_path(shape, swing=True)].set_transform(t)
            vis["markers/stance_foot"].set_transform(marker)
            if schedule.stance[k] != previous:
                set_stance(vis, robot, schedule.stance[k])
                previous = schedule.stance[k]
            time.sleep(max(0.0, 1.0 / fps - (time.monotonic() - start)))
        passes += 1
