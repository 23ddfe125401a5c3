"""``driftkf inspect LOG``: the channels, references and still segments of a MAVLink log."""

from __future__ import annotations

import math
import sys

from ..correction._log_input import union_segments
from ..logio import detect_still_segments, read_log
from ._common import print_json

NAME = "inspect"
HELP = (
    "list the gyro/accel channels, references and still segments of a DataFlash, tlog or ULog log"
)


def add_arguments(parser):
    parser.add_argument(
        "log", metavar="LOG", help="DataFlash .bin/.log, telemetry .tlog or PX4 .ulg"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _num(x):
    return None if x is None or not math.isfinite(x) else float(x)


def _still(log):
    """Still intervals of the log: the union over its IMUs (each IMU's detector finds its own,
    so they overlap), sorted and disjoint."""
    try:
        return union_segments(detect_still_segments(log))
    except Exception:  # every gyro dead: no still segment, the table says why
        return []


def _s(x):
    """Seconds to one decimal, never "-0.0"."""
    return f"{round(x, 1) + 0.0:.1f}"


def _channel_row(c):
    return {
        "name": c.name,
        "count": len(c),
        "rate_hz": _num(c.rate_hz),
        "t0": _num(c.t0),
        "t1": _num(c.t1),
        "units": c.units,
        "dead": c.dead,
        "gaps": len(c.gaps),
        "duplicates": c.duplicates,
        "backwards": c.backwards,
        "quantisation": _num(c.quantisation),
    }


def run(args):
    log = read_log(args.log)
    still = _still(log)
    if args.json:
        print_json(
            {
                "path": log.path,
                "format": log.format,
                "channels": [_channel_row(c) for c in log.channels.values()],
                "references": [_channel_row(c) for c in log.references.values()],
                "still_segments": [[a, b] for a, b in still],
                # always a list (empty: never armed, or not logged); armed_logged tells which
                "armed": [[a, b] for a, b in (log.armed or [])],
                "armed_logged": log.armed is not None,
                "gyro_offsets": {str(k): list(v) for k, v in log.gyro_offsets.items()},
                "warnings": log.warnings,
            }
        )
        # stdout is the JSON alone; a reader of the terminal sees the warnings here
        for w in log.warnings:
            print(f"driftkf inspect: warning: {w}", file=sys.stderr)
        return 0
    print(f"{log.path}: {log.format}, {log.duration:.1f} s, {len(log.imus)} IMU stream(s)")
    w = max(
        [22] + [len(c.name) for c in list(log.channels.values()) + list(log.references.values())]
    )
    head = (
        f"{'channel':<{w}} {'count':>8} {'rate Hz':>9} {'t0 s':>9} {'dur s':>8} {'units':<6} flags"
    )
    for title, chans in (
        ("channels", log.channels.values()),
        ("references", log.references.values()),
    ):
        print(f"\n{title}:")
        print(head)
        for c in chans:
            flags = [
                f
                for f, on in (
                    ("dead", c.dead),
                    (f"gaps={len(c.gaps)}", c.gaps),
                    (f"dup={c.duplicates}", c.duplicates),
                    (f"back={c.backwards}", c.backwards),
                )
                if on
            ]
            print(
                f"{c.name:<{w}} {len(c):>8} {c.rate_hz:>9.3f} {c.t0:>9.2f} {c.duration:>8.2f} "
                f"{c.units:<6} {' '.join(flags) or '-'}"
            )
    print("\nstill segments (s): " + (", ".join(f"{_s(a)}-{_s(b)}" for a, b in still) or "none"))
    if log.armed is not None:
        print("armed (s): " + (", ".join(f"{_s(a)}-{_s(b)}" for a, b in log.armed) or "never"))
    for k, v in log.gyro_offsets.items():
        print(f"gyro {k} calibration offsets (rad/s): {v[0]:.6g} {v[1]:.6g} {v[2]:.6g}")
    for w in log.warnings:
        print(f"warning: {w}")
    return 0
