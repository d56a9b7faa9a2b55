"""Helpers of the tests that start ``biped-pin`` (or a Python script) as a real process and signal it.

Bounded in time; every process is started in its own session so a test can end it and its
children. Linux only where they read ``/proc``.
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


def start(argv: list[str], cwd: Path, env: dict[str, str] | None = None, cli: bool = True) -> subprocess.Popen:
    """``biped-pin ARGV`` (or ``python ARGV`` when not ``cli``) in ``cwd``, unbuffered, in a new session."""
    env = dict(os.environ if env is None else env, PYTHONUNBUFFERED="1")
    prefix = [sys.executable, "-m", "biped_pin.app.cli.main"] if cli else [sys.executable]
    return subprocess.Popen(
        [*prefix, *argv],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        env=env,
        text=True,
        start_new_session=True,
    )


def wait_for(process: subprocess.Popen, stream_name: str, marker: str) -> str:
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
    kill_session(process)
    out, err = process.communicate()
    pytest.fail(f"no {marker!r} on {stream_name} (exit {process.returncode}): {err[-2000:]}")


def kill_session(process: subprocess.Popen) -> None:
    """SIGKILL to the process's whole session (what a test started, children included)."""
    try:
        os.killpg(process.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def children(pid: int) -> list[int]:
    """The child processes of ``pid`` (from /proc; those started by any of its threads)."""
    found = []
    for task in Path(f"/proc/{pid}/task").glob("*") if Path(f"/proc/{pid}").exists() else ():
        try:
            found.extend(int(p) for p in (task / "children").read_text().split())
        except (FileNotFoundError, ProcessLookupError):
            continue
    return found


def descendants(pid: int) -> list[int]:
    """Every process below ``pid``."""
    found, todo = [], [pid]
    while todo:
        for child in children(todo.pop()):
            found.append(child)
            todo.append(child)
    return found


def alive(pid: int) -> bool:
    """The process runs (a zombie has exited)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    return "\nState:\tZ" not in status


def wait_gone(pids: list[int], seconds: float) -> list[int]:
    """Those of ``pids`` still alive after ``seconds``."""
    deadline = time.monotonic() + seconds
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return [p for p in pids if alive(p)]


def finish(process: subprocess.Popen, signum: int, within: float = 60.0) -> tuple[str, float]:
    """Sends ``signum``; checks the exit code 128 + signum, no traceback and the one stop line.

    Returns:
        stderr, and the seconds from the signal to the exit.
    """
    process.send_signal(signum)
    t0 = time.monotonic()
    try:
        _, err = process.communicate(timeout=within)
    except subprocess.TimeoutExpired:
        kill_session(process)
        process.communicate()
        pytest.fail(f"still running {within:g} s after {signal.Signals(signum).name}")
    elapsed = time.monotonic() - t0
    assert process.returncode == 128 + signum, err
    assert "Traceback" not in err, err
    lines = [line for line in err.strip().splitlines() if "resource_tracker" not in line and line.strip()]
    # the last line says so (a forced stop: multiprocessing's resource tracker may warn after it)
    assert lines and f"stopped by {signal.Signals(signum).name}" in lines[-1], err
    return err, elapsed
