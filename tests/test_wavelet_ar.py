"""WaveletARDrift: parts that add up, the AR per part, the two protocols, causality, JSON."""

import json

import numpy as np
import pytest
import pywt
from numpy.testing import assert_allclose

from driftkf import InputError, ModelError, WaveletARDrift, load_model, model_from_dict
from driftkf.models import ar_ols, wavelet_parts

WAVELETS = ["haar", "db3", "db8", "sym5", "coif2", "bior3.5"]
MODES = [
    "symmetric",
    "periodization",
    "zero",
    "reflect",
    "periodic",
    "smooth",
    "constant",
    "antisymmetric",
]


def drift(n=4000, seed=0):
    rng = np.random.default_rng(seed)
    return 1e-3 + np.cumsum(rng.normal(0, 2e-6, n)) + rng.normal(0, 5e-5, n)


@pytest.mark.parametrize("wavelet", WAVELETS)
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("n", [1000, 1001])
def test_parts_add_up_to_the_input(wavelet, mode, n):
    x = drift(n, seed=n)
    parts = wavelet_parts(x, wavelet, 3, mode)
    assert parts.shape == (4, n)
    assert_allclose(parts.sum(axis=0), x, rtol=1e-10, atol=0)


@pytest.mark.parametrize("wavelet", ["haar", "db3", "sym5"])
def test_each_part_is_one_level_reconstructed_alone(wavelet):
    # independent route: pywt.upcoef rebuilds one coefficient band at a time; its alignment
    # equals waverec's for the periodization mode (other modes trim differently at each level)
    # away from the ends, where periodization wraps around and upcoef does not
    x = drift(2048, seed=5)
    edge = pywt.Wavelet(wavelet).dec_len * 2**4
    inner = slice(edge, -edge)
    coeffs = pywt.wavedec(x, wavelet, mode="periodization", level=4)
    parts = wavelet_parts(x, wavelet, 4, "periodization")
    for j in range(1, 5):  # detail d_j is coeffs[-j]
        ref = pywt.upcoef("d", coeffs[-j], wavelet, level=j, take=x.size)
        assert_allclose(parts[j - 1][inner], ref[inner], rtol=1e-10, atol=1e-12 * np.abs(x).max())
    ref = pywt.upcoef("a", coeffs[0], wavelet, level=4, take=x.size)
    assert_allclose(parts[4][inner], ref[inner], rtol=1e-10, atol=1e-12 * np.abs(x).max())


def test_stacked_series_decompose_like_single_ones():
    x = drift(1500, seed=7)
    stacked = wavelet_parts(np.stack([x, 2 * x[::-1]]), "db3", 4, "symmetric")
    assert_allclose(stacked[:, 0], wavelet_parts(x, "db3", 4, "symmetric"), rtol=1e-13, atol=1e-18)
    assert_allclose(
        stacked[:, 1], wavelet_parts(2 * x[::-1], "db3", 4, "symmetric"), rtol=1e-13, atol=1e-18
    )


def test_ar_per_part_and_forecast_is_sum_of_part_forecasts():
    y = drift(3000, seed=1)
    m = WaveletARDrift(protocol="whole-record").fit(y, fs=1.0)
    parts = wavelet_parts(y, "db3", 4, "symmetric")
    for k, part in enumerate(parts):
        ref = ar_ols(part, 3)
        assert_allclose(m.ar_[k], ref.params, rtol=1e-12)
        assert_allclose(m.sigma2_[k], ref.sigma2, rtol=1e-12)
    per_part = m.forecast(10, parts=True)
    assert per_part.shape == (5, 10)
    assert_allclose(per_part.sum(axis=0), m.forecast(10), rtol=1e-15)
    # each part's forecast is its own AR recursion (eq. 8)
    for k, part in enumerate(parts):
        hist = list(part[-3:] - m.means_[k])
        for _ in range(10):
            hist.append(np.dot(m.ar_[k], hist[::-1][:3]))
        assert_allclose(per_part[k], np.array(hist[3:]) + m.means_[k], rtol=1e-10, atol=1e-18)


