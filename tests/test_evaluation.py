"""evaluate(): time split, rolling origins, baselines, protocols; checked against plain loops."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from statsmodels.tsa.arima_process import arma_generate_sample

from driftkf import (
    ARIMADrift,
    InputError,
    ModelError,
    Series,
    WaveletARDrift,
    evaluate,
    load_series,
)


def drift(n=6000, seed=0):
    rng = np.random.default_rng(seed)
    return 1e-3 + np.cumsum(rng.normal(0, 2e-6, n)) + rng.normal(0, 5e-5, n)


def rmse(f, truth):
    return float(np.sqrt(np.mean((np.asarray(f) - np.asarray(truth)) ** 2)))


@pytest.fixture(scope="module")
def ev_and_y():
    y = drift()
    ev = evaluate(
        y,
        [ARIMADrift(order=(2, 1, 0)), WaveletARDrift()],
        horizon=7,
        fs=1.0,
        fit_fraction=0.6,
        n_origins=50,
        protocols=["causal", "whole-record"],
    )
    return ev, y


def test_rows_for_every_model_protocol_and_every_baseline(ev_and_y):
    ev, _ = ev_and_y
    rows = {(r["method"], r["protocol"]) for r in ev.results}
    assert rows == {
        ("arima", "causal"),
        ("arima", "whole-record"),
        ("wavelet-ar", "causal"),
        ("wavelet-ar", "whole-record"),
        ("persistence", "causal"),
        ("mean", "causal"),
        ("trailing-mean", "causal"),
        ("offset", "causal"),
        ("ar1", "causal"),
    }
    for r in ev.results:
        assert set(r) >= {"method", "protocol", "horizon", "rmse", "origins"}
        assert r["horizon"] == 7 and r["origins"] == ev.origins.size == 50
    table = ev.table()
    for method, protocol in rows:
        assert any(method in line and protocol in line for line in table.splitlines())
    # the leaky protocol says so wherever it is read
    for r in ev.results:
        assert r["sees_test_data"] == (r["protocol"] == "whole-record")
        assert r["label"] == (
            "whole-record (sees the test data)" if r["sees_test_data"] else "causal"
        )
    leaky = [line for line in table.splitlines() if "whole-record" in line and "e-0" in line]
    assert len(leaky) == 2 and all("whole-record (sees the test data)" in ln for ln in leaky)


def test_origins_are_after_the_fit_part(ev_and_y):
    ev, y = ev_and_y
    assert ev.n_fit == 3600
    assert ev.origins[0] == ev.n_fit - 1 and ev.origins[-1] == y.size - 1 - 7
    assert np.all(np.diff(ev.origins) > 0)


def test_baselines_equal_a_plain_loop(ev_and_y):
    ev, y = ev_and_y
    truth = [y[o + 1 : o + 8] for o in ev.origins]
    pers = [np.full(7, y[o]) for o in ev.origins]
    mean = [np.full(7, y[: o + 1].mean()) for o in ev.origins]
    got = {r["method"]: r["rmse"] for r in ev.results if r["protocol"] == "causal"}
    assert_allclose(got["persistence"], rmse(pers, truth), rtol=1e-12)
    assert_allclose(got["mean"], rmse(mean, truth), rtol=1e-10)
    fit = y[: ev.n_fit]
    w = ev.baselines["trailing-mean"]["window"]
    trailing = [np.full(7, y[o - w + 1 : o + 1].mean()) for o in ev.origins]
    assert_allclose(got["trailing-mean"], rmse(trailing, truth), rtol=1e-9)
    assert_allclose(got["offset"], rmse([np.full(7, fit.mean())] * len(truth), truth), rtol=1e-10)
    # AR(1) around the fit mean, by statsmodels' OLS AutoReg on the demeaned fit part
    from statsmodels.tsa.ar_model import AutoReg

    phi = AutoReg(fit - fit.mean(), lags=1, trend="n").fit().params[0]
    ar1 = [fit.mean() + phi ** np.arange(1, 8) * (y[o] - fit.mean()) for o in ev.origins]
    assert_allclose(got["ar1"], rmse(ar1, truth), rtol=1e-8)


def test_trailing_window_is_chosen_on_the_fit_part_only():
    y = drift(4000, seed=3)
    ev = evaluate(y, ARIMADrift(order=(1, 1, 0)), horizon=5, fs=1.0, n_origins=30)
    # a window chosen by a plain loop over the fit part's origins
    fit = y[: ev.n_fit]
    windows = np.unique(np.geomspace(2, (fit.size - 5) // 4, 20).round().astype(int))
    origins = np.arange(windows[-1] - 1, fit.size - 5)
    score = [
        np.mean([(fit[o - w + 1 : o + 1].mean() - fit[o + 1 : o + 6]) ** 2 for o in origins])
        for w in windows
    ]
    assert ev.baselines["trailing-mean"]["window"] == windows[int(np.argmin(score))]
    # anything after the fit part cannot change it
    y2 = y.copy()
    y2[ev.n_fit :] = np.random.default_rng(1).normal(0, 1e-3, y.size - ev.n_fit)
    ev2 = evaluate(y2, ARIMADrift(order=(1, 1, 0)), horizon=5, fs=1.0, n_origins=30)
    assert ev2.baselines["trailing-mean"] == ev.baselines["trailing-mean"]


def test_bootstrap_intervals_equal_a_plain_resampling_loop(ev_and_y):
    ev, y = ev_and_y
    m, b = ev.origins.size, ev.bootstrap["block_length"]
    rng = np.random.default_rng(ev.bootstrap["seed"])
    truth = np.array([y[o + 1 : o + 8] for o in ev.origins])
    mse = {k: np.mean((f - truth) ** 2, axis=1) for k, f in ev.forecasts.items()}
    best = (ev.best_baseline, "causal")
    boot = {k: [] for k in mse}
    n_blocks = -(-m // b)
    starts = rng.integers(0, m - b + 1, size=(ev.bootstrap["n_boot"], n_blocks))
    for row in starts:
        idx = np.concatenate([np.arange(s0, s0 + b) for s0 in row])[:m]
        for k in mse:
            boot[k].append(np.sqrt(mse[k][idx].mean()))
    for r in ev.results:
        k = (r["method"], r["protocol"])
        bk, bb = np.array(boot[k]), np.array(boot[best])
        assert_allclose([r["ci_low"], r["ci_high"]], np.quantile(bk, [0.025, 0.975]), rtol=1e-12)
        assert_allclose(
            [r["ratio_ci_low"], r["ratio_ci_high"]],
            np.quantile(bk / bb, [0.025, 0.975]),
            rtol=1e-12,
        )
        assert r["ci_low"] <= r["rmse"] <= r["ci_high"]
        assert_allclose(
            r["ratio_to_best_baseline"],
            r["rmse"] / next(q["rmse"] for q in ev.results if (q["method"], q["protocol"]) == best),
            rtol=1e-12,
        )
    # the best baseline is the smallest-RMSE baseline
    base = [r for r in ev.results if r["baseline"]]
    assert min(base, key=lambda r: r["rmse"])["method"] == ev.best_baseline


@pytest.mark.parametrize("seed", range(5))
def test_bootstrap_interval_covers_the_true_rmse_of_white_noise(seed):
    # offset forecast of white noise: its true k-step RMSE is sigma sqrt(1 + 1/n_fit)
    n = 4000
    y = 1e-3 + 1e-4 * np.random.default_rng(100 + seed).standard_normal(n)
    ev = evaluate(y, ARIMADrift(order=(0, 0, 0)), horizon=3, fs=1.0, n_origins=600)
    r = next(q for q in ev.results if q["method"] == "offset")
    assert r["ci_low"] < 1e-4 * np.sqrt(1 + 1 / 2000) < r["ci_high"]
    assert r["ci_high"] / r["ci_low"] < 1.3


def test_model_rows_equal_a_plain_loop_over_origins(ev_and_y):
    ev, y = ev_and_y
    truth = [y[o + 1 : o + 8] for o in ev.origins]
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
    ev = evaluate(
        Series(y, 2.0),
        [WaveletARDrift(protocol="whole-record"), ARIMADrift()],
        horizon=3,
        n_origins=10,
    )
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
    with pytest.raises(ModelError, match="n_boot"):
        evaluate(y, ARIMADrift(), fs=1.0, n_boot=0)
    with pytest.raises(ModelError, match="baseline"):
        evaluate(y, {"mean": ARIMADrift()}, fs=1.0)


@pytest.mark.real_data
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_adis16405_table_holds_both_models_both_protocols_and_baselines(real_data, axis):
    s = load_series(
        real_data / "static" / "adis16405_run1.npz", key="gyro", column=axis, average=100
    )
    assert s.fs == 1.0
    ev = evaluate(
        s, [ARIMADrift(), WaveletARDrift()], horizon=10, protocols=["causal", "whole-record"]
    )
    rows = {(r["method"], r["protocol"]) for r in ev.results}
    assert rows == {
        ("arima", "causal"),
        ("arima", "whole-record"),
        ("wavelet-ar", "causal"),
        ("wavelet-ar", "whole-record"),
        ("persistence", "causal"),
        ("mean", "causal"),
        ("trailing-mean", "causal"),
        ("offset", "causal"),
        ("ar1", "causal"),
    }
    assert all(np.isfinite(r["rmse"]) and r["rmse"] > 0 for r in ev.results)
