"""PX4 ULog: channels, references and the corrected copy, against pyulog itself.

pyulog (the PX4 project's reader) is the independent reference: every count and value driftkf
reports is recomputed here from ``pyulog.ULog`` directly, and the attitude from scipy's
rotations.
"""

import contextlib
import io
import json
import os
import struct

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from pyulog import ULog
from scipy.spatial.transform import Rotation

import driftkf
from conftest import real_data_dir
from driftkf import LogError
from driftkf.logio import decode_ulog, detect_format, rewrite_ulog
from driftkf.logio._reader import ULOG_DENSE_FRACTION
from driftkf.logio._ulog import TOPICS

pytestmark = pytest.mark.real_data

_ULOG_DIR = real_data_dir() / "ulog"
ULOGS = sorted(n for n in os.listdir(_ULOG_DIR) if n.endswith(".ulg")) if _ULOG_DIR.is_dir() else []


@pytest.fixture(scope="module")
def ulog_dir(real_data):
    return real_data / "ulog"


def _pyulog_sets(path):
    return {(d.name, d.multi_id): d.data for d in ULog(str(path)).data_list}


def _expected_gyro_streams(sets):
    """The rule, recomputed: dense sensor_gyro instances, else sensor_combined."""
    n_comb = len(sets.get(("sensor_combined", 0), {}).get("timestamp", ()))
    dense = sorted(
        i
        for (t, i), d in sets.items()
        if t == "sensor_gyro" and len(d["timestamp"]) >= max(2, ULOG_DENSE_FRACTION * n_comb)
    )
    if dense:
        return {f"sensor_gyro[{i}]": (("sensor_gyro", i), ("x", "y", "z")) for i in dense}
    return {
        "sensor_combined": (("sensor_combined", 0), ("gyro_rad[0]", "gyro_rad[1]", "gyro_rad[2]"))
    }


def test_every_shared_ulog_is_covered(ulog_dir):
    assert sorted(n for n in os.listdir(ulog_dir) if n.endswith(".ulg")) == ULOGS
    assert len(ULOGS) >= 3


@pytest.mark.parametrize("name", ULOGS)
def test_gyro_channels_equal_pyulog(ulog_dir, name):
    path = ulog_dir / name
    sets = _pyulog_sets(path)
    log = driftkf.read_log(path)
    assert log.format == "ulog" and detect_format(path) == "ulog"
    expected = _expected_gyro_streams(sets)
    assert [imu.name for imu in log.imus] == list(expected)
    read = {k: d for k, d in sets.items() if k[0] in TOPICS}
    origin = (
        min(
            float(d["timestamp"][d["timestamp"] > 0][0])
            for d in read.values()
            if np.any(d["timestamp"] > 0)
        )
        * 1e-6
    )
    assert log.time_origin == pytest.approx(origin, abs=1e-9)
    for imu in log.imus:
        key, fields = expected[imu.name]
        data = sets[key]
        tcol = "timestamp_sample" if "timestamp_sample" in data else "timestamp"
        for ch, f in zip(imu.gyro, fields, strict=True):
            assert len(ch) == len(data[f])
            assert_array_equal(ch.values, data[f].astype(np.float64))
            assert_allclose(ch.times + log.time_origin, data[tcol] * 1e-6, rtol=0, atol=1e-9)
            assert ch.units == "rad/s" and ch.kind == "gyro"


@pytest.mark.parametrize("name", ULOGS)
def test_attitude_reference_equals_scipy_euler(ulog_dir, name):
    sets = _pyulog_sets(ulog_dir / name)
    log = driftkf.read_log(ulog_dir / name)
    att = sets[("vehicle_attitude", 0)]
    q = np.stack([att[f"q[{k}]"] for k in (1, 2, 3, 0)], axis=1).astype(np.float64)  # scalar-last
    yaw, pitch, roll = Rotation.from_quat(q).as_euler("ZYX").T
    assert_allclose(log.references["vehicle_attitude.roll"].values, roll, atol=1e-9)
    assert_allclose(log.references["vehicle_attitude.pitch"].values, pitch, atol=1e-9)
    assert_allclose(log.references["vehicle_attitude.yaw"].values, yaw, atol=1e-9)


@pytest.mark.parametrize("name", ULOGS)
def test_parameters_are_the_last_logged_values(ulog_dir, name):
    ul = ULog(str(ulog_dir / name))
    expected = dict(ul.initial_parameters)
    for _, k, v in ul.changed_parameters:
        expected[k] = v
    assert driftkf.read_log(ulog_dir / name).params == pytest.approx(expected)