def test_causal_forecast_ignores_samples_after_the_origin():
    y = drift(4000, seed=2)
    m = WaveletARDrift(protocol="causal").fit(y[:2000], fs=1.0)
    origins = np.array([2100, 2500, 3000])
    f = m.forecast_origins(y, origins, 10)
    for o, fo in zip(origins, f, strict=True):
        changed = y.copy()
        changed[o + 1 :] = np.random.default_rng(o).normal(0, 1, y.size - o - 1)
        assert_allclose(m.forecast_origins(changed, [o], 10)[0], fo, rtol=0, atol=0)
        assert_allclose(m.forecast(10, history=changed[: o + 1]), fo, rtol=1e-13)
        assert_allclose(m.forecast(10, history=changed, origin=o), fo, rtol=1e-13)


def test_whole_record_forecast_has_seen_the_future():
    # the reason the protocols exist: the whole-record parts at the origin depend on later samples
    y = drift(4000, seed=3)
    m = WaveletARDrift(protocol="whole-record").fit(y[:2000], fs=1.0)
    o = 3000
    changed = y.copy()
    changed[o + 1 :] += 1e-3
    assert not np.allclose(
        m.forecast(10, history=changed, origin=o),
        m.forecast(10, history=y, origin=o),
        rtol=1e-6,
        atol=0,
    )


@pytest.mark.parametrize("protocol", ["causal", "whole-record"])
@pytest.mark.parametrize("ar_order", [3, "auto"])
def test_state_space_forecast_equals_model_forecast(protocol, ar_order):
    y = drift(3000, seed=4)
    m = WaveletARDrift(protocol=protocol, ar_order=ar_order, max_ar=6).fit(y, fs=2.0)
    ss = m.state_space()
    assert ss.dt == 0.5
    assert ss.names[0].startswith("d1.") and any(nm.startswith("a4.") for nm in ss.names)
    assert_allclose(ss.forecast(15), m.forecast(15), rtol=1e-10, atol=1e-16)
    # H adds the parts: at the fit end it reads out the sum of the parts' last values
    assert_allclose(ss.H @ ss.x0, sum(t[-1] for t in m.tails_), rtol=1e-12)


@pytest.mark.parametrize("protocol", ["causal", "whole-record"])
def test_json_round_trip_keeps_protocol(tmp_path, protocol):
    y = drift(3000, seed=6)
    m = WaveletARDrift(protocol=protocol, ar_order="auto", max_ar=5, window=256).fit(y, fs=1.0)
    m.save(tmp_path / "w.json")
    back = load_model(tmp_path / "w.json")
    assert back.protocol == protocol and back.to_dict()["fitted"]["protocol"] == protocol
    assert_allclose(back.forecast(8), m.forecast(8), rtol=0)
    assert back.summary() == m.summary() and protocol in m.summary()
    assert json.loads(json.dumps(back.to_dict())) == m.to_dict()


def test_bad_input_raises_documented_errors():
    y = drift(3000)
    with pytest.raises(ModelError, match="protocol"):
        WaveletARDrift(protocol="future").fit(y, fs=1.0)
    with pytest.raises(ModelError, match="unknown wavelet"):
        WaveletARDrift(wavelet="nope").fit(y, fs=1.0)
    with pytest.raises(ModelError, match="mode"):
        WaveletARDrift(mode="nope").fit(y, fs=1.0)
    with pytest.raises(ModelError, match="too few"):
        WaveletARDrift(level=4, window=40).fit(y, fs=1.0)
    with pytest.raises(ModelError, match="window"):
        WaveletARDrift().fit(y[:300], fs=1.0)
    with pytest.raises(InputError, match="NaN"):
        WaveletARDrift().fit(np.r_[y, np.nan], fs=1.0)
    with pytest.raises(InputError, match="constant"):
        WaveletARDrift().fit(np.zeros(3000), fs=1.0)
    m = WaveletARDrift().fit(y, fs=1.0)
    with pytest.raises(ModelError, match="window"):
        m.forecast(5, history=y[:100])
    with pytest.raises(InputError, match="NaN"):
        m.forecast(5, history=np.r_[y[:1000], np.nan])
    bad = m.to_dict()
    bad["fitted"]["tails"] = bad["fitted"]["tails"][:2]
    with pytest.raises(InputError, match="fitted state"):
        model_from_dict(bad)


