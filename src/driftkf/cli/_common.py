"""Arguments and helpers shared by several subcommands."""

from __future__ import annotations

import json
import sys

from ..series import load_series

__all__ = ["add_series_arguments", "series_from_args", "print_json"]


def add_series_arguments(parser, *, average=True, input_help="series file: .npy, .npz or .csv"):
    """INPUT and the options that say how to read one series from it."""
    parser.add_argument("input", metavar="INPUT", help=input_help)
    parser.add_argument("--column", help="column: index for .npy/.npz, name or index for .csv")
    parser.add_argument("--key", help="array name inside a .npz file")
    parser.add_argument("--fs", type=float, help="sample rate in Hz (when the file has none)")
    parser.add_argument(
        "--units",
        help="units of the values in the file (rad/s, deg/s, deg/h, "
        "mrad/s), when the file does not declare them",
    )
    if average:
        parser.add_argument(
            "--average",
            type=int,
            default=1,
            metavar="N",
            help="block-average N samples; the model step becomes N/fs",
        )


def series_from_args(args, *, average=None):
    """Load the series INPUT as the series options say."""
    column = args.column
    if column is not None and column.lstrip("-").isdigit():
        column = int(column)
    return load_series(
        args.input,
        column=column,
        key=args.key,
        fs=args.fs,
        units=args.units,
        average=getattr(args, "average", 1) if average is None else average,
    )


def print_json(obj):
    json.dump(obj, sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")
