"""Thermal gyro drift: ThermalDrift against a tempcal_IMU.py re-implementation (pymavlink),
truth of simulated warm-up / warming-flight logs, exports round-trip, missing temperatures."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose

from driftkf import InputError, ThermalDrift
from driftkf._tcal_exports import (
    ardupilot_tcal_offset,
    parse_ardupilot_tcal,
    parse_px4_tc,
    px4_tc_offset,
    to_ardupilot_tcal,
    to_px4_tc,
)
from driftkf.models import check_temperature, load_thermal, save_thermal
from driftkf.simulation_thermal import true_curve, write_thermal_log
from driftkf.thermal_log import (
    fit_thermal_difference,
    fit_thermal_log,
    imu_arrays,
    thermal_drift_window,
)

pymavlink = pytest.importorskip("pymavlink.mavutil")


@pytest.fixture(scope="module")
def warmup_logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("thermal")
    out = {}
    for seed in (0, 1):
        p = d / f"warmup{seed}.bin"
        out[seed] = (str(p), write_thermal_log(p, "warmup", seed=seed))
    return out


# ------------------------------------------------------------- tempcal_IMU.py reference


def _running_mean(v, w):
    """tempcal_IMU.py's moving_average: the 'valid' part of a w-sample running mean."""
    s = np.cumsum(v)
    s[w:] = s[w:] - s[:-w]
    return s[w - 1 :] / w


def _tempcal_reference(path):
    """tempcal_IMU.py's gyro fit, re-implemented from its description: a pymavlink loop over
    IMU messages, a 2 s running mean (window int(n / duration) * 2, 'valid' part), then
    numpy.polyfit of order 3 in T - 35 per axis; TMIN/TMAX from the smoothed temperature."""
    mlog = pymavlink.mavlink_connection(path)
    data = {}
    while True:
        msg = mlog.recv_match(type=["IMU"])
        if msg is None:
            break
        d = data.setdefault(msg.I, {"T": [], "X": [], "Y": [], "Z": [], "time": []})
        d["T"].append(msg.T)
        d["X"].append(msg.GyrX)
        d["Y"].append(msg.GyrY)
        d["Z"].append(msg.GyrZ)
        d["time"].append(msg.TimeUS * 1.0e-6)
    out = {}
    for imu, d in data.items():
        arr = {k: np.array(v, dtype=float) for k, v in d.items()}
        w = int(len(arr["time"]) / (arr["time"][-1] - arr["time"][0])) * 2
        arr = {k: _running_mean(v, w) for k, v in arr.items()}
        coef = np.array([np.polyfit(arr["T"] - 35.0, arr[ax], 3) for ax in "XYZ"])
        out[imu] = {"coef": coef, "tmin": np.amin(arr["T"]), "tmax": np.amax(arr["T"])}
    return out


def test_tempcal_mode_matches_tempcal_reimplementation(warmup_logs):
    path, _ = warmup_logs[0]
    ref = _tempcal_reference(path)
    models, _ = fit_thermal_log(path, method="tempcal", segments="all")
    assert sorted(models) == sorted(ref) == [0, 1]
    for k, m in models.items():
        # numpy.polyfit gives descending powers; ThermalDrift stores ascending ones
        assert_allclose(m.coef_, ref[k]["coef"][:, ::-1], rtol=0, atol=1e-9)
        assert_allclose([m.t_min_, m.t_max_], [ref[k]["tmin"], ref[k]["tmax"]], rtol=0, atol=1e-9)
        TT = np.linspace(m.t_min_, m.t_max_, 500)
        ref_curve = np.column_stack([np.polyval(ref[k]["coef"][j], TT - 35.0) for j in range(3)])
        assert_allclose(m.predict(TT), ref_curve, rtol=0, atol=1e-9)


# ------------------------------------------------------------- truth of the simulated logs


def _rel_curve_error(m, imu):
    TT = np.linspace(m.t_min_, m.t_max_, 400)
    truth = true_curve(imu, TT)
    return np.abs(m.predict(TT) - truth).max(axis=0) / np.ptp(truth, axis=0)