def test_explosive_part_gets_a_diffuse_start_not_an_error():
    from driftkf.models import DIFFUSE_FACTOR, arima_state_space

    ss = arima_state_space(
        [1.05], [], 0, 0.0, 2.0, 1.0, nonstationary="diffuse", variance_scale=3.0
    )
    assert ss.P0[0, 0] == DIFFUSE_FACTOR * 3.0
    with pytest.raises(ModelError, match="not stationary"):
        arima_state_space([1.05], [], 0, 0.0, 2.0, 1.0)


# ---- the causal fit: AR per part on the end-of-window values the causal forecast reads ----------
def end_of_window_loop(y, window, wavelet="db3", level=4, mode="symmetric"):
    """Plain loop: decompose each window y[t-W+1 : t+1] with pywt, keep each part's last value."""
    out = []
    for t in range(window - 1, y.size):
        w = y[t - window + 1 : t + 1]
        coeffs = pywt.wavedec(w, wavelet, mode=mode, level=level)
        row = []
        for k in range(level + 1):
            idx = level - k if k < level else 0
            alone = [c if i == idx else np.zeros_like(c) for i, c in enumerate(coeffs)]
            row.append(pywt.waverec(alone, wavelet, mode=mode)[:window][-1])
        out.append(row)
    return np.array(out).T


def test_end_of_window_parts_equal_a_loop_over_windows_and_add_up():
    y = drift(700, seed=11)
    m = WaveletARDrift(window=128, level=3)
    e = m.end_of_window_parts(y)
    ref = end_of_window_loop(y, 128, level=3)
    assert e.shape == ref.shape == (4, 700 - 127)
    assert_allclose(e, ref, rtol=1e-9, atol=1e-15)
    assert_allclose(e.sum(axis=0), y[127:], rtol=1e-10)


@pytest.mark.parametrize("ar_order", [3, "auto"])
def test_causal_ar_is_fitted_on_end_of_window_parts(ar_order):
    y = drift(1500, seed=12)
    m = WaveletARDrift(window=128, level=3, ar_order=ar_order, max_ar=5).fit(y, fs=1.0)
    ref = end_of_window_loop(y, 128, level=3)
    for k, part in enumerate(ref):
        fit = ar_ols(part, m.orders_[k])
        assert_allclose(m.ar_[k], fit.params, rtol=1e-7)
        assert_allclose(m.means_[k], fit.mean, rtol=1e-9)
    # the forecast from an origin runs each AR from the end-of-window values up to it
    full = drift(2500, seed=12)
    full[:1500] = y
    o = 2000
    ref_o = end_of_window_loop(full[: o + 1], 128, level=3)
    total = np.zeros(6)
    for k in range(4):
        p = m.orders_[k]
        hist = list(ref_o[k, ref_o.shape[1] - max(p, 1) :] - m.means_[k])
        for _ in range(6):
            hist.append(np.dot(m.ar_[k], hist[::-1][:p]) if p else 0.0)
        total += np.array(hist[-6:]) + m.means_[k]
    assert_allclose(m.forecast(6, history=full, origin=o), total, rtol=1e-9)


def test_causal_model_file_from_the_interior_fit_is_refused():
    y = drift(3000, seed=13)
    d = WaveletARDrift().fit(y, fs=1.0).to_dict()
    del d["fitted"]["causal_fit"]
    with pytest.raises(InputError, match="refit"):
        model_from_dict(d)
