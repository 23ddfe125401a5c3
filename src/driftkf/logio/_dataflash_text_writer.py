"""A copy of a text DataFlash log (``.log``) with some numeric columns replaced.

Only the bytes of the replaced fields change: every other line, and every other field of a
changed line (its blanks, delimiter, line break included), is copied byte for byte. A field
whose new value reads back as the value it already holds keeps its bytes too, so the copy
differs from the input exactly where a value changed.

Number formatting follows the input's, column by column: the precision of a column is the
largest number of significant digits among its fields; a column written at double precision
(16 or more digits: Python's shortest round-trip ``repr``, as pymavlink dumps write it) gets the
``repr`` of the value as it is stored (a float32 column: the float32 widened to a double, so
that it reads back exactly), any other the ``%g`` format with that many digits (``%.7g`` for
ArduPilot-style dumps). The value stored is then the text read back as the text reader reads
it (Python's ``float``, cast to the column's type), returned so that callers can report the
drift actually applied.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .._errors import LogError
from .._output import atomic_path
from ._dataflash import _column_layouts, _refuse_writing_over_input
from ._dataflash_text import decode_dataflash_text_data

__all__ = [
    "TextEdits",
    "plan_dataflash_text",
    "write_dataflash_text",
    "rewrite_dataflash_text",
]

_REPR_DIGITS = 16  # a column with this many significant digits is written by repr


def _significant_digits(field):
    """Significant digits of a numeric text field (0 for ``nan``, ``inf``, zero)."""
    s = field.strip().lstrip("+-")
    mantissa = s.replace("E", "e").split("e")[0]
    digits = mantissa.replace(".", "").lstrip("0")
    return len(digits) if digits.isdigit() else 0


def _formatter(fields, dtype):
    """Function value -> text of one field, in the formatting of ``fields`` (the column's
    fields in the input, str) for values of ``dtype``."""
    if dtype.kind in "iu":
        return lambda v: str(int(v))
    digits = max((_significant_digits(f) for f in fields), default=0)
    if digits == 0 or digits >= _REPR_DIGITS:  # (a column of zeros: no precision to copy)
        return lambda v: repr(float(dtype.type(v)))
    return lambda v: f"{float(v):.{digits}g}"


def _field_spans(raw, offsets, index, delimiter):
    """(start, end) byte range of field ``index`` (0: the first after the name) of the lines at
    ``offsets``; the last field of a line ends before its ``\\r\\n`` or ``\\n``."""
    delim = delimiter.encode()
    spans = np.empty((len(offsets), 2), np.int64)
    for r, off in enumerate(offsets.tolist()):
        end = raw.find(b"\n", off)
        end = len(raw) if end < 0 else end
        if end > off and raw[end - 1 : end] == b"\r":
            end -= 1
        pos = off
        for _ in range(index + 1):
            pos = raw.index(delim, pos, end) + len(delim)
        stop = raw.find(delim, pos, end)
        spans[r] = pos, end if stop < 0 else stop
    return spans


def _stored_as(text, dtype, label):
    """The value ``text`` reads back as, in ``dtype`` (as the text reader converts it)."""
    if dtype.kind in "iu":
        v = int(text)
        info = np.iinfo(dtype)
        if not info.min <= v <= info.max:
            raise LogError(f"{label}: {v} does not fit the column's type {dtype}")
        return dtype.type(v)
    return dtype.type(float(text))


def _column_edits(log, raw, name, col, values):
    """([(start, end, new bytes)], stored values aligned with ``log.messages(name)``)."""
    label = f"{name}.{col}"
    offs = log.offsets(name)
    if values.shape != (len(offs),):
        raise LogError(f"{label}: {values.shape} values for {len(offs)} messages")
    current = log.messages(name)[col]
    stored = current.astype(np.float64)
    edits = []
    for part, part_offs, part_col in _column_layouts(log, name, col):
        j = part.columns.index(part_col)
        if part.format[j] in "nNZa":
            raise LogError(f"{label}: string/array columns cannot be replaced")
        dtype = np.dtype(current.dtype)
        rows = np.searchsorted(offs, part_offs)
        spans = _field_spans(raw, part_offs, j, log.delimiter)
        fields = [raw[a:b].decode("utf-8", "replace") for a, b in spans.tolist()]
        fmt = _formatter(fields, dtype)
        for r, (a, b), v in zip(rows.tolist(), spans.tolist(), values[rows], strict=True):
            if dtype.kind in "iu":
                if not np.isfinite(v):
                    raise LogError(f"{label}: {v} cannot be stored in an integer column")
                v = round(float(v))
            text = fmt(v)
            new = _stored_as(text, dtype, label)
            old = current[r]
            if new == old or (new != new and old != old):  # (NaN stays NaN: no change)
                continue
            edits.append((a, b, text.encode()))
            stored[r] = new
    return edits, stored


@dataclass(frozen=True)
class TextEdits:
    """The edits of a text DataFlash copy, worked out by :func:`plan_dataflash_text`.

    Attributes
    ----------
    edits : tuple of (start, end, bytes)
        In byte order: the byte range of each replaced field of the input and its new text.
    stored : dict
        ``(message name, column) -> float64 values`` as the copy holds them (read back as
        the text reader reads them), aligned as the replacements.
    """

    edits: tuple
    stored: dict


def plan_dataflash_text(src_path, replacements) -> TextEdits:
    """Work out the edits of a copy of a text DataFlash log (nothing is written).

    Parameters
    ----------
    src_path : str or path-like
        The text log (never modified).
    replacements : dict
        ``(message name, column) -> values``: one new value per message of that name, aligned
        with ``decode_dataflash_text(src_path).messages(name)`` (the rows of
        ``read_log(src_path).messages(name)``), in the column's logged units (rad/s for
        ``IMU.GyrX``).

    Returns
    -------
    TextEdits
        What :func:`write_dataflash_text` writes, and the values the copy stores.

    Raises
    ------
    LogError
        The source is not a text DataFlash log, a message or column is unknown or not
        numeric, a values array does not have one value per message, or a value does not fit
        an integer column.
    """
    src_path = os.fspath(src_path)
    with open(src_path, "rb") as fh:
        raw = fh.read()
    log = decode_dataflash_text_data(raw, src_path)
    edits, stored = [], {}
    for key, values in replacements.items():
        try:
            name, col = key
        except (TypeError, ValueError):
            raise LogError(f"replacement key {key!r} is not (message name, column)") from None
        f = log.formats.get(name)
        if f is None or col not in f.columns:
            raise LogError(f"{name}.{col}: no such message column in {src_path}")
        col_edits, stored[key] = _column_edits(
            log, raw, name, col, np.asarray(values, dtype=np.float64)
        )
        edits += col_edits
    edits.sort()
    return TextEdits(tuple(edits), stored)


def write_dataflash_text(src_path, dst_path, plan: TextEdits, *, force=False) -> None:
    """Write the copy of text log ``src_path`` that ``plan`` describes, atomically.

    Every byte outside the edited fields is the input's.

    Raises
    ------
    LogError
        ``dst_path`` names the input (through a symbolic or hard link too).
    OutputExistsError
        ``dst_path`` exists and ``force`` is false.
    """
    src_path, dst_path = os.fspath(src_path), os.fspath(dst_path)
    _refuse_writing_over_input(dst_path, src_path, "rewrite_dataflash_text: ")
    with open(src_path, "rb") as fh:
        raw = fh.read()
    pieces, pos = [], 0
    for a, b, text in plan.edits:
        pieces += [raw[pos:a], text]
        pos = b
    pieces.append(raw[pos:])
    with atomic_path(dst_path, force=force) as tmp, open(tmp, "wb") as fh:
        fh.write(b"".join(pieces))


def rewrite_dataflash_text(src_path, dst_path, replacements, *, force=False):
    """Write a copy of a text DataFlash log with some numeric columns replaced.

    :func:`plan_dataflash_text` then :func:`write_dataflash_text`.

    Parameters
    ----------
    src_path : str or path-like
        The text log to copy (never modified).
    dst_path : str or path-like
        Where to write the copy (atomically).
    replacements : dict
        ``(message name, column) -> values``: one new value per message of that name, aligned
        with ``decode_dataflash_text(src_path).messages(name)`` (the rows of
        ``read_log(src_path).messages(name)``), in the column's logged units (rad/s for
        ``IMU.GyrX``).
    force : bool
        Overwrite an existing ``dst_path``.

    Returns
    -------
    dict
        ``(message name, column) -> float64 values`` as the copy holds them (read back as
        the text reader reads them), aligned as ``replacements``.

    Raises
    ------
    LogError
        The source is not a text DataFlash log, a message or column is unknown or not
        numeric, a values array does not have one value per message, or a value does not fit
        an integer column; or ``dst_path`` is the input.
    OutputExistsError
        ``dst_path`` exists and ``force`` is false.
    """
    plan = plan_dataflash_text(src_path, replacements)
    write_dataflash_text(src_path, dst_path, plan, force=force)
    return plan.stored