@pytest.mark.parametrize("seed", [0, 1])
def test_warmup_curve_within_5_percent_and_beats_offset_5x(warmup_logs, seed):
    path, _ = warmup_logs[seed]
    models, _ = fit_thermal_log(path, segments="all")
    _, other = warmup_logs[1 - seed]  # held out: another seed's log
    for k, m in models.items():
        assert np.all(_rel_curve_error(m, k) < 0.05), (k, _rel_curve_error(m, k))
        # the constant offset a user would take from the same data (INS_GYROFFS-like)
        _, g, _ = imu_arrays(path, k)
        offset = g.mean(axis=0)
        drift, T = other["drift"][k], other["temperature"][k]
        rms_offset = np.sqrt(np.mean((drift - offset) ** 2, axis=0))
        rms_curve = np.sqrt(np.mean((drift - m.predict(T)) ** 2, axis=0))
        assert np.all(rms_offset > 5.0 * rms_curve), (k, rms_offset, rms_curve)


def test_warming_flight_selects_a_thermal_term_on_most_seeds(tmp_path):
    chosen = {0: 0, 1: 0}
    for seed in range(10):
        p = tmp_path / f"flight{seed}.bin"
        write_thermal_log(p, "flight", seed=seed)
        models, prov = fit_thermal_log(p, segments="still")
        assert len(prov["segments"]) >= 2
        for k, m in models.items():
            chosen[k] += int(not m.is_constant)
        p.unlink()
    assert chosen[0] >= 9 and chosen[1] >= 9, chosen


def test_small_swing_declines_the_thermal_term_or_does_no_harm():
    """No thermal term, a 1 degC monotone warm-up, a Gauss-Markov + random-walk drift: a slope
    in T only fits the stochastic drift (T is monotone in time, so the two are confounded and
    no test separates them every time). The evidence must decline the term on most seeds, and
    where it keeps one, the curve must not do worse than the offset on the next 300 s."""
    from driftkf import simulation as sim

    fs = 25.0
    n_fit, n_all = int(fs * 900), int(fs * 1200)
    t = np.arange(n_all) / fs
    declined, ratios = 0, []
    for seed in range(10):
        rng = np.random.default_rng(seed)
        T = sim.temperature_profile(t, start=35.0, end=36.0, tau=300.0)
        drift = sim.gauss_markov(n_all, fs, 3e-4, 200.0, rng) + sim.random_walk(
            n_all, fs, sim.rate_random_walk(30.0, "deg/h/sqrt(h)"), rng
        )
        g = drift[:, None] + 2e-3 * rng.standard_normal((n_all, 1))
        m = ThermalDrift().fit(t[:n_fit], g[:n_fit], T[:n_fit])
        declined += int(m.is_constant)
        if not m.is_constant:
            future = drift[n_fit:]
            rms_curve = np.sqrt(np.mean((future - m.predict(T[n_fit:])[:, 0]) ** 2))
            rms_offset = np.sqrt(np.mean((future - g[:n_fit, 0].mean()) ** 2))
            ratios.append(rms_curve / rms_offset)
    assert declined >= 7, declined
    assert not ratios or np.median(ratios) <= 1.1, ratios


# ------------------------------------------------------------- exports


def test_ardupilot_tcal_round_trip(warmup_logs):
    path, _ = warmup_logs[0]
    models, _ = fit_thermal_log(path, segments="all")
    params = parse_ardupilot_tcal(to_ardupilot_tcal(models))
    assert sorted(params) == [0, 1]
    for k, m in models.items():
        p = params[k]
        assert p["enable"] == 1 and m.t_min_ <= p["tmin"] < p["tmax"] <= m.t_max_
        assert p["tmin"] - m.t_min_ < 0.1 and m.t_max_ - p["tmax"] < 0.1
        cal_temp = 20.0  # INS_GYRn_CALTEMP: boot temperature
        gyroffs = m.predict([cal_temp])[0]  # what INS_GYROFFS measures at boot
        TT = np.linspace(p["tmin"], p["tmax"], 300)
        assert_allclose(
            ardupilot_tcal_offset(p, TT, cal_temp, gyroffs), m.predict(TT), rtol=0, atol=1e-9
        )
        # Beyond the range both clamp; ArduPilot at the 0.1 degC-rounded edge.
        out = np.array([p["tmin"] - 5.0, p["tmax"] + 5.0])
        edge = np.array([p["tmin"], p["tmax"]])
        assert_allclose(
            ardupilot_tcal_offset(p, out, cal_temp, gyroffs), m.predict(edge), rtol=0, atol=1e-9
        )
        # Subtracting ArduPilot's offset from the held-in gyro removes the curve:
        _, g, T = imu_arrays(path, k)
        corrected = g - ardupilot_tcal_offset(p, T, cal_temp, gyroffs)
        inside = (p["tmin"] < T) & (p["tmax"] > T)
        assert np.all(np.abs(np.polyfit(T[inside] - 35, corrected[inside], 1)[0]) < 2e-6)


