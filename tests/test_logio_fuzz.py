"""Damaged logs: 10,000 mutations of the shared logs, read from bytes in memory.

The corpus is a prefix of every shared log (DataFlash .bin, MAVLink .tlog) and text DataFlash
logs dumped by pymavlink from the shared .bin logs (there is no real text log). Each mutation
is read with ``read_log_bytes`` (the code of ``read_log``, without a file): whatever the damage
it returns a LogData or raises a one-line LogError, never another exception. What is kept is
checked too, against the reader on the undamaged log (whose agreement with pymavlink is
test_logio_acceptance's and test_logio_text's):

- before the damage: every message that ends before the first damaged byte (plus the reader's
  look-ahead: the next header for DataFlash, the next packet for a tlog) is decoded at the same
  offset with the same values, so the number of valid messages kept before it is the
  undamaged log's;
- DataFlash ``skipped_bytes`` is exactly the bytes outside every message found;
- damage whose effect is known exactly: garbage between messages (skipped bytes grow by its
  length, no message lost), a UTF-8 byte order mark, zeroed timestamps and NaN samples (every
  message kept, the damaged values where they were put), fake headers (garbage holding valid
  message headers: nothing real lost beyond the resync bound), FMT redefinitions (the messages
  of the first definition kept with their values; an identical FMT changes nothing).

No wall-clock assertion: speed, including on pathological input, is measured by
benchmarks/bench_logio.py. ``DRIFTKF_FUZZ_SEED`` draws another set of mutations.
"""

import os
import struct

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import driftkf
from _logio_reference import dump_text
from driftkf import LogError
from driftkf.logio import _tlog
from driftkf.logio._dataflash import decode_dataflash, decode_dataflash_data
from driftkf.logio._dataflash_text import decode_dataflash_text_data
from driftkf.logio._reader import read_log_bytes

pytestmark = pytest.mark.real_data

SEED = int(os.environ.get("DRIFTKF_FUZZ_SEED", "17"))
N_BIN, N_TEXT, N_TLOG = 6500, 1000, 2500  # 10,000 mutations in all
BLOCKS = 5  # each format's cases in 5 tests
BIN_PREFIX, TLOG_PREFIX = 64_000, 64_000
TEXT_SOURCES = [
    "erle_pxf_copter_6-3-2014_1.BIN",
    "bruno_2021-12-08_15-42-00.bin",
    "pymavlink_test.BIN",
    "methodic_backend_log_80k.bin",
]
TEXT_PREFIX = 12_000
DF_LOOKAHEAD = 2  # a DataFlash message may be checked against the next header
TLOG_LOOKAHEAD = 8 + 10 + 255 + 2 + 13  # a tlog packet against the next packet's frame
RESYNC_BOUND = 1024  # real messages after fake headers are all found past this
BOM = b"\xef\xbb\xbf"
HEAD = b"\xa3\x95"

_NAME_IDS = {}


def _nid(name):
    return _NAME_IDS.setdefault(name, len(_NAME_IDS))


# ----------------------------------------------------------------------------------- corpus


class Base:
    """One undamaged log and what the reader makes of it."""

    def __repr__(self):
        return f"<{self.kind} {self.name}>"


def _df_table(df, text=None):
    """(keys, ends, lengths) of every message a DataFlash or text log exposes, by offset.
    A key is offset * 4096 + name id; ``text``: the log's bytes (line ends from newlines)."""
    keys, ends = [], []
    nl = None if text is None else np.flatnonzero(np.frombuffer(text, np.uint8) == 10)
    for name in df.names:
        parts = df.layouts(name) if text is None else [(None, df.offsets(name))]
        for f, o in parts:
            keys.append(o * 4096 + _nid(name))
            if text is None:
                ends.append(o + f.length)
            else:
                k = np.searchsorted(nl, o)
                # a last line without its line break is not a complete line (len + 1)
                ends.append(
                    np.where(k < len(nl), nl[np.minimum(k, len(nl) - 1)] + 1, len(text) + 1)
                    if len(nl)
                    else np.full(len(o), len(text) + 1)
                )
    if not keys:
        return np.empty(0, np.int64), np.empty(0, np.int64)
    keys, ends = np.concatenate(keys), np.concatenate(ends)
    order = np.argsort(keys, kind="stable")
    return keys[order], ends[order]


def _first_gyro_name(df):
    for name in ("IMU", "IMU2", "IMU3"):
        f = df.formats.get(name)
        if (
            f is not None
            and df.counts.get(name, 0) >= 8
            and {"GyrX"} <= set(f.columns)
            and f.columns[0] in ("TimeUS", "TimeMS")
        ):
            return name
    return None


def _bin_base(name, data):
    b = Base()
    b.kind, b.name, b.data = "bin", name, data
    b.df = decode_dataflash_data(data, name)
    b.keys, b.ends = _df_table(b.df)
    b.offs = b.keys // 4096
    # message starts followed directly by another message: where garbage can go between two
    # messages without touching either (base garbage, e.g. a torn block, is not one)
    nxt = np.append(b.offs[1:], -1)
    b.boundaries = b.offs[1:][(b.ends == nxt)[:-1]]
    b.boundaries = b.boundaries[b.boundaries > b.offs[0]]
    b.imu = _first_gyro_name(b.df)
    b.log = read_log_bytes(data, name)
    b.types = sorted({int(data[o + 2]) for o in b.offs if data[o + 2] != 0x80})
    fmts = {}
    for o in b.df.offsets("FMT"):
        body = bytes(data[o : o + 89])
        fmts[body[5:9].rstrip(b"\0").decode("ascii", "replace")] = (int(o), body)
    b.fmt_bodies = fmts
    return b


