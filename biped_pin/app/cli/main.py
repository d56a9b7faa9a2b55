"""The ``biped-pin`` command line: one subcommand per pipeline stage.

Exit codes: 0 success; 1 a problem with the input or the design, or a stdout that cannot be
written (one-line message, no traceback; ``-v`` shows the traceback); 2 bad command-line usage
(argparse); 130 on SIGINT (Ctrl-C) and 143 on SIGTERM; 141 when stdout's pipe was closed by its
reader (:mod:`biped_pin.app.cli.streams`). Handlers parse arguments, call the library and write files; the
math lives in the library.

How a signal stops a command (:func:`run_command`). The first SIGINT or SIGTERM raises
:class:`_Stopped` (a ``KeyboardInterrupt``) in the main thread, so every ``finally`` and
``with`` on the way out cleans up (staged output removed, worker processes ended, the viewer's
server stopped); further signals are ignored, so that they cannot interrupt that cleanup. The
exception can come back in three ways, each handled:

* wrapped: an extension running Python code of its own (numba boxing a compiled function's
  result, loading its cache) returns it as the context of a ``SystemError``; whatever ends the
  command with an exception whose chain holds it is a stop (:func:`biped_pin.errors.in_chain`;
  a sweep's point does the same, so the interrupted point is not recorded as failed);
* swallowed: raised inside a ctypes callback or a ``__del__`` (llvmlite, while numba compiles
  a kernel for the first time), it is only printed as "Exception ignored" and the command runs
  on. The unraisable hook recognises it and the watchdog thread (below) delivers the signal
  again within milliseconds (``_thread.interrupt_main``), until it lands where it propagates;
  the "ignored" report is not printed (``-v`` logs it);
* lost otherwise (a library that catches ``BaseException``): a watchdog thread, started by the
  first signal, ends the process after :data:`STOP_GRACE` seconds with the same exit code,
  having removed the staged output folders and its temporary folders itself
  (:func:`biped_pin.output.remove_staged`; after a ``kill -9`` the next run removes them,
  :mod:`biped_pin.scratch`). This is the last resort, not the normal way out, because it skips
  the rest of the cleanup: local workers end by their own parent-death watch
  (:func:`biped_pin.studies.executors.start_worker`) rather than joined.
  A command that ends normally after a swallowed signal still exits 128 + signal.
"""

from __future__ import annotations

import _thread
import argparse
import contextlib
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence

from biped_pin import __version__
from biped_pin.app.cli import (
    design_commands,
    envelope_commands,
    job_commands,
    physics_commands,
    robustness_commands,
    sweep_commands,
    viz,
    walking_commands,
)
from biped_pin.app.cli.streams import replace_encoding_errors, run_with_guarded_stdout
from biped_pin.errors import BipedPinError, in_chain
from biped_pin.output import writing_command