def test_px4_tc_round_trip(warmup_logs):
    path, _ = warmup_logs[0]
    models, _ = fit_thermal_log(path, segments="all")
    text = to_px4_tc(models)
    assert "param set TC_G_ENABLE 1" in text
    params = parse_px4_tc(text)
    for k, m in models.items():
        p = params[k]
        assert p["tref"] == m.t_ref_
        TT = np.linspace(p["tmin"] - 3, p["tmax"] + 3, 300)
        expected = m.predict(np.clip(TT, p["tmin"], p["tmax"]))
        assert_allclose(px4_tc_offset(p, TT), expected, rtol=0, atol=1e-9)


def test_coefficients_about_other_reference_is_the_same_curve():
    rng = np.random.default_rng(3)
    m = ThermalDrift()
    m.coef_ = rng.normal(size=(3, 4)) * [1e-3, 1e-4, 1e-6, 1e-8]
    m.order_ = np.array([3, 3, 3])
    m.t_ref_, m.t_min_, m.t_max_ = 35.0, -10.0, 60.0
    TT = np.linspace(-10, 60, 50)
    for t0 in (0.0, 22.5, 35.0):
        a = m.coefficients_about(t0)
        assert_allclose(
            np.vander(TT - t0, 4, increasing=True) @ a.T, m.predict(TT), rtol=1e-12, atol=1e-15
        )


def test_cli_fit_and_export(tmp_path, warmup_logs):
    path, _ = warmup_logs[0]
    model = tmp_path / "thermal.json"

    def run(*a):
        return subprocess.run([sys.executable, "-m", "driftkf", *a], capture_output=True, text=True)

    r = run("fit", path, "--method", "thermal", "--thermal-samples", "all", "-o", str(model))
    assert r.returncode == 0, r.stderr
    loaded = load_thermal(str(model))
    direct, _ = fit_thermal_log(path, segments="all")
    for k in direct:
        assert_allclose(loaded[k].coef_, direct[k].coef_, rtol=1e-12, atol=0)
    parm = tmp_path / "tcal.parm"
    r = run("export", str(model), "--format", "ardupilot-tcal", "-o", str(parm))
    assert r.returncode == 0, r.stderr
    assert sorted(parse_ardupilot_tcal(parm.read_text())) == [0, 1]
    r = run("export", str(model), "--format", "ardupilot-tcal", "-o", str(parm))
    assert r.returncode == 2 and "exists" in r.stderr  # no overwrite without --force
    r = run("export", str(model), "--format", "px4-tc")
    assert r.returncode == 0 and "TC_G1_X3_2" in r.stdout


def test_cli_refuses_dead_temperature(tmp_path):
    """demo.bin logs a constant IMU.T (35 and 37 degC): one-line error, exit 2."""
    demo = os.path.join(os.path.dirname(__file__), "..", "logs", "demo.bin")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "driftkf",
            "fit",
            demo,
            "--method",
            "thermal",
            "-o",
            str(tmp_path / "x.json"),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert "constant" in r.stderr and "Traceback" not in r.stderr


# ------------------------------------------------------------- missing temperature, misc


@pytest.mark.parametrize(
    "T, what",
    [
        (np.zeros(100), "0.0 throughout"),
        (np.full(100, 41.5), "constant"),
        (np.linspace(20, 30, 100) + np.r_[np.zeros(99), 200.0], "outside"),
        (np.r_[np.linspace(20, 30, 99), np.nan], "non-finite"),
    ],
)
def test_missing_temperatures_are_refused(T, what):
    with pytest.raises(InputError, match=what):
        check_temperature(T)
    t = np.arange(100) * 0.1
    with pytest.raises(InputError, match=what):
        ThermalDrift().fit(t, np.zeros((100, 3)), T)


def test_clamped_and_flagged_outside_range():
    rng = np.random.default_rng(1)
    t = np.arange(0, 600, 0.04)
    T = 20 + 15 * t / t[-1]
    g = 1e-4 * (T - 35)[:, None] + 1e-4 * rng.standard_normal((t.size, 1))
    m = ThermalDrift().fit(t, g, T)
    drift, outside = m.thermal_drift([10.0, 25.0, 50.0])
    assert outside.tolist() == [True, False, True]
    assert_allclose(drift[[0, 2]], m.predict([m.t_min_, m.t_max_]), rtol=0, atol=0)