def _text_base(name, text):
    b = Base()
    b.kind, b.name, b.data = "text", name, text
    b.df = decode_dataflash_text_data(text, name)
    b.keys, b.ends = _df_table(b.df, text=text)
    b.log = read_log_bytes(text, name)
    b.lines = text.decode().split("\n")
    # lines of decoded, non-FMT messages: models for junk lines
    b.messages = [
        x for x in b.lines if x and not x.startswith("FMT, ") and x.split(", ")[0] in b.df.counts
    ]
    b.line_starts = np.concatenate(([0], np.cumsum([len(x) + 1 for x in b.lines])[:-1]))
    return b


def _tlog_base(name, data):
    b = Base()
    b.kind, b.name, b.data = "tlog", name, data
    arr = np.frombuffer(data, np.uint8)
    mav = _tlog._dialect()
    b.mav = mav
    pos, ids, status, hlen, plen, _ = _tlog._scan(arr, *_tlog._crc_tables(mav))
    b.pos, b.ids, b.status = pos, ids, status
    b.ends = (
        pos
        + 8
        + hlen.astype(np.int64)
        + plen
        + 2
        + np.where(
            (arr[pos + 8] == 0xFD) & (arr[np.minimum(pos + 10, len(arr) - 1)] & 1 == 1), 13, 0
        )
    )
    b.tl = _tlog.read_tlog_data(arr, name)
    b.log = read_log_bytes(data, name)
    b.id_of = {n: getattr(mav, f"MAVLINK_MSG_ID_{n}") for n in b.tl.arrays}
    b.good_starts = pos[status == 0]
    b.plen = plen
    # starts of good packets right after a good packet: garbage can go between them without
    # changing how either is judged (a bad-checksum packet is judged by what follows it)
    ok = (status[1:] == 0) & (status[:-1] == 0) & (b.ends[:-1] == pos[1:])
    b.safe = pos[1:][ok]
    return b


def _gyro_prefix(data, df, minimum, count=40):
    """A prefix of ``minimum`` bytes, longer if needed to hold ``count`` messages of a gyro
    type."""
    name = _first_gyro_name(df)
    if name is None:
        return data[:minimum]
    o = df.offsets(name)
    end = int(o[min(count - 1, len(o) - 1)]) + df.formats[name].length
    return data[: max(minimum, end + 1)]


@pytest.fixture(scope="session")
def corpus(real_data, tmp_path_factory):
    logs = real_data / "logs"
    out = {"bin": [], "text": [], "tlog": []}
    tmp = tmp_path_factory.mktemp("fuzz")
    for name in sorted(os.listdir(logs)):
        data = (logs / name).read_bytes()
        if name.lower().endswith(".tlog"):
            out["tlog"].append(_tlog_base(name, data[:TLOG_PREFIX]))
            continue
        full = decode_dataflash(logs / name)
        out["bin"].append(_bin_base(name, _gyro_prefix(data, full, BIN_PREFIX)))
        if name in TEXT_SOURCES:
            prefix = _gyro_prefix(data, full, TEXT_PREFIX, count=20)
            path = dump_text(prefix, tmp / f"{name}.log")
            out["text"].append(_text_base(name + ".log", path.read_bytes()))
    assert len(out["bin"]) >= 8 and len(out["tlog"]) >= 6 and len(out["text"]) == 4
    return out


# ------------------------------------------------------------------------- generic damage


def _generic(rng, data, allow_a3=True):
    """Truncate, flip, splice, insert or duplicate bytes: (name, damaged bytes)."""
    n = len(data)
    op = ("truncate", "flip", "splice", "insert", "duplicate")[rng.integers(5)]
    i, j = np.sort(rng.integers(0, n, 2))
    if op == "truncate":
        return op, data[:i]
    if op == "flip":
        arr = bytearray(data)
        for k in rng.integers(i, n, rng.integers(1, 33)):
            arr[k] ^= int(rng.integers(1, 256))
        return op, bytes(arr)
    if op == "splice":
        return op, data[:i] + data[j:]
    if op == "insert":
        return op, data[:i] + rng.bytes(int(rng.integers(1, 600))) + data[i:]
    return op, data[:j] + data[i:j] + data[j:]


def _first_diff(a, b):
    n = min(len(a), len(b))
    x = np.frombuffer(a, np.uint8, n) != np.frombuffer(b, np.uint8, n)
    return int(np.argmax(x)) if x.any() else n


def _garbage(rng, size, avoid):
    g = rng.integers(0, 256, size).astype(np.uint8)
    for byte in avoid:
        g[g == byte] = byte ^ 0x01
    return g.tobytes()


def _read(data, name):
    """read_log_bytes: a LogData (checked for consistency) or None for a one-line LogError."""
    try:
        log = read_log_bytes(data, name)
    except LogError as exc:
        assert "\n" not in str(exc)
        return None
    assert log.imus, "a LogData always has a gyro channel"
    for c in list(log.channels.values()) + list(log.references.values()):
        assert c.times.shape == c.values.shape, c.name
        if c.rows is not None:
            assert c.rows.shape == c.values.shape, c.name
    return log


# -------------------------------------------------------------------------------- DataFlash


