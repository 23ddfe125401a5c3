"""What a plain pymavlink loop yields for a log: the independent reference of the logio tests.

Computed once per log per session (``reference(path)`` is cached). DataFlash goes through
``mavutil.mavlink_connection(path, zero_time_base=True)`` and ``recv_match()`` over every
message; tlogs through ``mavutil.mavlink_connection(path)`` and ``recv_msg()``, skipping (and
counting) pymavlink's BAD_DATA (bad checksum or framing) messages.
"""

import functools
import math
from collections import defaultdict

import numpy as np

DEG = math.pi / 180.0
TLOG_IMUS = {
    "RAW_IMU": 1e-3,
    "SCALED_IMU": 1e-3,
    "SCALED_IMU2": 1e-3,
    "SCALED_IMU3": 1e-3,
    "HIGHRES_IMU": 1.0,
}


@functools.cache
def reference(path):
    path = str(path)
    if path.lower().endswith(".tlog"):
        return _tlog_reference(path)
    return _dataflash_reference(path)


def _dataflash_reference(path):
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(path, zero_time_base=True)
    msgs = defaultdict(list)
    k = 0
    while True:
        m = conn.recv_match()
        if m is None:
            break
        m._order = k  # file order (a private attribute; DFMessage keeps it)
        k += 1
        msgs[m.get_type()].append(m)
    formats = {f.name: f for f in conn.formats.values()}
    columns = {
        name: {c: [getattr(m, c) for m in ms] for c in formats[name].columns}
        for name, ms in msgs.items()
    }
    channels = {}  # name -> (raw times in s on the log clock, values)

    def time_of(name, col=None):
        cols = formats[name].columns
        if col is not None:
            return np.array(columns[name][col], float) * 1e-6
        if cols[0] == "TimeUS":
            return np.array(columns[name]["TimeUS"], float) * 1e-6
        return np.array(columns[name]["TimeMS"], float) * 1e-3

    def add_imu(name, fields, time_col=None):
        if name not in msgs or not set(fields) <= set(formats[name].columns):
            return
        f = formats[name]
        inst = f.instance_field or (f.columns[1] if f.columns[1] in ("I", "C") else None)
        t = time_of(name, time_col)
        keys = [str(v) for v in columns[name][inst]] if inst else [None] * len(t)
        for key in dict.fromkeys(keys):
            sel = np.array([k == key for k in keys])
            label = name if key is None else f"{name}[{key}]"
            for c in fields:
                channels[f"{label}.{c}"] = (t[sel], np.array(columns[name][c], float)[sel])

    for name in ("IMU", "IMU2", "IMU3"):
        add_imu(name, ("GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ"))
        if name in msgs and "T" in formats[name].columns:
            add_imu(name, ("T",))
    add_imu("GYR", ("GyrX", "GyrY", "GyrZ"), "SampleUS")
    _isb_reference(msgs, channels)
    return {
        "kind": "dataflash",
        "msgs": msgs,
        "columns": columns,
        "formats": formats,
        "channels": channels,
        "params": dict(conn.params),
    }


def _isb_reference(msgs, channels):
    """Batch bursts: sample k of data message seqno is at SampleUS + (32 seqno + k)/rate."""
    headers = {}
    out = defaultdict(lambda: ([], []))
    ordered = _file_order(msgs)
    for m in ordered:
        if m.get_type() == "ISBH":
            headers[m.N] = m
            continue
        h = headers.get(m.N)
        if h is None:
            continue
        kind = {1: ("GyrX", "GyrY", "GyrZ"), 0: ("AccX", "AccY", "AccZ")}.get(h.type)
        if kind is None:
            continue
        for axis, col in zip("xyz", kind, strict=True):
            data = getattr(m, axis)
            t, v = out[f"ISBD[{h.instance}].{col}"]
            t.extend(
                h.SampleUS * 1e-6 + (m.seqno * len(data) + k) / h.smp_rate for k in range(len(data))
            )
            v.extend(x / h.mul for x in data)
    for name, (t, v) in out.items():
        channels[name] = (np.array(t), np.array(v))