def test_estimator_bias_taken_from_the_newest_topic(ulog_dir):
    log = driftkf.read_log(ulog_dir / "px4_sample_px4_events.ulg")
    sets = _pyulog_sets(ulog_dir / "px4_sample_px4_events.ulg")
    ch = log.references["estimator_sensor_bias.gyro_bias[1]"]
    assert_array_equal(ch.values, sets[("estimator_sensor_bias", 0)]["gyro_bias[1]"])
    assert not any(n.startswith("estimator_states") for n in log.references)
    # px4_sample.ulg's estimator has 10 states: states[10:13] are unused, not a bias
    old = driftkf.read_log(ulog_dir / "px4_sample.ulg")
    assert not any(c.kind == "gyro_bias" for c in old.references.values())


def test_zero_temperature_means_no_temperature(ulog_dir):
    sets = _pyulog_sets(ulog_dir / "px4_sample_px4_events.ulg")
    assert np.all(sets[("sensor_gyro", 0)]["temperature"] == 0.0)
    log = driftkf.read_log(ulog_dir / "px4_sample_px4_events.ulg")
    assert all(imu.temperature is None for imu in log.imus)


@pytest.mark.parametrize("name", ULOGS)
def test_inspect_counts_equal_pyulog(ulog_dir, name, run_cli):
    sets = _pyulog_sets(ulog_dir / name)
    code, out, err = run_cli("inspect", ulog_dir / name, "--json")
    assert code == 0, err
    rows = {r["name"]: r["count"] for r in json.loads(out)["channels"]}
    for label, (key, fields) in _expected_gyro_streams(sets).items():
        for f in fields:
            assert rows[f"{label}.{f}"] == len(sets[key][f])


def _assert_same_except(path_a, path_b, changed):
    """Every data set, field, parameter and logged string of two ULogs equal (NaN-aware),
    except the (topic, multi_id, field) keys in ``changed``."""
    a, b = ULog(str(path_a)), ULog(str(path_b))
    sa = {(d.name, d.multi_id): d.data for d in a.data_list}
    sb = {(d.name, d.multi_id): d.data for d in b.data_list}
    assert sa.keys() == sb.keys()
    for key in sa:
        assert sa[key].keys() == sb[key].keys(), key
        for f in sa[key]:
            if (key[0], key[1], f) in changed:
                continue
            assert_array_equal(sa[key][f], sb[key][f], err_msg=f"{key}.{f}")  # NaN == NaN here
    assert a.initial_parameters == b.initial_parameters
    assert a.changed_parameters == b.changed_parameters
    assert [m.message for m in a.logged_messages] == [m.message for m in b.logged_messages]
    assert a.msg_info_dict == b.msg_info_dict


@pytest.mark.parametrize("name", ULOGS)
def test_rewrite_replaces_only_the_given_fields(ulog_dir, name, tmp_path):
    path = ulog_dir / name
    log = driftkf.read_log(path)
    repl = {}
    for imu in log.imus:
        for ch in imu.gyro:
            topic, multi_id, f = ch.source
            repl[(topic, multi_id, f)] = ch.values + 1e-3
    dst = tmp_path / "copy.ulg"
    stored = rewrite_ulog(path, dst, repl)
    _assert_same_except(path, dst, set(repl))
    back = {(d.name, d.multi_id): d.data for d in ULog(str(dst)).data_list}
    for (topic, multi_id, f), values in repl.items():
        assert_array_equal(back[(topic, multi_id)][f], values.astype(np.float32))
        assert_array_equal(stored[(topic, multi_id, f)], values.astype(np.float32))