def _bin_case(rng, b):
    """(op, damaged bytes, extra check or None)."""
    ops = ("generic", "garbage", "bom", "fake_headers", "fmt_redefine", "zero_time", "nan")
    op = ops[rng.integers(len(ops))]
    data = b.data
    if op == "generic":
        name, out = _generic(rng, data)
        return name, out, None
    if op == "bom":
        return op, BOM + data, lambda log, df: _check_shifted(b, df, 0, 3, 3)
    if op == "garbage":
        at = int(rng.choice(b.boundaries))
        g = _garbage(rng, int(rng.integers(1, 400)), [0xA3])
        return (
            op,
            data[:at] + g + data[at:],
            lambda log, df: _check_shifted(b, df, at, len(g), len(g)),
        )
    if op == "fake_headers":
        at = int(rng.choice(b.boundaries))
        g = bytearray(_garbage(rng, int(rng.integers(16, 600)), [0xA3]))
        for k in rng.integers(0, len(g) - 3, rng.integers(1, 8)):
            g[k : k + 3] = HEAD + bytes([int(rng.choice(b.types))])
        g = bytes(g)
        return op, data[:at] + g + data[at:], lambda log, df: _check_fake(b, df, at, len(g))
    if op == "fmt_redefine":
        return _fmt_redefine(rng, b)
    if b.imu is None:
        name, out = _generic(rng, data)
        return name, out, None
    f = b.df.formats[b.imu]
    offs = b.df.offsets(b.imu)
    rows = np.sort(
        rng.choice(len(offs), int(rng.integers(1, min(50, len(offs)) + 1)), replace=False)
    )
    arr = np.frombuffer(data, np.uint8).copy()
    if op == "zero_time":
        width = 8 if f.format[0] == "Q" else 4
        for k in range(width):
            arr[offs[rows] + 3 + k] = 0
        return op, arr.tobytes(), lambda log, df: _check_zero_time(b, log, df, rows)
    i = f.columns.index("GyrX")
    start = 3 + sum(
        np.dtype(driftkf.logio._dataflash.FORMAT_CHARS[c][0]).itemsize for c in f.format[:i]
    )
    for k, byte in enumerate(struct.pack("<f", float("nan"))):
        arr[offs[rows] + start + k] = byte
    return op, arr.tobytes(), lambda log, df: _check_nan(b, log, df, rows)


def _fmt_redefine(rng, b):
    """Insert an FMT message for a type the log uses: one column more or fewer, another
    length only, a new name, or an identical copy."""
    names = [
        n
        for n in b.fmt_bodies
        if n in b.df.counts
        and n not in ("FMT",)
        and b.df.formats[n].decodable
        and b.df.counts[n] >= 2
    ]
    name = names[rng.integers(len(names))]
    fmt_off, body = b.fmt_bodies[name]
    after = b.boundaries[b.boundaries > fmt_off]
    at = int(rng.choice(after)) if len(after) else int(b.boundaries[-1])
    f = bytearray(body)
    fs = bytes(f[9:25]).rstrip(b"\0")
    cols = bytes(f[25:89]).rstrip(b"\0")
    how = ("more", "fewer", "length", "rename", "same")[rng.integers(5)]
    if how == "more" and len(fs) < 16 and len(cols) < 62:
        f[4] += 4
        f[9:25] = (fs + b"f").ljust(16, b"\0")
        f[25:89] = (cols + b",Z9").ljust(64, b"\0")
    elif how == "fewer" and len(fs) > 1:
        size = np.dtype(driftkf.logio._dataflash.FORMAT_CHARS[chr(fs[-1])][0]).itemsize
        f[4] -= size
        f[9:25] = fs[:-1].ljust(16, b"\0")
        f[25:89] = cols.rsplit(b",", 1)[0].ljust(64, b"\0")
    elif how == "length":  # stays a valid FMT (3..255), its format no longer fits
        step = int(rng.integers(1, 40))
        f[4] = f[4] + step if f[4] + step <= 255 else max(3, f[4] - step)
    elif how == "rename":
        f[5:9] = b"ZZQ" + bytes([0x30 + int(rng.integers(10))])
    else:
        how = "same"
    assert len(f) == 89
    damaged = b.data[:at] + bytes(f) + b.data[at:]
    return f"fmt_redefine_{how}", damaged, lambda log, df: _check_redefined(b, df, name, at, how)


def _df_of(log, data, name):
    if log is not None:
        return log._source
    try:
        return decode_dataflash_data(np.frombuffer(data, np.uint8), name)
    except LogError:
        return None


