"""Text DataFlash (.log) decoder: ``NAME, v1, v2, ...`` lines -> numpy structured arrays.

A text log is what ArduPilot's tools write when a DataFlash log is dumped as text: one message a
line, its type name first, then its fields joined by ``", "`` (or ``","``), the message types
declared by ``FMT`` lines (``FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format,Columns``). The
file is read once as bytes; one numba pass over them (:func:`_scan_lines`) finds each line's
range, first comma, comma count and name, and a counting sort groups the lines by message name
(:func:`_group_keys`); each type's lines are parsed at once into a structured array with the
dtype the FMT format chars imply (as the binary decoder, :mod:`driftkf.logio._dataflash`): by
pyarrow's CSV reader on the type's fields (:func:`_fast_parse`) when every line of the type is
plainly well formed, else line by line (:func:`_parse_lines`: one split per line, Python's
``float``/``int`` per field, as pymavlink converts a text field), which is the reference the
fast path is tested against and the one that skips and counts bad lines. The values in a text
log are already scaled (a ``c`` field is written divided by 100): pymavlink's ``DFReader_text``
builds its messages with ``apply_multiplier=False``, and nothing is multiplied here either.
Everything downstream (channels, references, parameters) is the binary path's, through the same
:class:`DataFlashTextLog` interface as :class:`~driftkf.logio._dataflash.DataFlashLog`.

As pymavlink: a line is split by the delimiter of the first ``FMT`` line; a message before the
FMT line of its type, or of an unknown type, is skipped; fields beyond the format are ignored; a
line is read with the last FMT line of its name before it, so a second FMT line with another
layout keeps the lines of both definitions (one array, merged columns, as the binary decoder's
:func:`~driftkf.logio._dataflash.merged_format`); a UTF-8 byte order mark before the first line
is skipped. Beyond pymavlink (which converts lazily and fails on access): a line with too few
fields, a field that does not parse as its type (or is out of its integer range) is skipped and
counted in the warnings; an FMT line with an invalid name or format chars is ignored.
Array fields (``a``: int16[32], the batch samples of ISBD) are read in the form Mission Planner
writes them, ``[v1 v2 ... v32]`` (32 integers, blank-separated, in brackets: one field, which
pymavlink's ``DFReader_text`` returns as that string); a line whose array is not of that form is
skipped and counted as a bad value.

References
----------
.. [1] pymavlink, ``DFReader.py`` (``DFReader_text``, ``DFMessage``).
.. [2] ArduPilot, "Onboard log (DataFlash) format", libraries/AP_Logger/LogStructure.h.
"""

from __future__ import annotations

import functools
import os
from typing import TYPE_CHECKING

import numba
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pcsv

from .._errors import LogError

if TYPE_CHECKING:
    from .._output import StrPath

from ._dataflash import (
    FORMAT_CHARS,
    DFFormat,
    _layout_key,
    _unique_columns,
    apply_units,
    group_layouts,
    merge_values,
    refresh_merged_units,
    same_layout,
)

__all__ = [
    "DataFlashTextLog",
    "decode_dataflash_text",
    "decode_dataflash_text_data",
    "looks_like_dataflash_text",
]

_FMT_COLUMNS = "Type,Length,Name,Format,Columns"
_BOM = b"\xef\xbb\xbf"  # UTF-8 byte order mark: some editors and Windows tools write one
_STRING_CHARS = "nNZ"
_SLOW_CHARS = _STRING_CHARS + "a"  # types read line by line (no numeric CSV form)


def looks_like_dataflash_text(head):
    """True when the first non-empty line of ``head`` (bytes, after a UTF-8 byte order mark)
    starts with ``FMT,``."""
    head = bytes(head)
    if head.startswith(_BOM):
        head = head[len(_BOM) :]
    for line in head.splitlines():
        line = line.strip()
        if line:
            return line.startswith(b"FMT,")
    return False


