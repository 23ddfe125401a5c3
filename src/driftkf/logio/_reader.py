"""``read_log``: a flight log (DataFlash .bin/.log, telemetry .tlog, PX4 ULog .ulg) -> gyro
channels and references.

The format is recognised by content, not by extension. DataFlash logs are decoded by
:mod:`driftkf.logio._dataflash` (values identical to pymavlink's); tlogs are read with
pymavlink's parser (:mod:`driftkf.logio._tlog`); ULog files with pyulog
(:mod:`driftkf.logio._ulog`).
"""

from __future__ import annotations

import math
import os
import tempfile
from typing import TYPE_CHECKING, Any

import numpy as np

from .._errors import LogError
from .._geometry import GRAVITY, quat_to_euler

if TYPE_CHECKING:
    from .._output import StrPath

from ._channels import Channel, ImuChannels, timing_flags
from ._dataflash import decode_dataflash, decode_dataflash_data, looks_like_dataflash, text
from ._dataflash_text import (
    decode_dataflash_text,
    decode_dataflash_text_data,
    looks_like_dataflash_text,
)
from ._tlog import looks_like_tlog, read_tlog, read_tlog_data
from ._ulog import decode_ulog, looks_like_ulog

__all__ = ["LogData", "read_log", "read_log_bytes", "detect_format"]

_DEG = math.pi / 180.0
# ArduPilot's LogEvent ids for arming
_EV_ARMED, _EV_DISARMED = 10, 11
_MAV_MODE_FLAG_SAFETY_ARMED = 128
_MAV_AUTOPILOT_INVALID = 8
_MAV_TYPE_GCS = 6


class LogData:
    """What driftkf read from one log.

    Attributes
    ----------
    path : str
    format : str
        'dataflash' (binary or text DataFlash), 'tlog' or 'ulog' (PX4).
    imus : list of ImuChannels
        One entry per inertial sensor stream, each with its three gyro axes (rad/s), its
        accelerometer axes (m/s^2) and temperature (degC) where logged. DataFlash: ``IMU[i]``
        (new firmware), ``IMU``/``IMU2``/``IMU3`` (old firmware), ``GYR[i]`` (high-rate),
        ``ISBD[i]`` (batch-sampled bursts); tlog: ``RAW_IMU``, ``SCALED_IMU``, ``SCALED_IMU2``,
        ``SCALED_IMU3``, ``HIGHRES_IMU``; ULog: ``sensor_gyro[i]`` (each instance, where it is
        logged densely) or ``sensor_combined`` (see :func:`_ulog_imus`).
    channels : dict
        Channel name -> :class:`Channel`, every channel of every IMU.
    references : dict
        Channel name -> Channel: attitude (``ATT.Roll``, ``AHR2.Roll``, ``ATTITUDE.roll``; rad)
        and the autopilot's own gyro bias estimates (``XKF1[0].GX``, ``NKF1.GX``, ``EKF1.GX``,
        ``AHRS.omegaIx``; rad/s). ULog: ``vehicle_attitude.roll|pitch|yaw`` (rad, from the
        quaternion ``q``) and ``estimator_sensor_bias.gyro_bias[k]`` (or
        ``estimator_states.states[10+k]``, ``estimator_status.states[10+k]``; rad/s).
    params : dict
        Parameter name -> last logged value (PARM / PARAM_VALUE).
    armed : list of (float, float) or None
        Intervals (seconds) during which the vehicle was armed; None when the log does not say.
    time_origin : float
        What ``t = 0`` is on the log's own clock: DataFlash seconds since boot of the first
        message, tlog Unix seconds of the first packet. Log clock = times + time_origin.
    duration : float
        Last minus first timestamp over all channels (seconds).
    warnings : list of str
        What was skipped and why (counts of skipped bytes, bad packets...).
    skipped_bytes : int
        Bytes outside any message or packet (garbage, truncated tail).
    bad_packets : int
        tlog: framed packets rejected for a bad checksum or unknown flags (pymavlink's
        BAD_DATA for those). DataFlash: 0.
    """

    def __init__(
        self,
        path: str,
        fmt: str,
        imus: list[ImuChannels],
        references: dict[str, Channel],
        params: dict[str, float],
        armed: list[tuple[float, float]],
        time_origin: float,
        warnings: list[str],
        skipped_bytes: int = 0,
        bad_packets: int = 0,
        source: Any = None,
    ) -> None:
        self.path = path
        self.format = fmt
        self.imus = imus
        self.references = references
        self.params = params
        self.armed = armed
        self.time_origin = time_origin
        self.warnings = warnings
        self.skipped_bytes = skipped_bytes
        self.bad_packets = bad_packets
        self._source = source
        self.channels = {c.name: c for imu in imus for c in imu.channels}

    @property
    def duration(self) -> float:
        ts = [
            c.times for c in list(self.channels.values()) + list(self.references.values()) if len(c)
        ]
        if not ts:
            return 0.0
        return float(max(t.max() for t in ts) - min(t.min() for t in ts))

    @property
    def gyro_offsets(self) -> dict[int, tuple[float, ...]]:
        """The gyro calibration offsets in the parameters, rad/s: {instance: (x, y, z)}.

        ArduPilot subtracts these before logging, so a still period's mean is the residual.
        """
        out = {}
        for inst, prefix in enumerate(("INS_GYROFFS_", "INS_GYR2OFFS_", "INS_GYR3OFFS_")):
            vals = [self.params.get(prefix + a) for a in "XYZ"]
            if all(v is not None for v in vals):
                out[inst] = tuple(float(v) for v in vals)  # type: ignore[arg-type]  # no None
        return out

    def messages(self, name: str) -> np.ndarray:
        """DataFlash: every ``name`` message as a structured array (pymavlink's values).

        Raises
        ------
        LogError
            For a tlog (only the message types driftkf uses are kept: see ``tlog_messages``).
        """
        if self.format != "dataflash":
            raise LogError("messages() is for DataFlash logs; use tlog_messages() for a tlog")
        return self._source.messages(name)

    def offsets(self, name: str) -> np.ndarray:
        """DataFlash: file byte offset of every ``name`` message (aligned with messages())."""
        if self.format != "dataflash":
            raise LogError("offsets() is for DataFlash logs")
        return self._source.offsets(name)

    @property
    def formats_info(self) -> dict[str, Any]:
        """DataFlash: message name -> DFFormat (columns, format chars, units, instance field)."""
        if self.format != "dataflash":
            raise LogError("formats_info is for DataFlash logs")
        return self._source.formats

    def message_counts(self) -> dict[str, int]:
        """Message type -> number of messages in the log."""
        return dict(self._source.counts)

    def ulog_messages(self, topic: str, multi_id: int = 0) -> np.ndarray:
        """ULog: every message of ``topic`` instance ``multi_id`` as a structured array."""
        if self.format != "ulog":
            raise LogError("ulog_messages() is for ULog files")
        return self._source.messages(topic, multi_id)

    def tlog_messages(self, name: str) -> np.ndarray:
        """tlog: the kept fields of message type ``name`` (``_t`` = receive time, Unix s)."""
        if self.format != "tlog":
            raise LogError("tlog_messages() is for tlogs; use messages() for DataFlash")
        return self._source.arrays.get(name, np.empty(0, dtype=[("_t", float)]))

    def gyro_channels(self) -> list[Channel]:
        """Every gyro channel (list of Channel)."""
        return [c for imu in self.imus for c in imu.gyro]

    def __repr__(self):
        return (
            f"LogData({os.path.basename(self.path)!r}, format={self.format!r}, "
            f"imus={[i.name for i in self.imus]}, duration={self.duration:.1f} s)"
        )