def _check_bin(b, data, check, tag):
    log = _read(data, b.name)
    df = _df_of(log, data, b.name)
    at = _first_diff(b.data, data)
    expected = b.keys[b.ends + DF_LOOKAHEAD <= at]
    if df is None:
        fmt_id = _NAME_IDS.get("FMT")
        assert not np.any(expected % 4096 == fmt_id), f"{tag}: valid FMT before the damage"
    else:
        keys, ends = _df_table(df)
        got = keys[ends + DF_LOOKAHEAD <= at]
        # the valid messages before the damage: all kept, at their offsets, nothing added
        assert_array_equal(got, expected, err_msg=f"{tag}: messages before byte {at}")
        # skipped bytes are exactly those outside every message found (decoded or not)
        covered = int(np.sum(ends - keys // 4096)) + sum(
            len(o) * f.length for parts in df.undecoded.values() for f, o in parts
        )
        assert df.skipped_bytes == len(data) - covered, tag
    if check is not None:
        assert df is not None, f"{tag}: nothing decoded"
        check(log, df)
    return log


def _shifted(b, at, shift):
    offs = b.keys // 4096
    return np.where(offs >= at, b.keys + shift * 4096, b.keys)


def _check_shifted(b, df, at, shift, garbage):
    """Garbage of ``garbage`` bytes at ``at``: every message kept, shifted."""
    keys, _ = _df_table(df)
    assert_array_equal(keys, _shifted(b, at, shift))
    assert df.skipped_bytes == b.df.skipped_bytes + garbage
    assert any("skipped" in w for w in df.warnings)


def _check_fake(b, df, at, size):
    """Fake headers in garbage at ``at``: the real messages past the resync bound are all
    found (shifted); within it at most what the phantoms' bytes cover is lost."""
    keys, ends = _df_table(df)
    want = _shifted(b, at, size)
    far = want[(b.keys // 4096) >= at + RESYNC_BOUND]
    assert np.isin(far, keys).all(), "real messages lost past the resync bound"
    lost = want[~np.isin(want, keys)]
    phantoms = keys[~np.isin(keys, want)]
    assert np.all((lost // 4096 >= at) & (lost // 4096 < at + size + RESYNC_BOUND))
    assert np.all((phantoms // 4096 >= at) & (phantoms // 4096 < at + size + RESYNC_BOUND))


def _check_redefined(b, df, name, at, how):
    if how == "same":
        keys, _ = _df_table(df)
        want = np.sort(np.append(_shifted(b, at, 89), at * 4096 + _nid("FMT")))
        assert_array_equal(keys, want)
        assert not any("redefined" in w for w in df.warnings)
        return
    assert any("redefined" in w for w in df.warnings)
    ref = b.df.messages(name)
    before = int(np.count_nonzero(b.df.offsets(name) < at))
    got = df.messages(name)
    assert len(got) >= before
    for col in ref.dtype.names if before else ():
        x, y = got[col][:before], ref[col][:before]
        if y.dtype.kind in "iuf":
            x, y = x.astype(np.float64), y.astype(np.float64)
        assert_array_equal(x, y, err_msg=f"{name}.{col} before the redefinition")


def _imu_channels(log, b):
    """The gyro x channels of b.imu (one per instance)."""
    chans = [c for c in log.channels.values() if c.source == (b.imu, "GyrX")]
    assert chans
    return chans


def _check_zero_time(b, log, df, rows):
    assert_array_equal(_df_table(df)[0], b.keys)
    assert log is not None
    f = b.df.formats[b.imu]
    for c in _imu_channels(log, b):
        ref = b.log.channels[c.name]
        zeroed = np.isin(c.rows, rows)
        assert_array_equal(c.rows, ref.rows)
        assert_allclose(c.times[zeroed] + log.time_origin, 0.0, atol=1e-9)
        assert_allclose(
            c.times[~zeroed] + log.time_origin,
            ref.times[~zeroed] + b.log.time_origin,
            rtol=0,
            atol=1e-6,
        )
        assert_array_equal(c.values, ref.values)
    assert np.all(df.messages(b.imu)[f.columns[0]][rows] == 0)


def _check_nan(b, log, df, rows):
    assert_array_equal(_df_table(df)[0], b.keys)
    gx = df.messages(b.imu)["GyrX"]
    assert_array_equal(np.flatnonzero(np.isnan(gx)), rows)
    assert log is not None
    for c in _imu_channels(log, b):
        assert_array_equal(np.isnan(c.values), np.isin(c.rows, rows), err_msg=c.name)


def _run(kind, block, corpus, case, check):
    bases = corpus[kind]
    n = {"bin": N_BIN, "text": N_TEXT, "tlog": N_TLOG}[kind] // BLOCKS
    seen = {}
    for k in range(n):
        rng = np.random.default_rng([SEED, block, k, ("bin", "text", "tlog").index(kind)])
        b = bases[int(rng.integers(len(bases)))]
        op, data, extra = case(rng, b)
        tag = f"{kind} {b.name} {op} (seed {SEED}, block {block}, case {k})"
        check(b, data, extra, tag)
        seen[op] = seen.get(op, 0) + 1
    return seen


@pytest.mark.parametrize("block", range(BLOCKS))
def test_damaged_dataflash(corpus, block):
    seen = _run("bin", block, corpus, _bin_case, _check_bin)
    assert {"bom", "garbage", "fake_headers", "zero_time", "nan"} <= set(seen)
    assert any(op.startswith("fmt_redefine") for op in seen)


# ------------------------------------------------------------------------------------- text


def _text_case(rng, b):
    ops = ("generic", "garbage_lines", "bom", "fmt_redefine", "zero_time", "nan")
    op = ops[rng.integers(len(ops))]
    text = b.data
    if op == "generic":
        name, out = _generic(rng, text)
        return name, out, None
    if op == "bom":
        return op, BOM + text, lambda log, df: _check_text_shifted(b, df, 0, 3, 0)
    lines = b.lines
    if op == "garbage_lines":
        k = int(rng.integers(1, len(lines) - 1))
        real = b.messages[int(rng.integers(len(b.messages)))]
        fields = real.split(", ")
        numeric = [j for j, ch in enumerate(b.df.formats[fields[0]].format) if ch not in "nNZ"]
        junk = []
        for _ in range(int(rng.integers(1, 6))):
            kind = rng.integers(4)
            if kind == 0 and len(fields) > 2:  # a known name, too few fields
                junk.append(", ".join(fields[: len(fields) // 2]))
            elif kind == 1 and numeric:  # every field, one not a number
                bad = list(fields)
                bad[1 + numeric[int(rng.integers(len(numeric)))]] = "x#"
                junk.append(", ".join(bad))
            elif kind == 2:  # an unknown name
                junk.append("QQQQ, " + ", ".join(fields[1:]))
            else:  # binary junk without a line break
                junk.append("\ufffd" + rng.bytes(20).replace(b"\n", b" ").decode("latin-1"))
        junk = [j for j in junk if j.strip() and j != real]
        at = int(b.line_starts[k])
        insert = ("\n".join(junk) + "\n").encode()
        return (
            op,
            text[:at] + insert + text[at:],
            lambda log, df: _check_text_shifted(b, df, at, len(insert), len(junk)),
        )
    if op == "fmt_redefine":
        fmts = [
            i
            for i, x in enumerate(lines)
            if x.startswith("FMT, ")
            and x.split(", ")[3] in b.df.counts
            and x.split(", ")[3] != "FMT"
        ]
        i = fmts[int(rng.integers(len(fmts)))]
        fields = lines[i].split(", ")
        how = ("same", "more", "rename")[rng.integers(3)]
        if how == "more":
            fields = fields[:2] + [
                str(int(fields[2]) + 4),
                fields[3],
                fields[4] + "f",
                ", ".join(fields[5:]) + ",Z9",
            ]
        elif how == "rename":
            fields = fields[:3] + ["ZZQ9"] + fields[4:]
        k = int(rng.integers(i + 1, len(lines) - 1))
        at = int(b.line_starts[k])
        insert = (", ".join(fields) + "\n").encode()
        return (
            f"fmt_redefine_{how}",
            text[:at] + insert + text[at:],
            lambda log, df: _check_text_redefined(b, df, at, insert, how, lines[i].split(", ")[3]),
        )
    imu = _first_gyro_name(b.df)
    idx = [i for i, x in enumerate(lines) if x.startswith(imu + ", ")]
    rows = np.sort(rng.choice(len(idx), int(rng.integers(1, min(30, len(idx)) + 1)), replace=False))
    col = 1 if op == "zero_time" else 1 + b.df.formats[imu].columns.index("GyrX")
    new = list(lines)
    for r in rows:
        fields = new[idx[r]].split(", ")
        fields[col] = "0" if op == "zero_time" else "nan"
        new[idx[r]] = ", ".join(fields)
    return op, "\n".join(new).encode(), lambda log, df: _check_text_values(b, df, imu, rows, op)


def _check_text(b, data, check, tag):
    log = _read(data, b.name)
    df = log._source if log is not None else None
    if df is None:
        try:
            df = decode_dataflash_text_data(data, b.name)
        except LogError:
            df = None
    at = _first_diff(b.data, data)
    expected = b.keys[b.ends <= at]
    if df is None:
        fmt_id = _NAME_IDS.get("FMT")
        assert np.all(expected % 4096 == fmt_id), f"{tag}: messages before the damage lost"
    else:
        keys, ends = _df_table(df, text=data)
        assert_array_equal(keys[ends <= at], expected, err_msg=f"{tag}: lines before byte {at}")
        # every non-blank line is a message or a skipped line
        body = data[len(BOM) :] if data.startswith(BOM) else data
        nonblank = sum(1 for p in body.split(b"\n") if p.decode("utf-8", "replace").strip())
        assert df.skipped_lines == nonblank - sum(df.counts.values()), tag
    if check is not None:
        assert df is not None, f"{tag}: nothing decoded"
        check(log, df)


def _check_text_shifted(b, df, at, shift, junk):
    keys = np.sort(np.concatenate([df.offsets(n) * 4096 + _nid(n) for n in df.names]))
    assert_array_equal(keys, np.sort(_shifted(b, at, shift)))
    assert df.skipped_lines == b.df.skipped_lines + junk


def _check_text_redefined(b, df, at, insert, how, name):
    keys = np.sort(np.concatenate([df.offsets(n) * 4096 + _nid(n) for n in df.names]))
    want = _shifted(b, at, len(insert))
    if how in ("same", "rename"):
        # an identical FMT line, or one for another name: every line read as before
        assert_array_equal(keys, np.sort(np.append(want, at * 4096 + _nid("FMT"))))
        assert not any("redefined" in w for w in df.warnings)
    else:
        # the lines of ``name`` after it lack the new field: skipped; every other kept
        kept = want[(want // 4096 < at) | (want % 4096 != _nid(name))]
        assert_array_equal(keys, np.sort(np.append(kept, at * 4096 + _nid("FMT"))))
        assert any("redefined" in w for w in df.warnings)


def _check_text_values(b, df, imu, rows, op):
    assert df.message_counts() == b.df.message_counts()
    got, ref = df.messages(imu), b.df.messages(imu)
    if op == "zero_time":
        col = b.df.formats[imu].columns[0]
        assert_array_equal(np.flatnonzero(got[col] != ref[col]), rows[ref[col][rows] != 0])
        assert np.all(got[col][rows] == 0)
    else:
        assert_array_equal(np.flatnonzero(np.isnan(got["GyrX"])), rows)


@pytest.mark.parametrize("block", range(BLOCKS))
def test_damaged_text_log(corpus, block):
    seen = _run("text", block, corpus, _text_case, _check_text)
    assert {"bom", "garbage_lines", "zero_time", "nan"} <= set(seen)


# ------------------------------------------------------------------------------------- tlog


def _x25(data, extra):
    """X.25 checksum (pymavlink's implementation: an independent reference)."""
    from pymavlink.generator.mavcrc import x25crc

    crc = x25crc(data)
    crc.accumulate(bytes([extra]))
    return crc.crc


def _tlog_case(rng, b):
    ops = ("generic", "garbage", "bom", "fake_headers", "zero_time", "nan")
    op = ops[rng.integers(len(ops))]
    data = b.data
    if op == "generic":
        name, out = _generic(rng, data)
        return name, out, None
    if op == "bom":
        return op, BOM + data, lambda log, tl: _check_tlog_same(b, tl, 3)
    if op in ("garbage", "fake_headers"):
        at = int(rng.choice(b.safe))
        g = bytearray(_garbage(rng, int(rng.integers(40, 400)), [0xFE, 0xFD]))
        if op == "fake_headers":
            # a plausible receive time, a start byte and a header of a known message, with
            # a checksum that fails (a phantom would need a 2**-16 coincidence)
            # (not at the very start: a damaged packet right at a packet boundary, whose end
            # lands on the next packet, is a bad packet, not garbage)
            stamp = bytes(data[int(rng.choice(b.good_starts)) :][:8])
            for k in rng.integers(1, len(g) - 20, rng.integers(1, 6)):
                g[k : k + 8] = stamp
                g[k + 8] = 0xFE
                g[k + 9] = int(rng.integers(0, 40))
                g[k + 13] = 27  # RAW_IMU's id
        damaged = data[:at] + bytes(g) + data[at:]
        if op == "fake_headers" and _has_valid_packet(b, damaged, at, len(g)):
            op = "fake_headers_dropped"
            damaged = data[:at] + _garbage(rng, len(g), [0xFE, 0xFD]) + data[at:]
        return op, damaged, lambda log, tl: _check_tlog_same(b, tl, len(g))
    name = "RAW_IMU" if op == "zero_time" else "ATTITUDE"
    if name not in b.tl.arrays:
        name = "RAW_IMU"
        op = "zero_time"
    mid = b.id_of[name]
    sel = (b.status == 0) & (b.ids == mid)
    starts = b.pos[sel]
    cand = np.arange(len(starts))
    if op == "nan":  # roll must be in the payload (MAVLink 2 drops trailing zeros)
        cand = cand[b.plen[sel] >= 8]
    rows = np.sort(rng.choice(cand, int(rng.integers(1, min(20, len(cand)) + 1)), replace=False))
    arr = bytearray(data)
    for r in rows:
        p = int(starts[r])
        if op == "zero_time":
            arr[p : p + 8] = bytes(8)
            continue
        # ATTITUDE roll (the first float after time_boot_ms) set to NaN, checksum redone
        v1 = arr[p + 8] == 0xFE
        hlen = 6 if v1 else 10
        plen = arr[p + 9]
        pay = p + 8 + hlen
        arr[pay + 4 : pay + 8] = struct.pack("<f", float("nan"))
        crc = _x25(bytes(arr[p + 9 : pay + plen]), b.mav.mavlink_map[mid].crc_extra)
        arr[pay + plen : pay + plen + 2] = struct.pack("<H", crc)
    return op, bytes(arr), lambda log, tl: _check_tlog_values(b, log, tl, name, rows, op)


def _has_valid_packet(b, data, at, size):
    """True when a start byte inside the garbage frames a packet with a good checksum."""
    for k in range(at, at + size):
        if data[k] not in (0xFE, 0xFD) or k < 8:
            continue
        p = k - 8
        plen = data[k + 1]
        hlen = 6 if data[k] == 0xFE else 10
        end = p + 8 + hlen + plen
        if end + 2 > len(data):
            continue
        mid = data[k + 5] if hlen == 6 else int.from_bytes(data[k + 7 : k + 10], "little")
        cls = b.mav.mavlink_map.get(mid)
        if cls is None:
            return True  # an unknown id is judged by what follows: keep it out
        if _x25(data[k + 1 : end], cls.crc_extra) == struct.unpack("<H", data[end : end + 2])[0]:
            return True
    return False


def _check_tlog(b, data, check, tag):
    log = _read(data, b.name)
    tl = log._source if log is not None else None
    if tl is None:
        try:
            tl = _tlog.read_tlog_data(np.frombuffer(data, np.uint8), b.name)
        except LogError:
            tl = None
    at = _first_diff(b.data, data)
    kept = b.ends + TLOG_LOOKAHEAD <= at
    if tl is None:
        assert not np.any(kept & (b.status == 0)), f"{tag}: packets before the damage lost"
    else:
        for name, ref in b.tl.arrays.items():
            k = int(np.count_nonzero(kept & (b.status == 0) & (b.ids == b.id_of[name])))
            got = tl.arrays.get(name)
            assert (0 if got is None else len(got)) >= k, f"{tag}: {name}"
            if k:
                assert_array_equal(got[:k], ref[:k], err_msg=f"{tag}: {name} before {at}")
    if check is not None:
        assert tl is not None, f"{tag}: nothing decoded"
        check(log, tl)


def _check_tlog_same(b, tl, garbage):
    assert tl.counts == b.tl.counts
    for name, ref in b.tl.arrays.items():
        assert_array_equal(tl.arrays[name], ref, err_msg=name)
    assert tl.skipped_bytes == b.tl.skipped_bytes + garbage
    assert tl.bad_packets == b.tl.bad_packets


def _check_tlog_values(b, log, tl, name, rows, op):
    assert tl.counts == b.tl.counts
    got, ref = tl.arrays[name], b.tl.arrays[name]
    if op == "zero_time":
        assert np.all(got["_t"][rows] == 0)
        keep = np.setdiff1d(np.arange(len(ref)), rows)
        assert_array_equal(got[keep], ref[keep])
        assert log is not None
        assert log.time_origin >= 946684800.0  # a zeroed time is never the origin
    else:
        assert_array_equal(np.flatnonzero(np.isnan(got["roll"])), rows)
        assert log is not None
        assert_array_equal(np.flatnonzero(np.isnan(log.references["ATTITUDE.roll"].values)), rows)


@pytest.mark.parametrize("block", range(BLOCKS))
def test_damaged_tlog(corpus, block):
    seen = _run("tlog", block, corpus, _tlog_case, _check_tlog)
    assert {"bom", "garbage", "zero_time"} <= set(seen)


# ------------------------------------------------------------------------------- refusals


@pytest.mark.parametrize(
    "content",
    [
        b"",
        b"hello, this is not a log\n" * 100,
        bytes(range(256)) * 50,
        b"FMT, 128, 89, FMT, BBnNZ\n",
        BOM,
        BOM + b"FMT, 128, 89\n",
    ],
)
def test_not_a_log_is_a_log_error(tmp_path, content):
    path = tmp_path / "x.bin"
    path.write_bytes(content)
    with pytest.raises(LogError):
        driftkf.read_log(path)
    if content:
        with pytest.raises(LogError):
            read_log_bytes(content)


def test_log_without_gyro_is_a_log_error(real_data, tmp_path):
    # keep only the FMT messages and the parameters of a real log: valid, but no gyro
    src = real_data / "logs" / "pymavlink_test.BIN"
    data = src.read_bytes()
    df = decode_dataflash(src)
    keep = []
    for mname in ("FMT", "PARM"):
        f = df.formats[mname]
        keep += [(int(o), f.length) for o in df.offsets(mname)]
    keep.sort()
    path = tmp_path / "nogyro.bin"
    path.write_bytes(b"".join(data[o : o + n] for o, n in keep))
    assert decode_dataflash(path).counts["PARM"] == df.counts["PARM"]
    with pytest.raises(LogError, match="no gyro"):
        driftkf.read_log(path)


def test_headers_everywhere_are_skipped_bytes(real_data):
    # pathological content: every byte a header start of a known type (maximal resync work;
    # its speed is benchmarks/bench_logio.py's): none of it becomes a message
    data = (real_data / "logs" / "pymavlink_test.BIN").read_bytes()
    clean = decode_dataflash_data(np.frombuffer(data, np.uint8))
    log = read_log_bytes(data + bytes([0xA3, 0x95, 0x80]) * 300_000)
    counts = log.message_counts()
    # at most one more message: the log's own torn last message, completed by header bytes
    assert all(counts[n] - clean.counts.get(n, 0) in (0, 1) for n in counts)
    assert sum(counts.values()) - sum(clean.counts.values()) <= 1
    longest = max(f.length for f in clean.formats.values())
    assert (
        clean.skipped_bytes + 900_000 - longest
        <= log.skipped_bytes
        <= clean.skipped_bytes + 900_000
    )


# ------------------------------------------------------------------------------------- ULog

N_ULOG = 600  # in ULOG_BLOCKS tests, on a prefix of every shared .ulg (read through pyulog)
ULOG_BLOCKS = 3
ULOG_PREFIX = 300_000  # a prefix is itself a truncated ULog: definitions, then data
ULOG_HEADER = 16  # magic, version, start timestamp
ULOG_MAGIC_BYTES = b"ULog\x01\x12\x35"


class _ULogBase(Base):
    kind = "ulog"

    def __init__(self, name, data):
        self.name, self.data = name, data
        self.log = read_log_bytes(data, name)
        self.gyro = {k: c.values for k, c in self.log.channels.items() if c.kind == "gyro"}
        assert self.gyro, name


@pytest.fixture(scope="session")
def ulog_corpus(real_data):
    folder = real_data / "ulog"
    names = sorted(p for p in os.listdir(folder) if p.endswith(".ulg"))
    bases = [_ULogBase(n, (folder / n).read_bytes()[:ULOG_PREFIX]) for n in names]
    assert len(bases) >= 3
    return bases


def _ulog_case(rng, b):
    """(op, damaged bytes): the generic damage, or damage aimed at the header and the
    definitions section (format, info and parameter messages come first)."""
    ops = ("generic", "header", "definitions", "zero_run")
    op = ops[rng.integers(len(ops))]
    data = b.data
    if op == "generic":
        return _generic(rng, data)
    arr = bytearray(data)
    if op == "header":  # the version byte and start timestamp (the magic is checked first)
        for k in rng.integers(len(ULOG_MAGIC_BYTES), ULOG_HEADER, rng.integers(1, 4)):
            arr[k] ^= int(rng.integers(1, 256))
        return op, bytes(arr)
    if op == "definitions":
        for k in rng.integers(ULOG_HEADER, 4000, rng.integers(1, 9)):
            arr[k] ^= int(rng.integers(1, 256))
        return op, bytes(arr)
    i = int(rng.integers(ULOG_HEADER, len(arr)))
    j = min(len(arr), i + int(rng.integers(1, 2000)))
    arr[i:j] = bytes(j - i)
    return op, bytes(arr)


def _check_ulog(b, op, data, tag):
    """A LogData or a one-line LogError; a truncated log keeps a prefix of every gyro
    channel's samples, value for value."""
    try:
        log = _read(data, b.name)  # (None for a one-line LogError)
    except Exception as exc:  # the failure this test looks for: name the case
        pytest.fail(f"{tag}: {type(exc).__name__}: {str(exc)[:200]}")
    if log is None or op != "truncate":
        return
    for k, c in log.channels.items():
        if k in b.gyro:
            full = b.gyro[k]
            assert len(c.values) <= len(full), tag
            assert_array_equal(c.values, full[: len(c.values)], err_msg=f"{tag} {k}")


@pytest.mark.parametrize("block", range(ULOG_BLOCKS))
def test_damaged_ulog(ulog_corpus, block):
    seen = {}
    for k in range(N_ULOG // ULOG_BLOCKS):
        rng = np.random.default_rng([SEED, block, k, 3])
        b = ulog_corpus[int(rng.integers(len(ulog_corpus)))]
        op, data = _ulog_case(rng, b)
        _check_ulog(b, op, data, f"ulog {b.name} {op} (seed {SEED}, block {block}, case {k})")
        seen[op] = seen.get(op, 0) + 1
    assert {"truncate", "flip", "header", "definitions", "zero_run"} <= set(seen)


def test_truncated_ulog_at_every_section_boundary(ulog_corpus):
    # cut inside the header, inside the definitions and in the data: a one-line LogError
    # before the definitions are complete, a partial read (a prefix of the samples) after
    b = ulog_corpus[0]
    outcomes = set()
    for cut in [1, 7, 8, 15, 16, 17, 100, 1000, 3000, 10_000, 50_000, len(b.data) - 1]:
        try:
            log = read_log_bytes(b.data[:cut], b.name)
        except LogError as exc:
            assert "\n" not in str(exc) and str(exc)
            outcomes.add("error")
            continue
        outcomes.add("partial")
        for k, c in log.channels.items():
            if k in b.gyro:
                assert_array_equal(c.values, b.gyro[k][: len(c.values)], err_msg=f"{cut} {k}")
    assert outcomes == {"error", "partial"}


def test_damaged_ulog_cli_is_one_line(ulog_corpus, tmp_path, run_cli):
    # through the CLI: exit 0 or 2, stderr at most one line, never a traceback
    rng = np.random.default_rng([SEED, 99])
    for k in range(12):
        b = ulog_corpus[k % len(ulog_corpus)]
        op, data = _ulog_case(rng, b)
        path = tmp_path / f"damaged{k}.ulg"
        path.write_bytes(data)
        code, out, err = run_cli("inspect", path)
        assert code in (0, 2), (op, code, err)
        assert "Traceback" not in err and len(err.strip().splitlines()) <= 1, (op, err)
        if code == 2:
            assert out == ""


def test_ulog_parameter_with_a_damaged_type_is_left_out_with_a_warning(real_data):
    # pyulog keeps a parameter whose type name is damaged with its raw bytes as value: that
    # parameter is left out (it used to raise ValueError), every other one is pyulog's
    import re

    from pyulog import ULog

    data = (real_data / "ulog" / "px4_sample_log_small.ulg").read_bytes()
    m = re.search(rb"\x00P.float ([A-Z0-9_]+)", data, re.S)  # a parameter message's key
    damaged = data[: m.start() + 3] + b"flxat" + data[m.start() + 8 :]
    log = read_log_bytes(damaged, "damaged.ulg")
    name = m.group(1).decode()
    assert any("1 parameter(s) with a damaged definition left out" in w for w in log.warnings)
    ref = ULog(str(real_data / "ulog" / "px4_sample_log_small.ulg"), [])
    expected = dict(ref.initial_parameters)
    for _, k, v in ref.changed_parameters:
        expected[k] = v
    del expected[name]
    assert log.params == pytest.approx(expected, rel=0, abs=0)


ULOG_SMALL = "px4_sample_log_small.ulg"


@pytest.fixture(scope="module")
def ulog_small(ulog_corpus):
    return next(b for b in ulog_corpus if b.name == ULOG_SMALL)


def _hypothesis_flips():
    from hypothesis import strategies as st

    return st.tuples(
        st.integers(min_value=ULOG_HEADER, max_value=ULOG_PREFIX),  # truncation point
        st.lists(
            st.tuples(st.integers(0, ULOG_PREFIX - 1), st.integers(1, 255)), max_size=12
        ),  # (position, xor) bit flips
    )


def test_ulog_truncated_and_bit_flipped_by_hypothesis(ulog_small):
    from hypothesis import HealthCheck, given, settings

    @settings(
        max_examples=80,
        deadline=None,
        derandomize=True,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    )
    @given(_hypothesis_flips())
    def check(case):
        cut, flips = case
        arr = bytearray(ulog_small.data[:cut])
        for pos, xor in flips:
            if pos < len(arr):
                arr[pos] ^= xor
        _check_ulog(ulog_small, "truncate" if not flips else "flip", bytes(arr), str(case))

    check()
