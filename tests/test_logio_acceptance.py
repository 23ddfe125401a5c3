"""Acceptance: on every shared log, driftkf's channels equal what a plain pymavlink loop yields.

The reference (tests/_logio_reference.py) is computed with pymavlink only, once per log.
"""

import math
import os

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import driftkf
from _logio_reference import reference
from conftest import real_data_dir
from driftkf.logio._dataflash import decode_dataflash, text

pytestmark = pytest.mark.real_data

_LOGS = real_data_dir() / "logs"
# parametrised from the same folder the ``real_data`` fixture uses ($DRIFTKF_REAL_DATA or
# ../shared/data); absent, the lists are empty and test_every_shared_log_is_covered skips
LOG_NAMES = sorted(os.listdir(_LOGS)) if _LOGS.is_dir() else []
DATAFLASH = [n for n in LOG_NAMES if not n.lower().endswith(".tlog")]
TLOGS = [n for n in LOG_NAMES if n.lower().endswith(".tlog")]


@pytest.fixture(scope="session")
def logs_dir(real_data):
    return real_data / "logs"


def _imu_channel_names(log):
    return {
        c.name
        for imu in log.imus
        for c in imu.gyro + imu.accel + ([imu.temperature] if imu.temperature is not None else [])
    }


def test_every_shared_log_is_covered(logs_dir):
    # the parametrised lists below were built from the same folder; a new log must be covered
    assert sorted(os.listdir(logs_dir)) == sorted(DATAFLASH + TLOGS)
    assert len(DATAFLASH) >= 8 and len(TLOGS) >= 6


@pytest.mark.parametrize("name", DATAFLASH)
def test_dataflash_every_message_equals_pymavlink(logs_dir, name):
    """The decoder: every message type, count, column and value, as pymavlink returns them."""
    ref = reference(logs_dir / name)
    df = decode_dataflash(logs_dir / name)
    assert {n: len(ms) for n, ms in ref["msgs"].items()} == df.counts
    for mname, cols in ref["columns"].items():
        arr = df.messages(mname)
        fmt = df.formats[mname]
        for i, (col, ch) in enumerate(zip(fmt.columns, fmt.format, strict=True)):
            if col in cols:
                expected = cols[col]
            else:
                # a field the FMT gives no name (2014 firmware: FMT's own FMT names 4 columns
                # for 5 fields): pymavlink decodes it but offers no attribute, so driftkf
                # names it _f<index> and the value is compared with pymavlink's raw element
                assert col == f"_f{i}", (mname, col)
                expected = [m._elements[i] for m in ref["msgs"][mname]]
                if ch in "nNZ":
                    expected = text(expected)
            if ch in "nNZ":
                assert text(arr[col]) == expected, (mname, col)
            elif ch == "a":
                assert_array_equal(
                    arr[col], np.array([list(x) for x in expected]).reshape(arr[col].shape)
                )
            else:
                got = np.asarray(arr[col]).astype(np.float64)
                assert_array_equal(
                    got, np.array(expected, dtype=np.float64), err_msg=f"{mname}.{col}"
                )
                # exact types too: integers stay integers (pymavlink returns int)
                if isinstance(expected[0], int):
                    assert arr[col].dtype.kind in "iu", (mname, col)


@pytest.mark.parametrize("name", DATAFLASH)
def test_dataflash_channels_equal_pymavlink(logs_dir, name):
    ref = reference(logs_dir / name)
    log = driftkf.read_log(logs_dir / name)
    assert log.format == "dataflash"
    assert _imu_channel_names(log) == set(ref["channels"])
    for cname, (t_ref, v_ref) in ref["channels"].items():
        ch = log.channels[cname]
        assert len(ch) == len(v_ref), cname
        assert_array_equal(ch.values, v_ref, err_msg=cname)
        assert_allclose(ch.times + log.time_origin, t_ref, rtol=0, atol=1e-9, err_msg=cname)
    # every value of a float32 field is pymavlink's double of it, so units are rad/s as logged
    for imu in log.imus:
        assert all(c.units == "rad/s" and c.kind == "gyro" for c in imu.gyro)
    assert log.params == ref["params"]


@pytest.mark.parametrize("name", DATAFLASH)
def test_dataflash_references_equal_pymavlink(logs_dir, name):
    ref = reference(logs_dir / name)
    log = driftkf.read_log(logs_dir / name)
    for rname, ch in log.references.items():
        mname, col = ch.source
        expected = np.array(ref["columns"][mname][col], float)[ch.rows]
        # ATT/AHR2 degrees and EKF gyro bias deg/s (ArduPilot's FMTU units) -> rad, rad/s
        assert_allclose(ch.values, expected * math.pi / 180.0, rtol=1e-15, atol=0, err_msg=rname)
        unit = ref["formats"][mname].get_unit(col)
        if unit:
            assert unit in ("deg", "degheading", "deg/s"), (rname, unit)