def detect_format(path: StrPath) -> str:
    """'dataflash', 'dataflash-text', 'tlog' or 'ulog' from the file's first bytes (the
    extension is not trusted). A text DataFlash log is one whose first non-empty line starts
    with ``FMT,`` (after a UTF-8 byte order mark, if any); a ULog file starts with the ULog
    magic bytes.

    Raises
    ------
    LogError
        Empty file, or none of these formats.
    """
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    return _format_of(head, path)


def _format_of(head, path):
    """:func:`detect_format` of a file's first 64 kB."""
    if not head:
        raise LogError(f"{path}: empty file")
    if looks_like_ulog(head):
        return "ulog"
    if looks_like_tlog(head[:4096]):
        return "tlog"
    if looks_like_dataflash(head):
        return "dataflash"
    if looks_like_dataflash_text(head):
        return "dataflash-text"
    if looks_like_tlog(head):
        return "tlog"
    raise LogError(f"{path}: neither a DataFlash log, a MAVLink tlog nor a PX4 ULog file")


def read_log(path: StrPath, *, progress: bool = False) -> LogData:
    """Read the gyro channels, references, parameters and armed state of a MAVLink log.

    Parameters
    ----------
    path : str or path-like
        DataFlash ``.bin``, text DataFlash ``.log``, telemetry ``.tlog`` or PX4 ``.ulg``;
        recognised by content. A text log gives ``format == 'dataflash'`` and the same channels
        as the binary log it was dumped from.
    progress : bool
        Accepted for interface stability; both formats are read in one fast pass, so
        nothing is shown.

    Returns
    -------
    LogData

    Raises
    ------
    FileNotFoundError
        No such file.
    LogError
        Nothing usable: empty file, not a log, no valid message, or no gyro channel. Damage
        short of that (bad bytes, bad checksums, truncation) is skipped and counted in
        ``LogData.warnings``.

    Notes
    -----
    Channel times are seconds since the log's first timestamp (``LogData.time_origin``),
    on the log's own clock (DataFlash ``TimeUS``/``TimeMS``, or ``SampleUS`` for ``GYR``;
    tlog receive times). Both formats are memory-mapped and framed by one numba pass;
    values equal pymavlink's. Samples are never reordered, deduplicated or interpolated; timing
    defects are reported in each channel's flags.
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        raise IsADirectoryError(path)
    fmt = detect_format(path)
    if fmt == "ulog":
        return _read(path, fmt, None)
    decode = {
        "dataflash": decode_dataflash,
        "dataflash-text": decode_dataflash_text,
        "tlog": read_tlog,
    }[fmt]
    return _read(path, fmt, decode)


def read_log_bytes(data: bytes | np.ndarray, name: str = "<bytes>") -> LogData:
    """:func:`read_log` of a log's bytes already in memory (``name`` labels them in
    messages): the same LogData, without a file. Damaged-log tests read thousands of
    mutations this way. (A ULog is read through pyulog from a temporary file.)"""
    data = bytes(data)
    fmt = _format_of(data[: 1 << 16], name)
    if fmt == "ulog":
        fd, tmp = tempfile.mkstemp(suffix=".ulg")
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
            log = _read(tmp, fmt, None)
        finally:
            os.unlink(tmp)
        log.path = name
        return log
    arr = np.frombuffer(data, np.uint8)
    decode = {
        "dataflash": lambda p: decode_dataflash_data(arr, p),
        "dataflash-text": lambda p: decode_dataflash_text_data(data, p),
        "tlog": lambda p: read_tlog_data(arr, p),
    }[fmt]
    return _read(name, fmt, decode)


def _read(path, fmt, decode):
    if fmt == "ulog":
        log = _read_ulog(path)
    elif fmt == "tlog":
        log = _read_tlog(path, decode)
    else:
        log = _read_dataflash(path, decode)
    if not log.imus:
        raise LogError(f"{path}: no gyro channel in this log")
    return log


# ----------------------------------------------------------------------------------- DataFlash


def _time_column(f):
    if f.columns and f.columns[0] == "TimeUS":
        return "TimeUS", 1e-6
    if f.columns and f.columns[0] == "TimeMS":
        return "TimeMS", 1e-3
    return None, None


_OTHER_CLOCK = {"TimeUS": ("TimeMS", 1e-3), "TimeMS": ("TimeUS", 1e-6)}


def _df_times(df, name, block, tcol, tscale, origin):
    """Seconds on the log clock minus ``origin``. A name logged under several layouts may
    carry its time as TimeMS in one and TimeUS in another (old and new firmware logs
    concatenated): rows without ``tcol`` take the other one."""
    t = np.asarray(df.scaled(name, block, tcol), np.float64) * tscale
    f = df.formats[name]
    other = _OTHER_CLOCK.get(tcol)
    if f.layouts and other is not None and other[0] in f.columns:
        miss = np.isnan(t)
        if np.any(miss):
            t[miss] = np.asarray(df.scaled(name, block, other[0]), np.float64)[miss] * other[1]
    return t - origin


def _df_time_origin(df):
    """Boot-clock seconds of the log's first timestamp: the earliest of the first 16 timed
    messages in file order, ignoring values far (> 1 h) from their median (corrupt ones)."""
    firsts = []
    for name, f in df.formats.items():
        col, scale = _time_column(f)
        if col is None or df.counts.get(name, 0) == 0 or not f.decodable:
            continue
        offs = df.offsets(name)[:16]
        t = df.raw(name, limit=16)[col].astype(np.float64) * scale
        firsts.extend(zip(offs.tolist(), t.tolist(), strict=True))
    if not firsts:
        return 0.0
    firsts.sort()
    t = np.array([v for _, v in firsts[:16]])
    t = t[np.isfinite(t)]  # a layout without this time column (a redefined type) is NaN
    t = t[np.abs(t - np.median(t)) < 3600.0] if len(t) else t
    return float(t.min()) if len(t) else 0.0


def _instance_column(f):
    if f.instance_field is not None:
        return f.instance_field
    # older FMTU-less logs: ArduPilot's instance columns are 'I' (IMU, GYR) or 'C' (XKF)
    for cand in ("I", "C"):
        if len(f.columns) > 1 and f.columns[1] == cand:
            return cand
    return None


def _split_instances(df, name):
    """[(label, rows)] for message ``name``: one entry per instance, or one for all."""
    f = df.formats[name]
    inst = _instance_column(f)
    if inst is None:
        return [(name, slice(None))]
    keys = df.column(name, inst)
    if keys.dtype.kind in "iu" and keys.size and keys.min() == keys.max():
        return [(f"{name}[{int(keys[0])}]", slice(None))]
    out = []
    if keys.dtype.kind == "f":
        # a type redefined without its instance column: those rows are one stream, unnumbered
        missing = ~np.isfinite(keys)
        if np.any(missing):
            out.append((name, np.flatnonzero(missing)))
            keys = np.where(missing, np.inf, keys)
    for k in np.unique(keys):
        if isinstance(k, float) and not np.isfinite(k):
            continue
        label = k.decode("ascii", "replace") if isinstance(k, bytes) else str(int(k))
        out.append((f"{name}[{label}]", np.flatnonzero(keys == k)))
    return out


def _rows_array(df, name, rows):
    return np.arange(df.counts.get(name, 0)) if isinstance(rows, slice) else rows


def _df_block(df, name, rows):
    """The messages of one instance (rows: a slice for all, or indices), read in one pass."""
    return df.select(name, None if isinstance(rows, slice) else rows)


def _df_channel(df, name, label, rows, block, col, times, units, kind, axis, scale=1.0, flags=None):
    """``rows``: the instance's row indices into messages(name), shared by its channels."""
    values = np.asarray(df.scaled(name, block, col), np.float64)
    if scale != 1.0:
        values = values * scale
    return Channel.build(
        f"{label}.{col}",
        times,
        values,
        units,
        kind,
        axis=axis,
        source=(name, col),
        rows=rows,
        scale=scale,
        flags=flags,
    )


