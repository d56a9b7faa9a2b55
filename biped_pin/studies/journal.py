"""A sweep's output folder: its record, its lock and its journal of rows.

The folder of :func:`biped_pin.studies.engine.run_sweep` holds

* ``sweep.json``, the sweep's record (stamped like every JSON output): the spec's fingerprint
  (:meth:`~biped_pin.studies.spec.SweepSpec.fingerprint`) and its *inputs*, the SHA-256 of the
  ``[base] design`` file's bytes (:func:`spec_inputs`). The two together are the sweep's
  identity: a different spec in the folder is refused, and so is the same spec after its design
  file was edited (its rows were computed with the old design). A record written before inputs
  were recorded is accepted with the inputs found now, and rewritten with them;
* ``rows.jsonl``, the journal: one strict JSON line per finished point (:func:`append`; no
  NaN/Infinity token, the no-NaN rule of :mod:`biped_pin.studies.table`), flushed and fsynced.
  :func:`read_journal` reads old journals' NaN/Infinity tokens too; a torn last line (no
  newline: a client killed mid-write) is cut off before anything is appended, so that point is
  computed again; any other line that is not a row is a :class:`~biped_pin.errors.SweepJournalError`
  naming its line;
* ``sweep.lock`` while a client runs: an exclusive ``flock`` (:class:`FolderLock`) holding that
  client's pid, so a second client into the folder is a one-line error naming it. The kernel
  drops the lock when the holder dies, whatever kills it. The lock file is opened with
  ``O_CLOEXEC`` (a spawned or exec'ed worker never has it) and a forked worker closes its
  inherited copy at once (``os.register_at_fork``): a forked worker, which might outlive a
  killed client, never keeps the folder locked. Closing a copy does not release the lock (a
  ``flock`` is released by ``LOCK_UN`` or when its last descriptor closes; only the client does
  either). The client removes the file when it lets the lock go; one left by a killed client
  is taken over by the next.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import socket
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from biped_pin.errors import BipedPinError, SweepFolderBusyError, SweepJournalError, SweepSpecError
from biped_pin.output import generator_version, os_errors, stamp_json, write_text_atomic
from biped_pin.studies.spec import SweepSpec
from biped_pin.studies.table import journal_line, loaded_row

RECORD_NAME = "sweep.json"
JOURNAL_NAME = "rows.jsonl"
LOCK_NAME = "sweep.lock"

#: Descriptors of the folder locks this process holds; a forked child closes its copies.
_HELD: set[int] = set()


def _close_inherited_locks() -> None:
    for fd in _HELD:
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD.clear()


os.register_at_fork(after_in_child=_close_inherited_locks)


class FolderLock:
    """The exclusive lock of a sweep folder (see the module docstring); a context manager.

    Raises:
        SweepFolderBusyError: another client holds it (the message names its pid).
        OutputError: the lock file cannot be created (no permission, read-only file system).
    """

    def __init__(self, folder: Path) -> None:
        self.path = Path(folder) / LOCK_NAME
        self._fd: int | None = None

    def acquire(self) -> FolderLock:
        with os_errors(self.path):
            while True:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    holder = os.pread(fd, 200, 0).decode("utf-8", "replace").split()
                    os.close(fd)
                    raise self._busy(holder) from None
                except BaseException:
                    os.close(fd)
                    raise
                if self._still_linked(fd):
                    break
                os.close(fd)  # its holder removed the file as we locked it: lock the new one
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()} {socket.gethostname()}\n".encode(), 0)
        self._fd = fd
        _HELD.add(fd)
        return self

    def _still_linked(self, fd: int) -> bool:
        try:
            here, there = os.fstat(fd), os.stat(self.path)
        except FileNotFoundError:
            return False
        return (here.st_dev, here.st_ino) == (there.st_dev, there.st_ino)

    def _busy(self, holder: list[str]) -> SweepFolderBusyError:
        pid = int(holder[0]) if holder and holder[0].isdigit() else None
        who = "pid unknown: it is starting" if pid is None else f"pid {pid}"
        if pid is not None and len(holder) > 1 and holder[1] != socket.gethostname():
            who += f" on {holder[1]}"
        return SweepFolderBusyError(
            f"{self.path.parent} is in use by another sweep client ({who}); "
            "wait for it to finish or stop it, or choose another --out",
            pid,
        )

    def release(self) -> None:
        """Removes the lock file, then lets the lock go (in that order: see :meth:`acquire`)."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        _HELD.discard(fd)
        with contextlib.suppress(OSError):
            self.path.unlink()
        os.close(fd)

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def spec_inputs(spec: SweepSpec) -> dict[str, Any]:
    """The files the points read, loaded once and hashed: ``{"design": {"path", "sha256"}}`` or ``{}``.

    Raises:
        SweepSpecError: the ``[base] design`` file is missing or is not a design file.
    """
    path = spec.base.get("design")
    if not path:
        return {}
    from biped_pin.io.design_toml import load_design

    try:
        load_design(str(path))
        data = Path(str(path)).read_bytes()
    except (BipedPinError, OSError) as e:
        raise SweepSpecError(f"{spec.source}: [base] design: {e}") from e
    return {"design": {"path": str(path), "sha256": hashlib.sha256(data).hexdigest()}}


def record_text(spec: SweepSpec, inputs: Mapping[str, Any]) -> str:
    """The stamped text of ``sweep.json``."""
    record = {
        "name": spec.name,
        "fingerprint": spec.fingerprint(),
        "inputs": dict(inputs),
        "points": spec.size(),
        "source": spec.source,
    }
    text = json.dumps(record, indent=2, allow_nan=False) + "\n"
    return stamp_json(text, f"biped_pin {generator_version()} sweep {spec.name}", kind="sweep")