def _parse_array_column(strings, dt):
    """(values, bad mask) for a column of array fields ``[v1 v2 ... vk]`` into the subarray
    dtype ``dt`` (``a``: int16, k = 32): Python's ``int`` per element, as for an ``h`` field;
    a field not of that form, or with an element out of range, is bad."""
    base, shape = dt.subdtype
    k = shape[0]
    info = np.iinfo(base)
    out = np.zeros((len(strings), k), base)
    bad = np.zeros(len(strings), bool)
    for i, s in enumerate(strings):
        s = s.strip()
        parts = s[1:-1].split() if s.startswith("[") and s.endswith("]") else []
        try:
            vals = [int(v) for v in parts]
        except ValueError:
            vals = []
        if len(vals) != k or not all(info.min <= v <= info.max for v in vals):
            bad[i] = True
            continue
        out[i] = vals
    return out, bad


def _parse_column(strings, dt):
    """(values, bad mask) for one column of field strings converted to dtype ``dt``."""
    n = len(strings)
    bad = np.zeros(n, bool)
    if dt.subdtype is not None:
        return _parse_array_column(strings, dt)
    if dt.kind == "S":
        vals = np.array([s.strip().encode("utf-8", "replace") for s in strings], dtype=dt)
        return vals, bad
    # Python's float/int, as pymavlink's text messages convert their fields (and faster
    # than numpy's string casts); they accept surrounding blanks
    try:
        if dt.kind == "f":
            return np.array(list(map(float, strings)), np.float64).astype(dt), bad
        wide = np.array(list(map(int, strings)), np.int64 if dt.kind == "i" else np.uint64)
        info = np.iinfo(dt)
        bad = (wide < info.min) | (wide > info.max)
        return wide.astype(dt), bad
    except (ValueError, OverflowError, TypeError):
        pass
    # slow path, only for a column holding a bad field: find which
    out = np.zeros(n, dt)
    conv = float if dt.kind == "f" else int
    info = None if dt.kind == "f" else np.iinfo(dt)
    for i, s in enumerate(strings):
        try:
            v = conv(s)
        except (ValueError, OverflowError):
            bad[i] = True
            continue
        if info is not None and not info.min <= v <= info.max:
            bad[i] = True
            continue
        out[i] = v
    return out, bad


def _parse_fmt_fields(fields, delimiter):
    """DFFormat from the fields of an FMT line (name removed), or None when invalid."""
    got = _fmt_line(tuple(fields), delimiter)
    if got is None:
        return None
    mtype, name, length, fmtstr, columns = got
    return DFFormat(
        type=mtype,
        name=name,
        length=length,
        format=fmtstr,
        columns=list(columns),
    )


@functools.lru_cache(maxsize=4096)
def _fmt_line(fields, delimiter):
    """(type, name, length, format, columns) of an FMT line's fields, or None (cached: logs
    of one firmware repeat the same FMT lines)."""
    fields = list(fields)
    if len(fields) == 4 and fields[-1] == ",":
        fields = fields[:3] + ["", ""]  # an empty format and columns (pymavlink's rule)
    if len(fields) < 5:
        return None
    if delimiter == ",":
        # the Columns field holds commas itself
        fields = fields[:4] + [",".join(fields[4:])]
    try:
        mtype, length = int(fields[0]), int(fields[1])
    except ValueError:
        return None
    name, fmtstr, cols = fields[2].strip(), fields[3].strip(), fields[4].strip()
    if name == "FMT" and cols == "Type,Length,Name,Format":
        cols = _FMT_COLUMNS  # some text logs lack the Columns column (as pymavlink)
    if not name or not (name.isascii() and name.isprintable()) or "," in name:
        return None
    if not fmtstr.isascii() or any(ch not in FORMAT_CHARS for ch in fmtstr):
        return None
    names = [] if cols == "" else cols.split(",")
    return mtype, name, length, fmtstr, tuple(_unique_columns(names, len(fmtstr)))


