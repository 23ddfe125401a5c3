"""``driftkf export-channels LOG -o OUT``: every channel as a long table (CSV or Parquet)."""

from __future__ import annotations

import io
import os

import numpy as np

from .._errors import InputError
from .._output import atomic_path, atomic_write_text
from ..logio import read_log

NAME = "export-channels"
HELP = "write the channels of a log as a table: channel,time_s,value,units (CSV; .parquet too)"


def add_arguments(parser):
    parser.add_argument("log", metavar="LOG", help="DataFlash .bin/.log or telemetry .tlog")
    parser.add_argument("-o", "--output", required=True,
                        help="output .csv, or .parquet (needs pyarrow)")
    parser.add_argument("--references", action="store_true",
                        help="also export attitude and gyro-bias reference channels")
    parser.add_argument("--force", action="store_true", help="overwrite an existing output")


def _channels(log, references):
    chans = list(log.channels.values())
    if references:
        chans += list(log.references.values())
    return chans


def run(args):
    log = read_log(args.log)
    chans = _channels(log, args.references)
    out = args.output
    if out.lower().endswith(".parquet"):
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise InputError("writing .parquet needs pyarrow (pip install pyarrow); "
                             "use a .csv output") from None
        table = pa.table({
            "channel": pa.array(np.concatenate([[c.name] * len(c) for c in chans]).tolist()
                                if chans else [], pa.string()),
            "time_s": np.concatenate([c.times for c in chans]) if chans else np.empty(0),
            "value": np.concatenate([c.values for c in chans]) if chans else np.empty(0),
            "units": pa.array([c.units for c in chans for _ in range(len(c))], pa.string()),
        })
        with atomic_path(out, force=args.force) as tmp:
            pq.write_table(table, tmp)
    else:
        buf = io.StringIO()
        buf.write("channel,time_s,value,units\n")
        for c in chans:
            # repr of a Python float round-trips exactly
            buf.writelines(f"{c.name},{t!r},{v!r},{c.units}\n"
                           for t, v in zip(c.times.tolist(), c.values.tolist()))
        atomic_write_text(out, buf.getvalue(), force=args.force)
    n = sum(len(c) for c in chans)
    print(f"wrote {n} samples of {len(chans)} channels to {os.fspath(out)}")
    return 0
