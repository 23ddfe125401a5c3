"""MAVLink telemetry logs (.tlog): ``[8-byte big-endian usec timestamp][MAVLink packet]...``.

Read with pymavlink's own parser (``mavutil.mavlink_connection``), keeping only the message
types driftkf uses, each as a small structured array, so that a long tlog does not become a
list of message objects. Packets with bad checksums come back from pymavlink as ``BAD_DATA``
and are counted, not used.

References
----------
.. [1] MAVLink common message set: RAW_IMU, SCALED_IMU*, HIGHRES_IMU, ATTITUDE, HEARTBEAT,
   PARAM_VALUE; ArduPilot dialect: AHRS.
"""

from __future__ import annotations

import os
import struct

import numpy as np

from .._errors import LogError

__all__ = ["TlogData", "read_tlog", "looks_like_tlog", "TLOG_FIELDS"]

#: message type -> fields kept (in this order) from each packet
TLOG_FIELDS = {
    "RAW_IMU": ("time_usec", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro", "id",
                "temperature"),
    "SCALED_IMU": ("time_boot_ms", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro",
                   "temperature"),
    "SCALED_IMU2": ("time_boot_ms", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro",
                    "temperature"),
    "SCALED_IMU3": ("time_boot_ms", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro",
                    "temperature"),
    "HIGHRES_IMU": ("time_usec", "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro",
                    "temperature", "id"),
    "ATTITUDE": ("time_boot_ms", "roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed"),
    "AHRS": ("omegaIx", "omegaIy", "omegaIz"),
    "HEARTBEAT": ("type", "autopilot", "base_mode", "custom_mode", "system_status"),
}

# A plausible tlog timestamp: 2000-01-01 .. 2100-01-01 in microseconds since the Unix epoch.
_TS_MIN, _TS_MAX = 946684800 * 10**6, 4102444800 * 10**6


class TlogData:
    """The messages of a tlog that driftkf uses.

    Attributes
    ----------
    path : str
    arrays : dict
        Message type -> structured array with ``_t`` (receive time, Unix seconds, from the
        8-byte tlog header) and the fields in :data:`TLOG_FIELDS` (missing fields are 0).
    params : dict
        PARAM_VALUE name -> last value.
    first_time : float
        Receive time (Unix seconds) of the first valid packet.
    counts : dict
        Message type -> packets read (all types, BAD_DATA included).
    bad_packets : int
        Packets pymavlink rejected (bad checksum, bad prefix: its BAD_DATA).
    """

    def __init__(self, path, arrays, params, counts, bad_packets, first_time):
        self.path = path
        self.first_time = first_time
        self.arrays = arrays
        self.params = params
        self.counts = counts
        self.bad_packets = bad_packets


def looks_like_tlog(head):
    """True when a file starts like a tlog: a plausible timestamp, then a MAVLink start byte."""
    head = bytes(head)
    for start in range(0, min(len(head) - 9, 512)):
        if head[start + 8] in (0xFE, 0xFD):
            (ts,) = struct.unpack(">Q", head[start:start + 8])
            if _TS_MIN <= ts <= _TS_MAX:
                return True
    return False


def _dtype_for(name):
    return np.dtype([("_t", np.float64)] + [(f, np.float64) for f in TLOG_FIELDS[name]])


def read_tlog(path, *, progress=None):
    """Read the driftkf message types of a tlog with pymavlink.

    Parameters
    ----------
    path : str or path-like
    progress : callable, optional
        Called with the fraction of the file read (0..1) now and then.

    Returns
    -------
    TlogData

    Raises
    ------
    LogError
        Not a single valid MAVLink packet in the file.
    """
    from pymavlink import mavutil

    path = os.fspath(path)
    size = os.path.getsize(path)
    if size == 0:
        raise LogError(f"{path}: empty file")
    try:
        # mavlogfile directly: the format was recognised by content, whatever the extension
        mavutil.set_dialect("ardupilotmega")
        conn = mavutil.mavlogfile(path, robust_parsing=True)
    except Exception as exc:  # pymavlink raises bare exceptions on unreadable files
        raise LogError(f"{path}: pymavlink cannot open it as a tlog: {exc}") from None
    rows = {name: [] for name in TLOG_FIELDS}
    params, counts = {}, {}
    bad = 0
    n = 0
    first_time = None
    try:
        while True:
            try:
                m = conn.recv_msg()
            except Exception:
                # pymavlink can raise on some corrupt packets; it has already consumed them
                bad += 1
                continue
            if m is None:
                break
            n += 1
            mtype = m.get_type()
            counts[mtype] = counts.get(mtype, 0) + 1
            if mtype == "BAD_DATA":
                bad += 1
                continue
            if first_time is None:
                first_time = float(m._timestamp)
            if mtype == "PARAM_VALUE":
                params[str(m.param_id)] = float(m.param_value)
                continue
            fields = TLOG_FIELDS.get(mtype)
            if fields is None:
                continue
            rows[mtype].append((float(m._timestamp),)
                               + tuple(float(getattr(m, f, 0) or 0) for f in fields))
            if progress is not None and (n & 0x3FFF) == 0:
                progress(min(1.0, conn.f.tell() / size))
    finally:
        try:
            conn.close()
        except Exception:
            pass
    if n - bad <= 0:
        raise LogError(f"{path}: no valid MAVLink packet (not a tlog?)")
    arrays = {name: np.array(r, dtype=_dtype_for(name)) for name, r in rows.items() if r}
    return TlogData(path, arrays, params, counts, bad, first_time)