class DataFlashTextLog:
    """A text DataFlash log decoded once; the interface of
    :class:`~driftkf.logio._dataflash.DataFlashLog`, so the reader's channel code is shared.

    Arrays hold the values as written (already scaled), so :meth:`raw`, :meth:`select` and
    :meth:`messages` give the same values and :meth:`scaled` multiplies nothing. ``offsets``
    are the byte offsets of the lines, in file order.

    Attributes
    ----------
    path : str
    size : int
    formats : dict
        Message name -> DFFormat (a merged
        format, with ``layouts``, for a name with several layouts).
    counts : dict
        Message name -> number of messages decoded.
    skipped_lines : int
        Non-empty lines not decoded (garbage, unknown type, too few fields, bad values).
    skipped_bytes : int
        Bytes of those lines.
    warnings : list of str
    delimiter : str
        ``", "`` or ``","``: what separates the fields (as the first FMT line has it).
    """

    is_text = True

    def __init__(
        self,
        path: StrPath,
        size: int,
        formats: dict[str, DFFormat],
        arrays: dict[str, np.ndarray],
        offsets: dict[str, np.ndarray],
        skipped_lines: int,
        skipped_bytes: int,
        warnings: list[str],
        delimiter: str = ", ",
        layouts: dict[str, list] | None = None,
    ) -> None:
        self.path = os.fspath(path)
        self.size = int(size)
        self.formats = formats
        self._arrays = arrays
        self._offsets = offsets
        self.counts = {name: int(len(a)) for name, a in arrays.items() if len(a)}
        self.skipped_lines = int(skipped_lines)
        self.skipped_bytes = int(skipped_bytes)
        self.warnings = list(warnings)
        self.delimiter = delimiter
        self._layouts = dict(layouts or {})

    @property
    def names(self) -> list[str]:
        return sorted(self.counts)

    def offsets(self, name: str) -> np.ndarray:
        return self._offsets.get(name, np.empty(0, np.int64))

    def layouts(self, name: str) -> list:
        """[(DFFormat, offsets)] of each layout ``name`` is read under (several after a
        second FMT line with another layout), in file order of their first line."""
        parts = self._layouts.get(name)
        if parts is not None:
            return list(parts)
        f = self.formats.get(name)
        return [] if f is None else [(f, self.offsets(name))]

    def messages(self, name: str) -> np.ndarray:
        """Messages ``name`` as a structured array (values as written; empty if unknown)."""
        a = self._arrays.get(name)
        if a is not None:
            return a
        f = self.formats.get(name)
        return np.empty(0, dtype=[] if f is None else f.value_dtype)

    def raw(self, name: str, limit: int | None = None) -> np.ndarray:
        a = self.messages(name)
        return a if limit is None else a[:limit]

    def select(self, name: str, rows: np.ndarray | None = None) -> np.ndarray:
        if name not in self.formats:
            raise LogError(f"{self.path}: no message {name}")
        a = self.messages(name)
        return a if rows is None else a[rows]

    def scaled(self, name: str, block: np.ndarray, col: str) -> np.ndarray:
        return block[col]  # text values are already scaled

    def column(self, name: str, col: str, rows: np.ndarray | None = None) -> np.ndarray:
        f = self.formats.get(name)
        if f is None or col not in f.columns:
            raise LogError(f"{self.path}: no column {name}.{col}")
        v = self.messages(name)[col]
        return v if rows is None else v[rows]

    def message_counts(self) -> dict[str, int]:
        return dict(self.counts)

    def close(self) -> None:
        self._arrays = {}


class _Lines:
    """The lines of a text log as str, decoded on access (most lines never are: the fast path
    reads their bytes); ``starts``/``ends``: byte range of each line in ``raw``, its newline
    excluded."""

    def __init__(self, raw, starts, ends):
        self._raw, self._starts, self._ends = raw, starts, ends

    def __len__(self):
        return len(self._starts)

    def __getitem__(self, i):
        # only the line break is cut: a trailing ", " is an empty last (string) field
        part = self._raw[self._starts[i] : self._ends[i]]
        return part.decode("utf-8", "replace").lstrip().rstrip("\r\n")


