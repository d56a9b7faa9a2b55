"""The ``biped-pin`` command line: one subcommand per pipeline stage.

Exit codes: 0 success; 1 a problem with the input or the design (one-line message, no
traceback; ``-v`` shows the traceback); 2 bad command-line usage (argparse).
Handlers parse arguments, call the library and write files; the math lives in the library.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence

from biped_pin import __version__
from biped_pin.app.cli import (
    design_commands,
    job_commands,
    physics_commands,
    robustness_commands,
    sweep_commands,
    viz,
    walking_commands,
)
from biped_pin.errors import BipedPinError
from biped_pin.output import writing_command

#: Subcommand groups in pipeline order; each ``register(sub, add)`` adds its parsers.
_GROUPS = (design_commands, physics_commands, walking_commands, robustness_commands, job_commands, sweep_commands, viz)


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


def _stop(signum: int, frame: object) -> None:
    # Further signals would interrupt the cleanup (a staged folder half removed, a server left):
    # ignore them from now on; the process exits as soon as the cleanup is done.
    for sig in _STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
    raise _Stopped(signum)


#: Signals that stop a command cleanly: no child process left, no partial output, exit 128 + signal.
_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def _stopped_by_signals() -> Iterator[None]:
    """Turns SIGINT and SIGTERM into :class:`_Stopped` while a command runs (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.getsignal(sig) for sig in _STOP_SIGNALS}
    for sig in _STOP_SIGNALS:
        signal.signal(sig, _stop)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``biped-pin``; returns the exit code.

    Exit codes: 0 success, 1 a :class:`~biped_pin.errors.BipedPinError` (one line on stderr), 2
    bad usage (argparse), 130 on SIGINT (Ctrl-C) and 143 on SIGTERM, after the command has
    cleaned up (temporary output removed, the viewer's server stopped).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    logging.basicConfig(level=level, format="%(message)s", stream=sys.stderr)
    try:
        with _stopped_by_signals():
            with writing_command(args.command):
                return int(args.func(args))
    except BipedPinError as e:
        if args.verbose:
            raise
        print(f"biped-pin {args.command}: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as e:
        return _report_stop(args.command, e.signum if isinstance(e, _Stopped) else signal.SIGINT)
    except Exception as e:
        # A signal that arrives while an extension runs Python code of its own (numba loading its
        # cached kernels, say) comes back wrapped, e.g. as a SystemError caused by our _Stopped.
        stopped = _stopped_in_chain(e)
        if stopped is None:
            raise
        return _report_stop(args.command, stopped.signum)


def _stopped_in_chain(error: BaseException) -> _Stopped | None:
    """The :class:`_Stopped` among the causes and contexts of ``error``, if any."""
    seen: set[int] = set()
    current: BaseException | None = error
    while current is not None and id(current) not in seen:
        if isinstance(current, _Stopped):
            return current
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None


def _report_stop(command: str, signum: int) -> int:
    print(f"biped-pin {command}: stopped by {signal.Signals(signum).name}", file=sys.stderr)
    return 128 + int(signum)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
