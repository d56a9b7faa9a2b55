"""Temporary folders that name their owner, so that the next run removes those of a killed one.

A run killed with ``kill -9`` (or by the out-of-memory killer, or a power cut) runs no cleanup:
its staging folder ``.<dest>.XXXXXXXX`` beside the output (:class:`biped_pin.output.StagedDirectory`)
and its temporary folders (``reproduce``'s studies) stay behind. Each such folder therefore holds
a marker file, :data:`OWNER_FILE`, with the owner's process id, its start time (field 22 of
``/proc/<pid>/stat``, so a reused process id is not mistaken for the owner) and the host name.
Making a new folder with the same prefix in the same place first removes the siblings whose
owner no longer runs (:func:`remove_stale`); a folder whose owner is alive, made on another host
(a shared file system: its processes cannot be seen from here), or without a readable marker
(not ours, or still being made), is never touched.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import tempfile
from collections.abc import Iterator
from pathlib import Path

#: Name of the marker file inside an owned temporary folder ("<pid> <start time> <host>").
OWNER_FILE = ".biped_pin_owner"

#: The owned folders this process has open (removed at once by :func:`remove_open`).
_OPEN: set[Path] = set()


def process_start_time(pid: int) -> str:
    """The start time of process ``pid`` in clock ticks since boot, "" where /proc cannot tell."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return ""
    fields = stat.rpartition(")")[2].split()  # the name in parentheses may hold spaces
    return fields[19] if len(fields) > 19 else ""


def _owner(folder: Path) -> tuple[int, str] | None:
    """(pid, start time) of the folder's owner when its marker was written on this host, else None."""
    try:
        pid, start, host = (folder / OWNER_FILE).read_text().split()
        return (int(pid), start) if host == socket.gethostname() else None
    except (OSError, ValueError):
        return None


def owner_alive(pid: int, start: str) -> bool:
    """True while the process ``pid`` that started at ``start`` runs (see :func:`process_start_time`)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # another user's process: it exists
    now = process_start_time(pid)
    return not (start != "-" and now and now != start)


def remove_stale(parent: Path, prefix: str) -> list[Path]:
    """Removes the folders ``parent/<prefix>*`` whose marker names a process that has ended; returns them."""
    removed: list[Path] = []
    try:
        entries = list(Path(parent).iterdir())
    except OSError:
        return removed
    for entry in entries:
        if not entry.name.startswith(prefix) or entry.is_symlink() or not entry.is_dir():
            continue
        owner = _owner(entry)
        if owner is not None and not owner_alive(*owner):
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry)
    return removed


def make_owned_folder(parent: Path, prefix: str) -> Path:
    """A new folder ``parent/<prefix>XXXXXXXX`` holding the owner marker, after :func:`remove_stale`.

    The caller removes it (or :func:`owned_folder` does); it is listed for :func:`remove_open` until
    :func:`release`.
    """
    remove_stale(parent, prefix)
    path = Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
    _OPEN.add(path)
    pid = os.getpid()
    try:
        (path / OWNER_FILE).write_text(f"{pid} {process_start_time(pid) or '-'} {socket.gethostname()}\n")
    except BaseException:
        release(path)
        raise
    return path


def release(path: Path) -> None:
    """Removes the owned folder ``path`` (made by :func:`make_owned_folder`) and forgets it."""
    shutil.rmtree(path, ignore_errors=True)
    _OPEN.discard(path)


@contextlib.contextmanager
def owned_folder(prefix: str, parent: Path | None = None) -> Iterator[Path]:
    """Like :class:`tempfile.TemporaryDirectory` (default in the system's temporary folder), but owned."""
    path = make_owned_folder(Path(tempfile.gettempdir() if parent is None else parent), prefix)
    try:
        yield path
    finally:
        release(path)


def remove_open() -> None:
    """Removes every owned folder of this process: the last resort of a process that must exit at once."""
    for path in list(_OPEN):
        shutil.rmtree(path, ignore_errors=True)
