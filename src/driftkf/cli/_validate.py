"""``driftkf validate LOG...``: the aiding-outage test of drift correction on real logs.

Origins spread over each log; the models are fitted on the data before the first origin
only (or come from ``--model``); after each origin the attitude reference is withheld and
the drift is forecast ``h`` seconds ahead (docs/validation.md). Prints a table per log, or
with ``--json`` ``{"logs": [{"path", "origins_s", "results": [...]}]}``.

Exit codes: 0 when every log was read (methods or horizons the log does not allow are
reported with ``"value": null`` and a reason); 1 when some logs could not be read; 2 when
none could, or on bad arguments.
"""

from __future__ import annotations

import os
import sys

from .._errors import DriftKFError, InputError
from .._output import json_ready, refuse_input_overlap
from ..correction import load_models
from ..correction._plots import write_validation_plot
from ..correction._validation import (
    DEFAULT_HORIZONS,
    DEFAULT_ORIGINS,
    VALIDATION_METHODS,
    validate_log,
)
from ._common import print_json

NAME = "validate"
HELP = (
    "validate drift correction out of sample on logs: simulated aiding outages, attitude "
    "dead-reckoning error per method and horizon"
)


def _floats(text):
    try:
        return [float(x) for x in str(text).split(",") if x.strip()]
    except ValueError:
        raise InputError(f"--horizons must be comma-separated seconds, got {text!r}") from None


def add_arguments(parser):
    parser.add_argument(
        "logs", nargs="+", metavar="LOG", help="DataFlash .bin/.log, telemetry .tlog or PX4 .ulg"
    )
    parser.add_argument(
        "--horizons",
        default=",".join(f"{h:g}" for h in DEFAULT_HORIZONS),
        metavar="H1,H2,...",
        help="forecast horizons in seconds (default %(default)s)",
    )
    parser.add_argument(
        "--origins",
        type=int,
        default=DEFAULT_ORIGINS,
        metavar="N",
        help="number of origins per log (default %(default)s; fewer where "
        "the log does not allow them)",
    )
    parser.add_argument(
        "--methods",
        metavar="LIST",
        help="comma-separated, from "
        + ", ".join(VALIDATION_METHODS)
        + " (and model with --model), or thermal+M (M one of offset, rw, gm, noise, arima, "
        "wavelet-ar, model: M on gyro - c(T), the thermal curve fitted before the first "
        "origin); default all but the thermal ones",
    )
    parser.add_argument(
        "--model",
        metavar="FILE",
        help="drift models to validate as method 'model' (driftkf fit ... -o FILE)",
    )
    parser.add_argument(
        "--reference",
        choices=("auto", "ATT", "AHR2", "ATTITUDE", "vehicle_attitude"),
        default="auto",
        help="attitude reference (default: ATT, else AHR2, else ATTITUDE, else vehicle_attitude)",
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of the table")
    parser.add_argument(
        "--plot", metavar="DIR", help="write DIR/<log>_validation.png: error vs horizon per method"
    )
    parser.add_argument("--force", action="store_true", help="replace existing plots")


def run(args):
    horizons = _floats(args.horizons)
    if not horizons:
        raise InputError("--horizons needs at least one horizon")
    methods = [m.strip() for m in args.methods.split(",") if m.strip()] if args.methods else None
    models = load_models(args.model) if args.model else None
    if args.plot:
        # checked before any work: never a folder holding an input, never under a file
        refuse_input_overlap(args.plot, list(args.logs) + ([args.model] if args.model else []))
        if os.path.lexists(args.plot) and not os.path.isdir(args.plot):
            raise InputError(f"--plot {args.plot} is a file; it names a folder for the figures")
        os.makedirs(args.plot, exist_ok=True)
    entries, failed = [], 0
    for path in args.logs:
        try:
            res = validate_log(
                path,
                horizons=horizons,
                n_origins=args.origins,
                methods=methods,
                models=models,
                reference=args.reference,
            )
        except InputError:
            raise
        except (DriftKFError, FileNotFoundError, IsADirectoryError, PermissionError) as exc:
            if len(args.logs) == 1:
                raise
            failed += 1
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            print(f"driftkf validate: error: {path}: {msg}", file=sys.stderr)
            continue
        entries.append(res.to_dict())
        if args.plot:
            stem = os.path.splitext(os.path.basename(path))[0]
            write_validation_plot(
                res, os.path.join(args.plot, f"{stem}_validation.png"), force=args.force
            )
        if not args.json:
            print(res.table())
    if args.json:
        print_json(json_ready({"logs": entries}))
    if failed == 0:
        return 0
    return 1 if entries else 2
