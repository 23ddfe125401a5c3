"""ARIMA state space against statsmodels' SARIMAX: matrices, filtered states, log-likelihood.

A filterpy KalmanFilter built from our (F, H, Q, P0) must reproduce SARIMAX's
filtered states and per-step log-likelihood with the same parameters, once the
diffuse start of the differencing states has washed out (issue 3).
"""

import warnings

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from numpy.testing import assert_allclose
from statsmodels.tsa.arima_process import arma_generate_sample
from statsmodels.tsa.statespace.sarimax import SARIMAX

from driftkf.models import DIFFUSE_FACTOR, arima_state_space, differences_from_levels
from driftkf.models._paper import PAPER_AR16, PAPER_INTERCEPT

PAPER_AR15 = differences_from_levels(PAPER_AR16, PAPER_INTERCEPT)[0]

CASES = {  # name: (ar, ma, d, seed)
    "AR(3)": ([0.5, -0.2, 0.1], [], 0, 1),
    "ARMA(2,1)": ([0.6, -0.3], [0.4], 0, 2),
    "ARIMA(2,1,1)": ([0.5, 0.2], [-0.3], 1, 3),
    "paper AR(16) = ARIMA(15,1,0)": (PAPER_AR15, [], 1, 4),
    "ARIMA(1,2,0)": ([0.4], [], 2, 5),
}
BURN = 30  # steps for the diffuse start to wash out


def simulate(ar, ma, d, n, seed):
    rng = np.random.default_rng(seed)
    y = arma_generate_sample(
        np.r_[1.0, -np.asarray(ar)],
        np.r_[1.0, np.asarray(ma)],
        n,
        distrvs=rng.standard_normal,
        burnin=500,
    )
    for _ in range(d):
        y = np.cumsum(y)
    return y


def run_filterpy(ss, y):
    kf = KalmanFilter(dim_x=ss.n_states, dim_z=1)
    kf.F, kf.H, kf.Q = ss.F, ss.H[None, :], ss.Q
    kf.R = np.zeros((1, 1))
    kf.x, kf.P = ss.x0.copy(), ss.P0.copy()
    states, llf = [], []
    for z in y:
        kf.update(z)  # SARIMAX's initial state is the prior of the first observation
        states.append(kf.x.copy())
        llf.append(kf.log_likelihood)
        kf.predict()
    return np.array(states), np.array(llf)


@pytest.mark.parametrize("name", sorted(CASES))
def test_filterpy_on_our_matrices_equals_sarimax(name):
    ar, ma, d, seed = CASES[name]
    p, q = len(ar), len(ma)
    sigma2 = 1.7
    y = simulate(ar, ma, d, 400, seed=seed)
    ss = arima_state_space(ar, ma, d, 0.0, sigma2, 1.0, variance_scale=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mod = SARIMAX(y, order=(p, d, q), trend="n")
        mod.ssm.initial_variance = DIFFUSE_FACTOR
        res = mod.filter(np.r_[ar, ma, sigma2])
    # T, Z, R Q R' map to F, H, Q
    n = ss.n_states
    T = np.asarray(mod.ssm["transition"]).reshape(n, n)
    Z = np.asarray(mod.ssm["design"]).reshape(n)
    R = np.asarray(mod.ssm["selection"]).reshape(n, -1)
    Qs = np.asarray(mod.ssm["state_cov"]).reshape(R.shape[1], R.shape[1])
    assert_allclose(ss.F, T, rtol=0, atol=1e-15)
    assert_allclose(ss.H, Z, rtol=0, atol=1e-15)
    assert_allclose(ss.Q, R @ Qs @ R.T, rtol=1e-15, atol=1e-15)
    states, llf = run_filterpy(ss, y)
    ref_states = res.filtered_state.T
    scale = np.abs(ref_states[BURN:]).max()
    assert_allclose(states[BURN:], ref_states[BURN:], rtol=0, atol=1e-8 * scale)
    assert_allclose(llf[BURN:], res.llf_obs[BURN:], rtol=1e-8, atol=1e-8)
    assert_allclose(llf[BURN:].sum(), res.llf_obs[BURN:].sum(), rtol=1e-10)


def test_stationary_p0_solves_lyapunov_and_diffuse_block_is_documented():
    ss = arima_state_space([0.5, 0.2], [-0.3], 1, 0.0, 2.0, 1.0, variance_scale=3.0)
    A, Qa, Pa = ss.F[1:, 1:], ss.Q[1:, 1:], ss.P0[1:, 1:]
    assert_allclose(Pa, A @ Pa @ A.T + Qa, rtol=1e-12)
    assert ss.P0[0, 0] == DIFFUSE_FACTOR * 3.0 and np.all(ss.P0[0, 1:] == 0)