def test_old_and_new_formats_are_both_covered(logs_dir):
    old = driftkf.read_log(logs_dir / "erle_pxf_copter_6-3-2014_1.BIN")
    assert [i.name for i in old.imus] == ["IMU", "IMU2"]
    assert old.formats_info["IMU"].columns[0] == "TimeMS"
    new = driftkf.read_log(logs_dir / "bruno_2021-12-08_15-42-00.bin")
    assert [i.name for i in new.imus] == ["IMU[0]", "IMU[1]"]
    assert new.formats_info["IMU"].columns[0] == "TimeUS"
    assert new.formats_info["IMU"].instance_field == "I"


@pytest.mark.parametrize("name", TLOGS)
def test_tlog_channels_equal_pymavlink(logs_dir, name):
    ref = reference(logs_dir / name)
    log = driftkf.read_log(logs_dir / name)
    assert log.format == "tlog"
    names = {c.name for imu in log.imus for c in imu.gyro + imu.accel}
    assert names == set(ref["channels"])
    assert log.time_origin == ref["first_time"]
    for cname, (t_ref, v_ref) in ref["channels"].items():
        ch = log.channels[cname]
        assert len(ch) == len(v_ref), cname
        assert_allclose(ch.values, v_ref, rtol=1e-15, atol=0, err_msg=cname)
        assert_allclose(ch.times + log.time_origin, t_ref, rtol=0, atol=1e-6, err_msg=cname)
    for imu in log.imus:
        if imu.name.startswith(("RAW_IMU", "SCALED_IMU")):
            assert all(c.quantisation == 1e-3 for c in imu.gyro)  # int16 mrad/s
    assert log.params == ref["params"]
    for mname in ("ATTITUDE", "AHRS"):
        ms = ref["msgs"].get(mname, [])
        cols = (
            ("roll", "pitch", "yaw") if mname == "ATTITUDE" else ("omegaIx", "omegaIy", "omegaIz")
        )
        for col in cols:
            if not ms:
                assert f"{mname}.{col}" not in log.references
                continue
            got = log.references[f"{mname}.{col}"].values
            assert_array_equal(got, np.array([getattr(m, col) for m in ms], float))


@pytest.mark.parametrize("name", TLOGS)
def test_tlog_every_message_type_count_equals_pymavlink(logs_dir, name):
    """The tlog scanner frames and checks every packet as pymavlink does (BAD_DATA aside:
    garbage is counted in bytes, not in pymavlink's 'Bad prefix' chunks)."""
    ref = reference(logs_dir / name)
    log = driftkf.read_log(logs_dir / name)
    expected = {k: v for k, v in ref["counts"].items() if k != "BAD_DATA"}
    assert log.message_counts() == expected


def test_bad_checksums_are_counted_like_pymavlink(logs_dir):
    path = logs_dir / "ardusub_2023-04-18_11-03-34.tlog"
    log = driftkf.read_log(path)
    assert log.bad_packets == reference(path)["bad"] >= 1967
    assert any("bad MAVLink packet" in w for w in log.warnings)


def test_dead_channels_are_flagged(logs_dir):
    # SCALED_IMU2 is all zero in the ArduSub tlogs (README); RAW_IMU is alive
    log = driftkf.read_log(logs_dir / "ardusub_small.tlog")
    imus = {i.name: i for i in log.imus}
    assert imus["SCALED_IMU2"].dead
    assert all(np.all(c.values == 0) for c in imus["SCALED_IMU2"].gyro)
    assert not imus["RAW_IMU"].dead


def test_wrong_extension_is_read_by_content(logs_dir, tmp_path):
    src = logs_dir / "codelever_2013-10-13_16-58-51.tlog"
    disguised = tmp_path / "telemetry.bin"
    disguised.write_bytes(src.read_bytes()[:200_000])
    assert driftkf.read_log(disguised).format == "tlog"
    src = logs_dir / "pymavlink_test.BIN"
    disguised = tmp_path / "flight.tlog"
    disguised.write_bytes(src.read_bytes())
    log = driftkf.read_log(disguised)
    assert log.format == "dataflash"
    assert [i.name for i in log.imus] == ["IMU", "IMU2"]