def _df_imu(df, name, origin, gyro_cols, accel_cols, temp_col=None, time_col=None):
    out = []
    f = df.formats.get(name)
    if f is None or df.counts.get(name, 0) == 0 or not f.decodable:
        return out
    if not set(gyro_cols) <= set(f.columns):
        return out
    tcol, tscale = _time_column(f)
    if time_col is not None and time_col in f.columns:
        tcol, tscale = time_col, 1e-6
    if tcol is None:
        return out
    for label, rows in _split_instances(df, name):
        block = _df_block(df, name, rows)
        times = _df_times(df, name, block, tcol, tscale, origin)
        fl = timing_flags(times)
        rows = _rows_array(df, name, rows)  # one index array, shared by the channels
        gyro = [
            _df_channel(df, name, label, rows, block, c, times, "rad/s", "gyro", a, flags=fl)
            for c, a in zip(gyro_cols, "xyz", strict=True)
        ]
        accel = [
            _df_channel(df, name, label, rows, block, c, times, "m/s^2", "accel", a, flags=fl)
            for c, a in zip(accel_cols, "xyz", strict=False)  # accel_cols is () for GYR/ACC
            if c in f.columns
        ]
        temp = None
        if temp_col and temp_col in f.columns:
            temp = _df_channel(
                df, name, label, rows, block, temp_col, times, "degC", "temperature", None, flags=fl
            )
        if f.layouts:
            # a name logged under several layouts: a stream whose rows' layout lacks a
            # column has it all NaN; that is no channel (an old IMU without T)
            if any(_absent(c) for c in gyro):
                continue
            accel = [] if any(_absent(c) for c in accel) else accel
            temp = None if temp is not None and _absent(temp) else temp
        out.append(ImuChannels(label, gyro, accel if len(accel) == 3 else [], temp))
    return out


