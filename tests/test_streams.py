"""The command line's stdout and stderr: encoding errors replaced, a lost stdout one line (app/cli/streams.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from biped_pin.app.cli.streams import EXIT_BROKEN_PIPE

CLI = [sys.executable, "-m", "biped_pin.app.cli.main"]
DYNAMICS = ["dynamics", "--q-i", "2", "--q-m", "-1.6"]


def test_an_ascii_terminal_gets_the_non_ascii_path_escaped(tmp_path) -> None:
    out = tmp_path / "modèle_ü"
    env = dict(os.environ, PYTHONIOENCODING="ascii")
    done = subprocess.run(
        [*CLI, "export", "--out", str(out)], capture_output=True, env=env, timeout=120, stdin=subprocess.DEVNULL
    )
    assert done.returncode == 0, done.stderr.decode("ascii", "replace")
    assert b"Traceback" not in done.stderr
    printed = done.stdout.decode("ascii").splitlines()
    escaped = str(tmp_path).encode("ascii", "backslashreplace").decode("ascii") + "/mod\\xe8le_\\xfc/"
    assert printed and all(line.startswith(escaped) for line in printed), printed
    assert sorted(p.name for p in out.iterdir()) == sorted(Path(line).name for line in printed)


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full (Linux)")
@pytest.mark.parametrize("argv", [["stability"], DYNAMICS, [*DYNAMICS, "--json"]])
def test_stdout_on_a_full_disk_is_one_line_and_exit_1(tmp_path, argv) -> None:
    with open("/dev/full", "w") as full:
        done = subprocess.run(
            [*CLI, *argv],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
            cwd=tmp_path,
            stdin=subprocess.DEVNULL,
        )
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr and "Exception ignored" not in done.stderr, done.stderr
    assert lines[-1] == (
        f"biped-pin {argv[0]}: error: cannot write the output to stdout: no space left on device; "
        "send it to a file or a pipe that can take it"
    )
    assert [line for line in lines if "error" in line] == lines[-1:]


def test_a_pipe_closed_by_its_reader_ends_the_command_quietly(tmp_path) -> None:
    process = subprocess.Popen(
        [*CLI, *DYNAMICS], stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path, stdin=subprocess.DEVNULL
    )
    process.stdout.close()  # before the command writes: its write meets a closed pipe
    try:
        _, err = process.communicate(timeout=120)
    finally:
        process.kill()
    assert process.returncode == EXIT_BROKEN_PIPE, err
    assert err == b""
