"""Yule-Walker estimation of a pure AR model (Levinson-Durbin recursion)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import scipy.linalg

from ._ar_ols import _check
from ._ar_result import ARResult

__all__ = ["ar_yule_walker", "levinson_durbin", "autocovariance"]


def autocovariance(x, max_lag):
    """Biased sample autocovariances ``sum x_t x_{t+k} / n`` for k = 0..max_lag (x demeaned)."""
    n = x.size
    return np.array([x[: n - k] @ x[k:] for k in range(max_lag + 1)]) / n


def levinson_durbin(acov, max_order):
    """Innovation variances of the Yule-Walker AR(0..max_order) fits.

    Returns
    -------
    sigma2 : ndarray, shape (max_order + 1,)
    phi : ndarray, shape (max_order,)
        Coefficients of the AR(max_order) fit.
    """
    sigma2 = np.empty(max_order + 1)
    sigma2[0] = acov[0]
    phi = np.zeros(0)
    for m in range(1, max_order + 1):
        k = (acov[m] - phi @ acov[m - 1 : 0 : -1]) / sigma2[m - 1]
        phi = np.r_[phi - k * phi[::-1], k]
        sigma2[m] = sigma2[m - 1] * (1.0 - k * k)
    return sigma2, phi


def ar_yule_walker(x: npt.ArrayLike, order: int, *, demean: bool = True) -> ARResult:
    """Fit AR(``order``) by solving the Yule-Walker equations.

    Uses the biased (``"mle"``) autocovariances, so the fitted polynomial is
    always stationary; equal to statsmodels'
    ``yule_walker(x, order, method="mle")`` with ``sigma2 = sigma**2``.
    Standard errors are the asymptotic ``sqrt(diag(sigma2 Gamma_p^-1) / n)``.

    Parameters
    ----------
    x : array_like, shape (n,)
    order : int
    demean : bool

    Returns
    -------
    ARResult

    Raises
    ------
    ModelError
        Series too short for the order, or not finite.

    References
    ----------
    .. [1] Brockwell, P. J. and Davis, R. A. (2016). Introduction to Time Series and
       Forecasting, 3rd ed., sec. 5.1.1.
    """
    x, order = _check(x, order)
    mean = float(x.mean()) if demean else 0.0
    xc = x - mean
    n = xc.size
    acov = autocovariance(xc, order)
    if order == 0:
        return ARResult(np.empty(0), float(acov[0]), np.empty(0), n, mean, "yule-walker")
    params = scipy.linalg.solve_toeplitz(acov[:order], acov[1:])
    sigma2 = float(acov[0] - acov[1:] @ params)
    gamma_inv = np.linalg.inv(scipy.linalg.toeplitz(acov[:order]))
    bse = np.sqrt(np.diag(gamma_inv) * sigma2 / n)
    return ARResult(params, sigma2, bse, n, mean, "yule-walker")