def _absent(channel):
    return len(channel) > 0 and bool(np.isnan(channel.values).all())


def _df_isb(df, origin, warnings):
    """Batch-sampled bursts: ISBH headers (rate, multiplier, first sample time) + ISBD data."""
    if df.counts.get("ISBH", 0) == 0 or df.counts.get("ISBD", 0) == 0:
        return []
    h, d = df.messages("ISBH"), df.messages("ISBD")
    need_h = {"N", "type", "instance", "mul", "SampleUS", "smp_rate"}
    if not need_h <= set(h.dtype.names) or not {"N", "seqno", "x", "y", "z"} <= set(d.dtype.names):
        return []
    # each data message belongs to the latest header before it with the same burst number
    hi = np.searchsorted(df.offsets("ISBH"), df.offsets("ISBD")) - 1
    ok = hi >= 0
    ok[ok] = h["N"][hi[ok]] == d["N"][ok]
    ok[ok] &= (h["mul"][hi[ok]] > 0) & (h["smp_rate"][hi[ok]] > 0)
    if np.count_nonzero(~ok):
        warnings.append(f"{np.count_nonzero(~ok)} ISBD message(s) without a matching ISBH header")
    rows = np.flatnonzero(ok)
    hdr = h[hi[rows]]
    width = d["x"].shape[1]
    k = np.arange(width)
    t = (
        hdr["SampleUS"].astype(np.float64)[:, None] * 1e-6
        + (d["seqno"][rows].astype(np.float64)[:, None] * width + k)
        / hdr["smp_rate"].astype(np.float64)[:, None]
    )
    t = t - origin
    mul = hdr["mul"].astype(np.float64)[:, None]
    out = []
    for inst in np.unique(hdr["instance"]):
        label = f"ISBD[{int(inst)}]"
        chans = {}
        for typ, kind, units, cols in (
            (1, "gyro", "rad/s", ("GyrX", "GyrY", "GyrZ")),
            (0, "accel", "m/s^2", ("AccX", "AccY", "AccZ")),
        ):
            sel = (hdr["instance"] == inst) & (hdr["type"] == typ)
            if not np.any(sel):
                continue
            times = t[sel].ravel()
            r = np.repeat(rows[sel], width)
            chans[kind] = [
                Channel.build(
                    f"{label}.{c}",
                    times,
                    (d[src][rows[sel]].astype(np.float64) / mul[sel]).ravel(),
                    units,
                    kind,
                    axis=a,
                    source=("ISBD", src),
                    rows=r,
                    quantisation=float(1.0 / np.median(mul[sel])),
                )
                for c, src, a in zip(cols, "xyz", "xyz", strict=True)
            ]
        if "gyro" in chans:
            out.append(ImuChannels(label, chans["gyro"], chans.get("accel", []), None))
    return out


