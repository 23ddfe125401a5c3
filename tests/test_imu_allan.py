"""driftkf allan on a whole IMU (issue 17): every gyro and accelerometer axis in one call,
the coefficients in SI and in the field's units, and a complete Kalibr imu.yaml."""

import json
import math

import numpy as np
import pytest
import scipy.signal
import yaml
from numpy.testing import assert_allclose

from conftest import REPO
from driftkf import allan_variance, noise_coefficients
from driftkf.imu_allan import (
    KALIBR_KEYS,
    STANDARD_GRAVITY,
    axis_noise,
    imu_noise,
    load_imu_file,
)
from driftkf.models import NoiseSum

FS = 100.0
DEG = math.pi / 180.0
#: the simulated IMU in the units of the field: ARW deg/sqrt(h), VRW m/s/sqrt(h)
ARW_DEG_SQRT_H = (0.3, 0.5, 0.8)
VRW_M_S_SQRT_H = (0.05, 0.08, 0.12)


def _record(n=2**17, seed=11):
    """(n, 6) static record: gyro rad/s (white + Gauss-Markov), accel in g (white + a random
    walk), with the white densities given in deg/sqrt(h) and m/s/sqrt(h)."""
    rng = np.random.default_rng(seed)
    cols = []
    phi = math.exp(-1 / (FS * 30.0))
    for arw in ARW_DEG_SQRT_H:
        N = arw * DEG / 60.0  # rad/sqrt(s)
        gm = scipy.signal.lfilter([1.0], [1.0, -phi], rng.normal(0, 2e-5, n))
        cols.append(0.003 + rng.normal(0, N * math.sqrt(FS), n) + gm)
    for vrw in VRW_M_S_SQRT_H:
        N = vrw / 60.0  # m/s/sqrt(s)
        rw = np.cumsum(rng.normal(0, 2e-5, n))
        cols.append((rng.normal(0, N * math.sqrt(FS), n) + rw) / STANDARD_GRAVITY + 1.0)
    return np.column_stack(cols)


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    d = tmp_path_factory.mktemp("imu")
    data = _record()
    np.save(d / "imu.npy", data)
    header = "gx,gy,gz,ax,ay,az"
    np.savetxt(d / "imu.csv", data, delimiter=",", header=header, comments="", fmt="%.17g")
    return d, data


IMU = ["--fs", "100", "--units", "rad/s", "--accel-units", "g"]


def _single(run_cli, path, k):
    extra = ["--sensor", "accel", "--accel-units", "g"] if k >= 3 else ["--units", "rad/s"]
    code, out, err = run_cli("allan", path, "--fs", "100", "--column", str(k), *extra, "--json")
    assert code == 0, err
    return json.loads(out)


def test_one_call_writes_six_axes_and_kalibr_equal_to_single_axis_calls(run_cli, record):
    d, data = record
    path, kalibr = d / "imu.npy", d / "imu.yaml"
    code, out, err = run_cli("allan", path, *IMU, "--json", "--kalibr", kalibr, "--force")
    assert code == 0, err
    whole = json.loads(out)
    names = ["gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"]
    assert list(whole["axes"]) == names
    singles = {name: _single(run_cli, path, k) for k, name in enumerate(names)}
    for name, axis in whole["axes"].items():
        one = singles[name]
        # the same numbers as the single-axis call, term by term, intervals included
        assert axis["coefficients"] == one["coefficients"]
        assert axis["summary"] == one["summary"]
        assert axis["allan"] == one["allan"]
        for term in ("N", "B", "K"):
            row = axis["summary"][term]
            if row["resolved"]:
                assert row["si"]["ci_low"] < row["si"]["value"] < row["si"]["ci_high"]
            else:
                assert row["si"]["upper_bound"] > 0
    # the file a YAML parser reads back holds the documented keys, no more
    doc = yaml.safe_load(kalibr.read_text())
    assert set(doc) == set(KALIBR_KEYS)
    assert doc["rostopic"] == "/imu0" and doc["update_rate"] == 100.0
    for key, sensor, term in (
        ("gyroscope_noise_density", "gyro", "N"),
        ("gyroscope_random_walk", "gyro", "K"),
        ("accelerometer_noise_density", "accel", "N"),
        ("accelerometer_random_walk", "accel", "K"),
    ):
        per_axis = []
        for name in names:
            if not name.startswith(sensor):
                continue
            t = singles[name]["coefficients"]["terms"][term]
            per_axis.append(t["value"] if t["resolved"] else t["upper_bound"])
        assert isinstance(doc[key], float)
        assert_allclose(doc[key], max(per_axis), rtol=1e-9)  # worst axis, 10 digits written


