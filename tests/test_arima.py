"""ARIMADrift: fitting, forecasts against statsmodels, the levels form, JSON, bad input."""

import json
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from statsmodels.tsa.arima_process import arma_generate_sample
from statsmodels.tsa.statespace.sarimax import SARIMAX

from driftkf import ARIMADrift, InputError, ModelError, NotFittedError, load_model, model_from_dict
from driftkf.models import differences_from_levels, levels_from_differences
from driftkf.models._paper import PAPER_AR16, PAPER_INTERCEPT

SCALE = 1e-4  # rad/s: the size of a MEMS gyro drift at 1 s


def simulate(ar, ma, d, n, seed, mean=0.0):
    rng = np.random.default_rng(seed)
    w = arma_generate_sample(
        np.r_[1.0, -np.asarray(ar, float)],
        np.r_[1.0, np.asarray(ma, float)],
        n + d,
        distrvs=rng.standard_normal,
    )
    y = w + mean
    for _ in range(d):
        y = np.cumsum(y)
    return SCALE * y[d:] if d else SCALE * y


# ---- the paper's eq. (4) ---------------------------------------------------------------------


def test_paper_levels_round_trip_to_1e12():
    ar, mean, defects = differences_from_levels(PAPER_AR16, PAPER_INTERCEPT, d=1)
    assert ar.size == 15
    back = levels_from_differences(ar, mean, 1, defects=defects)
    assert_allclose(back.coefs, PAPER_AR16, rtol=0, atol=1e-12)
    assert_allclose(back.intercept, PAPER_INTERCEPT, rtol=1e-12)
    # the printed coefficients sum to 1.000004: the defect is exactly that rounding
    assert_allclose(defects[0], 1.0 - PAPER_AR16.sum(), rtol=1e-10)
    # differences -> levels -> differences is exact too
    ar2, mean2, defects2 = differences_from_levels(back.coefs, back.intercept, d=1)
    assert_allclose(ar2, ar, rtol=0, atol=1e-12)
    assert_allclose(mean2, mean, rtol=1e-12)


def test_paper_unit_root_found():
    lev = levels_from_differences(*differences_from_levels(PAPER_AR16, PAPER_INTERCEPT)[:2], 1)
    root = lev.unit_root()
    # the exact-unit-root version has its root at 1; the printed one within rounding of it
    assert abs(root - 1.0) < 1e-10
    printed_roots = np.roots(np.r_[-PAPER_AR16[::-1], 1.0])
    assert np.min(np.abs(printed_roots - 1.0)) < 1e-4
    # the other 15 roots (the AR(15) on the differences) are stationary
    others = np.delete(printed_roots, np.argmin(np.abs(printed_roots - 1.0)))
    assert np.all(np.abs(others) > 1.0)


def test_no_unit_root_is_refused():
    with pytest.raises(ModelError, match="no unit root"):
        differences_from_levels([0.5, 0.2], 0.0)


@pytest.mark.parametrize("d", [1, 2])
def test_levels_of_fitted_model_reproduce_its_forecast(d):
    y = simulate([0.5, -0.2], [], d, 3000, seed=d, mean=0.01)
    m = ARIMADrift(order=(2, d, 0)).fit(y, fs=1.0)
    lev = m.levels_ar()
    assert lev.coefs.size == 2 + d
    assert_allclose(lev.coefs.sum(), 1.0, atol=1e-12)  # d unit roots: A(1) = 0
    # iterate the levels recursion of eq. (4) on the tail of the fit data
    hist = list(m.y_tail_[-(2 + d) :])
    out = []
    for _ in range(8):
        nxt = lev.intercept + np.dot(lev.coefs, hist[::-1][: lev.coefs.size])
        hist.append(nxt)
        out.append(nxt)
    assert_allclose(out, m.forecast(8), rtol=1e-10, atol=1e-14)


# ---- parameters recovered (acceptance) ---------------------------------------------------------


@pytest.mark.parametrize(
    "ar,ma,d,seed",
    [
        ([0.6], [], 0, 11),
        ([0.5, -0.3, 0.2], [], 1, 12),
        ([0.4, 0.3], [], 1, 13),
        ([0.7], [0.4], 1, 14),
        ([0.5, 0.2], [-0.3], 1, 15),
    ],
)
def test_simulated_parameters_recovered_within_3_se(ar, ma, d, seed):
    y = simulate(ar, ma, d, 6000, seed)
    m = ARIMADrift(order=(len(ar), d, len(ma))).fit(y, fs=1.0)
    est = np.r_[m.ar_, m.ma_]
    true = np.r_[ar, ma]
    assert np.all(np.abs(est - true) < 3 * m.bse_), (est, true, m.bse_)
    assert_allclose(m.sigma2_, SCALE**2, rtol=0.06)
    assert m.adequacy_["stationary"] and m.adequacy_["invertible"]


