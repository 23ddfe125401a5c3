"""Writing ArduPilot DataFlash ``.bin`` logs (FMT, UNIT, MULT, FMTU, PARM, IMU, ATT).

The layout is the one current ArduPilot (Copter 4.5/4.6) writes, so pymavlink
and every ArduPilot tool read it: each message is ``0xA3 0x95 <type>``
followed by its fields packed little-endian without padding, described by
an ``FMT`` message that comes first (the ``FMT`` of ``FMT`` itself leads).
``IMU`` carries an instance field ``I`` (marked ``#`` in its ``FMTU`` units),
so two IMUs share the message type as on real vehicles.

Records are built as numpy structured arrays and interleaved by time with
whole-record gathers, so a one-hour, 400 Hz, two-IMU log (about 155 MB) is written in
seconds without a Python loop per message.

References
----------
.. [1] ArduPilot, ``libraries/AP_Logger/LogStructure.h`` (message formats,
   format characters, units and multipliers).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .._errors import InputError
from .._output import atomic_path
from ._timestamps import median_step

if TYPE_CHECKING:
    from .._output import StrPath


__all__ = ["write_dataflash", "DATAFLASH_HEAD"]

#: The two bytes that start every DataFlash message.
DATAFLASH_HEAD = b"\xa3\x95"

# Format character -> numpy dtype (ArduPilot's LogStructure.h table).
_FORMAT_DTYPES = {
    "b": "<i1",
    "B": "<u1",
    "h": "<i2",
    "H": "<u2",
    "i": "<i4",
    "I": "<u4",
    "f": "<f4",
    "d": "<f8",
    "n": "S4",
    "N": "S16",
    "Z": "S64",
    "c": "<i2",
    "C": "<u2",
    "e": "<i4",
    "E": "<u4",
    "L": "<i4",
    "M": "<u1",
    "q": "<i8",
    "Q": "<u8",
}

# (type id, name, format, columns, unit ids, multiplier ids); ids as ArduPilot uses them.
_FMT = (128, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns", None, None)
_UNIT = (177, "UNIT", "QbZ", "TimeUS,Id,Label", None, None)
_FMTU = (178, "FMTU", "QBNN", "TimeUS,FmtType,UnitIds,MultIds", None, None)
_MULT = (179, "MULT", "Qbd", "TimeUS,Id,Mult", None, None)
_PARM = (64, "PARM", "QNff", "TimeUS,Name,Value,Default", None, None)
_IMU = (
    163,
    "IMU",
    "QBffffffIIfBBHH",
    "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz",
    "s#EEEooo--O--zz",
    "F-000000-----00",
)
_ATT = (
    72,
    "ATT",
    "QffffffB",
    "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,AEKF",
    "sddddhh-",
    "F000000-",
)

_UNITS = [
    ("-", ""),
    ("#", "instance"),
    ("E", "rad/s"),
    ("o", "m/s/s"),
    ("O", "degC"),
    ("z", "Hz"),
    ("s", "s"),
    ("d", "deg"),
    ("h", "degheading"),
]
_MULTS = [("-", 0.0), ("0", 1.0), ("F", 1e-6)]


def _dtype(fmt, columns):
    fields = [("head", "S2"), ("msgid", "<u1")]
    for ch, name in zip(fmt, columns.split(","), strict=True):
        if ch not in _FORMAT_DTYPES:
            raise InputError(f"format character {ch!r} is not supported by the writer")
        fields.append((name, _FORMAT_DTYPES[ch]))
    return np.dtype(fields)


def _records(spec, n):
    """An empty structured array of ``n`` messages of ``spec``, header filled."""
    msgid, _, fmt, cols, _, _ = spec
    rec = np.zeros(n, dtype=_dtype(fmt, cols))
    rec["head"] = DATAFLASH_HEAD
    rec["msgid"] = msgid
    return rec


def _fmt_records(specs):
    rec = _records(_FMT, len(specs))
    for i, (msgid, name, fmt, cols, _, _) in enumerate(specs):
        rec[i]["Type"] = msgid
        rec[i]["Length"] = _dtype(fmt, cols).itemsize
        rec[i]["Name"] = name.encode()
        rec[i]["Format"] = fmt.encode()
        rec[i]["Columns"] = cols.encode()
    return rec


def _check_imu(k, imu, n_expected=None):
    try:
        t = np.asarray(imu["t"], dtype=np.float64)
        gyro = np.asarray(imu["gyro"], dtype=np.float64)
        accel = np.asarray(imu["accel"], dtype=np.float64)
    except KeyError as exc:
        raise InputError(f"IMU {k} needs 't', 'gyro' and 'accel'; missing {exc}") from None
    if t.ndim != 1 or gyro.shape != (t.size, 3) or accel.shape != (t.size, 3):
        raise InputError(
            f"IMU {k}: t must be (n,), gyro and accel (n, 3); got "
            f"{t.shape}, {gyro.shape}, {accel.shape}"
        )
    if t.size and (not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0) or t[0] < 0):
        raise InputError(f"IMU {k}: times must be finite, non-negative and non-decreasing")
    return t, gyro, accel


def _time_us(t):
    return np.round(np.asarray(t, dtype=np.float64) * 1e6).astype(np.uint64)


def write_dataflash(
    path: StrPath,
    imus: Sequence[dict[str, Any]],
    *,
    attitude: dict[str, Any] | None = None,
    params: dict[str, float] | None = None,
    force: bool = False,
) -> int:
    """Write a DataFlash ``.bin`` log with IMU (and ATT, PARM) messages.

    Parameters
    ----------
    path : str or os.PathLike
        Output file; refused if it exists unless ``force``. Written to a
        temporary name and renamed.
    imus : sequence of dict
        One per IMU instance (``I`` = its index): ``t`` (n,) seconds since
        boot, ``gyro`` (n, 3) rad/s, ``accel`` (n, 3) m/s^2, optional
        ``temperature`` (n,) deg C and ``rate_hz`` (the ``GHz``/``AHz`` fields).
    attitude : dict, optional
        ``t`` (m,) s, ``roll``, ``pitch``, ``yaw`` (m,) in degrees (yaw
        written as 0..360), optional ``des_roll``... defaulting to the attitude.
    params : dict, optional
        Parameter name (at most 16 characters) -> value, written as PARM
        messages at time 0 (e.g. ``INS_GYROFFS_X``).
    force : bool

    Returns
    -------
    int
        Bytes written.

    Raises
    ------
    InputError
        Shapes or times that do not fit, a parameter name too long.
    OutputExistsError
        ``path`` exists and ``force`` is false.
    """
    if not imus:
        raise InputError("write_dataflash needs at least one IMU")
    specs = [_FMT, _UNIT, _FMTU, _MULT, _PARM, _IMU, _ATT]
    head = [_fmt_records(specs)]
    unit = _records(_UNIT, len(_UNITS))
    unit["Id"] = [ord(c) for c, _ in _UNITS]
    unit["Label"] = [lab.encode() for _, lab in _UNITS]
    mult = _records(_MULT, len(_MULTS))
    mult["Id"] = [ord(c) for c, _ in _MULTS]
    mult["Mult"] = [m for _, m in _MULTS]
    fmtu = _records(_FMTU, 2)
    for i, spec in enumerate((_IMU, _ATT)):
        fmtu[i]["FmtType"] = spec[0]
        fmtu[i]["UnitIds"] = spec[4].encode()
        fmtu[i]["MultIds"] = spec[5].encode()
    head += [unit, mult, fmtu]
    if params:
        parm = _records(_PARM, len(params))
        for i, (name, value) in enumerate(params.items()):
            if len(name) > 16:
                raise InputError(f"parameter name {name!r} is longer than 16 characters")
            parm[i]["Name"] = name.encode()
            parm[i]["Value"] = float(value)
        head.append(parm)

    # Time-stamped streams: (records, TimeUS) to interleave.
    streams = []
    for k, imu in enumerate(imus):
        t, gyro, accel = _check_imu(k, imu)
        rec = _records(_IMU, t.size)
        rec["TimeUS"] = _time_us(t)
        rec["I"] = k
        for j, ax in enumerate("XYZ"):
            rec[f"Gyr{ax}"] = gyro[:, j]
            rec[f"Acc{ax}"] = accel[:, j]
        rec["T"] = imu.get("temperature", 25.0)
        rec["GH"] = 1
        rec["AH"] = 1
        rate = imu.get("rate_hz")
        if rate is None:
            step = median_step(t)
            rate = 1.0 / step if step > 0 else 0.0  # 0: no step (one sample, one time)
        rec["GHz"] = rec["AHz"] = int(round(float(rate)))
        streams.append(rec)
    if attitude is not None:
        t = np.asarray(attitude["t"], dtype=np.float64)
        rec = _records(_ATT, t.size)
        rec["TimeUS"] = _time_us(t)
        for name in ("roll", "pitch", "yaw"):
            v = np.asarray(attitude[name], dtype=np.float64)
            if v.shape != t.shape:
                raise InputError(f"attitude {name} has shape {v.shape}, t has {t.shape}")
            if name == "yaw":
                v = np.mod(v, 360.0)
            col = name.capitalize()
            rec[col] = v
            rec["Des" + col] = np.asarray(attitude.get("des_" + name, v), dtype=np.float64)
        rec["AEKF"] = 3
        streams.append(rec)

    head_bytes = b"".join(r.tobytes() for r in head)
    with atomic_path(path, force=force) as tmp, open(tmp, "wb") as fh:
        fh.write(head_bytes)
        size = len(head_bytes) + _write_interleaved(fh, streams)
    return size


def _write_interleaved(fh, streams):
    """Write all records sorted by TimeUS (ties: stream order); returns bytes written.

    Streams of one message type (the IMU instances) are merged and reordered as
    whole records (a row gather, not a byte scatter); the sparser types (ATT)
    are then written in between, cutting the big block at their insertion
    points, so the cost is one pass over the data plus one write per ATT message.
    """
    groups = {}
    for i, s in enumerate(streams):
        groups.setdefault(s.dtype, []).append((i, s))
    merged = []
    for members in groups.values():
        rec = np.concatenate([s for _, s in members])
        key = np.concatenate([np.full(s.size, i, np.int64) for i, s in members])
        # Members are concatenated in stream order, so a stable sort on time breaks ties by stream.
        order = np.argsort(rec["TimeUS"], kind="stable")
        # Gather whole records as opaque bytes (faster than a field-by-field structured copy).
        rec = rec.view(f"V{rec.dtype.itemsize}")[order].view(rec.dtype)
        merged.append((rec, key[order]))
    base_i = max(range(len(merged)), key=lambda j: merged[j][0].size)
    base, base_key = merged.pop(base_i)
    raw = base.view(np.uint8)
    size = base.dtype.itemsize
    if not merged:
        fh.write(memoryview(raw))
        return raw.size
    times = np.concatenate([m["TimeUS"] for m, _ in merged])
    keys = np.concatenate([k for _, k in merged])
    rows = [r.tobytes() for m, _ in merged for r in m]
    order = np.lexsort((keys, times))
    base_t = base["TimeUS"]
    top = int(base_key.max()) if base_key.size else -1
    right = np.searchsorted(base_t, times[order], side="right")
    left = np.searchsorted(base_t, times[order], side="left")
    pos = np.where(keys[order] > top, right, left)
    written, prev = 0, 0
    for j, p in zip(order, pos, strict=True):
        if p > prev:
            fh.write(memoryview(raw[prev * size : p * size]))
            written += (p - prev) * size
            prev = int(p)
        fh.write(rows[j])
        written += len(rows[j])
    if prev < base.size:
        fh.write(memoryview(raw[prev * size :]))
        written += (base.size - prev) * size
    return written
