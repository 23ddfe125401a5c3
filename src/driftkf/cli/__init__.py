"""The ``driftkf`` command line.

Each subcommand lives in its own module ``_<name>.py`` with ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``. Errors that bad input
causes (:class:`driftkf.DriftKFError`, missing files) print one line on
stderr and exit with code 2; a traceback means a bug in driftkf.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .._errors import DriftKFError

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
]


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line and exit code 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser():
    from .. import __version__

    parser = _Parser(prog="driftkf", description="Gyroscope random drift: models, "
                     "Kalman-filter states and correction of MAVLink logs.")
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
    try:
        return int(args._run(args) or 0)
    except (DriftKFError, FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"driftkf {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("driftkf: interrupted", file=sys.stderr)
        return 130