#: Subcommand groups in pipeline order; each ``register(sub, add)`` adds its parsers.
_GROUPS = (
    design_commands, physics_commands, walking_commands, robustness_commands, job_commands, envelope_commands,
    sweep_commands, viz,
)  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``biped-pin`` (subcommands along the pipeline)."""
    parser = argparse.ArgumentParser(
        prog="biped-pin",
        description="Design, simulate and certify single-DOF linkage bipeds (Pinocchio-based).",
        epilog="Exit codes: 0 success, 1 invalid input or design (message on stderr), 2 bad usage.",
    )
    parser.add_argument("--version", action="version", version=f"biped-pin {__version__}")
    verbosity = parser.add_mutually_exclusive_group()
    verbosity.add_argument("-v", "--verbose", action="store_true", help="show progress and tracebacks")
    verbosity.add_argument("-q", "--quiet", action="store_true", help="only print errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, func: Callable[[argparse.Namespace], int], help_: str, example: str) -> argparse.ArgumentParser:
        p = sub.add_parser(
            name,
            help=help_,
            description=f"{help_}\n\nExample:\n  {example}",
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        p.set_defaults(func=func)
        return p

    for group in _GROUPS:
        group.register(sub, add)
    return parser


class _Stopped(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived: unwinds like Ctrl-C so that every ``finally`` cleans up."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    # Pickled by a worker's pool: rebuilt from the signal number.
    def __reduce__(self) -> tuple[type[_Stopped], tuple[int]]:
        return (type(self), (self.signum,))


#: Signals that stop a command cleanly: no child process left, no partial output, exit 128 + signal.
_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: Seconds from the first signal to the watchdog's forced exit, when the stop did not end the
#: command by then (see the module docstring); the promise is 2 s.
STOP_GRACE = 1.5


class _Stopper:
    """The stop of one command: the first signal, whether its exception was swallowed, the watchdog."""

    def __init__(self) -> None:
        self.signum = 0
        self.lost = False
        self.finished = threading.Event()
        self._previous_hook = sys.unraisablehook

    def handle(self, signum: int, frame: object) -> None:
        """The handler of SIGINT and SIGTERM."""
        del frame
        if self.signum and not self.lost:
            return  # stopping already: let the cleanup finish
        if not self.signum:
            self.signum = signum
            threading.Thread(target=self._watchdog, name="biped-pin-stop-watchdog", daemon=True).start()
        self.lost = False
        raise _Stopped(self.signum)

    def unraisable(self, unraisable: sys.UnraisableHookArgs) -> None:
        """``sys.unraisablehook``: a swallowed stop is delivered again; noise of the stop is only logged."""
        if not self.signum or self.finished.is_set():
            self._previous_hook(unraisable)
            return
        if unraisable.exc_value is not None and in_chain(unraisable.exc_value, _Stopped) is not None:
            self.lost = True  # the watchdog delivers it again, from outside this hook
        logging.getLogger(__name__).debug("while stopping, ignored in %r: %r", unraisable.object, unraisable.exc_value)

    def _watchdog(self) -> None:
        """Delivers a swallowed stop again; ends the process if the stop has not ended it in time."""
        deadline = time.monotonic() + STOP_GRACE
        while not self.finished.wait(_REDELIVER):
            if time.monotonic() > deadline:
                from biped_pin.output import remove_staged

                remove_staged()
                name = signal.Signals(self.signum).name
                sys.stderr.write(f"biped-pin: stopped by {name} (forced: not stopped in {STOP_GRACE:g} s)\n")
                sys.stderr.flush()
                os._exit(128 + self.signum)
            if self.lost:
                # handle() runs again in the main thread, and raises
                _thread.interrupt_main(signal.Signals(self.signum))


#: Seconds between two looks of the watchdog at a swallowed stop.
_REDELIVER = 0.02


@contextlib.contextmanager
def _stopped_by_signals() -> Iterator[_Stopper]:
    """Turns SIGINT and SIGTERM into :class:`_Stopped` while a command runs (main thread only)."""
    stopper = _Stopper()
    if threading.current_thread() is not threading.main_thread():
        yield stopper
        return
    previous = {sig: signal.getsignal(sig) for sig in _STOP_SIGNALS}
    for sig in _STOP_SIGNALS:
        signal.signal(sig, stopper.handle)
    sys.unraisablehook = stopper.unraisable
    try:
        yield stopper
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        sys.unraisablehook = stopper._previous_hook  # noqa: SLF001 - its own


def run_command(command: str, func: Callable[[], int], verbose: bool = False) -> int:
    """Runs ``func()`` as the ``biped-pin`` subcommand ``command``; returns the exit code.

    Exit codes: ``func``'s, 1 on a :class:`~biped_pin.errors.BipedPinError` (one line on stderr;
    raised with ``verbose``), 130 on SIGINT and 143 on SIGTERM once the command has cleaned up
    (see the module docstring).
    """
    stopper = None
    try:
        with _stopped_by_signals() as stopper:
            with writing_command(command):
                code = int(func())
    except KeyboardInterrupt as e:  # ours, or a plain one (Ctrl-C outside the main thread's handler)
        return _report_stop(command, e.signum if isinstance(e, _Stopped) else signal.SIGINT)
    except Exception as e:
        stopped = in_chain(e, _Stopped)  # wrapped by an extension or a library (see the module docstring)
        if isinstance(stopped, _Stopped):
            return _report_stop(command, stopped.signum)
        if stopper is not None and stopper.signum:  # a swallowed stop, then an error on the way
            return _report_stop(command, stopper.signum)
        if not isinstance(e, BipedPinError) or verbose:
            raise
        print(f"biped-pin {command}: error: {e}", file=sys.stderr)
        return 1
    finally:
        if stopper is not None:
            stopper.finished.set()
    if stopper.signum:  # the stop was swallowed and the command ran to its end
        return _report_stop(command, stopper.signum)
    return code


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``biped-pin``; returns the exit code.

    Exit codes: 0 success, 1 a :class:`~biped_pin.errors.BipedPinError` (one line on stderr), 2
    bad usage (argparse), 130 on SIGINT (Ctrl-C) and 143 on SIGTERM, after the command has
    cleaned up (temporary output removed, the viewer's server stopped, workers ended). Text that
    the terminal's encoding cannot hold is printed as backslash escapes; stdout that cannot be
    written is one line on stderr and exit 1, a pipe closed by its reader exit 141, quietly
    (:mod:`biped_pin.app.cli.streams`).
    """
    replace_encoding_errors()
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    logging.basicConfig(level=level, format="%(message)s", stream=sys.stderr)
    return run_with_guarded_stdout(
        args.command, lambda: run_command(args.command, lambda: args.func(args), verbose=args.verbose)
    )


def _report_stop(command: str, signum: int) -> int:
    print(f"biped-pin {command}: stopped by {signal.Signals(signum).name}", file=sys.stderr)
    return 128 + int(signum)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
