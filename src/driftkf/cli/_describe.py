"""``driftkf describe``: what a series file holds (length, rate, units, statistics)."""

import numpy as np

from ._common import add_series_arguments, print_json, series_from_args

NAME = "describe"
HELP = "describe one gyro series: samples, rate, duration, mean and spread in rad/s"


def add_arguments(parser):
    add_series_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args):
    s = series_from_args(args)
    info = {
        "source": s.source,
        "samples": int(s.values.size),
        "fs_hz": s.fs,
        "dt_s": s.dt,
        "duration_s": s.duration,
        "average": s.average,
        "units_in_file": s.meta.get("units_in_file"),
        "units": "rad/s",
        "mean": float(np.mean(s.values)),
        "std": float(np.std(s.values, ddof=1)),
        "min": float(np.min(s.values)),
        "max": float(np.max(s.values)),
    }
    if args.json:
        print_json(info)
    else:
        for k, v in info.items():
            print(f"{k:>14}: {v:.6g}" if isinstance(v, float) else f"{k:>14}: {v}")
    return 0
