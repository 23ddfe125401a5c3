"""Damaged logs: the real logs mutated (truncate, flip, splice, insert, duplicate).

Whatever the damage, read_log either returns a LogData or raises LogError (documented), in
bounded time. For damage whose effect is known exactly, it keeps every valid message.
"""

import os
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import driftkf
from driftkf import LogError
from driftkf.logio._dataflash import decode_dataflash

pytestmark = pytest.mark.real_data

DATAFLASH = ["pymavlink_test.BIN", "methodic_backend_log_80k.bin", "erle_pxf_copter_6-3-2014_1.BIN"]
TLOG = "codelever_2013-10-13_16-58-51.tlog"
TLOG_PREFIX = 120_000   # a truncated tlog is itself a damaged input; it keeps the cases fast
SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                     HealthCheck.too_slow], derandomize=os.environ.get("DRIFTKF_FUZZ_RANDOM") is None)


class _Originals(dict):
    """The original bytes by log name (a small repr: hypothesis prints its arguments)."""

    def __repr__(self):
        return f"<originals of {sorted(self)}>"


@pytest.fixture(scope="module")
def originals(real_data):
    out = _Originals({n: (real_data / "logs" / n).read_bytes() for n in DATAFLASH})
    out[TLOG] = (real_data / "logs" / TLOG).read_bytes()[:TLOG_PREFIX]
    return out


def mutate(data, op, a, b, payload):
    n = len(data)
    i, j = sorted((int(a * n), int(b * n)))
    if op == "truncate":
        return data[:i]
    if op == "flip":
        arr = bytearray(data)
        for k, byte in enumerate(payload[:32]):
            arr[(i + k * 997) % n] ^= byte | 1
        return bytes(arr)
    if op == "splice":
        return data[:i] + data[j:]
    if op == "insert":
        return data[:i] + payload + data[i:]
    if op == "duplicate":
        return data[:j] + data[i:j] + data[j:]
    raise AssertionError(op)


def _read_bounded(path, budget_s):
    t = time.perf_counter()
    try:
        log = driftkf.read_log(path)
    except LogError:
        log = None
    elapsed = time.perf_counter() - t
    assert elapsed < budget_s, f"took {elapsed:.2f} s"
    if log is not None:
        assert log.imus, "a LogData always has a gyro channel"
        for c in log.channels.values():
            assert c.times.shape == c.values.shape
    return log


ops = st.sampled_from(["truncate", "flip", "splice", "insert", "duplicate"])
frac = st.floats(0.0, 1.0)


@settings(max_examples=300, **SETTINGS)
@given(name=st.sampled_from(DATAFLASH), op=ops, a=frac, b=frac,
       payload=st.binary(min_size=1, max_size=600))
def test_damaged_dataflash_is_read_or_refused_quickly(originals, tmp_path, name, op, a, b, payload):
    path = tmp_path / "damaged.bin"
    path.write_bytes(mutate(originals[name], op, a, b, payload))
    log = _read_bounded(path, 5.0)
    if log is not None and len(path.read_bytes()) != len(originals[name]):
        assert log.skipped_bytes >= 0


@settings(max_examples=150, **SETTINGS)
@given(op=ops, a=frac, b=frac, payload=st.binary(min_size=1, max_size=300))
def test_damaged_tlog_is_read_or_refused_quickly(originals, tmp_path, op, a, b, payload):
    path = tmp_path / "damaged.tlog"
    path.write_bytes(mutate(originals[TLOG], op, a, b, payload))
    _read_bounded(path, 5.0)


@settings(max_examples=80, **SETTINGS)
@given(name=st.sampled_from(DATAFLASH), a=frac)
def test_truncation_keeps_every_complete_message(originals, tmp_path, name, a):
    full = decode_dataflash_bytes(originals[name], tmp_path / "full.bin")
    cut = int(a * len(originals[name]))
    path = tmp_path / "cut.bin"
    path.write_bytes(originals[name][:cut])
    try:
        part = decode_dataflash(path)
    except LogError:
        # nothing usable left: no complete FMT message before the cut
        assert cut < 89 + full.offsets("FMT")[0] if full.counts.get("FMT") else True
        return
    for mname, f in full.formats.items():
        offs = full.offsets(mname)
        expected = offs[offs + f.length <= cut]
        np.testing.assert_array_equal(part.offsets(mname), expected, err_msg=mname)


@settings(max_examples=80, **SETTINGS)
@given(name=st.sampled_from(DATAFLASH), a=frac,
       garbage=st.binary(min_size=1, max_size=400).filter(lambda g: 0xA3 not in g))