def _check_record(path: Path, spec: SweepSpec, inputs: Mapping[str, Any]) -> bool:
    """Raises unless ``path`` records this sweep; True when it predates inputs (to be rewritten)."""
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SweepSpecError(
            f"{path} is not a sweep's record ({type(e).__name__}); choose another --out (it is left untouched)"
        ) from e
    if not isinstance(old, dict) or "fingerprint" not in old:
        raise SweepSpecError(f"{path} is not a sweep's record; choose another --out (it is left untouched)")
    if old["fingerprint"] != spec.fingerprint():
        raise SweepSpecError(
            f"{path.parent} holds the rows of another sweep ({old.get('source')}); "
            "choose another --out to start this one"
        )
    if "inputs" not in old:
        return True
    then, now = old["inputs"], dict(inputs)
    if then != now:
        was = then.get("design", {}).get("sha256", "?") if isinstance(then, dict) else "?"
        design = now.get("design", {})
        raise SweepSpecError(
            f"the [base] design file {design.get('path')} changed since the sweep in {path.parent} started "
            f"(SHA-256 {str(was)[:12]}... then, {str(design.get('sha256'))[:12]}... now), so its rows are of "
            "another design; restore the file, or choose another --out to sweep the edited design"
        )
    return False


def _not_a_row(path: Path, number: int, what: str) -> SweepJournalError:
    return SweepJournalError(
        f"{path} line {number}: {what}; the journal is damaged: delete that line (its point is computed "
        "again) or choose another --out",
        number,
    )


def read_journal(path: Path, spec: SweepSpec, repair: bool = False) -> dict[int, dict[str, Any]]:
    """The journal's rows by point index (a later row of a point wins; see the module docstring).

    Args:
        path: The journal.
        spec: Its sweep (the point indices and the columns).
        repair: Cut off a torn last line in the file (else it is only skipped).

    Raises:
        SweepJournalError: a line that is not JSON, not UTF-8, or not a row of ``spec``.
    """
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return {}
    complete = data.rfind(b"\n") + 1
    if complete < len(data) and repair:
        with os_errors(path), open(path, "r+b") as f:
            f.truncate(complete)
            f.flush()
            os.fsync(f.fileno())
    rows: dict[int, dict[str, Any]] = {}
    size = spec.size()
    for number, line in enumerate(data[:complete].split(b"\n")[:-1], start=1):
        if not line.strip():
            continue
        try:
            row = json.loads(line.decode("utf-8"))  # lenient: NaN/Infinity of older journals
        except UnicodeDecodeError:
            raise _not_a_row(path, number, "not UTF-8 text") from None
        except json.JSONDecodeError as e:
            raise _not_a_row(path, number, f"not JSON ({e.msg} at column {e.colno})") from None
        if not isinstance(row, dict):
            raise _not_a_row(path, number, f"a JSON {type(row).__name__}, not a row (an object)")
        point = row.get("point")
        if isinstance(point, bool) or not isinstance(point, int):
            raise _not_a_row(path, number, f"a row needs an integer 'point', got {point!r}")
        if not 0 <= point < size:
            raise _not_a_row(path, number, f"point {point} is not one of the sweep's {size} points")
        if not isinstance(row.get("status"), str):
            raise _not_a_row(path, number, f"a row needs a text 'status', got {row.get('status')!r}")
        rows[point] = loaded_row(row, spec.parameter_names)
    return rows


def append(path: Path, row: Mapping[str, Any]) -> None:
    """Appends ``row`` to the journal as one strict JSON line, flushed to disk."""
    with os_errors(path), open(path, "a", encoding="utf-8") as f:
        f.write(journal_line(row))
        f.flush()
        os.fsync(f.fileno())


@contextlib.contextmanager
def open_folder(spec: SweepSpec, out: Path, inputs: Mapping[str, Any]) -> Iterator[dict[int, dict[str, Any]]]:
    """Locks ``out`` for the block and yields the rows already done (``{}`` for a new sweep).

    ``out`` is created if needed (and removed again, when still empty, if this raises), then
    locked; its record is checked (or written, for a new sweep) and a torn last line of its
    journal is cut off. See the module docstring.

    Raises:
        SweepFolderBusyError: another client runs in ``out``.
        SweepSpecError: ``out`` holds another sweep, a file that is not biped_pin's, or this sweep
            of an edited design file.
        SweepJournalError: a journal line is not a row.
    """
    out = Path(out)
    created = not out.exists()
    with os_errors(out):
        out.mkdir(parents=True, exist_ok=True)
    try:
        with FolderLock(out):
            record, journal = out / RECORD_NAME, out / JOURNAL_NAME
            if record.exists():
                if _check_record(record, spec, inputs):  # checked above: our record, from before inputs
                    write_text_atomic(record, record_text(spec, inputs), force=True)
                rows = read_journal(journal, spec, repair=True)
            elif journal.exists():  # a journal without its record: not ours to append to
                raise SweepSpecError(f"{journal} exists without its {RECORD_NAME}; choose another --out")
            else:
                write_text_atomic(record, record_text(spec, inputs), force=True)  # checked above: no file there
                rows = {}
            yield rows
    except BaseException:
        if created:
            with contextlib.suppress(OSError):
                out.rmdir()  # only if empty: nothing was written yet
        raise