def test_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(2)
    t = np.arange(0, 900, 0.04)
    T = 40 - 20 * np.exp(-t / 300)
    g = 2e-4 * (T - 35)[:, None] * [1, -1, 0.5] + 1e-3 * rng.standard_normal((t.size, 3))
    m = ThermalDrift().fit(t, g, T)
    save_thermal(tmp_path / "m.json", {0: m})
    back = load_thermal(str(tmp_path / "m.json"))[0]
    assert_allclose(back.predict(T), m.predict(T), rtol=0, atol=0)
    assert back.summary() == m.summary()
    assert json.loads((tmp_path / "m.json").read_text())["format"] == "driftkf-thermal"


def test_real_dual_imu_log(real_data):
    """beastayyg_sample.bin: two IMUs with temperature, two short flights, no still segment.
    The difference of the two IMUs observes the curves' difference; the held-out evidence
    keeps a term only where it also predicts the later flight better than the offset."""
    path = real_data / "logs" / "beastayyg_sample.bin"
    if not path.exists():
        pytest.skip(f"{path} not present")
    for k in (0, 1):
        _, _, T = imu_arrays(str(path), k)
        assert np.ptp(T) > 4.0
    d = fit_thermal_difference(str(path), 0, 1)
    s = d.summary()
    h = s["heldout_rms_rad_s"]
    for j, p in enumerate(d.order_):
        fwd = np.asarray(h["forward_by_order"][j])
        if p > 0:
            assert fwd[p] < fwd[0] and h["chosen"][j] < h["constant"][j]
        else:
            assert all(
                fwd[q] * 1.02 >= fwd[0] or h["by_order"][j][q] * 1.02 >= h["constant"][j]
                for q in range(1, 4)
            )


def test_real_log_declines_on_each_small_swing_flight(real_data):
    """Each of beastayyg's two flights alone warms IMU 0 by 1.0 and 1.8 degC: too small a
    swing against the drift; the held-out evidence declines the term on every axis."""
    path = real_data / "logs" / "beastayyg_sample.bin"
    if not path.exists():
        pytest.skip(f"{path} not present")
    t, g0, T = imu_arrays(str(path), 0)
    _, g1, _ = imu_arrays(str(path), 1)
    gap = int(np.argmax(np.diff(t)))
    assert np.diff(t)[gap] > 100.0  # two flights
    for sl in (slice(0, gap + 1), slice(gap + 1, None)):
        assert np.ptp(T[sl]) < 2.0
        m = ThermalDrift().fit(t[sl], g0[sl] - g1[sl], T[sl])
        assert m.is_constant, m.summary()


@pytest.mark.parametrize("span", [0.05, 2.0, 50.0])
def test_tempcal_fit_equals_numpy_polyfit_on_narrow_and_wide_ranges(span):
    """The fast fit must give numpy.polyfit's coefficients even on a nearly constant temperature."""
    rng = np.random.default_rng(4)
    t = np.arange(0, 300, 0.01)
    T = 30 + span * (1 - np.exp(-t / 100)) + 0.01 * rng.standard_normal(t.size)
    g = 1e-4 * (T - 35)[:, None] + 1e-3 * rng.standard_normal((t.size, 3))
    m = ThermalDrift(method="tempcal", smooth_s=0).fit(t, g, T)  # no smoothing: raw polyfit
    ref = np.array([np.polyfit(T - 35, g[:, j], 3)[::-1] for j in range(3)])
    scale = np.abs(ref).max(axis=0)
    assert_allclose(m.coef_ / scale, ref / scale, rtol=0, atol=1e-9)


def test_thermal_drift_window_fits_before_an_origin_and_flags_the_rest(tmp_path):
    """The building block of a validation: fit on the still data before an origin, then the
    thermal drift at every sample, flagged where the later temperature leaves the range."""
    p = tmp_path / "flight.bin"
    truth = write_thermal_log(p, "flight", seed=3)
    t, drift, outside, m = thermal_drift_window(str(p), 0, (0.0, 400.0))
    assert drift.shape == (t.size, 3) and outside.shape == (t.size,)
    assert m.t_max_ < truth["temperature"][0].max()  # warmer later than the window
    _, _, T = imu_arrays(str(p), 0)
    assert_allclose(outside, (m.t_min_ > T) | (m.t_max_ < T))
    assert outside[m.t_max_ + 1.0 < T].all()
    hot = m.t_max_ < T
    assert_allclose(drift[hot], np.broadcast_to(m.predict([m.t_max_]), (hot.sum(), 3)))
    inside = (m.t_min_ <= T) & (m.t_max_ >= T)
    err = np.abs(drift[inside] - true_curve(0, T[inside])).max(axis=0)
    assert np.all(err < 0.1 * np.ptp(true_curve(0, T[inside]), axis=0)), err


