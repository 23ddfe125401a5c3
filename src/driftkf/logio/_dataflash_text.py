"""Text DataFlash (.log) decoder: ``NAME, v1, v2, ...`` lines -> numpy structured arrays.

A text log is what ArduPilot's tools write when a DataFlash log is dumped as text: one message
a line, its type name first, then its fields joined by ``", "`` (or ``","``), the message types
declared by ``FMT`` lines (``FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format,Columns``). The
file is read once as bytes; numpy finds its line starts and commas and groups the lines by
message name; each type's lines are parsed at once into a structured array with the dtype the
FMT format chars imply (as the binary decoder, :mod:`driftkf.logio._dataflash`): by pyarrow's
CSV reader on the type's fields (:func:`_fast_parse`) when every line of the type is plainly
well formed, else line by line (:func:`_parse_lines`: one split per line, Python's
``float``/``int`` per field, as pymavlink converts a text field), which is the reference the
fast path is tested against and the one that skips and counts bad lines. The values in a text
log are already scaled (a ``c`` field is written divided by 100): pymavlink's
``DFReader_text`` builds its messages with ``apply_multiplier=False``, and nothing is
multiplied here either. Everything downstream (channels, references, parameters) is the
binary path's, through the same :class:`DataFlashTextLog`
interface as :class:`~driftkf.logio._dataflash.DataFlashLog`.

As pymavlink: a line is split by the delimiter of the first ``FMT`` line; a message before
the FMT line of its type, or of an unknown type, is skipped; fields beyond the format are
ignored; a line is read with the last FMT line of its name before it, so a second FMT line
with another layout keeps the lines of both definitions (one array, merged columns, as the
binary decoder's :func:`~driftkf.logio._dataflash.merged_format`); a UTF-8 byte order mark
before the first line is skipped. Beyond pymavlink (which converts lazily and fails on
access): a line with too few fields, a field that does not parse as its type (or is out of
its integer range) is skipped and counted in the warnings; an FMT line with an invalid name
or format chars is ignored.
Array fields (``a``, batch samples) have no text form pymavlink reads; their messages are not
decoded (warning).

References
----------
.. [1] pymavlink, ``DFReader.py`` (``DFReader_text``, ``DFMessage``).
.. [2] ArduPilot, "Onboard log (DataFlash) format", libraries/AP_Logger/LogStructure.h.
"""

from __future__ import annotations

import functools
import os
from typing import TYPE_CHECKING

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


def _parse_column(strings, dt):
    """(values, bad mask) for one column of field strings converted to dtype ``dt``."""
    n = len(strings)
    bad = np.zeros(n, bool)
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
        decodable="a" not in fmtstr,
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
        Message name -> DFFormat (``decodable`` False for types with array fields; a merged
        format, with ``layouts``, for a name with several layouts).
    counts : dict
        Message name -> number of messages decoded.
    skipped_lines : int
        Non-empty lines not decoded (garbage, unknown type, too few fields, bad values).
    skipped_bytes : int
        Bytes of those lines.
    warnings : list of str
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

    @property
    def names(self) -> list[str]:
        return sorted(self.counts)

    def offsets(self, name: str) -> np.ndarray:
        return self._offsets.get(name, np.empty(0, np.int64))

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


def _find_all(raw, pat):
    """Every position of ``pat`` in ``raw``."""
    i = raw.find(pat)
    while i >= 0:
        yield i
        i = raw.find(pat, i + 1)


class _Index:
    """Byte positions of the lines and commas of a text log, found with numpy.

    Attributes
    ----------
    arr : ndarray of uint8
        The bytes.
    starts, ends : ndarray of int64
        Byte range of each line (its newline excluded).
    commas : ndarray of int64
        Positions of every comma.
    first : ndarray of int64
        Per line, the index in ``commas`` of its first comma.
    ncommas : ndarray of int64
        Per line, its number of commas.
    """

    def __init__(self, raw):
        self.arr = body = np.frombuffer(raw, np.uint8)
        nl = np.flatnonzero(body == 10)
        self.starts = np.concatenate(([0], nl + 1)).astype(np.int64)
        self.ends = np.concatenate((nl, [len(raw)])).astype(np.int64)
        self.commas = np.flatnonzero(body == 44).astype(np.int64)
        self.first = np.searchsorted(self.commas, self.starts)
        self.ncommas = np.searchsorted(self.commas, self.ends) - self.first
        # commas not followed by a blank (only looked for when the counts say there are some)
        bare = np.empty(0, np.int64)
        if len(self.commas) != raw.count(b", "):
            bare = self.commas[body[np.minimum(self.commas + 1, len(body) - 1)] != 32]
        self.bare_comma = self._lines_with(bare)
        # a hexadecimal integer (pyarrow reads 0x10, Python's int does not): rare, found with
        # bytes.find
        self.odd_field = self._lines_with(
            np.array([i for pat in (b"0x", b"0X") for i in _find_all(raw, pat)], np.int64)
        )

    def _lines_with(self, at):
        """Per line, True if one of the byte positions ``at`` is past the line's first
        comma."""
        row = np.searchsorted(self.starts, at, side="right") - 1
        has = self.first[row] < len(self.commas)
        name_end = (
            self.commas[np.minimum(self.first[row], max(len(self.commas) - 1, 0))]
            if len(self.commas)
            else at
        )
        out = np.zeros(len(self.starts), bool)
        out[row[has & (at > name_end)]] = True
        return out


