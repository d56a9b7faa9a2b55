"""Viewer: animation frames (pure), the static HTML export's content, the live server.

The walk used here is made without the simulator (whose default gait is provisional): two
steps that follow a straight-line h_d between the paper design's double-support poses, right
leg then left leg, with the second stance foot one step length ahead.
"""

from __future__ import annotations

import argparse
import base64
import math
import re
import socket
import subprocess
import time
import urllib.request

import numpy as np
import pytest
import umsgpack

from biped_pin.app.frames import animation_frames, frame_schedule
from biped_pin.app.viewer import serve, static_html, write_static_html
from biped_pin.app.viewer_server import _start_server
from biped_pin.errors import OutputExistsError, ViewerError
from biped_pin.mechanism.composition import design_double_support
from biped_pin.mechanism.design import paper_design
from biped_pin.model.robot import closure_residuals, frame_positions_world
from biped_pin.model.robot_build import build_robot_model
from biped_pin.output import was_generated
from biped_pin.walking.trajectory import StopReason, Trajectory

STEP_TIME = 0.4  # [s]


def surface_trajectory(steps: int = 2, samples: int = 41) -> Trajectory:
    """A walk along a straight-line virtual constraint, one step per leg in turn (no dynamics)."""
    ds = design_double_support(paper_design().geometry, 0.245)
    theta = np.linspace(ds.theta_plus, ds.theta_minus, samples)
    q_i = ds.crank_angle_plus + (theta - ds.theta_plus) / (ds.theta_minus - ds.theta_plus) * -math.pi
    ts, qs, idx, feet = [], [], [], []
    for k in range(steps):
        ts.append(k * STEP_TIME + np.linspace(0.0, STEP_TIME, samples))
        qs.append(np.column_stack([q_i, theta]))
        idx.append(np.full(samples, k))
        feet.append(np.full(samples, k * ds.step_length))
    t = np.concatenate(ts)
    q = np.vstack(qs)
    zeros = np.zeros(t.size)
    return Trajectory(
        t=t,
        q=q,
        qd=np.zeros_like(q),
        u=zeros,
        power=zeros,
        grf=np.zeros_like(q),
        step=np.concatenate(idx),
        stance_foot_x=np.concatenate(feet),
        steps=(),
        reason=StopReason.COMPLETED,
        detail="",
        post_impact_states=np.zeros((steps - 1, 4)),
        pre_impact_states=np.zeros((steps - 1, 4)),
        stances=tuple(("right", "left")[k % 2] for k in range(steps)),
    )


@pytest.fixture(scope="module")
def robot():
    return build_robot_model()


@pytest.fixture(scope="module")
def walk():
    return surface_trajectory()


def test_frames_close_the_loops_and_keep_the_stance_foot_on_the_ground(robot, walk):
    fps = 30.0
    frames = animation_frames(robot, walk, fps=fps)
    schedule = frame_schedule(walk, fps)
    assert len(frames) == len(schedule) == math.floor(2 * STEP_TIME * fps + 1e-9) + 1
    assert all(q.shape == (robot.nq,) for q in frames)
    for k, (q, stance, x) in enumerate(zip(frames, schedule.stance, schedule.stance_foot_x, strict=True)):
        residuals = closure_residuals(robot, q)
        worst = max(residuals, key=residuals.__getitem__)
        assert residuals[worst] <= 1e-9, (
            f"frame {k} (t = {schedule.t[k]:.3f} s): {worst} open by {residuals[worst]:.3g} m"
        )
        foot = frame_positions_world(robot, q, [f"{stance}_foot"])[f"{stance}_foot"]
        np.testing.assert_allclose(foot[[0, 2]], (x, 0.0), atol=1e-9, err_msg=f"frame {k}: {stance} foot")
    # The second step stands on the left foot, one step length ahead.
    assert schedule.stance[0] == "right" and schedule.stance[-1] == "left"
    assert schedule.stance_foot_x[-1] == pytest.approx(0.245, abs=1e-9)


