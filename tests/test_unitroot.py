"""One-pass ADF and KPSS against statsmodels' adfuller and kpss."""

import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose
from statsmodels.tsa.stattools import adfuller, kpss

from driftkf.models._unitroot import adf_test, kpss_test


def series(kind, n, seed):
    rng = np.random.default_rng(seed)
    e = rng.normal(size=n)
    if kind == "random walk":
        return np.cumsum(e)
    if kind == "white":
        return e
    if kind == "walk + white":
        return 0.02 * np.cumsum(e) + rng.normal(size=n)
    ar = np.zeros(n)  # persistent AR(1): many KPSS lags, the FFT path
    for t in range(1, n):
        ar[t] = 0.995 * ar[t - 1] + e[t]
    return ar + 5.0


KINDS = ["random walk", "white", "walk + white", "ar 0.995"]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("lags", [0, 3, 12])
def test_adf_equals_statsmodels(kind, lags):
    x = series(kind, 4000, seed=lags)
    ref = adfuller(x, maxlag=lags, autolag=None, regression="c", result_object=True)
    stat, p = adf_test(x, lags)
    assert_allclose(stat, ref.statistic, rtol=1e-9)
    assert_allclose(p, ref.pvalue, rtol=1e-8, atol=1e-14)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("n", [500, 20000])
def test_kpss_equals_statsmodels(kind, n):
    x = series(kind, n, seed=n)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = kpss(x, regression="c", nlags="auto", result_object=True)
    stat, p, lags = kpss_test(x)
    assert lags == ref.lags
    assert_allclose(stat, ref.statistic, rtol=1e-9)
    assert_allclose(p, ref.pvalue, rtol=1e-9)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("lags,model_df", [(10, 0), (20, 3)])
def test_ljung_box_equals_statsmodels(kind, lags, model_df):
    from statsmodels.stats.diagnostic import acorr_ljungbox

    from driftkf.models._unitroot import ljung_box

    x = np.diff(series(kind, 3000, seed=lags))
    ref = acorr_ljungbox(x, lags=[lags], model_df=model_df)
    stat, p = ljung_box(x, lags, model_df)
    assert_allclose(stat, ref["lb_stat"].iloc[0], rtol=1e-9)
    assert_allclose(p, ref["lb_pvalue"].iloc[0], rtol=1e-7, atol=1e-300)
