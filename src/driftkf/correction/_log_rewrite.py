"""The corrected copy of a log, in the log's own format.

DataFlash (``corrected.bin``)
    The gyro columns of the corrected sensors' messages (``IMU``, ``IMU2``,
    ``IMU3``, ``GYR``) are replaced through
    :func:`driftkf.logio.rewrite_dataflash`: every other byte is identical
    and pymavlink (so MAVExplorer and the other ArduPilot tools) reads it.
    The corrected values are stored in the column's own type (float32 for
    ``IMU.GyrX``); each channel's drift is then set to ``raw - stored``
    exactly, with the stored value computed by the writer's own encoder (and
    decoded as pymavlink decodes it): the drift reported is the one applied.
    A text DataFlash log (``.log``) gets ``corrected.log``: only the gyro fields of the
    corrected messages change, written in the input's number formatting
    (:func:`driftkf.logio._dataflash_text_writer.rewrite_dataflash_text`).
ULog (``corrected.ulg``)
    The gyro fields of the corrected topics (``sensor_combined.gyro_rad[k]`` or
    ``sensor_gyro[i].x|y|z``) are replaced and the log re-written by pyulog
    (:func:`driftkf.logio.rewrite_ulog`): pyulog reads every other message, parameter and
    logged string back unchanged. Values are stored as float32, as logged.
tlog (``corrected.tlog``)
    See :mod:`driftkf.correction._tlog_rewrite`: packets re-encoded with their CRC
    recomputed, where that is possible; otherwise a note says why not.
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["write_corrected_log", "corrected_log_name"]


_EXTENSIONS = {"tlog": ".tlog", "ulog": ".ulg", "dataflash": ".bin"}


def corrected_log_name(result):
    if result.log_format == "dataflash" and _is_text(result):
        return "corrected.log"
    return "corrected" + _EXTENSIONS.get(result.log_format, ".bin")


def _is_text(result):
    """True when the input is a text DataFlash log."""
    data = result.log.data if result.log is not None else None
    return getattr(getattr(data, "_source", None), "is_text", False)


def _replacements(result, base_values):
    """(message, column) -> full column of new values, for every corrected channel."""
    repl = {}
    for c in result.channels:
        if not c.observable or c.rows is None:
            continue
        key = tuple(c.source)
        if key not in repl:
            repl[key] = np.array(base_values(key), dtype=np.float64)
        # Channel values are logged value * scale; the column holds logged units.
        scale = _scale(result, c)
        repl[key][c.rows] = c.corrected / scale
    return repl


def _scale(result, c):
    ch = result.log.data.channels.get(c.name) if result.log is not None else None
    return float(getattr(ch, "scale", 1.0) or 1.0)


def _apply_stored(result, stored_of):
    """Set each channel's drift to raw - (value stored in the corrected copy)."""
    for c in result.channels:
        if not c.observable or c.rows is None:
            continue
        stored = np.asarray(stored_of(tuple(c.source))[c.rows], dtype=np.float64) * _scale(
            result, c
        )
        # A non-finite logged value stays non-finite in the copy; its drift stays the estimate.
        with np.errstate(invalid="ignore"):  # inf - inf where the raw value is inf
            c.drift = np.where(np.isfinite(c.raw), c.raw - stored, c.drift)


def _stored_dataflash(fmt, column, values):
    """The values as they read back from the log: encoded with the column's type, decoded
    with its multiplier the way pymavlink (and driftkf's reader) decode them."""
    from ..logio._dataflash import FORMAT_CHARS, _encode_column

    ch = fmt.format[fmt.columns.index(column)]
    raw = _encode_column(values, ch, column).astype(np.float64)
    mult = FORMAT_CHARS[ch][1]
    if mult is None:
        return raw
    return raw / (1.0 / mult) if 0.0 < mult < 1.0 else raw * mult


def write_corrected_log(result, outdir):
    """Write the corrected copy into ``outdir``; returns (file name or None, note or None)."""
    name = corrected_log_name(result)
    dst = os.path.join(outdir, name)
    if result.log_format == "dataflash":
        from ..logio import rewrite_dataflash

        data = result.log.data
        if _is_text(result):
            from ..logio._dataflash_text_writer import rewrite_dataflash_text

            repl = _replacements(result, lambda key: data.messages(key[0])[key[1]])
            stored = rewrite_dataflash_text(result.input, dst, repl)
            _apply_stored(result, lambda key: stored[key])
            return name, None
        repl = _replacements(result, lambda key: data.messages(key[0])[key[1]])
        rewrite_dataflash(result.input, dst, repl)
        formats = data._source.formats
        stored = {
            key: _stored_dataflash(formats[key[0]], key[1], values) for key, values in repl.items()
        }
        _apply_stored(result, lambda key: stored[key])
        return name, None
    if result.log_format == "ulog":
        from ..logio import rewrite_ulog

        data = result.log.data
        repl = _replacements(result, lambda key: data.ulog_messages(key[0], key[1])[key[2]])
        stored = rewrite_ulog(result.input, dst, repl)
        _apply_stored(result, lambda key: stored[key])
        return name, None
    from ._tlog_rewrite import rewrite_tlog_gyro

    note = rewrite_tlog_gyro(result, dst)
    if note is not None and not os.path.exists(dst):
        return None, note
    return name, note
