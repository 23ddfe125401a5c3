"""MAVLink telemetry logs (.tlog): ``[8-byte big-endian usec timestamp][MAVLink packet]...``.

The file is memory-mapped and framed once by a small numba loop: MAVLink 1 (``0xFE``) and 2
(``0xFD``, signed or not) packets, each checked with its X.25 checksum seeded with the message's
CRC_EXTRA, both taken from pymavlink's current dialect (the one ``mavutil.mavlink_connection``
uses). Only the message types driftkf uses are then decoded, each at once into a structured
array built from pymavlink's own wire layout (``unpacker.format``, ``ordered_fieldnames``), with
MAVLink 2's truncated payloads zero-filled as pymavlink does.

On a clean file this yields exactly pymavlink's messages and receive times. A packet whose
checksum fails is skipped whole, as pymavlink does (its BAD_DATA), and counted, when it looks
like a damaged packet: its timestamp is plausible (within 3 days of the last good one,
pymavlink's own rule) and a packet frames right after it; otherwise (garbage that happens to
contain a start byte) the scan moves on one byte. Bytes that do not frame as a packet are
skipped one at a time; after such bytes a packet is trusted only if its timestamp is plausible
and its checksum good (or, for a message type unknown to the dialect, the next packet frames).

References
----------
.. [1] MAVLink serialization and CRC_EXTRA: https://mavlink.io/en/guide/serialization.html
.. [2] MAVLink common message set: RAW_IMU, SCALED_IMU*, HIGHRES_IMU, ATTITUDE, HEARTBEAT,
   PARAM_VALUE; ArduPilot dialect: AHRS.
"""

from __future__ import annotations

import functools
import importlib
import os
import re
import struct

import numba
import numpy as np

from .._errors import LogError
from ._dataflash import _map_file

__all__ = ["TlogData", "read_tlog", "read_tlog_data", "looks_like_tlog", "TLOG_FIELDS"]

#: message type -> fields kept (in this order) from each packet
TLOG_FIELDS = {
    "RAW_IMU": (
        "time_usec",
        "xacc",
        "yacc",
        "zacc",
        "xgyro",
        "ygyro",
        "zgyro",
        "id",
        "temperature",
    ),
    "SCALED_IMU": (
        "time_boot_ms",
        "xacc",
        "yacc",
        "zacc",
        "xgyro",
        "ygyro",
        "zgyro",
        "temperature",
    ),
    "SCALED_IMU2": (
        "time_boot_ms",
        "xacc",
        "yacc",
        "zacc",
        "xgyro",
        "ygyro",
        "zgyro",
        "temperature",
    ),
    "SCALED_IMU3": (
        "time_boot_ms",
        "xacc",
        "yacc",
        "zacc",
        "xgyro",
        "ygyro",
        "zgyro",
        "temperature",
    ),
    "HIGHRES_IMU": (
        "time_usec",
        "xacc",
        "yacc",
        "zacc",
        "xgyro",
        "ygyro",
        "zgyro",
        "temperature",
        "id",
    ),
    "ATTITUDE": ("time_boot_ms", "roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed"),
    "AHRS": ("omegaIx", "omegaIy", "omegaIz"),
    "HEARTBEAT": ("type", "autopilot", "base_mode", "custom_mode", "system_status"),
}

# A plausible tlog timestamp: 2000-01-01 .. 2100-01-01 in microseconds since the Unix epoch.
_TS_MIN, _TS_MAX = 946684800 * 10**6, 4102444800 * 10**6
_THREE_DAYS_US = 3 * 24 * 3600 * 10**6

# packet status
_OK, _BAD_CRC, _UNKNOWN, _BAD_FLAGS = 0, 1, 2, 3


class TlogData:
    """The messages of a tlog that driftkf uses.

    Attributes
    ----------
    path : str
    arrays : dict
        Message type -> structured array with ``_t`` (receive time, Unix seconds, from the
        8-byte tlog header), ``_sysid``, ``_compid`` and the fields in :data:`TLOG_FIELDS`
        (float64; a field the dialect lacks is 0).
    params : dict
        PARAM_VALUE name -> last value.
    counts : dict
        Message type -> packets with a good checksum (``UNKNOWN_<id>`` for ids the dialect
        lacks, as pymavlink names them).
    bad_packets : int
        Framed packets rejected: bad checksum or unknown incompatibility flags (pymavlink's
        BAD_DATA for those).
    skipped_bytes : int
        Bytes outside any framed packet (garbage, truncated tail).
    first_time : float or None
        Receive time (Unix seconds) of the first good packet.
    """

    def __init__(self, path, arrays, params, counts, bad_packets, skipped_bytes, first_time):
        self.path = path
        self.arrays = arrays
        self.params = params
        self.counts = counts
        self.bad_packets = bad_packets
        self.skipped_bytes = skipped_bytes
        self.first_time = first_time


