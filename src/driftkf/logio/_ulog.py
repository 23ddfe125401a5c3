"""PX4 ULog (``.ulg``) logs, decoded once by pyulog into per-topic structured arrays.

pyulog (the PX4 project's own reader) does the parsing; this module only keeps the topics
driftkf uses, turns each ``(topic, multi_id)`` data set into one numpy structured array, and
writes a corrected copy with pyulog's writer. The mapping to gyro channels and references is in
:mod:`driftkf.logio._reader` beside the DataFlash and tlog ones.

References
----------
.. [1] PX4 ULog file format, https://docs.px4.io/main/en/dev_log/ulog_file_format.html
.. [2] pyulog, https://github.com/PX4/pyulog
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from pyulog import ULog

from .._errors import LogError

if TYPE_CHECKING:
    from .._output import StrPath


__all__ = ["ULOG_MAGIC", "ULogFile", "decode_ulog", "looks_like_ulog", "rewrite_ulog"]

#: The first 7 bytes of every ULog file (then a version byte and the 64-bit start timestamp).
ULOG_MAGIC = b"ULog\x01\x12\x35"

#: Topics driftkf reads (pyulog decodes only these: the rest of a log is skipped unparsed).
TOPICS = (
    "sensor_combined",
    "sensor_gyro",
    "sensor_accel",
    "vehicle_attitude",
    "estimator_sensor_bias",
    "estimator_states",
    "estimator_status",
    "vehicle_status",
    "actuator_armed",
    "vehicle_land_detected",
)


def looks_like_ulog(head: bytes) -> bool:
    """True when ``head`` (the file's first bytes) starts with the ULog magic."""
    return head[: len(ULOG_MAGIC)] == ULOG_MAGIC


@dataclass
class ULogFile:
    """What driftkf keeps of a ULog file.

    Attributes
    ----------
    path : str
    arrays : dict
        ``(topic, multi_id)`` -> structured array, one field per logged field (pyulog's
        flattened names: ``gyro_rad[0]``, ``q[3]``...), ``timestamp`` in microseconds.
    params : dict
        Parameter name -> value at the end of the log (initial parameters updated by the
        changed-parameter messages, in order).
    dropouts : list of (float, float)
        (timestamp in microseconds, duration in ms) of each logger dropout.
    info : dict
        pyulog's ``msg_info_dict`` (firmware version, hardware...).
    corrupt : bool
        pyulog found corrupt data and skipped it.
    warnings : list of str
    """

    path: str
    arrays: dict
    params: dict
    dropouts: list
    info: dict
    corrupt: bool = False
    warnings: list = field(default_factory=list)

    @property
    def counts(self) -> dict:
        """``topic`` or ``topic[multi_id]`` -> number of messages."""
        return {_label(t, i, self.instances(t)): len(a) for (t, i), a in self.arrays.items()}

    def instances(self, topic: str) -> list:
        """The multi_ids logged for ``topic``, sorted."""
        return sorted(i for t, i in self.arrays if t == topic)

    def messages(self, topic: str, multi_id: int = 0) -> np.ndarray:
        """Every message of ``topic`` instance ``multi_id`` (an empty array when absent)."""
        return self.arrays.get((topic, multi_id), np.empty(0, dtype=[("timestamp", np.uint64)]))


def _label(topic, multi_id, instances):
    return topic if instances == [0] else f"{topic}[{multi_id}]"


def _structured(data: dict) -> np.ndarray:
    """pyulog's dict of equal-length arrays -> one structured array (fields in its order)."""
    names = list(data)
    arr = np.empty(len(data[names[0]]), dtype=[(n, data[n].dtype) for n in names])
    for n in names:
        arr[n] = data[n]
    return arr


def _load(path, topics):
    """(pyulog's ULog of ``path``, the lines pyulog printed while parsing it).

    pyulog reports damage with ``print`` ("Warning: no subscription found for message id
    ..."), on stdout, which is where ``driftkf inspect --json`` writes its JSON: the prints
    are captured here and become warnings (:func:`_printed_warnings`). The capture swaps
    ``sys.stdout`` for the whole process while pyulog parses, so another thread's prints in
    that time are caught too; driftkf reads logs in parallel in processes, not threads.
    """
    printed = io.StringIO()
    try:
        with contextlib.redirect_stdout(printed):
            ulog = ULog(path, message_name_filter_list=None if topics is None else list(topics))
        return ulog, printed.getvalue().splitlines()
    except MemoryError:
        raise
    except Exception as exc:
        # the file was opened and its magic read just before, so this is damage, not I/O:
        # pyulog raises ULogException, struct.error, IndexError, even OSError (a seek before
        # the start) on corrupt definitions
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise LogError(f"{path}: not a readable ULog file ({msg})") from None


_NUMBER = re.compile(r"\d+")


def _printed_warnings(lines):
    """pyulog's printed lines as warnings: one per kind of line (lines that differ only in
    their numbers, such as the message id or file offset, are one kind), the first of each
    kind with the count of the others, in the order printed."""
    kinds: dict[str, list[str]] = {}
    for line in lines:
        line = line.strip()
        if line:
            kinds.setdefault(_NUMBER.sub("#", line), []).append(line)
    return [
        f"pyulog: {same[0]}" + (f" (and {len(same) - 1} more like it)" if len(same) > 1 else "")
        for same in kinds.values()
    ]


def _final_params(ulog):
    """(name -> value at the end of the log, number of parameters left out): a damaged
    parameter definition leaves pyulog a value of an unknown type (bytes), which is not
    a parameter value."""
    params = dict(ulog.initial_parameters)
    for _, name, value in ulog.changed_parameters:
        params[name] = value
    numeric = {
        k: v
        for k, v in params.items()
        if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
    }
    return numeric, len(params) - len(numeric)


def decode_ulog(path: StrPath, topics: Sequence[str] | None = TOPICS) -> ULogFile:
    """Decode the ``topics`` of a ULog file (all topics with ``topics=None``).

    Raises
    ------
    LogError
        Not a ULog file, or damaged beyond what pyulog can resync over.
    """
    path = os.fspath(path)
    with open(path, "rb") as fh:
        if not looks_like_ulog(fh.read(len(ULOG_MAGIC))):
            raise LogError(f"{path}: not a ULog file (no ULog magic)")
    ulog, printed = _load(path, topics)
    arrays, warnings = {}, _printed_warnings(printed)
    for d in ulog.data_list:
        if not d.data or len(d.data.get("timestamp", ())) == 0:
            continue
        arrays[(d.name, int(d.multi_id))] = _structured(d.data)
    dropouts = [(float(m.timestamp), float(m.duration)) for m in ulog.dropouts]
    if dropouts:
        lost = sum(d for _, d in dropouts)
        warnings.append(f"{len(dropouts)} logger dropout(s), {lost:.0f} ms of data lost")
    if ulog.file_corruption:
        warnings.append("corrupt data skipped (pyulog resynchronised past it)")
    params, bad_params = _final_params(ulog)
    if bad_params:
        warnings.append(f"{bad_params} parameter(s) with a damaged definition left out")
    return ULogFile(
        path=path,
        arrays=arrays,
        params=params,
        dropouts=dropouts,
        info=dict(ulog.msg_info_dict),
        corrupt=bool(ulog.file_corruption),
        warnings=warnings,
    )


def rewrite_ulog(src: StrPath, dst: StrPath, replacements: dict) -> dict:
    """Write a copy of ULog ``src`` to ``dst`` with some fields' values replaced.

    Parameters
    ----------
    src, dst : path-like
        ``dst`` is written directly (use :func:`driftkf._output.atomic_path` around it).
    replacements : dict
        ``(topic, multi_id, field)`` -> full column of new values (float64), one per message
        of that data set. Values are stored in the field's own type (float32 for gyro fields).

    Returns
    -------
    dict
        The same keys -> the values as stored (float64 of the field's type), so a caller can
        report the correction actually applied.

    Notes
    -----
    The whole log is read and written by pyulog (``ULog.write_ulog``): every other message,
    parameter, info and logged string round-trips as pyulog reads it; the byte layout may
    differ from the input's (pyulog re-serialises the data section in timestamp order).
    """
    # what pyulog prints parsing the source was reported when it was read (decode_ulog)
    ulog, _ = _load(os.fspath(src), None)
    sets = {(d.name, int(d.multi_id)): d for d in ulog.data_list}
    stored = {}
    for (topic, multi_id, fname), values in replacements.items():
        d = sets.get((topic, multi_id))
        if d is None or fname not in d.data:
            raise LogError(f"{src}: no field {topic}[{multi_id}].{fname} to replace")
        old = d.data[fname]
        values = np.asarray(values, np.float64)
        if values.shape != old.shape:
            raise LogError(
                f"{topic}[{multi_id}].{fname}: {values.size} values for {old.size} messages"
            )
        new = values.astype(old.dtype)
        d.data[fname] = new
        stored[(topic, multi_id, fname)] = new.astype(np.float64)
    try:
        ulog.write_ulog(os.fspath(dst))
    except struct.error as exc:
        raise LogError(f"{src}: pyulog cannot re-encode this log ({exc})") from None
    return stored
