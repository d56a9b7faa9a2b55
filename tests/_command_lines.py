"""Running a documented shell line as a user would (shared by the README and docs tests).

``.venv/bin/biped-pin`` and ``.venv/bin/python`` become this Python (``-m biped_pin.app.cli.main``);
``biped-pin view`` loops until Ctrl-C, so it is waited for until it prints its URL and then
interrupted like a user would, its process group killed afterwards.
"""

from __future__ import annotations

import contextlib
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path


def as_local(line: str) -> list[str]:
    """The line as an argument list, with the docs' venv entry points replaced by this Python."""
    args = shlex.split(line)
    if args[0] == ".venv/bin/biped-pin":
        args = [sys.executable, "-m", "biped_pin.app.cli.main", *args[1:]]
    elif args[0] == ".venv/bin/python":
        args = [sys.executable, *args[1:]]
    return args


def is_view(line: str) -> bool:
    return " view " in f" {line} "


def run_view(command: list[str], cwd: Path, env: dict[str, str]) -> None:
    """Starts ``view``, waits for its URL (120 s), interrupts it and checks that it stopped cleanly."""
    proc = subprocess.Popen(
        command,
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,  # its own process group: the cleanup below reaches the meshcat child too
    )
    try:
        deadline, seen = time.time() + 120, ""
        while time.time() < deadline:
            out = proc.stdout.readline()
            seen += out
            if "http://127.0.0.1:" in out or proc.poll() is not None:
                break
        assert "http://127.0.0.1:" in seen, seen
        proc.send_signal(signal.SIGINT)
        # A loaded 2-core machine can take a while to tear the meshcat server down.
        code = proc.wait(timeout=90)
        rest = proc.stdout.read()
    finally:
        with contextlib.suppress(ProcessLookupError):  # never leave a server behind
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert code in (0, 130), seen + rest
    assert "Traceback" not in rest, rest


def run_line(line: str, cwd: Path, env: dict[str, str], timeout: float = 1800) -> subprocess.CompletedProcess | None:
    """Runs one documented line in ``cwd``; asserts exit 0 (``view``: a clean interrupt)."""
    command = as_local(line)
    if is_view(line):
        run_view(command, cwd, env)
        return None
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, f"{line}\n{result.stdout}\n{result.stderr}"
    return result