def _group_lines(ix, lines):
    """(message name -> line numbers, sorted; line numbers of the non-empty lines).

    A name is the text before a line's first comma (after leading blanks). Lines that start
    with a printable ASCII character and have a short name are keyed by their name's bytes at
    once; the others (blank-led, no comma, long or non-ASCII names) one by one in Python."""
    arr, starts, ends = ix.arr, ix.starts, ix.ends
    has = ix.first < len(ix.commas)
    fc = np.where(
        has,
        ix.commas[np.minimum(ix.first, max(len(ix.commas) - 1, 0))] if len(ix.commas) else 0,
        ends,
    )
    has &= fc < ends
    name_len = np.where(has, fc - starts, ends - starts)
    lead = arr[np.minimum(starts, len(arr) - 1)]
    plain = has & (lead > 32) & (lead < 127) & (name_len <= _KEY_BYTES) & (ends > starts)
    rows = np.flatnonzero(plain)
    groups = {}
    if len(rows):
        take = starts[rows, None] + np.arange(_KEY_BYTES)
        key = np.zeros((len(rows), 8), np.uint8)
        key[:, :_KEY_BYTES] = np.where(
            np.arange(_KEY_BYTES) < name_len[rows, None], arr[np.minimum(take, len(arr) - 1)], 0
        )
        key[:, _KEY_BYTES] = name_len[rows]  # the length keeps b"AB" and b"AB\0" apart
        key = key.view(np.uint64).ravel()
        order = np.argsort(key, kind="stable")  # one sort: by name, in file order within
        key = key[order]
        cut = np.flatnonzero(key[1:] != key[:-1]) + 1
        uniq = key[np.concatenate(([0], cut))]
        for u, part in zip(uniq, np.split(rows[order], cut), strict=True):
            raw_key = np.array([u], np.uint64).view(np.uint8)
            name = bytes(raw_key[: raw_key[_KEY_BYTES]]).decode("utf-8", "replace")
            groups.setdefault(name, []).append(part)
    odd = [i for i in np.flatnonzero(~plain).tolist() if lines[i].strip()]
    for i in odd:
        groups.setdefault(lines[i].partition(",")[0], []).append(np.array([i], np.int64))
    groups = {k: np.sort(np.concatenate(v)) if len(v) > 1 else v[0] for k, v in groups.items()}
    nonempty = np.sort(np.concatenate((rows, np.asarray(odd, np.int64))))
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
    if n == 0 or not len(piece) or any(ch in _STRING_CHARS for ch in f.format):
        return None
    if not np.all(ix.ncommas[piece] == n) or np.any(ix.odd_field[piece]):
        return None
    if delimiter == ", " and np.any(ix.bare_comma[piece]):
        return None
    m = len(piece)
    bounds = np.empty((m, 2), np.int64)
    bounds[:, 0] = ix.commas[ix.first[piece]] + 1  # just after the name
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
        v = chunked.to_numpy()
        cdt = dt[col]
        if cdt.kind != "f":
            info = np.iinfo(cdt)
            if v.min() < info.min or v.max() > info.max:
                return None
        out[col] = v.astype(cdt)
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
            if not f.decodable:
                warnings.append(
                    f"{f.name}: array fields ('a') are not read from text logs; "
                    "its messages are not decoded"
                )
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
            if not f.decodable:
                parts.append((f, starts[piece]))
                continue
            got = _fast_parse(f, piece, ix, data, delimiter) if fast and name != "FMT" else None
            if got is None:
                got = _parse_lines(name, f, piece.tolist(), lines, delimiter, counts)
            vals, keep = got
            parts.append((f, starts[keep]))
            values.setdefault((name, _layout_key(f)), []).append(vals)
    names = group_layouts(parts, warnings)
    formats, arrays, offsets = {}, {}, {}
    for name, (f, offs, layouts) in names.items():
        formats[name] = f
        if not f.decodable:
            continue
        if layouts:
            vals = [np.concatenate(values[name, _layout_key(p)]) for p, _ in layouts]
            arrays[name], offsets[name] = merge_values(f, vals, [o for _, o in layouts])
        else:
            arrays[name] = np.concatenate(values[name, _layout_key(f)])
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
        path, size, formats, arrays, offsets, skipped_lines, skipped_bytes, warnings
    )
