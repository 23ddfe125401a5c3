"""Corrected copy of a telemetry log (.tlog), re-encoded with pymavlink's own encoder.

A tlog is ``[8-byte big-endian timestamp][MAVLink packet]`` records. The
walk below frames packets with the reader's framer (:func:`._tlog._frame`)
and keeps every packet whose checksum is valid (MAVLink 1 ``0xFE`` or 2
``0xFD``, CRC with the message's CRC_EXTRA), in file order, as pymavlink's
parser does; bytes that are not part of a valid packet are copied as they
are. A packet carrying a corrected gyro (``RAW_IMU``, ``SCALED_IMU*``,
``HIGHRES_IMU``) is decoded with pymavlink, its gyro fields replaced, and
packed again with pymavlink (``MAVLink_message.pack`` with the original
system, component and sequence numbers; MAVLink 2 trailing zeros truncated
and the CRC recomputed as a sender does). Everything else is copied byte for
byte. Not re-encoded, with a note: signed MAVLink 2 packets (the signature
cannot be recomputed) and, as a whole, a log whose valid packets of a gyro
message type do not match the reader's count one to one.

The walk (:func:`plan_tlog_rewrite`) and the writing (:func:`write_tlog_rewrite`) are
separate, so the values stored are known before anything is written.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .._output import atomic_path
from ._tlog import _frame

__all__ = ["TlogRewrite", "plan_tlog_rewrite", "write_tlog_rewrite"]


@dataclass(frozen=True)
class TlogRewrite:
    """What the corrected copy of a tlog replaces, found by one walk over the packets.

    Attributes
    ----------
    splices : tuple of (int, int, bytes)
        ``(start, stop, packet)``: the bytes ``start:stop`` of the input are replaced
        by ``packet``, in file order.
    stored : list of ndarray
        Per entry of the columns asked for, one value per row: the value as stored in
        the copy (the field's type), NaN where the packet was left as logged (signed) or
        the row was not found.
    note : str or None
        Why (part of) the copy is not re-encoded.
    complete : bool
        False when no copy can be written at all (``note`` says why).
    """

    splices: tuple
    stored: list
    note: str | None
    complete: bool


def _stored_value(msg, field: str, value: float) -> int | float:
    """``value`` in the field's wire type: integers rounded and clipped, else float32."""
    ftype = msg.fieldtypes[msg.fieldnames.index(field)]
    if ftype.startswith(("int", "uint")):
        limits = np.iinfo(np.dtype(ftype.replace("_t", "")))
        return int(min(max(round(value), limits.min), limits.max))
    return float(np.float32(value))


def _re_encoded(msg, fields: dict, v2: bool) -> bytes:
    """``msg`` with ``fields`` set, packed again as its sender would (same ids and sequence)."""
    for f, v in fields.items():
        setattr(msg, f, v)
    enc = mavlink.MAVLink(None, srcSystem=msg.get_srcSystem(), srcComponent=msg.get_srcComponent())
    enc.seq = msg.get_seq()
    return bytes(msg.pack(enc, force_mavlink1=not v2))


def _walk(data: bytes, new_values: dict):
    """(splices, {(type, packet index): {field: stored}}, packets per type, signed count)."""
    frame_bytes = np.frombuffer(data, dtype=np.uint8)
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    counts: dict = {}
    stored: dict = {}
    splices: list = []
    signed = 0
    p, n = 0, len(data)
    while p + 8 < n:
        total, hlen, _, _, flags = _frame(frame_bytes, p)
        if total == 0:
            p += 1
            continue
        q = p + 8
        packet = data[q : p + total]
        try:
            msg = mav.decode(bytearray(packet))
        except Exception:  # bad CRC or unknown message: not a packet, move on one byte
            p += 1
            continue
        mtype = msg.get_type()
        k = counts.get(mtype, 0)
        counts[mtype] = k + 1
        fields = new_values.get(mtype, {}).get(k)
        if fields is not None:
            v2 = hlen == 10
            if v2 and flags & 0x01:
                signed += 1
            else:
                values = {f: _stored_value(msg, f, v) for f, v in fields.items()}
                stored[(mtype, k)] = values
                splices.append((q, p + total, _re_encoded(msg, values, v2)))
        p += total
    return splices, stored, counts, signed


def plan_tlog_rewrite(path: str, log, columns: list) -> TlogRewrite:
    """Walk the tlog ``path`` and find what its corrected copy replaces.

    Parameters
    ----------
    path : str
        The tlog (read, never modified).
    log : LogData
        What :func:`driftkf.logio.read_log` read from it (its packet counts are checked).
    columns : list of ((message type, field), rows, values)
        Per channel: the packet indices among that type and the new values there
        (logged units).

    Returns
    -------
    TlogRewrite
    """
    new_values: dict = {}
    for (mtype, field), rows, values in columns:
        per = new_values.setdefault(mtype, {})
        for row, v in zip(np.asarray(rows).tolist(), np.asarray(values).tolist(), strict=True):
            per.setdefault(row, {})[field] = v
    if not new_values:
        return TlogRewrite(
            (), [], "tlog: no observable gyro channel, no corrected copy written", False
        )
    with open(path, "rb") as fh:
        data = fh.read()
    splices, stored, counts, signed = _walk(data, new_values)
    # The walk must have seen exactly the packets the reader used, else rows would not match.
    for mtype in new_values:
        have = len(log.tlog_messages(mtype))
        if counts.get(mtype, 0) != have:
            return TlogRewrite(
                (),
                [],
                f"tlog: no corrected copy written: the packet walk found {counts.get(mtype, 0)} "
                f"valid {mtype} packets where the reader has {have}, so the rows would not "
                f"match one to one",
                False,
            )
    by_column = [
        np.array(
            [stored.get((mtype, int(r)), {}).get(field, np.nan) for r in np.asarray(rows).tolist()]
        )
        for (mtype, field), rows, _ in columns
    ]
    note = None
    if signed:
        note = (
            f"tlog: {signed} signed MAVLink 2 packets with gyro data left as they were "
            f"(their signature cannot be recomputed); their drift is reported as 0"
        )
    return TlogRewrite(tuple(splices), by_column, note, True)


def write_tlog_rewrite(path: str, rewrite: TlogRewrite, dst: str | os.PathLike) -> None:
    """Write the copy of tlog ``path`` with ``rewrite``'s packets replaced to ``dst``
    (atomically)."""
    with open(path, "rb") as fh:
        data = fh.read()
    with atomic_path(dst) as tmp, open(tmp, "wb") as fh:
        last = 0
        for start, stop, packet in rewrite.splices:
            fh.write(data[last:start])
            fh.write(packet)
            last = stop
        fh.write(data[last:])
