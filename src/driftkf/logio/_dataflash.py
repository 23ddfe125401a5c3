"""Fast ArduPilot DataFlash (.bin) decoder: the log's own FMT messages -> numpy structured arrays.

The file is memory-mapped and walked once, byte-exactly the way pymavlink's indexer walks it
(a message is ``0xA3 0x95 <type>`` followed by the body whose length the type's FMT message
declared; anything else is skipped one byte at a time until the next header). The walk is a
small numba loop over the bytes; every message type is then gathered and decoded at once into
a structured array whose dtype is built from the FMT format string, with the same scalings
pymavlink applies (``c``/``C``/``e``/``E`` divided by 100, ``L`` by 1e7; FMTU multipliers only
change units, never values, as in pymavlink).

Robustness rules beyond pymavlink, for damaged logs: an FMT message is only accepted when its
format string is valid (and FMT's own definition keeps 89 bytes); after skipped bytes a header is
only trusted when the message it starts is followed by another header (or the end of the file),
so garbage that happens to contain ``0xA3 0x95`` does not produce phantom messages; and a
timestamped message that is not followed by a header (a real one before garbage, or a fake header
right at a message boundary) must lie within ``PLAUSIBLE_STEP_S`` of the last time on its clock.
A type redefined by a later FMT (two logs concatenated, a damaged or inserted FMT) keeps its
messages under each definition (:func:`merged_format`).

References
----------
.. [1] ArduPilot, "Onboard log (DataFlash) format", libraries/AP_Logger/LogStructure.h.
.. [2] pymavlink, ``DFReader.py`` (``FORMAT_TO_STRUCT``, ``DFReader_binary``).
"""

from __future__ import annotations

import bisect
import contextlib
import functools
import mmap
import os
import shutil
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numba
import numpy as np
import numpy.typing as npt

from .._errors import LogError, UnsafeOutputError
from .._output import atomic_path, refuse_input_overlap

if TYPE_CHECKING:
    from .._output import StrPath


__all__ = [
    "DataFlashLog",
    "DFFormat",
    "decode_dataflash",
    "decode_dataflash_data",
    "rewrite_dataflash",
    "looks_like_dataflash",
    "FORMAT_CHARS",
    "apply_units",
    "merged_format",
    "merge_values",
]

HEAD1 = 0xA3
HEAD2 = 0x95
FMT_TYPE = 0x80
FMT_LENGTH = 89

#: format char -> (numpy dtype of the stored value, multiplier pymavlink applies or None)
FORMAT_CHARS: dict[str, tuple[Any, float | None]] = {
    "a": (("<i2", (32,)), None),
    "b": ("<i1", None),
    "B": ("<u1", None),
    "g": ("<f2", None),
    "h": ("<i2", None),
    "H": ("<u2", None),
    "i": ("<i4", None),
    "I": ("<u4", None),
    "f": ("<f4", None),
    "n": ("S4", None),
    "N": ("S16", None),
    "Z": ("S64", None),
    "c": ("<i2", 0.01),
    "C": ("<u2", 0.01),
    "e": ("<i4", 0.01),
    "E": ("<u4", 0.01),
    "L": ("<i4", 1.0e-7),
    "d": ("<f8", None),
    "M": ("<i1", None),  # pymavlink unpacks 'M' (flight mode) as a signed byte
    "q": ("<i8", None),
    "Q": ("<u8", None),
}


_CHAR_SIZE = {ch: np.dtype(dt).itemsize for ch, (dt, _) in FORMAT_CHARS.items()}


@dataclass
class DFFormat:
    """One message type as its FMT (and FMTU) messages declare it.

    Attributes
    ----------
    type : int
        Message type byte.
    name : str
    length : int
        Whole message length in bytes, header included.
    format : str
        Format characters, one per column.
    columns : list of str
        Column names (made unique; a column without name is ``_fN``).
    units : dict
        Column -> unit string from FMTU/UNIT/MULT where logged ('' when unknown).
    instance_field : str or None
        The column FMTU marks as instance ('#'), if any.
    decodable : bool
        False when the format's size disagrees with ``length`` (nothing can be decoded).
    layouts : list of DFFormat
        Empty for a message logged under one layout. For a name the log defines with several
        layouts (a type redefined by a later FMT, two logs concatenated): the layouts, in the
        order they first occur; this format then describes the merged *values* (the union of
        their columns, see :func:`merged_format`), not a stored layout.
    sources : list of dict
        With ``layouts``: for each column, layout index -> that layout's column name.
    """

    type: int
    name: str
    length: int
    format: str
    columns: list
    units: dict = field(default_factory=dict)
    instance_field: str | None = None
    decodable: bool = True
    layouts: list = field(default_factory=list, repr=False)
    sources: list = field(default_factory=list, repr=False)

    @property
    def raw_dtype(self):
        """Packed dtype of the message body as stored in the file."""
        return _raw_dtype(self.format, tuple(self.columns))

    @property
    def value_dtype(self):
        """Dtype of decoded values: scaled columns become float64, others keep their type."""
        return _value_dtype(self.format, tuple(self.columns))

    def body_size(self):
        return sum(_CHAR_SIZE[ch] for ch in self.format)


@functools.lru_cache(maxsize=4096)
def _raw_dtype(fmt, columns):
    names, formats, offsets = [], [], []
    pos = 0
    for col, ch in zip(columns, fmt, strict=True):
        dt = np.dtype(FORMAT_CHARS[ch][0])
        names.append(col)
        formats.append(dt)
        offsets.append(pos)
        pos += dt.itemsize
    return np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": max(pos, 0)}
    )


@functools.lru_cache(maxsize=4096)
def _value_dtype(fmt, columns):
    out = []
    for col, ch in zip(columns, fmt, strict=True):
        base, mult = FORMAT_CHARS[ch]
        out.append((col, np.float64 if mult is not None else base))
    return np.dtype(out)


def _null_term(raw):
    raw = bytes(raw)
    i = raw.find(b"\0")
    return (raw if i < 0 else raw[:i]).decode("ascii", errors="replace")


def _unique_columns(names, count):
    """``count`` unique, non-empty column names (pymavlink ignores names beyond the format)."""
    out, seen = [], set()
    for i in range(count):
        name = names[i].strip() if i < len(names) else ""
        if not name or not name.isidentifier():
            name = f"_f{i}"
        base, k = name, 1
        while name in seen:
            name = f"{base}_{k}"
            k += 1
        seen.add(name)
        out.append(name)
    return out


# ------------------------------------------------------------------------------------- walking