def _df_references(df, origin):
    refs = {}

    def add(name, cols, units, kind, scale):
        f = df.formats.get(name)
        if f is None or df.counts.get(name, 0) == 0 or not f.decodable:
            return
        tcol, tscale = _time_column(f)
        if tcol is None or not set(cols) <= set(f.columns):
            return
        for label, rows in _split_instances(df, name):
            block = _df_block(df, name, rows)
            times = _df_times(df, name, block, tcol, tscale, origin)
            fl = timing_flags(times)
            rows = _rows_array(df, name, rows)  # one index array, shared by the channels
            for c, axis in zip(
                cols, ("roll", "pitch", "yaw") if kind == "attitude" else "xyz", strict=True
            ):
                ch = _df_channel(
                    df, name, label, rows, block, c, times, units, kind, axis, scale, fl
                )
                refs[ch.name] = ch

    for name in ("ATT", "AHR2"):
        add(name, ("Roll", "Pitch", "Yaw"), "rad", "attitude", _DEG)
    # EKF gyro bias estimates are logged in deg/s (FMTU of XKF1 GX: deg/s)
    for name in ("XKF1", "NKF1", "EKF1"):
        add(name, ("GX", "GY", "GZ"), "rad/s", "gyro_bias", _DEG)
    return refs


def _df_params(df):
    """Name -> last logged value (as pymavlink's ``params``)."""
    if df.counts.get("PARM", 0) == 0:
        return {}
    p = df.messages("PARM")
    if not {"Name", "Value"} <= set(p.dtype.names):
        return {}
    # a dict keeps the first position and the last value of each name, as pymavlink's does;
    # each distinct name is then decoded once (long logs repeat the parameter block)
    raw = dict(zip(p["Name"].tolist(), p["Value"].tolist(), strict=True))
    out = dict(zip(text(list(raw)), (float(v) for v in raw.values()), strict=True))
    return out


def _segments_from_events(times, states, t_end, *, initial=None, t_start=0.0):
    """Armed intervals from (time, armed?) events.

    ``initial`` is the state at ``t_start``; None infers it as the opposite of the first
    event's state (a log usually starts before its first arming or disarming)."""
    times = np.asarray(times, np.float64)
    states = np.asarray(states, bool)
    if initial is None:
        if len(times) == 0:
            return None
        initial = not states[np.argmin(times)]
    order = np.argsort(times, kind="stable")
    times, states = times[order], states[order]
    segs = []
    start = (
        min(t_start, float(times[0]))
        if (initial and len(times))
        else (t_start if initial else None)
    )
    for t, s in zip(times, states, strict=True):
        if s and start is None:
            start = float(t)
        elif not s and start is not None:
            segs.append((start, float(t)))
            start = None
    if start is not None:
        segs.append((start, max(float(t_end), start)))
    return segs


def _df_armed(df, origin, t_end):
    if df.counts.get("ARM", 0):
        a = df.messages("ARM")
        if {"TimeUS", "ArmState"} <= set(a.dtype.names):
            return _segments_from_events(a["TimeUS"] * 1e-6 - origin, a["ArmState"] != 0, t_end)
    if df.counts.get("EV", 0):
        e = df.messages("EV")
        f = df.formats["EV"]
        tcol, tscale = _time_column(f)
        if tcol is not None and "Id" in e.dtype.names:
            sel = np.isin(e["Id"], (_EV_ARMED, _EV_DISARMED))
            if np.any(sel):
                return _segments_from_events(
                    e[tcol][sel] * tscale - origin, e["Id"][sel] == _EV_ARMED, t_end
                )
    return None


