"""Text DataFlash (.log) decoder: ``NAME, v1, v2, ...`` lines -> numpy structured arrays.

A text log is what ArduPilot's tools write when a DataFlash log is dumped as text: one message
a line, its type name first, then its fields joined by ``", "`` (or ``","``), the message types
declared by ``FMT`` lines (``FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format,Columns``). The
file is read once, its lines grouped by message name, each type's fields split in one pass and
each column converted at once (Python's ``float``/``int``, as pymavlink converts a text field)
into a structured array with the dtype the FMT format chars imply (as the binary decoder,
:mod:`driftkf.logio._dataflash`). The values in a text log are already scaled (a
``c`` field is written divided by 100): pymavlink's ``DFReader_text`` builds its messages with
``apply_multiplier=False``, and nothing is multiplied here either. Everything downstream (channels,
references, parameters) is the binary path's, through the same :class:`DataFlashTextLog`
interface as :class:`~driftkf.logio._dataflash.DataFlashLog`.

As pymavlink: a line is split by the delimiter of the first ``FMT`` line; a message before
the FMT line of its type, or of an unknown type, is skipped; fields beyond the format are
ignored. Beyond pymavlink (which converts lazily and fails on access): a line with too few
fields, a field that does not parse as its type (or is out of its integer range) is skipped
and counted in the warnings; an FMT line with an invalid name or format chars is ignored.
Array fields (``a``, batch samples) have no text form pymavlink reads; their messages are not
decoded (warning).

References
----------
.. [1] pymavlink, ``DFReader.py`` (``DFReader_text``, ``DFMessage``).
.. [2] ArduPilot, "Onboard log (DataFlash) format", libraries/AP_Logger/LogStructure.h.
"""

from __future__ import annotations

import os

import numpy as np

from .._errors import LogError
from ._dataflash import FORMAT_CHARS, DFFormat, _unique_columns, apply_units

__all__ = ["DataFlashTextLog", "decode_dataflash_text", "looks_like_dataflash_text"]

_FMT_COLUMNS = "Type,Length,Name,Format,Columns"
_STRING_CHARS = "nNZ"


def looks_like_dataflash_text(head):
    """True when the first non-empty line of ``head`` (bytes) starts with ``FMT,``."""
    for line in bytes(head).splitlines():
        line = line.strip()
        if line:
            return line.startswith(b"FMT,")
    return False


