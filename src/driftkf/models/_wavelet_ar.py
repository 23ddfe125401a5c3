"""The paper's wavelet-AR drift model (method 2): Mallat decomposition, an AR per part.

The series is decomposed by the Mallat algorithm (PyWavelets ``wavedec``),
each level is reconstructed on its own to full length, so that
``x = d_1 + ... + d_L + a_L`` (the paper's eq. 6), an AR(p) is fitted to each
part and the forecast is the sum of the part forecasts (eq. 9).

Two protocols, labelled in every output:

``"causal"`` (default)
    At a forecast origin only a trailing window of ``window`` steps up to
    the origin is decomposed. Nothing after the origin is read; usable on-line.
    Each part's AR is fitted on what this forecast sees: the *end-of-window*
    series of the part, ``e_k(t)`` = the last value of part k of the
    decomposition of ``y[t - window + 1 : t + 1]``, for every t of the fit
    data. The forecast from origin o runs that AR from ``e_k(o - p + 1 .. o)``.
    (Before, the AR was fitted on the interior of one decomposition of the
    whole fit series and applied to end-of-window values, whose boundary
    distortion it had never seen.) The end-of-window value is a linear
    function of the window, so ``e_k`` is one FIR filter of ``y`` per part,
    computed exactly by :meth:`WaveletARDrift.end_filters`; the parts'
    end-of-window series add up to ``y``.
``"whole-record"``
    The paper's: the whole record is decomposed once and forecasts start
    from inside it. The single-branch reconstruction filters are not causal,
    so a part's value at the origin depends on samples after it: this
    protocol has seen the future and is only a reproduction of the paper.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pywt
import scipy.signal
from numpy.lib.stride_tricks import sliding_window_view

from .._errors import InputError, ModelError
from ..series import check_series
from ..statespace import block_diag
from ._ar import AR_METHODS, fit_ar, select_ar_order
from ._arma_ss import arima_state, arima_state_space
from ._base import DriftModel, register_model

if TYPE_CHECKING:
    from ..statespace import StateSpace


__all__ = ["WaveletARDrift", "wavelet_parts", "part_names", "PROTOCOLS"]

PROTOCOLS = ("causal", "whole-record")
#: What a causal model's ARs were fitted on (recorded in its JSON; older files had none).
_CAUSAL_FIT = "end-of-window"

PROTOCOL_TEXT = {
    "causal": "causal: decomposes only a trailing window up to the forecast origin",
    "whole-record": "whole-record: decomposes the whole record; forecasts from inside it "
    "have seen samples after the origin (the paper's protocol)",
}


def part_names(level: int) -> list[str]:
    """``["d1", ..., "dL", "aL"]``: details from the finest, then the approximation."""
    return [f"d{j}" for j in range(1, level + 1)] + [f"a{level}"]


def _check_wavelet(wavelet, mode, level, n):
    try:
        w = pywt.Wavelet(wavelet)
    except (ValueError, TypeError):
        raise ModelError(
            f"unknown wavelet {wavelet!r}; see pywt.wavelist(kind='discrete')"
        ) from None
    if mode not in pywt.Modes.modes:
        raise ModelError(
            f"unknown extension mode {mode!r}; use one of {', '.join(pywt.Modes.modes)}"
        )
    if isinstance(level, bool) or int(level) != level or level < 1:
        raise ModelError(f"level must be a positive integer, got {level!r}")
    # Python integers: a huge level is refused here, not overflowed in PyWavelets' C code
    need = (w.dec_len - 1) * 2 ** int(level)
    if int(n) < need:
        raise ModelError(
            f"{n} steps are too few for a level-{level} {wavelet} decomposition "
            f"(needs at least {need})"
        )
    return w


def wavelet_parts(
    x: npt.ArrayLike, wavelet: str = "db3", level: int = 4, mode: str = "symmetric"
) -> np.ndarray:
    """Mallat decomposition with every level reconstructed alone to full length.

    Parameters
    ----------
    x : array_like, shape (..., n)
        One series, or several stacked (decomposed along the last axis).
    wavelet : str
    level : int
    mode : str
        PyWavelets signal extension mode.

    Returns
    -------
    ndarray, shape (level + 1, ..., n)
        Parts ``d1, ..., dL, aL`` (:func:`part_names`); they add up to ``x``.

    Raises
    ------
    ModelError
        Unknown wavelet or mode, or a series too short for the level.

    References
    ----------
    .. [1] Mallat, S. (1989). A theory for multiresolution signal decomposition:
       the wavelet representation. IEEE Trans. PAMI 11(7), 674-693.
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[-1]
    w = _check_wavelet(wavelet, mode, level, n)
    coeffs = pywt.wavedec(x, w, mode=mode, level=int(level), axis=-1)
    parts = np.empty((len(coeffs),) + x.shape)
    # coeffs = [aL, dL, ..., d1]; part k (d1 first) is coefficient list entry L - k
    for k in range(len(coeffs)):
        idx = level - k if k < level else 0
        alone = [c if i == idx else np.zeros_like(c) for i, c in enumerate(coeffs)]
        parts[k] = pywt.waverec(alone, w, mode=mode, axis=-1)[..., :n]
    return parts