def _read_dataflash(path, decode):
    """Binary or text DataFlash (``decode``): both give the same per-type arrays."""
    df = decode(path)
    warnings = list(df.warnings)
    origin = _df_time_origin(df)
    imus = []
    gyr = ("GyrX", "GyrY", "GyrZ")
    acc = ("AccX", "AccY", "AccZ")
    for name in ("IMU", "IMU2", "IMU3"):
        imus += _df_imu(df, name, origin, gyr, acc, "T")
    high = _df_imu(df, "GYR", origin, gyr, (), None, time_col="SampleUS")
    accs = {
        i.name.replace("ACC", "GYR"): i
        for i in _df_imu(df, "ACC", origin, acc, (), None, time_col="SampleUS")
    }
    for imu in high:
        a = accs.get(imu.name)
        if a is not None:
            imu.accel = [
                Channel.build(
                    c.name,
                    c.times,
                    c.values,
                    "m/s^2",
                    "accel",
                    axis=c.axis,
                    source=c.source,
                    rows=c.rows,
                )
                for c in a.gyro
            ]
    imus += high
    imus += _df_isb(df, origin, warnings)
    refs = _df_references(df, origin)
    t_end = max([c.t1 for imu in imus for c in imu.gyro if len(c)] + [0.0])
    params, armed = _df_params(df), _df_armed(df, origin, t_end)
    if hasattr(df, "release_pages"):  # binary: everything read is copied out of the mapping
        df.release_pages()
    return LogData(
        path,
        "dataflash",
        imus,
        refs,
        params,
        armed,
        origin,
        warnings,
        skipped_bytes=df.skipped_bytes,
        source=df,
    )


# ---------------------------------------------------------------------------------------- tlog

# message -> (gyro scale to rad/s, accel scale to m/s^2, temperature scale to degC)
_TLOG_IMUS = {
    "RAW_IMU": (1e-3, GRAVITY * 1e-3, 0.01),  # ArduPilot fills RAW_IMU in mrad/s, mG, cdegC
    "SCALED_IMU": (1e-3, GRAVITY * 1e-3, 0.01),
    "SCALED_IMU2": (1e-3, GRAVITY * 1e-3, 0.01),
    "SCALED_IMU3": (1e-3, GRAVITY * 1e-3, 0.01),
    "HIGHRES_IMU": (1.0, 1.0, 1.0),
}


def _tlog_channel(arr, rows, label, name, col, times, units, kind, axis, scale, quant=None):
    return Channel.build(
        f"{label}.{col}",
        times,
        arr[col][rows] * scale,
        units,
        kind,
        axis=axis,
        source=(name, col),
        rows=rows,
        scale=scale,
        quantisation=quant,
    )


def _read_tlog(path, decode):
    tl = decode(path)
    warnings = []
    if tl.bad_packets:
        warnings.append(f"{tl.bad_packets} bad MAVLink packet(s) skipped (bad checksum or flags)")
    if tl.skipped_bytes:
        warnings.append(f"{tl.skipped_bytes} byte(s) skipped (garbage or truncation)")
    origin = tl.first_time
    imus = []
    for name, (gs, acs, ts) in _TLOG_IMUS.items():
        arr = tl.arrays.get(name)
        if arr is None or len(arr) == 0:
            continue
        times_all = arr["_t"] - origin
        ids = arr["id"] if "id" in arr.dtype.names else np.zeros(len(arr))
        uids = np.unique(ids)
        for i in uids:
            rows = np.flatnonzero(ids == i)
            label = name if len(uids) == 1 else f"{name}[{int(i)}]"
            t = times_all[rows]
            gq = 1e-3 if gs == 1e-3 else None
            gyro = [
                _tlog_channel(arr, rows, label, name, c, t, "rad/s", "gyro", a, gs, gq)
                for c, a in zip(("xgyro", "ygyro", "zgyro"), "xyz", strict=True)
            ]
            accel = [
                _tlog_channel(
                    arr,
                    rows,
                    label,
                    name,
                    c,
                    t,
                    "m/s^2",
                    "accel",
                    a,
                    acs,
                    acs if gs == 1e-3 else None,
                )
                for c, a in zip(("xacc", "yacc", "zacc"), "xyz", strict=True)
            ]
            temp = _tlog_channel(
                arr, rows, label, name, "temperature", t, "degC", "temperature", None, ts
            )
            imus.append(ImuChannels(label, gyro, accel, temp))
    refs = {}
    att = tl.arrays.get("ATTITUDE")
    if att is not None and len(att):
        rows = np.arange(len(att))
        for c in ("roll", "pitch", "yaw"):
            refs[f"ATTITUDE.{c}"] = _tlog_channel(
                att, rows, "ATTITUDE", "ATTITUDE", c, att["_t"] - origin, "rad", "attitude", c, 1.0
            )
    ahrs = tl.arrays.get("AHRS")
    if ahrs is not None and len(ahrs):
        rows = np.arange(len(ahrs))
        for c, a in zip(("omegaIx", "omegaIy", "omegaIz"), "xyz", strict=True):
            refs[f"AHRS.{c}"] = _tlog_channel(
                ahrs, rows, "AHRS", "AHRS", c, ahrs["_t"] - origin, "rad/s", "gyro_bias", a, 1.0
            )
    armed = None
    hb = tl.arrays.get("HEARTBEAT")
    t_end = max([c.t1 for imu in imus for c in imu.gyro if len(c)] + [0.0])
    if hb is not None and len(hb):
        vehicle = (hb["autopilot"] != _MAV_AUTOPILOT_INVALID) & (hb["type"] != _MAV_TYPE_GCS)
        if np.any(vehicle):
            hbv = hb[vehicle]
            state = (hbv["base_mode"].astype(np.int64) & _MAV_MODE_FLAG_SAFETY_ARMED) != 0
            change = np.flatnonzero(state[1:] != state[:-1]) + 1
            t_hb = hbv["_t"] - origin
            # the first heartbeat gives the initial state; later changes are the events
            armed = _segments_from_events(
                t_hb[change], state[change], t_end, initial=bool(state[0]), t_start=float(t_hb[0])
            )
    return LogData(
        path,
        "tlog",
        imus,
        refs,
        tl.params,
        armed,
        origin,
        warnings,
        skipped_bytes=tl.skipped_bytes,
        bad_packets=tl.bad_packets,
        source=tl,
    )


