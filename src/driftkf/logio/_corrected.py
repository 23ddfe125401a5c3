"""A copy of a log with some gyro columns replaced, in the log's own format.

:func:`plan_corrected_copy` works out, without writing anything, the values the copy
will store (the column's own type, decoded as the readers decode it), so a caller can
report the correction actually applied; :func:`write_corrected_copy` then writes it.
One branch per format:

DataFlash (``corrected.bin``)
    The input file copied and its gyro fields patched in place
    (:func:`driftkf.logio._dataflash.write_patched_copy`, what
    :func:`driftkf.logio.rewrite_dataflash` does), one channel at a time: every other byte
    is identical and pymavlink (so MAVExplorer and the other ArduPilot tools) reads it.
    Values are stored in the column's own type (float32 for ``IMU.GyrX``), computed by the
    writer's own encoder and decoded as pymavlink decodes them; neither the log, its copy
    nor a whole column is held in memory (planning and writing go channel by channel).
Text DataFlash (``corrected.log``)
    Only the replaced fields change, written in the input's number formatting
    (:mod:`driftkf.logio._dataflash_text_writer`); the values stored are the text read
    back as the text reader reads it.
ULog (``corrected.ulg``)
    The fields (``sensor_combined.gyro_rad[k]`` or ``sensor_gyro[i].x|y|z``) are replaced
    and the log re-written by pyulog (:func:`driftkf.logio.rewrite_ulog`): pyulog reads
    every other message, parameter and logged string back unchanged. Values are stored in
    the field's type (float32, as logged).
tlog (``corrected.tlog``)
    See :mod:`driftkf.logio._tlog_rewrite`: packets re-encoded with their CRC recomputed,
    where that is possible; otherwise a note says why not.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from ._dataflash import FORMAT_CHARS, _encode_column, write_patched_copy
from ._dataflash_text_writer import TextEdits, plan_dataflash_text, write_dataflash_text
from ._tlog_rewrite import TlogRewrite, plan_tlog_rewrite, write_tlog_rewrite
from ._ulog import rewrite_ulog

__all__ = ["CorrectedCopy", "plan_corrected_copy", "write_corrected_copy", "corrected_copy_name"]

_EXTENSIONS = {"tlog": ".tlog", "ulog": ".ulg", "dataflash": ".bin"}


@dataclass(frozen=True)
class CorrectedCopy:
    """The corrected copy of one log, worked out but not written.

    Attributes
    ----------
    source : str
        The input log.
    format : str
        ``dataflash``, ``ulog`` or ``tlog``.
    name : str or None
        File name of the copy (``corrected.bin``...); None when no copy can be written.
    unstored_is_logged : bool
        tlog: a NaN among the stored values is a packet left as logged (signed MAVLink 2),
        so the correction applied there is none. Other formats: a NaN is a non-finite value.
    note : str or None
        What the copy leaves out, and why.
    tlog : TlogRewrite or None
        The packets a tlog's copy replaces.
    text : TextEdits or None
        The fields a text DataFlash copy replaces (the binary formats are written from the
        columns given to :func:`write_corrected_copy`).
    """

    source: str
    format: str
    name: str | None
    unstored_is_logged: bool = False
    note: str | None = None
    tlog: TlogRewrite | None = None
    text: TextEdits | None = None


def corrected_copy_name(log_format: str, *, text: bool = False) -> str:
    """``corrected.bin`` / ``corrected.ulg`` / ``corrected.tlog`` for the log's format
    (``corrected.log`` for a text DataFlash log)."""
    if log_format == "dataflash" and text:
        return "corrected.log"
    return "corrected" + _EXTENSIONS.get(log_format, ".bin")


def _base_column(log, key) -> np.ndarray:
    """The logged column ``key`` (every message of it), as the reader decoded it."""
    if log.format == "ulog":
        return log.ulog_messages(key[0], key[1])[key[2]]
    return log.messages(key[0])[key[1]]


def _full_columns(log, columns: Iterable) -> dict:
    """Column key -> the whole column (float64) with the rows of ``columns`` replaced (one
    column may hold several channels: DataFlash ``IMU.GyrX`` of every instance).

    ``columns`` is read once, so it may be a generator: then only one channel's new values
    exist at a time beside the whole columns (a one-hour log: 70 MB less at the peak).
    """
    full = {}
    for key, rows, values in columns:
        if key not in full:
            full[key] = np.array(_base_column(log, key), dtype=np.float64)
        full[key][rows] = values
    return full


def _stored_dataflash(fmt, column: str, values: np.ndarray) -> np.ndarray:
    """The values as they read back from the log: encoded with the column's type, decoded
    with its multiplier the way pymavlink (and driftkf's reader) decode them."""
    ch = fmt.format[fmt.columns.index(column)]
    raw = _encode_column(values, ch, column).astype(np.float64)
    mult = FORMAT_CHARS[ch][1]
    if mult is None:
        return raw
    return raw / (1.0 / mult) if 0.0 < mult < 1.0 else raw * mult


def _plan_dataflash(path: str, log, columns: Iterable) -> tuple[CorrectedCopy, Iterable]:
    if getattr(log._source, "is_text", False):
        columns = list(columns)
        text = plan_dataflash_text(path, _full_columns(log, columns))
        stored = [text.stored[key][rows] for key, rows, _ in columns]
        name = corrected_copy_name("dataflash", text=True)
        return CorrectedCopy(path, "dataflash", name, text=text), stored
    copy = CorrectedCopy(path, "dataflash", corrected_copy_name("dataflash"))
    return copy, _stored_by_channel(log.formats_info, columns)


def _stored_by_channel(formats: dict, columns: Iterable) -> Iterator[np.ndarray]:
    """Per entry of ``columns``, the values the binary copy stores at its rows (a generator:
    one channel's values at a time; the encoding is element by element, so a channel's
    stored values do not depend on the rest of its column)."""
    for (name, column), _, values in columns:
        yield _stored_dataflash(formats[name], column, values)


def _plan_ulog(path: str, log, columns: Iterable) -> tuple[CorrectedCopy, list]:
    # rewrite_ulog stores each value in the field's type, as pyulog read it
    columns = list(columns)
    as_stored = {
        key: values.astype(_base_column(log, key).dtype).astype(np.float64)
        for key, values in _full_columns(log, columns).items()
    }
    stored = [as_stored[key][rows] for key, rows, _ in columns]
    return CorrectedCopy(path, "ulog", corrected_copy_name("ulog")), stored


def _plan_tlog(path: str, log, columns: Iterable) -> tuple[CorrectedCopy, list]:
    rewrite = plan_tlog_rewrite(path, log, list(columns))
    if not rewrite.complete:
        return CorrectedCopy(path, "tlog", None, note=rewrite.note), []
    copy = CorrectedCopy(
        path,
        "tlog",
        corrected_copy_name("tlog"),
        unstored_is_logged=True,
        note=rewrite.note,
        tlog=rewrite,
    )
    return copy, rewrite.stored


def plan_corrected_copy(path: str, log, columns: Iterable) -> tuple[CorrectedCopy, Iterable]:
    """Work out the corrected copy of log ``path`` (nothing is written).

    Parameters
    ----------
    path : str
        The log (never modified).
    log : LogData
        What :func:`driftkf.logio.read_log` read from ``path``.
    columns : iterable of (key, rows, values)
        Per channel: its column's key, the message indices of that column it holds and
        their new values (float64, logged units). Keys: ``(message, column)`` (DataFlash),
        ``(topic, multi_id, field)`` (ULog), ``(message type, field)`` (tlog); channels
        may share a key with different rows (the instances of DataFlash ``IMU``). Read
        once; a generator is read as ``stored`` is (binary DataFlash), so only one
        channel's values need exist at a time.

    Returns
    -------
    copy : CorrectedCopy
        What :func:`write_corrected_copy` writes.
    stored : iterable of ndarray
        Per entry of ``columns``, in order: the values the copy stores at its rows
        (float64, logged units); empty when there is no copy (``copy.name`` is None). For
        a binary DataFlash log a generator that computes each channel's values when it is
        read (read it once, in step with ``columns``).

    Raises
    ------
    LogError
        A value cannot be stored in its column's type (DataFlash integer columns); for a
        binary DataFlash log, raised while ``stored`` is read.
    """
    if log.format == "dataflash":
        return _plan_dataflash(path, log, columns)
    if log.format == "ulog":
        return _plan_ulog(path, log, columns)
    return _plan_tlog(path, log, columns)


def write_corrected_copy(
    copy: CorrectedCopy, log, columns: Iterable, outdir: str | os.PathLike
) -> str | None:
    """Write ``copy`` into ``outdir``; returns its file name, or None when there is none.

    ``log`` and ``columns`` are those :func:`plan_corrected_copy` was given, with the values
    as stored (writing a stored value again stores the same bytes); ``columns`` may be a
    generator (read once).
    """
    if copy.name is None:
        return None
    dst = os.path.join(outdir, copy.name)
    if copy.text is not None:  # the edits were worked out with the stored values
        write_dataflash_text(copy.source, dst, copy.text)
    elif copy.format == "dataflash":  # patched in place, one channel at a time
        write_patched_copy(log._source, dst, columns)
    elif copy.format == "ulog":
        rewrite_ulog(copy.source, dst, _full_columns(log, columns))
    elif copy.tlog is not None:
        write_tlog_rewrite(copy.source, copy.tlog, dst)
    else:
        raise ValueError(f"a {copy.format} copy without its plan: {copy.name}")
    return copy.name
