"""Fleet models (driftkf.pooling): wavelet variance pooled over segments, never joined."""

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from driftkf.allan import wavelet_variance
from driftkf.models._gmwm import fit_gmwm, fit_gmwm_wv
from driftkf.pooling import fit_pooled, pooled_wavelet_variance

FS = 25.0


def _haar_coefficients(y, j):
    """Non-boundary Haar MODWT coefficients at level j by direct convolution (reference)."""
    L = 2**j
    h = np.concatenate([np.full(L // 2, 1.0), np.full(L // 2, -1.0)]) / L
    return np.convolve(y, h, mode="valid")


def _wn_gm(n, rng, sigma_wn=1e-3, sigma_gm=5e-4, tau_s=2.0):
    phi = np.exp(-1.0 / (FS * tau_s))
    e = rng.normal(0.0, sigma_gm * np.sqrt(1 - phi**2), n)
    x = np.empty(n)
    x[0] = rng.normal(0.0, sigma_gm)
    for k in range(1, n):
        x[k] = phi * x[k - 1] + e[k]
    return x + rng.normal(0.0, sigma_wn, n), phi


def test_one_segment_is_the_plain_wavelet_variance():
    y = np.random.default_rng(1).normal(size=3000) * 1e-3
    pooled = pooled_wavelet_variance([y], FS)
    plain = wavelet_variance(y, FS)
    assert_allclose(pooled.variance, plain.variance, rtol=1e-13)
    assert_allclose(pooled.ci_low, plain.ci_low, rtol=1e-12)
    assert_allclose(pooled.ci_high, plain.ci_high, rtol=1e-12)
    assert pooled.n == y.size


def test_pooled_variance_is_the_mean_square_of_every_segments_own_coefficients():
    rng = np.random.default_rng(2)
    segs = [rng.normal(size=n) for n in (700, 260, 1500, 90)]
    pooled = pooled_wavelet_variance(segs, FS)
    for i, j in enumerate(pooled.levels):
        coefs = [_haar_coefficients(s, int(j)) for s in segs if s.size > 2 ** (int(j) + 1)]
        ref = np.concatenate(coefs)
        assert pooled.n_coef[i] == ref.size
        assert_allclose(pooled.variance[i], np.mean(ref**2), rtol=1e-10)


def test_per_segment_biases_do_not_leak_but_a_naive_join_would():
    rng = np.random.default_rng(3)
    segs = [_wn_gm(1500, rng)[0] for _ in range(8)]
    offsets = rng.normal(0.0, 5e-3, len(segs))  # flight-to-flight turn-on bias
    shifted = [s + o for s, o in zip(segs, offsets, strict=True)]
    a = pooled_wavelet_variance(segs, FS)
    b = pooled_wavelet_variance(shifted, FS)
    assert_allclose(b.variance, a.variance, rtol=1e-8)
    joined = wavelet_variance(np.concatenate(shifted), FS)
    k = a.levels.size - 1
    assert joined.variance[k] > 5 * a.variance[k]  # the steps at the joins


def test_pooled_gmwm_recovers_the_simulated_noise_model():
    rng = np.random.default_rng(4)
    segs, phis = zip(*[_wn_gm(1500, rng) for _ in range(20)], strict=True)  # 20 flights x 60 s
    phi = phis[0]
    segs = [s + rng.normal(0.0, 5e-3) for s in segs]
    res = fit_gmwm_wv(
        pooled_wavelet_variance([s - s.mean() for s in segs], FS), ["white-noise", "gauss-markov"]
    )
    params = dict(zip(res.components, res.params, strict=True))
    assert_allclose(params["white-noise"]["sigma2"], 1e-6, rtol=0.1)
    assert_allclose(params["gauss-markov"]["sigma2"] / (1 - phi**2), 2.5e-7, rtol=0.35)
    tau = -1.0 / (FS * np.log(params["gauss-markov"]["phi"]))
    assert_allclose(tau, 2.0, rtol=0.35)
    # fit_gmwm on one series is fit_gmwm_wv on its wavelet variance, exactly
    one = segs[0]
    r1 = fit_gmwm(one, FS, ["white-noise", "gauss-markov"])
    r2 = fit_gmwm_wv(
        wavelet_variance(one - one.mean(), FS), ["white-noise", "gauss-markov"], n_samples=one.size
    )
    assert r1.params == r2.params


def _logs(real_data):
    names = (
        "bruno_2021-12-08_15-42-00.bin",
        "bruno_00061-2021-11-21_18-03-38.bin",
        "bruno_00000-2021-12-02_13-34-15.bin",
        "pymavlink_test.BIN",
    )
    return [real_data / "logs" / n for n in names]


@pytest.mark.real_data
def test_cli_fit_pool_on_real_logs_says_what_it_pooled_and_corrects(run_cli, real_data, tmp_path):
    from driftkf.correction._log_input import load_log_input

    logs = _logs(real_data)
    out = tmp_path / "fleet.json"
    code, stdout, err = run_cli("fit", *logs, "--pool", "-o", out)
    assert code == 0, err
    d = json.loads(out.read_text())
    assert d["format"] == "driftkf-models" and d["provenance"]["pool"] is True
    pooled = d["provenance"]["pooled"]
    # the still samples of each channel, log by log (the log without any is reported)
    expected_samples = 0
    for p in logs[:3]:
        log = load_log_input(str(p))
        ch = next(c for imu in log.imus for c in imu.gyro if c.name == "IMU[0].GyrX")
        for a, b in log.still_segments:
            expected_samples += int(((ch.times >= a) & (ch.times <= b)).sum())
    info = pooled["IMU[0].GyrX"]
    assert info["samples"] == expected_samples and info["logs"] == 3
    # each segment counts at its own nominal rate, within 1 % of the group's
    assert info["seconds"] == pytest.approx(expected_samples / info["fs"], rel=1e-2)
    assert d["provenance"]["logs_without_still"] == [str(logs[3])]
    assert f"{info['seconds']:8.1f} s from 3 logs" in stdout
    code, _, err = run_cli(
        "correct",
        real_data / "logs" / "ardusub_small.BIN",
        "--model",
        out,
        "-o",
        tmp_path / "c",
        "--no-plots",
        "--quiet",
    )
    assert code == 0, err


def test_pool_group_axis_shares_one_model_per_axis(real_data):
    ms = fit_pooled(_logs(real_data)[:2], group="axis")
    assert sorted(ms.provenance["pooled"]) == ["GyrX", "GyrY", "GyrZ"]
    assert ms.models["IMU[0].GyrX"] is ms.models["IMU[1].GyrX"]
    assert ms.provenance["pooled"]["GyrX"]["channels"] == ["IMU[0].GyrX", "IMU[1].GyrX"]


@pytest.mark.parametrize(
    "extra,needle", [([], "--pool"), (["--pool", "--method", "arima"], "cannot be pooled")]
)
def test_cli_pool_misuse_is_one_line_exit_2(run_cli, real_data, tmp_path, extra, needle):
    code, _, err = run_cli("fit", *_logs(real_data)[:2], *extra, "-o", tmp_path / "m.json")
    assert code == 2 and needle in err and err.count("\n") == 1
    assert not (tmp_path / "m.json").exists()