# ---------------------------------------------------------------------------------------- ULog

#: A ``sensor_gyro`` instance is a gyro stream of its own when it has at least this fraction of
#: ``sensor_combined``'s samples; PX4 often logs ``sensor_gyro`` sparsely (1 Hz against 250 Hz)
#: and then ``sensor_combined`` (the primary gyro) is the one to correct.
ULOG_DENSE_FRACTION = 0.5
#: ``vehicle_status.arming_state`` of an armed vehicle (PX4's ARMING_STATE_ARMED)
_PX4_ARMING_STATE_ARMED = 2
#: A logged temperature outside this range (degC), or 0.0 throughout, is not a temperature.
_TEMPERATURE_RANGE = (-40.0, 100.0)


def _ulog_time_origin(ul):
    """Boot-clock seconds of the earliest timestamp of the topics read (0 is an unset one)."""
    firsts = [
        float(t[t > 0][0]) for t in (a["timestamp"] for a in ul.arrays.values()) if np.any(t > 0)
    ]
    return min(firsts) * 1e-6 if firsts else 0.0


def _ulog_times(arr, origin, sample_field="timestamp_sample"):
    col = sample_field if sample_field in arr.dtype.names else "timestamp"
    return arr[col].astype(np.float64) * 1e-6 - origin


def _ulog_channel(arr, label, topic, multi_id, fname, times, units, kind, axis, flags=None):
    return Channel.build(
        f"{label}.{fname}",
        times,
        arr[fname].astype(np.float64),
        units,
        kind,
        axis=axis,
        source=(topic, multi_id, fname),
        rows=np.arange(len(arr)),
        flags=flags,
    )


def _alive_temperature(ch):
    v = ch.values[np.isfinite(ch.values)]
    lo, hi = _TEMPERATURE_RANGE
    if v.size == 0 or np.all(v == 0.0) or v.min() < lo or v.max() > hi:
        return None
    return ch


def _ulog_sensor_gyro(ul, origin, multi_id):
    arr = ul.messages("sensor_gyro", multi_id)
    label = f"sensor_gyro[{multi_id}]"
    t = _ulog_times(arr, origin)
    fl = timing_flags(t)
    gyro = [
        _ulog_channel(arr, label, "sensor_gyro", multi_id, c, t, "rad/s", "gyro", c, fl)
        for c in "xyz"
    ]
    temp = None
    if "temperature" in arr.dtype.names:
        temp = _alive_temperature(
            _ulog_channel(
                arr,
                label,
                "sensor_gyro",
                multi_id,
                "temperature",
                t,
                "degC",
                "temperature",
                None,
                fl,
            )
        )
    accel = []
    acc = ul.messages("sensor_accel", multi_id)
    if len(acc) == len(arr) and {"x", "y", "z"} <= set(acc.dtype.names):
        ta = _ulog_times(acc, origin)
        accel = [
            _ulog_channel(
                acc,
                f"sensor_accel[{multi_id}]",
                "sensor_accel",
                multi_id,
                c,
                ta,
                "m/s^2",
                "accel",
                c,
            )
            for c in "xyz"
        ]
    return ImuChannels(label, gyro, accel, temp)