def test_schedule_interpolates_within_a_step_and_shows_post_impact_labels(walk):
    schedule = frame_schedule(walk, fps=10.0)
    np.testing.assert_allclose(np.diff(schedule.t), 0.1, atol=1e-12)
    impact = int(np.argmin(np.abs(schedule.t - STEP_TIME)))
    assert schedule.t[impact] == pytest.approx(STEP_TIME)
    assert schedule.stance[impact] == "left" and schedule.stance[impact - 1] == "right"
    first = walk.step == 0
    for k in range(impact):
        for j in range(2):
            assert schedule.q[k, j] == pytest.approx(np.interp(schedule.t[k], walk.t[first], walk.q[first, j]))
    # A rate that does not divide the duration still ends on the last sample.
    odd = frame_schedule(walk, fps=7.0)
    assert odd.t[-1] == pytest.approx(walk.t[-1]) and np.all(np.diff(odd.t) > 0.0)


@pytest.mark.parametrize("fps", [0.0, -1.0, math.nan, math.inf])
def test_schedule_rejects_a_bad_frame_rate(walk, fps):
    with pytest.raises(ViewerError, match="fps"):
        frame_schedule(walk, fps)


def _commands(html: str) -> list[dict]:
    """meshcat commands embedded in a static page (base64 msgpack blobs)."""
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)', html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def test_static_html_is_self_contained_and_holds_the_animation(tmp_path, robot, walk):
    path = write_static_html(None, walk, tmp_path / "gait.html")
    html = path.read_text(encoding="utf-8")
    assert html.startswith("<!-- generated by biped_pin") and was_generated(path)
    assert "<!DOCTYPE html>" in html and "MeshCat.Viewer" in html
    external = re.findall(r"<(?:script|link|img|iframe)\b[^>]*\b(?:src|href)\s*=\s*[\"']?(?:https?:)?//", html, re.I)
    assert not external, f"the page loads external resources: {external[:3]}"
    assert len(html) > 500_000, "meshcat's JavaScript should be inlined"

    commands = _commands(html)
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    for g in robot.visual_model.geometryObjects:
        assert any(p.endswith("/" + g.name) for p in objects), f"geometry {g.name} is not in the scene"
    assert {"/meshcat/walk/ground", "/meshcat/walk/markers/stance_foot"} <= objects
    assert sum(p.startswith("/meshcat/walk/footprints/") for p in objects) == 2
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    tracks = {a["path"]: a["clip"] for a in animation["animations"]}
    frames = len(frame_schedule(walk))
    femur = tracks["/meshcat/walk/biped/right/right_femur_0"]
    (position,) = [t for t in femur["tracks"] if t["name"] == ".position"]
    assert len(position["keys"]) == frames and femur["fps"] == 30.0
    # Swing leg drawn in its pale copy: the left stance copy is hidden in step 0, shown in step 1.
    (visible,) = [t for t in tracks["/meshcat/walk/biped/left"]["tracks"] if t["name"] == ".visible"]
    values = [k["value"] for k in visible["keys"]]
    assert values[0] is False and values[-1] is True
    assert animation["options"]["play"] is True


def test_static_html_never_clobbers_a_user_file(tmp_path, walk):
    path = tmp_path / "gait.html"
    path.write_text("<html>my notes</html>\n")
    with pytest.raises(OutputExistsError, match="force"):
        write_static_html(None, walk, path)
    assert path.read_text() == "<html>my notes</html>\n"
    write_static_html(None, walk, path, force=True)
    write_static_html(None, walk, path)  # our own file now: replaced without force
    assert was_generated(path)


