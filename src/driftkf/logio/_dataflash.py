"""Fast ArduPilot DataFlash (.bin) decoder: the log's own FMT messages -> numpy structured arrays.

The file is memory-mapped and walked once, byte-exactly the way pymavlink's indexer walks it
(a message is ``0xA3 0x95 <type>`` followed by the body whose length the type's FMT message
declared; anything else is skipped one byte at a time until the next header). The walk is a
small numba loop over the bytes; every message type is then gathered and decoded at once into
a structured array whose dtype is built from the FMT format string, with the same scalings
pymavlink applies (``c``/``C``/``e``/``E`` divided by 100, ``L`` by 1e7; FMTU multipliers only
change units, never values, as in pymavlink).

Two robustness rules go beyond pymavlink, for damaged logs: an FMT message is only accepted when
its format string is valid, and after skipped bytes a header is only trusted when the message it
starts is followed by another header (or the end of the file), so garbage that happens to contain
``0xA3 0x95`` does not produce phantom messages.

References
----------
.. [1] ArduPilot, "Onboard log (DataFlash) format", libraries/AP_Logger/LogStructure.h.
.. [2] pymavlink, ``DFReader.py`` (``FORMAT_TO_STRUCT``, ``DFReader_binary``).
"""

from __future__ import annotations

import mmap
import os
from dataclasses import dataclass, field

import numba
import numpy as np

from .._errors import LogError
from .._output import atomic_path

__all__ = ["DataFlashLog", "DFFormat", "decode_dataflash", "rewrite_dataflash",
           "looks_like_dataflash", "FORMAT_CHARS", "apply_units"]

HEAD1 = 0xA3
HEAD2 = 0x95
FMT_TYPE = 0x80
FMT_LENGTH = 89

#: format char -> (numpy dtype of the stored value, multiplier pymavlink applies or None)
FORMAT_CHARS = {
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
    "M": ("<i1", None),   # pymavlink unpacks 'M' (flight mode) as a signed byte
    "q": ("<i8", None),
    "Q": ("<u8", None),
}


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
    """

    type: int
    name: str
    length: int
    format: str
    columns: list
    units: dict = field(default_factory=dict)
    instance_field: str | None = None
    decodable: bool = True

    @property
    def raw_dtype(self):
        """Packed dtype of the message body as stored in the file."""
        names, formats, offsets = [], [], []
        pos = 0
        for col, ch in zip(self.columns, self.format):
            dt = np.dtype(FORMAT_CHARS[ch][0])
            names.append(col)
            formats.append(dt)
            offsets.append(pos)
            pos += dt.itemsize
        return np.dtype({"names": names, "formats": formats, "offsets": offsets,
                         "itemsize": max(pos, 0)})

    @property
    def value_dtype(self):
        """Dtype of decoded values: scaled columns become float64, others keep their type."""
        out = []
        for col, ch in zip(self.columns, self.format):
            base, mult = FORMAT_CHARS[ch]
            out.append((col, np.float64 if mult is not None else base))
        return np.dtype(out)

    def body_size(self):
        return sum(np.dtype(FORMAT_CHARS[ch][0]).itemsize for ch in self.format)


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

    Valid: Length >= 3, a non-empty printable-ASCII name, format chars all known. (Whether the
    format's size matches Length is checked later: pymavlink steps by Length regardless.)
    """
    length = data[i + 4]
    if length < 3:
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


@numba.njit(cache=True, nogil=True)
def _walk_chunk(data, char_sizes, lengths, i, resyncing, offsets, types):
    """Walk from byte ``i`` until the end or until ``offsets`` is full.

    Output arrays are filled, never grown, here: reassigning an array inside numba's hot loop
    makes it several times slower. Returns (next i, messages stored, skipped bytes, invalid
    FMT headers, resyncing).
    """
    n = data.shape[0]
    cap = offsets.shape[0]
    count = 0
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
                if good and resyncing and end + 2 <= n:
                    good = data[end] == 0xA3 and data[end + 1] == 0x95
                if good:
                    if t == 0x80:
                        lengths[data[i + 3]] = fmt_len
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
    by another header or the end of the file. Returns (offsets, types, skipped_bytes, bad_fmt).
    """
    n = data.shape[0]
    lengths = np.zeros(256, np.int64)
    lengths[0x80] = FMT_LENGTH
    chunks_o, chunks_t = [], []
    i, skipped, bad_fmt, resyncing = 0, 0, 0, False
    cap = max(4096, n // 24)   # real logs average 30-60 bytes a message: one chunk
    while i + 3 <= n:
        offsets = np.empty(cap, np.int64)
        types = np.empty(cap, np.uint8)
        i, count, sk, bf, resyncing = _walk_chunk(data, char_sizes, lengths, i, resyncing,
                                                  offsets, types)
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


@numba.njit(cache=True, nogil=True)
def _group_by_type(offsets, types):
    """Offsets grouped by type, file order kept within a type (a counting sort), and the
    bounds: type t's offsets are ``grouped[bounds[t]:bounds[t + 1]]``."""
    bounds = np.zeros(257, np.int64)
    for t in types:
        bounds[t + 1] += 1
    for t in range(256):
        bounds[t + 1] += bounds[t]
    fill = bounds[:256].copy()
    grouped = np.empty(offsets.shape[0], np.int64)
    for r in range(offsets.shape[0]):
        t = types[r]
        grouped[fill[t]] = offsets[r]
        fill[t] += 1
    return grouped, bounds


