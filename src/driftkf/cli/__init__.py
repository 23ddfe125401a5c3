"""The ``driftkf`` command line.

Each subcommand lives in its own module ``_<name>.py`` with ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``. Errors that bad input
causes (:class:`driftkf.DriftKFError`, missing files) print one line on
stderr and exit with code 2; a traceback means a bug in driftkf. Every
command checks its outputs (:func:`driftkf._output.check_output`) before
any computation. A reader that closes stdout early (``| head``) ends the
command quietly with exit code 141 (128 + SIGPIPE).
"""

from __future__ import annotations

import argparse
import functools
import importlib
import os
import sys

from .. import __version__, _background_compile, _figures
from .._errors import DriftKFError
from ..correction import _validation
from ..kalman import _events, _kernels

__all__ = ["main", "build_parser"]

# Subcommand modules, in the order ``driftkf --help`` lists them.
_COMMAND_MODULES = [
    "_describe",
    "_inspect",
    "_export_channels",
    "_fit",
    "_evaluate",
    "_allan",
    "_export",
    "_scenario",
    "_correct",
    "_validate",
    "_report",
]


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line and exit code 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser():
    parser = _Parser(
        prog="driftkf",
        description="Gyroscope random drift: models, "
        "Kalman-filter states and correction of MAVLink logs.",
    )
    parser.add_argument("--version", action="version", version=f"driftkf {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for modname in _COMMAND_MODULES:
        mod = importlib.import_module(f"{__name__}.{modname}")
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv=None):
    """Entry point of the ``driftkf`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    _compile_in_background(args)
    _notice_cold_cache(args)
    try:
        return int(args._run(args) or 0)
    except (DriftKFError, FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"driftkf {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("driftkf: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return _broken_pipe()
    finally:
        _background_compile.stop()  # a command that ended before its kernels: not left running


# Commands whose main path runs the numba Kalman kernels.
_KERNEL_COMMANDS = {"correct", "validate", "evaluate", "scenario", "report"}


# Commands that run the event filter and the validation, whose kernels are compiled in the
# background on a cold cache while the log is read and the models chosen.
_EVENT_COMMANDS = {"correct", "validate"}


def _compile_in_background(args):
    """On the first run (no cached event filter yet), compile the event filter (and the
    smoother, unless the run is causal) in a forked process while the log is read and the
    models chosen, and, once that is done and this process waits for it, the validation's
    kernels and matplotlib's import here (:mod:`driftkf._background_compile`)."""
    if args.command in _EVENT_COMMANDS and _kernels.cache_is_cold(_events.event_forward):
        correct = args.command == "correct"
        smooth = correct and not getattr(args, "causal", False)
        here = []
        if not getattr(args, "no_validate", False):
            here.append(_validation.compile_kernels)
        plots = not args.no_plots if correct else args.plot is not None
        if plots:
            here.append(_figures.import_matplotlib)
        _background_compile.start([functools.partial(_events.compile_kernels, smooth)], here)


def _notice_cold_cache(args):
    """Ask for one line on stderr if this command compiles numba's Kalman kernels.

    The line comes just before the first kernel call, and only when numba's on-disk cache has
    no filter kernel yet (:func:`driftkf.kalman._kernels.announce_compilation`), so that bad
    input still gives its one-line error alone.
    """
    quiet = args.command not in _KERNEL_COMMANDS or getattr(args, "quiet", False)
    _kernels.announce_compilation(None if quiet else sys.stderr)


def _broken_pipe():
    """The reader of stdout went away (``driftkf inspect --json LOG | head``): stop quietly.

    stdout is pointed at the null device so that the interpreter's last flush
    finds no pipe to fail on (the recipe of Python's ``signal`` documentation);
    the exit code is the shell's for a command ended by SIGPIPE.
    """
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # stdout is not a real file (tests)
        pass
    return 141