def _file_order(msgs):
    seq = [m for m in msgs.get("ISBH", []) + msgs.get("ISBD", [])]
    return sorted(seq, key=lambda m: m._order)


def _tlog_reference(path):
    import os

    from pymavlink import mavutil

    # pymavlink picks its MAVLink 1 or 2 module from the first byte of the *first* stream it
    # opened in the process (it then sets MAVLINK20 for good); fix it to MAVLink 2 so the
    # reference does not depend on test order
    os.environ["MAVLINK20"] = "1"
    mavutil.set_dialect(mavutil.current_dialect)
    conn = mavutil.mavlink_connection(path)
    wanted = list(TLOG_IMUS) + ["ATTITUDE", "AHRS"]
    msgs = defaultdict(list)
    params = {}
    counts = {}
    first = None
    bad = 0
    while True:
        # recv_msg, not recv_match: recv_match drops BAD_DATA whose source system is unknown
        m = conn.recv_msg()
        if m is None:
            break
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
        if m.get_type() == "BAD_DATA":
            bad += 1
            continue
        if first is None:
            first = m._timestamp
        if m.get_type() == "PARAM_VALUE":
            params[str(m.param_id)] = float(m.param_value)
        if m.get_type() in wanted:
            msgs[m.get_type()].append(m)
    channels = {}
    for name, scale in TLOG_IMUS.items():
        ms = msgs.get(name, [])
        if not ms:
            continue
        t = np.array([m._timestamp for m in ms])
        ids = [getattr(m, "id", 0) for m in ms]
        for i in dict.fromkeys(ids):
            sel = np.array([x == i for x in ids])
            label = name if len(set(ids)) == 1 else f"{name}[{i}]"
            for c in ("xgyro", "ygyro", "zgyro"):
                channels[f"{label}.{c}"] = (
                    t[sel],
                    np.array([getattr(m, c) for m in ms])[sel] * scale,
                )
            for c in ("xacc", "yacc", "zacc"):
                g = 9.80665e-3 if scale == 1e-3 else 1.0
                channels[f"{label}.{c}"] = (t[sel], np.array([getattr(m, c) for m in ms])[sel] * g)
    return {
        "kind": "tlog",
        "msgs": msgs,
        "channels": channels,
        "first_time": first,
        "params": params,
        "bad": bad,
        "counts": counts,
    }


def _text_field(v, precision):
    """A field as a text log writes it: a float with ``precision``, an array field
    (``a``: pymavlink gives an ``array.array``) as Mission Planner writes it,
    ``[v1 v2 ... v32]``."""
    import array

    if isinstance(v, array.array):
        return "[" + " ".join(str(x) for x in v) + "]"
    if isinstance(v, float) and precision != "repr":
        return precision % v
    return str(v)


def dump_text(src, dst, precision="repr"):
    """Dump a binary DataFlash log as a text log (``NAME, v1, v2, ...`` lines, the format
    pymavlink's ``DFReader_text`` parses) with every message pymavlink's ``DFReader_binary``
    returns, FMT messages included (array fields as Mission Planner writes them, see
    _text_field). ``precision``: ``"repr"`` (round-trip) or a %-format
    for floats such as ``"%.7g"``. ``src`` is a path or the log's bytes."""
    import os
    import tempfile

    from pymavlink import DFReader

    tmp = None
    if isinstance(src, (bytes, bytearray)):
        fd, tmp = tempfile.mkstemp(suffix=".bin")
        with os.fdopen(fd, "wb") as fh:
            fh.write(src)
        src = tmp
    try:
        r = DFReader.DFReader_binary(str(src), zero_time_base=True)
        lines = []
        while True:
            m = r.recv_msg()
            if m is None:
                break
            fields = [_text_field(v, precision) for v in (getattr(m, c) for c in m.fmt.columns)]
            lines.append(", ".join([m.get_type()] + fields))
    finally:
        if tmp is not None:
            os.unlink(tmp)
    dst.write_text("\n".join(lines) + "\n")
    return dst