def test_auto_order_finds_d1_and_true_ar_order_with_bic():
    y = simulate([0.5, -0.3, 0.2], [], 1, 8000, seed=21)
    m = ARIMADrift(order="auto", criterion="bic", max_ar=10).fit(y, fs=1.0)
    assert m.order_ == (3, 1, 0)
    assert [t["d"] for t in m.d_tests_] == [0, 1] and m.d_tests_[1]["stationary"]


def test_auto_order_keeps_d0_for_stationary_series():
    y = simulate([0.6], [], 0, 5000, seed=22)
    m = ARIMADrift(criterion="bic").fit(y, fs=1.0)
    assert m.order_[1] == 0 and m.order_[0] == 1


@pytest.mark.parametrize("method", ["ols", "yule-walker", "burg"])
def test_estimators_agree_on_long_series(method):
    y = simulate([0.5, -0.3], [], 1, 20000, seed=23)
    m = ARIMADrift(order=(2, 1, 0), method=method).fit(y, fs=1.0)
    assert_allclose(m.ar_, [0.5, -0.3], atol=4 * m.bse_.max())


# ---- forecasts ----------------------------------------------------------------------------------


@pytest.mark.parametrize("order", [(3, 0, 0), (2, 1, 0), (2, 1, 1), (1, 2, 0)])
def test_forecast_equals_statsmodels_with_same_parameters(order):
    p, d, q = order
    y = simulate([0.5, -0.2, 0.1][:p], [0.4][:q], d, 4000, seed=31, mean=0.02)
    m = ARIMADrift(order=order).fit(y, fs=1.0)
    w = np.diff(y, n=d) - m.mean_ if d else y - m.mean_
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # statsmodels' filter loses accuracy at the 1e-4 scale of a drift: run it at unit scale
        ref = SARIMAX(w / SCALE, order=(p, 0, q), trend="n").smooth(
            np.r_[m.ar_, m.ma_, m.sigma2_ / SCALE**2]
        )
    z = ref.forecast(12) * SCALE + m.mean_
    for j in range(d - 1, -1, -1):  # undo the differencing
        z = np.diff(y, n=j)[-1] + np.cumsum(z)
    assert_allclose(m.forecast(12), z, rtol=1e-9, atol=1e-12 * SCALE)


@pytest.mark.parametrize("order", ["auto", (2, 1, 1), (3, 0, 0), (1, 2, 0)])
def test_state_space_forecast_equals_model_forecast(order):
    y = simulate([0.5, -0.2, 0.1], [], 1, 3000, seed=32, mean=0.05)
    m = ARIMADrift(order=order, max_ar=8).fit(y, fs=10.0)
    ss = m.state_space()
    assert ss.dt == pytest.approx(0.1)
    assert_allclose(ss.forecast(20), m.forecast(20), rtol=1e-11, atol=1e-14 * SCALE)
    # the state reads out the last fit value
    assert_allclose(ss.H @ ss.x0, y[-1], rtol=1e-12)


def test_forecast_from_history_reads_nothing_after_it():
    y = simulate([0.5, -0.2], [0.3], 1, 3000, seed=33)
    m = ARIMADrift(order=(2, 1, 1)).fit(y[:2000], fs=1.0)
    assert_allclose(m.forecast(5, history=y[:2000]), m.forecast(5), rtol=1e-12)
    origin = 2500
    f = m.forecast(10, history=y[: origin + 1])
    changed = y.copy()
    changed[origin + 1 :] += 1.0
    assert_allclose(m.forecast_origins(changed, [origin], 10)[0], f, rtol=0, atol=0)
    assert_allclose(m.forecast_origins(y, [origin, 2700], 10)[0], f, rtol=1e-12)


def test_json_round_trip(tmp_path):
    y = simulate([0.5, -0.2], [0.3], 1, 3000, seed=34, mean=0.01)
    for order in ["auto", (2, 1, 1)]:
        m = ARIMADrift(order=order, max_ar=6, average=2).fit(y, fs=100.0)
        path = tmp_path / f"m{len(str(order))}.json"
        m.save(path)
        back = load_model(path)
        assert back.get_params() == m.get_params()
        assert back.order_ == m.order_ and back.dt_ == pytest.approx(0.02)
        assert_allclose(back.forecast(7), m.forecast(7), rtol=0)
        assert_allclose(back.state_space().F, m.state_space().F, rtol=0)
        assert back.summary() == m.summary()
        assert json.loads(json.dumps(back.to_dict())) == m.to_dict()


