"""Least-squares (conditional maximum likelihood) estimation of a pure AR model."""

from __future__ import annotations

import numpy as np
import scipy.linalg

from .._errors import ModelError
from ._ar_result import ARResult

__all__ = ["ar_ols", "ar_ols_sigma2_path"]


def _check(x, order):
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1:
        raise ModelError(f"AR estimation needs a 1-D series, got shape {x.shape}")
    if isinstance(order, bool) or int(order) != order or order < 0:
        raise ModelError(f"AR order must be a non-negative integer, got {order!r}")
    order = int(order)
    if x.size < 2 * order + 2:
        raise ModelError(f"series of {x.size} samples is too short for an AR({order}) "
                         f"(needs at least {2 * order + 2})")
    if not np.all(np.isfinite(x)):
        raise ModelError("AR estimation needs finite values (NaN/inf found)")
    return x, order


def lag_matrix(x, order):
    """``[x_{t-1}, ..., x_{t-order}, x_t]`` for t = order..n-1, column-major.

    Column-major (Fortran) order makes each column one contiguous copy and
    lets BLAS form ``Z'Z`` directly, several times faster than a row-major or
    strided lag matrix on 10^6 samples.
    """
    nobs = x.size - order
    Z = np.empty((nobs, order + 1), order="F")
    for i in range(1, order + 1):
        Z[:, i - 1] = x[order - i: order - i + nobs]
    Z[:, order] = x[order:]
    return Z


def _solve_least_squares(Z):
    """Coefficients of the last column of ``Z`` on the others, and their ``(X'X)^-1``.

    Normal equations through a Cholesky factor, then one step of iterative
    refinement on the residual, which brings the accuracy to that of a QR
    solve for the well-conditioned lag matrices of (differenced) drift
    series; a rank-deficient or badly conditioned matrix falls back to
    ``numpy.linalg.lstsq``.
    """
    X, target = Z[:, :-1], Z[:, -1]
    G = X.T @ X
    try:
        c = scipy.linalg.cho_factor(G)
        if np.linalg.cond(G) > 1e10:
            raise np.linalg.LinAlgError
        params = scipy.linalg.cho_solve(c, X.T @ target)
        params += scipy.linalg.cho_solve(c, X.T @ (target - X @ params))
        g_inv = scipy.linalg.cho_solve(c, np.eye(G.shape[0]))
    except (np.linalg.LinAlgError, scipy.linalg.LinAlgError):
        params, _, rank, _ = np.linalg.lstsq(X, target, rcond=None)
        if rank < X.shape[1]:
            raise ModelError(f"lag matrix of AR({X.shape[1]}) is rank deficient (rank {rank})") from None
        g_inv = np.linalg.pinv(G)
    return params, g_inv


def ar_ols(x, order, *, demean=True):
    """Fit AR(``order``) by ordinary least squares on the lag matrix.

    Equivalent to statsmodels' ``AutoReg(x - mean, lags=order, trend="n")``:
    the first ``order`` samples are conditioned on, ``sigma2 = SSR / nobs``
    with ``nobs = n - order``, and the covariance of the coefficients is
    ``sigma2 (X'X)^-1``.

    Parameters
    ----------
    x : array_like, shape (n,)
    order : int
    demean : bool
        Subtract the sample mean first (recorded in the result).

    Returns
    -------
    ARResult

    Raises
    ------
    ModelError
        Series too short for the order (fewer than ``2 order + 2`` samples), or not finite.

    References
    ----------
    .. [1] Hamilton, J. D. (1994). Time Series Analysis, ch. 5.2 (conditional MLE of an AR).
    """
    x, order = _check(x, order)
    mean = float(x.mean()) if demean else 0.0
    xc = x - mean
    target = xc[order:]
    nobs = target.size
    if order == 0:
        sigma2 = float(target @ target / nobs)
        return ARResult(np.empty(0), sigma2, np.empty(0), nobs, mean, "ols")
    Z = lag_matrix(xc, order)
    params, g_inv = _solve_least_squares(Z)
    resid = target - Z[:, :-1] @ params
    sigma2 = float(resid @ resid / nobs)
    return ARResult(params, sigma2, np.sqrt(np.diag(g_inv) * sigma2), nobs, mean, "ols")


def ar_ols_sigma2_path(x, max_order, *, demean=True):
    """OLS innovation variances of AR(0..max_order) on one common sample.

    Every order is fitted to the same targets ``x[max_order:]`` (as statsmodels'
    ``ar_select_order`` does), so the criteria are comparable. One factorisation
    of the augmented lag matrix ``[X, y]`` gives all of them: with ``R`` its
    triangular factor, the residual sum of squares of the first ``p``
    regressors is ``sum_{i >= p} R[i, -1]^2``.

    Returns
    -------
    sigma2 : ndarray, shape (max_order + 1,)
    nobs : int
    """
    x, max_order = _check(x, max_order)
    xc = x - x.mean() if demean else x
    Z = lag_matrix(xc, max_order)
    nobs = Z.shape[0]
    try:
        # The Gram matrix is cheap (one pass); its Cholesky factor is the R of a QR.
        R = np.linalg.cholesky(Z.T @ Z).T
        if not np.all(np.isfinite(R)):
            raise np.linalg.LinAlgError
    except np.linalg.LinAlgError:
        R = np.linalg.qr(Z, mode="r")
    last = R[:, -1] ** 2
    ssr = np.cumsum(last[::-1])[::-1][: max_order + 1]  # ssr[p] = sum_{i>=p} R[i,-1]^2
    return ssr / nobs, nobs