def looks_like_tlog(head):
    """True when a file starts like a tlog: a plausible timestamp, then a MAVLink start byte."""
    head = bytes(head)
    for start in range(0, min(len(head) - 9, 512)):
        if head[start + 8] in (0xFE, 0xFD):
            (ts,) = struct.unpack(">Q", head[start : start + 8])
            if _TS_MIN <= ts <= _TS_MAX:
                return True
    return False


# -------------------------------------------------------------------------------------- framing


@numba.njit(cache=True, nogil=True)
def _x25(data, lo, hi, extra):
    """X.25 (MCRF4XX) checksum of data[lo:hi] followed by the CRC_EXTRA byte."""
    crc = 0xFFFF
    for i in range(lo, hi + 1):
        b = data[i] if i < hi else extra
        tmp = (b ^ (crc & 0xFF)) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


@numba.njit(cache=True, nogil=True)
def _timestamp(data, pos):
    ts = np.uint64(0)
    for k in range(8):
        ts = (ts << np.uint64(8)) | np.uint64(data[pos + k])
    return ts


@numba.njit(cache=True, nogil=True)
def _frame(data, pos):
    """(total length incl. timestamp, header length, payload length, msgid, flags) of the
    packet whose timestamp starts at ``pos``; total 0 when it does not frame."""
    n = data.shape[0]
    if pos + 9 > n:
        return 0, 0, 0, 0, 0
    magic = data[pos + 8]
    if magic == 0xFE:
        if pos + 14 > n:
            return 0, 0, 0, 0, 0
        plen = np.int64(data[pos + 9])
        total = 8 + 6 + plen + 2
        if pos + total > n:
            return 0, 0, 0, 0, 0
        return total, 6, plen, np.int64(data[pos + 13]), 0
    if magic == 0xFD:
        if pos + 18 > n:
            return 0, 0, 0, 0, 0
        plen = np.int64(data[pos + 9])
        flags = np.int64(data[pos + 10])
        total = 8 + 10 + plen + 2 + (13 if (flags & 1) else 0)
        if pos + total > n:
            return 0, 0, 0, 0, 0
        msgid = (
            np.int64(data[pos + 15])
            | (np.int64(data[pos + 16]) << 8)
            | (np.int64(data[pos + 17]) << 16)
        )
        return total, 10, plen, msgid, flags
    return 0, 0, 0, 0, 0


@numba.njit(cache=True, nogil=True)
def _check(data, pos, hlen, plen, msgid, flags, crc_ids, crc_vals):
    """Status of a framed packet: _OK, _BAD_CRC, _UNKNOWN (type not in the dialect) or
    _BAD_FLAGS (MAVLink 2 incompatibility flags other than 'signed')."""
    if data[pos + 8] == 0xFD and (flags & ~1) != 0:
        return 3
    k = np.searchsorted(crc_ids, msgid)
    if k >= crc_ids.shape[0] or crc_ids[k] != msgid:
        return 2
    start = pos + 9  # checksum covers header after the magic, and payload
    end = pos + 8 + hlen + plen
    crc = _x25(data, start, end, crc_vals[k])
    got = np.int64(data[end]) | (np.int64(data[end + 1]) << 8)
    return 0 if crc == got else 1


