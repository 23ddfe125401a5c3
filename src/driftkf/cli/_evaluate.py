"""``driftkf evaluate``: rolling-origin forecast RMSE of drift models beside the naive baselines."""

from __future__ import annotations

import argparse

from .._errors import InputError
from .._output import atomic_dir, check_output
from ..evaluation import EVAL_PROTOCOLS, evaluate
from ..plots import plot_evaluation
from ._common import add_series_arguments, print_json, series_from_args
from ._fit import METHODS, add_model_arguments

NAME = "evaluate"
HELP = (
    "k-step forecast RMSE of drift models over many origins after a time split, "
    "beside five naive baselines, with bootstrap intervals"
)

DEFAULT_METHODS = ["arima", "wavelet-ar"]


def add_arguments(parser):
    add_series_arguments(parser)
    parser.add_argument(
        "--method",
        action="append",
        metavar="NAME",
        help="model to evaluate (repeatable; default: arima and wavelet-ar); "
        "known: " + ", ".join(sorted(METHODS)),
    )
    parser.add_argument(
        "--protocol",
        choices=list(EVAL_PROTOCOLS) + ["both"],
        default="causal",
        help="causal (default: fit on the past, forecast from the past only), "
        "whole-record (the paper's: fitted and decomposed on the whole record, so "
        "it sees the test data) or both",
    )
    parser.add_argument("--horizon", type=int, default=10, help="steps ahead (default 10)")
    parser.add_argument(
        "--fit-fraction",
        type=float,
        default=0.5,
        help="fraction of the series the models are fitted on (default 0.5)",
    )
    parser.add_argument(
        "--origins",
        type=int,
        default=200,
        help="forecast origins spread over the rest (default 200)",
    )
    parser.add_argument(
        "--bootstrap",
        type=int,
        default=2000,
        metavar="N",
        help="block-bootstrap resamples of the origins for the 95%% intervals (default 2000)",
    )
    add_model_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", metavar="DIR", help="write paper-like PNG figures into DIR")
    parser.add_argument("--force", action="store_true", help="replace an existing --plot DIR")


def run(args):
    methods = args.method or DEFAULT_METHODS
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise InputError(f"unknown --method {unknown[0]!r}; known: {', '.join(sorted(METHODS))}")
    if args.plot:
        # before the work, not after it
        check_output(args.plot, inputs=[args.input], force=args.force, folder=True)
    series = series_from_args(args)
    # the series is already block-averaged: the models run at its step
    model_args = argparse.Namespace(**{**vars(args), "average": 1, "protocol": "causal"})
    models = {m: METHODS[m](model_args) for m in dict.fromkeys(methods)}
    protocols = list(EVAL_PROTOCOLS) if args.protocol == "both" else [args.protocol]
    ev = evaluate(
        series,
        models,
        horizon=args.horizon,
        fit_fraction=args.fit_fraction,
        n_origins=args.origins,
        protocols=protocols,
        n_boot=args.bootstrap,
    )
    if args.plot:
        wavelet = next(
            (m for (name, proto), m in ev.models.items() if m.kind == "wavelet-ar"), None
        )
        with atomic_dir(args.plot, force=args.force, inputs=[args.input]) as tmp:
            plot_evaluation(ev, series.values, tmp, title=series.source, wavelet_model=wavelet)
    if args.json:
        out = ev.to_dict()
        out.update({"source": series.source, "average": series.average, "fs_hz": series.fs})
        print_json(out)
    else:
        print(
            f"{series.source}: {series.values.size} steps of {1 / series.fs:g} s "
            f"(average {series.average}), rad/s"
        )
        print(ev.table())
        if args.plot:
            print(f"figures in {args.plot}")
    return 0
