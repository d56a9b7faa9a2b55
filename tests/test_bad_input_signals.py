"""SIGINT and SIGTERM stop the long commands cleanly; the live viewer listens on loopback only.

Each test starts ``biped-pin`` as a real process (signals cannot be tested in-process), waits
until the command is inside its expensive work, sends the signal and checks: exit code
128 + signal, one line on stderr and no traceback, no output folder and no temporary folder
left, and no child process (the meshcat server) still running. Bounded in time; loopback only.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from process_helpers import alive, children, finish, start, wait_for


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
    process = start(["view", "--steps", "1"], tmp_path)
    url = wait_for(process, "stdout", "meshcat viewer: http://")
    assert "http://127.0.0.1:" in url
    servers = children(process.pid)
    assert len(servers) == 1
    listening = _listening_addresses(servers[0])
    web_port = int(url.split("http://127.0.0.1:")[1].split("/")[0])
    assert web_port in {port for _, port in listening}
    assert len(listening) >= 2, listening  # the web server and the ZeroMQ socket
    assert all(address == "127.0.0.1" for address, _ in listening), listening
    finish(process, signum)
    deadline = time.monotonic() + 10.0
    while alive(servers[0]) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not alive(servers[0]), "the meshcat server outlived biped-pin view"


def test_the_viewer_server_exits_when_biped_pin_is_killed(tmp_path):
    # SIGKILL cannot be handled: the server watches its stdin pipe and exits when it closes.
    process = start(["view", "--steps", "1"], tmp_path)
    wait_for(process, "stdout", "meshcat viewer: http://")
    server = children(process.pid)[0]
    process.kill()
    process.communicate(timeout=30)
    deadline = time.monotonic() + 10.0
    while alive(server) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not alive(server), "the meshcat server outlived a killed biped-pin view"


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
    process = start(argv, tmp_path)
    wait_for(process, "stderr", marker)
    time.sleep(0.5)  # well inside the work
    finish(process, signum)
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "partial or temporary output left behind"


def test_a_signal_wrapped_by_an_extension_still_stops_cleanly(monkeypatch, capsys) -> None:
    """numba, loading its cache, turns our stop exception into a SystemError caused by it."""
    from biped_pin.app.cli import main as cli_main
    from biped_pin.app.cli import physics_commands

    def stopped_inside_an_extension(args):
        try:
            raise cli_main._Stopped(signal.SIGTERM)
        except KeyboardInterrupt as e:
            raise SystemError("CPUDispatcher(...) returned a result with an exception set") from e

    monkeypatch.setattr(physics_commands, "_cmd_dynamics", stopped_inside_an_extension)
    assert cli_main.main(["dynamics", "--q-i", "2", "--q-m", "-1.6"]) == 128 + signal.SIGTERM
    err = capsys.readouterr().err
    assert err.strip() == "biped-pin dynamics: stopped by SIGTERM", err

    def a_real_system_error(args):
        raise SystemError("not a signal")

    monkeypatch.setattr(physics_commands, "_cmd_dynamics", a_real_system_error)
    with pytest.raises(SystemError, match="not a signal"):
        cli_main.main(["dynamics", "--q-i", "2", "--q-m", "-1.6"])