@register_model
class WaveletARDrift(DriftModel):
    """Wavelet decomposition + an AR model per part (the paper's method 2).

    Parameters
    ----------
    wavelet : str
        PyWavelets discrete wavelet (the paper: ``"db3"``).
    level : int
        Decomposition levels (the paper: 4; 3 to 5 work best).
    ar_order : int or "auto"
        AR order of every part (the paper: 3), or chosen per part by
        ``criterion`` up to ``max_ar``.
    protocol : {"causal", "whole-record"}
        See the module docstring. The default is the only one usable on-line.
    window : int, optional
        Steps decomposed at each forecast origin by the causal protocol;
        default ``32 * 2**level`` (512 for level 4).
    mode : str
        PyWavelets extension mode at the ends of a record or window.
    max_ar, criterion, method
        Order search and AR estimator (as :class:`ARIMADrift`).
    average : int
        Input samples per model step.

    Attributes
    ----------
    part_names_ : list of str
    ar_ : list of ndarray
        AR coefficients of each part (unitless).
    means_ : ndarray
        Mean of each part, rad/s.
    sigma2_ : ndarray
        Innovation variance of each part's AR, (rad/s)^2.

    Notes
    -----
    Under ``"whole-record"`` the AR coefficients are fitted on the
    decomposition of the whole fit series (as the paper does). Under
    ``"causal"`` they are fitted on the end-of-window series of each part (see
    the module docstring): the values the causal forecast reads, so fit and
    use agree.
    """

    kind = "wavelet-ar"
    min_samples = 16

    def __init__(
        self,
        wavelet: str = "db3",
        level: int = 4,
        ar_order: int | str = 3,
        protocol: str = "causal",
        window: int | None = None,
        mode: str = "symmetric",
        max_ar: int = 10,
        criterion: str = "aic",
        method: str = "ols",
        average: int = 1,
    ) -> None:
        self.wavelet = wavelet
        self.level = level
        self.ar_order = ar_order
        self.protocol = protocol
        self.window = window
        self.mode = mode
        self.max_ar = max_ar
        self.criterion = criterion
        self.method = method
        self.average = average

    # ---- parameters --------------------------------------------------------------------------
    @property
    def window_(self) -> int:
        """Causal window in steps (the ``window`` parameter or its default)."""
        return int(self.window) if self.window is not None else 32 * 2 ** int(self.level)

    def _check_params(self):
        if self.protocol not in PROTOCOLS:
            raise ModelError(f"protocol must be one of {PROTOCOLS}, got {self.protocol!r}")
        if self.method not in AR_METHODS:
            raise ModelError(
                f"unknown AR method {self.method!r}; use one of {', '.join(AR_METHODS)}"
            )
        if self.criterion not in ("aic", "bic"):
            raise ModelError(f"criterion must be 'aic' or 'bic', got {self.criterion!r}")
        if self.ar_order != "auto" and (
            isinstance(self.ar_order, bool)
            or int(self.ar_order) != self.ar_order
            or self.ar_order < 0
        ):
            raise ModelError(
                f"ar_order must be a non-negative integer or 'auto', got {self.ar_order!r}"
            )
        if self.window is not None and (
            isinstance(self.window, bool) or int(self.window) != self.window
        ):
            raise ModelError(f"window must be an integer number of steps, got {self.window!r}")
        _check_wavelet(self.wavelet, self.mode, self.level, self.window_)

    def decompose(self, y: npt.ArrayLike) -> np.ndarray:
        """Parts ``d1..dL, aL`` of ``y`` (shape (level + 1, n)) with this model's wavelet."""
        return wavelet_parts(y, self.wavelet, int(self.level), self.mode)

    # ---- fitting -------------------------------------------------------------------------------
    def end_filters(self) -> np.ndarray:
        """FIR filters ``h`` (level + 1, window): the last value of part k is ``h[k] @ window``.

        The decomposition is linear, so the last sample of each part of a
        window is a fixed linear combination of the window's samples; its
        weights are the parts' last values for the unit vectors.
        """
        W = self.window_
        key = (self.wavelet, int(self.level), self.mode, W)
        cached = getattr(self, "_end_filters", None)
        if cached is None or cached[0] != key:
            # row i of the identity is the unit vector e_i; its parts' last values are h[:, i]
            cached = (key, self.decompose(np.eye(W))[:, :, -1].copy())
            self._end_filters = cached
        return cached[1]

    def end_of_window_parts(self, y: npt.ArrayLike) -> np.ndarray:
        """Series ``e_k(t)``, shape (level + 1, n - window + 1): part k's value at the end of the
        window ``y[t - window + 1 : t + 1]``, for t = window - 1 .. n - 1 (causal in t)."""
        h = self.end_filters()
        y = np.asarray(y, dtype=np.float64)
        # np.convolve is exact and reads, for output t, only y[t - window + 1 .. t]
        return np.array([np.convolve(y, hk[::-1], mode="valid") for hk in h])

    def _fit(self, y):
        self._check_params()
        if self.protocol == "causal" and y.size < self.window_ + self.min_samples:
            raise ModelError(
                f"the causal protocol needs at least window + {self.min_samples} = "
                f"{self.window_ + self.min_samples} steps to fit (the AR of each part "
                f"is fitted on end-of-window values); got {y.size} (give a smaller "
                "window)"
            )
        # the causal forecast reads end-of-window values: fit the AR on exactly those
        parts = self.end_of_window_parts(y) if self.protocol == "causal" else self.decompose(y)
        self.part_names_ = part_names(int(self.level))
        ars, means, sigma2, bse, orders = [], [], [], [], []
        for part in parts:
            if self.ar_order == "auto":
                max_p = min(int(self.max_ar), (part.size - 2) // 3)
                p, _ = select_ar_order(part, max_p, criterion=self.criterion, method=self.method)
            else:
                p = int(self.ar_order)
            if part.size < 3 * (p + 1):
                raise ModelError(
                    f"{part.size} values per part are too few for an AR({p}); "
                    "give a longer series or a smaller window"
                )
            res = fit_ar(part, p, method=self.method)
            ars.append(res.params)
            means.append(res.mean)
            sigma2.append(res.sigma2)
            bse.append(res.bse)
            orders.append(p)
        self.ar_, self.bse_ = ars, bse
        self.means_, self.sigma2_ = np.array(means), np.array(sigma2)
        self.orders_ = orders
        self.tails_ = [parts[k][-self._r(k) :].copy() for k in range(len(parts))]

    def _r(self, k):
        return max(self.ar_[k].size, 1)

    # ---- forecasting ---------------------------------------------------------------------------
    def _forecast_parts(self, part_tails, steps):
        """Per-part forecasts (level + 1, m, steps) from stacked tails [(m, r_k)]."""
        out = []
        for k, tail in enumerate(part_tails):
            ar = self.ar_[k]
            p = ar.size
            w = np.concatenate([tail - self.means_[k], np.zeros((tail.shape[0], steps))], axis=1)
            n0 = tail.shape[1]
            for s in range(steps):
                t = n0 + s
                w[:, t] = w[:, t - p : t] @ ar[::-1] if p else 0.0
            out.append(w[:, n0:] + self.means_[k])
        return np.array(out)

    def _check_steps(self, steps):
        if isinstance(steps, bool) or int(steps) != steps or steps < 1:
            raise ModelError(f"steps must be a positive integer, got {steps!r}")
        return int(steps)

    def forecast(  # type: ignore[override]  # return_std adds the (mean, std) pair
        self,
        steps: int,
        history: npt.ArrayLike | None = None,
        *,
        origin: int | None = None,
        parts: bool = False,
        return_std: bool = False,
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Forecast 1..``steps`` model steps ahead (rad/s).

        Parameters
        ----------
        steps : int
        history : array_like, optional
            Series at the model step. Default: the end of the fit data.
        origin : int, optional
            Index in ``history`` of the forecast origin (default: its last
            sample). Under ``"causal"`` nothing after it is read; under
            ``"whole-record"`` the whole ``history`` is decomposed first, so
            an origin inside it has seen the samples after it.
        parts : bool
            Return the per-part forecasts, shape (level + 1, steps), instead of their sum.
        return_std : bool
            Also return the forecast standard deviation at each lead
            (:meth:`forecast_std`; with ``parts``, per part, shape (level + 1, steps)).
        """
        mean = self._forecast_mean(steps, history, origin, parts)
        if not return_std:
            return mean
        std = self.part_forecast_std(steps)
        return mean, (std if parts else self.forecast_std(steps))

    def part_forecast_std(self, steps: int) -> np.ndarray:
        """Per-part forecast standard deviations (level + 1, steps): part k's AR(p) with
        innovation variance ``sigma2_k``, ``sqrt(sigma2_k sum_{j<h} psi_kj^2)`` from the
        psi-weights of ``1 / phi_k(B)`` (the fitted parameters taken as known)."""
        self._check_fitted()
        steps = self._check_steps(steps)
        impulse = np.zeros(steps)
        impulse[0] = 1.0
        out = []
        for ar, s2 in zip(self.ar_, self.sigma2_, strict=True):
            psi = scipy.signal.lfilter([1.0], np.r_[1.0, -ar], impulse)
            out.append(np.sqrt(s2 * np.cumsum(psi * psi)))
        return np.array(out)

    def forecast_std(self, steps: int) -> np.ndarray:
        """Standard deviation (rad/s) of the summed forecast at leads 1..``steps``.

        What it means here: the parts' ARs are taken as **independent** processes
        with their fitted innovation variances, so the variance is the sum of
        the parts' AR forecast-error variances (:meth:`part_forecast_std`). The
        parts of one series are not independent (neighbouring wavelet bands
        overlap, and the causal end-of-window parts of one window share its
        samples), so this is the model's own statement of uncertainty, not the
        forecast error of the rate itself; :func:`driftkf.evaluate` measures that.
        """
        return np.sqrt(np.sum(self.part_forecast_std(steps) ** 2, axis=0))

    def _forecast_mean(self, steps, history, origin, parts):
        self._check_fitted()
        steps = self._check_steps(steps)
        if history is None:
            if origin is not None:
                raise ModelError("origin needs a history")
            per_part = self._forecast_parts([t[None, :] for t in self.tails_], steps)[:, 0]
        else:
            h = check_series(history, name="forecast history", min_length=1)
            o = h.size - 1 if origin is None else int(origin)
            per_part = self.forecast_origins(h, [o], steps, parts=True)[:, 0]
        return per_part if parts else per_part.sum(axis=0)

    def forecast_origins(
        self, y: npt.ArrayLike, origins: npt.ArrayLike, steps: int, *, parts: bool = False
    ) -> np.ndarray:
        """Forecasts from many origins of one series, under this model's protocol.

        Causal: the forecast from origin ``o`` decomposes ``y[o - window + 1 : o + 1]``
        only (all windows at once). Whole-record: ``y`` is decomposed once
        and each forecast starts from the parts at ``o``.

        Returns
        -------
        ndarray, shape (len(origins), steps), or (level + 1, len(origins), steps) with ``parts``.
        """
        self._check_fitted()
        steps = self._check_steps(steps)
        y = np.asarray(y, dtype=np.float64)
        origins = np.asarray(origins, dtype=np.int64).reshape(-1)
        if origins.size == 0:
            raise ModelError("no forecast origins")
        if origins.max() >= y.size or origins.min() < 0:
            raise ModelError(f"forecast origins must lie inside the series of {y.size} steps")
        r_max = max(self._r(k) for k in range(len(self.ar_)))
        if self.protocol == "causal":
            W = self.window_
            need = W + r_max - 2
            if origins.min() < need:
                raise ModelError(
                    f"the causal protocol needs window + AR order - 1 = {need + 1} "
                    f"steps of history up to each forecast origin; origin "
                    f"{origins.min()} has {origins.min() + 1}"
                )
            if not np.all(np.isfinite(y[: origins.max() + 1])):
                raise InputError("forecast history has NaN/inf values")
            # the end-of-window values at o - r_max + 1 .. o: windows ending there, nothing later
            ends = origins[:, None] + np.arange(1 - r_max, 1)  # (m, r_max)
            windows = sliding_window_view(y[: origins.max() + 1], W)[ends - W + 1]  # (m, r_max, W)
            e = windows @ self.end_filters().T  # (m, r_max, L+1)
            tails = [e[:, r_max - self._r(k) :, k] for k in range(len(self.ar_))]
        else:
            if origins.min() + 1 < r_max:
                raise ModelError(f"forecast origin {origins.min()} leaves too little history")
            if not np.all(np.isfinite(y)):
                raise InputError("series has NaN/inf values")
            decomposed = self.decompose(y)  # (L+1, n)
            tails = [
                decomposed[k][origins[:, None] + np.arange(1 - self._r(k), 1)]
                for k in range(len(self.ar_))
            ]
        per_part = self._forecast_parts(tails, steps)
        return per_part if parts else per_part.sum(axis=0)

    # ---- state space -----------------------------------------------------------------------------
    def state_space(self) -> StateSpace:
        """Block diagonal of the per-part AR models; ``H`` adds the parts.

        Each part is an AR(p) in Harvey form plus its constant mean (see
        :func:`driftkf.models.arima_state_space`), its ``P0`` from the
        discrete Lyapunov equation. ``x0`` holds the parts at the end of the
        fit data as this model's protocol computes them, so the state-space
        forecast equals :meth:`forecast`.
        """
        self._check_fitted()
        blocks = []
        for k in range(len(self.ar_)):
            x0 = arima_state(self.tails_[k], self.ar_[k], [], 0, self.means_[k])
            # an OLS AR(p) on a smooth part can come out (barely) explosive: no stationary P0
            # exists then, and that part starts diffuse (1e6 x its innovation variance)
            blocks.append(
                arima_state_space(
                    self.ar_[k],
                    [],
                    0,
                    self.means_[k],
                    self.sigma2_[k],
                    self.dt_,
                    x0=x0,
                    include_mean=True,
                    variance_scale=self.sigma2_[k],
                    nonstationary="diffuse",
                )
            )
        return block_diag(*blocks, prefixes=[f"{name}." for name in self.part_names_])

    # ---- reports -------------------------------------------------------------------------------
    def summary(self) -> str:
        lines = [
            super().summary(),
            f"  protocol: {PROTOCOL_TEXT[self.protocol]}"
            + (f" (window {self.window_} steps)" if self.protocol == "causal" else ""),
            f"  wavelet {self.wavelet}, {self.level} levels, mode {self.mode}; "
            f"AR per part by {self.method}"
            + (
                f", order by {self.criterion.upper()} up to {self.max_ar}"
                if self.ar_order == "auto"
                else ""
            ),
        ]
        for k, name in enumerate(self.part_names_):
            coefs = ", ".join(f"{c:.4f}" for c in self.ar_[k])
            lines.append(
                f"    {name:>3}: AR({self.orders_[k]}) [{coefs}]  mean {self.means_[k]:.4g} rad/s, "
                f"sigma2 {self.sigma2_[k]:.4g} (rad/s)^2"
            )
        return "\n".join(lines)

    def _fitted_state(self):
        return {
            "protocol": self.protocol,
            "window": self.window_,
            "causal_fit": _CAUSAL_FIT,
            "part_names": self.part_names_,
            "orders": self.orders_,
            "ar": self.ar_,
            "bse": self.bse_,
            "means": self.means_,
            "sigma2": self.sigma2_,
            "tails": self.tails_,
        }

    def _set_fitted_state(self, s):
        if s["protocol"] != self.protocol:
            raise ValueError("fitted protocol differs from the parameter")
        if self.protocol == "causal" and s.get("causal_fit") != _CAUSAL_FIT:
            # older files hold ARs fitted on interior parts: their forecasts are not this model's
            raise ValueError(
                "causal wavelet-AR fitted by an older driftkf (AR on interior parts, "
                "not end-of-window parts); refit it"
            )
        self.part_names_ = list(s["part_names"])
        self.orders_ = [int(p) for p in s["orders"]]
        self.ar_ = [np.asarray(a, dtype=float).reshape(-1) for a in s["ar"]]
        self.bse_ = [np.asarray(a, dtype=float).reshape(-1) for a in s["bse"]]
        self.means_ = np.asarray(s["means"], dtype=float).reshape(-1)
        self.sigma2_ = np.asarray(s["sigma2"], dtype=float).reshape(-1)
        self.tails_ = [np.asarray(a, dtype=float).reshape(-1) for a in s["tails"]]
        if not (len(self.ar_) == len(self.tails_) == self.means_.size == int(self.level) + 1):
            raise ValueError("fitted state does not match the level")
