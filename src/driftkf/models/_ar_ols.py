"""Least-squares (conditional maximum likelihood) estimation of a pure AR model."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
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
        raise ModelError(
            f"series of {x.size} samples is too short for an AR({order}) "
            f"(needs at least {2 * order + 2})"
        )
    if not np.all(np.isfinite(x)):
        raise ModelError("AR estimation needs finite values (NaN/inf found)")
    return x, order


def lagged_gram(x, order):
    """Gram matrix ``Z'Z`` of ``Z = [x_{t-1}, ..., x_{t-order}, x_t]``, t = order..n-1.

    Never forms ``Z`` (which is ``8 n (order + 1)`` bytes): the entry of lags
    ``a`` and ``b`` is the full lag-``|a - b|`` product sum minus the few
    products that fall outside the sample, so the whole matrix costs
    ``order + 1`` dot products.
    """
    n = x.size
    lags = np.r_[np.arange(1, order + 1), 0]
    full = np.array([x[: n - k] @ x[k:] for k in range(order + 1)])
    G = np.empty((order + 1, order + 1))
    for i, a in enumerate(lags):
        for j, b in enumerate(lags[: i + 1]):
            k, hi = abs(a - b), max(a, b)
            head = x[: order - hi] @ x[k : k + order - hi]  # s < order - hi
            tail = x[n - hi : n - k] @ x[n - hi + k : n]  # s > n - 1 - hi
            G[i, j] = G[j, i] = full[k] - head - tail
    return G


def lagged_matvec(x, order, params):
    """``X @ params`` for the lag regressors ``X = [x_{t-1}, ..., x_{t-order}]``."""
    n = x.size
    out = np.zeros(n - order)
    for i in range(order):
        out += params[i] * x[order - 1 - i : n - 1 - i]
    return out


def lagged_rmatvec(x, order, r):
    """``X' r`` for the lag regressors of :func:`lagged_matvec`."""
    n = x.size
    return np.array([x[order - 1 - i : n - 1 - i] @ r for i in range(order)])


def _solve_gram(G, refine=None):
    """Coefficients of the last Gram column on the others, and ``(X'X)^-1``.

    Normal equations through a Cholesky factor. ``refine(params)`` returns
    ``X' (y - X params)``; one step of iterative refinement on it brings the
    accuracy to that of a QR solve for the well-conditioned lag matrices of
    (differenced) drift series.
    """
    XtX, Xty = G[:-1, :-1], G[:-1, -1]
    try:
        if np.linalg.cond(XtX) > 1e12:
            raise np.linalg.LinAlgError
        c = scipy.linalg.cho_factor(XtX)
    except (np.linalg.LinAlgError, scipy.linalg.LinAlgError):
        raise ModelError(
            f"lag matrix of AR({XtX.shape[0]}) is (nearly) rank deficient: "
            "the series is too regular for this order"
        ) from None
    params = scipy.linalg.cho_solve(c, Xty)
    if refine is not None:
        params = params + scipy.linalg.cho_solve(c, refine(params))
    return params, scipy.linalg.cho_solve(c, np.eye(XtX.shape[0]))


def ar_ols(x: npt.ArrayLike, order: int, *, demean: bool = True) -> ARResult:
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
    G = lagged_gram(xc, order)
    params, g_inv = _solve_gram(
        G, lambda b: lagged_rmatvec(xc, order, target - lagged_matvec(xc, order, b))
    )
    resid = target - lagged_matvec(xc, order, params)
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
    nobs = xc.size - max_order
    G = lagged_gram(xc, max_order)
    try:
        # The Cholesky factor of the Gram matrix is the R of a QR of [X, y].
        R = np.linalg.cholesky(G).T
        if not np.all(np.isfinite(R)):
            raise np.linalg.LinAlgError
    except np.linalg.LinAlgError:
        raise ModelError(
            f"lag matrix of AR({max_order}) is rank deficient: the series is too "
            "regular for this order"
        ) from None
    last = R[:, -1] ** 2
    ssr = np.cumsum(last[::-1])[::-1][: max_order + 1]  # ssr[p] = sum_{i>=p} R[i,-1]^2
    return ssr / nobs, nobs