def _ulog_sensor_combined(ul, origin):
    arr = ul.messages("sensor_combined")
    t = _ulog_times(arr, origin)
    fl = timing_flags(t)
    gyro = [
        _ulog_channel(
            arr,
            "sensor_combined",
            "sensor_combined",
            0,
            f"gyro_rad[{k}]",
            t,
            "rad/s",
            "gyro",
            a,
            fl,
        )
        for k, a in enumerate("xyz")
    ]
    accel = []
    names = set(arr.dtype.names)
    if {f"accelerometer_m_s2[{k}]" for k in range(3)} <= names:
        ta = t
        if "accelerometer_timestamp_relative" in names:
            ta = t + arr["accelerometer_timestamp_relative"].astype(np.float64) * 1e-6
        accel = [
            _ulog_channel(
                arr,
                "sensor_combined",
                "sensor_combined",
                0,
                f"accelerometer_m_s2[{k}]",
                ta,
                "m/s^2",
                "accel",
                a,
            )
            for k, a in enumerate("xyz")
        ]
    temp = None
    gyros = ul.instances("sensor_gyro")
    if len(gyros) == 1 and "temperature" in ul.messages("sensor_gyro", gyros[0]).dtype.names:
        # one physical gyro: sensor_combined's samples are its samples; its (sparser)
        # temperature is that sensor's
        g = ul.messages("sensor_gyro", gyros[0])
        temp = _alive_temperature(
            _ulog_channel(
                g,
                f"sensor_gyro[{gyros[0]}]",
                "sensor_gyro",
                gyros[0],
                "temperature",
                _ulog_times(g, origin),
                "degC",
                "temperature",
                None,
            )
        )
    return ImuChannels("sensor_combined", gyro, accel, temp)


def _ulog_imus(ul, origin):
    """The gyro streams of a ULog, chosen by rate: every ``sensor_gyro`` instance logged
    densely (at least :data:`ULOG_DENSE_FRACTION` of ``sensor_combined``'s samples), else
    ``sensor_combined.gyro_rad`` (the primary gyro, as the estimator sees it)."""
    n_combined = len(ul.messages("sensor_combined"))
    dense = [
        i
        for i in ul.instances("sensor_gyro")
        if len(ul.messages("sensor_gyro", i)) >= max(2, ULOG_DENSE_FRACTION * n_combined)
        and {"x", "y", "z"} <= set(ul.messages("sensor_gyro", i).dtype.names)
    ]
    if dense:
        return [_ulog_sensor_gyro(ul, origin, i) for i in dense]
    if n_combined and "gyro_rad[0]" in ul.messages("sensor_combined").dtype.names:
        return [_ulog_sensor_combined(ul, origin)]
    return []


def _ulog_references(ul, origin):
    refs = {}
    att = ul.messages("vehicle_attitude")
    if len(att) and {f"q[{k}]" for k in range(4)} <= set(att.dtype.names):
        t = _ulog_times(att, origin)
        q = np.stack([att[f"q[{k}]"].astype(np.float64) for k in range(4)], axis=1)
        fl = timing_flags(t)
        for name, values in zip(("roll", "pitch", "yaw"), quat_to_euler(q), strict=True):
            refs[f"vehicle_attitude.{name}"] = Channel.build(
                f"vehicle_attitude.{name}",
                t,
                values,
                "rad",
                "attitude",
                axis=name,
                source=("vehicle_attitude", 0, "q"),
                rows=np.arange(len(att)),
                flags=fl,
            )
    # the estimator's gyro bias (rad/s): the newest topic that carries it
    for topic, fields in (
        ("estimator_sensor_bias", [f"gyro_bias[{k}]" for k in range(3)]),
        ("estimator_states", [f"states[{10 + k}]" for k in range(3)]),
        ("estimator_status", [f"states[{10 + k}]" for k in range(3)]),
    ):
        arr = ul.messages(topic)
        if not len(arr) or not set(fields) <= set(arr.dtype.names):
            continue
        if "n_states" in arr.dtype.names and np.all(arr["n_states"] < 13):
            continue  # an estimator without gyro-bias states (states[10:13] unused)
        t = _ulog_times(arr, origin)
        fl = timing_flags(t)
        for fname, axis in zip(fields, "xyz", strict=True):
            ch = _ulog_channel(arr, topic, topic, 0, fname, t, "rad/s", "gyro_bias", axis, fl)
            refs[ch.name] = ch
        break
    return refs


def _ulog_armed(ul, origin, t_end):
    st = ul.messages("vehicle_status")
    # old firmware leaves arming_state at 0 (INIT) throughout: that says nothing
    if len(st) and "arming_state" in st.dtype.names and np.any(st["arming_state"] != 0):
        armed = st["arming_state"] == _PX4_ARMING_STATE_ARMED
    else:
        st = ul.messages("actuator_armed")
        if not len(st) or "armed" not in st.dtype.names:
            return None
        armed = st["armed"] != 0
    t = _ulog_times(st, origin, "timestamp")
    change = np.flatnonzero(armed[1:] != armed[:-1]) + 1
    return _segments_from_events(
        t[change], armed[change], t_end, initial=bool(armed[0]), t_start=float(t[0])
    )


def _read_ulog(path):
    ul = decode_ulog(path)
    origin = _ulog_time_origin(ul)
    imus = _ulog_imus(ul, origin)
    t_end = max([c.t1 for imu in imus for c in imu.gyro if len(c)] + [0.0])
    params = {k: float(v) for k, v in ul.params.items()}
    return LogData(
        path,
        "ulog",
        imus,
        _ulog_references(ul, origin),
        params,
        _ulog_armed(ul, origin, t_end),
        origin,
        list(ul.warnings),
        source=ul,
    )