_KEY_BYTES = 7  # message names are at most 4 characters; longer ones take the slow path
_BARE_COMMA, _HEX_MARK = 1, 2  # per-line flags of _scan_lines
_NEWLINE, _COMMA, _HEX = 1, 2, 3  # byte classes of _scan_lines
_BYTE_CLASS = np.zeros(256, np.uint8)
_BYTE_CLASS[[10, 44, 88, 120]] = [_NEWLINE, _COMMA, _HEX, _HEX]


@numba.njit(cache=True, nogil=True)
def _count_newlines(body):
    """Number of ``\\n`` bytes (a loop LLVM vectorises: faster than ``bytes.count``)."""
    n = 0
    for c in body:
        n += c == 10
    return n


@numba.njit(cache=True, nogil=True)
def _close_line(body, line, start, end, first, count, flag, out):
    """Store line ``line`` (bytes ``start:end``) in ``out``; its key (the bytes of its name,
    and the name's length in the top byte) when its name is plain: a first comma, 1 to
    _KEY_BYTES bytes before it, the first of them printable ASCII (not a blank)."""
    starts, ends, first_comma, ncommas, flags, key = out
    starts[line] = start
    ends[line] = end
    first_comma[line] = first
    ncommas[line] = count
    flags[line] = flag
    k = np.uint64(0)
    if first > start and first - start <= _KEY_BYTES and 32 < body[start] < 127:
        for j in range(first - start):
            k |= np.uint64(body[start + j]) << np.uint64(8 * j)
        k |= np.uint64(first - start) << np.uint64(8 * _KEY_BYTES)
    key[line] = k


@numba.njit(cache=True, nogil=True)
def _scan_lines(body, byte_class, out):
    """One pass over the bytes: per line its byte range, first comma (-1: none), number of
    commas, flags (_BARE_COMMA: a comma not followed by a blank; _HEX_MARK: an ``x`` or ``X``
    after the first comma, as in ``0x10``, which pyarrow reads as an integer and Python's
    ``int`` does not) and name key (0: not a plain name). ``out`` holds one entry per line
    (newlines + 1)."""
    n = len(body)
    line, start, first, count, flag = 0, 0, -1, 0, 0
    for i in range(n):
        k = byte_class[body[i]]
        if k == 0:
            continue
        if k == _NEWLINE:
            _close_line(body, line, start, i, first, count, flag, out)
            line += 1
            start, first, count, flag = i + 1, -1, 0, 0
        elif k == _COMMA:
            if first < 0:
                first = i
            count += 1
            if i + 1 >= n or body[i + 1] != 32:
                flag |= _BARE_COMMA
        elif first >= 0:
            flag |= _HEX_MARK
    _close_line(body, line, start, n, first, count, flag, out)


@numba.njit(cache=True, nogil=True)
def _group_keys(key):
    """(order, bounds, keys): the lines with a nonzero key grouped by key, in file order
    within a group (group g is ``order[bounds[g]:bounds[g + 1]]``), the groups in order of
    first appearance; a counting sort through a small open-addressing table."""
    size = 1 << 12  # a log has some tens of message names
    table_key = np.zeros(size, np.uint64)
    table_id = np.full(size, -1, np.int64)
    ids = np.full(len(key), -1, np.int64)
    keys = np.zeros(size, np.uint64)
    counts = np.zeros(size + 1, np.int64)
    n_ids = 0
    for i in range(len(key)):
        k = key[i]
        if k == 0:
            continue
        h = (k * np.uint64(0x9E3779B97F4A7C15)) >> np.uint64(52)
        slot = np.int64(h) & (size - 1)
        while table_id[slot] >= 0 and table_key[slot] != k:
            slot = (slot + 1) & (size - 1)
        if table_id[slot] < 0:
            if n_ids == size // 2:  # too many distinct names for the table: give up
                return np.empty(0, np.int64), np.zeros(1, np.int64), keys[:0], False
            table_key[slot] = k
            table_id[slot] = n_ids
            keys[n_ids] = k
            n_ids += 1
        ids[i] = table_id[slot]
        counts[table_id[slot] + 1] += 1
    bounds = np.cumsum(counts[: n_ids + 1])
    fill = bounds[:n_ids].copy()
    order = np.empty(bounds[n_ids], np.int64)
    for i in range(len(key)):
        g = ids[i]
        if g >= 0:
            order[fill[g]] = i
            fill[g] += 1
    return order, bounds, keys[:n_ids], True


