"""Outputs replace only regular files (and biped_pin's own folders), never a device, FIFO or socket.

Every special file here is made in ``tmp_path`` (a character device is a copy of /dev/null's
device numbers, made as root), so a regression replaces a node of the test's own folder and
never the machine's /dev/null.
"""

from __future__ import annotations

import os
import socket
import stat
from collections.abc import Callable
from pathlib import Path

import pytest

from biped_pin.app.cli.main import main
from biped_pin.errors import OutputExistsError
from biped_pin.output import StagedDirectory, check_writable, write_text_atomic


def _fifo(path: Path) -> Path:
    os.mkfifo(path)
    return path


def _socket(path: Path) -> Path:
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(path))  # the socket file stays after close
    return path


def _char_device(path: Path) -> Path:
    """A character device node like /dev/null (root may make one; others cannot replace /dev/null)."""
    if os.geteuid() != 0:
        return Path("/dev/null")  # /dev is not writable without root: a regression fails, it cannot replace it
    os.mknod(path, stat.S_IFCHR | 0o666, os.stat("/dev/null").st_rdev)
    return path


MAKERS: dict[str, tuple[Callable[[Path], Path], Callable[[int], bool]]] = {
    "fifo": (_fifo, stat.S_ISFIFO),
    "socket": (_socket, stat.S_ISSOCK),
    "character device": (_char_device, stat.S_ISCHR),
}


@pytest.mark.parametrize("kind", list(MAKERS))
@pytest.mark.parametrize("force", [False, True])
def test_a_special_file_is_never_replaced_by_a_write(tmp_path, kind, force, time_limit):
    make, is_kind = MAKERS[kind]
    target = make(tmp_path / "out.html")
    for attempt in (lambda: check_writable(target, force, "animation"), lambda: write_text_atomic(target, "x", force)):
        with pytest.raises(OutputExistsError, match="not a regular file.*even with --force"):
            attempt()
        assert is_kind(os.lstat(target).st_mode), f"{target} is no longer a {kind}"


@pytest.mark.parametrize("kind", list(MAKERS))
def test_a_staged_folder_neither_replaces_nor_becomes_a_special_file(tmp_path, kind, time_limit):
    make, is_kind = MAKERS[kind]
    inside = tmp_path / "out"
    inside.mkdir()
    node = make(inside / "walk.csv")
    with pytest.raises(OutputExistsError, match="not a regular file"):
        StagedDirectory(inside, force=True, expect=[("walk.csv", None)])
    with pytest.raises(OutputExistsError, match="not a regular file"):  # found only when it moves the files in
        with StagedDirectory(inside, force=True) as staged:
            (staged.path / "walk.csv").write_text("x")
    assert is_kind(os.lstat(node).st_mode)
    if node.parent == inside:
        os.unlink(node)
        destination = make(tmp_path / "as_folder")
        with pytest.raises(OutputExistsError, match="not a regular file"):
            StagedDirectory(destination, force=True)
        assert is_kind(os.lstat(destination).st_mode)


def test_animate_out_a_fifo_with_force_is_one_line_and_keeps_the_fifo(tmp_path, capsys, monkeypatch, time_limit):
    from biped_pin.app.cli import viz

    def expensive(*args, **kwargs):
        raise AssertionError("animate walked before refusing its output")

    monkeypatch.setattr(viz, "simulate_gait", expensive)
    fifo = _fifo(tmp_path / "walk.html")
    code = main(["animate", "--steps", "1", "--force", "--out", str(fifo)])
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and "named pipe (FIFO), not a regular file" in err, err
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
