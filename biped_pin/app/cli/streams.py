"""The command line's standard streams: encoding errors never fatal, a lost stdout one line.

* Encoding: stdout and stderr write what their encoding cannot hold as backslash escapes
  (``modèle_ü`` prints as ``mod\\xe8le_\\xfc`` on an ASCII terminal, ``PYTHONIOENCODING=ascii``)
  instead of raising ``UnicodeEncodeError`` after the files are written.
* A failed write or flush of stdout (a full disk, ``> /dev/full``; a closed file) ends the
  command with one line on stderr and exit 1. A closed pipe (``biped-pin stability | head -c 10``)
  ends it quietly with exit 141, 128 + SIGPIPE, what a shell reports for a Unix tool that a closed
  pipe stops. Either way stdout then points at ``os.devnull``, so that the interpreter's last
  flush at exit cannot print a traceback.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any

#: Exit code of a command whose stdout is a pipe closed by its reader (128 + SIGPIPE).
EXIT_BROKEN_PIPE = 141


class StdoutLost(Exception):
    """Writing to stdout failed (the ``OSError`` is the cause); not a problem of the input."""


class _GuardedStdout:
    """Stands for stdout while a command runs: an ``OSError`` of a write or flush becomes :class:`StdoutLost`."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream

    def write(self, text: str) -> int:
        try:
            result: int = self.stream.write(text)
            return result
        except OSError as e:
            raise StdoutLost(e) from e

    def writelines(self, lines: Any) -> None:
        for line in lines:
            self.write(line)

    def flush(self) -> None:
        try:
            self.stream.flush()
        except OSError as e:
            raise StdoutLost(e) from e

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stream, name)


def replace_encoding_errors() -> None:
    """Makes stdout and stderr write unencodable characters as backslash escapes (never an error)."""
    for stream in (sys.stdout, sys.stderr):
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None:
            try:
                reconfigure(errors="backslashreplace")
            except (ValueError, OSError):  # a closed or detached stream: the writes will tell
                pass


def _to_devnull(stream: Any) -> None:
    """Points the process's stdout file descriptor at ``os.devnull`` (what is still buffered goes there)."""
    if stream is not sys.__stdout__ or stream is None:  # a test's capture (or none), not the process's stdout
        return
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, stream.fileno())
        finally:
            os.close(null)
    except (OSError, ValueError, AttributeError):
        pass


def run_with_guarded_stdout(command: str, run: Callable[[], int]) -> int:
    """``run()``'s exit code, with stdout flushed before returning; see the module docstring.

    Returns 1 (one line on stderr) when stdout could not be written, :data:`EXIT_BROKEN_PIPE`
    (nothing printed) when its reader closed the pipe.
    """
    original = sys.stdout
    guarded = _GuardedStdout(original)
    sys.stdout = guarded
    try:
        code = run()
        guarded.flush()
        return code
    except StdoutLost as e:
        _to_devnull(original)
        error = e.__cause__
        if isinstance(error, BrokenPipeError):
            return EXIT_BROKEN_PIPE
        reason = getattr(error, "strerror", None) or str(error)
        try:
            sys.stderr.write(
                f"biped-pin {command}: error: cannot write the output to stdout: {reason.lower()}; "
                "send it to a file or a pipe that can take it\n"
            )
            sys.stderr.flush()
        except OSError:
            pass  # stderr is lost too: the exit code is all that is left
        return 1
    finally:
        if sys.stdout is guarded:
            sys.stdout = original