class _Index:
    """Byte positions of the lines of a text log, their first commas and name keys, from one
    pass.

    Attributes
    ----------
    arr : ndarray of uint8
        The bytes.
    starts, ends : ndarray of int64
        Byte range of each line (its newline excluded).
    first_comma : ndarray of int64
        Per line, the position of its first comma (-1: none).
    ncommas : ndarray of int32
        Per line, its number of commas.
    flags : ndarray of uint8
        Per line, _BARE_COMMA (a comma not followed by a blank) and _HEX_MARK (an ``x``/``X``
        after its first comma).
    key : ndarray of uint64
        Per line, its name's bytes and length (0: not a plain name, see _close_line).
    """

    def __init__(self, raw):
        self.arr = body = np.frombuffer(raw, np.uint8)
        n = _count_newlines(body) + 1
        self.starts = np.empty(n, np.int64)
        self.ends = np.empty(n, np.int64)
        self.first_comma = np.empty(n, np.int64)
        self.ncommas = np.empty(n, np.int32)
        flags = np.empty(n, np.uint8)
        self.key = np.empty(n, np.uint64)
        out = (self.starts, self.ends, self.first_comma, self.ncommas, flags, self.key)
        _scan_lines(body, _BYTE_CLASS, out)
        self.flags = flags

    #: per delimiter, the flags that keep a line off the fast path (a bare comma is one only
    #: for the ``", "`` delimiter)
    odd_flags = {", ": _BARE_COMMA | _HEX_MARK, ",": _HEX_MARK}


def _key_name(key):
    """The message name a _close_line key packs."""
    raw_key = np.array([key], np.uint64).view(np.uint8)
    return bytes(raw_key[: raw_key[_KEY_BYTES]]).decode("utf-8", "replace")


def _group_lines(ix, lines):
    """(message name -> line numbers, sorted; line numbers of the non-empty lines).

    A name is the text before a line's first comma (after leading blanks). Lines with a plain
    name (see _close_line) are grouped by their key at once; the others (blank-led, no comma,
    long or non-ASCII names) one by one in Python."""
    plain = ix.key != 0
    order, bounds, keys, ok = _group_keys(ix.key)
    if not ok:  # thousands of distinct names: garbage; every line the Python way
        plain[:] = False
    groups = {}
    for g in range(len(keys) if ok else 0):
        groups.setdefault(_key_name(keys[g]), []).append(order[bounds[g] : bounds[g + 1]])
    odd = [i for i in np.flatnonzero(~plain).tolist() if lines[i].strip()]
    for i in odd:
        groups.setdefault(lines[i].partition(",")[0], []).append(np.array([i], np.int64))
    groups = {k: np.sort(np.concatenate(v)) if len(v) > 1 else v[0] for k, v in groups.items()}
    rows = np.flatnonzero(plain)
    nonempty = np.sort(np.concatenate((rows, np.asarray(odd, np.int64)))) if odd else rows
    return groups, nonempty


