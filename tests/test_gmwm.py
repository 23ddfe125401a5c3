"""GMWM: closed-form Haar wavelet variances, the published MTi-G fit, recovery, selection."""

import math

import numpy as np
import pytest
import scipy.signal
from numpy.testing import assert_allclose

from driftkf import ModelError, fit_gmwm, select_gmwm, wavelet_variance
from driftkf.models._gmwm import (
    haar_wv_ar1,
    haar_wv_drift,
    haar_wv_quantization,
    haar_wv_random_walk,
    haar_wv_white,
)


def _haar_filter(j):
    L = 2**j
    return np.r_[np.full(L // 2, 1.0 / L), np.full(L // 2, -1.0 / L)]


# ---- closed forms against exact quadratic forms of the Haar filter ------------------------------
@pytest.mark.parametrize("phi", [0.0, 0.3, -0.4, 0.9, 0.999, 0.99999])
def test_ar1_wavelet_variance_equals_filter_quadratic_form(phi):
    sigma2 = 2.5
    for j in (1, 2, 4, 7):
        h = _haar_filter(j)
        lags = np.arange(h.size)
        acov = sigma2 / (1 - phi * phi) * phi ** np.abs(lags[:, None] - lags[None, :])
        assert_allclose(haar_wv_ar1(phi, sigma2, 2**j), h @ acov @ h, rtol=1e-9)


def test_linear_terms_equal_exact_filter_sums():
    gamma2, q2, omega = 0.7, 1.3, 0.01
    for j in (1, 3, 6):
        h = _haar_filter(j)
        tau = 2**j
        assert_allclose(haar_wv_white(2.0, tau), 2.0 * h @ h, rtol=1e-13)
        # random walk y_t = sum e_s: W = sum_s e_s c_s with c the reversed cumulative filter
        c = np.cumsum(h)
        assert_allclose(haar_wv_random_walk(gamma2, tau), gamma2 * c @ c, rtol=1e-12)
        # quantisation y_t = e_t - e_{t-1}: W = sum (h_i - h_{i-1}) e_{t-i}
        d = np.diff(np.r_[0.0, h, 0.0])
        assert_allclose(haar_wv_quantization(q2, tau), q2 * d @ d, rtol=1e-12)
        # drift y_t = omega t: W = -omega sum i h_i, a constant
        assert_allclose(haar_wv_drift(omega, tau), (omega * np.arange(h.size) @ h) ** 2, rtol=1e-12)


# ---- the published MTi-G classical 2 x AR1 fit ------------------------------------------------
PUBLISHED_CLASSICAL = {
    "phi": (9.939795e-01, 1.607737e-02),
    "sigma2": (1.176002e-09, 3.154224e-05),
    "ci_low": (9.927429e-01, 8.283696e-10, 1.388108e-02, 3.146745e-05),
    "ci_high": (9.952161e-01, 1.523635e-09, 1.827366e-02, 3.161703e-05),
    "objective": 4.2688,
}


@pytest.fixture(scope="module")
def mtig(real_data):
    d = np.load(real_data / "static" / "mtig_cont_imu1.npz")
    return d["gyro"].astype(np.float64), float(d["fs"])


def _published_wv(tau):
    p = PUBLISHED_CLASSICAL
    return sum(haar_wv_ar1(ph, s2, tau) for ph, s2 in zip(p["phi"], p["sigma2"], strict=True))


def _gmwm_objective(wv, theo):
    # the gmwm package's weights, 1 / (ci_high - ci_low)^2
    return float(np.sum((wv.variance - theo) ** 2 / (wv.ci_high - wv.ci_low) ** 2))


@pytest.mark.real_data
def test_published_fit_objective_is_reproduced(mtig):
    # Same wavelet variance (17 levels), same weights and same AR(1) closed form as gmwm:
    # evaluated at the published estimates, our objective is the published 4.2688.
    y, fs = mtig
    wv = wavelet_variance(y, 1.0)  # gmwm works per sample (freq = 1)
    assert wv.levels.size == 17
    assert_allclose(
        _gmwm_objective(wv, _published_wv(wv.scales_samples)),
        PUBLISHED_CLASSICAL["objective"],
        rtol=2e-4,
    )


@pytest.mark.real_data
def test_classical_two_ar1_fit_agrees_with_published(mtig):
    """Criterion used: the implied wavelet variance, within 10 % of the published fit's on
    every scale whose empirical WV is known to better than 7 % (tau <= 10.24 s, 10 scales).

    Why not the parameters, or all scales: the published estimate is not the minimiser of
    its own objective (4.27; ours reaches 0.21 on identical moments and weights, and at the
    published phi values the published sigma^2 are not even optimal). Its optimiser stopped
    early, so its confidence intervals (which assume an optimum) cannot contain the
    optimum: our phi_1 = 0.9966 vs [0.9927, 0.9952]. Only the white-like term's sigma^2 lands
    in its interval. On the longest scales (tau >= 20 s, where the WV's own standard error is
    9 % to 400 %) the two fits differ by up to 32 %; there ours stays inside the empirical
    95 % interval everywhere while the published one leaves it at tau = 40.96 s.
    """
    y, fs = mtig
    res = fit_gmwm(y, 1.0, "2*gm", guards=False)  # the estimator itself, as the R package's
    wv = res.wv
    pub = _published_wv(wv.scales_samples)
    ours_obj = _gmwm_objective(wv, res.theo)
    assert ours_obj < PUBLISHED_CLASSICAL["objective"]
    well_known = wv.sd / wv.variance < 0.07
    assert well_known.sum() == 10
    assert_allclose(res.theo[well_known], pub[well_known], rtol=0.10)
    assert np.all((res.theo >= wv.ci_low) & (res.theo <= wv.ci_high))
    assert not np.all((pub >= wv.ci_low) & (pub <= wv.ci_high))
    lo, hi = PUBLISHED_CLASSICAL["ci_low"][3], PUBLISHED_CLASSICAL["ci_high"][3]
    assert lo <= res.params[1]["sigma2"] <= hi


@pytest.mark.real_data
def test_robust_fit_on_contaminated_mtig_runs_and_differs(mtig):
    y, fs = mtig
    classical = fit_gmwm(y, fs, "2*gm", guards=False)
    robust = fit_gmwm(y, fs, "2*gm", robust=True, guards=False)
    assert robust.wv.robust and not classical.wv.robust
    # outliers inflate the classical short-scale WV; the robust one is smaller there
    assert robust.wv.variance[0] < 0.9 * classical.wv.variance[0]
    assert robust.theo[0] < classical.theo[0]


# ---- simulated recovery ------------------------------------------------------------------------
def test_simulated_white_random_walk_gauss_markov_is_recovered():
    """WN + RW + GM with known parameters (seeded, 2^18 samples at 100 Hz).

    Tolerances (about 3x the spread seen over six seeds): white variance 2 % (every scale
    informs it); GM correlation time and variance 35 % (a few octaves around tau); the
    random-walk variance within a factor 2.2, because only the last three or four octaves,
    with a handful of independent blocks each, carry it.
    """
    rng = np.random.default_rng(2013)
    fs, n = 100.0, 2**18
    s_wn, gamma, tau_s, sb = 2e-3, 2e-6, 5.0, 3e-4
    phi = math.exp(-1.0 / (fs * tau_s))
    s2 = sb**2 * (1 - phi**2)
    y = (
        rng.normal(0, s_wn, n)
        + np.cumsum(rng.normal(0, gamma, n))
        + scipy.signal.lfilter([1.0], [1.0, -phi], rng.normal(0, math.sqrt(s2), n))
        + 0.02
    )
    res = fit_gmwm(y, fs, ("white-noise", "random-walk", "gauss-markov"))
    wn, rw, gm = res.terms
    assert_allclose(wn.sigma2_, s_wn**2, rtol=0.02)
    assert abs(math.log(rw.gamma2_ / gamma**2)) < math.log(2.2)
    assert_allclose(gm.tau_, tau_s, rtol=0.35)
    assert_allclose(gm.sigma2_, s2, rtol=0.35)
    assert res.dropped == []
    assert np.all((res.theo >= res.wv.ci_low) & (res.theo <= res.wv.ci_high))


def test_model_selection_criterion():
    rng = np.random.default_rng(7)
    n = 2**16
    white = rng.normal(0, 1e-3, n)
    best, rows = select_gmwm(white, 100.0)
    assert best.components == ["white-noise"]
    assert rows[0]["components"] == ["white-noise"]
    phi = math.exp(-1 / 200.0)
    gm = scipy.signal.lfilter([1.0], [1.0, -phi], rng.normal(0, 2e-4 * math.sqrt(1 - phi**2), n))
    best, rows = select_gmwm(white + gm, 100.0)
    assert "gauss-markov" in best.components and "random-walk" not in best.components
    crit = [r["criterion"] for r in rows if "criterion" in r]
    assert crit == sorted(crit) and best.criterion() == crit[0]


def test_robust_gmwm_beats_classical_with_outliers():
    rng = np.random.default_rng(8)
    n, fs = 2**16, 100.0
    phi = math.exp(-1 / 300.0)
    y = rng.normal(0, 1e-3, n) + scipy.signal.lfilter(
        [1.0], [1.0, -phi], rng.normal(0, 3e-4 * math.sqrt(1 - phi**2), n)
    )
    idx = rng.choice(n, n // 200, replace=False)
    y[idx] += rng.choice([-0.05, 0.05], idx.size)
    c = fit_gmwm(y, fs, "wn+gm")
    r = fit_gmwm(y, fs, "wn+gm", robust=True)
    err = lambda res: abs(math.log(res.terms[0].sigma2_ / 1e-6))  # noqa: E731
    assert err(r) < 0.2 < err(c)


def test_too_many_parameters_is_a_clear_error():
    with pytest.raises(ModelError, match="scales"):
        fit_gmwm(np.random.default_rng(0).normal(size=64), 1.0, "wn+rw+3*gm")