def _text_dtype(fmt):
    """Value dtype of a text message: scaled chars are float64 (as the binary decoder's
    values), the others keep the stored type the FMT char implies."""
    out = []
    for col, ch in zip(fmt.columns, fmt.format):
        base, mult = FORMAT_CHARS[ch]
        out.append((col, np.float64 if mult is not None else base))
    return np.dtype(out)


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
    if len(fields) == 4 and fields[-1] == ",":
        fields = fields[:3] + ["", ""]   # an empty format and columns (pymavlink's rule)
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
        cols = _FMT_COLUMNS   # some text logs lack the Columns column (as pymavlink)
    if not name or not (name.isascii() and name.isprintable()) or "," in name:
        return None
    if not fmtstr.isascii() or any(ch not in FORMAT_CHARS for ch in fmtstr):
        return None
    names = [] if cols == "" else cols.split(",")
    f = DFFormat(type=mtype, name=name, length=length, format=fmtstr,
                 columns=_unique_columns(names, len(fmtstr)))
    f.decodable = "a" not in fmtstr
    return f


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
        Message name -> DFFormat (``decodable`` False for types with array fields or
        redefined with another layout).
    counts : dict
        Message name -> number of messages decoded.
    skipped_lines : int
        Non-empty lines not decoded (garbage, unknown type, too few fields, bad values).
    skipped_bytes : int
        Bytes of those lines.
    warnings : list of str
    """

    is_text = True

    def __init__(self, path, size, formats, arrays, offsets, skipped_lines, skipped_bytes,
                 warnings):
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
    def names(self):
        return sorted(self.counts)

    def offsets(self, name):
        return self._offsets.get(name, np.empty(0, np.int64))

    def messages(self, name):
        """Messages ``name`` as a structured array (values as written; empty if unknown)."""
        a = self._arrays.get(name)
        if a is not None:
            return a
        f = self.formats.get(name)
        return np.empty(0, dtype=[] if f is None else _text_dtype(f))

    def raw(self, name, limit=None):
        a = self.messages(name)
        return a if limit is None else a[:limit]

    def select(self, name, rows=None):
        if name not in self.formats:
            raise LogError(f"{self.path}: no message {name}")
        a = self.messages(name)
        return a if rows is None else a[rows]

    def scaled(self, name, block, col):
        return block[col]   # text values are already scaled

    def column(self, name, col, rows=None):
        f = self.formats.get(name)
        if f is None or col not in f.columns:
            raise LogError(f"{self.path}: no column {name}.{col}")
        v = self.messages(name)[col]
        return v if rows is None else v[rows]

    def message_counts(self):
        return dict(self.counts)

    def close(self):
        self._arrays = {}


def _split_lines(raw):
    """(lines as str, byte offset of each line)."""
    parts = raw.split(b"\n")
    lengths = np.fromiter((len(p) + 1 for p in parts), np.int64, len(parts))
    starts = np.concatenate(([0], np.cumsum(lengths)[:-1]))
    # only the line break is cut: a trailing ", " is an empty last (string) field
    return [p.decode("utf-8", "replace").lstrip().rstrip("\r\n") for p in parts], starts


def decode_dataflash_text(path):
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
    if not raw.strip():
        raise LogError(f"{path}: empty file")
    if not looks_like_dataflash_text(raw[:1 << 16]):
        raise LogError(f"{path}: not a text DataFlash log (no FMT line first)")
    lines, starts = _split_lines(raw)
    first = next(line for line in lines if line.strip())
    delimiter = ", " if first.startswith("FMT, ") else ","

    # group line numbers by message name (the text before the first comma)
    groups = {}
    for i, line in enumerate(lines):
        if line.strip():
            groups.setdefault(line.partition(",")[0], []).append(i)

    warnings = []
    formats, defined_at, bad_fmt = {}, {}, 0
    fmt_lines = set()
    for i in groups.get("FMT", []):
        fields = lines[i].split(delimiter)[1:]
        f = _parse_fmt_fields(fields, delimiter)
        if f is None:
            bad_fmt += 1
            continue
        fmt_lines.add(i)
        old = formats.get(f.name)
        if old is None:
            formats[f.name] = f
            defined_at[f.name] = i
            if not f.decodable:
                warnings.append(f"{f.name}: array fields ('a') are not read from text logs; "
                                "its messages are not decoded")
        elif (old.format, old.columns) != (f.format, f.columns) and old.decodable:
            warnings.append(f"message {f.name} redefined ({old.format!r} -> {f.format!r}); "
                            "its messages are not decoded")
            old.decodable = False
    if not fmt_lines:
        raise LogError(f"{path}: no valid FMT line in this text DataFlash log")
    if "FMT" not in formats:   # a log without FMT's own definition: pymavlink's built-in one
        formats["FMT"] = DFFormat(0x80, "FMT", 89, "BBnNZ", _FMT_COLUMNS.split(","))
    defined_at["FMT"] = -1     # FMT lines define themselves

    arrays, offsets = {}, {}
    used = 0
    short = nonnumeric = 0
    for name, idx in groups.items():
        f = formats.get(name)
        if f is None or not f.decodable:
            continue
        idx = np.asarray(idx, np.int64)
        if name == "FMT":
            idx = np.array(sorted(fmt_lines), np.int64)
        idx = idx[idx > defined_at[name]]   # before its FMT line a type is unknown
        n = len(f.format)
        kept, keep, flat = [], [], []
        for i in idx.tolist():
            line = lines[i]
            if name == "FMT" and delimiter == ",":   # the Columns field holds commas
                fields = line.split(delimiter)
                if len(fields) < n + 1:
                    short += 1
                    continue
                flat += fields[:5] + [",".join(fields[5:])]
                kept.append(line)
                keep.append(i)
                continue
            k = line.count(delimiter)
            if k < n:
                short += 1
                continue
            if k > n:   # fields beyond the format are ignored, as pymavlink ignores them
                line = delimiter.join(line.split(delimiter, n + 1)[:n + 1])
            kept.append(line)
            keep.append(i)
        # every kept line has exactly n delimiters: one join and one split give all the
        # fields, column j at j + 1, j + 1 + (n + 1), ...
        if not flat and n:
            flat = delimiter.join(kept).split(delimiter)
        dt = _text_dtype(f)
        out = np.zeros(len(kept), dt)
        bad = np.zeros(len(kept), bool)
        if kept:
            for j, col in enumerate(f.columns):
                vals, b = _parse_column(flat[j + 1::n + 1], dt[col])
                out[col] = vals
                bad |= b
        nonnumeric += int(np.count_nonzero(bad))
        keep = np.asarray(keep, np.int64)[~bad]
        arrays[name] = out[~bad]
        offsets[name] = starts[keep] if len(keep) else np.empty(0, np.int64)
        used += len(keep)

    nonempty = [i for i, line in enumerate(lines) if line.strip()]
    skipped_lines = len(nonempty) - used
    skipped_bytes = 0
    if skipped_lines:
        used_set = set()
        for name in arrays:
            used_set.update(np.searchsorted(starts, offsets[name]).tolist())
        skipped_bytes = sum(len(lines[i]) for i in nonempty if i not in used_set)
        warnings.append(f"{skipped_lines} line(s) skipped ({short} with too few fields, "
                        f"{nonnumeric} with bad values, {bad_fmt} invalid FMT, the others "
                        "garbage or of unknown or undecoded types)")
    if used == 0 or all(k == "FMT" for k in arrays if len(arrays[k])):
        raise LogError(f"{path}: no message decoded from this text DataFlash log")

    by_type = {f.type: f for f in formats.values()}
    apply_units(by_type, lambda name: arrays.get(name) if name in arrays and len(arrays[name])
                else None)
    return DataFlashTextLog(path, len(raw), formats, arrays, offsets, skipped_lines,
                            skipped_bytes, warnings)
