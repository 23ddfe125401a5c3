"""Corrected copy of a telemetry log (.tlog), re-encoded with pymavlink's own encoder.

A tlog is ``[8-byte big-endian timestamp][MAVLink packet]`` records. The
walk below finds every packet whose checksum is valid (MAVLink 1 ``0xFE`` or
2 ``0xFD``, CRC with the message's CRC_EXTRA), in file order, as pymavlink's
parser does; bytes that are not part of a valid packet are copied as they
are. A packet carrying a corrected gyro (``RAW_IMU``, ``SCALED_IMU*``,
``HIGHRES_IMU``) is decoded with pymavlink, its gyro fields replaced, and
packed again with pymavlink (``MAVLink_message.pack`` with the original
system, component and sequence numbers; MAVLink 2 trailing zeros truncated
and the CRC recomputed as a sender does). Everything else is copied byte for
byte. Not re-encoded, with a note: signed MAVLink 2 packets (the signature
cannot be recomputed) and, as a whole, a log whose valid packets of a gyro
message type do not match the reader's count one to one.
"""

from __future__ import annotations

import numpy as np

from .._output import atomic_path

__all__ = ["rewrite_tlog_gyro"]

_GYRO_FIELDS = {"x": "xgyro", "y": "ygyro", "z": "zgyro"}


def _packet_length(data, p):
    """(length of the MAVLink packet at p, header length, is_v2) or None."""
    magic = data[p]
    if magic == 0xFE and p + 6 <= len(data):
        return 6 + data[p + 1] + 2, 6, False
    if magic == 0xFD and p + 10 <= len(data):
        n = 10 + data[p + 1] + 2
        if data[p + 2] & 0x01:
            n += 13
        return n, 10, True
    return None


def _new_field_values(result):
    """msg type -> {packet index among that type: {field: stored int/float}}, and the
    channels to update afterwards."""
    out = {}
    for c in result.channels:
        if not c.observable or c.rows is None:
            continue
        msg, field = c.source
        scale = _scale(result, c)
        per = out.setdefault(msg, {})
        new = c.corrected / scale
        for row, v in zip(np.asarray(c.rows).tolist(), new.tolist(), strict=True):
            per.setdefault(row, {})[field] = v
    return out


def _scale(result, c):
    ch = result.log.data.channels.get(c.name)
    return float(getattr(ch, "scale", 1.0) or 1.0)


def rewrite_tlog_gyro(result, dst):
    """Write the corrected tlog to ``dst``; returns a note (str) or None when all went in."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    new_values = _new_field_values(result)
    if not new_values:
        return "tlog: no observable gyro channel, no corrected copy written"
    with open(result.input, "rb") as fh:
        data = fh.read()
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    counts = {}
    stored = {}  # (msg type, packet index) -> {field: stored value}
    pieces = []
    last = 0
    signed = 0
    p = 0
    n = len(data)
    while p + 8 < n:
        q = p + 8
        info = _packet_length(data, q)
        if info is None or q + info[0] > n:
            p += 1
            continue
        length, header, v2 = info
        packet = data[q : q + length]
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
            if v2 and packet[2] & 0x01:
                signed += 1
            else:
                for f, v in fields.items():
                    ftype = msg.fieldtypes[msg.fieldnames.index(f)]
                    if ftype.startswith(("int", "uint")):
                        info_ = np.iinfo(np.dtype(ftype.replace("_t", "")))
                        v = int(min(max(round(v), info_.min), info_.max))
                    else:
                        v = float(np.float32(v))
                    setattr(msg, f, v)
                    stored.setdefault((mtype, k), {})[f] = v
                enc = mavlink.MAVLink(
                    None, srcSystem=msg.get_srcSystem(), srcComponent=msg.get_srcComponent()
                )
                enc.seq = msg.get_seq()
                new_packet = bytes(msg.pack(enc, force_mavlink1=not v2))
                pieces.append(data[last:q])
                pieces.append(new_packet)
                last = q + length
        p = q + length
    pieces.append(data[last:])
    # The walk must have seen exactly the packets the reader used, else rows would not match.
    for mtype in new_values:
        have = len(result.log.data.tlog_messages(mtype))
        if counts.get(mtype, 0) != have:
            return (
                f"tlog: no corrected copy written: the packet walk found {counts.get(mtype, 0)} "
                f"valid {mtype} packets where the reader has {have}, so the rows would not "
                f"match one to one"
            )
    with atomic_path(dst) as tmp, open(tmp, "wb") as fh:
        for piece in pieces:
            fh.write(piece)
    # The drift reported is the one applied: raw - stored (rounded to the field's type).
    for c in result.channels:
        if not c.observable or c.rows is None:
            continue
        msg, field = c.source
        scale = _scale(result, c)
        vals = np.array(
            [stored.get((msg, int(r)), {}).get(field, np.nan) for r in np.asarray(c.rows).tolist()]
        )
        ok = np.isfinite(vals)
        drift = np.zeros_like(c.raw)
        drift[ok] = c.raw[ok] - vals[ok] * scale
        c.drift = drift
    if signed:
        return (
            f"tlog: {signed} signed MAVLink 2 packets with gyro data left as they were "
            f"(their signature cannot be recomputed); their drift is reported as 0"
        )
    return None
