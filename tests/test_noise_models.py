"""Noise models: fits, forecasts equal to their state space, filterpy cross-check, JSON, steps."""

import json
import math

import numpy as np
import pytest
import scipy.signal
from numpy.testing import assert_allclose

from driftkf import (
    GaussMarkov,
    InputError,
    ModelError,
    NoiseSum,
    NotFittedError,
    QuantizationNoise,
    RandomWalk,
    RateRamp,
    WhiteNoise,
    model_from_dict,
)

FS = 100.0
DT = 1.0 / FS


def _gm(n, phi, sigma2, rng):
    return scipy.signal.lfilter([1.0], [1.0, -phi], rng.normal(0, math.sqrt(sigma2), n))


@pytest.fixture(scope="module")
def series():
    rng = np.random.default_rng(20)
    n = 40000
    return {
        "white": 0.01 + rng.normal(0, 2e-3, n),
        "rw": 0.01 + np.cumsum(rng.normal(0, 1e-5, n)),
        "gm": -0.02 + _gm(n, 0.995, 1e-8, rng),
        "ramp": 0.003 + 2e-4 * np.arange(n) * DT,
        "qn": 0.005 + np.diff(rng.normal(0, 1e-3, n + 1)),
        "sum": 0.01
        + rng.normal(0, 2e-3, n)
        + _gm(n, 0.999, 4e-9, rng)
        + np.cumsum(rng.normal(0, 2e-6, n)),
    }


def _fitted(series):
    return [
        WhiteNoise().fit(series["white"], FS),
        WhiteNoise(bias="none").fit(series["white"] - 0.01, FS),
        RandomWalk().fit(series["rw"], FS),
        GaussMarkov().fit(series["gm"], FS),
        GaussMarkov(average=10).fit(series["gm"], FS),
        RateRamp().fit(series["ramp"], FS),
        QuantizationNoise().fit(series["qn"], FS),
        NoiseSum("wn+rw+gm").fit(series["sum"], FS),
        NoiseSum("wn+gm", bias="fit").fit(series["sum"], FS),
    ]


# ---- parameter recovery (single terms: direct estimators, tolerance ~ 4 standard errors) -----
def test_single_term_fits_recover_parameters(series):
    n = series["white"].size
    w = WhiteNoise().fit(series["white"], FS)
    assert_allclose(w.sigma2_, 4e-6, rtol=4 * math.sqrt(2 / n))
    assert_allclose(w.mean_, 0.01, atol=4 * 2e-3 / math.sqrt(n))
    assert_allclose(
        w.parameters()["physical"]["N_rad_per_sqrt_s"],
        2e-3 * math.sqrt(DT),
        rtol=4 * math.sqrt(2 / n),
    )
    r = RandomWalk().fit(series["rw"], FS)
    assert_allclose(r.gamma2_, 1e-10, rtol=4 * math.sqrt(2 / n))
    g = GaussMarkov().fit(series["gm"], FS)
    # se(phi) = sqrt((1 - phi^2) / n); sigma2 as white noise
    assert_allclose(g.phi_, 0.995, atol=4 * math.sqrt((1 - 0.995**2) / n))
    assert_allclose(g.sigma2_, 1e-8, rtol=4 * math.sqrt(2 / n))
    assert_allclose(g.tau_, -DT / math.log(g.phi_), rtol=1e-14)
    q = QuantizationNoise().fit(series["qn"], FS)
    assert_allclose(q.q2_, 1e-6, rtol=0.05)
    ramp = RateRamp().fit(series["ramp"], FS)
    assert_allclose(ramp.slope_, 2e-4, rtol=1e-9)


def test_gauss_markov_physical_and_per_sample_agree():
    g = GaussMarkov.from_physical(tau=50.0, sigma_b=1e-4, dt=0.01)
    p = g.parameters()
    assert_allclose(p["per_sample"]["phi"], math.exp(-0.01 / 50.0), rtol=1e-15)
    assert_allclose(p["per_sample"]["sigma2"], 1e-8 * (1 - math.exp(-0.02 / 50.0)), rtol=1e-12)
    assert_allclose(p["physical"]["tau_s"], 50.0, rtol=1e-12)
    assert_allclose(p["physical"]["sigma_b_rad_s"], 1e-4, rtol=1e-12)
    assert_allclose(p["physical"]["q_rad_s_per_sqrt_s"], 1e-4 * math.sqrt(2 / 50.0), rtol=1e-12)


# ---- forecasts ------------------------------------------------------------------------------
def test_state_space_forecast_equals_model_forecast(series):
    for m in _fitted(series):
        ss = m.state_space()
        assert_allclose(ss.forecast(25), m.forecast(25), rtol=1e-12, atol=1e-15, err_msg=m.kind)
        assert ss.dt == m.dt_


