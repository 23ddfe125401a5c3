"""forecast(steps, return_std=True) of the noise models and of wavelet-AR (issue 17, API),
against independent computations: the closed forms, Gaussian conditioning of the joint
covariance, statsmodels' psi-weights and a Monte Carlo of the part ARs."""

import math

import numpy as np
import pytest
import scipy.signal
from numpy.testing import assert_allclose
from statsmodels.tsa.arima_process import ArmaProcess

from driftkf import WaveletARDrift
from driftkf.models import GaussMarkov, NoiseSum, RandomWalk, WhiteNoise

DT = 0.01


def _conditional_std(core, n, steps):
    """sd of y_{n+k} | y_1..y_n from the joint Gaussian covariance of the state-space model
    (x_1 ~ N(x0, P0), x_{t+1} = F x_t + w, y = H x + v): no Kalman recursion."""
    F, Q, H, R = core.F, core.Q, core.H, core.R
    m = n + steps
    sig = [np.array(core.P0, dtype=float)]  # Cov(x_t) for t = 1..m
    for _ in range(m - 1):
        sig.append(F @ sig[-1] @ F.T + Q)
    C = np.empty((m, m))
    for i in range(m):
        Fk = np.eye(F.shape[0])
        for j in range(i, m):
            C[i, j] = C[j, i] = H @ Fk @ sig[i] @ H  # Cov(y_i, y_j) = H F^(j-i) Sigma_i H'
            Fk = F @ Fk
    C += R * np.eye(m)
    A, B, D = C[:n, :n], C[:n, n:], C[n:, n:]
    cond = D - B.T @ np.linalg.solve(A, B)
    return np.sqrt(np.diag(cond))


def test_white_noise_std_is_sigma():
    m = WhiteNoise.from_params(dt=DT, sigma2=4e-6)
    mean, std = m.forecast(5, return_std=True)
    assert_allclose(std, 2e-3, rtol=1e-15)
    assert_allclose(mean, m.forecast(5))


def test_gauss_markov_closed_form():
    tau, sigma_b = 3.0, 2e-4
    m = GaussMarkov.from_physical(tau=tau, sigma_b=sigma_b, dt=DT)
    y = np.random.default_rng(0).normal(0, sigma_b, 50)
    k = np.arange(1, 301)
    phi = math.exp(-DT / tau)
    _mean, std = m.forecast(300, history=y, return_std=True)
    # observed without noise: the forecast error is the AR(1)'s k-step error
    assert_allclose(std, sigma_b * np.sqrt(1 - phi ** (2 * k)), rtol=1e-12)


def test_random_walk_closed_form():
    m = RandomWalk.from_params(dt=DT, gamma2=1e-10)
    _mean, std = m.forecast(20, history=np.zeros(30), return_std=True)
    assert_allclose(std, np.sqrt(np.arange(1, 21) * 1e-10), rtol=1e-12)


@pytest.mark.parametrize("terms", ["wn+gm", "wn+rw+gm", "wn+2*gm"])
def test_sum_equals_gaussian_conditioning(terms):
    """A fitted sum: the std after a history of n values equals the conditional sd of
    y_{n+k} given n values, from the model's joint covariance."""
    rng = np.random.default_rng(7)
    n = 4096
    phi = math.exp(-DT / 2.0)
    y = rng.normal(0, 1e-3, n) + scipy.signal.lfilter([1], [1, -phi], rng.normal(0, 4e-5, n))
    y += np.cumsum(rng.normal(0, 2e-7, n))
    m = NoiseSum(components=terms).fit(y, fs=1 / DT)
    core = m._core_state_space()
    hist = y[-150:]
    _mean, std = m.forecast(40, history=hist, return_std=True)
    assert_allclose(std, _conditional_std(core, hist.size, 40), rtol=1e-7)
    # without a history: after the fit data's n values (the filter's covariance recursion)
    _mean, std_fit = m.forecast(40, return_std=True)
    assert_allclose(std_fit, m.forecast_std(40, m.n_fit_), rtol=0)
    assert np.all(np.diff(std_fit) >= -1e-18) and std_fit[0] > 0


def _wavelet_model():
    rng = np.random.default_rng(3)
    n = 6000
    y = rng.normal(0, 1e-3, n) + scipy.signal.lfilter([1], [1, -0.995], rng.normal(0, 5e-5, n))
    return WaveletARDrift(level=3, ar_order=3).fit(y, fs=100.0)


def test_wavelet_ar_part_std_equals_statsmodels_psi_weights():
    m = _wavelet_model()
    steps = 25
    parts = m.part_forecast_std(steps)
    for k, (ar, s2) in enumerate(zip(m.ar_, m.sigma2_, strict=True)):
        psi = ArmaProcess(np.r_[1.0, -ar], [1.0]).arma2ma(steps)
        assert_allclose(parts[k], np.sqrt(s2 * np.cumsum(psi**2)), rtol=1e-10)
    mean, std = m.forecast(steps, return_std=True)
    assert_allclose(mean, m.forecast(steps))
    assert_allclose(std, np.sqrt((parts**2).sum(axis=0)), rtol=1e-14)


def test_wavelet_ar_std_matches_monte_carlo_of_independent_parts():
    """What the std means: the spread of the summed forecast when each part's AR runs on
    with its own independent innovations from the end of the fit data."""
    m = _wavelet_model()
    steps, runs = 10, 20000
    rng = np.random.default_rng(11)
    total = np.zeros((runs, steps))
    for ar, mu, s2, tail in zip(m.ar_, m.means_, m.sigma2_, m.tails_, strict=True):
        p = ar.size
        w = np.zeros((runs, p + steps))
        w[:, :p] = tail[-p:] - mu
        e = rng.normal(0, math.sqrt(s2), (runs, steps))
        for s in range(steps):
            w[:, p + s] = w[:, s : p + s] @ ar[::-1] + e[:, s]
        total += w[:, p:] + mu
    std = m.forecast_std(steps)
    # sd of a sample sd: sigma / sqrt(2 runs); 5 of them
    assert_allclose(total.std(axis=0), std, rtol=5 / math.sqrt(2 * runs))
    assert_allclose(total.mean(axis=0), m.forecast(steps), atol=5 * std.max() / math.sqrt(runs))