@numba.njit(cache=True, nogil=True)
def _scan(data, crc_ids, crc_vals):
    """Walk the tlog. Returns per packet (timestamp position, msgid, status, header length,
    payload length) and the number of skipped bytes."""
    n = data.shape[0]
    cap = n // 16 + 1  # the smallest packet with its timestamp is 16 bytes
    pos_out = np.empty(cap, np.int64)
    id_out = np.empty(cap, np.int64)
    st_out = np.empty(cap, np.uint8)
    hl_out = np.empty(cap, np.uint8)
    pl_out = np.empty(cap, np.int64)
    count = 0
    skipped = 0
    resyncing = False
    last_ts = np.int64(-1)
    pos = 0
    while pos + 9 <= n:
        total, hlen, plen, msgid, flags = _frame(data, pos)
        good = total > 0
        status = 0
        if good:
            status = _check(data, pos, hlen, plen, msgid, flags, crc_ids, crc_vals)
            ts = np.int64(_timestamp(data, pos))
            if last_ts >= 0:
                plausible = abs(ts - last_ts) <= 259200000000  # 3 days, in us
            else:
                plausible = 946684800000000 <= ts <= 4102444800000000  # years 2000-2100
            if status == 1 or status == 3:
                # skipped whole (pymavlink's BAD_DATA) only when it looks like a damaged
                # packet: a plausible time and a packet framing right after it; otherwise
                # its first byte is garbage and the scan moves on by one byte
                nxt = pos + total
                follows = nxt >= n or _frame(data, nxt)[0] > 0
                if resyncing or not (plausible and follows):
                    good = False
            elif resyncing:
                if not plausible:
                    good = False
                elif status == 2:
                    nxt = pos + total
                    if nxt < n:
                        t2, _, _, _, _ = _frame(data, nxt)
                        good = t2 > 0
        if good:
            pos_out[count] = pos
            id_out[count] = msgid
            st_out[count] = status
            hl_out[count] = hlen
            pl_out[count] = plen
            count += 1
            if status == 0:
                # a good packet with a corrupt (e.g. zeroed) receive time must not become
                # the reference: every later packet would then look implausible
                ts = np.int64(_timestamp(data, pos))
                if 946684800000000 <= ts <= 4102444800000000:
                    last_ts = ts
            resyncing = False
            pos += total
            continue
        skipped += 1
        resyncing = True
        pos += 1
    skipped += n - pos
    return (
        pos_out[:count].copy(),
        id_out[:count].copy(),
        st_out[:count].copy(),
        hl_out[:count].copy(),
        pl_out[:count].copy(),
        skipped,
    )


@numba.njit(cache=True, nogil=True)
def _payloads(data, starts, lengths, size):
    """Payloads copied into rows of ``size`` bytes, zero-filled (MAVLink 2 truncates trailing
    zeros; pymavlink pads them back)."""
    out = np.zeros((starts.shape[0], size), np.uint8)
    for r in range(starts.shape[0]):
        m = min(lengths[r], size)
        for c in range(m):
            out[r, c] = data[starts[r] + c]
    return out


@numba.njit(cache=True, nogil=True)
def _timestamps(data, positions):
    out = np.empty(positions.shape[0], np.uint64)
    for r in range(positions.shape[0]):
        out[r] = _timestamp(data, positions[r])
    return out


# ------------------------------------------------------------------------------------ decoding

_STRUCT_TO_NUMPY = {
    "b": "i1",
    "B": "u1",
    "h": "<i2",
    "H": "<u2",
    "i": "<i4",
    "I": "<u4",
    "q": "<i8",
    "Q": "<u8",
    "f": "<f4",
    "d": "<f8",
    "c": "S1",
}


@functools.cache
def _wire_dtype(cls):
    """Packed numpy dtype of a pymavlink message class's payload, fields in wire order."""
    items = re.findall(r"(\d*)([a-zA-Z])", cls.unpacker.format.lstrip("<"))
    formats = []
    for count, code in items:
        if code == "s":
            formats.append(f"S{int(count or 1)}")
        elif count and int(count) > 1:
            formats.append((_STRUCT_TO_NUMPY[code], (int(count),)))
        else:
            formats.append(_STRUCT_TO_NUMPY[code])
    names = list(cls.ordered_fieldnames)
    if len(names) != len(formats):
        return None
    dt = np.dtype({"names": names, "formats": formats})
    return dt if dt.itemsize == cls.unpacker.size else None


def _dialect():
    """The MAVLink 2 module of pymavlink's current dialect (``MAVLINK_DIALECT``, default 'all').

    pymavlink itself parses with the MAVLink 1 module unless the first byte it reads is a
    MAVLink 2 start (or ``MAVLINK20`` is already set in the process): the result then depends
    on what was opened before. The MAVLink 2 module knows every message id and extension
    field, so it is used always.
    """
    from pymavlink import mavutil

    return importlib.import_module(f"pymavlink.dialects.v20.{mavutil.current_dialect}")