def test_in_memory_export_is_meshcat_servers_static_page():
    """The serverless export renders exactly what meshcat's own server returns for a scene."""
    import meshcat
    import meshcat.geometry as mg
    from meshcat.animation import Animation

    from biped_pin.app.viewer import _offline_visualizer

    mesh = mg.Mesh(mg.Box([0.1, 0.2, 0.3]), mg.MeshLambertMaterial(color=0x3366CC))  # one uuid for both
    anim = Animation()
    for k in range(3):
        with anim.at_frame(meshcat.Visualizer.view_into(None, meshcat.path.Path(("meshcat",))), k) as frame:
            frame["thing"].set_transform(np.diag([1.0, 1.0, 1.0, 1.0]) + np.eye(4, k=3) * 0.1 * k)
    pages = []
    server_vis = meshcat.Visualizer()  # starts meshcat's server (127.0.0.1, ports 6000+/7000+)
    try:
        for vis in (server_vis, _offline_visualizer()):
            vis["thing"].set_object(mesh)
            vis["thing"].set_transform(np.eye(4))
            vis["/Grid"].set_property("visible", False)
            vis.set_animation(anim, play=True, repetitions=3)
            pages.append(vis.static_html())
    finally:
        server_vis.window.server_proc.kill()
        server_vis.window.server_proc.wait()
    assert pages[0] == pages[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_server_listens_on_loopback_and_serves_the_viewer():
    port = _free_port()
    server = _start_server(port)
    try:
        assert server.web_url == f"http://127.0.0.1:{port}/static/"
        with urllib.request.urlopen(server.web_url, timeout=10) as reply:
            assert reply.status == 200 and b"MeshCat" in reply.read()
    finally:
        server.stop()
    assert server.process.poll() is not None


def test_serve_loops_the_gait_and_returns(robot, walk):
    lines: list[str] = []
    url = serve(None, walk, port=_free_port(), loops=1, fps=60.0, echo=lines.append)
    assert any(url in line and "Ctrl-C" in line for line in lines)


def test_serve_names_a_port_in_use(walk):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(ViewerError, match=f"port {port} .*in use.*free port {port}"):
            serve(None, walk, port=port, loops=1)


_SILENT_SERVER = "import time; time.sleep(60)"
_DEAF_SERVER = """
import time, zmq
socket = zmq.Context().socket(zmq.REP)
port = socket.bind_to_random_port("tcp://127.0.0.1")
print(f"zmq_url=tcp://127.0.0.1:{port}", flush=True)
print("web_url=http://127.0.0.1:1/static/", flush=True)
time.sleep(60)  # accepts the connection, never answers a request
"""


@pytest.mark.parametrize(
    ("script", "message"),
    [(_SILENT_SERVER, "did not report its URLs within 1 s"), (_DEAF_SERVER, "did not answer within 1 s")],
    ids=["never reports its URLs", "never answers"],
)
def test_a_server_that_does_not_answer_is_one_line_in_bounded_time(walk, monkeypatch, script, message, time_limit):
    """No usable loopback: the viewer's start waits a stated time, then names the problem, no server left."""
    from biped_pin.app import viewer_server as viewer

    started: list[subprocess.Popen] = []
    real_popen = subprocess.Popen

    def popen(*args, **kwargs):
        started.append(real_popen(*args, **kwargs))
        return started[-1]

    monkeypatch.setattr(viewer, "_SERVER_SCRIPT", script)
    monkeypatch.setattr(viewer, "_SERVER_START_TIMEOUT", 1.0)
    monkeypatch.setattr(viewer, "_REPLY_TIMEOUT", 1.0, raising=False)  # (absent before it existed)
    monkeypatch.setattr(viewer.subprocess, "Popen", popen)
    begin = time.monotonic()
    with pytest.raises(ViewerError, match=message) as caught:
        serve(None, walk, port=None, loops=1)
    assert time.monotonic() - begin < 15.0 and "\n" not in str(caught.value)
    assert started and started[0].poll() is not None, "the server process is left running"


def test_cli_registers_view_and_animate(tmp_path, monkeypatch):
    from biped_pin.app.cli import viz as cli_viz

    parser = argparse.ArgumentParser(prog="biped-pin")
    sub = parser.add_subparsers(dest="command", required=True)

    def add(name, func, help_, example):
        p = sub.add_parser(name, help=help_, description=f"{help_}\n\nExample:\n  {example}")
        p.set_defaults(func=func)
        return p

    cli_viz.register(sub, add)
    args = parser.parse_args(["view", "--port", "7010", "--steps", "2", "--gait", "g.toml"])
    assert (args.port, args.steps, args.gait, args.design) == (7010, 2, "g.toml", None)
    args = parser.parse_args(["animate", "--out", str(tmp_path / "a.html"), "--force"])
    assert args.force and args.steps == cli_viz.DEFAULT_VIEW_STEPS
    with pytest.raises(SystemExit):
        parser.parse_args(["animate"])  # --out is required
    with pytest.raises(SystemExit):
        parser.parse_args(["view", "--steps", "0"])

    # animate refuses a user's file before simulating anything.
    target = tmp_path / "mine.html"
    target.write_text("mine\n")
    monkeypatch.setattr(cli_viz, "simulate_gait", lambda *a: pytest.fail("simulated before checking --out"))
    with pytest.raises(OutputExistsError):
        parser.parse_args(["animate", "--out", str(target)]).func(parser.parse_args(["animate", "--out", str(target)]))

    # A walk that stops early is still animated, with a message and exit code 1.
    partial = surface_trajectory(steps=1)
    partial = Trajectory(**{**partial.__dict__, "reason": StopReason.FRICTION, "detail": "step 0 at t = 0.4 s"})
    monkeypatch.setattr(cli_viz, "simulate_gait", lambda *a: partial)
    out = tmp_path / "partial.html"
    args = parser.parse_args(["animate", "--out", str(out), "--steps", "3"])
    assert args.func(args) == 1
    assert was_generated(out)


def test_empty_scene_page_has_no_robot():
    html = static_html(None, None)
    assert not [c for c in _commands(html) if c["type"] in ("set_object", "set_animation")]


@pytest.mark.slow
def test_animate_walks_the_default_gait_end_to_end(tmp_path, capsys):
    """The real pipeline: tabulate, start on the zero-dynamics surface, simulate, write the page."""
    from biped_pin.app.cli import viz as cli_viz
    from biped_pin.dynamics.tabulated import tabulate
    from biped_pin.io.gait_toml import default_gait
    from biped_pin.model.walker_build import paper_walker
    from biped_pin.stability.zero_dynamics import zero_dynamics

    design, gait = paper_design(), default_gait()
    walk = cli_viz.simulate_gait(design, gait, 1)  # view/animate start where `simulate` starts
    x0 = np.concatenate([walk.q[0], walk.qd[0]])
    if gait.initial_theta_dot is None:  # the start speed is the restricted fixed point's, eq. (5)
        walker = paper_walker(design)
        model = tabulate(walker)
        zd = zero_dynamics(walker, model, gait.virtual_constraint(design.geometry))
        assert x0[3] == pytest.approx(zd.kappa[0] * zd.sigma2()[0], rel=1e-9)
    else:
        assert x0[3] == gait.initial_theta_dot

    parser = argparse.ArgumentParser(prog="biped-pin")
    sub = parser.add_subparsers(dest="command", required=True)
    cli_viz.register(sub, lambda name, func, h, e: sub.add_parser(name).set_defaults(func=func) or sub.choices[name])
    out = tmp_path / "walk.html"
    args = parser.parse_args(["animate", "--out", str(out), "--steps", "2"])
    code = args.func(args)
    captured = capsys.readouterr()
    assert str(out) in captured.out and was_generated(out)
    assert code == 0 or "the walker stopped after" in captured.err
    assert sum(c["type"] == "set_animation" for c in _commands(out.read_text(encoding="utf-8"))) == 1
