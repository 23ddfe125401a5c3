"""Pure-AR estimators against statsmodels, and one-pass order selection."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from statsmodels.regression.linear_model import burg, yule_walker
from statsmodels.tsa.ar_model import AutoReg
from statsmodels.tsa.arima_process import arma_generate_sample

from driftkf import ModelError
from driftkf.models import ar_burg, ar_ols, ar_yule_walker, fit_ar, select_ar_order

AR_CASES = {
    "ar1": [0.7],
    "ar3": [0.5, -0.2, 0.1],
    "ar5": [0.3, 0.2, -0.1, 0.15, -0.05],
}


def sample(ar, n=3000, seed=0, offset=2.5):
    rng = np.random.default_rng(seed)
    x = arma_generate_sample(np.r_[1.0, -np.asarray(ar)], [1.0], n, distrvs=rng.standard_normal)
    return x + offset


@pytest.mark.parametrize("name", sorted(AR_CASES))
def test_ols_equals_autoreg(name):
    ar = AR_CASES[name]
    x = sample(ar)
    res = ar_ols(x, len(ar))
    ref = AutoReg(x - x.mean(), lags=len(ar), trend="n").fit()
    assert_allclose(res.params, ref.params, rtol=1e-10, atol=1e-12)
    assert_allclose(res.sigma2, ref.sigma2, rtol=1e-10)
    assert_allclose(res.bse, ref.bse, rtol=1e-8)
    assert_allclose([res.aic, res.bic, res.llf], [ref.aic, ref.bic, ref.llf], rtol=1e-10)
    assert res.nobs == ref.nobs and res.mean == pytest.approx(x.mean(), rel=1e-15)


@pytest.mark.parametrize("name", sorted(AR_CASES))
def test_yule_walker_equals_statsmodels(name):
    ar = AR_CASES[name]
    x = sample(ar, seed=1)
    res = ar_yule_walker(x, len(ar))
    rho, sigma = yule_walker(x, order=len(ar), method="mle", result_object=False)
    assert_allclose(res.params, rho, rtol=1e-10, atol=1e-12)
    assert_allclose(res.sigma2, sigma**2, rtol=1e-10)


@pytest.mark.parametrize("name", sorted(AR_CASES))
def test_burg_equals_statsmodels(name):
    ar = AR_CASES[name]
    x = sample(ar, seed=2)
    res = ar_burg(x, len(ar))
    rho, sigma2 = burg(x, order=len(ar))
    assert_allclose(res.params, rho, rtol=1e-10, atol=1e-12)
    assert_allclose(res.sigma2, sigma2, rtol=1e-10)


@pytest.mark.parametrize("method", ["ols", "yule-walker", "burg"])
def test_estimates_within_standard_errors(method):
    true = np.array(AR_CASES["ar3"])
    x = sample(true, n=20000, seed=3)
    res = fit_ar(x, 3, method=method)
    assert np.all(np.abs(res.params - true) < 3 * res.bse), (res.params, res.bse)
    assert_allclose(res.sigma2, 1.0, rtol=0.05)
    assert res.is_stationary


def test_ols_order_selection_equals_refits_on_common_sample():
    x = sample(AR_CASES["ar3"], seed=4)
    max_order = 8
    order, table = select_ar_order(x, max_order, criterion="aic", method="ols")
    xc = x - x.mean()
    refs = []
    for p in range(max_order + 1):
        # statsmodels' ar_select_order convention: all orders on x[max_order:]
        fit = AutoReg(xc[max_order - p :], lags=p, trend="n").fit()
        refs.append(fit.aic)
    assert_allclose(table, refs, rtol=1e-9)
    assert order == int(np.argmin(refs))


@pytest.mark.parametrize("method", ["yule-walker", "burg"])
@pytest.mark.parametrize("criterion", ["aic", "bic"])
def test_one_pass_selection_equals_per_order_fits(method, criterion):
    x = sample(AR_CASES["ar5"], seed=5)
    order, table = select_ar_order(x, 10, criterion=criterion, method=method)
    per_order = [getattr(fit_ar(x, p, method=method), criterion) for p in range(11)]
    assert_allclose(table, per_order, rtol=1e-9)
    assert order == int(np.argmin(per_order))


def test_selection_finds_true_order_with_bic():
    x = sample(AR_CASES["ar3"], n=20000, seed=6)
    assert select_ar_order(x, 12, criterion="bic")[0] == 3


def test_bad_inputs_raise_model_error():
    with pytest.raises(ModelError, match="too short"):
        ar_ols(np.arange(5.0), 3)
    with pytest.raises(ModelError, match="finite"):
        ar_burg(np.r_[np.ones(20), np.nan], 2)
    with pytest.raises(ModelError, match="unknown AR method"):
        fit_ar(np.random.default_rng(0).normal(size=50), 2, method="magic")
    with pytest.raises(ModelError, match="criterion"):
        select_ar_order(np.random.default_rng(0).normal(size=50), 2, criterion="hqic")