def test_white_densities_read_back_in_the_field_units(record):
    """The simulated ARW (deg/sqrt(h)) and VRW (m/s/sqrt(h)) come back in those units."""
    _d, data = record
    cols = [(f"g{i}", "gyro", data[:, i]) for i in range(3)]
    cols += [(f"a{i}", "accel", data[:, 3 + i] * STANDARD_GRAVITY) for i in range(3)]
    res = imu_noise(cols, FS, gauss_markov=False)
    truth = list(ARW_DEG_SQRT_H) + list(VRW_M_S_SQRT_H)
    for axis, want in zip(res.axes, truth, strict=True):
        n = axis.field_units()["N"]["field"]
        assert n["units"] == ("deg/sqrt(h)" if axis.sensor == "gyro" else "m/s/sqrt(h)")
        assert_allclose(n["value"], want, rtol=0.03)


def test_csv_columns_by_name_equal_npy(run_cli, record):
    d, _data = record
    args = ["--json", *IMU, "--no-gauss-markov"]
    code, out_npy, err = run_cli("allan", d / "imu.npy", *args)
    assert code == 0, err
    code, out_csv, err = run_cli(
        "allan", d / "imu.csv", *args, "--gyro-columns", "gx,gy,gz", "--accel-columns", "ax,ay,az"
    )
    assert code == 0, err
    a, b = json.loads(out_npy)["axes"], json.loads(out_csv)["axes"]
    for name in a:
        assert_allclose(a[name]["allan"]["avar"], b[name]["allan"]["avar"], rtol=1e-12)


def test_combine_mean_and_summary_text(run_cli, record, tmp_path):
    d, _data = record
    kalibr = tmp_path / "imu.yaml"
    code, out, err = run_cli(
        "allan", d / "imu.npy", *IMU, "--kalibr", kalibr, "--combine", "mean", "--rostopic", "/x"
    )
    assert code == 0, err
    assert "deg/sqrt(h)" in out and "deg/h" in out and "m/s/sqrt(h)" in out
    assert "K from Gauss-Markov" in out
    doc = yaml.safe_load(kalibr.read_text())
    cols, fs = load_imu_file(d / "imu.npy", fs=100, units="rad/s", accel_units="g")
    gyro_n = [noise_coefficients(allan_variance(v, fs))["N"] for n, s, v in cols if s == "gyro"]
    assert_allclose(doc["gyroscope_noise_density"], np.mean([t.value for t in gyro_n]), rtol=1e-9)
    assert doc["rostopic"] == "/x"


def test_gauss_markov_k_beside_the_slope_line_and_the_warning():
    """K_gm is the driving density sigma_b sqrt(2 / tau) of an independent wn+gm GMWM fit;
    a warning exactly when it and the slope-line K (or bound) are more than 2x apart."""
    rng = np.random.default_rng(3)
    n = 2**16
    phi = math.exp(-1 / (FS * 20.0))
    y = rng.normal(0, 1e-3, n) + scipy.signal.lfilter([1.0], [1.0, -phi], rng.normal(0, 3e-5, n))
    axis = axis_noise(y, FS, name="g")
    ref = NoiseSum(components="wn+gm").fit(y, fs=FS)
    gm = [t for t in ref.terms_ if t.kind == "gauss-markov"][0]
    assert_allclose(axis.k_gauss_markov, gm.sigma_b_ * math.sqrt(2 / gm.tau_), rtol=1e-12)
    k = axis.coefficients["K"]
    ratio = axis.k_gauss_markov / (k.value if k.resolved else k.upper_bound)
    expect = (not 0.5 <= ratio <= 2.0) if k.resolved else ratio > 2.0
    assert bool(axis.warnings) == expect


