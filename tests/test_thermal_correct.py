"""driftkf correct --temperature auto|on|off: the thermal term c(T) in the correction.

Truth from the simulated warming flight (driftkf.simulation_thermal); the demo log's constant
IMU.T (a dead temperature) must count as missing."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from driftkf import InputError
from driftkf.correction import correct_log
from driftkf.correction._log_input import load_log_input
from driftkf.correction._thermal_term import thermal_terms
from driftkf.simulation_thermal import write_thermal_log

DEMO = os.path.join(os.path.dirname(__file__), "..", "logs", "demo.bin")


def _truth_rms(result, truth):
    """Per channel RMS (rad/s) of the applied drift against the simulated total drift."""
    out = {}
    for c in result.channels:
        k, j = int(c.imu[4]), "xyz".index(c.axis)
        d = np.interp(c.times, truth["t"], truth["drift"][k][:, j])
        out[c.name] = float(np.sqrt(np.mean((c.drift - d) ** 2)))
    return out


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    p = tmp_path_factory.mktemp("thermal_correct") / "flight.bin"
    return str(p), write_thermal_log(p, "flight", seed=3)


def test_auto_uses_the_term_and_gets_closer_to_the_true_drift(flight):
    path, truth = flight
    off = correct_log(path, validate=False)
    auto = correct_log(path, validate=False, temperature="auto")
    rms_off, rms_auto = _truth_rms(off, truth), _truth_rms(auto, truth)
    for c in auto.channels:
        assert c.thermal["used"], (c.name, c.thermal)
        assert 1 <= c.thermal["order"] <= 3
        ev = c.thermal["evidence"]
        assert ev["heldout_rms_curve_rad_s"] < ev["heldout_rms_offset_rad_s"]
    # the applied drift is c(T) + s: closer to the truth than today's on every channel
    assert all(rms_auto[k] < rms_off[k] for k in rms_off), (rms_off, rms_auto)
    assert np.mean(list(rms_auto.values())) < 0.5 * np.mean(list(rms_off.values()))
    s = auto.summary()
    assert s["temperature"]["setting"] == "auto"
    assert set(s["temperature"]["used"]) == {c.name for c in auto.channels}
    assert "temperature" not in off.summary()
    assert all("thermal" not in v for v in off.summary()["channels"].values())


def test_auto_chooses_the_term_on_warming_flights(tmp_path):
    chosen = 0
    for seed in range(10):
        p = tmp_path / f"flight{seed}.bin"
        write_thermal_log(p, "flight", seed=seed)
        log = load_log_input(str(p))
        terms = thermal_terms(log, "still", None, "auto")
        chosen += all(v["used"] for v in terms.channels.values())
        p.unlink()
    assert chosen >= 9, chosen


def test_thermal_stage_returns_new_channels_and_leaves_its_input(flight):
    """ThermalTerms.applied_to: drift + c(T) on new channels; the given ones unchanged."""
    path, _ = flight
    off = correct_log(path, validate=False)
    terms = thermal_terms(load_log_input(path), off.mode, off.reference, "auto")
    before = [c.drift.copy() for c in off.channels]
    out = terms.applied_to(off.channels)
    for c, b, n in zip(off.channels, before, out, strict=True):
        np.testing.assert_array_equal(c.drift, b)
        assert c.thermal is None
        assert n is not c and n.thermal is terms.channels[c.name]
        np.testing.assert_array_equal(n.drift, b + terms.curves[c.name])
    assert terms.curves  # the warming flight keeps the term: the check above ran on it


def test_dead_temperature_counts_as_missing_and_changes_nothing():
    off = correct_log(DEMO, validate=False)
    auto = correct_log(DEMO, validate=False, temperature="auto")
    for a, b in zip(off.channels, auto.channels, strict=True):
        assert np.array_equal(a.drift, b.drift) and np.array_equal(a.drift_std, b.drift_std)
        assert b.thermal["used"] is False
        assert "counted as missing" in b.thermal["reason"] and "constant" in b.thermal["reason"]
    with pytest.raises(InputError, match="--temperature on"):
        correct_log(DEMO, validate=False, temperature="on")


def test_cli_on_without_usable_temperature_is_one_line_exit_2(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "driftkf", "correct", DEMO, "-o", str(tmp_path / "o")]
        + ["--temperature", "on", "--no-plots", "--no-validate"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not os.path.exists(tmp_path / "o")


def test_cli_auto_writes_the_evidence(tmp_path, flight):
    path, _ = flight
    out = tmp_path / "o"
    r = subprocess.run(
        [sys.executable, "-m", "driftkf", "correct", path, "-o", str(out)]
        + ["--temperature", "auto", "--no-plots", "--no-validate"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    th = s["channels"]["IMU[0].GyrX"]["thermal"]
    assert th["used"] and th["t_min_degC"] < th["t_max_degC"]
    assert "thermal IMU[0].GyrX: order" in r.stdout


# ------------------------------------------------------------------ validate thermal+<m>


def test_validate_thermal_methods_on_a_warming_flight(flight):
    from driftkf.correction._validation import paired_difference, validate_log

    path, _ = flight
    v = validate_log(
        path, horizons=[10.0], methods=["offset", "gm", "thermal+offset", "thermal+gm"]
    )
    assert "thermal curve fitted before the first origin: x order" in v.fits["IMU[0]"]["thermal+gm"]
    for imu in ("IMU[0]", "IMU[1]"):
        err = {m: v.errors[(m, 10.0, "tilt_deg", imu)] for m in ("offset", "gm")}
        err.update({f"t+{m}": v.errors[(f"thermal+{m}", 10.0, "tilt_deg", imu)] for m in err})
        # the curve alone beats the constant offset beyond the paired 95% interval
        d = paired_difference(err["t+offset"], err["offset"], v.origins_s, 10.0)
        assert d["ci_high"] < 0, d
        # with the filter: not worse than the filter without it beyond the interval
        d = paired_difference(err["t+gm"], err["gm"], v.origins_s, 10.0)
        assert d["ci_low"] <= 0, d


def test_validate_thermal_without_usable_temperature_is_the_base_method():
    from driftkf.correction._validation import validate_log

    v = validate_log(DEMO, horizons=[10.0], methods=["gm", "thermal+gm"])
    assert "counted as missing" in v.fits["IMU[0]"]["thermal+gm"]
    for (m, h, metric, imu), e in v.errors.items():
        if m == "gm":
            assert np.array_equal(e, v.errors[("thermal+gm", h, metric, imu)], equal_nan=True)


def test_validate_unknown_thermal_method_is_refused():
    from driftkf.correction._validation import validate_log

    with pytest.raises(InputError, match="thermal\\+gm"):
        validate_log(DEMO, methods=["thermal+foo"])
    with pytest.raises(InputError, match="model needs --model|unknown"):
        validate_log(DEMO, methods=["thermal+model"])


# ------------------------------------------------------------------ missing temperatures


def test_unfilled_zero_records_count_as_missing():
    from driftkf.models._thermal import drop_unfilled_zeros

    t = np.arange(6.0)
    warm = np.array([40.0, 0.0, 40.5, 41.0, 0.0, 41.5])
    tt, T = drop_unfilled_zeros(t, warm)
    assert tt.tolist() == [0.0, 2.0, 3.0, 5.0] and T.min() == 40.0
    cold = np.array([-2.0, 0.0, 1.0, 2.0, 0.0, 3.0])  # a freezer warm-up passing 0 degC
    assert np.array_equal(drop_unfilled_zeros(t, cold)[1], cold)
    zeros = np.zeros(6)  # 0.0 throughout stays for check_temperature to refuse
    assert np.array_equal(drop_unfilled_zeros(t, zeros)[1], zeros)


def test_real_tlog_with_unfilled_temperature_records(real_data):
    from driftkf.correction._thermal_term import imu_temperature

    log = load_log_input(str(real_data / "logs" / "bruno_2021-12-08-14-59-44.tlog"))
    raw = np.asarray(log.imus[0].temperature.values, dtype=np.float64)
    assert (raw == 0).any() and raw.max() > 30  # the records this is about
    assert imu_temperature(log.imus[0]).min() > 30


def test_auto_is_not_worse_than_off_on_the_real_dual_imu_log(real_data):
    """beastayyg_sample.bin: thermal+gm (correct --temperature auto --fit gm, out of sample)
    is never worse than gm (today's correct) beyond the paired 95% interval."""
    from driftkf.correction._validation import paired_difference, validate_log

    v = validate_log(
        str(real_data / "logs" / "beastayyg_sample.bin"),
        horizons=[10.0],
        methods=["gm", "thermal+gm"],
    )
    scored = 0
    for (m, h, metric, imu), e in v.errors.items():
        if m != "gm" or metric == "still_mean":
            continue
        d = paired_difference(v.errors[("thermal+gm", h, metric, imu)], e, v.origins_s, h)
        if d["difference"] is not None:
            scored += 1
            assert d["ci_low"] <= 0, (metric, imu, d)
    assert scored >= 3