def test_correct_writes_a_corrected_ulog(ulog_dir, tmp_path, run_cli):
    """px4_sample.ulg has a still segment on the ground; the corrected copy differs from the
    input only in the gyro fields, by exactly the drift reported in corrected.csv."""
    path = ulog_dir / "px4_sample.ulg"
    out = tmp_path / "out"
    code, _, err = run_cli("correct", path, "-o", out, "--no-plots")
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["log_format"] == "ulog"
    gyro = ("gyro_rad[0]", "gyro_rad[1]", "gyro_rad[2]")
    _assert_same_except(path, out / "corrected.ulg", {("sensor_combined", 0, f) for f in gyro})
    raw = ULog(str(path)).get_dataset("sensor_combined").data
    new = ULog(str(out / "corrected.ulg")).get_dataset("sensor_combined").data
    table = np.genfromtxt(
        out / "corrected.csv", delimiter=",", names=True, dtype=None, encoding="ascii"
    )
    assert set(table["imu"]) == {"sensor_combined"}
    for f, axis in zip(gyro, "xyz", strict=True):
        # the copy holds the corrected column exactly (float32, as logged)
        assert_array_equal(new[f].astype(np.float64), table[f"{axis}_corrected"])
        assert_array_equal(raw[f].astype(np.float64), table[f"{axis}_raw"])
        assert not np.array_equal(new[f], raw[f])  # the drift was removed


