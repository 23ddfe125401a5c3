"""The result object shared by the pure-AR estimators, and information criteria."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ARResult", "gaussian_llf", "information_criterion"]


def gaussian_llf(sigma2, nobs):
    """Conditional Gaussian log-likelihood at the innovation variance ``sigma2``.

    ``-(nobs / 2) (log(2 pi) + log(sigma2) + 1)``, as statsmodels' ``AutoReg``.
    """
    return -0.5 * nobs * (np.log(2.0 * np.pi) + np.log(sigma2) + 1.0)


def information_criterion(sigma2, nobs, k, criterion):
    """AIC (``2 k``) or BIC (``k log nobs``) penalised ``-2 llf``; ``k`` counts sigma2 too."""
    llf = gaussian_llf(sigma2, nobs)
    if criterion == "aic":
        return -2.0 * llf + 2.0 * k
    if criterion == "bic":
        return -2.0 * llf + np.log(nobs) * k
    raise ValueError(f"criterion must be 'aic' or 'bic', got {criterion!r}")


@dataclass(frozen=True)
class ARResult:
    """A fitted pure autoregression ``x_t - mean = sum_i params[i-1] (x_{t-i} - mean) + e_t``.

    Attributes
    ----------
    params : ndarray, shape (p,)
        AR coefficients phi_1..phi_p (unitless).
    sigma2 : float
        Innovation variance, in the squared units of ``x``.
    bse : ndarray, shape (p,)
        Standard errors of ``params``.
    nobs : int
        Observations in the (conditional) likelihood.
    mean : float
        Mean removed before fitting (0.0 when ``demean=False``), units of ``x``.
    method : str
        ``"ols"``, ``"yule-walker"`` or ``"burg"``.
    """

    params: np.ndarray
    sigma2: float
    bse: np.ndarray
    nobs: int
    mean: float
    method: str

    @property
    def order(self) -> int:
        return int(self.params.size)

    @property
    def llf(self) -> float:
        return float(gaussian_llf(self.sigma2, self.nobs))

    @property
    def aic(self) -> float:
        return float(information_criterion(self.sigma2, self.nobs, self.order + 1, "aic"))

    @property
    def bic(self) -> float:
        return float(information_criterion(self.sigma2, self.nobs, self.order + 1, "bic"))

    @property
    def roots(self) -> np.ndarray:
        """Roots of ``1 - phi_1 z - ... - phi_p z^p``; stationary when all lie outside |z| = 1."""
        if self.order == 0:
            return np.empty(0, dtype=complex)
        return np.roots(np.r_[-self.params[::-1], 1.0])

    @property
    def is_stationary(self) -> bool:
        return bool(np.all(np.abs(self.roots) > 1.0))
