"""SIGINT and SIGTERM stop the long commands cleanly; the live viewer listens on loopback only.

Each test starts ``biped-pin`` as a real process (signals cannot be tested in-process), waits
until the command is inside its expensive work, sends the signal and checks: exit code
128 + signal, one line on stderr and no traceback, no output folder and no temporary folder
left, and no child process (the meshcat server) still running. Bounded in time; loopback only.
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

TIMEOUT = 90.0  # [s] to reach the marker line on a loaded 2-core machine


def _start(argv: list[str], cwd: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, "-m", "biped_pin.app.cli.main", *argv],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        env=env,
        text=True,
        start_new_session=True,
    )


def _wait_for(process: subprocess.Popen, stream_name: str, marker: str) -> str:
    """The first line of ``stream_name`` containing ``marker`` (fails after TIMEOUT)."""
    stream = getattr(process, stream_name)
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        ready, _, _ = select.select([stream], [], [], 0.5)
        if ready:
            line = stream.readline()
            if marker in line:
                return line
            if not line and process.poll() is not None:
                break
    process.kill()
    out, err = process.communicate()
    pytest.fail(f"no {marker!r} on {stream_name} (exit {process.returncode}): {err[-2000:]}")


def _children(pid: int) -> list[int]:
    text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    return [int(p) for p in text.split()]


def _alive(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    return "\nState:\tZ" not in status  # a zombie has exited


def _finish(process: subprocess.Popen, signum: int) -> str:
    process.send_signal(signum)
    try:
        _, err = process.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        process.kill()
        process.communicate()
        pytest.fail(f"still running 60 s after {signal.Signals(signum).name}")
    assert process.returncode == 128 + signum, err
    assert "Traceback" not in err, err
    last = err.strip().splitlines()[-1]
    assert f"stopped by {signal.Signals(signum).name}" in last, err
    return err


def _listening_addresses(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every TCP socket ``pid`` listens on (from /proc, IPv4 and IPv6)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for row in Path(table).read_text().splitlines()[1:]:
            cols = row.split()
            if cols[3] == "0A" and cols[9] in inodes:  # 0A: LISTEN
                address, port = cols[1].split(":")
                if len(address) == 8:
                    dotted = ".".join(str(b) for b in reversed(bytes.fromhex(address)))
                else:
                    dotted = "::1" if address == "0" * 24 + "01000000" else address
                found.append((dotted, int(port, 16)))
    return found


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_view_stops_on_a_signal_with_no_server_left_and_listens_on_loopback_only(tmp_path, signum):
    process = _start(["view", "--steps", "1"], tmp_path)
    url = _wait_for(process, "stdout", "meshcat viewer: http://")
    assert "http://127.0.0.1:" in url
    servers = _children(process.pid)
    assert len(servers) == 1
    listening = _listening_addresses(servers[0])
    web_port = int(url.split("http://127.0.0.1:")[1].split("/")[0])
    assert web_port in {port for _, port in listening}
    assert len(listening) >= 2, listening  # the web server and the ZeroMQ socket
    assert all(address == "127.0.0.1" for address, _ in listening), listening
    _finish(process, signum)
    deadline = time.monotonic() + 10.0
    while _alive(servers[0]) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(servers[0]), "the meshcat server outlived biped-pin view"


def test_the_viewer_server_exits_when_biped_pin_is_killed(tmp_path):
    # SIGKILL cannot be handled: the server watches its stdin pipe and exits when it closes.
    process = _start(["view", "--steps", "1"], tmp_path)
    _wait_for(process, "stdout", "meshcat viewer: http://")
    server = _children(process.pid)[0]
    process.kill()
    process.communicate(timeout=30)
    deadline = time.monotonic() + 10.0
    while _alive(server) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(server), "the meshcat server outlived a killed biped-pin view"


@pytest.mark.parametrize(
    "argv, marker, signum",
    [
        (["simulate", "--steps", "1000", "--out", "out"], "simulating 1000 step(s)", signal.SIGTERM),
        (["simulate", "--steps", "1000", "--out", "out"], "simulating 1000 step(s)", signal.SIGINT),
        (["optimize", "--out", "out", "--max-iter", "200"], "optimising the gait", signal.SIGINT),
        (["reproduce", "--out", "out"], "synthesis", signal.SIGTERM),
    ],
)
def test_a_long_command_stops_on_a_signal_leaving_nothing(tmp_path, argv, marker, signum):
    process = _start(argv, tmp_path)
    _wait_for(process, "stderr", marker)
    time.sleep(0.5)  # well inside the work
    _finish(process, signum)
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "partial or temporary output left behind"


def test_a_stop_wrapped_in_a_system_error_is_still_a_clean_stop(tmp_path, monkeypatch, capsys):
    """A signal that lands inside a C callback (numba's cache loader) surfaces as a SystemError."""
    from biped_pin.app.cli import main as cli
    from biped_pin.app.cli import walking_commands

    def stopped_inside_a_callback(args):
        try:
            raise cli._Stopped(signal.SIGTERM)  # noqa: SLF001 (the handler's own exception)
        except KeyboardInterrupt as e:
            raise SystemError("<function _numba_unpickle> returned a result with an exception set") from e

    monkeypatch.setattr(walking_commands, "_cmd_simulate", stopped_inside_a_callback)
    code = cli.main(["simulate", "--steps", "1", "--out", str(tmp_path / "w")])
    err = capsys.readouterr().err
    assert code == 143 and "Traceback" not in err and err.strip() == "biped-pin simulate: stopped by SIGTERM"
    assert not (tmp_path / "w").exists()