def test_not_a_ulog_and_damaged_ulogs_are_one_line_errors(ulog_dir, tmp_path, run_cli):
    data = (ulog_dir / "px4_sample_px4_events.ulg").read_bytes()
    rng = np.random.default_rng(0)
    cases = {
        "header_only.ulg": data[:16],
        "magic_only.ulg": data[:7],
        "truncated.ulg": data[: len(data) // 3],
    }
    for k in range(20):  # bit flips anywhere, including the definitions section
        b = bytearray(data)
        for pos in rng.integers(0, len(b), size=8):
            b[pos] ^= 1 << int(rng.integers(0, 8))
        cases[f"flipped{k}.ulg"] = bytes(b)
    for fname, content in cases.items():
        p = tmp_path / fname
        p.write_bytes(content)
        code, out, err = run_cli("inspect", p)
        assert code in (0, 2), (fname, code)
        assert "Traceback" not in err + out
        if code == 2:
            assert len(err.strip().splitlines()) == 1, (fname, err)
        with contextlib.suppress(LogError):  # the documented exception; anything else fails
            driftkf.read_log(p)
    with pytest.raises(LogError, match="ULog"):
        p = tmp_path / "fake.ulg"
        p.write_bytes(b"ULog\x01\x12\x35" + b"\x01" + b"\x00" * 8 + b"\xff" * 40)
        decode_ulog(p)


def _gyro_attitude_overlap_s(sets):
    """Seconds during which sensor_combined and vehicle_attitude are both logged (pyulog)."""
    g = sets[("sensor_combined", 0)]["timestamp"]
    a = sets[("vehicle_attitude", 0)]["timestamp"]
    return (min(g[-1], a[-1]) - max(g[0], a[0])) * 1e-6


@pytest.mark.parametrize("name", ULOGS)
def test_every_shared_ulog_is_corrected(ulog_dir, name, tmp_path, run_cli):
    """Exit 0 and a corrected.ulg that pyulog reads, equal to the input but for the gyro; a
    flight whose gyro and attitude overlap for less than the in-flight minimum of the models
    with a time constant (px4_sample_log_small: 6.5 s) gets the offset alone, and says so."""
    from driftkf.correction import _inflight as I

    path = ulog_dir / name
    sets = _pyulog_sets(path)
    out = tmp_path / "out"
    code, _, err = run_cli("correct", path, "-o", out, "--no-plots", "--quiet")
    assert code == 0, err
    gyro = {imu.gyro[0].source[:2] for imu in driftkf.read_log(path).imus}
    changed = {(t, i, f) for t, i in gyro for f in sets[(t, i)]}  # a gyro topic's fields
    _assert_same_except(path, out / "corrected.ulg", changed)
    summary = json.loads((out / "summary.json").read_text())
    overlap = _gyro_attitude_overlap_s(sets)
    assert overlap >= I.MIN_OFFSET_SECONDS
    if summary["source"]["source"] != "inflight" or overlap >= I.MIN_SECONDS:
        return
    (fit,) = summary["source"]["inflight"].values()
    assert fit["model"] == "offset" and fit["requested"] == "gm"
    assert fit["duration_s"] == pytest.approx(overlap, abs=0.1)
    # the reason names the model fitted, not the one asked for
    reason = summary["source"]["reason"]
    assert f"the offset only, {fit['duration_s']:.1f} s of flight (gm needs 60 s)" in reason
    assert any(
        f"{fit['duration_s']:.1f} s" in w and "fitted a constant offset" in w
        for w in summary["warnings"]
    ), summary["warnings"]
    if overlap < 60.0:  # validation's own minimum of fit data (docs/validation.md)
        assert summary["metrics"]["validation"] is None
        assert summary["metrics"]["validation_reason"].startswith("log too short")


def test_short_ulog_with_fit_auto_falls_back_to_the_offset(ulog_dir, tmp_path, run_cli):
    """--fit auto on a 6.5 s flight: validation cannot choose (too short), in-flight gm and
    noise cannot be fitted: one offset fit, with the warnings saying both."""
    from driftkf.correction import _inflight as I

    path = ulog_dir / "px4_sample_log_small.ulg"
    overlap = _gyro_attitude_overlap_s(_pyulog_sets(path))
    assert I.MIN_OFFSET_SECONDS <= overlap < I.MIN_SECONDS
    out = tmp_path / "auto"
    code, _, err = run_cli("correct", path, "-o", out, "--no-plots", "--quiet", "--fit", "auto")
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    (fit,) = summary["source"]["inflight"].values()
    assert fit["model"] == "offset" and set(fit["axis_model"].values()) == {"offset"}
    assert summary["metrics"]["validation"] is None
    warnings = summary["warnings"]
    assert any(w.startswith("--fit auto could not choose by validation (log too") for w in warnings)
    assert any("fitted a constant offset" in w for w in warnings)
    assert not any("--fit auto in flight:" in w for w in warnings)  # no AIC of offset vs offset
    ULog(str(out / "corrected.ulg"))


def _with_unsubscribed_ids(data, ids):
    """The ULog ``data`` with the msg_id of its first data messages set to ``ids`` (ids no
    subscription has): pyulog prints "no subscription found" for each and goes on."""
    out = bytearray(data)
    pos, header = 16, True  # after the file header: [uint16 size][uint8 type][payload]...
    todo = list(ids)
    while todo and pos + 3 <= len(out):
        size, kind = struct.unpack_from("<HB", out, pos)
        if kind == ord("A"):  # the first subscription ends the definitions section
            header = False
        if kind == ord("D") and not header:
            struct.pack_into("<H", out, pos + 3, todo.pop(0))
        pos += 3 + size
    assert not todo, "no data messages found"
    return bytes(out)


def test_pyulog_prints_become_warnings_on_stderr_not_stdout(ulog_dir, tmp_path, run_cli):
    src = (ulog_dir / "px4_sample_px4_events.ulg").read_bytes()
    path = tmp_path / "unsubscribed.ulg"
    path.write_bytes(_with_unsubscribed_ids(src, [0xFFF0, 0xFFF0, 0xFFF1]))
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):  # pyulog itself, as the reference
        ULog(str(path))
    lines = [ln for ln in printed.getvalue().splitlines() if ln.strip()]
    assert len(lines) == 2 and all("no subscription found" in ln for ln in lines), lines
    code, out, err = run_cli("inspect", path, "--json")
    assert code == 0, err
    doc = json.loads(out)  # stdout is the JSON alone
    expected = f"pyulog: {lines[0]} (and 1 more like it)"  # the two ids are one kind of line
    assert doc["warnings"].count(expected) == 1
    assert f"driftkf inspect: warning: {expected}" in err.splitlines()
    assert not any("0xFFF1" in w or "65521" in w for w in doc["warnings"])
    # through the API: the same warning, nothing on stdout
    log = driftkf.read_log(path)
    assert expected in log.warnings


def test_damaged_ulogs_keep_stdout_json(ulog_dir, tmp_path, run_cli):
    """Bit flips anywhere: ``inspect --json`` prints JSON (exit 0) or nothing (exit 2)."""
    data = (ulog_dir / "px4_sample_px4_events.ulg").read_bytes()
    rng = np.random.default_rng(0)
    pyulog_warned = 0
    for k in range(12):
        b = bytearray(data)
        for pos in rng.integers(0, len(b), size=8):
            b[pos] ^= 1 << int(rng.integers(0, 8))
        p = tmp_path / f"flipped{k}.ulg"
        p.write_bytes(bytes(b))
        code, out, err = run_cli("inspect", p, "--json")
        assert "Traceback" not in err
        if code == 2:
            assert out == "" and len(err.strip().splitlines()) == 1, err
            continue
        assert code == 0
        warnings = json.loads(out)["warnings"]
        assert err.splitlines() == [f"driftkf inspect: warning: {w}" for w in warnings]
        pyulog_warned += any(w.startswith("pyulog: ") for w in warnings)
    assert pyulog_warned  # seed 0 damages some files pyulog warns about
