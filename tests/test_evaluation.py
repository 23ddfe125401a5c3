"""evaluate(): time split, rolling origins, baselines, protocols; checked against plain loops."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from statsmodels.tsa.arima_process import arma_generate_sample

from driftkf import (ARIMADrift, InputError, ModelError, Series, WaveletARDrift, evaluate,
                     load_series)


def drift(n=6000, seed=0):
    rng = np.random.default_rng(seed)
    return 1e-3 + np.cumsum(rng.normal(0, 2e-6, n)) + rng.normal(0, 5e-5, n)


def rmse(f, truth):
    return float(np.sqrt(np.mean((np.asarray(f) - np.asarray(truth)) ** 2)))


@pytest.fixture(scope="module")
def ev_and_y():
    y = drift()
    ev = evaluate(y, [ARIMADrift(order=(2, 1, 0)), WaveletARDrift()], horizon=7, fs=1.0,
                  fit_fraction=0.6, n_origins=50, protocols=["causal", "whole-record"])
    return ev, y


def test_rows_for_every_model_protocol_and_both_baselines(ev_and_y):
    ev, _ = ev_and_y
    rows = {(r["method"], r["protocol"]) for r in ev.results}
    assert rows == {("arima", "causal"), ("arima", "whole-record"), ("wavelet-ar", "causal"),
                    ("wavelet-ar", "whole-record"), ("persistence", "causal"), ("mean", "causal")}
    for r in ev.results:
        assert set(r) >= {"method", "protocol", "horizon", "rmse", "origins"}
        assert r["horizon"] == 7 and r["origins"] == ev.origins.size == 50
    table = ev.table()
    for method, protocol in rows:
        assert any(method in line and protocol in line for line in table.splitlines())


def test_origins_are_after_the_fit_part(ev_and_y):
    ev, y = ev_and_y
    assert ev.n_fit == 3600
    assert ev.origins[0] == ev.n_fit - 1 and ev.origins[-1] == y.size - 1 - 7
    assert np.all(np.diff(ev.origins) > 0)


def test_baselines_equal_a_plain_loop(ev_and_y):
    ev, y = ev_and_y
    truth = [y[o + 1:o + 8] for o in ev.origins]
    pers = [np.full(7, y[o]) for o in ev.origins]
    mean = [np.full(7, y[: o + 1].mean()) for o in ev.origins]
    got = {r["method"]: r["rmse"] for r in ev.results if r["protocol"] == "causal"}
    assert_allclose(got["persistence"], rmse(pers, truth), rtol=1e-12)
    assert_allclose(got["mean"], rmse(mean, truth), rtol=1e-10)


def test_model_rows_equal_a_plain_loop_over_origins(ev_and_y):
    ev, y = ev_and_y
    truth = [y[o + 1:o + 8] for o in ev.origins]
    got = {(r["method"], r["protocol"]): r["rmse"] for r in ev.results}
    arima = ARIMADrift(order=(2, 1, 0)).fit(y[:3600], fs=1.0)
    f = [arima.forecast(7, history=y[: o + 1]) for o in ev.origins]
    assert_allclose(got[("arima", "causal")], rmse(f, truth), rtol=1e-10)
    arima_all = ARIMADrift(order=(2, 1, 0)).fit(y, fs=1.0)
    f = [arima_all.forecast(7, history=y[: o + 1]) for o in ev.origins]
    assert_allclose(got[("arima", "whole-record")], rmse(f, truth), rtol=1e-10)
    causal = WaveletARDrift(protocol="causal").fit(y[:3600], fs=1.0)
    f = [causal.forecast(7, history=y[: o + 1]) for o in ev.origins]
    assert_allclose(got[("wavelet-ar", "causal")], rmse(f, truth), rtol=1e-10)
    whole = WaveletARDrift(protocol="whole-record").fit(y, fs=1.0)
    f = [whole.forecast(7, history=y, origin=o) for o in ev.origins]
    assert_allclose(got[("wavelet-ar", "whole-record")], rmse(f, truth), rtol=1e-10)


def test_rmse_by_step_matches_ar1_theory():
    # AR(1): the k-step forecast error variance is sigma2 (1 + phi^2 + ... + phi^(2(k-1)))
    phi, n = 0.9, 100_000
    rng = np.random.default_rng(7)
    y = 1e-4 * arma_generate_sample([1, -phi], [1], n, distrvs=rng.standard_normal)
    ev = evaluate(y, ARIMADrift(order=(1, 0, 0)), horizon=5, fs=1.0, n_origins=5000)
    by_step = next(r for r in ev.results if r["method"] == "arima")["rmse_by_step"]
    theory = 1e-4 * np.sqrt(np.cumsum(phi ** (2 * np.arange(5))))
    assert_allclose(by_step, theory, rtol=0.04)


def test_default_protocol_is_each_models_own():
    y = drift(3000)
    ev = evaluate(Series(y, 2.0), [WaveletARDrift(protocol="whole-record"), ARIMADrift()],
                  horizon=3, n_origins=10)
    rows = {(r["method"], r["protocol"]) for r in ev.results}
    assert ("wavelet-ar", "whole-record") in rows and ("arima", "causal") in rows
    assert ev.dt == 0.5


def test_bad_arguments():
    y = drift(3000)
    with pytest.raises(InputError, match="fs"):
        evaluate(y, ARIMADrift())
    with pytest.raises(ModelError, match="horizon"):
        evaluate(y, ARIMADrift(), horizon=0, fs=1.0)
    with pytest.raises(ModelError, match="fit_fraction"):
        evaluate(y, ARIMADrift(), fs=1.0, fit_fraction=1.2)
    with pytest.raises(ModelError, match="protocol"):
        evaluate(y, ARIMADrift(), fs=1.0, protocols=["future"])
    with pytest.raises(ModelError, match="average"):
        evaluate(y, ARIMADrift(average=10), fs=1.0)
    with pytest.raises(ModelError, match="no forecast origin"):
        evaluate(y[:20], ARIMADrift(order=(1, 0, 0)), fs=1.0, horizon=15)
    with pytest.raises(InputError, match="NaN"):
        evaluate(np.r_[y, np.nan], ARIMADrift(), fs=1.0)


@pytest.mark.real_data
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_adis16405_table_holds_both_models_both_protocols_and_baselines(real_data, axis):
    s = load_series(real_data / "static" / "adis16405_run1.npz", key="gyro", column=axis,
                    average=100)
    assert s.fs == 1.0
    ev = evaluate(s, [ARIMADrift(), WaveletARDrift()], horizon=10,
                  protocols=["causal", "whole-record"])
    rows = {(r["method"], r["protocol"]) for r in ev.results}
    assert rows == {("arima", "causal"), ("arima", "whole-record"), ("wavelet-ar", "causal"),
                    ("wavelet-ar", "whole-record"), ("persistence", "causal"), ("mean", "causal")}
    assert all(np.isfinite(r["rmse"]) and r["rmse"] > 0 for r in ev.results)