def _fast_parse(f, piece, ix, data, delimiter):
    """(values, ``piece``) of the lines ``piece`` under ``f`` parsed at once, or None when any
    of them is not plainly well formed (the per-line path then reads them, and counts).

    The fields of the lines (after each name) are gathered into one CSV text with pyarrow
    (a ``take`` on a zero-copy string array whose even values are those fields) and read by
    pyarrow's multi-threaded CSV reader with the column types of ``f``. Plainly well formed:
    numeric fields only, exactly one comma before each field, each comma followed by a blank
    (for the ``", "`` delimiter), no ``x``/``X`` among the fields (pyarrow reads ``0x10`` as
    an integer, Python's ``int`` does not), every field read by pyarrow (no nulls: an empty
    field or ``NaN`` is a value or an error, never null), integers in their range. What
    pyarrow reads then is what Python's ``float``/``int`` read (both accept surrounding
    blanks, ``nan``, ``inf``, ``+5``, ``05``; pyarrow's float grammar is a subset of
    Python's)."""
    n = len(f.format)
    if n == 0 or not len(piece) or any(ch in _SLOW_CHARS for ch in f.format):
        return None
    if not np.all(ix.ncommas[piece] == n) or np.any(ix.flags[piece] & ix.odd_flags[delimiter]):
        return None
    m = len(piece)
    bounds = np.empty((m, 2), np.int64)
    bounds[:, 0] = ix.first_comma[piece] + 1  # just after the name
    bounds[:, 1] = np.minimum(ix.ends[piece] + 1, len(ix.arr))  # with its newline
    # value 2k is line k's fields, value 2k + 1 the next name (or other lines)
    lines = pa.LargeStringArray.from_buffers(2 * m - 1, pa.py_buffer(bounds.ravel()), data)
    text = pc.take(lines, np.arange(0, 2 * m - 1, 2))
    size = int(np.frombuffer(text.buffers()[1], np.int64, m + 1, text.offset * 8)[-1])
    dt = f.value_dtype
    names = [f"c{j}" for j in range(n)]
    types = {
        c: pa.float64()
        if dt[col].kind == "f"
        else pa.int64()
        if dt[col].kind == "i"
        else pa.uint64()
        for c, col in zip(names, f.columns, strict=True)
    }
    try:
        table = pcsv.read_csv(
            pa.BufferReader(text.buffers()[2].slice(0, size)),
            read_options=pcsv.ReadOptions(column_names=names),
            parse_options=pcsv.ParseOptions(quote_char=False, newlines_in_values=False),
            convert_options=pcsv.ConvertOptions(
                column_types=types,
                null_values=[],
                strings_can_be_null=False,
                quoted_strings_can_be_null=False,
            ),
        )
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
        return None
    if table.num_rows != m or table.num_columns != n:
        return None
    out = np.empty(m, dt)
    for c, col in zip(names, f.columns, strict=True):
        chunked = table.column(c)
        if chunked.null_count:
            return None
        cdt = dt[col]
        if cdt.kind != "f" and cdt.itemsize < 8:  # (64-bit ones were parsed as their type)
            info = np.iinfo(cdt)
            lo, hi = pc.min_max(chunked).values()
            if lo.as_py() < info.min or hi.as_py() > info.max:
                return None
        # chunk by chunk (no concatenated copy); the assignment casts float64 to float32
        # as astype does
        dst, at = out[col], 0
        for chunk in chunked.chunks:
            dst[at : at + len(chunk)] = chunk.to_numpy()
            at += len(chunk)
    return out, piece


class _Counts:
    """Lines rejected while parsing, by reason."""

    def __init__(self):
        self.short = 0
        self.nonnumeric = 0


