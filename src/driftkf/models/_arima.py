"""The paper's ARIMA(p, d, q) drift model (method 1), with its levels (eq. 4) form.

``phi(B) ((1 - B)^d y_t - mu) = theta(B) e_t``: difference d times (d chosen
by ADF and KPSS when ``order="auto"``), remove the mean ``mu`` of the
differences, fit a stationary AR (fast: OLS, Yule-Walker or Burg, order by
AIC/BIC) or, when q > 0, an ARMA through statsmodels. The equivalent AR(p+d)
on the original series with its intercept is the paper's eq. (4).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import scipy.signal
from numpy.lib.stride_tricks import sliding_window_view

from .._errors import InputError, ModelError
from ..series import check_series
from ._ar import AR_METHODS, fit_ar, select_ar_order
from ._arma_ss import arima_state, arima_state_space, arma_residuals
from ._base import DriftModel, register_model
from ._unitroot import adf_test, kpss_test, ljung_box

if TYPE_CHECKING:
    from ..statespace import StateSpace


__all__ = [
    "ARIMADrift",
    "LevelsAR",
    "levels_from_differences",
    "differences_from_levels",
    "select_differencing",
]


# ---- conversions between the differences form and the levels (eq. 4) form -----------------


@dataclass(frozen=True)
class LevelsAR:
    """``y_t = intercept + sum_i coefs[i-1] y_{t-i} + theta(B) e_t`` on the original series.

    Attributes
    ----------
    coefs : ndarray, shape (p + d,)
        Coefficients of ``phi(B) (1 - B)^d`` (unitless); they sum to 1 when d >= 1.
    intercept : float
        ``mu * phi(1)`` in rad/s (units of the series).
    ma : ndarray, shape (q,)
        MA coefficients (unchanged by the conversion).
    """

    coefs: np.ndarray
    intercept: float
    ma: np.ndarray

    @property
    def roots(self) -> np.ndarray:
        """Roots of ``1 - sum coefs_i z^i``; a unit root per order of differencing."""
        return np.roots(np.r_[-self.coefs[::-1], 1.0])

    def unit_root(self) -> complex:
        """The root nearest to z = 1 (the paper's unit root when d = 1)."""
        roots = self.roots
        return complex(roots[np.argmin(np.abs(roots - 1.0))])


def levels_from_differences(
    ar: npt.ArrayLike,
    mean: float,
    d: int = 1,
    *,
    defects: npt.ArrayLike | None = None,
    ma: npt.ArrayLike = (),
) -> LevelsAR:
    """AR(p + d) on the levels from AR(p) on the d-th differences with mean ``mean``.

    ``phi(B) ((1-B)^d y_t - mu) = e_t``  becomes  ``A(B) y_t = mu phi(1) + e_t``
    with ``A(B) = phi(B) (1 - B)^d``.

    Parameters
    ----------
    ar : array_like, shape (p,)
    mean : float
        Mean of the d-th differences (units of the series per step^d).
    d : int
    defects : array_like, shape (d,), optional
        What :func:`differences_from_levels` found missing from exact unit
        roots; adding them back makes the round trip exact.
    ma : array_like

    Returns
    -------
    LevelsAR
    """
    ar = np.asarray(ar, dtype=np.float64).reshape(-1)
    poly = np.r_[1.0, -ar]  # phi(B), ascending powers of B
    defects = np.zeros(d) if defects is None else np.asarray(defects, dtype=np.float64)
    for j in range(d):
        poly = np.convolve(poly, [1.0, -1.0])
        # Undo step j of the division in reverse order: the defect sat in the last coefficient.
        poly[-1] += defects[d - 1 - j]
    intercept = float(mean * (1.0 - ar.sum()))
    return LevelsAR(-poly[1:], intercept, np.asarray(ma, dtype=np.float64).reshape(-1))


def differences_from_levels(
    coefs: npt.ArrayLike, intercept: float, d: int = 1, *, tol: float = 1e-3
) -> tuple[np.ndarray, float, np.ndarray]:
    """AR(p) on the d-th differences and their mean from AR(p + d) on the levels.

    Synthetic division of ``A(B) = 1 - sum coefs_i B^i`` by ``(1 - B)``, d
    times. A published or estimated polynomial rarely has an exact unit root
    (the paper's eq. (4) coefficients sum to 1.000004); the remainder
    ``A(1)`` of each division is returned as a *defect* instead of being
    silently dropped, so :func:`levels_from_differences` can restore the
    input exactly.

    Parameters
    ----------
    coefs : array_like, shape (P,)
    intercept : float
    d : int
    tol : float
        Largest ``|A(1)|`` still accepted as a unit root.

    Returns
    -------
    ar : ndarray, shape (P - d,)
    mean : float
        ``intercept / phi(1)``.
    defects : ndarray, shape (d,)

    Raises
    ------
    ModelError
        No unit root within ``tol``, or ``phi(1) = 0`` (another unit root: use a larger d).
    """
    poly = np.r_[1.0, -np.asarray(coefs, dtype=np.float64).reshape(-1)]
    if poly.size - 1 < d:
        raise ModelError(f"a levels AR({poly.size - 1}) cannot hold {d} unit roots")
    defects = np.empty(d)
    for j in range(d):
        value_at_one = poly.sum()
        if abs(value_at_one) > tol:
            raise ModelError(
                f"the levels AR polynomial has no unit root: A(1) = {value_at_one:.3g} "
                f"(coefficients sum to {1 - value_at_one:.6g}, not 1)"
            )
        quotient = np.cumsum(poly)[:-1]  # (1 - B) q(B) = poly - A(1) B^P
        defects[j] = value_at_one
        poly = quotient
    ar = -poly[1:]
    phi_one = 1.0 - ar.sum()
    if abs(phi_one) < 1e-12:
        raise ModelError("phi(1) = 0: the differences still have a unit root; use a larger d")
    return ar, float(intercept / phi_one), defects


# ---- choice of d ------------------------------------------------------------------------


def _adf_lags(n, max_lag):
    """Schwert's rule ``12 (n/100)^(1/4)``, capped (ADF cost grows with the lag count)."""
    return int(max(1, min(max_lag, 12 * (n / 100.0) ** 0.25, n // 4)))


def select_differencing(
    y: npt.ArrayLike, *, max_d: int = 2, alpha: float = 0.05, max_lag: int = 20
) -> tuple[int, list[dict[str, Any]]]:
    """Order of differencing by the ADF and KPSS tests.

    The d-th differences are accepted as stationary when ADF rejects a unit
    root (p < ``alpha``) and KPSS does not reject stationarity
    (p >= ``alpha``); otherwise difference once more, up to ``max_d``. The
    ADF regression uses a fixed lag count (Schwert's rule capped at
    ``max_lag``) rather than an AIC search, which on 10^6 samples costs
    dozens of regressions. Both tests are the one-pass versions of
    :mod:`driftkf.models._unitroot`, equal to statsmodels' ``adfuller``
    (``autolag=None``) and ``kpss`` (``nlags="auto"``).

    Returns
    -------
    d : int
    tests : list of dict
        One entry per d tried: ``{"d", "adf_stat", "adf_pvalue", "adf_lags",
        "kpss_stat", "kpss_pvalue", "stationary"}`` (KPSS p-values are
        clipped to the 0.01..0.1 table of statsmodels).
    """
    x = np.asarray(y, dtype=np.float64)
    tests = []
    for d in range(max_d + 1):
        if d:
            x = np.diff(x)
        if x.size < 20 or np.ptp(x) == 0.0:
            raise ModelError(
                f"too few or constant values ({x.size}) to test stationarity at d = {d}"
            )
        lags = _adf_lags(x.size, max_lag)
        adf_stat, adf_p = adf_test(x, lags)
        kpss_stat, kpss_p, _ = kpss_test(x)
        stationary = bool(adf_p < alpha and kpss_p >= alpha)
        tests.append(
            {
                "d": d,
                "adf_stat": adf_stat,
                "adf_pvalue": adf_p,
                "adf_lags": int(lags),
                "kpss_stat": kpss_stat,
                "kpss_pvalue": kpss_p,
                "stationary": stationary,
            }
        )
        if stationary:
            return d, tests
    return max_d, tests


# ---- the model ----------------------------------------------------------------------------


def _check_order(order):
    if isinstance(order, str):
        if order != "auto":
            raise ModelError(f"order must be 'auto' or (p, d, q), got {order!r}")
        return None
    try:
        p, d, q = (int(v) for v in order)
    except (TypeError, ValueError):
        raise ModelError(
            f"order must be 'auto' or three integers (p, d, q), got {order!r}"
        ) from None
    if list(order) != [p, d, q] or min(p, d, q) < 0:
        raise ModelError(f"order (p, d, q) must be non-negative integers, got {order!r}")
    if d > 2:
        raise ModelError(f"d = {d} differences: a gyro drift never needs more than 2")
    return p, d, q


@register_model
class ARIMADrift(DriftModel):
    """ARIMA(p, d, q) drift model of one gyro axis (the paper's method 1).

    Parameters
    ----------
    order : "auto" or (p, d, q)
        ``"auto"``: d by ADF/KPSS (up to ``max_d``), q = 0 and p by
        ``criterion`` up to ``max_ar``.
    max_ar : int
        Largest AR order tried by ``"auto"``.
    criterion : {"aic", "bic"}
    method : {"ols", "yule-walker", "burg"}
        Pure-AR estimator (q = 0). With q > 0 statsmodels' SARIMAX maximum
        likelihood fits the ARMA on the differences.
    max_d : int
    alpha : float
        Significance level of the ADF/KPSS and adequacy tests.
    average : int
        Input samples per model step.

    Attributes
    ----------
    order_ : tuple (p, d, q)
    mean_ : float
        Mean ``mu`` of the d-th differences, rad/s (per step^d).
    ar_, ma_ : ndarray
        phi_1..phi_p, theta_1..theta_q (unitless).
    sigma2_ : float
        Innovation variance, (rad/s)^2.
    bse_ : ndarray
        Standard errors of ``[ar_, ma_]``.
    adequacy_ : dict
        Ljung-Box, Jarque-Bera, stationarity and invertibility (see :meth:`summary`).
    """

    kind = "arima"
    min_samples = 8

    def __init__(
        self,
        order: str | tuple[int, int, int] = "auto",
        max_ar: int = 20,
        criterion: str = "aic",
        method: str = "ols",
        max_d: int = 2,
        alpha: float = 0.05,
        average: int = 1,
    ) -> None:
        self.order = order
        self.max_ar = max_ar
        self.criterion = criterion
        self.method = method
        self.max_d = max_d
        self.alpha = alpha
        self.average = average

    @classmethod
    def _from_params(cls, params):
        params = dict(params)
        if isinstance(params.get("order"), list):
            params["order"] = tuple(params["order"])
        return cls(**params)

    # ---- fitting --------------------------------------------------------------------------
    def _check_params(self):
        if self.method not in AR_METHODS:
            raise ModelError(
                f"unknown AR method {self.method!r}; use one of {', '.join(AR_METHODS)}"
            )
        if self.criterion not in ("aic", "bic"):
            raise ModelError(f"criterion must be 'aic' or 'bic', got {self.criterion!r}")
        if isinstance(self.max_ar, bool) or int(self.max_ar) != self.max_ar or self.max_ar < 0:
            raise ModelError(f"max_ar must be a non-negative integer, got {self.max_ar!r}")
        return _check_order(self.order)

    def _fit(self, y):
        fixed = self._check_params()
        if fixed is None:
            d, self.d_tests_ = select_differencing(
                y, max_d=int(self.max_d), alpha=self.alpha, max_lag=max(int(self.max_ar), 1)
            )
        else:
            d, self.d_tests_ = fixed[1], []
        z = np.diff(y, n=d) if d else y
        if np.ptp(z) == 0.0:
            raise ModelError(
                f"the {d}-times differenced series is constant (a pure ramp?): "
                "no random drift to model"
            )
        mu = float(z.mean())
        w = z - mu
        if fixed is None:
            max_p = min(int(self.max_ar), (w.size - 2) // 3)
            if max_p < 1:
                raise ModelError(f"series of {y.size} steps is too short to choose an AR order")
            p, table = select_ar_order(
                w, max_p, criterion=self.criterion, method=self.method, demean=False
            )
            q = 0
            self.criterion_table_ = table
        else:
            p, q = fixed[0], fixed[2]
            self.criterion_table_ = np.empty(0)
            need = d + 2 * (p + q) + 2
            if y.size < need:
                raise ModelError(
                    f"ARIMA{(p, d, q)} needs at least {need} steps to fit; got {y.size}"
                )
        if q == 0:
            res = fit_ar(w, p, method=self.method, demean=False)
            ar, ma, sigma2, bse = res.params, np.empty(0), res.sigma2, res.bse
            self.aic_, self.bic_, self.nobs_ = res.aic, res.bic, res.nobs
            self.fit_method_ = self.method
        else:
            ar, ma, sigma2, bse = self._fit_arma_statsmodels(w, p, q)
            self.fit_method_ = "statsmodels-mle"
        self.order_ = (int(p), int(d), int(q))
        self.mean_ = mu
        self.ar_, self.ma_ = np.asarray(ar, dtype=float), np.asarray(ma, dtype=float)
        self.sigma2_ = float(sigma2)
        self.bse_ = np.asarray(bse, dtype=float)
        e = arma_residuals(w, self.ar_, self.ma_)
        r = self._r
        self.y_tail_ = y[-(r + d) :].copy()
        self.e_tail_ = e[-r:].copy()
        self.variance_scale_ = float(np.var(y))
        self.adequacy_ = self._adequacy(e[max(p, q) :])

    def _fit_arma_statsmodels(self, w, p, q):
        from statsmodels.tsa.statespace.sarimax import SARIMAX

        # Gyro drifts are ~1e-5 rad/s: fit on a unit-variance copy, or the optimiser and its
        # numerical Hessian work at the scale of rounding errors. ARMA coefficients are
        # scale-free; sigma2 scales back with the square.
        scale = float(np.std(w))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = SARIMAX(w / scale, order=(p, 0, q), trend="n").fit(disp=False)
        nobs = int(res.nobs)
        llf = float(res.llf) - nobs * math.log(scale)  # log-likelihood of w itself
        k = p + q + 1
        self.aic_, self.bic_, self.nobs_ = -2 * llf + 2 * k, -2 * llf + math.log(nobs) * k, nobs
        bse = np.asarray(res.bse)[: p + q]
        return res.arparams, res.maparams, float(res.params[-1]) * scale**2, bse

    @property
    def _r(self):
        return max(self.ar_.size, self.ma_.size + 1)

    def _adequacy(self, resid):
        """The paper's adequacy checks: white, normal residuals; stationary, invertible fit."""
        from statsmodels.stats.stattools import jarque_bera

        p, _, q = self.order_
        lags = int(min(max(20, p + q + 5), max(resid.size // 2, 1)))
        out = {"alpha": self.alpha}
        if resid.size > lags + 1 and lags > p + q:
            stat, pvalue = ljung_box(resid, lags, model_df=p + q)
            out["ljung_box"] = {"lags": lags, "stat": stat, "pvalue": pvalue}
            out["ljung_box"]["white"] = bool(out["ljung_box"]["pvalue"] >= self.alpha)
        jb, jb_p, skew, kurt = jarque_bera(resid)
        out["jarque_bera"] = {
            "stat": float(jb),
            "pvalue": float(jb_p),
            "skew": float(skew),
            "kurtosis": float(kurt),
            "normal": bool(jb_p >= self.alpha),
        }
        ar_roots = np.roots(np.r_[-self.ar_[::-1], 1.0]) if p else np.empty(0)
        ma_roots = np.roots(np.r_[self.ma_[::-1], 1.0]) if q else np.empty(0)
        out["min_ar_root_modulus"] = float(np.abs(ar_roots).min()) if p else math.inf
        out["stationary"] = bool(np.all(np.abs(ar_roots) > 1.0))
        out["min_ma_root_modulus"] = float(np.abs(ma_roots).min()) if q else math.inf
        out["invertible"] = bool(np.all(np.abs(ma_roots) > 1.0))
        return out

    # ---- forecasting -----------------------------------------------------------------------
    def _forecast_tails(self, y_tails, e_tails, steps):
        """Forecasts (m, steps) from stacked level tails (m, r + d) and innovations (m, r)."""
        p, d, q = self.order_
        diffs = [y_tails]
        for _ in range(d):
            diffs.append(np.diff(diffs[-1], axis=1))
        m = y_tails.shape[0]
        w = np.concatenate([diffs[d] - self.mean_, np.zeros((m, steps))], axis=1)
        e = np.concatenate([e_tails, np.zeros((m, steps))], axis=1)
        n0w, n0e = diffs[d].shape[1], e_tails.shape[1]
        for k in range(steps):
            t, te = n0w + k, n0e + k
            val = w[:, t - p : t] @ self.ar_[::-1] if p else np.zeros(m)
            if q:
                val = val + e[:, te - q : te] @ self.ma_[::-1]  # future innovations are 0
            w[:, t] = val
        out = w[:, n0w:] + self.mean_
        for j in range(d - 1, -1, -1):  # undo the differencing, innermost first
            out = diffs[j][:, -1:] + np.cumsum(out, axis=1)
        return out

    def _check_steps(self, steps):
        if isinstance(steps, bool) or int(steps) != steps or steps < 1:
            raise ModelError(f"steps must be a positive integer, got {steps!r}")
        return int(steps)

    def forecast(  # type: ignore[override]  # return_std adds the (mean, std) pair
        self, steps: int, history: npt.ArrayLike | None = None, *, return_std: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Forecast 1..``steps`` model steps ahead (rad/s).

        Parameters
        ----------
        steps : int
        history : array_like, optional
            Series at the model step, newest last; the forecast starts after
            its last value and uses nothing else. Default: the end of the fit data.
        return_std : bool
            Also return the standard deviation of the forecast error at each
            lead, ``sqrt(sigma2 * sum_{j<k} psi_j^2)`` from the psi-weights of
            ``theta(B) / (phi(B) (1 - B)^d)`` (the fitted parameters taken as
            known: statsmodels' ``get_forecast(k).se_mean``).

        Returns
        -------
        forecast : ndarray, shape (steps,)
        std : ndarray, shape (steps,)
            Only with ``return_std``.

        Raises
        ------
        NotFittedError, ModelError, InputError
        """
        self._check_fitted()
        steps = self._check_steps(steps)
        if history is None:
            mean = self._forecast_tails(self.y_tail_[None, :], self.e_tail_[None, :], steps)[0]
        else:
            h = check_series(history, name="forecast history", min_length=1)
            mean = self.forecast_origins(h, [h.size - 1], steps)[0]
        if not return_std:
            return mean
        return mean, self.forecast_std(steps)

    def psi_weights(self, steps: int) -> np.ndarray:
        """psi_0..psi_{steps-1} of ``y_t = sum_j psi_j e_{t-j}``: the expansion of
        ``theta(B) / (phi(B) (1 - B)^d)`` (psi_0 = 1)."""
        self._check_fitted()
        steps = self._check_steps(steps)
        den = np.r_[1.0, -self.ar_]
        for _ in range(self.order_[1]):
            den = np.convolve(den, [1.0, -1.0])
        impulse = np.zeros(steps)
        impulse[0] = 1.0
        return scipy.signal.lfilter(np.r_[1.0, self.ma_], den, impulse)

    def forecast_std(self, steps: int) -> np.ndarray:
        """Standard deviation (rad/s) of the 1..``steps``-step forecast errors (see
        :meth:`forecast`)."""
        psi = self.psi_weights(steps)
        return np.sqrt(self.sigma2_ * np.cumsum(psi * psi))

    def forecast_origins(self, y: npt.ArrayLike, origins: npt.ArrayLike, steps: int) -> np.ndarray:
        """Forecasts from many origins of one series, each using ``y[:origin + 1]`` only.

        Parameters
        ----------
        y : array_like, shape (n,)
            Series at the model step (rad/s).
        origins : array_like of int
            Index of the last sample each forecast may read.
        steps : int

        Returns
        -------
        ndarray, shape (len(origins), steps)
        """
        self._check_fitted()
        steps = self._check_steps(steps)
        y = np.asarray(y, dtype=np.float64)
        origins = np.asarray(origins, dtype=np.int64).reshape(-1)
        _, d, q = self.order_
        r = self._r
        need = r + d
        if origins.size and (origins.min() < need - 1 or origins.max() >= y.size):
            raise ModelError(
                f"forecast origins must leave {need} values of history "
                f"(index >= {need - 1}) and lie inside the series of {y.size}"
            )
        if not np.all(np.isfinite(y[: origins.max() + 1])):
            raise InputError("forecast history has NaN/inf values")
        y_tails = sliding_window_view(y, need)[origins - need + 1]
        if q:
            z = np.diff(y[: origins.max() + 1], n=d) - self.mean_
            e = arma_residuals(z, self.ar_, self.ma_)  # causal: e_t reads z up to t only
            e_tails = sliding_window_view(np.r_[np.zeros(r), e], r)[origins - d + 1]
        else:
            e_tails = np.zeros((origins.size, r))
        return self._forecast_tails(y_tails, e_tails, steps)

    # ---- forms -------------------------------------------------------------------------------
    def levels_ar(self) -> LevelsAR:
        """The equivalent AR(p + d) on the original series with its intercept (the paper's eq. 4).

        Returns
        -------
        LevelsAR
            ``coefs`` unitless, ``intercept`` in rad/s.
        """
        self._check_fitted()
        return levels_from_differences(self.ar_, self.mean_, self.order_[1], ma=self.ma_)

    def state_space(self) -> StateSpace:
        """ARIMA in Harvey form with the differencing's unit roots kept as integrator states.

        ``x0`` is the state at the last fit sample, so ``state_space().forecast(k)``
        equals ``forecast(k)``. The integrators start with the diffuse variance
        ``DIFFUSE_FACTOR (1e6) * var(fit series)``; the ARMA block's ``P0``
        solves the discrete Lyapunov equation; the mean state (when mu != 0)
        is known (variance 0). See :mod:`driftkf.models._arma_ss`.
        """
        self._check_fitted()
        _, d, _ = self.order_
        x0 = arima_state(self.y_tail_, self.ar_, self.ma_, d, self.mean_, self.e_tail_)
        return arima_state_space(
            self.ar_,
            self.ma_,
            d,
            self.mean_,
            self.sigma2_,
            self.dt_,
            x0=x0,
            variance_scale=self.variance_scale_,
        )

    def summary(self) -> str:
        lines = [super().summary()]
        p, d, q = self.order_
        how = (
            ("auto: d by ADF/KPSS, p by " + self.criterion.upper())
            if self.order == "auto"
            else "given"
        )
        lines.append(f"  ARIMA({p}, {d}, {q})  [{how}; estimator {self.fit_method_}]")
        if self.order == "auto" and p == int(self.max_ar):
            lines.append(
                f"    (p = max_ar = {p}: the search limit; a larger max_ar may fit better)"
            )
        for t in self.d_tests_:
            lines.append(
                f"    d={t['d']}: ADF {t['adf_stat']:.3f} (p={t['adf_pvalue']:.3g}, "
                f"{t['adf_lags']} lags), KPSS {t['kpss_stat']:.3f} "
                f"(p={t['kpss_pvalue']:.3g}) -> "
                f"{'stationary' if t['stationary'] else 'not stationary'}"
            )
        lines.append(
            f"  mean of the differences mu = {self.mean_:.6g} rad/s" + (" per step" if d else "")
        )
        lines.append(
            f"  innovation variance sigma2 = {self.sigma2_:.6g} (rad/s)^2 "
            f"(sd {math.sqrt(self.sigma2_):.4g} rad/s)"
        )
        lines.append(f"  AIC {self.aic_:.2f}  BIC {self.bic_:.2f}  nobs {self.nobs_}")
        names = [f"ar.L{i + 1}" for i in range(p)] + [f"ma.L{i + 1}" for i in range(q)]
        values = np.r_[self.ar_, self.ma_]
        for name, v, s in zip(names, values, self.bse_, strict=True):
            lines.append(f"    {name:>7} = {v: .6f}  (se {s:.2g})")
        a = self.adequacy_
        if "ljung_box" in a:
            lb = a["ljung_box"]
            lines.append(
                f"  Ljung-Box Q({lb['lags']}) = {lb['stat']:.2f}, p = {lb['pvalue']:.3g}: "
                f"residuals {'white' if lb['white'] else 'NOT white'} at {a['alpha']}"
            )
        jb = a["jarque_bera"]
        lines.append(
            f"  Jarque-Bera = {jb['stat']:.2f}, p = {jb['pvalue']:.3g} (skew {jb['skew']:.3f}, "
            f"kurtosis {jb['kurtosis']:.3f}): residuals "
            f"{'normal' if jb['normal'] else 'NOT normal'}"
        )
        lines.append(
            f"  AR roots: min |z| = {a['min_ar_root_modulus']:.4g} -> "
            f"{'stationary' if a['stationary'] else 'NOT stationary'}"
        )
        if q:
            lines.append(
                f"  MA roots: min |z| = {a['min_ma_root_modulus']:.4g} -> "
                f"{'invertible' if a['invertible'] else 'NOT invertible'}"
            )
        lev = self.levels_ar()
        lines.append(
            f"  levels form (eq. 4): AR({lev.coefs.size}) with intercept "
            f"{lev.intercept:.6g} rad/s; coefficients sum to {lev.coefs.sum():.6f}"
        )
        return "\n".join(lines)

    # ---- persistence ---------------------------------------------------------------------------
    def _fitted_state(self):
        return {
            "order": list(self.order_),
            "d_tests": self.d_tests_,
            "mean": self.mean_,
            "ar": self.ar_,
            "ma": self.ma_,
            "sigma2": self.sigma2_,
            "bse": self.bse_,
            "aic": self.aic_,
            "bic": self.bic_,
            "nobs": self.nobs_,
            "fit_method": self.fit_method_,
            "criterion_table": self.criterion_table_,
            "y_tail": self.y_tail_,
            "e_tail": self.e_tail_,
            "variance_scale": self.variance_scale_,
            "adequacy": self.adequacy_,
        }

    def _set_fitted_state(self, s):
        self.order_ = tuple(int(v) for v in s["order"])
        self.d_tests_ = list(s["d_tests"])
        self.mean_ = float(s["mean"])
        self.ar_ = np.asarray(s["ar"], dtype=float).reshape(-1)
        self.ma_ = np.asarray(s["ma"], dtype=float).reshape(-1)
        self.sigma2_ = float(s["sigma2"])
        self.bse_ = np.asarray(s["bse"], dtype=float).reshape(-1)
        self.aic_, self.bic_, self.nobs_ = float(s["aic"]), float(s["bic"]), int(s["nobs"])
        self.fit_method_ = str(s["fit_method"])
        self.criterion_table_ = np.asarray(s["criterion_table"], dtype=float).reshape(-1)
        self.y_tail_ = np.asarray(s["y_tail"], dtype=float).reshape(-1)
        self.e_tail_ = np.asarray(s["e_tail"], dtype=float).reshape(-1)
        self.variance_scale_ = float(s["variance_scale"])
        adequacy = dict(s["adequacy"])
        # no AR (MA) root: the minimum over none is infinite, stored as null (strict JSON);
        # files written before issue 14 hold the string "inf"
        for key in ("min_ar_root_modulus", "min_ma_root_modulus"):
            if key in adequacy and adequacy[key] in (None, "inf"):
                adequacy[key] = math.inf
        self.adequacy_ = adequacy
        p, d, q = self.order_
        if self.ar_.size != p or self.ma_.size != q or self.y_tail_.size != self._r + d:
            raise ValueError("fitted state does not match its order")