def test_closed_form_forecasts(series):
    g = GaussMarkov().fit(series["gm"], FS)
    z = series["gm"][-1] - g.mean_
    assert_allclose(g.forecast(3), g.mean_ + z * g.phi_ ** np.arange(1, 4), rtol=1e-12)
    h = series["gm"][:1000]
    assert_allclose(
        g.forecast(2, history=h),
        g.mean_ + (h[-1] - g.mean_) * g.phi_ ** np.array([1, 2]),
        rtol=1e-12,
    )
    r = RandomWalk().fit(series["rw"], FS)
    assert_allclose(r.forecast(4), np.full(4, series["rw"][-1]), rtol=1e-15)
    ramp = RateRamp().fit(series["ramp"], FS)
    assert_allclose(ramp.forecast(2), series["ramp"][-1] + 2e-4 * DT * np.array([1, 2]), rtol=1e-9)
    w = WhiteNoise().fit(series["white"], FS)
    assert_allclose(w.forecast(3), np.full(3, w.mean_))


def test_sum_forecast_from_history_equals_filterpy(series):
    from filterpy.kalman import KalmanFilter

    m = NoiseSum("wn+gm+gm").fit(series["sum"], FS)
    ss = m.state_space()
    h = series["sum"][5000:5600]
    kf = KalmanFilter(dim_x=ss.n_states, dim_z=1)
    kf.F, kf.Q, kf.H, kf.R = ss.F, ss.Q, ss.H.reshape(1, -1), np.array([[ss.R]])
    # the model's prior for a new run: bias at the fitted mean, Gauss-Markov states at 0
    kf.x = np.r_[m.mean_, np.zeros(ss.n_states - 1)].reshape(-1, 1)
    kf.P = ss.P0.copy()
    kf.P[0, 0] = 0.0  # the forecast treats the fitted bias as known
    for k, v in enumerate(h):
        if k:
            kf.predict()
        kf.update(np.array([[v]]))
    expected = ss.forecast(5, kf.x.ravel())
    assert_allclose(m.forecast(5, history=h), expected, rtol=1e-9)


# ---- JSON ---------------------------------------------------------------------------------
def test_json_round_trip(series):
    for m in _fitted(series):
        back = model_from_dict(json.loads(json.dumps(m.to_dict())))
        assert type(back) is type(m) and back.get_params() == m.get_params()
        assert_allclose(back.forecast(7), m.forecast(7), rtol=1e-15, err_msg=m.kind)
        a, b = m.state_space(), back.state_space()
        for name in ("F", "Q", "H", "x0", "P0"):
            assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-15, err_msg=m.kind)
        assert b.R == a.R and b.names == a.names


def test_save_and_load(tmp_path, series):
    from driftkf import load_model

    m = NoiseSum("wn+gm").fit(series["sum"], FS)
    m.save(tmp_path / "m.json")
    assert_allclose(load_model(tmp_path / "m.json").forecast(3), m.forecast(3), rtol=1e-15)


# ---- state space and step conversion ---------------------------------------------------------
def test_continuous_forms_give_exact_step_conversion():
    g = GaussMarkov.from_physical(tau=20.0, sigma_b=3e-4, dt=0.01)
    new = g.state_space().to_step(0.025)  # not an integer multiple: uses (A, Qc)
    ref = GaussMarkov.from_physical(tau=20.0, sigma_b=3e-4, dt=0.025)._core_state_space()
    assert_allclose(new.F, ref.F, rtol=1e-12)
    assert_allclose(new.Q, ref.Q, rtol=1e-9)
    rw = RandomWalk.from_params(dt=0.01, gamma2=1e-10).state_space().to_step(0.025)
    assert_allclose(rw.Q, [[2.5e-10]], rtol=1e-9)
    w = WhiteNoise.from_params(dt=0.01, sigma2=1e-6).state_space()
    assert w.n_states == 1 and w.names == ["bias"] and w.R == 1e-6
    assert_allclose(w.to_step(0.04).R, 0.25e-6, rtol=1e-12)  # N^2 / dt unchanged
    ramp = RateRamp.from_params(dt=0.01, slope=1e-3, level=0.0).state_space().to_step(0.025)
    assert_allclose(ramp.F, [[1.0, 0.025], [0.0, 1.0]], rtol=1e-12, atol=1e-15)


