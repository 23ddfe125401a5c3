"""``driftkf export-channels LOG -o OUT``: every channel as a long table (CSV or Parquet)."""

from __future__ import annotations

import io

import numpy as np

from .._errors import InputError
from .._output import atomic_path, atomic_write_text, check_output
from ..logio import read_log

NAME = "export-channels"
HELP = "write the channels of a log as a table: channel,time_s,value,units (CSV; .parquet too)"


def add_arguments(parser):
    parser.add_argument(
        "log", metavar="LOG", help="DataFlash .bin/.log, telemetry .tlog or PX4 .ulg"
    )
    parser.add_argument(
        "-o", "--output", required=True, help="output .csv, or .parquet (needs pyarrow)"
    )
    parser.add_argument(
        "--references",
        action="store_true",
        help="also export attitude and gyro-bias reference channels",
    )
    parser.add_argument("--force", action="store_true", help="overwrite an existing output")


def _channels(log, references):
    chans = list(log.channels.values())
    if references:
        chans += list(log.references.values())
    return chans


def _labels(pa, labels, lengths):
    """String column with ``labels[i]`` repeated ``lengths[i]`` times, built without a
    Python object per row (an hour-long log has tens of millions of samples)."""
    codes = np.repeat(np.arange(len(labels), dtype=np.int32), lengths)
    dictionary = pa.array(list(labels), pa.string())
    return pa.DictionaryArray.from_arrays(pa.array(codes), dictionary).cast(pa.string())


def _write_parquet(out, chans, force, inputs):
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise InputError(
            "writing .parquet needs pyarrow (pip install pyarrow); use a .csv output"
        ) from None
    lengths = [len(c) for c in chans]
    table = pa.table(
        {
            "channel": _labels(pa, [c.name for c in chans], lengths),
            "time_s": pa.array(
                np.concatenate([c.times for c in chans] + [np.empty(0)]), pa.float64()
            ),
            "value": pa.array(
                np.concatenate([c.values for c in chans] + [np.empty(0)]), pa.float64()
            ),
            "units": _labels(pa, [c.units for c in chans], lengths),
        }
    )
    with atomic_path(out, force=force, inputs=inputs) as tmp:
        # a dictionary for the labels only: on the values it is dropped after costing CPU
        pq.write_table(table, tmp, use_dictionary=["channel", "units"])


def _write_csv(out, chans, force, inputs):
    buf = io.StringIO()
    buf.write("channel,time_s,value,units\n")
    for c in chans:
        # repr of a Python float round-trips exactly
        buf.writelines(
            f"{c.name},{t!r},{v!r},{c.units}\n"
            for t, v in zip(c.times.tolist(), c.values.tolist(), strict=True)
        )
    atomic_write_text(out, buf.getvalue(), force=force, inputs=inputs)


def run(args):
    # before decoding the log, which can take a while
    out = check_output(args.output, inputs=[args.log], force=args.force)
    log = read_log(args.log)
    chans = _channels(log, args.references)
    if out.lower().endswith(".parquet"):
        _write_parquet(out, chans, args.force, [args.log])
    else:
        _write_csv(out, chans, args.force, [args.log])
    n = sum(len(c) for c in chans)
    print(f"wrote {n} samples of {len(chans)} channels to {out}")
    return 0