@numba.njit(cache=True, nogil=True)
def _gather(data, offsets, start, size):
    """Rows of ``size`` bytes starting at ``offsets + start``: one copy, no index arrays."""
    out = np.empty((offsets.shape[0], size), np.uint8)
    for r in range(offsets.shape[0]):
        o = offsets[r] + start
        for c in range(size):   # a byte loop: slicing per row costs more for short rows
            out[r, c] = data[o + c]
    return out


def _parse_fmt(body):
    """DFFormat from an 89-byte FMT message, or None when it is not a valid one."""
    mtype, length = int(body[3]), int(body[4])
    name = _null_term(body[5:9])
    fmtstr = _null_term(body[9:25])
    cols = _null_term(body[25:89])
    if length < 3 or not name or not (name.isascii() and name.isprintable()) \
            or not fmtstr.isascii():
        return None
    if any(ch not in FORMAT_CHARS for ch in fmtstr):
        return None
    names = [] if cols == "" else cols.split(",")
    f = DFFormat(type=mtype, name=name, length=length, format=fmtstr,
                 columns=_unique_columns(names, len(fmtstr)))
    f.decodable = f.body_size() == length - 3
    return f


# ------------------------------------------------------------------------------------ the log

class DataFlashLog:
    """A DataFlash log decoded once: per-type structured arrays, and file offsets.

    Use :func:`decode_dataflash` to build one. Arrays are decoded on first request and kept.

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
        Bytes that were not part of any message (garbage, truncated tail).
    warnings : list of str
    """

    def __init__(self, path, data, offsets, types, skipped, formats_by_type, warnings):
        self.path = os.fspath(path)
        self._data = data
        self.size = int(data.shape[0])
        self.skipped_bytes = int(skipped)
        self.warnings = list(warnings)
        self._by_type = formats_by_type
        self.formats = {f.name: f for f in formats_by_type.values()}
        grouped, bounds = _group_by_type(offsets, types)
        self._offsets = {}
        for t, f in formats_by_type.items():
            lo, hi = bounds[t], bounds[t + 1]
            if hi > lo:
                self._offsets[f.name] = grouped[lo:hi]
        self.counts = {name: int(len(o)) for name, o in self._offsets.items()}
        self._cache = {}

    @property
    def names(self):
        """Names of the message types that occur in the log, sorted."""
        return sorted(self._offsets)

    def offsets(self, name):
        """File byte offsets (of the 0xA3 header byte) of every ``name`` message, in file order."""
        return self._offsets.get(name, np.empty(0, np.int64))

    def raw(self, name, limit=None):
        """Messages ``name`` as stored (packed dtype, unscaled), or an empty array.

        ``limit`` keeps only the first ``limit`` messages (cheap peeks at large types).
        """
        f = self.formats.get(name)
        if f is None:
            return np.empty(0, dtype=[])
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

    def select(self, name, rows=None):
        """Messages ``name`` (optionally only ``rows``) as stored: packed, unscaled.

        One pass over those messages' bytes; take columns with :meth:`scaled`.
        """
        f = self.formats.get(name)
        if f is None:
            raise LogError(f"{self.path}: no message {name}")
        offs = self.offsets(name)
        if rows is not None:
            offs = offs[rows]
        if not f.decodable or len(offs) == 0 or f.length == 3:
            return np.zeros(len(offs) if f.decodable else 0, dtype=f.raw_dtype)
        self._check_unchanged()
        return _gather(self._data, offs, 3, f.length - 3).view(f.raw_dtype).reshape(len(offs))

    def scaled(self, name, block, col):
        """Column ``col`` of a :meth:`select` block with pymavlink's value (scaling applied)."""
        f = self.formats[name]
        mult = FORMAT_CHARS[f.format[f.columns.index(col)]][1]
        raw = block[col]
        if mult is None:
            return raw
        if 0.0 < mult < 1.0:
            return raw.astype(np.float64) / (1.0 / mult)
        return raw.astype(np.float64) * mult

    def column(self, name, col, rows=None):
        """One column of messages ``name`` (optionally only ``rows``), with pymavlink's values.

        Reads just that column's bytes from the file: the cheap way to get a few columns of a
        large message type. Equals ``messages(name)[col][rows]``.
        """
        f = self.formats.get(name)
        if f is None or col not in f.columns:
            raise LogError(f"{self.path}: no column {name}.{col}")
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

    def messages(self, name):
        """Messages ``name`` as a structured array with pymavlink's values.

        Scaled columns (format chars ``cCeEL``) are float64 divided exactly as pymavlink
        divides them; other numbers keep their stored type (float32 stays float32, so
        ``float(value)`` equals pymavlink's); strings are raw bytes (see :func:`text`).
        Unknown names give an empty array.
        """
        if name in self._cache:
            return self._cache[name]
        f = self.formats.get(name)
        if f is None:
            return np.empty(0, dtype=[])
        raw = self.raw(name)
        if all(FORMAT_CHARS[ch][1] is None for ch in f.format):
            # nothing to scale: the stored layout is the value layout (no copy)
            self._cache[name] = raw
            return raw
        out = np.empty(len(raw), dtype=f.value_dtype)
        for col, ch in zip(f.columns, f.format):
            mult = FORMAT_CHARS[ch][1]
            if mult is None:
                out[col] = raw[col]
            elif 0.0 < mult < 1.0:
                # pymavlink divides by 1/mult (more accurate than multiplying); do the same
                out[col] = raw[col].astype(np.float64) / (1.0 / mult)
            else:
                out[col] = raw[col].astype(np.float64) * mult
        self._cache[name] = out
        return out

    def message_counts(self):
        return dict(self.counts)

    def _check_unchanged(self):
        # The file is memory-mapped: reading pages of a file truncated since would crash the
        # process (SIGBUS), so a shrunk file is refused before touching the mapping.
        if self._data is None:
            raise LogError(f"{self.path}: log closed")
        try:
            now = os.path.getsize(self.path)
        except OSError:
            now = self.size   # removed or renamed: the mapping still holds the old inode
        if now < self.size:
            raise LogError(f"{self.path}: the file shrank since it was read; read it again")

    def close(self):
        self._cache.clear()
        self._data = None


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