def _parse_lines(name, f, idx, lines, delimiter, counts):
    """(values, kept line numbers) of the lines ``idx`` of message ``name`` under ``f``."""
    n = len(f.format)
    kept, keep, flat = [], [], []
    for i in idx:
        line = lines[i]
        if name == "FMT" and delimiter == ",":  # the Columns field holds commas
            fields = line.split(delimiter)
            if len(fields) < n + 1:
                counts.short += 1
                continue
            flat += fields[:5] + [",".join(fields[5:])]
            kept.append(line)
            keep.append(i)
            continue
        k = line.count(delimiter)
        if k < n:
            counts.short += 1
            continue
        if k > n:  # fields beyond the format are ignored, as pymavlink ignores them
            line = delimiter.join(line.split(delimiter, n + 1)[: n + 1])
        kept.append(line)
        keep.append(i)
    # every kept line has exactly n delimiters: one join and one split give all the
    # fields, column j at j + 1, j + 1 + (n + 1), ...
    if not flat and n:
        flat = delimiter.join(kept).split(delimiter)
    dt = f.value_dtype
    out = np.zeros(len(kept), dt)
    bad = np.zeros(len(kept), bool)
    if kept:
        for j, col in enumerate(f.columns):
            vals, b = _parse_column(flat[j + 1 :: n + 1], dt[col])
            out[col] = vals
            bad |= b
    counts.nonnumeric += int(np.count_nonzero(bad))
    return out[~bad], np.asarray(keep, np.int64)[~bad]


def _definitions(groups, lines, delimiter, warnings):
    """(name -> [(line number, DFFormat)] distinct definitions in file order, the FMT lines
    that parsed, invalid FMT lines)."""
    defs, fmt_lines, bad_fmt, redefined = {}, [], 0, []
    for i in groups.get("FMT", []):
        f = _parse_fmt_fields(lines[i].split(delimiter)[1:], delimiter)
        if f is None:
            bad_fmt += 1
            continue
        fmt_lines.append(i)
        lst = defs.setdefault(f.name, [])
        if not lst:
            lst.append((i, f))
        elif f.name != "FMT" and not same_layout(lst[-1][1], f):
            # (FMT lines are read by FMT's own rule, whatever a later FMT line says of FMT)
            redefined.append(f"{f.name} at line {i + 1}: {lst[-1][1].format!r} -> {f.format!r}")
            lst.append((i, f))
    if redefined:
        more = f" and {len(redefined) - 3} more" if len(redefined) > 3 else ""
        warnings.append(
            f"{len(redefined)} message type(s) redefined by a later FMT line "
            f"({'; '.join(redefined[:3])}{more})"
        )
    return defs, fmt_lines, bad_fmt


def decode_dataflash_text(path: StrPath) -> DataFlashTextLog:
    """Read a text DataFlash log into per-type structured arrays.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    DataFlashTextLog

    Raises
    ------
    LogError
        Empty file, a first non-empty line that is not ``FMT,...``, or no valid FMT line.
    """
    path = os.fspath(path)
    with open(path, "rb") as fh:
        raw = fh.read()
    return decode_dataflash_text_data(raw, path)


