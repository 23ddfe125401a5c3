"""Channels, timing flags, resampling, still segments, arming intervals, rewriting, FMT
redefinition: unit tests."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import driftkf
from driftkf import Channel, InputError, LogError, OutputExistsError
from driftkf.logio import detect_still_segments, resample, timing_flags
from driftkf.logio._channels import quantisation_step
from driftkf.logio._dataflash import FORMAT_CHARS, decode_dataflash
from driftkf.logio._reader import _segments_from_events


def _chan(t, v, name="X.GyrX"):
    return Channel.build(name, np.asarray(t, float), np.asarray(v, float), "rad/s", "gyro")


@pytest.mark.parametrize("dt, expected_rate", [(0.04, 25.0), (0.5, 2.0), (1e-3, 1000.0)])
def test_timing_flags_find_gaps_duplicates_and_backward_steps(dt, expected_rate):
    k = np.concatenate([np.arange(30), [29], np.arange(36, 60), [58], np.arange(59, 100)])
    t = k * dt
    f = timing_flags(t)
    assert_allclose(f["rate_hz"], expected_rate, rtol=1e-9)
    assert f["duplicates"] == 1  # 29 twice
    assert f["backwards"] == 1  # 59 -> 58
    assert len(f["gaps"]) == 1  # 29 -> 36: 7 periods > 2.5
    assert_allclose(f["gaps"][0], (29 * dt, 36 * dt))


def test_timing_flags_of_short_series():
    assert timing_flags([]) == {
        "rate_hz": pytest.approx(float("nan"), nan_ok=True),
        "gaps": [],
        "duplicates": 0,
        "backwards": 0,
    }
    assert math.isnan(timing_flags([1.0])["rate_hz"])


@pytest.mark.parametrize("step", [1e-3, 0.05 * math.pi / 180, 1 / 938.0])
def test_quantisation_step_is_found_when_evident(step):
    rng = np.random.default_rng(1)
    v = np.rint(rng.normal(0, 5, 500)) * step
    assert_allclose(quantisation_step(v), step, rtol=1e-9)


def test_quantisation_step_absent_for_continuous_values():
    assert quantisation_step(np.random.default_rng(2).normal(0, 1e-3, 500)) is None


def test_dead_channel_flags():
    assert _chan(np.arange(10.0), np.zeros(10)).dead
    assert _chan(np.arange(10.0), np.full(10, 0.25)).dead
    assert not _chan(np.arange(10.0), np.arange(10.0)).dead


def test_resample_is_explicit_linear_interpolation():
    t = np.array([0.0, 0.1, 0.3, 0.3, 0.25, 0.6])  # duplicate and backward step dropped
    v = 2.0 * t + 1.0
    ch = _chan(t, v)
    grid, vals = ch.resampled(10.0)
    assert_allclose(grid, np.arange(7) / 10.0, atol=1e-12)
    assert_allclose(vals, 2.0 * grid + 1.0, rtol=1e-12)
    # the original channel is untouched: never resampled silently
    assert_array_equal(ch.times, t)
    with pytest.raises(InputError):
        resample(ch, 0.0)
    with pytest.raises(InputError):
        resample(_chan([1.0], [1.0]), 10.0)


def test_between_keeps_rows_aligned():
    ch = Channel.build(
        "IMU[0].GyrX",
        np.arange(10.0),
        np.arange(10.0) * 2,
        "rad/s",
        "gyro",
        source=("IMU", "GyrX"),
        rows=np.arange(10) * 2,
    )
    part = ch.between(2.0, 4.0)
    assert_array_equal(part.values, [4.0, 6.0, 8.0])
    assert_array_equal(part.rows, [4, 6, 8])


@pytest.mark.parametrize(
    "events, initial, expected",
    [
        (([5.0, 9.0], [True, False]), None, [(5.0, 9.0)]),
        (([5.0], [False]), None, [(0.0, 5.0)]),  # log starts armed: disarm first
        (([5.0], [True]), None, [(5.0, 20.0)]),  # armed to the end
        (([], []), False, []),  # known never armed
        (([], []), None, None),  # not known
        (([3.0, 7.0], [False, True]), True, [(1.0, 3.0), (7.0, 20.0)]),
    ],
)
def test_armed_segments_from_events(events, initial, expected):
    got = _segments_from_events(*events, 20.0, initial=initial, t_start=1.0 if initial else 0.0)
    assert got == expected


def _imu(t, g, a):
    from driftkf.logio import ImuChannels

    gyro = [Channel.build(f"S.G{k}", t, g[k], "rad/s", "gyro", axis=k) for k in range(3)]
    acc = [Channel.build(f"S.A{k}", t, a[k], "m/s^2", "accel", axis=k) for k in range(3)]
    return ImuChannels("S", gyro, acc)


def test_still_segments_of_a_synthetic_recording():
    fs = 25.0
    t = np.arange(int(120 * fs)) / fs
    rng = np.random.default_rng(3)
    g = rng.normal(0.002, 0.0005, (3, t.size))
    a = rng.normal(0.0, 0.01, (3, t.size)) + np.array([[0.0], [0.0], [-9.81]])
    moving = (t >= 40) & (t < 70)
    g[:, moving] += rng.normal(0, 0.2, (3, moving.sum()))
    a[:, moving] += rng.normal(0, 1.0, (3, moving.sum()))
    segs = detect_still_segments(_imu(t, g, a))
    assert len(segs) == 2
    # edges within one window (4 s) of the truth
    assert segs[0][0] == pytest.approx(0.0, abs=0.05) and segs[0][1] == pytest.approx(40, abs=4)
    assert segs[1][0] == pytest.approx(70, abs=4) and segs[1][1] == pytest.approx(t[-1], abs=0.05)
    # a steady turn (small spread, large mean) is not still
    g2 = g.copy()
    g2[2, :] += 0.5
    assert detect_still_segments(_imu(t, g2, a)) == []
    # armed time is removed; min_duration drops short leftovers
    segs = detect_still_segments(_imu(t, g, a), armed=[(10.0, 38.0)])
    assert segs[0] == pytest.approx((0.0, 10.0), abs=0.05) and len(segs) == 2
    assert detect_still_segments(_imu(t, g, a), armed=[(3.0, 119.0)], min_duration=5.0) == []
    # threshold parameters are honoured
    assert detect_still_segments(_imu(t, g, a), gyro_std=1e-5) == []


def test_still_segments_do_not_span_backward_time():
    fs = 2.0
    t = np.concatenate([np.arange(60) / fs, np.arange(60) / fs])  # a second session
    rng = np.random.default_rng(4)
    g = rng.normal(0, 0.001, (3, t.size))
    a = rng.normal(0, 0.005, (3, t.size))
    segs = detect_still_segments(_imu(t, g, a))
    assert len(segs) == 2 and all(b - a_ <= 29.5 + 1e-9 for a_, b in segs)


def test_still_segment_parameters_are_checked():
    t = np.arange(100) / 10.0
    imu = _imu(t, np.zeros((3, 100)), np.zeros((3, 100)))
    with pytest.raises(InputError):
        detect_still_segments(imu, gyro_std=-1.0)
    with pytest.raises(InputError):
        detect_still_segments(imu, min_window_samples=1)
    with pytest.raises(InputError):
        detect_still_segments(imu.gyro[:2])


@pytest.mark.real_data
@pytest.mark.parametrize(
    "name, t_still",
    [
        ("bruno_2021-12-08_15-42-00.bin", 25.0),  # README: 28 s still
        ("bruno_00061-2021-11-21_18-03-38.bin", 25.0),
        ("erle_pxf_copter_6-3-2014_1.BIN", 15.0),
        ("bruno_2021-12-08-14-59-44.tlog", 250.0),  # disarmed bench
    ],
)
def test_still_segments_of_still_logs(real_data, name, t_still):
    segs = driftkf.detect_still_segments(driftkf.read_log(real_data / "logs" / name))
    assert sum(b - a for a, b in segs) >= t_still


@pytest.mark.real_data
def test_still_before_and_after_a_flight(real_data):
    log = driftkf.read_log(real_data / "logs" / "codelever_2013-10-13_16-58-51.tlog")
    ((arm0, arm1),) = log.armed
    segs = driftkf.detect_still_segments(log)
    assert any(b <= arm0 and b - a > 30 for a, b in segs)
    assert any(a >= arm1 for a, b in segs)
    assert not any(a < arm1 and b > arm0 for a, b in segs)  # nothing while armed


@pytest.mark.real_data
def test_rewrite_dataflash_replaces_only_the_given_columns(real_data, tmp_path):
    src = real_data / "logs" / "bruno_2021-12-08_15-42-00.bin"
    log = driftkf.read_log(src)
    imu = log.messages("IMU")
    xkf = log.messages("XKF1")
    new_gx = imu["GyrX"].astype(np.float64) - 0.0123
    new_bias = xkf["GX"] + 0.5  # a 'c' column: centi-units int16
    dst = tmp_path / "corrected.bin"
    driftkf.logio.rewrite_dataflash(src, dst, {("IMU", "GyrX"): new_gx, ("XKF1", "GX"): new_bias})
    a = np.fromfile(src, np.uint8)
    b = np.fromfile(dst, np.uint8)
    assert a.shape == b.shape
    changed = np.flatnonzero(a != b)
    # IMU: TimeUS(8) I(1) GyrX(f4); XKF1: TimeUS(8) C(1) Roll,Pitch,Yaw(2 each) 7 floats, GX(i2)
    allowed = np.concatenate(
        [
            (log.offsets("IMU")[:, None] + 3 + 9 + np.arange(4)).ravel(),
            (log.offsets("XKF1")[:, None] + 3 + 9 + 6 + 28 + np.arange(2)).ravel(),
        ]
    )
    assert np.isin(changed, allowed).all() and changed.size > 0
    # pymavlink reads the copy back with the new values, everything else identical
    from pymavlink import DFReader

    r = DFReader.DFReader_binary(str(dst), zero_time_base=True)
    got_gx, got_gy, got_bias = [], [], []
    while True:
        m = r.recv_match(type=["IMU", "XKF1"])
        if m is None:
            break
        if m.get_type() == "IMU":
            got_gx.append(m.GyrX)
            got_gy.append(m.GyrY)
        else:
            got_bias.append(m.GX)
    assert_array_equal(got_gx, new_gx.astype(np.float32).astype(np.float64))
    assert_array_equal(got_gy, imu["GyrY"].astype(np.float64))
    assert_allclose(got_bias, new_bias, atol=0.005 + 1e-12)
    # refused without force; never over its input; bad keys and lengths are LogError
    with pytest.raises(OutputExistsError):
        driftkf.logio.rewrite_dataflash(src, dst, {("IMU", "GyrX"): new_gx})
    driftkf.logio.rewrite_dataflash(src, dst, {("IMU", "GyrX"): imu["GyrX"]}, force=True)
    assert np.array_equal(np.fromfile(dst, np.uint8), a)
    with pytest.raises(LogError):
        driftkf.logio.rewrite_dataflash(src, src, {}, force=True)
    with pytest.raises(LogError):
        driftkf.logio.rewrite_dataflash(src, tmp_path / "x.bin", {("IMU", "Nope"): new_gx})
    with pytest.raises(LogError):
        driftkf.logio.rewrite_dataflash(src, tmp_path / "x.bin", {("IMU", "GyrX"): new_gx[:-1]})
    with pytest.raises(LogError):
        driftkf.logio.rewrite_dataflash(src, tmp_path / "x.bin", {("XKF1", "GX"): new_bias + 1e6})
    assert not (tmp_path / "x.bin").exists()


@pytest.mark.real_data
def test_channel_rows_point_at_their_messages(real_data):
    log = driftkf.read_log(real_data / "logs" / "bruno_00000-2021-12-02_13-34-15.bin")
    imu = log.messages("IMU")
    for inst in log.imus[:2]:
        ch = inst.gyro[1]
        assert ch.source == ("IMU", "GyrY")
        assert_array_equal(imu["GyrY"][ch.rows].astype(float), ch.values)
        assert np.all(imu["I"][ch.rows] == int(inst.name[4]))
    assert log.gyro_offsets[0] == (
        log.params["INS_GYROFFS_X"],
        log.params["INS_GYROFFS_Y"],
        log.params["INS_GYROFFS_Z"],
    )


@pytest.mark.real_data
def test_high_rate_gyr_and_acc_messages(real_data, tmp_path):
    """GYR/ACC (high-rate, timed by SampleUS) appended to a real log that declares them."""
    import struct

    from pymavlink import mavutil

    src = real_data / "logs" / "methodic_backend_log_80k.bin"
    df = driftkf.logio.decode_dataflash(src)
    gyr, acc = df.formats["GYR"], df.formats["ACC"]
    assert gyr.format == acc.format == "QBQfff" and df.counts.get("GYR", 0) == 0
    rng = np.random.default_rng(5)
    extra = bytearray()
    truth = {"GYR": {0: [], 1: []}, "ACC": {0: [], 1: []}}
    for k in range(300):
        inst = k % 2
        t_us = 140_300_000 + (k // 2) * 1000
        g = rng.normal(0, 0.01, 3)
        a = rng.normal(0, 0.1, 3) + [0, 0, -9.8]
        extra += bytes([0xA3, 0x95, gyr.type]) + struct.pack("<QBQfff", t_us + 50, inst, t_us, *g)
        extra += bytes([0xA3, 0x95, acc.type]) + struct.pack(
            "<QBQfff", t_us + 60, inst, t_us + 7, *a
        )
        truth["GYR"][inst].append([t_us * 1e-6] + list(np.float32(g)))
        truth["ACC"][inst].append([(t_us + 7) * 1e-6] + list(np.float32(a)))
    path = tmp_path / "gyr.bin"
    path.write_bytes(src.read_bytes() + bytes(extra))
    log = driftkf.read_log(path)
    names = [i.name for i in log.imus]
    assert "GYR[0]" in names and "GYR[1]" in names
    conn = mavutil.mavlink_connection(str(path), zero_time_base=True)
    ref = {"GYR": {0: [], 1: []}, "ACC": {0: [], 1: []}}
    while True:
        m = conn.recv_match(type=["GYR", "ACC"])
        if m is None:
            break
        cols = ("GyrX", "GyrY", "GyrZ") if m.get_type() == "GYR" else ("AccX", "AccY", "AccZ")
        ref[m.get_type()][m.I].append([m.SampleUS * 1e-6] + [getattr(m, c) for c in cols])
    for imu in log.imus:
        if not imu.name.startswith("GYR"):
            continue
        inst = int(imu.name[4])
        # every appended message, as written
        g, a = np.array(truth["GYR"][inst]), np.array(truth["ACC"][inst])
        for k in range(3):
            assert_array_equal(imu.gyro[k].values, g[:, k + 1])
            assert_array_equal(imu.accel[k].values, a[:, k + 1])
        assert_allclose(imu.gyro[0].times + log.time_origin, g[:, 0], atol=1e-9, rtol=0)
        assert_allclose(imu.accel[0].times + log.time_origin, a[:, 0], atol=1e-9, rtol=0)
        # pymavlink: the same, but the first GYR and ACC: the source log ends in a torn
        # header (A3 95), which pymavlink completes with the first appended bytes into a
        # message of type 0xA3 that swallows them; driftkf refuses that message (not
        # followed by a header, its TimeUS far from the log's clock) and keeps both
        pg, pa = np.array(ref["GYR"][inst]), np.array(ref["ACC"][inst])
        lost = 1 if inst == 0 else 0
        assert len(g) - len(pg) == lost and len(a) - len(pa) == lost
        assert_array_equal(g[lost:], pg)
        assert_array_equal(a[lost:], pa)
        assert_allclose(imu.gyro[0].rate_hz, 1000.0, rtol=1e-6)
        assert imu.gyro[0].source == ("GYR", "GyrX") and imu.accel[0].units == "m/s^2"


def test_to_series_is_an_explicit_resampling_of_a_rate_channel():
    t = np.array([0.0, 0.04, 0.08, 0.12, 0.2])  # one missing sample at 0.16
    v = np.array([1.0, 2.0, 3.0, 4.0, 6.0]) * 1e-3
    s = _chan(t, v).to_series(25.0)
    assert s.fs == 25.0 and s.values.shape == (6,)
    assert_allclose(s.values, [1e-3, 2e-3, 3e-3, 4e-3, 5e-3, 6e-3], rtol=1e-12)
    assert s.meta["gaps"] == 0 and s.meta["channel"] == "X.GyrX"
    acc = Channel.build("X.AccX", t, v, "m/s^2", "accel")
    with pytest.raises(InputError):
        acc.to_series(25.0)


@pytest.mark.real_data
def test_export_parquet_or_a_clear_error(real_data, run_cli, tmp_path):
    path = real_data / "logs" / "pymavlink_test.BIN"
    out = tmp_path / "ch.parquet"
    code, _, err = run_cli("export-channels", path, "-o", out)
    try:
        import pyarrow.parquet as pq
    except ImportError:
        assert code == 2 and "pyarrow" in err and not out.exists()
        return
    assert code == 0
    table = pq.read_table(out).to_pydict()
    log = driftkf.read_log(path)
    assert len(table["value"]) == sum(len(c) for c in log.channels.values())


# -------------------------------------------------------------------------- FMT redefinition
# A type redefined by a later FMT message keeps its messages under each definition, in file
# order. The reference for each part is pymavlink reading the undamaged log that part comes
# from (pymavlink itself drops or mis-decodes the messages before a redefinition: docs/logs.md).

OLD_BIN, NEW_BIN = "erle_pxf_copter_6-3-2014_1.BIN", "bruno_2021-12-08_15-42-00.bin"


def _pm_columns(path, mname, cols):
    """{col: float array} of every ``mname`` message pymavlink returns for ``path``."""
    from pymavlink import DFReader

    r = DFReader.DFReader_binary(str(path), zero_time_base=True)
    out = {c: [] for c in cols}
    while True:
        m = r.recv_match(type=[mname])
        if m is None:
            break
        for c in cols:
            out[c].append(getattr(m, c))
    return {c: np.array(v, np.float64) for c, v in out.items()}


@pytest.mark.real_data
def test_concatenated_logs_of_two_firmwares_keep_both_parts(real_data, tmp_path):
    old, new = real_data / "logs" / OLD_BIN, real_data / "logs" / NEW_BIN
    path = tmp_path / "both.bin"
    path.write_bytes(old.read_bytes() + new.read_bytes())
    log = driftkf.read_log(path)
    assert any("several layouts" in w for w in log.warnings)
    f = log.formats_info["IMU"]
    assert len(f.layouts) == 2  # IffffffII (TimeMS) and QBffffffIIfBBHH
    imu = log.messages("IMU")
    gyr = ("GyrX", "GyrY", "GyrZ")
    ref_old = _pm_columns(old, "IMU", ("TimeMS",) + gyr)
    ref_new = _pm_columns(new, "IMU", ("TimeUS", "I", "T") + gyr)
    n_old = len(ref_old["GyrX"])
    assert len(imu) == n_old + len(ref_new["GyrX"])
    # file order: the old log's rows first, then the new log's
    assert np.all(np.diff(log.offsets("IMU")) > 0)
    for c in gyr:
        assert_array_equal(imu[c][:n_old].astype(np.float64), ref_old[c])
        assert_array_equal(imu[c][n_old:].astype(np.float64), ref_new[c])
    assert_array_equal(imu["TimeMS"][:n_old], ref_old["TimeMS"])
    assert np.isnan(imu["TimeMS"][n_old:]).all() and np.isnan(imu["TimeUS"][:n_old]).all()
    assert_array_equal(imu["I"][n_old:], ref_new["I"])
    assert np.isnan(imu["T"][:n_old]).all()  # the old layout has no temperature
    # channels: the old log's stream (no instance field, TimeMS clock) and the new log's
    # instances (TimeUS clock), each equal to the channel read from its own log
    alone_old, alone_new = driftkf.read_log(old), driftkf.read_log(new)
    assert sorted(i.name for i in log.imus) == ["IMU", "IMU2", "IMU[0]", "IMU[1]"]
    # no all-NaN channel for a column one layout lacks (the old IMU has no temperature T)
    assert set(log.channels) == set(alone_old.channels) | set(alone_new.channels)
    for alone in (alone_old, alone_new):
        for name, c in alone.channels.items():
            got = log.channels[name]
            assert_array_equal(got.values, c.values, err_msg=name)
            assert_allclose(
                got.times + log.time_origin,
                c.times + alone.time_origin,
                rtol=0,
                atol=1e-9,
                err_msg=name,
            )


@pytest.mark.real_data
def test_concatenated_logs_of_one_firmware_equal_pymavlink(real_data, tmp_path):
    # the same FMT twice is no redefinition: every IMU message, as pymavlink returns them
    src = real_data / "logs" / NEW_BIN
    path = tmp_path / "twice.bin"
    path.write_bytes(src.read_bytes() * 2)
    df = decode_dataflash(path)
    assert not any("layouts" in w or "redefined" in w for w in df.warnings)
    ref = _pm_columns(path, "IMU", ("TimeUS", "GyrX", "AccZ"))
    for c, v in ref.items():
        assert_array_equal(df.messages("IMU")[c].astype(np.float64), v, err_msg=c)


def _imu_fmt(data, df):
    """(offset, 89 bytes) of the IMU FMT message of a log."""
    for o in df.offsets("FMT"):
        if bytes(data[o + 5 : o + 9]).rstrip(b"\0") == b"IMU":
            return int(o), bytearray(data[o : o + 89])
    raise AssertionError("no IMU FMT")


@pytest.mark.real_data
@pytest.mark.parametrize("extra", ["f", "B", None])
def test_inserted_imu_fmt_keeps_the_messages_before_it(real_data, tmp_path, extra):
    src = real_data / "logs" / NEW_BIN
    data = src.read_bytes()
    clean = decode_dataflash(src)
    _, fmt = _imu_fmt(data, clean)
    fs = bytes(fmt[9:25]).rstrip(b"\0")
    cols = bytes(fmt[25:89]).rstrip(b"\0")
    if extra is None:  # a length its format does not fill: nothing decodable after it
        fmt[4] += 4
    else:  # one more column
        fmt[4] += np.dtype(FORMAT_CHARS[extra][0]).itemsize
        fmt[9:25] = (fs + extra.encode()).ljust(16, b"\0")
        fmt[25:89] = (cols + b",X").ljust(64, b"\0")
        assert len(fmt) == 89
    offs = clean.offsets("IMU")
    at = int(offs[len(offs) // 2])
    path = tmp_path / "refmt.bin"
    path.write_bytes(data[:at] + bytes(fmt) + data[at:])
    df = decode_dataflash(path)
    assert any("redefined" in w for w in df.warnings)
    imu, ref = df.messages("IMU"), clean.messages("IMU")
    before = np.count_nonzero(offs < at)
    # every message before the damage, exactly as in the undamaged log (checked against
    # pymavlink by test_logio_acceptance)
    assert_array_equal(df.offsets("IMU")[:before], offs[:before])
    for c in ref.dtype.names:
        assert_array_equal(imu[c][:before], ref[c][:before], err_msg=c)
    if extra is None:
        assert len(imu) == before
        assert any("cannot be decoded" in w for w in df.warnings)
    else:
        assert len(imu) > before and np.isnan(imu["X"][:before]).all()
        # under the new layout the first columns are still the logged ones
        assert_array_equal(imu["TimeUS"][before], ref["TimeUS"][before])
    log = driftkf.read_log(path)
    alone = driftkf.read_log(src)
    for name, c in alone.channels.items():
        k = np.count_nonzero(alone.messages("IMU")["I"][:before] == int(name[4]))
        assert_array_equal(log.channels[name].values[:k], c.values[:k], err_msg=name)


@pytest.mark.real_data
def test_rewrite_of_a_log_with_two_layouts(real_data, tmp_path):
    old, new = real_data / "logs" / OLD_BIN, real_data / "logs" / NEW_BIN
    src = tmp_path / "both.bin"
    src.write_bytes(old.read_bytes() + new.read_bytes())
    log = decode_dataflash(src)
    gx = log.messages("IMU")["GyrX"].astype(np.float64) + 0.25
    dst = tmp_path / "out.bin"
    driftkf.logio.rewrite_dataflash(src, dst, {("IMU", "GyrX"): gx})
    back = decode_dataflash(dst)
    assert_array_equal(back.messages("IMU")["GyrX"], gx.astype(np.float32))
    a, b = np.fromfile(src, np.uint8), np.fromfile(dst, np.uint8)
    changed = np.flatnonzero(a != b)
    # GyrX sits after TimeMS (4 bytes) in the old layout, after TimeUS and I (9) in the new
    allowed = np.concatenate(
        [
            (o[:, None] + 3 + start + np.arange(4)).ravel()
            for (p, o), start in zip(log.layouts("IMU"), (4, 9), strict=True)
        ]
    )
    assert changed.size and np.isin(changed, allowed).all()


@pytest.mark.real_data
def test_fake_header_at_a_message_boundary_gives_no_phantom_stream(real_data, tmp_path):
    # garbage starting with a valid IMU2/IMU header right where a message ends: the walk is
    # not resynchronising there, so only the message's implausible time (random bytes, far
    # from the last TimeUS/TimeMS) tells it from a real one; the real message before the
    # garbage (not followed by a header either) is kept, as pymavlink keeps it
    src = real_data / "logs" / "erle_pxf_copter_6-3-2014_1.BIN"
    data = src.read_bytes()
    clean = decode_dataflash(src)
    t = clean.formats["IMU2"].type
    offs = np.sort(np.concatenate([clean.offsets(n) for n in clean.names]))
    rng = np.random.default_rng(3)
    for at in rng.choice(offs[len(offs) // 4 :], 20, replace=False):
        body = rng.integers(1, 256, 400).astype(np.uint8)
        body[body == 0xA3] = 0xA2
        path = tmp_path / "fake.bin"
        path.write_bytes(data[:at] + bytes([0xA3, 0x95, t]) + body.tobytes() + data[at:])
        df = decode_dataflash(path)
        assert df.counts == clean.counts
        shifted = {
            n: np.where(o >= at, o + 403, o)
            for n, o in ((n, clean.offsets(n)) for n in clean.names)
        }
        for n, o in shifted.items():
            assert_array_equal(df.offsets(n), o, err_msg=n)
        assert df.skipped_bytes == clean.skipped_bytes + 403