def _apply_units(formats_by_type, data, offsets, types, warnings):
    """Fill DFFormat.units / instance_field from UNIT, MULT and FMTU messages (as pymavlink)."""
    by_name = {f.name: f for f in formats_by_type.values()}

    def decode(name):
        f = by_name.get(name)
        if f is None or not f.decodable:
            return None
        offs = offsets[types == f.type]
        if len(offs) == 0:
            return None
        return _gather(data, offs, 3, f.length - 3).view(f.raw_dtype).reshape(len(offs))

    apply_units(formats_by_type, decode)


def apply_units(formats_by_type, decode):
    """Units and instance fields from UNIT/MULT/FMTU; ``decode(name)`` gives those messages
    (a structured array) or None. Shared by the binary and the text decoders."""
    unit_lookup, mult_lookup = {}, {}
    units = decode("UNIT")
    if units is not None and {"Id", "Label"} <= set(units.dtype.names):
        for row in units:
            if 0 <= int(row["Id"]) < 0x110000:   # a corrupt (negative) Id names no unit
                unit_lookup[chr(int(row["Id"]))] = _null_term(row["Label"])
    mults = decode("MULT")
    if mults is not None and {"Id", "Mult"} <= set(mults.dtype.names):
        for row in mults:
            if not 0 <= int(row["Id"]) < 0x110000:
                continue
            mult_lookup[chr(int(row["Id"]))] = float("%.7g" % float(row["Mult"]))
    fmtu = decode("FMTU")
    if fmtu is None or "FmtType" not in fmtu.dtype.names:
        return
    prefix = {1.0e-1: "d", 1.0e-2: "c", 1.0e-3: "m", 1.0e-6: "\u00b5", 1.0e-9: "n"}
    for row in fmtu:
        f = formats_by_type.get(int(row["FmtType"]))
        if f is None:
            continue
        uids = _null_term(row["UnitIds"]) if "UnitIds" in fmtu.dtype.names else ""
        mids = _null_term(row["MultIds"]) if "MultIds" in fmtu.dtype.names else ""
        inst = uids.find("#")
        if 0 <= inst < len(f.columns):
            f.instance_field = f.columns[inst]
        for i, col in enumerate(f.columns):
            unit = unit_lookup.get(uids[i], "") if i < len(uids) else ""
            if unit and FORMAT_CHARS[f.format[i]][1] is None and i < len(mids):
                m = mult_lookup.get(mids[i])
                if m is not None and m not in (0.0, 1.0):
                    unit = prefix.get(m, "%.4g " % m) + unit
            f.units[col] = unit