def decode_dataflash_text_data(raw, path="<bytes>", fast=True):
    """:func:`decode_dataflash_text` of bytes already in memory; ``path`` names them.

    ``fast``: read each message type's well-formed lines at once with numpy (the default);
    False reads every line one by one (the reference the fast path is tested against)."""
    raw = bytes(raw)
    size = len(raw)
    base = len(_BOM) if raw.startswith(_BOM) else 0  # as pymavlink, which starts at "FMT,"
    raw = raw[base:]
    if not raw[: 1 << 16].strip() and not raw.strip():  # (the whole file only when needed)
        raise LogError(f"{path}: empty file")
    if not looks_like_dataflash_text(raw[: 1 << 16]):
        raise LogError(f"{path}: not a text DataFlash log (no FMT line first)")
    ix = _Index(raw)
    lines = _Lines(raw, ix.starts, ix.ends)
    starts = ix.starts + base
    groups, nonempty = _group_lines(ix, lines)
    delimiter = ", " if lines[int(nonempty[0])].startswith("FMT, ") else ","

    warnings = []
    defs, fmt_lines, bad_fmt = _definitions(groups, lines, delimiter, warnings)
    if not fmt_lines:
        raise LogError(f"{path}: no valid FMT line in this text DataFlash log")
    if "FMT" not in defs:  # a log without FMT's own definition: pymavlink's built-in one
        defs["FMT"] = [(-1, DFFormat(0x80, "FMT", 89, "BBnNZ", _FMT_COLUMNS.split(",")))]
    defs["FMT"] = [(-1, defs["FMT"][0][1])]  # FMT lines define themselves

    counts = _Counts()
    data = pa.py_buffer(raw)
    parts, values = [], {}
    for name, idx in groups.items():
        if name not in defs:
            continue
        idx = np.asarray(fmt_lines if name == "FMT" else idx, np.int64)
        line_starts = np.array([i for i, _ in defs[name]], np.int64)
        # each line is read under the last definition before it (before the first, its type
        # is unknown); a definition's own FMT line is not one of its messages
        which = np.searchsorted(line_starts, idx, side="right") - 1
        for k, (_, f) in enumerate(defs[name]):
            piece = idx[which == k]
            got = _fast_parse(f, piece, ix, data, delimiter) if fast and name != "FMT" else None
            if got is None:
                got = _parse_lines(name, f, piece.tolist(), lines, delimiter, counts)
            vals, keep = got
            parts.append((f, starts[keep]))
            values.setdefault((name, _layout_key(f)), []).append(vals)
    names = group_layouts(parts, warnings)
    formats, arrays, offsets, layouts_of = {}, {}, {}, {}
    for name, (f, offs, layouts) in names.items():
        formats[name] = f
        if layouts:
            layouts_of[name] = list(layouts)
            vals = [np.concatenate(values[name, _layout_key(p)]) for p, _ in layouts]
            arrays[name], offsets[name] = merge_values(f, vals, [o for _, o in layouts])
        else:
            vals = values[name, _layout_key(f)]
            arrays[name] = vals[0] if len(vals) == 1 else np.concatenate(vals)  # (no copy)
            offsets[name] = offs
    used = sum(len(a) for a in arrays.values())

    skipped_lines = len(nonempty) - used
    skipped_bytes = 0
    if skipped_lines:
        used_rows = [np.searchsorted(starts, offsets[name]) for name in arrays]
        rest = np.setdiff1d(nonempty, np.concatenate(used_rows) if used_rows else [])
        skipped_bytes = sum(len(lines[i]) for i in rest.tolist())
        warnings.append(
            f"{skipped_lines} line(s) skipped ({counts.short} with too few fields, "
            f"{counts.nonnumeric} with bad values, {bad_fmt} invalid FMT, the "
            "others garbage or of unknown or undecoded types)"
        )
    last = int(nonempty[-1]) if len(nonempty) else -1
    got = offsets.get(lines[last].partition(",")[0]) if last >= 0 else None
    if not raw.endswith(b"\n") and got is not None and len(got) and got[-1] == starts[last]:
        warnings.append(
            "the last line has no line break (a truncated file?): its last field may be cut short"
        )
    if used == 0 or all(k == "FMT" for k in arrays if len(arrays[k])):
        raise LogError(f"{path}: no message decoded from this text DataFlash log")

    by_type = {}
    for lst in defs.values():
        for i, f in lst:
            by_type.setdefault(f.type, []).append((-1 if i < 0 else int(starts[i]), f))
    for lst in by_type.values():
        lst.sort(key=lambda it: it[0])
        lst[0] = (-1, lst[0][1])

    def decode(name):
        a = arrays.get(name)
        return (a, offsets[name]) if a is not None and len(a) else None

    apply_units(by_type, decode)
    for f in formats.values():
        if f.layouts:
            refresh_merged_units(f)
    return DataFlashTextLog(
        path,
        size,
        formats,
        arrays,
        offsets,
        skipped_lines,
        skipped_bytes,
        warnings,
        delimiter=delimiter,
        layouts=layouts_of,
    )