def test_bias_state_and_sum_structure(series):
    m = NoiseSum("wn+gm+gm").fit(series["sum"], FS)
    ss = m.state_space()
    gm_taus = [t.tau_ for t in m.terms_ if t.kind == "gauss-markov"]
    # one Gauss-Markov term is in the data; a second one the data does not support either
    # stays (slow, dropped or not) or, faster than 1 s, is folded into the white noise
    assert 1 <= len(gm_taus) <= 2 and min(gm_taus) >= 1.0
    assert m.components_ == [t.kind for t in m.terms_]
    assert ss.names[0] == "bias" and ss.n_states == 1 + len(gm_taus)
    assert_allclose(ss.x0[0], np.mean(series["sum"]), rtol=1e-12)
    assert pytest.approx(m.terms_[0].sigma2_, rel=1e-15) == ss.R
    assert gm_taus == sorted(gm_taus, reverse=True)
    with_level = NoiseSum("wn+rw+gm").fit(series["sum"], FS).state_space()
    assert "bias" not in with_level.names  # the random walk carries the level


# ---- bad input ------------------------------------------------------------------------------
def test_errors():
    rng = np.random.default_rng(1)
    with pytest.raises(ModelError, match="outside"):
        GaussMarkov().fit(np.diff(rng.normal(size=2000)), FS)  # negative lag-1 correlation
    with pytest.raises(ModelError, match="not negative"):
        QuantizationNoise().fit(np.cumsum(rng.normal(size=2000)), FS)
    with pytest.raises(InputError, match="bias"):
        WhiteNoise(bias="maybe").fit(rng.normal(size=100), FS)
    with pytest.raises(InputError, match="unknown noise component"):
        NoiseSum("wn+pink").fit(rng.normal(size=1000), FS)
    with pytest.raises(InputError, match="identifiable"):
        NoiseSum("wn+wn").fit(rng.normal(size=1000), FS)
    with pytest.raises(ModelError, match="parameters but only"):
        NoiseSum("wn+3*gm").fit(rng.normal(size=64), FS)
    with pytest.raises(NotFittedError):
        GaussMarkov().forecast(3)
    with pytest.raises(InputError, match="phi"):
        GaussMarkov.from_params(dt=0.01, phi=1.2, sigma2=1.0)
    with pytest.raises(InputError, match="NaN"):
        WhiteNoise().fit([1.0, np.nan, 2.0, 3.0], FS)
    w = WhiteNoise().fit(rng.normal(size=100), FS)
    with pytest.raises(InputError, match="steps"):
        w.forecast(0)
    with pytest.raises(InputError, match="history"):
        w.forecast(2, history=[np.inf])


def test_augment_takes_noise_models_unchanged(series):
    """A fitted sum plugs into a filterpy host through driftkf.augment, at its own step and at
    a step that is not a multiple of it (exact, through the continuous form)."""
    from filterpy.kalman import KalmanFilter

    from driftkf import augment

    model = NoiseSum("wn+gm+gm").fit(series["sum"], FS)
    host = KalmanFilter(dim_x=1, dim_z=1)  # attitude angle, measured
    host.F[:] = 1.0
    host.H[:] = 1.0
    host.R[:] = 1e-4
    host.Q[:] = 1e-8
    for dt in (DT, 2.5 * DT):
        kf, idx = augment(host, model, input_states=0, dt=dt)
        block = idx.drifts[0]
        expected = model.state_space().to_step(dt)
        assert_allclose(kf.F[block, block], expected.F, rtol=1e-12, atol=1e-15)
        assert_allclose(kf.Q[block, block], expected.Q, rtol=1e-9, atol=1e-30)
        # the gyro drives the angle: angle += dt * (gyro - drift)
        assert_allclose(kf.F[0, block], -dt * expected.H, rtol=1e-12, atol=1e-15)
        for z in (0.0, 1e-3, 2e-3):
            kf.predict()
            kf.update(np.array([[z]]))
        assert np.all(np.isfinite(kf.x)) and np.all(np.linalg.eigvalsh(kf.P) > -1e-18)


def test_filter_end_state_equals_a_filterpy_loop():
    """The end-of-history state (x0 of a fitted model's state space) is filterpy's filter."""
    from filterpy.kalman import KalmanFilter

    from driftkf.kalman import end_state

    rng = np.random.default_rng(7)
    ss = (
        NoiseSum(components=["white-noise", "gauss-markov", "random-walk"])
        .fit(np.cumsum(rng.normal(0, 1e-5, 3000)) + rng.normal(0, 1e-3, 3000), fs=100)
        .state_space()
    )
    y = rng.normal(0, 1e-3, 500)
    kf = KalmanFilter(dim_x=ss.n_states, dim_z=1)
    kf.F, kf.Q, kf.H, kf.R = ss.F, ss.Q, ss.H[None, :], np.array([[ss.R]])
    kf.x, kf.P = ss.x0.copy(), ss.P0.copy()
    for k, z in enumerate(y):
        if k:
            kf.predict()
        kf.update(z)
    x, P = end_state(ss, y)
    assert_allclose(x, kf.x, rtol=1e-9, atol=1e-15)
    assert_allclose(P, kf.P, rtol=1e-9, atol=1e-30)
