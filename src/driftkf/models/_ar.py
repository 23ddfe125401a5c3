"""Pure-AR fitting by any of the three estimators, and order selection by AIC/BIC."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .._errors import ModelError
from ._ar_ols import _check, ar_ols, ar_ols_sigma2_path
from ._ar_result import ARResult, information_criterion
from ._burg import ar_burg, burg_path
from ._yule_walker import ar_yule_walker, autocovariance, levinson_durbin

__all__ = ["fit_ar", "select_ar_order", "AR_METHODS"]

AR_METHODS = {"ols": ar_ols, "yule-walker": ar_yule_walker, "burg": ar_burg}


def _method(method):
    if method not in AR_METHODS:
        raise ModelError(f"unknown AR method {method!r}; use one of {', '.join(AR_METHODS)}")
    return AR_METHODS[method]


def fit_ar(x: npt.ArrayLike, order: int, *, method: str = "ols", demean: bool = True) -> ARResult:
    """Fit AR(``order``) with ``method`` (``"ols"``, ``"yule-walker"`` or ``"burg"``)."""
    return _method(method)(x, order, demean=demean)


def select_ar_order(
    x: npt.ArrayLike,
    max_order: int,
    *,
    criterion: str = "aic",
    method: str = "ols",
    demean: bool = True,
) -> tuple[int, np.ndarray]:
    """Choose the AR order in 0..``max_order`` minimising AIC or BIC.

    The criteria of all orders come from one pass: one factorisation of the
    lag matrix (OLS, all orders on the common sample ``x[max_order:]``), one
    Levinson-Durbin recursion (Yule-Walker) or one Burg lattice, never a
    refit per order.

    Parameters
    ----------
    x : array_like, shape (n,)
    max_order : int
    criterion : {"aic", "bic"}
    method : {"ols", "yule-walker", "burg"}
    demean : bool

    Returns
    -------
    order : int
    table : ndarray, shape (max_order + 1,)
        The criterion of each order.

    Raises
    ------
    ModelError
        Unknown method/criterion, series too short for ``max_order``.
    """
    _method(method)
    if criterion not in ("aic", "bic"):
        raise ModelError(f"criterion must be 'aic' or 'bic', got {criterion!r}")
    x, max_order = _check(x, max_order)
    if method == "ols":
        sigma2, nobs = ar_ols_sigma2_path(x, max_order, demean=demean)
    else:
        xc = x - x.mean() if demean else x
        nobs = xc.size
        if method == "yule-walker":
            sigma2, _ = levinson_durbin(autocovariance(xc, max_order), max_order)
        else:
            _, sigma2 = burg_path(xc, max_order)
    if np.any(sigma2 <= 0):
        raise ModelError("a fitted AR innovation variance is not positive (series degenerate?)")
    table = information_criterion(sigma2, nobs, np.arange(max_order + 1) + 1, criterion)
    return int(np.argmin(table)), table
