"""Model API habits: fit(y, fs=...) or a Series, get_params / set_params with scikit-learn
semantics (the clone contract: a model rebuilt from get_params() has the same params)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

import driftkf
from driftkf import InputError

MODELS = [
    lambda: driftkf.ARIMADrift(order=(1, 0, 0)),
    lambda: driftkf.WaveletARDrift(level=2, window=64),
    lambda: driftkf.NoiseSum("wn+gm"),
]


def _series():
    rng = np.random.default_rng(5)
    x = np.zeros(2000)
    for i in range(1, x.size):
        x[i] = 0.98 * x[i - 1] + 1e-4 * rng.standard_normal()
    return x + 3e-4 * rng.standard_normal(x.size)


@pytest.mark.parametrize("make", MODELS)
def test_fs_positional_keyword_or_from_a_series(make):
    y = _series()
    a = make().fit(y, 50.0)
    b = make().fit(y, fs=50.0)
    c = make().fit(driftkf.Series(y, 50.0))
    for m in (b, c):
        assert m.dt_ == a.dt_
        assert_allclose(m.forecast(5), a.forecast(5), rtol=0, atol=0)
    with pytest.raises(InputError, match="sample rate"):
        make().fit(y)
    with pytest.raises(InputError, match="disagrees"):
        make().fit(driftkf.Series(y, 50.0), fs=25.0)


@pytest.mark.parametrize("make", MODELS)
def test_set_params_round_trips_get_params(make):
    m = make()
    params = m.get_params()
    assert m.set_params(**params) is m
    assert m.get_params() == params
    name = "average"
    assert m.set_params(**{name: 2}).get_params()[name] == 2
    with pytest.raises(InputError, match="invalid parameter"):
        m.set_params(no_such_parameter=1)
    assert type(m)(**m.get_params()).get_params() == m.get_params()


@pytest.mark.parametrize("order", [(2, 1, 0), (1, 0, 1), (1, 1, 1)])
def test_arima_forecast_std_equals_statsmodels_se_mean(order):
    """forecast(steps, return_std=True) against statsmodels' SARIMAX with the same
    parameters (fixed, not refitted): get_forecast(k).se_mean at leads 1..k."""
    sm = pytest.importorskip("statsmodels.tsa.statespace.sarimax")
    rng = np.random.default_rng(11)
    e = 1e-4 * rng.standard_normal(3000)
    w = np.zeros(e.size)
    for t in range(1, e.size):
        w[t] = 0.6 * w[t - 1] + e[t] + 0.3 * e[t - 1]
    y = np.cumsum(w) if order[1] else w
    m = driftkf.ARIMADrift(order=order).fit(y, fs=1.0)
    mean, std = m.forecast(20, return_std=True)
    assert_allclose(mean, m.forecast(20), rtol=0, atol=0)
    # SARIMAX's approximate-diffuse prior (variance 1e6) leaves a state variance of ~1e-12
    # after filtering, which is not small against (1e-4 rad/s)^2: compare in units of
    # 1e-4 rad/s, where it is (the forecast std scales with the series).
    scale = 1e4
    ref = sm.SARIMAX(y * scale, order=order, trend="n")
    params = np.r_[m.ar_, m.ma_, m.sigma2_ * scale**2]
    se = ref.filter(params).get_forecast(20).se_mean / scale
    assert_allclose(std, se, rtol=1e-6)
    # the pure-AR psi weights by their own recursion (a test-local reference)
    if order == (2, 1, 0):
        phi = np.r_[m.ar_, 0.0] + np.r_[1.0, -m.ar_]  # (1 - a1 B - a2 B^2)(1 - B), negated
        psi = [1.0]
        for j in range(1, 20):
            psi.append(sum(phi[i - 1] * psi[j - i] for i in range(1, min(j, 3) + 1)))
        assert_allclose(m.psi_weights(20), psi, rtol=1e-12)