def decode_dataflash(path):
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
    data = _map_file(path)
    if data.shape[0] == 0:
        raise LogError(f"{path}: empty file")
    warnings = []
    formats_by_type = {}
    offsets, types, skipped, bad_fmt = _walk(data, _CHAR_SIZES)
    fmt_offs = offsets[types == FMT_TYPE]
    if len(fmt_offs) == 0:
        if bytes(data[:1 << 16]).lstrip().startswith(b"FMT,"):
            raise LogError(f"{path}: a text DataFlash log: read it with read_log; only binary "
                           "DataFlash (.bin) logs are decoded here and rewritten")
        raise LogError(f"{path}: not a DataFlash log (no valid FMT message)")
    for off in fmt_offs.tolist():
        f = _parse_fmt(data[off:off + FMT_LENGTH])
        if f is None:  # cannot happen: the walk validated it the same way
            continue
        old = formats_by_type.get(f.type)
        if old is not None and (old.name, old.length, old.format) != (f.name, f.length, f.format):
            # the walk stepped with each definition's length in turn, but one dtype cannot
            # decode both layouts: refuse to guess
            if old.decodable:
                warnings.append(f"message type {f.type} redefined ({old.name} {old.format!r} "
                                f"-> {f.name} {f.format!r}); its messages are not decoded")
            old.decodable = False
            continue
        if old is None:
            formats_by_type[f.type] = f
            if not f.decodable:
                warnings.append(f"{f.name}: FMT length {f.length} disagrees with format "
                                f"{f.format!r}; its messages are not decoded")
    if FMT_TYPE not in formats_by_type:
        formats_by_type[FMT_TYPE] = DFFormat(FMT_TYPE, "FMT", FMT_LENGTH, "BBnNZ",
                                             ["Type", "Length", "Name", "Format", "Columns"])
    if bad_fmt:
        warnings.append(f"{bad_fmt} invalid FMT message(s) ignored")
    if skipped:
        warnings.append(f"{skipped} byte(s) skipped (garbage, unknown types or truncation)")
    _apply_units(formats_by_type, data, offsets, types, warnings)
    return DataFlashLog(path, data, offsets, types, skipped, formats_by_type, warnings)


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


def rewrite_dataflash(src_path, dst_path, replacements, *, force=False):
    """Write a copy of a DataFlash log with some columns replaced in place.

    Every byte of the copy equals the source except the bytes of the replaced columns; the
    output is written atomically and an existing ``dst_path`` is refused unless ``force``.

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
        ``IMU.GyrX``). Values are stored with the column's type: floats as float32/float64,
        scaled integer columns (``c``, ``L``...) divided by their multiplier and rounded.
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
        not have one value per message, or values cannot be stored in the column's type.
    OutputExistsError
        ``dst_path`` exists and ``force`` is false.
    """
    src_path, dst_path = os.fspath(src_path), os.fspath(dst_path)
    if os.path.abspath(src_path) == os.path.abspath(dst_path):
        raise LogError("rewrite_dataflash: the output must not be the input log")
    log = decode_dataflash(src_path)
    patches = []
    for key, values in replacements.items():
        try:
            name, col = key
        except (TypeError, ValueError):
            raise LogError(f"replacement key {key!r} is not (message name, column)") from None
        f = log.formats.get(name)
        if f is None or not f.decodable or col not in f.columns:
            raise LogError(f"{name}.{col}: no such message column in {src_path}")
        offs = log.offsets(name)
        values = np.asarray(values)
        if values.shape != (len(offs),):
            raise LogError(f"{name}.{col}: {values.shape} values for {len(offs)} messages")
        i = f.columns.index(col)
        ch = f.format[i]
        if ch in "nNZa":
            raise LogError(f"{name}.{col}: string/array columns cannot be replaced")
        start = 3 + sum(np.dtype(FORMAT_CHARS[c][0]).itemsize for c in f.format[:i])
        patches.append((offs + start, _encode_column(values, ch, f"{name}.{col}")))
    out = np.array(log._data, copy=True)
    for positions, encoded in patches:
        width = encoded.dtype.itemsize
        as_bytes = encoded.view(np.uint8).reshape(len(encoded), width)
        for b in range(width):
            out[positions + b] = as_bytes[:, b]
    with atomic_path(dst_path, force=force) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(memoryview(out))
    return dst_path
