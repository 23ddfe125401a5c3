"""ADF and KPSS tests in one pass each, equal to statsmodels' ``adfuller`` and ``kpss``.

statsmodels' versions are exact but slow on 10^6 samples (the ADF regression
through ``OLS`` and ``lagmat`` copies, the KPSS long-run variance as one dot
product per lag, thousands of lags on a persistent series). These compute the
same statistics from one Gram matrix (ADF) and FFT autocovariances (KPSS),
and take the p-values from statsmodels' own tables.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.signal
import scipy.stats

from ._ar_ols import lagged_gram, lagged_rmatvec

__all__ = ["adf_test", "kpss_test", "ljung_box"]

_KPSS_CRIT = np.array([0.347, 0.463, 0.574, 0.739])  # KPSS (1992) table 1, level stationarity
_KPSS_PVALS = np.array([0.10, 0.05, 0.025, 0.01])


def adf_test(x, lags):
    """Augmented Dickey-Fuller test with a constant and a fixed number of lags.

    The regression ``dx_t = a + g x_{t-1} + sum_{i=1}^{lags} b_i dx_{t-i} + e_t``
    on the same sample as ``adfuller(x, maxlag=lags, autolag=None, regression="c")``;
    the constant is removed by centring (Frisch-Waugh), the coefficients come
    from the Cholesky factor of one Gram matrix.

    Returns
    -------
    stat : float
        t-statistic of ``g``.
    pvalue : float
        MacKinnon's (1994, 2010) approximate p-value.
    """
    from statsmodels.tsa.adfvalues import mackinnonp

    x = np.asarray(x, dtype=np.float64)
    x = x - x.mean()  # the constant absorbs a shift; keeps centring exact
    dx = np.diff(x)
    nobs = dx.size - lags
    # Gram of [x_{t-1}, dx_{t-1..t-lags}, dx_t] without forming the matrix
    G = np.empty((lags + 2, lags + 2))
    G[1:, 1:] = lagged_gram(dx, lags)
    level = x[lags : lags + nobs]
    G[0, 0] = level @ level
    G[0, 1:-1] = G[1:-1, 0] = lagged_rmatvec(dx, lags, level)
    G[0, -1] = G[-1, 0] = level @ dx[lags:]
    sums = np.r_[
        level.sum(),
        [dx[lags - i : lags - i + nobs].sum() for i in range(1, lags + 1)],
        dx[lags:].sum(),
    ]
    G -= np.outer(sums, sums) / nobs  # centre: removes the constant (Frisch-Waugh)
    X = G[:-1, :-1]
    c = scipy.linalg.cho_factor(X)
    beta = scipy.linalg.cho_solve(c, G[:-1, -1])
    ssr = G[-1, -1] - beta @ G[:-1, -1]
    sigma2 = ssr / (nobs - (lags + 2))
    var_g = sigma2 * scipy.linalg.cho_solve(c, np.eye(lags + 1)[:, 0])[0]
    stat = float(beta[0] / np.sqrt(var_g))
    return stat, float(mackinnonp(stat, regression="c", N=1))


def _autocov_sums(r, max_lag):
    """``sum_t r_t r_{t+i}`` for i = 0..max_lag (direct for few lags, FFT for many)."""
    n = r.size
    if max_lag <= 64:
        return np.array([r[i:] @ r[: n - i] for i in range(max_lag + 1)])
    full = scipy.signal.fftconvolve(r, r[::-1], mode="full")
    return full[n - 1 : n + max_lag]


def kpss_test(x):
    """KPSS test of level stationarity with the Hobijn et al. automatic lag count.

    Same statistic, lag count and table-interpolated p-value (clipped to
    0.01..0.10) as ``statsmodels.tsa.stattools.kpss(x, "c", nlags="auto")``.

    Returns
    -------
    stat : float
    pvalue : float
    lags : int
    """
    r = np.asarray(x, dtype=np.float64)
    r = r - r.mean()
    n = r.size
    covlags = int(np.power(n, 2.0 / 9.0))
    sums = _autocov_sums(r, covlags)
    s0 = sums[0] / n + 2.0 * sums[1:].sum() / n
    s1 = 2.0 * (np.arange(1, covlags + 1) * sums[1:]).sum() / n
    gamma_hat = 1.1447 * np.power((s1 / s0) ** 2, 1.0 / 3.0)
    lags = min(int(gamma_hat * np.power(n, 1.0 / 3.0)), n - 1)
    sums = _autocov_sums(r, lags)
    weights = 1.0 - np.arange(1, lags + 1) / (lags + 1.0)
    s_hat = (sums[0] + 2.0 * (weights * sums[1:]).sum()) / n
    eta = np.sum(np.cumsum(r) ** 2) / n**2
    stat = float(eta / s_hat)
    return stat, float(np.interp(stat, _KPSS_CRIT, _KPSS_PVALS)), int(lags)


def ljung_box(resid, lags, model_df=0):
    """Ljung-Box portmanteau test of residual autocorrelation up to ``lags``.

    ``Q = n (n + 2) sum_{k=1}^{lags} r_k^2 / (n - k)`` with the sample
    autocorrelations ``r_k`` of the demeaned residuals, against chi-square
    with ``lags - model_df`` degrees of freedom; equal to statsmodels'
    ``acorr_ljungbox(resid, lags=[lags], model_df=model_df)``, whose
    autocorrelations are computed by an O(n^2) correlation.

    Returns
    -------
    stat, pvalue : float
    """
    r = np.asarray(resid, dtype=np.float64)
    r = r - r.mean()
    n = r.size
    sums = _autocov_sums(r, lags)
    acf = sums[1:] / sums[0]
    stat = float(n * (n + 2) * np.sum(acf**2 / (n - np.arange(1, lags + 1))))
    return stat, float(scipy.stats.chi2.sf(stat, lags - model_df))