# ------------------------------------------------------- INS_TCAL already enabled in the log

#: An INS_TCAL curve "enabled on board" for IMU 0 (ascending orders 1..3, axes x, y, z)
_OLD_TCAL = {
    0: {
        "tmin": -5.0,
        "tmax": 38.0,
        "cal_temp": 22.0,
        "gyr": [[2.0e-4, -1.0e-4, 3.0e-4], [3.0e-6, 2.0e-6, -4.0e-6], [5.0e-8, -2.0e-8, 1.0e-8]],
    }
}


def _tempcal_reference_undoing_parm(path):
    """tempcal_IMU.py's handling of PARM, re-implemented from its description with pymavlink:
    with INS_TCALn_ENABLE = 1 the logged gyro had ``p(T_c - 35) - p(CAL_c - 35)`` removed
    (np.poly1d of the INS_TCALn_GYRp_* / 1e6, both temperatures constrained to TMIN..TMAX,
    CAL = INS_GYRn_CALTEMP); the script adds ``p(T_c) - p(CAL_c)`` back before its fit."""
    mlog = pymavlink.mavlink_connection(path)
    parm, data = {}, {}
    while True:
        msg = mlog.recv_match(type=["PARM", "IMU"])
        if msg is None:
            break
        if msg.get_type() == "PARM":
            parm[msg.Name] = msg.Value
            continue
        d = data.setdefault(msg.I, {"T": [], "X": [], "Y": [], "Z": [], "time": []})
        g = [msg.GyrX, msg.GyrY, msg.GyrZ]
        n = msg.I + 1
        if parm.get(f"INS_TCAL{n}_ENABLE") == 1:
            lo, hi = parm[f"INS_TCAL{n}_TMIN"], parm[f"INS_TCAL{n}_TMAX"]
            cal = min(max(parm.get(f"INS_GYR{n}_CALTEMP", 35.0), lo), hi)
            T = min(max(msg.T, lo), hi)
            for j, ax in enumerate("XYZ"):
                poly = np.poly1d([parm[f"INS_TCAL{n}_GYR{p}_{ax}"] / 1e6 for p in (3, 2, 1)] + [0])
                g[j] -= poly(cal - 35.0) - poly(T - 35.0)
        d["T"].append(msg.T)
        for ax, v in zip("XYZ", g, strict=True):
            d[ax].append(v)
        d["time"].append(msg.TimeUS * 1.0e-6)
    out = {}
    for imu, d in data.items():
        arr = {k: np.array(v, dtype=float) for k, v in d.items()}
        w = int(len(arr["time"]) / (arr["time"][-1] - arr["time"][0])) * 2
        arr = {k: _running_mean(v, w) for k, v in arr.items()}
        out[imu] = np.array([np.polyfit(arr["T"] - 35.0, arr[ax], 3) for ax in "XYZ"])[:, ::-1]
    return out


def test_enabled_tcal_in_the_log_is_undone_before_fitting(tmp_path, warmup_logs):
    p = tmp_path / "warmup_tcal.bin"
    write_thermal_log(p, "warmup", seed=0, tcal=_OLD_TCAL)
    ref = _tempcal_reference_undoing_parm(str(p))
    models, prov = fit_thermal_log(p, method="tempcal", segments="all")
    assert list(prov["tcal_undone"]) == ["IMU[0]"]
    for k, m in models.items():
        assert_allclose(m.coef_, ref[k], rtol=0, atol=1e-9)
    # the sensor's own curve: the same as on the log of the same seed without INS_TCAL
    # (up to the float32 storage of the corrected gyro)
    plain, _ = fit_thermal_log(warmup_logs[0][0], method="tempcal", segments="all")
    TT = np.linspace(models[0].t_min_, models[0].t_max_, 200)
    assert_allclose(models[0].predict(TT), plain[0].predict(TT), rtol=0, atol=2e-7)
    # without the undo the fit finds the sensor's curve minus the enabled one
    kept, prov_kept = fit_thermal_log(p, method="tempcal", segments="all", undo_tcal=False)
    assert prov_kept["tcal_undone"] == {}
    gap = np.abs(kept[0].predict(TT) - plain[0].predict(TT)).max()
    assert gap > 1e-3, gap
    # IMU 1 had no enabled curve: untouched
    assert_allclose(models[1].coef_, kept[1].coef_, rtol=0, atol=0)