@numba.njit(cache=True, nogil=True)
def _valid_fmt(data, i, char_sizes):
    """Length the FMT message at ``i`` declares when its content is valid, else 0.

    Valid: Length >= 3 (89 when it defines FMT itself), a non-empty printable-ASCII name,
    format chars all known. (Whether the format's size matches Length is checked later:
    pymavlink steps by Length regardless.)
    """
    length = data[i + 4]
    if length < 3:
        return 0
    if data[i + 3] == 0x80 and length != 89:
        # a corrupt FMT-of-FMT would change how every later FMT is stepped over
        return 0
    if data[i + 5] == 0:
        return 0
    for j in range(i + 5, i + 9):
        c = data[j]
        if c == 0:
            break
        if c < 0x20 or c > 0x7E:
            return 0
    for j in range(i + 9, i + 25):
        c = data[j]
        if c == 0:
            break
        if char_sizes[c] == 0:
            return 0
    return length


_CLOCK_US, _CLOCK_MS = 1, 2
#: how far (seconds) a message not followed by a header may be from the last one on its clock
PLAUSIBLE_STEP_S = 10.0


@numba.njit(cache=True, nogil=True)
def _fmt_clock(data, i):
    """Clock of the type the FMT message at ``i`` defines: _CLOCK_US when its first column
    is ``TimeUS`` stored as Q, _CLOCK_MS for ``TimeMS`` as I, else 0."""
    c = data[i + 9]
    if c == 0x51:  # 'Q'
        name = (0x54, 0x69, 0x6D, 0x65, 0x55, 0x53)  # TimeUS
        kind = 1
    elif c == 0x49:  # 'I'
        name = (0x54, 0x69, 0x6D, 0x65, 0x4D, 0x53)  # TimeMS
        kind = 2
    else:
        return 0
    for k in range(6):
        if data[i + 25 + k] != name[k]:
            return 0
    nxt = data[i + 31]
    return kind if nxt == 0x2C or nxt == 0 else 0


@numba.njit(cache=True, nogil=True)
def _stamp(data, pos, kind):
    """The TimeUS (u8) or TimeMS (u4) of the message at ``pos``, little-endian."""
    width = 8 if kind == 1 else 4
    v = np.uint64(0)
    for k in range(width - 1, -1, -1):
        v = (v << np.uint64(8)) | np.uint64(data[pos + 3 + k])
    return v


@numba.njit(cache=True, nogil=True)
def _plausible_time(data, i, kind, clocks, offsets, types, count):
    """True when the message at ``i`` is within PLAUSIBLE_STEP_S of the last message on the
    same clock among the 64 before it (or when there is none to judge by)."""
    now = _stamp(data, i, kind)
    limit = np.uint64(PLAUSIBLE_STEP_S * (1e6 if kind == 1 else 1e3))
    for k in range(count - 1, max(count - 64, 0) - 1, -1):
        if clocks[types[k]] == kind:
            before = _stamp(data, offsets[k], kind)
            d = now - before if now >= before else before - now
            return d <= limit
    return True


@numba.njit(cache=True, nogil=True)
def _walk_chunk(data, char_sizes, lengths, clocks, i, resyncing, offsets, types):
    """Walk from byte ``i`` until the end or until ``offsets`` is full.

    Output arrays are filled, never grown, here: reassigning an array inside numba's hot loop
    makes it several times slower. Returns (next i, messages stored, skipped bytes, invalid
    FMT headers, resyncing).
    """
    n = data.shape[0]
    cap = offsets.shape[0]
    # np.int64(0), not the literal 0: numba would also compile _plausible_time for Literal[int]
    count = np.int64(0)
    skipped = 0
    bad_fmt = 0
    while i + 3 <= n and count < cap:
        if data[i] == 0xA3 and data[i + 1] == 0x95:
            t = data[i + 2]
            length = lengths[t]
            if length > 0 and i + length <= n:
                good = True
                fmt_len = 0
                if t == 0x80:
                    fmt_len = _valid_fmt(data, i, char_sizes)
                    if fmt_len == 0:
                        good = False
                        bad_fmt += 1
                end = i + length
                if good and end + 2 <= n and not (data[end] == 0xA3 and data[end + 1] == 0x95):
                    # not followed by a header: after skipped bytes, refused; else a real
                    # message before garbage, or a fake header at a message boundary: a
                    # timestamped one must be near the last time on its clock
                    if resyncing:
                        good = False
                    elif clocks[t] != 0:
                        good = _plausible_time(data, i, clocks[t], clocks, offsets, types, count)
                if good:
                    if t == 0x80:
                        lengths[data[i + 3]] = fmt_len
                        clocks[data[i + 3]] = _fmt_clock(data, i)
                    offsets[count] = i
                    types[count] = t
                    count += 1
                    resyncing = False
                    i = end
                    continue
        skipped += 1
        resyncing = True
        i += 1
    if i + 3 > n and i < n:
        skipped += n - i
        i = n
    return i, count, skipped, bad_fmt, resyncing