@pytest.mark.real_data
def test_adis_npz_whole_imu_equals_published_avar(real_data):
    """The ADIS16405 record (gyro deg/s, accel g in one .npz): the gyro axes' Allan variance
    equals the published one (R avar) through the whole-IMU path."""
    ref = np.genfromtxt(
        real_data / "reference" / "adis16405_run1_allan_variance.csv", delimiter=",", names=True
    )
    cols, fs = load_imu_file(real_data / "static" / "adis16405_run1.npz")
    assert [c[0] for c in cols] == [f"{s}_{a}" for s in ("gyro", "accel") for a in "xyz"]
    res = imu_noise(cols, fs, taus=ref["tau_s"], convention="avar-r", gauss_markov=False)
    for axis, a in zip(res.sensor_axes("gyro"), "xyz", strict=True):
        assert_allclose(axis.allan.avar, ref[f"avar_{a}"] * DEG**2, rtol=1e-9, atol=0)
    doc = yaml.safe_load(res.kalibr_yaml())
    assert set(doc) == set(KALIBR_KEYS)


def test_log_still_segment_gives_gyro_and_accel(run_cli, tmp_path):
    kalibr = tmp_path / "imu.yaml"
    code, out, err = run_cli("allan", REPO / "logs" / "demo.bin", "--kalibr", kalibr, "--json")
    assert code == 0, err
    d = json.loads(out)
    sensors = [a["sensor"] for a in d["axes"].values()]
    assert sensors.count("gyro") == 3 and sensors.count("accel") == 3
    doc = yaml.safe_load(kalibr.read_text())
    assert set(doc) == set(KALIBR_KEYS)


@pytest.mark.parametrize(
    "ncol, extra, words",
    [
        (4, ["--units", "rad/s"], "4 columns"),
        (6, ["--units", "rad/s", "--accel-units", "furlong/s"], "unknown acceleration unit"),
        (6, ["--units", "rad/s"], "--accel-units"),
        (3, ["--units", "parsec/s"], "unknown angular-rate unit"),
    ],
)
def test_bad_input_is_one_line_exit_2(run_cli, tmp_path, ncol, extra, words):
    p = tmp_path / "bad.npy"
    np.save(p, np.random.default_rng(0).normal(size=(500, ncol)))
    code, out, err = run_cli("allan", p, "--fs", "100", *extra, "--kalibr", tmp_path / "k.yaml")
    assert code == 2 and words in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "k.yaml").exists()


# ---- driftkf fit IMU --method noise, driftkf export of driftkf-models files ----------------
def test_fit_whole_imu_then_export_equals_allan_kalibr(run_cli, record, tmp_path):
    """fit --method gm on the 6 columns records each axis's Allan N and K; export --combine
    worst writes the same four densities as `driftkf allan --kalibr` (read back as YAML)."""
    d, _data = record
    models = tmp_path / "imu_models.json"
    code, out, err = run_cli("fit", d / "imu.npy", *IMU, "--method", "gm", "-o", models)
    assert code == 0, err
    saved = json.loads(models.read_text())
    assert saved["format"] == "driftkf-models" and len(saved["models"]) == 6
    allan_yaml, export_yaml = tmp_path / "allan.yaml", tmp_path / "export.yaml"
    code, out, err = run_cli(
        "allan", d / "imu.npy", *IMU, "--no-gauss-markov", "--kalibr", allan_yaml
    )
    assert code == 0, err
    code, out, err = run_cli(
        "export", models, "--format", "kalibr", "--combine", "worst", "-o", export_yaml
    )
    assert code == 0, err
    a, b = yaml.safe_load(allan_yaml.read_text()), yaml.safe_load(export_yaml.read_text())
    assert set(b) == set(KALIBR_KEYS) and a == b
    # the model's own densities, on request: the Gauss-Markov K, not the slope line's
    code, out, err = run_cli(
        "export", models, "--format", "json", "--combine", "worst", "--densities", "model"
    )
    assert code == 0, err
    from driftkf import ModelSet, noise_densities

    ms = ModelSet.load(models)
    gyro_k = max(noise_densities(ms.models[f"gyro_{a}"]).K for a in "xyz")
    assert_allclose(json.loads(out)["K_rad_s2_per_sqrt_hz"], gyro_k, rtol=1e-12)


