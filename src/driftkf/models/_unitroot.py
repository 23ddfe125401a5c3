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

__all__ = ["adf_test", "kpss_test"]

_KPSS_CRIT = np.array([0.347, 0.463, 0.574, 0.739])   # KPSS (1992) table 1, level stationarity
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
    dx = np.diff(x)
    nobs = dx.size - lags
    Z = np.empty((nobs, lags + 2), order="F")  # column-major: contiguous column copies
    Z[:, 0] = x[lags: lags + nobs]                       # x_{t-1}
    for i in range(1, lags + 1):
        Z[:, i] = dx[lags - i: lags - i + nobs]          # dx_{t-i}
    Z[:, -1] = dx[lags:]                                 # dx_t
    Z -= Z.mean(axis=0)
    G = Z.T @ Z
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
    return full[n - 1: n + max_lag]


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
    eta = np.sum(np.cumsum(r) ** 2) / n ** 2
    stat = float(eta / s_hat)
    return stat, float(np.interp(stat, _KPSS_CRIT, _KPSS_PVALS)), int(lags)