def _strict_json(text):
    """json.loads that refuses the non-standard NaN / Infinity literals."""

    def refuse(name):
        raise ValueError(f"not strict JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def test_model_file_is_strict_json_with_infinity_as_null(tmp_path):
    """An ARIMA without MA part has no MA root: its minimum root modulus is infinite, stored
    as null (issue 14: the model writer agreed with summary.json's strict JSON), and read back
    as infinity; an older file with the string "inf" still loads."""
    y = simulate([0.5], [], 1, 2000, seed=35)
    m = ARIMADrift(order=(1, 1, 0)).fit(y, fs=1.0)
    assert m.adequacy_["min_ma_root_modulus"] == float("inf")
    path = tmp_path / "m.json"
    m.save(path)
    doc = _strict_json(path.read_text())
    assert doc["fitted"]["adequacy"]["min_ma_root_modulus"] is None
    assert load_model(path).adequacy_["min_ma_root_modulus"] == float("inf")
    doc["fitted"]["adequacy"]["min_ma_root_modulus"] = "inf"
    old = model_from_dict(doc)
    assert old.adequacy_["min_ma_root_modulus"] == float("inf")
    assert_allclose(old.forecast(5), m.forecast(5), rtol=0)


def test_summary_states_units_and_adequacy():
    y = simulate([0.5], [], 1, 2000, seed=35)
    s = ARIMADrift(order=(1, 1, 0)).fit(y, fs=1.0).summary()
    for text in ("(rad/s)^2", "rad/s", "Ljung-Box", "Jarque-Bera", "stationary", "eq. 4"):
        assert text in s


# ---- bad input --------------------------------------------------------------------------------


def test_bad_input_raises_documented_errors():
    rng = np.random.default_rng(0)
    with pytest.raises(InputError, match="at least"):
        ARIMADrift().fit([], fs=1.0)
    with pytest.raises(ModelError, match="needs at least"):
        ARIMADrift(order=(10, 1, 0)).fit(rng.normal(size=15), fs=1.0)
    with pytest.raises(InputError, match="NaN/inf"):
        ARIMADrift().fit(np.r_[rng.normal(size=100), np.inf], fs=1.0)
    with pytest.raises(InputError, match="constant"):
        ARIMADrift().fit(np.full(100, 0.01), fs=1.0)
    with pytest.raises(ModelError, match="constant"):
        ARIMADrift(order=(1, 1, 0)).fit(np.arange(100.0), fs=1.0)
    with pytest.raises(ModelError, match="order"):
        ARIMADrift(order=(1, "x", 0)).fit(rng.normal(size=100), fs=1.0)
    with pytest.raises(ModelError, match="AR method"):
        ARIMADrift(method="magic").fit(rng.normal(size=100), fs=1.0)
    with pytest.raises(InputError, match="fs"):
        ARIMADrift().fit(rng.normal(size=100), fs=0)
    with pytest.raises(NotFittedError):
        ARIMADrift().forecast(3)
    m = ARIMADrift(order=(2, 1, 0)).fit(rng.normal(size=200), fs=1.0)
    with pytest.raises(ModelError, match="steps"):
        m.forecast(0)
    with pytest.raises(InputError, match="NaN"):
        m.forecast(3, history=[1.0, np.nan, 2.0, 3.0])
    with pytest.raises(ModelError, match="history"):
        m.forecast(3, history=[1.0, 2.0])
    with pytest.raises(InputError, match="kind"):
        model_from_dict({"format": "driftkf-model", "version": 1, "kind": "nope"})


# ---- property: the two forms convert both ways for any stationary AR ----------------------------


@settings(max_examples=60, deadline=None)
@given(
    roots=st.lists(st.floats(1.2, 5.0), min_size=1, max_size=6),
    signs=st.lists(st.booleans(), min_size=6, max_size=6),
    mean=st.floats(-1e-3, 1e-3),
    d=st.integers(1, 2),
)
def test_levels_differences_round_trip_property(roots, signs, mean, d):
    # a stationary phi(B) from real roots outside the unit circle
    poly = np.array([1.0])
    for z, s in zip(roots, signs, strict=False):  # six signs drawn, one per root used
        poly = np.convolve(poly, [1.0, -1.0 / (z if s else -z)])
    ar = -poly[1:]
    lev = levels_from_differences(ar, mean, d)
    assert_allclose(lev.coefs.sum(), 1.0, atol=1e-12)
    ar2, mean2, defects = differences_from_levels(lev.coefs, lev.intercept, d)
    assert_allclose(ar2, ar, rtol=0, atol=1e-12)
    assert_allclose(mean2, mean, rtol=1e-9, atol=1e-15)
    assert_allclose(defects, 0.0, atol=1e-12)