@pytest.fixture(scope="module")
def log_models(tmp_path_factory):
    """driftkf fit logs/demo.bin --method gm: one model per gyro channel of two IMUs."""
    from driftkf.cli import main

    path = tmp_path_factory.mktemp("logfit") / "models.json"
    assert main(["fit", str(REPO / "logs" / "demo.bin"), "--method", "gm", "-o", str(path)]) == 0
    return path


def test_export_reads_fit_log_models_per_channel_and_combined(run_cli, log_models):
    from driftkf import ModelSet, export_model, noise_densities, parse_export

    ms = ModelSet.load(log_models)
    with_k = [n for n, m in ms.models.items() if noise_densities(m).K > 0]
    name = with_k[0]
    # one channel: the same text as the single model's export
    code, out, err = run_cli("export", log_models, "--format", "px4", "--channel", name)
    assert code == 0, err
    assert out == export_model(ms.models[name], "px4")
    # several channels in a text format need --channel or --combine: one line, exit 2
    code, out, err = run_cli("export", log_models, "--format", "ardupilot")
    assert code == 2 and "--combine" in err and len(err.strip().splitlines()) == 1
    for how, pick in (("worst", max), ("mean", lambda v: sum(v) / len(v))):
        code, out, err = run_cli("export", log_models, "--format", "ardupilot", "--combine", how)
        assert code == 0, err
        N, K = parse_export(out, "ardupilot")
        dens = [noise_densities(m) for m in ms.models.values()]
        assert_allclose(N, pick([x.N for x in dens]), rtol=1e-8)
        assert_allclose(K, pick([x.K for x in dens]), rtol=1e-8)
    # per channel as JSON, with the zero-K channels written on request
    code, out, err = run_cli("export", log_models, "--format", "json", "--allow-zero")
    assert code == 0, err
    per = json.loads(out)["channels"]
    assert set(per) == set(ms.models)
    for n, m in ms.models.items():
        assert_allclose(per[n]["N_rad_s_per_sqrt_hz"], noise_densities(m).N, rtol=1e-12)
    code, out, err = run_cli("export", log_models, "--format", "kalibr", "--channel", "IMU[9].GyrQ")
    assert code == 2 and "no channel" in err


def test_export_and_fit_print_the_field_units(run_cli, tmp_path):
    """deg/sqrt(h) and deg/h/sqrt(h) beside the SI densities (1 deg/sqrt(h) = pi/180/60
    rad/sqrt(s); 1 deg/h/sqrt(h) = pi/180/3600/60 rad/s/sqrt(s))."""
    import re

    from driftkf import parse_export

    model = tmp_path / "m.json"
    code, out, err = run_cli(
        "fit", REPO / "logs" / "demo_drift.npz", "--key", "gyro", "--method", "gm", "-o", model
    )
    assert code == 0, err
    assert re.search(r"angle random walk [0-9.e+-]+ deg/sqrt\(h\)", out)
    assert re.search(r"sigma_b [0-9.e+-]+ deg/h", out)
    code, out, err = run_cli("export", model, "--format", "ardupilot", "--gm-split", "1")
    assert code == 0, err
    N, K = parse_export(out, "ardupilot")
    arw = float(re.search(r"angle random walk ([0-9.e+-]+) deg/sqrt\(h\)", out).group(1))
    rrw = float(re.search(r"rate random walk ([0-9.e+-]+) deg/h/sqrt\(h\)", out).group(1))
    assert_allclose(arw * math.pi / 180 / 60, N, rtol=1e-3)
    assert_allclose(rrw * math.pi / 180 / 3600 / 60, K, rtol=1e-3)


def test_whole_imu_plot_and_refusals(run_cli, record, tmp_path):
    d, _data = record
    png = tmp_path / "adev.png"
    code, out, err = run_cli("allan", d / "imu.npy", *IMU, "--no-gauss-markov", "--plot", png)
    assert code == 0, err
    assert png.read_bytes()[:4] == b"\x89PNG"
    for args, words in (
        (["allan", d / "imu.npy", *IMU, "--average", "4"], "--average"),
        (["allan", d / "imu.npy", *IMU, "--wavelet"], "--wavelet"),
        (["fit", d / "imu.npy", *IMU, "--method", "arima", "-o", tmp_path / "m.json"], "arima"),
    ):
        code, out, err = run_cli(*args)
        assert code == 2 and words in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "m.json").exists()