@functools.cache
def _crc_tables(mav):
    ids = np.array(sorted(mav.mavlink_map), dtype=np.int64)
    vals = np.array([mav.mavlink_map[i].crc_extra for i in ids], dtype=np.int64)
    return ids, vals


def _decode_type(data, mav, name, pos, hlen, plen):
    cls = mav.mavlink_map.get(getattr(mav, f"MAVLINK_MSG_ID_{name}", -1))
    if cls is None:
        return None
    dt = _wire_dtype(cls)
    if dt is None:  # pragma: no cover - every message of the dialect maps to a dtype
        return None
    rows = _payloads(data, pos + 8 + hlen, plen, dt.itemsize).view(dt).reshape(len(pos))
    return rows


def read_tlog(path, *, progress=None):
    """Read the driftkf message types of a tlog.

    Parameters
    ----------
    path : str or path-like
    progress : callable, optional
        Accepted for symmetry with slower readers; the scan is a single pass.

    Returns
    -------
    TlogData

    Raises
    ------
    LogError
        Not a single valid MAVLink packet in the file.
    """
    path = os.fspath(path)
    return read_tlog_data(_map_file(path), path, progress=progress)


def read_tlog_data(data, path="<bytes>", *, progress=None):
    """:func:`read_tlog` of bytes already in memory (a uint8 array); ``path`` names them."""
    data = np.frombuffer(data, np.uint8) if not isinstance(data, np.ndarray) else data
    if data.shape[0] == 0:
        raise LogError(f"{path}: empty file")
    mav = _dialect()
    crc_ids, crc_vals = _crc_tables(mav)
    pos, ids, status, hlen, plen, skipped = _scan(data, crc_ids, crc_vals)
    good = status == _OK
    bad = int(np.count_nonzero((status == _BAD_CRC) | (status == _BAD_FLAGS)))
    if not np.any(good):
        raise LogError(f"{path}: no valid MAVLink packet (not a tlog?)")
    counts = {}
    for mid, c in zip(*np.unique(ids[good], return_counts=True), strict=True):
        cls = mav.mavlink_map.get(int(mid))
        if cls is not None:
            counts[cls.msgname if hasattr(cls, "msgname") else cls.name] = int(c)
    unknown = status == _UNKNOWN
    for mid, c in zip(*np.unique(ids[unknown], return_counts=True), strict=True):
        counts[f"UNKNOWN_{int(mid)}"] = int(c)  # pymavlink's name for them
    # the first packet pymavlink would return that is not BAD_DATA (unknown types included),
    # with a receive time in the years 2000-2100 when one has it (a zeroed time is no origin)
    kept = pos[(status == _OK) | (status == _UNKNOWN)]
    stamps = _timestamps(data, kept[:4096])
    sane = np.flatnonzero((stamps >= _TS_MIN) & (stamps <= _TS_MAX))
    first = float(stamps[sane[0] if len(sane) else 0]) * 1.0e-6
    arrays = {}
    wanted = dict(TLOG_FIELDS)
    wanted["PARAM_VALUE"] = ()
    params = {}
    for name, fields in wanted.items():
        mid = getattr(mav, f"MAVLINK_MSG_ID_{name}", None)
        if mid is None:
            continue
        sel = good & (ids == mid)
        if not np.any(sel):
            continue
        rows = _decode_type(data, mav, name, pos[sel], hlen[sel].astype(np.int64), plen[sel])
        if rows is None:
            continue
        t = _timestamps(data, pos[sel]).astype(np.float64) * 1.0e-6
        if name == "PARAM_VALUE":
            for pid, val in zip(
                rows["param_id"].tolist(), rows["param_value"].tolist(), strict=True
            ):
                params[pid.split(b"\x00", 1)[0].decode("ascii", errors="replace")] = float(val)
            continue
        sys_comp = pos[sel] + 8 + np.where(hlen[sel] == 6, 3, 5)
        out = np.zeros(
            len(rows),
            dtype=[("_t", np.float64), ("_sysid", np.int64), ("_compid", np.int64)]
            + [(f, np.float64) for f in fields],
        )
        out["_t"] = t
        out["_sysid"] = data[sys_comp]
        out["_compid"] = data[sys_comp + 1]
        for f in fields:
            if f in rows.dtype.names:
                out[f] = rows[f]
        arrays[name] = out
    if progress is not None:
        progress(1.0)
    return TlogData(path, arrays, params, counts, bad, int(skipped), first)