def _walk(data, char_sizes):
    """Offsets and types of the messages, walking the bytes as pymavlink does.

    A message is ``A3 95 <type>`` and the body its FMT declared; FMT messages (type 0x80, 89
    bytes) must have valid content (:func:`_valid_fmt`) and define their type's length from
    there on. After skipped bytes a header counts only if the message it starts is followed
    by another header or the end of the file; elsewhere a timestamped message not followed by
    a header counts only if its time is within PLAUSIBLE_STEP_S of the last one on its clock.
    Returns (offsets, types, skipped_bytes, bad_fmt).
    """
    n = data.shape[0]
    lengths = np.zeros(256, np.int64)
    lengths[0x80] = FMT_LENGTH
    clocks = np.zeros(256, np.int64)
    chunks_o, chunks_t = [], []
    i, skipped, bad_fmt, resyncing = 0, 0, 0, False
    cap = max(4096, n // 24)  # real logs average 30-60 bytes a message: one chunk
    while i + 3 <= n:
        offsets = np.empty(cap, np.int64)
        types = np.empty(cap, np.uint8)
        i, count, sk, bf, resyncing = _walk_chunk(
            data, char_sizes, lengths, clocks, i, resyncing, offsets, types
        )
        skipped += sk
        bad_fmt += bf
        chunks_o.append(offsets[:count])
        chunks_t.append(types[:count])
    if i < n:
        skipped += n - i
    if not chunks_o:
        return np.empty(0, np.int64), np.empty(0, np.uint8), skipped, bad_fmt
    if len(chunks_o) == 1:
        return chunks_o[0], chunks_t[0], skipped, bad_fmt
    return np.concatenate(chunks_o), np.concatenate(chunks_t), skipped, bad_fmt


def _char_sizes():
    sizes = np.zeros(256, np.int64)
    for ch, (dt, _) in FORMAT_CHARS.items():
        sizes[ord(ch)] = np.dtype(dt).itemsize
    return sizes


_CHAR_SIZES = _char_sizes()


def _group_by_type(offsets, types):
    """Offsets grouped by type, file order kept within a type (a counting sort), and the
    bounds: type t's offsets are ``grouped[bounds[t]:bounds[t + 1]]``."""
    # the arrays are made here, not in the kernel: numba's np.zeros and copy would be compiled
    # for it alone on the first run (about 0.4 s)
    bounds = np.zeros(257, np.int64)
    fill = np.zeros(256, np.int64)
    grouped = np.empty(offsets.shape[0], np.int64)
    _counting_sort(offsets, types, grouped, bounds, fill)
    return grouped, bounds


@numba.njit(cache=True, nogil=True)
def _counting_sort(offsets, types, grouped, bounds, fill):
    """Fill :func:`_group_by_type`'s ``grouped`` and ``bounds`` (zeros), ``fill`` (scratch)."""
    for t in types:
        bounds[t + 1] += 1
    for t in range(256):
        bounds[t + 1] += bounds[t]
        fill[t] = bounds[t]
    for r in range(offsets.shape[0]):
        t = types[r]
        grouped[fill[t]] = offsets[r]
        fill[t] += 1


@numba.njit(cache=True, nogil=True)
def _gather(data, offsets, start, size):
    """Rows of ``size`` bytes starting at ``offsets + start``: one copy, no index arrays."""
    out = np.empty((offsets.shape[0], size), np.uint8)
    for r in range(offsets.shape[0]):
        o = offsets[r] + start
        for c in range(size):  # a byte loop: slicing per row costs more for short rows
            out[r, c] = data[o + c]
    return out


def _parse_fmt(body):
    """DFFormat from an 89-byte FMT message, or None when it is not a valid one."""
    fields = _fmt_fields(bytes(body))
    if fields is None:
        return None
    mtype, name, length, fmtstr, columns, decodable = fields
    return DFFormat(
        type=mtype,
        name=name,
        length=length,
        format=fmtstr,
        columns=list(columns),
        decodable=decodable,
    )


@functools.lru_cache(maxsize=4096)
def _fmt_fields(body):
    """(type, name, length, format, columns, decodable) of an FMT message's bytes, or None.

    Cached: logs of one firmware (a fleet, or one log read again) repeat the same ~150 FMT
    messages, and parsing them is most of the fixed cost of reading a small log."""
    mtype, length = body[3], body[4]
    name = _null_term(body[5:9])
    fmtstr = _null_term(body[9:25])
    cols = _null_term(body[25:89])
    if (
        length < 3
        or not name
        or not (name.isascii() and name.isprintable())
        or not fmtstr.isascii()
        or (mtype == FMT_TYPE and length != FMT_LENGTH)
    ):
        return None
    if any(ch not in FORMAT_CHARS for ch in fmtstr):
        return None
    names = [] if cols == "" else cols.split(",")
    columns = tuple(_unique_columns(names, len(fmtstr)))
    return (mtype, name, length, fmtstr, columns, sum(_CHAR_SIZE[c] for c in fmtstr) == length - 3)


# ------------------------------------------------------------------------- several layouts

_KIND_ARRAY, _KIND_STRING, _KIND_NUMBER = "a", "S", "n"
_STRING_CHAR = {4: "n", 16: "N", 64: "Z"}
_NUMBER_CHAR = {np.dtype(FORMAT_CHARS[ch][0]): ch for ch in "bBhHiIqQgfd"}


def _kind(ch):
    return _KIND_ARRAY if ch == "a" else _KIND_STRING if ch in "nNZ" else _KIND_NUMBER


def _value_of_char(ch):
    base, mult = FORMAT_CHARS[ch]
    return np.dtype(np.float64 if mult is not None else base)


def same_layout(a, b):
    """True when two definitions decode the same bytes into the same columns."""
    return (a.name, a.length, a.format, a.columns) == (b.name, b.length, b.format, b.columns)


def merged_format(layouts):
    """One value-level DFFormat for a message name logged under several layouts.

    The columns are the union of the layouts' columns, in the order they first appear; a
    column name that two layouts use for values of different kinds (number, string, int16
    array) becomes two columns (the later one suffixed ``_2``...). A column's values take
    the smallest numpy type holding every layout's values (scaled chars are float64, as
    decoded); a numeric column that some layout lacks is floating point with NaN in that
    layout's rows, a string column b"", an array column zeros. ``format`` holds the chars
    of those value types (no multiplier: the values are already scaled).
    """
    index, names, members, chars = {}, [], [], []
    for k, f in enumerate(layouts):
        for col, ch in zip(f.columns, f.format, strict=True):
            key = (col, _kind(ch))
            j = index.get(key)
            if j is None:
                name, n = col, 2
                while name in names:
                    name, n = f"{col}_{n}", n + 1
                j = index[key] = len(names)
                names.append(name)
                members.append({})
                chars.append([])
            members[j][k] = col
            chars[j].append(ch)
    fmt = []
    for j, cs in enumerate(chars):
        everywhere = len(members[j]) == len(layouts)
        kind = _kind(cs[0])
        if kind == _KIND_ARRAY:
            fmt.append("a")
        elif kind == _KIND_STRING:
            fmt.append(_STRING_CHAR[max(np.dtype(FORMAT_CHARS[c][0]).itemsize for c in cs)])
        else:
            dt = np.result_type(*[_value_of_char(c) for c in cs])
            if dt.kind != "f" and not everywhere:
                dt = np.dtype(np.float64)  # room for NaN in the rows that lack it
            fmt.append(_NUMBER_CHAR.get(dt, "d"))
    first = layouts[0]
    out = DFFormat(
        type=first.type,
        name=first.name,
        length=first.length,
        format="".join(fmt),
        columns=names,
        layouts=list(layouts),
        sources=members,
    )
    refresh_merged_units(out)
    return out


def refresh_merged_units(merged):
    """Units and instance field of a merged format from its layouts (first one that says)."""
    merged.units = {}
    merged.instance_field = None
    for j, col in enumerate(merged.columns):
        for k, src in merged.sources[j].items():
            unit = merged.layouts[k].units.get(src, "")
            if unit:
                merged.units[col] = unit
                break
        else:
            merged.units[col] = ""
    for k, f in enumerate(merged.layouts):
        if f.instance_field is not None:
            for j, members in enumerate(merged.sources):
                if members.get(k) == f.instance_field:
                    merged.instance_field = merged.columns[j]
                    return


def merge_values(merged, values, offsets):
    """Rows of every layout (value arrays and their offsets) merged in file order.

    Returns (values with ``merged.value_dtype``, offsets sorted)."""
    all_offs = np.sort(np.concatenate(offsets)) if offsets else np.empty(0, np.int64)
    out = np.zeros(len(all_offs), merged.value_dtype)
    for col in merged.columns:
        if out.dtype[col].kind == "f":
            out[col] = np.nan
    for k, (vals, offs) in enumerate(zip(values, offsets, strict=True)):
        rows = np.searchsorted(all_offs, offs)
        for j, col in enumerate(merged.columns):
            src = merged.sources[j].get(k)
            if src is not None and len(rows):
                out[col][rows] = vals[src]
    return out, all_offs


def _layout_key(f):
    return (f.length, f.format, tuple(f.columns))


def group_layouts(parts, warnings, undecoded=None):
    """Message name -> (format, offsets, layouts): ``parts`` are (DFFormat, offsets) for every
    definition in force somewhere in the file. Parts of one name with the same layout are one
    layout (two type ids, or a repeated FMT); a name with several layouts gets a merged format.
    Of a name with several layouts, those that cannot be decoded are left out, with a warning,
    and listed in ``undecoded`` (name -> [(DFFormat, offsets)]) when it is given."""
    by_name = {}
    for f, offs in parts:
        layouts = by_name.setdefault(f.name, {})
        key = _layout_key(f)
        if key in layouts:
            layouts[key][1].append(offs)
        else:
            layouts[key] = (f, [offs])
    out, merged_names = {}, []
    for name, layouts in by_name.items():
        items = []
        for f, offs in layouts.values():
            o = offs[0] if len(offs) == 1 else np.sort(np.concatenate(offs))
            items.append((f, o))
        items = [it for it in items if len(it[1])] or items[:1]
        items.sort(key=lambda it: int(it[1][0]) if len(it[1]) else -1)
        if len(items) == 1:
            out[name] = (items[0][0], items[0][1], [])
            continue
        good = [it for it in items if it[0].decodable]
        # the layouts left out: the undecodable ones (all but the first when none decodes,
        # which then stands for the name as a single undecodable type does)
        left = [it for it in items if not it[0].decodable] if good else items[1:]
        if left:
            if undecoded is not None:
                undecoded[name] = left
            warnings.append(
                f"{name}: {sum(len(o) for _, o in left)} message(s) under a "
                "definition that cannot be decoded (length disagrees with the "
                "format, or text array fields) are not decoded"
            )
        if len(good) <= 1:
            f, o = good[0] if good else items[0]
            out[name] = (f, o, [])
            continue
        merged_names.append(
            name + " (" + ", ".join(f"{len(o)} as {f.format!r}" for f, o in good) + ")"
        )
        out[name] = (
            merged_format([f for f, _ in good]),
            np.sort(np.concatenate([o for _, o in good])),
            [(f, o) for f, o in good],
        )
    if merged_names:
        more = f" and {len(merged_names) - 3} more" if len(merged_names) > 3 else ""
        warnings.append(
            f"{len(merged_names)} message name(s) logged under several layouts (a "
            "type redefined by a later FMT, or logs concatenated), their messages "
            "kept under each definition in file order, columns merged (NaN where a "
            f"layout lacks one): {'; '.join(merged_names[:3])}{more}"
        )
    return out


# ------------------------------------------------------------------------------------ the log


def _decode_values(data, f, offs):
    """Messages of one layout at ``offs`` as values (pymavlink's scalings applied)."""
    size = f.length - 3
    if size == 0:
        raw = np.zeros(len(offs), dtype=f.raw_dtype)
    else:
        raw = _gather(data, offs, 3, size).view(f.raw_dtype).reshape(len(offs))
    if all(FORMAT_CHARS[ch][1] is None for ch in f.format):
        return raw  # nothing to scale: the stored layout is the value layout (no copy)
    out = np.empty(len(raw), dtype=f.value_dtype)
    for col, ch in zip(f.columns, f.format, strict=True):
        mult = FORMAT_CHARS[ch][1]
        if mult is None:
            out[col] = raw[col]
        elif 0.0 < mult < 1.0:
            # pymavlink divides by 1/mult (more accurate than multiplying); do the same
            out[col] = raw[col].astype(np.float64) / (1.0 / mult)
        else:
            out[col] = raw[col].astype(np.float64) * mult
    return out


class DataFlashLog:
    """A DataFlash log decoded once: per-type structured arrays, and file offsets.

    Use :func:`decode_dataflash` to build one. Arrays are decoded on first request and kept.

    A message name the log defines with several layouts (see :attr:`DFFormat.layouts`) has
    one merged format: :meth:`messages` holds the rows of every layout in file order, with
    the union of their columns, and :meth:`raw` / :meth:`select` give those values too (there
    is no single stored layout), so :meth:`scaled` returns them unchanged.

    Attributes
    ----------
    path : str
    size : int
        File size in bytes.
    formats : dict
        Message name -> :class:`DFFormat`.
    counts : dict
        Message name -> number of messages found (those of a type whose FMT is inconsistent
        are found, and skipped over, but not decoded: ``messages`` gives them as 0 rows).
    skipped_bytes : int
        Bytes that were not part of any message (garbage, unknown types, truncation).
    undecoded : dict
        Name -> [(DFFormat, offsets)]: messages of a name logged under several layouts that
        were found (stepped over) under a definition that cannot be decoded, and left out of
        ``offsets`` / ``messages``.
    warnings : list of str
    """

    def __init__(
        self,
        path: StrPath,
        data: np.ndarray,
        skipped: int,
        names: dict[str, Any],
        warnings: list[str],
        undecoded: dict[str, Any] | None = None,
        mapped: bool = True,
    ) -> None:
        """``names``: message name -> (DFFormat, offsets, layouts) and ``undecoded`` as
        :func:`group_layouts` gives them; ``mapped``: ``data`` maps the file ``path``."""
        self.path = os.fspath(path)
        self._mapped = mapped
        self.undecoded = dict(undecoded or {})
        self._data = data
        self.size = int(data.shape[0])
        self.skipped_bytes = int(skipped)
        self.warnings = list(warnings)
        self.formats = {name: f for name, (f, _, _) in names.items()}
        self._offsets = {name: o for name, (_, o, _) in names.items() if len(o)}
        self._layouts = {name: parts for name, (_, _, parts) in names.items() if parts}
        self.counts = {name: int(len(o)) for name, o in self._offsets.items()}
        self._cache: dict[str, np.ndarray] = {}

    @property
    def names(self) -> list[str]:
        """Names of the message types that occur in the log, sorted."""
        return sorted(self._offsets)

    def offsets(self, name: str) -> np.ndarray:
        """File byte offsets (of the 0xA3 header byte) of every ``name`` message, in file order."""
        return self._offsets.get(name, np.empty(0, np.int64))

    def layouts(self, name: str) -> list[tuple[DFFormat, np.ndarray]]:
        """[(DFFormat, offsets)] of each layout ``name`` is stored under, in file order of
        their first message (one entry for a name with a single layout)."""
        parts = self._layouts.get(name)
        if parts is not None:
            return list(parts)
        f = self.formats.get(name)
        return [] if f is None else [(f, self.offsets(name))]

    def raw(self, name: str, limit: int | None = None) -> np.ndarray:
        """Messages ``name`` as stored (packed dtype, unscaled), or an empty array.

        ``limit`` keeps only the first ``limit`` messages (cheap peeks at large types). A
        name with several layouts gives its merged values.
        """
        f = self.formats.get(name)
        if f is None:
            return np.empty(0, dtype=[])
        if name in self._layouts:
            m = self.messages(name)
            return m if limit is None else m[:limit]
        if not f.decodable:
            return np.empty(0, dtype=f.raw_dtype)
        offs = self.offsets(name)
        if limit is not None:
            offs = offs[:limit]
        self._check_unchanged()
        size = f.length - 3
        if size == 0:
            return np.zeros(len(offs), dtype=f.raw_dtype)
        rows = _gather(self._data, offs, 3, size)
        return rows.view(f.raw_dtype).reshape(len(offs))

    def select(self, name: str, rows: np.ndarray | None = None) -> np.ndarray:
        """Messages ``name`` (optionally only ``rows``) as stored: packed, unscaled.

        One pass over those messages' bytes; take columns with :meth:`scaled`. (A name with
        several layouts: its merged values.)
        """
        f = self.formats.get(name)
        if f is None:
            raise LogError(f"{self.path}: no message {name}")
        if name in self._layouts:
            m = self.messages(name)
            return m if rows is None else m[rows]
        offs = self.offsets(name)
        if rows is not None:
            offs = offs[rows]
        if not f.decodable or len(offs) == 0 or f.length == 3:
            return np.zeros(len(offs) if f.decodable else 0, dtype=f.raw_dtype)
        self._check_unchanged()
        return _gather(self._data, offs, 3, f.length - 3).view(f.raw_dtype).reshape(len(offs))

    def scaled(self, name: str, block: np.ndarray, col: str) -> np.ndarray:
        """Column ``col`` of a :meth:`select` block with pymavlink's value (scaling applied)."""
        f = self.formats[name]
        if f.layouts:
            return block[col]  # merged values are already scaled
        mult = FORMAT_CHARS[f.format[f.columns.index(col)]][1]
        raw = block[col]
        if mult is None:
            return raw
        if 0.0 < mult < 1.0:
            return raw.astype(np.float64) / (1.0 / mult)
        return raw.astype(np.float64) * mult

    def column(self, name: str, col: str, rows: np.ndarray | None = None) -> np.ndarray:
        """One column of messages ``name`` (optionally only ``rows``), with pymavlink's values.

        Reads just that column's bytes from the file: the cheap way to get a few columns of a
        large message type. Equals ``messages(name)[col][rows]``.
        """
        f = self.formats.get(name)
        if f is None or col not in f.columns:
            raise LogError(f"{self.path}: no column {name}.{col}")
        if f.layouts:
            v = self.messages(name)[col]
            return v if rows is None else v[rows]
        offs = self.offsets(name)
        if rows is not None:
            offs = offs[rows]
        i = f.columns.index(col)
        ch = f.format[i]
        base, mult = FORMAT_CHARS[ch]
        dt = np.dtype(base)
        if not f.decodable or len(offs) == 0:
            return np.empty(0, np.float64 if mult is not None else dt)
        self._check_unchanged()
        start = 3 + sum(np.dtype(FORMAT_CHARS[c][0]).itemsize for c in f.format[:i])
        raw = _gather(self._data, offs, start, dt.itemsize).view(dt).reshape(len(offs))
        if mult is None:
            return raw
        if 0.0 < mult < 1.0:
            return raw.astype(np.float64) / (1.0 / mult)
        return raw.astype(np.float64) * mult

    def messages(self, name: str) -> np.ndarray:
        """Messages ``name`` as a structured array with pymavlink's values.

        Scaled columns (format chars ``cCeEL``) are float64 divided exactly as pymavlink
        divides them; other numbers keep their stored type (float32 stays float32, so
        ``float(value)`` equals pymavlink's); strings are raw bytes (see :func:`text`).
        A name with several layouts: the rows of each, in file order, with the merged
        columns (:func:`merged_format`). Unknown names give an empty array.
        """
        if name in self._cache:
            return self._cache[name]
        f = self.formats.get(name)
        if f is None:
            return np.empty(0, dtype=[])
        parts = self._layouts.get(name)
        if parts is not None:
            self._check_unchanged()
            out, _ = merge_values(
                f, [_decode_values(self._data, p, o) for p, o in parts], [o for _, o in parts]
            )
        elif not f.decodable:
            out = np.empty(0, dtype=f.value_dtype)
        else:
            self._check_unchanged()
            out = _decode_values(self._data, f, self.offsets(name))
        self._cache[name] = out
        return out

    def message_counts(self) -> dict[str, int]:
        return dict(self.counts)

    def _check_unchanged(self):
        # The file is memory-mapped: reading pages of a file truncated since would crash the
        # process (SIGBUS), so a shrunk file is refused before touching the mapping.
        if self._data is None:
            raise LogError(f"{self.path}: log closed")
        if not self._mapped:
            return  # bytes in memory: nothing can shrink under them
        try:
            now = os.path.getsize(self.path)
        except OSError:
            now = self.size  # removed or renamed: the mapping still holds the old inode
        if now < self.size:
            raise LogError(f"{self.path}: the file shrank since it was read; read it again")

    def release_pages(self) -> None:
        """Drop the mapped file's pages from this process's resident memory.

        Decoding walks every message, so every page of the file ends up mapped and counted
        in the process's resident set (157 MB for an hour of two 400 Hz IMUs), although the
        decoded arrays are copies. The pages stay in the system's page cache: a later read
        of the log faults them back in, so nothing changes for the caller. Nothing is done
        for bytes in memory, or where the platform has no ``madvise``.
        """
        buf = getattr(self._data, "base", None) if self._mapped else None
        mapping = getattr(buf, "obj", None)  # np.frombuffer(mmap) -> memoryview -> mmap
        if isinstance(mapping, mmap.mmap) and hasattr(mmap, "MADV_DONTNEED"):
            with contextlib.suppress(OSError, ValueError):  # closed, or refused: no harm
                mapping.madvise(mmap.MADV_DONTNEED)

    def close(self) -> None:
        self._cache.clear()
        self._data = None  # type: ignore[assignment]  # closed: nothing may read it again


def text(values):
    """Decode a bytes column the way pymavlink does (utf-8, else latin-1; up to the first NUL)."""
    out = []
    for v in values:
        v = bytes(v)
        i = v.find(b"\0")
        if i >= 0:
            v = v[:i]
        try:
            out.append(v.decode("utf-8"))
        except UnicodeDecodeError:
            out.append(v.decode("ISO-8859-1"))
    return out


def looks_like_dataflash(head):
    """True when the first bytes of a file hold a DataFlash header (content, not extension)."""
    head = bytes(head)
    return head.find(bytes([HEAD1, HEAD2, FMT_TYPE])) >= 0


def _map_file(path):
    with open(path, "rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        if size == 0:
            return np.empty(0, np.uint8)
        mm = mmap.mmap(fh.fileno(), size, access=mmap.ACCESS_READ)
    return np.frombuffer(mm, dtype=np.uint8)


def _finite_ints(values):
    """Integer values of a column, None where a merged layout left NaN (or out of range)."""
    v = np.asarray(values)
    if v.dtype.kind in "iu":
        return v.astype(np.int64).tolist()
    return [
        int(x) if np.isfinite(x) and abs(x) < 2**62 else None for x in v.astype(np.float64).tolist()
    ]


def apply_units(definitions, decode):
    """Units and instance fields from UNIT/MULT/FMTU, as pymavlink sets them. Shared by the
    binary and the text decoders.

    ``definitions``: type -> [(start offset, DFFormat)], each definition in force from its
    start (the first one's start is -1); an FMTU message applies to the definition of its
    ``FmtType`` in force where it is. ``decode(name)`` gives (structured array, offsets) of
    those messages, or None.
    """
    unit_lookup, mult_lookup = {}, {}
    got = decode("UNIT")
    if got is not None and {"Id", "Label"} <= set(got[0].dtype.names):
        for uid, label in zip(_finite_ints(got[0]["Id"]), got[0]["Label"].tolist(), strict=True):
            if uid is not None and 0 <= uid < 0x110000:  # a corrupt (negative) Id names none
                unit_lookup[chr(uid)] = _null_term(label)
    got = decode("MULT")
    if got is not None and {"Id", "Mult"} <= set(got[0].dtype.names):
        for mid, mult in zip(_finite_ints(got[0]["Id"]), got[0]["Mult"].tolist(), strict=True):
            if mid is not None and 0 <= mid < 0x110000 and np.isfinite(mult):
                mult_lookup[chr(mid)] = float(f"{float(mult):.7g}")
    got = decode("FMTU")
    if got is None or "FmtType" not in got[0].dtype.names:
        return
    fmtu, where = got
    prefix = {1.0e-1: "d", 1.0e-2: "c", 1.0e-3: "m", 1.0e-6: "\u00b5", 1.0e-9: "n"}
    uid_col = fmtu["UnitIds"].tolist() if "UnitIds" in fmtu.dtype.names else None
    mid_col = fmtu["MultIds"].tolist() if "MultIds" in fmtu.dtype.names else None
    where = np.asarray(where).tolist()
    for r, ftype in enumerate(_finite_ints(fmtu["FmtType"])):
        defs = definitions.get(ftype)
        if not defs:
            continue
        if len(defs) == 1:
            f = defs[0][1]
        else:  # the definition in force where this FMTU is
            k = bisect.bisect_right([o for o, _ in defs], where[r]) - 1
            f = defs[max(k, 0)][1]
        uids = _null_term(uid_col[r]) if uid_col is not None else ""
        mids = _null_term(mid_col[r]) if mid_col is not None else ""
        inst = uids.find("#")
        if 0 <= inst < len(f.columns):
            f.instance_field = f.columns[inst]
        units = f.units
        for i, (col, ch) in enumerate(zip(f.columns, f.format, strict=True)):
            unit = unit_lookup.get(uids[i], "") if i < len(uids) else ""
            if unit and i < len(mids) and FORMAT_CHARS[ch][1] is None:
                m = mult_lookup.get(mids[i])
                if m is not None and m not in (0.0, 1.0):
                    unit = prefix.get(m, f"{m:.4g} ") + unit
            units[col] = unit


def _definitions(data, fmt_offs, warnings):
    """type -> [(start offset, DFFormat)]: every distinct definition of each type in file
    order, the first in force from the start (-1), each later one from its FMT message."""
    defs, redefined = {}, []
    for off in fmt_offs.tolist():
        f = _parse_fmt(data[off : off + FMT_LENGTH])
        if f is None:  # cannot happen: the walk validated it the same way
            continue
        lst = defs.setdefault(f.type, [])
        if not lst:
            lst.append((-1, f))
            if not f.decodable:
                warnings.append(
                    f"{f.name}: FMT length {f.length} disagrees with format "
                    f"{f.format!r}; its messages are not decoded"
                )
        elif not same_layout(lst[-1][1], f):
            old = lst[-1][1]
            redefined.append(
                f"type {f.type} at byte {off}: {old.name} {old.format!r} -> {f.name} {f.format!r}"
            )
            lst.append((off, f))
    if redefined:
        more = f" and {len(redefined) - 3} more" if len(redefined) > 3 else ""
        warnings.append(
            f"{len(redefined)} message type(s) redefined by a later FMT message "
            f"({'; '.join(redefined[:3])}{more})"
        )
    if FMT_TYPE not in defs:
        defs[FMT_TYPE] = [
            (
                -1,
                DFFormat(
                    FMT_TYPE,
                    "FMT",
                    FMT_LENGTH,
                    "BBnNZ",
                    ["Type", "Length", "Name", "Format", "Columns"],
                ),
            )
        ]
    return defs


def _parts(definitions, offsets, types):
    """[(DFFormat, offsets)]: the messages of each definition (those it is in force for)."""
    grouped, bounds = _group_by_type(offsets, types)
    parts = []
    for t, defs in definitions.items():
        offs = grouped[bounds[t] : bounds[t + 1]]
        if len(defs) == 1:
            parts.append((defs[0][1], offs))
            continue
        starts = np.array([o for o, _ in defs], np.int64)
        cut = np.searchsorted(offs, starts[1:])
        for (_, f), piece in zip(defs, np.split(offs, cut), strict=True):
            parts.append((f, piece))
    return parts


def decode_dataflash(path: StrPath) -> DataFlashLog:
    """Index a DataFlash log and prepare its per-type arrays.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    DataFlashLog

    Raises
    ------
    LogError
        The file holds no valid FMT message, or no message at all.
    """
    return _decode(_map_file(path), path, mapped=True)


def decode_dataflash_data(data, path="<bytes>"):
    """:func:`decode_dataflash` of bytes already in memory (bytes or a uint8 array); ``path``
    names them in messages."""
    data = np.frombuffer(data, np.uint8) if not isinstance(data, np.ndarray) else data
    return _decode(data, path, mapped=False)


def _decode(data, path, mapped):
    if data.shape[0] == 0:
        raise LogError(f"{path}: empty file")
    warnings = []
    offsets, types, skipped, bad_fmt = _walk(data, _CHAR_SIZES)
    fmt_offs = offsets[types == FMT_TYPE]
    if len(fmt_offs) == 0:
        if bytes(data[: 1 << 16]).lstrip().lstrip(b"\xef\xbb\xbf").startswith(b"FMT,"):
            raise LogError(
                f"{path}: a text DataFlash log: read it with read_log; only binary "
                "DataFlash (.bin) logs are decoded here and rewritten"
            )
        raise LogError(f"{path}: not a DataFlash log (no valid FMT message)")
    definitions = _definitions(data, fmt_offs, warnings)
    if bad_fmt:
        warnings.append(f"{bad_fmt} invalid FMT message(s) ignored")
    if skipped:
        warnings.append(f"{skipped} byte(s) skipped (garbage, unknown types or truncation)")
    parts = _parts(definitions, offsets, types)
    # units first, on the definitions: a merged format takes them from its layouts
    unit_parts = {}
    for f, o in parts:
        if f.name in ("UNIT", "MULT", "FMTU") and f.decodable and len(o):
            unit_parts.setdefault(f.name, []).append((f, o))

    def decode(name):
        got = unit_parts.get(name)
        if not got:
            return None
        if len(got) == 1:
            f, o = got[0]
            return _decode_values(data, f, o), o
        merged = merged_format([f for f, _ in got])
        return merge_values(
            merged, [_decode_values(data, f, o) for f, o in got], [o for _, o in got]
        )

    apply_units(definitions, decode)
    undecoded = {}
    names = group_layouts(parts, warnings, undecoded)
    return DataFlashLog(path, data, skipped, names, warnings, undecoded, mapped)


# ---------------------------------------------------------------------------------- rewriting


def _encode_column(values, ch, name):
    """Stored representation of new values of a column with format char ``ch``."""
    base, mult = FORMAT_CHARS[ch]
    dt = np.dtype(base)
    v = np.asarray(values)
    if mult is not None:
        v = np.asarray(v, np.float64) / mult
    if dt.kind in "iu":
        v = np.asarray(v, np.float64)
        if not np.all(np.isfinite(v)):
            raise LogError(f"{name}: non-finite values cannot be stored as integers")
        v = np.rint(v)
        info = np.iinfo(dt)
        if v.size and (v.min() < info.min or v.max() > info.max):
            raise LogError(f"{name}: values out of range of the stored type {dt}")
    return np.ascontiguousarray(v.astype(dt))


def _column_layouts(log, name, col):
    """[(layout DFFormat, its offsets, its name for ``col``)] for each layout holding ``col``."""
    f = log.formats[name]
    if not f.layouts:
        return [(f, log.offsets(name), col)]
    j = f.columns.index(col)
    return [
        (p, o, f.sources[j][k]) for k, (p, o) in enumerate(log.layouts(name)) if k in f.sources[j]
    ]


#: Messages whose replaced fields are written through one mapped window of the copy at a
#: time: the pages written count in this process's resident memory only while their window
#: is mapped (a window spans about 2 MB of an IMU log: 16,384 messages of ~100 bytes apart).
_PATCH_FIELDS = 16_384


def _field_patches(log, name, col, rows, values):
    """[(byte positions of column ``col`` in messages ``rows`` of ``name``, their new values
    encoded)] per stored layout of ``name`` that holds the column.

    ``rows`` index ``log.offsets(name)`` (None: every message); ``values`` are aligned with
    ``rows``. Rows whose layout lacks the column are left out (their bytes stay as logged).
    """
    f = log.formats.get(name)
    if f is None or not f.decodable or col not in f.columns:
        raise LogError(f"{name}.{col}: no such message column in {log.path}")
    offs = log.offsets(name)
    rows = np.arange(len(offs)) if rows is None else np.asarray(rows, dtype=np.int64)
    values = np.asarray(values)
    if values.shape != rows.shape:
        raise LogError(f"{name}.{col}: {values.shape} values for {len(rows)} messages")
    patches = []
    for part, part_offs, part_col in _column_layouts(log, name, col):
        i = part.columns.index(part_col)
        ch = part.format[i]
        if ch in "nNZa":
            raise LogError(f"{name}.{col}: string/array columns cannot be replaced")
        start = 3 + sum(np.dtype(FORMAT_CHARS[c][0]).itemsize for c in part.format[:i])
        if len(part_offs) == len(offs):  # the name's only layout
            mine, part_values = rows, values
        else:  # several layouts: the rows stored under this one
            in_part = np.isin(offs[rows], part_offs)
            mine, part_values = rows[in_part], values[in_part]
        patches.append((offs[mine] + start, _encode_column(part_values, ch, f"{name}.{col}")))
    return patches


def _patch_file(path, size, positions, encoded):
    """Write ``encoded`` (one stored value per position) at the byte ``positions`` of file
    ``path`` (``size`` bytes), through mapped windows of at most :data:`_PATCH_FIELDS` fields.
    """
    if positions.size == 0:
        return
    if np.any(np.diff(positions) < 0):  # windows take fields in file order
        order = np.argsort(positions, kind="stable")
        positions, encoded = positions[order], encoded[order]
    width = encoded.dtype.itemsize
    as_bytes = encoded.view(np.uint8).reshape(len(encoded), width)
    grain = mmap.ALLOCATIONGRANULARITY
    with open(path, "r+b") as fh:
        for a in range(0, positions.size, _PATCH_FIELDS):
            b = min(a + _PATCH_FIELDS, positions.size)
            base = int(positions[a]) // grain * grain  # a mapping starts on a page boundary
            end = min(int(positions[b - 1]) + width, size)
            window = mmap.mmap(fh.fileno(), end - base, offset=base)
            try:
                view = np.frombuffer(window, dtype=np.uint8)
                view[(positions[a:b] - base)[:, None] + np.arange(width)] = as_bytes[a:b]
                del view  # the buffer must be released before the window is closed
            finally:
                window.close()


def _refuse_writing_over_input(dst_path, src_path, who=""):
    """:class:`LogError` when ``dst_path`` names the log ``src_path``: symbolic links,
    relative paths and hard links resolved, as for every output of driftkf
    (:func:`driftkf._output.refuse_input_overlap`). ``who`` prefixes the message."""
    try:
        refuse_input_overlap(dst_path, [src_path])
    except UnsafeOutputError as exc:
        raise LogError(f"{who}the output must not be the input log: {exc}") from None


def write_patched_copy(
    log: DataFlashLog,
    dst_path: StrPath,
    patches: Iterable[tuple[tuple[str, str], npt.ArrayLike | None, npt.ArrayLike]],
    *,
    force: bool = False,
) -> StrPath:
    """Write a copy of the decoded log ``log`` with some fields replaced, patched in place.

    The input file is copied as it is (by the kernel where it can: no copy of the log in this
    process), then each patch is written at its fields' byte offsets through small mapped
    windows of the copy (:func:`_patch_file`), one patch at a time: at no point is the log,
    its copy or a whole column held in memory. The output is written atomically
    (:func:`driftkf._output.atomic_path`: a temporary file beside it, renamed when complete;
    on an error nothing is left) and is never ``log``'s own file, whatever links or relative
    paths name it.

    Parameters
    ----------
    log : DataFlashLog
        The log, as :func:`decode_dataflash` decoded it from its file (the file must not have
        changed size since).
    dst_path : str or path-like
        Where to write the copy.
    patches : iterable of ((message name, column), rows, values)
        Read once (a generator may make each patch's values when it is reached). ``rows``
        index ``log.offsets(name)`` (None: every message of ``name``); ``values`` are
        aligned with ``rows``, in the column's logged units (see :func:`rewrite_dataflash`).
        Patches of one column must not share rows.
    force : bool
        Overwrite an existing ``dst_path``.

    Returns
    -------
    str or path-like
        ``dst_path``.

    Raises
    ------
    LogError
        ``dst_path`` is the input, a message or column is unknown, values and rows differ
        in length, values cannot be stored in the column's type, or the file's size
        changed since it was decoded.
    OutputExistsError
        ``dst_path`` exists and ``force`` is false.
    """
    src_path = os.fspath(log.path)
    _refuse_writing_over_input(dst_path, src_path)
    with atomic_path(dst_path, force=force, inputs=[src_path]) as tmp:
        shutil.copyfile(src_path, tmp)  # os.sendfile on Linux: the bytes never enter Python
        size = os.path.getsize(tmp)
        if size != log.size:
            raise LogError(
                f"{src_path}: the file changed since it was read ({size} bytes, "
                f"{log.size} when read); read it again"
            )
        for key, rows, values in patches:
            try:
                name, col = key
            except (TypeError, ValueError):
                raise LogError(f"replacement key {key!r} is not (message name, column)") from None
            for positions, encoded in _field_patches(log, name, col, rows, values):
                _patch_file(tmp, size, positions, encoded)
    return dst_path


def rewrite_dataflash(
    src_path: StrPath,
    dst_path: StrPath,
    replacements: dict[tuple[str, str], npt.ArrayLike],
    *,
    force: bool = False,
) -> StrPath:
    """Write a copy of a DataFlash log with some columns replaced in place.

    Every byte of the copy equals the source except the bytes of the replaced columns; the
    output is written atomically and an existing ``dst_path`` is refused unless ``force``.
    The file is copied by the kernel and the new values written at their fields' byte
    offsets through small mapped windows of the copy (:func:`write_patched_copy` does the same
    for a log already decoded): the log is never held in memory, nor its copy.

    Parameters
    ----------
    src_path : str or path-like
        The log to copy (never modified).
    dst_path : str or path-like
        Where to write the copy.
    replacements : dict
        ``(message name, column) -> values``: one new value per message of that name, aligned
        with ``decode_dataflash(src_path).messages(name)`` (so with the rows of
        ``read_log(src_path).messages(name)``), in the column's logged units (e.g. rad/s for
        ``IMU.GyrX``). For a name logged under several layouts, the rows of a layout that
        lacks the column are left as they are. Values are stored with the column's type: floats
        as float32/float64, scaled integer columns (``c``, ``L``...) divided by their multiplier
        and rounded.
    force : bool
        Overwrite an existing ``dst_path``.

    Returns
    -------
    str
        ``dst_path``.

    Raises
    ------
    LogError
        The source is not a DataFlash log, a message or column is unknown, a values array does
        not have one value per message, values cannot be stored in the column's type, or
        ``dst_path`` names the source (through a symbolic or hard link too).
    OutputExistsError
        ``dst_path`` exists and ``force`` is false.
    """
    src_path = os.fspath(src_path)
    _refuse_writing_over_input(dst_path, src_path, "rewrite_dataflash: ")
    log = decode_dataflash(src_path)
    patches = []
    for key, values in replacements.items():
        try:
            name, col = key
        except (TypeError, ValueError):
            raise LogError(f"replacement key {key!r} is not (message name, column)") from None
        # every column checked and encoded before anything is written
        patches += _field_patches(log, name, col, None, values)
    with atomic_path(dst_path, force=force, inputs=[src_path]) as tmp:
        shutil.copyfile(src_path, tmp)  # os.sendfile on Linux: the bytes never enter Python
        size = os.path.getsize(tmp)
        if size != log.size:
            raise LogError(f"{src_path}: the file changed while it was copied; try again")
        for positions, encoded in patches:
            _patch_file(tmp, size, positions, encoded)
    return dst_path
