"""Safe file output: complete-or-nothing writes that never clobber a user's file.

A file is replaced only when ``force`` is given or when biped_pin wrote it, nobody has edited
it since, and the new file is of the same kind from the same command: generated files start
with a header line holding ``GENERATED_MARKER``, the file's kind (``design``, ``gait``,
``urdf``, ...), the ``biped-pin`` subcommand that wrote it (:func:`writing_command`; ``api``
from Python) and the SHA-256 of the rest of the file (:func:`stamp`; JSON carries it as the
top-level field ``"_generated"``, :func:`stamp_json`; PNG as a ``tEXt`` chunk hashing the image
data, :func:`stamp_png`; Parquet in its footer's key-value metadata, hashing the column data,
:func:`stamp_parquet_header`); an edited copy no longer matches and counts as the user's, a design
is never replaced by, say, an animation, and a design from ``optimize`` is not replaced by one
from ``synth``. A symbolic link at the
output path is never replaced without ``force``; a device, FIFO or socket never
(:func:`refuse_special`). Every write goes to a temporary file in the
target's folder first and is moved into place with :func:`os.replace`, so a reader never sees
half a file. Every ``OSError`` of an output (a parent that is a file, no permission, a full
disk) becomes one :class:`~biped_pin.errors.OutputError` naming the path and the remedy.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from types import TracebackType

from biped_pin import scratch
from biped_pin.errors import OutputError, OutputExistsError
from biped_pin.output_stamps import (
    API_COMMAND,
    GENERATED_MARKER,
    LEGACY_KIND,
    PARQUET_STAMP_KEY,
    _existing_origin,
    current_command,
    parquet_data,
    stamp,
    stamp_header,
    stamp_json,
    stamp_parquet_header,
    stamp_png,
    stamped_origin,
    was_generated,
    writing_command,
)


def check_writable(path: Path, force: bool, kind: str | None = None, command: str | None = None) -> None:
    """Checks, before any work, that ``path`` can be written without losing anything.

    Args:
        path: The output file.
        force: Replace a user's file, a file of another kind, or a symbolic link.
        kind: Kind of the file that will be written (see :func:`stamp`); None for an unstamped
            output, which replaces only with ``force``.
        command: Command writing it (default :func:`current_command`): a stamped file written
            by another command is replaced only with ``force`` (a stamp without a command, from
            before commands were recorded, is replaced by any command of the same kind).

    Raises:
        OutputExistsError: ``path`` is a folder, or holds something that is not a stamped file
            of the same kind, or is a symbolic link, and ``force`` is False.
        OutputError: The folder of ``path`` cannot be created or written.
    """
    path = Path(path)
    if path.is_dir() and not path.is_symlink():
        raise OutputExistsError(f"{path} is a folder; choose a file name")
    refuse_special(path)
    check_folder_writable(path.parent)
    if force or not (path.exists() or path.is_symlink()):
        return
    if path.is_symlink():
        raise OutputExistsError(
            f"{path} is a symbolic link (to {os.readlink(path)}); biped_pin does not replace links: "
            "pass --force (force=True) to replace it with a file, or choose another name"
        )
    origin = _existing_origin(path)
    if origin is None:
        raise OutputExistsError(
            f"{path} exists and was not written by biped_pin (or was edited since); "
            "pass --force (force=True) to replace it, or choose another name"
        )
    existing, by = origin
    if existing != LEGACY_KIND and existing != kind:
        writes = f"the {kind} file this command writes" if kind else "the output this command writes"
        raise OutputExistsError(
            f"{path} is a biped_pin {existing} file, not {writes}; "
            "pass --force (force=True) to replace it, or choose another name"
        )
    command = current_command() if command is None else command
    if existing != LEGACY_KIND and by is not None and by != command:
        raise OutputExistsError(
            f"{path} is a biped_pin {existing} file written by {_who(by)}, not by {_who(command)}; "
            "pass --force (force=True) to replace it, or choose another name"
        )


_SPECIAL_FILES = (
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a named pipe (FIFO)"),
    (stat.S_ISSOCK, "a socket"),
)


def refuse_special(path: Path) -> None:
    """Raises OutputExistsError when ``path`` is a device, FIFO, socket or other special file.

    biped_pin replaces only regular files (and its own folders), with or without ``force``:
    ``--out /dev/null --force`` must not turn the device into a file. A symbolic link is judged
    itself (with ``force`` the link is replaced, never its target). Checked without opening the
    path (opening a FIFO would wait for a writer).
    """
    try:
        mode = os.lstat(path).st_mode
    except OSError:
        return  # nothing there (or not reachable: the write names that)
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode) or stat.S_ISLNK(mode):
        return
    what = next((name for test, name in _SPECIAL_FILES if test(mode)), "a special file")
    raise OutputExistsError(
        f"{path} is {what}, not a regular file; biped_pin replaces only regular files, even with --force: "
        "choose another output path"
    )


def _who(command: str) -> str:
    return "the Python API" if command == API_COMMAND else f"`biped-pin {command}`"


def check_folder_writable(folder: Path) -> None:
    """Raises OutputError when ``folder`` cannot be created or written (checked before any work).

    The nearest existing ancestor must be a folder the process may write to; a regular file in
    the way, or a folder without write permission, is named with the remedy.
    """
    folder = Path(folder)
    probe = folder
    while not (probe.exists() or probe.is_symlink()):
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise OutputError(f"cannot write into {folder}: {probe} is a file, not a folder; choose another output path")
    if probe.is_dir() and not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(
            f"cannot write into {folder}: permission denied on {probe}; "
            "choose a folder you can write to or change its permissions"
        )


_REMEDIES = {
    errno.EACCES: "choose a folder you can write to or change its permissions",
    errno.EPERM: "choose a folder you can write to or change its permissions",
    errno.EROFS: "the file system is read-only; choose another output path",
    errno.ENOSPC: "the disk is full; free some space or choose another output path",
    errno.EDQUOT: "the disk quota is exceeded; free some space or choose another output path",
    errno.ENOTDIR: "a part of the path is a file, not a folder; choose another output path",
    errno.EEXIST: "a part of the path is a file, not a folder; choose another output path",
    errno.ENAMETOOLONG: "the name is too long; choose a shorter output path",
}


@contextlib.contextmanager
def os_errors(path: Path) -> Iterator[None]:
    """Turns any OSError (not OutputExistsError) raised inside into an OutputError naming ``path``."""
    try:
        yield
    except OutputExistsError:
        raise
    except OSError as e:
        reason = (e.strerror or str(e)).lower()
        remedy = _REMEDIES.get(e.errno or 0, "check the output path")
        where = f" ({e.filename})" if e.filename and str(e.filename) != str(path) else ""
        raise OutputError(f"cannot write {path}: {reason}{where}; {remedy}") from e


def write_text_atomic(path: Path, text: str, force: bool = False) -> Path:
    """Writes ``text`` to ``path`` completely or not at all.

    Raises:
        OutputExistsError: ``path`` exists and is not a stamped file of the same kind as ``text``
            (or is a symbolic link), and ``force`` is False.
        OutputError: The file cannot be written (names the path and the remedy).
    """
    return write_bytes_atomic(path, text.encode("utf-8"), force)


def write_bytes_atomic(path: Path, data: bytes, force: bool = False) -> Path:
    """Byte version of :func:`write_text_atomic` (the kind is read from ``data``'s own stamp)."""
    path = Path(path)
    origin = stamped_origin(data)
    check_writable(path, force, *(origin if origin else (None, None)))
    with os_errors(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual permissions
            refuse_special(path)  # again: one may have appeared since the check
            if path.is_symlink():  # only with force: replace the link itself, not its target
                path.unlink()
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    return path


def remove_staged() -> None:
    """Removes every open staging folder (and owned temporary folder, :mod:`biped_pin.scratch`): the
    last resort of a process that must exit at once (the command line's stop watchdog), when their
    ``with`` blocks will not finish."""
    scratch.remove_open()


class StagedDirectory:
    """Builds an output folder's files in a temporary folder, then moves them all into place.

    Use as a context manager, opened before the expensive work: the destination and the files
    listed in ``expect`` are checked at once (so a user's file there fails in a second, not after
    the simulation); write files under :attr:`path`; on a clean exit every file is checked
    against the destination again (only a stamped file of the same kind is replaced without
    ``force``) and then moved in with :func:`os.replace`. On an exception (an error, Ctrl-C,
    SIGTERM) nothing reaches the destination and the temporary folder is removed. The temporary
    folder names its owner (:mod:`biped_pin.scratch`): one left by a killed run (``kill -9``) is
    removed by the next run into the same destination.

    Args:
        destination: The output folder.
        force: Replace files biped_pin did not write (or of another kind).
        expect: Names (relative to ``destination``) of the files that will be written, with
            their kind (None: unstamped), checked up front.
    """

    def __init__(self, destination: Path, force: bool = False, expect: Iterable[tuple[str, str | None]] = ()) -> None:
        self.destination = Path(destination)
        self.force = force
        if self.destination.is_symlink() and not self.destination.is_dir():
            raise OutputExistsError(f"{self.destination} is a symbolic link, not a folder; choose another output path")
        refuse_special(self.destination)
        if self.destination.exists() and not self.destination.is_dir():
            raise OutputError(f"{self.destination} is a file, not a folder; choose another output folder")
        check_folder_writable(self.destination)
        for name, kind in expect:
            check_writable(self.destination / name, force, kind)
        with os_errors(self.destination):
            self.destination.parent.mkdir(parents=True, exist_ok=True)
            self.path = scratch.make_owned_folder(self.destination.parent, f".{self.destination.name}.")

    def __enter__(self) -> StagedDirectory:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        try:
            if exc_type is None:
                self._commit()
        finally:
            scratch.release(self.path)

    def _commit(self) -> None:
        owner = self.path / scratch.OWNER_FILE
        files = sorted(p for p in self.path.rglob("*") if p.is_file() and p != owner)
        targets = [self.destination / p.relative_to(self.path) for p in files]
        for source, target in zip(files, targets, strict=True):
            check_writable(target, self.force, *(_existing_origin(source) or (None, None)))
        with os_errors(self.destination):
            for source, target in zip(files, targets, strict=True):
                target.parent.mkdir(parents=True, exist_ok=True)
                refuse_special(target)  # again, just before replacing (see write_bytes_atomic)
                if target.is_symlink():  # only with force (checked above)
                    target.unlink()
                os.replace(source, target)


def generator_version() -> str:
    """Version string written into generated files (``biped_pin.__version__``, else the metadata)."""
    import importlib
    import importlib.metadata

    version = getattr(importlib.import_module("biped_pin"), "__version__", None)
    if version is None:
        try:
            version = importlib.metadata.version("biped_pin")
        except importlib.metadata.PackageNotFoundError:
            version = "unknown"
    return str(version)


#: Longest file-name stem a user may give (a sweep spec's ``name``) [characters; 200 bytes of UTF-8].
MAX_STEM_CHARS = 100
_MAX_STEM_BYTES = 200


def stem_violation(name: object) -> str | None:
    """None when ``name`` is a safe file-name stem, else why not (the one rule of user-given file names).

    A safe stem names a file inside the output folder and nothing else: a string of 1 to
    :data:`MAX_STEM_CHARS` characters (at most 200 bytes of UTF-8, so ``<stem>.parquet`` fits a
    file system's 255-byte name), without ``/`` or ``\\``, without NUL, control or invisible
    format characters (Unicode categories Cc, Cf, Cs), and not starting with ``.`` (no hidden
    file, no ``.`` or ``..``) or ``-`` (it would read as an option on a command line).
    """
    import unicodedata

    if not isinstance(name, str):
        return f"must be a string, got {name!r}"
    if not name or len(name) > MAX_STEM_CHARS or len(name.encode("utf-8", "surrogatepass")) > _MAX_STEM_BYTES:
        return f"must be 1 to {MAX_STEM_CHARS} characters (at most {_MAX_STEM_BYTES} bytes of UTF-8), got {len(name)}"
    bad = next((ch for ch in name if ch in "/\\" or unicodedata.category(ch) in ("Cc", "Cf", "Cs")), None)
    if bad is not None:
        return f"must be a plain file name without path separators or control characters, got {bad!r} in {name!r}"
    if name[0] in ".-":
        return f"must not start with {name[0]!r} (a hidden file, a path or an option), got {name!r}"
    return None


def path_inside(folder: str | Path, name: str) -> Path:
    """``folder / name``, checked to lie inside ``folder`` (a defence behind :func:`stem_violation`).

    Raises:
        OutputError: ``name`` is absolute, climbs out with ``..``, or its folder resolves (through
            a symbolic link) outside ``folder``.
    """
    folder = Path(folder)
    path = folder / name
    root = folder.resolve()
    if path.name in ("", ".", "..") or not path.parent.resolve().is_relative_to(root):
        raise OutputError(f"{path} is outside the output folder {folder}; give the file a plain name inside it")
    return path


#: The stamps (:mod:`biped_pin.output_stamps`) are re-exported: callers import them from here.
__all__ = [
    "API_COMMAND",
    "GENERATED_MARKER",
    "LEGACY_KIND",
    "MAX_STEM_CHARS",
    "PARQUET_STAMP_KEY",
    "StagedDirectory",
    "check_folder_writable",
    "check_writable",
    "current_command",
    "generator_version",
    "os_errors",
    "parquet_data",
    "path_inside",
    "refuse_special",
    "remove_staged",
    "stamp",
    "stamp_header",
    "stamp_json",
    "stamp_parquet_header",
    "stamp_png",
    "stamped_origin",
    "stem_violation",
    "was_generated",
    "write_bytes_atomic",
    "write_text_atomic",
    "writing_command",
]