def test_garbage_between_messages_loses_no_message(originals, tmp_path, name, a, garbage):
    data = originals[name]
    full = decode_dataflash_bytes(data, tmp_path / "full.bin")
    starts = np.sort(np.concatenate([full.offsets(n) for n in full.names]))
    at = int(starts[int(a * (len(starts) - 1))])
    path = tmp_path / "garbage.bin"
    path.write_bytes(data[:at] + garbage + data[at:])
    damaged = decode_dataflash(path)
    for mname in full.names:
        offs = full.offsets(mname)
        shifted = np.where(offs >= at, offs + len(garbage), offs)
        np.testing.assert_array_equal(damaged.offsets(mname), shifted, err_msg=mname)
    np.testing.assert_array_equal(damaged.messages("IMU"), full.messages("IMU"))
    assert damaged.skipped_bytes == full.skipped_bytes + len(garbage)
    assert any("skipped" in w for w in damaged.warnings)


_full_cache = {}


def decode_dataflash_bytes(data, path):
    # one file per content: rewriting a file that a decoded log still maps would be unsafe
    key = hash(data)
    if key not in _full_cache:
        path = path.with_name(f"full-{key & 0xFFFFFFFF:08x}.bin")
        path.write_bytes(data)
        _full_cache[key] = decode_dataflash(path)
    return _full_cache[key]


@pytest.mark.parametrize("content", [b"", b"hello, this is not a log\n" * 100,
                                     bytes(range(256)) * 50, b"FMT, 128, 89, FMT, BBnNZ\n"])
def test_not_a_log_is_a_log_error(tmp_path, content):
    path = tmp_path / "x.bin"
    path.write_bytes(content)
    with pytest.raises(LogError):
        driftkf.read_log(path)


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
    path.write_bytes(b"".join(data[o:o + n] for o, n in keep))
    assert decode_dataflash(path).counts["PARM"] == df.counts["PARM"]
    with pytest.raises(LogError, match="no gyro"):
        driftkf.read_log(path)


def test_reading_time_is_proportional_to_size(real_data, tmp_path):
    # pathological content: every byte a header start of a known type (maximal resync work)
    src = real_data / "logs" / "pymavlink_test.BIN"
    data = src.read_bytes()
    path = tmp_path / "headers.bin"
    path.write_bytes(data + bytes([0xA3, 0x95, 0x80]) * 300_000)
    t = time.perf_counter()
    log = driftkf.read_log(path)
    assert time.perf_counter() - t < 5.0
    assert log.skipped_bytes >= 899_000   # (a truncated last message may be completed)


def _tlog_packets(data, tmp_path, tag):
    from driftkf.logio._tlog import read_tlog

    path = tmp_path / f"{tag}.tlog"
    path.write_bytes(data)
    return read_tlog(path)


@settings(max_examples=60, **SETTINGS)
@given(a=frac)
def test_tlog_truncation_keeps_every_complete_packet(originals, tmp_path, a):
    from driftkf.logio import _tlog

    data = originals[TLOG]
    arr = np.frombuffer(data, np.uint8)
    mav = _tlog._dialect()
    pos, ids, status, hlen, plen, _ = _tlog._scan(arr, *_tlog._crc_tables(mav))
    ends = pos + 8 + hlen.astype(np.int64) + plen + 2
    cut = int(a * len(data))
    try:
        part = _tlog_packets(data[:cut], tmp_path, "cut")
    except LogError:
        assert not np.any((ends <= cut) & (status == 0))
        return
    full = _tlog_packets(data, tmp_path, "full")
    raw_id = mav.MAVLINK_MSG_ID_RAW_IMU
    kept = int(np.count_nonzero((ends <= cut) & (ids == raw_id) & (status == 0)))
    got = part.arrays.get("RAW_IMU")
    assert (0 if got is None else len(got)) == kept
    if kept:
        np.testing.assert_array_equal(got, full.arrays["RAW_IMU"][:kept])


@settings(max_examples=60, **SETTINGS)
@given(a=frac, garbage=st.binary(min_size=1, max_size=300).filter(
    lambda g: 0xFE not in g and 0xFD not in g))
def test_tlog_garbage_between_packets_loses_no_packet(originals, tmp_path, a, garbage):
    from driftkf.logio import _tlog

    data = originals[TLOG]
    arr = np.frombuffer(data, np.uint8)
    pos, _, status, hlen, plen, _ = _tlog._scan(arr, *_tlog._crc_tables(_tlog._dialect()))
    ends = pos + 8 + hlen.astype(np.int64) + plen + 2
    at = int(ends[int(a * (len(ends) - 1))])
    full = _tlog_packets(data, tmp_path, "full")
    damaged = _tlog_packets(data[:at] + garbage + data[at:], tmp_path, "garbage")
    assert damaged.counts == full.counts
    for name, rows in full.arrays.items():
        np.testing.assert_array_equal(damaged.arrays[name], rows, err_msg=name)
    assert damaged.skipped_bytes == full.skipped_bytes + len(garbage)
