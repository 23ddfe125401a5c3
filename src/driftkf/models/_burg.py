"""Burg's estimation of a pure AR model (forward-backward lattice)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import scipy.linalg

from ._ar_ols import _check
from ._ar_result import ARResult
from ._yule_walker import autocovariance

__all__ = ["ar_burg", "burg_path"]


def burg_path(xc, max_order):
    """Reflection coefficients and innovation variances of Burg fits of order 0..max_order.

    ``sigma2[m]`` is statsmodels' ``pacf_burg`` variance: the mean of the squared
    forward and backward errors of stage ``m`` over its ``n - m`` terms.

    Returns
    -------
    reflection : ndarray, shape (max_order,)
    sigma2 : ndarray, shape (max_order + 1,)
    """
    n = xc.size
    f = xc.copy()  # forward errors
    b = xc.copy()  # backward errors
    reflection = np.empty(max_order)
    sigma2 = np.empty(max_order + 1)
    sigma2[0] = xc @ xc / n
    for m in range(1, max_order + 1):
        fm, bm = f[1:], b[:-1]  # pair f_t with b_{t-1}
        den = fm @ fm + bm @ bm
        k = 2.0 * (fm @ bm) / den
        f, b = fm - k * bm, bm - k * fm
        reflection[m - 1] = k
        sigma2[m] = (1.0 - k * k) * den / (2.0 * (n - m))
    return reflection, sigma2


def reflection_to_ar(reflection):
    """AR coefficients from reflection (partial autocorrelation) coefficients (Levinson step)."""
    phi = np.zeros(0)
    for k in reflection:
        phi = np.r_[phi - k * phi[::-1], k]
    return phi


def ar_burg(x: npt.ArrayLike, order: int, *, demean: bool = True) -> ARResult:
    """Fit AR(``order``) by Burg's method.

    Matches statsmodels' ``burg(x, order)`` (coefficients and ``sigma2``).
    Standard errors are the asymptotic ``sqrt(diag(sigma2 Gamma_p^-1) / n)``
    with the sample autocovariance matrix ``Gamma_p``.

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
    .. [1] Burg, J. P. (1975). Maximum Entropy Spectral Analysis. PhD thesis, Stanford.
    .. [2] Brockwell, P. J. and Davis, R. A. (2016). Introduction to Time Series and
       Forecasting, 3rd ed., sec. 5.1.2.
    """
    x, order = _check(x, order)
    mean = float(x.mean()) if demean else 0.0
    xc = x - mean
    n = xc.size
    reflection, sigma2 = burg_path(xc, order)
    params = reflection_to_ar(reflection)
    if order == 0:
        return ARResult(params, float(sigma2[0]), np.empty(0), n, mean, "burg")
    acov = autocovariance(xc, order)
    gamma_inv = np.linalg.inv(scipy.linalg.toeplitz(acov[:order]))
    bse = np.sqrt(np.diag(gamma_inv) * sigma2[-1] / n)
    return ARResult(params, float(sigma2[-1]), bse, n, mean, "burg")
