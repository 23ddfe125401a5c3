"""Temperature-dependent gyro bias: a polynomial in ``T - T_ref`` per axis.

The thermal part of a MEMS gyro's drift is a smooth function of the die
temperature ``T`` (deg C)::

    c(T) = sum_{k=0}^{p} a_k (T_c - T_ref)^k,   T_c = clip(T, T_min, T_max)

per axis, in rad/s, with ``p`` in 0..3. Outside the fitted temperature range
the curve is held at its edge value (clamped) and the samples concerned are
flagged, which is what ArduPilot (``AP_InertialSensor_tempcal``) and PX4
(``temperature_compensation``) do with their ``TMIN``/``TMAX`` parameters.
The total drift of a gyro is ``c(T) + s(t)`` with ``s`` any stochastic model
of this package (noise sum, ARIMA, wavelet-AR); :func:`thermal_state_space`
gives the ``c(T)`` part as a state space with a known input so it joins the
stochastic part in one Kalman filter.

Two fitting modes:

``method="select"`` (default)
    Bin the still data into ``bin_s`` means (time, temperature, gyro), then
    choose the order 0..``max_order`` of each axis by blocked cross-validation
    over time: the bins are cut into ``folds`` contiguous blocks; each block is
    predicted by the curve fitted on the others (clamped to *their* range, as
    the deployed curve would be). The lowest order whose held-out mean square
    error is within ``tolerance`` of the best is kept, so a small temperature
    swing (where a slope only fits the stochastic drift) falls back to order 0.
``method="tempcal"``
    ArduPilot's offline ``Tools/scripts/tempcal_IMU.py``: a moving average of
    ``int(n / duration) * 2`` samples (2 s) over gyro and temperature, then
    ``numpy.polyfit`` of order 3 in ``T - 35``; the range is the smoothed
    temperature's min and max. No selection.

References
----------
.. [1] ArduPilot, ``Tools/scripts/tempcal_IMU.py`` and
   ``libraries/AP_InertialSensor/AP_InertialSensor_tempcal.cpp``
   (INS_TCALn_* parameters, 35 degC reference, clamping to TMIN/TMAX).
.. [2] PX4, "Thermal Calibration and Compensation" (TC_G* parameters,
   ``offset = X0 + X1 dT + X2 dT^2 + X3 dT^3``, temperature clipped to TMIN/TMAX).
.. [3] S. Arlot and A. Celisse, "A survey of cross-validation procedures for
   model selection", Statistics Surveys 4, 2010 (blocked CV for dependent data).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .._errors import InputError, ModelError, NotFittedError
from .._output import atomic_write_text, json_ready
from ..statespace import StateSpace

if TYPE_CHECKING:
    from typing_extensions import Self


__all__ = [
    "ThermalDrift",
    "check_temperature",
    "thermal_state_space",
    "thermal_inputs",
    "save_thermal",
    "load_thermal",
    "is_thermal_file",
    "thermal_coefficient_states",
    "thermal_rows",
    "THERMAL_FORMAT",
    "TEMPCAL_REF_DEGC",
    "TEMPERATURE_RANGE_DEGC",
    "drop_unfilled_zeros",
]

#: JSON tag of a saved set of thermal curves.
THERMAL_FORMAT = "driftkf-thermal"
#: tempcal_IMU.py's and ArduPilot's fixed reference temperature (TEMP_REF).
TEMPCAL_REF_DEGC = 35.0
#: A logged temperature outside this range is not a temperature (a dead or unset sensor).
TEMPERATURE_RANGE_DEGC = (-40.0, 100.0)
_AXES = ("x", "y", "z")


def check_temperature(
    temperature: npt.ArrayLike, n: int | None = None, *, name: str = "temperature"
) -> np.ndarray:
    """The temperature as a float64 ``(n,)`` array, or InputError if it is missing in effect.

    Real logs carry a temperature field that is 0.0 throughout (not filled),
    constant (a dead sensor) or far outside -40..100 degC (an unset value);
    each of these is refused with its own message.
    """
    T = np.asarray(temperature, dtype=np.float64).reshape(-1)
    if n is not None and T.size != n:
        raise InputError(f"{name} has {T.size} samples, the gyro has {n}")
    if T.size == 0:
        raise InputError(f"{name} is empty")
    if not np.all(np.isfinite(T)):
        raise InputError(f"{name} has {int(np.sum(~np.isfinite(T)))} non-finite samples")
    if np.all(T == 0.0):
        raise InputError(f"{name} is 0.0 throughout: the log carries no temperature")
    lo, hi = TEMPERATURE_RANGE_DEGC
    if T.min() < lo or T.max() > hi:
        raise InputError(
            f"{name} spans {T.min():.1f}..{T.max():.1f} degC, outside {lo:g}..{hi:g}"
            f" degC: not a sensor temperature"
        )
    if np.ptp(T) == 0.0:
        raise InputError(
            f"{name} is constant ({T[0]:.2f} degC): a dead temperature sensor, "
            f"no thermal curve can be fitted"
        )
    return T


#: Exact 0.0 samples of a temperature whose other samples are all at least this far from 0 degC
#: are unfilled records (telemetry packets without the field), not readings.
UNFILLED_MARGIN_DEGC = 5.0


def drop_unfilled_zeros(
    times: npt.ArrayLike, temperature: npt.ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """``(times, temperature)`` without the exact-0.0 samples that are unfilled records.

    A log whose temperature is 0.0 in some records and at least
    :data:`UNFILLED_MARGIN_DEGC` away from 0 in every other one (a real tlog:
    ``bruno_2021-12-08-14-59-44.tlog``, 0.0 and 37-44 degC) did not measure 0 degC there;
    those samples count as missing. A temperature near 0 degC keeps its zeros.
    """
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    T = np.asarray(temperature, dtype=np.float64).reshape(-1)
    zero = T == 0.0
    if zero.any() and not zero.all() and np.min(np.abs(T[~zero])) >= UNFILLED_MARGIN_DEGC:
        return t[~zero], T[~zero]
    return t, T


def _check_gyro(gyro):
    g = np.asarray(gyro, dtype=np.float64)
    if g.ndim == 1:
        g = g[:, None]
    if g.ndim != 2 or g.shape[1] not in (1, 2, 3) or g.shape[0] == 0:
        raise InputError(f"gyro must be (n,) or (n, 3) in rad/s, got shape {g.shape}")
    if not np.all(np.isfinite(g)):
        raise InputError("gyro has non-finite samples")
    return g


def _bins(t, T, g, bin_s):
    """Means of time, temperature and gyro over consecutive ``bin_s`` windows (empty: dropped)."""
    k = np.floor((t - t[0]) / bin_s).astype(np.int64)
    idx, inv, counts = np.unique(k, return_inverse=True, return_counts=True)
    mean = lambda v: np.bincount(inv, weights=v, minlength=idx.size) / counts  # noqa: E731
    return mean(t), mean(T), np.column_stack([mean(g[:, j]) for j in range(g.shape[1])]), counts


def _vander(dT, order):
    return np.vander(dT, order + 1, increasing=True)


def _lstsq(dT, y, order, w=None):
    """Ascending coefficients of the weighted least-squares polynomial of ``order``."""
    V = _vander(dT, order)
    if w is not None:
        sw = np.sqrt(w)
        V, y = V * sw[:, None], y * sw
    coef, *_ = np.linalg.lstsq(V, y, rcond=None)
    return coef


def _significant(gain, z=2.0):
    """Paired evidence over the folds: the mean gain exceeds ``z`` standard errors.

    The folds interleave blocks over the whole record, so their errors are
    nearly independent draws; a gain within their scatter is not evidence.
    """
    gain = np.asarray(gain, dtype=np.float64)
    if gain.size < 2:
        return bool(gain.sum() > 0)
    se = gain.std(ddof=1) / np.sqrt(gain.size)
    return bool(gain.mean() > z * se)


def _polyfit3(x, Y):
    """``numpy.polyfit(x, Y[:, j], 3)`` of every column at once, ascending (n_cols, 4).

    The same column-scaled least squares numpy.polyfit solves (it uses an SVD
    of the n x 4 matrix); here the 4 x 4 normal equations of the scaled
    Vandermonde matrix with one step of iterative refinement, which agrees
    with polyfit to rounding (1e-12 relative on the tests) at a few passes
    over the data, for every axis at once; polyfit's own SVD least squares
    when the range is so narrow that the normal equations are ill-conditioned.
    """
    V = np.vander(x, 4)
    scale = np.sqrt((V * V).sum(axis=0))
    V /= scale
    G = V.T @ V
    if np.linalg.cond(G) > 1e8:
        # a narrow temperature range: the normal equations would lose digits; use polyfit's SVD
        c, *_ = np.linalg.lstsq(V, Y, rcond=len(x) * np.finfo(np.float64).eps)
    else:
        c = np.linalg.solve(G, V.T @ Y)
        c += np.linalg.solve(G, V.T @ (Y - V @ c))  # refinement: the residual's correction
    return (c.T / scale)[:, ::-1]


def _tempcal_moving_average(v, w):
    """tempcal_IMU.py's filter: the 'valid' part of a ``w``-sample running mean, by cumsum."""
    c = np.cumsum(v)
    c[w:] = c[w:] - c[:-w]
    return c[w - 1 :] / w


class ThermalDrift:
    """Thermal gyro bias ``c(T)``: one polynomial in ``T - t_ref`` per axis.

    Parameters
    ----------
    method : {"select", "tempcal"}
        ``"select"``: order 0..``max_order`` per axis by blocked cross-validation
        over time. ``"tempcal"``: ArduPilot ``tempcal_IMU.py``'s fit (2 s moving
        average, order 3, reference 35 degC).
    max_order : int
        Highest order tried by ``"select"`` (0..3).
    t_ref : float
        Reference temperature of the polynomial in degC (35, ArduPilot's).
    folds : int
        Folds of the blocked cross-validation (>= 2): the still time is cut into
        blocks of ``block_s`` and block ``b`` is held out in fold ``b % folds``.
    bin_s : float
        ``"select"`` fits bin means over this many seconds (the thermal curve is
        slow; the bins make the fit cost one pass over the data).
    block_s : float
        Length of the cross-validation blocks in seconds of (still) data; longer
        than the correlation time of the stochastic drift keeps folds apart.
    holdout : float
        Fraction of the data, at the end in time, of the forward check: a
        thermal term is kept only if the curve fitted on the first part also
        predicts this last part better than the constant offset.
    tolerance : float
        A lower order is kept when its held-out mean square error is at most
        ``1 + tolerance`` times the best one's.
    min_gain : float
        A thermal term (order > 0) is kept only if it lowers the held-out mean
        square error of the offset by at least this fraction both in the
        cross-validation and in the forward check (which extrapolates,
        unclamped: a slope that only fitted the stochastic drift does not carry
        to later data), and its cross-validated gain exceeds two standard
        errors of the per-fold gains.
    smooth_s : int
        ``"tempcal"`` moving-average width in s (tempcal_IMU.py uses 2).
    min_order : int
        ``"select"`` chooses among the orders ``min_order..max_order`` only; with
        ``min_order >= 1`` the thermal term is forced (no decline): what
        ``driftkf correct --temperature on`` asks for. Default 0.

    Attributes
    ----------
    coef_ : ndarray, shape (n_axes, 4)
        Ascending coefficients ``a_0..a_3`` (rad/s/degC^k) of each axis; unused
        orders are 0.
    order_ : ndarray of int, shape (n_axes,)
        The order of each axis.
    t_ref_, t_min_, t_max_ : float
        Reference and the temperature range the curve is valid for (degC).
    cv_mse_, forward_mse_ : ndarray, shape (n_axes, max_order + 1) or None
        Held-out mean square error of each order (rad/s)^2, blocked
        cross-validation and forward check (``"select"``).
    rms_constant_, rms_curve_ : ndarray, shape (n_axes,)
        Held-out RMS (rad/s) of order 0 and of the chosen order (``"select"``).
    swing_ : float
        ``t_max_ - t_min_`` (degC).
    n_samples_ : int
        Samples used.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 1200, 0.02); T = 35 - 40 * np.exp(-t / 400)
    >>> noise = 1e-3 * np.random.default_rng(0).normal(size=(t.size, 3))
    >>> g = 1e-4 * (T - 35)[:, None] * [1, -2, 0.5] + noise
    >>> m = ThermalDrift().fit(t, g, T)
    >>> bool(m.order_.min() >= 1), m.t_ref_
    (True, 35.0)
    """

    def __init__(
        self,
        method: str = "select",
        max_order: int = 3,
        t_ref: float = TEMPCAL_REF_DEGC,
        folds: int = 5,
        bin_s: float = 1.0,
        block_s: float = 30.0,
        holdout: float = 0.3,
        tolerance: float = 0.02,
        min_gain: float = 0.1,
        smooth_s: float = 2,
        min_order: int = 0,
    ) -> None:
        self.method = method
        self.max_order = max_order
        self.t_ref = t_ref
        self.folds = folds
        self.bin_s = bin_s
        self.block_s = block_s
        self.holdout = holdout
        self.tolerance = tolerance
        self.min_gain = min_gain
        self.smooth_s = smooth_s
        self.min_order = min_order

    # ------------------------------------------------------------------ fit
    def fit(
        self,
        t: npt.ArrayLike,
        gyro: npt.ArrayLike,
        temperature: npt.ArrayLike,
        *,
        mask: npt.ArrayLike | None = None,
    ) -> Self:
        """Fit the curve(s) from a stationary recording (or its still samples).

        Parameters
        ----------
        t : array_like, shape (n,)
            Sample times in s, increasing.
        gyro : array_like, shape (n,) or (n, n_axes)
            Gyro output in rad/s while the sensor is still (true rate zero, or
            a known constant such as the earth rate, which lands in ``a_0``).
        temperature : array_like, shape (n,)
            Sensor temperature in degC.
        mask : array_like of bool, shape (n,), optional
            Samples to use (e.g. the still segments of a log).

        Returns
        -------
        self

        Raises
        ------
        InputError
            Shapes that do not match, non-finite values, a temperature that is
            missing in effect (see :func:`check_temperature`).
        ModelError
            Unknown method or hyper-parameters out of range, too few samples.
        """
        if self.method not in ("select", "tempcal"):
            raise ModelError(
                f"unknown ThermalDrift method {self.method!r}; use 'select' or 'tempcal'"
            )
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        g = _check_gyro(gyro)
        if t.size != g.shape[0]:
            raise InputError(f"t has {t.size} samples, gyro has {g.shape[0]}")
        if t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
            raise InputError("t must be finite and non-decreasing with at least 2 samples")
        T = np.asarray(temperature, dtype=np.float64).reshape(-1)
        if T.size != t.size:
            raise InputError(f"temperature has {T.size} samples, the gyro has {t.size}")
        if mask is not None:
            mask = np.asarray(mask, dtype=bool).reshape(-1)
            if mask.size != t.size:
                raise InputError(f"mask has {mask.size} samples, the gyro has {t.size}")
            t, g, T = t[mask], g[mask], T[mask]
        T = check_temperature(T)
        self.t_ref_ = float(self.t_ref)
        self.n_samples_ = int(t.size)
        if self.method == "tempcal":
            self._fit_tempcal(t, g, T)
        else:
            self._fit_select(t, g, T)
        self.swing_ = self.t_max_ - self.t_min_
        return self

    def _fit_tempcal(self, t, g, T):
        span = t[-1] - t[0]
        if not span > 0:
            raise InputError("tempcal needs samples spanning a positive time")
        w = int(t.size / span) * int(self.smooth_s)
        if w > 1:
            if t.size < w + 4:
                raise ModelError(f"tempcal needs more than {w + 4} samples, got {t.size}")
            T = _tempcal_moving_average(T, w)
            g = np.column_stack([_tempcal_moving_average(g[:, j], w) for j in range(g.shape[1])])
        self.t_min_, self.t_max_ = float(np.amin(T)), float(np.amax(T))
        self.coef_ = _polyfit3(T - self.t_ref_, g)
        self.order_ = np.full(g.shape[1], 3)
        self.cv_mse_ = self.forward_mse_ = None
        self.rms_constant_ = self.rms_curve_ = None

    def _fit_select(self, t, g, T):
        if not 0 <= int(self.max_order) <= 3:
            raise ModelError(f"max_order must be 0..3, got {self.max_order}")
        p_min = int(self.min_order)
        if not 0 <= p_min <= int(self.max_order):
            raise ModelError(f"min_order must be 0..max_order, got {self.min_order}")
        if int(self.folds) < 2:
            raise ModelError(f"folds must be >= 2, got {self.folds}")
        if not float(self.bin_s) > 0 or not float(self.block_s) >= float(self.bin_s):
            raise ModelError(
                f"need bin_s > 0 and block_s >= bin_s, got {self.bin_s}, {self.block_s}"
            )
        if not 0 < float(self.holdout) < 1:
            raise ModelError(f"holdout must be in (0, 1), got {self.holdout}")
        tb, Tb, gb, wb = _bins(t, T, g, float(self.bin_s))
        p_max, K = int(self.max_order), int(self.folds)
        n_blocks = max(int(np.ceil(tb.size * float(self.bin_s) / float(self.block_s))), K)
        if tb.size < max(K * (p_max + 2), 3 * (p_max + 2)):
            raise ModelError(
                f"{tb.size} bins of {self.bin_s:g} s are too few for {K}-fold "
                f"selection up to order {p_max}; record longer"
            )
        self.t_min_, self.t_max_ = float(Tb.min()), float(Tb.max())
        # Interleaved blocks: block b (of still time) belongs to fold b % K.
        block = np.minimum((np.arange(tb.size) * n_blocks) // tb.size, n_blocks - 1)
        splits = [(block % K != k, block % K == k) for k in range(K)]
        mse, mse_folds = self._heldout(Tb, gb, wb, splits, p_max, per_split=True)
        # Forward: fit on the first part in time, predict the rest (how a curve is used).
        cut = int(round((1.0 - float(self.holdout)) * tb.size))
        fwd = np.arange(tb.size) < cut
        mse_fwd = self._heldout(Tb, gb, wb, [(fwd, ~fwd)], p_max, clamp=False)
        tol = 1.0 + float(self.tolerance)
        order = np.zeros(g.shape[1], dtype=int)
        coef = np.zeros((g.shape[1], 4))
        for j in range(g.shape[1]):
            ok = np.nonzero(mse[j, p_min:] <= tol * mse[j, p_min:].min())[0]
            p = p_min + int(ok[0])
            # A thermal term is kept only if it also predicts the later data better than
            # the offset: on small swings a slope fits the stochastic drift, not the curve.
            gain = 1.0 - float(self.min_gain)
            if (
                p > 0
                and p_min == 0
                and not (
                    mse_fwd[j, p] < gain * mse_fwd[j, 0]
                    and mse[j, p] < gain * mse[j, 0]
                    and _significant(mse_folds[:, j, 0] - mse_folds[:, j, p])
                )
            ):
                p = 0
            order[j] = p
            coef[j, : p + 1] = _lstsq(Tb - self.t_ref_, gb[:, j], p, wb)
        self.coef_, self.order_, self.cv_mse_, self.forward_mse_ = coef, order, mse, mse_fwd
        self.rms_constant_ = np.sqrt(mse[:, 0])
        self.rms_curve_ = np.sqrt(mse[np.arange(g.shape[1]), order])

    def _heldout(self, Tb, gb, wb, splits, p_max, clamp=True, per_split=False):
        """Weighted held-out mean square error (n_axes, p_max + 1) over the (train, test) splits.

        The held-out temperatures are clamped to the training range (as the
        deployed curve is clamped to its fitted range) unless ``clamp`` is
        False. ``per_split``: also the (n_splits, n_axes, p_max + 1) errors of
        each split, each normalised by its own weight.
        """
        sse = np.zeros((len(splits), gb.shape[1], p_max + 1))
        w = np.zeros(len(splits))
        for i, (tr, te) in enumerate(splits):
            if tr.sum() < p_max + 2 or not te.any():
                continue
            dtr = Tb[tr] - self.t_ref_
            dte = (np.clip(Tb[te], Tb[tr].min(), Tb[tr].max()) if clamp else Tb[te]) - self.t_ref_
            for p in range(p_max + 1):
                V = _vander(dte, p)
                for j in range(gb.shape[1]):
                    r = gb[te, j] - V @ _lstsq(dtr, gb[tr, j], p, wb[tr])
                    sse[i, j, p] = np.sum(wb[te] * r * r)
            w[i] = np.sum(wb[te])
        mse = sse.sum(axis=0) / w.sum()
        if per_split:
            used = w > 0
            return mse, sse[used] / w[used][:, None, None]
        return mse

    # ------------------------------------------------------------------ use
    def _check_fitted(self):
        if not hasattr(self, "coef_"):
            raise NotFittedError("ThermalDrift is not fitted: call fit() first")

    def clamp(self, temperature: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """``(T_c, outside)``: the temperature clipped to the valid range, and where it was."""
        self._check_fitted()
        T = np.asarray(temperature, dtype=np.float64)
        return np.clip(T, self.t_min_, self.t_max_), (self.t_min_ > T) | (self.t_max_ < T)

    def predict(self, temperature: npt.ArrayLike, *, constant: bool = True) -> np.ndarray:
        """Thermal drift ``c(T)`` in rad/s, shape ``(n, n_axes)`` (clamped outside the range).

        ``constant=False`` leaves out ``a_0`` (the part ArduPilot leaves to INS_GYROFFS).
        """
        Tc, _ = self.clamp(np.asarray(temperature, dtype=np.float64).reshape(-1))
        c = self.coef_.copy()
        if not constant:
            c[:, 0] = 0.0
        return _vander(Tc - self.t_ref_, 3) @ c.T

    def thermal_drift(self, temperature: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """``(drift, outside)``: :meth:`predict` and which samples are outside the fitted range."""
        T = np.asarray(temperature, dtype=np.float64).reshape(-1)
        return self.predict(T), self.clamp(T)[1]

    def coefficients_about(self, t0: float) -> np.ndarray:
        """Ascending coefficients, shape (n_axes, 4), of the same curves in powers of ``T - t0``.

        Exact re-expansion (binomial shift), used to export to a reference other
        than ``t_ref_`` (PX4's TREF, ArduPilot's fixed 35 degC).
        """
        self._check_fitted()
        d = self.t_ref_ - float(t0)  # T - t_ref = (T - t0) - d
        out = np.zeros_like(self.coef_)
        for k in range(4):
            for i in range(k + 1):
                out[:, i] += self.coef_[:, k] * math.comb(k, i) * (-d) ** (k - i)
        return out

    @property
    def is_constant(self) -> bool:
        """True when every axis chose order 0: the evidence declined the thermal term."""
        self._check_fitted()
        return bool(np.all(self.order_ == 0))

    def summary(self) -> dict[str, Any]:
        """JSON-ready dict: method, orders, range, coefficients and the held-out evidence."""
        self._check_fitted()
        d = {
            "kind": "thermal",
            "method": self.method,
            "t_ref_degC": self.t_ref_,
            "t_min_degC": self.t_min_,
            "t_max_degC": self.t_max_,
            "swing_degC": self.swing_,
            "order": self.order_.tolist(),
            "coef_ascending_rad_s_per_degC_k": self.coef_.tolist(),
            "n_samples": self.n_samples_,
            "declined": self.is_constant,
        }
        if self.cv_mse_ is not None:
            d["heldout_rms_rad_s"] = {
                "constant": self.rms_constant_.tolist(),
                "chosen": self.rms_curve_.tolist(),
                "by_order": np.sqrt(self.cv_mse_).tolist(),
                "forward_by_order": np.sqrt(self.forward_mse_).tolist(),
            }
        return json_ready(d)

    # ------------------------------------------------------------------ persistence
    def to_dict(self) -> dict[str, Any]:
        """Hyper-parameters and fitted values as a JSON-ready dict."""
        self._check_fitted()
        params = {
            k: getattr(self, k)
            for k in (
                "method",
                "max_order",
                "t_ref",
                "folds",
                "bin_s",
                "block_s",
                "holdout",
                "tolerance",
                "min_gain",
                "smooth_s",
            )
        }
        fitted = {
            "coef_": self.coef_,
            "order_": self.order_,
            "t_ref_": self.t_ref_,
            "t_min_": self.t_min_,
            "t_max_": self.t_max_,
            "n_samples_": self.n_samples_,
            "cv_mse_": self.cv_mse_,
            "forward_mse_": self.forward_mse_,
        }
        return json_ready({"kind": "thermal", "params": params, "fitted": fitted})

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ThermalDrift:
        try:
            m = cls(**d["params"])
            f = d["fitted"]
            m.coef_ = np.asarray(f["coef_"], dtype=np.float64).reshape(-1, 4)
            m.order_ = np.asarray(f["order_"], dtype=int).reshape(-1)
            m.t_ref_, m.t_min_, m.t_max_ = (
                float(f["t_ref_"]),
                float(f["t_min_"]),
                float(f["t_max_"]),
            )
            m.n_samples_ = int(f["n_samples_"])
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"not a thermal model: {exc}") from None
        m.cv_mse_ = None if f.get("cv_mse_") is None else np.asarray(f["cv_mse_"], dtype=np.float64)
        m.forward_mse_ = (
            None
            if f.get("forward_mse_") is None
            else np.asarray(f["forward_mse_"], dtype=np.float64)
        )
        m.rms_constant_ = None if m.cv_mse_ is None else np.sqrt(m.cv_mse_[:, 0])
        m.rms_curve_ = (
            None if m.cv_mse_ is None else np.sqrt(m.cv_mse_[np.arange(m.order_.size), m.order_])
        )
        m.swing_ = m.t_max_ - m.t_min_
        return m

    def __repr__(self):
        if not hasattr(self, "coef_"):
            return f"ThermalDrift(method={self.method!r})"
        return (
            f"ThermalDrift(method={self.method!r}, order={self.order_.tolist()}, "
            f"range={self.t_min_:.1f}..{self.t_max_:.1f} degC)"
        )


def save_thermal(
    path: str | os.PathLike[str],
    models: dict[int, ThermalDrift],
    *,
    force: bool = False,
    source: dict[str, Any] | None = None,
    inputs: Sequence[str | os.PathLike[str]] = (),
) -> None:
    """Write thermal curves, one per IMU instance (``{0: ThermalDrift, 1: ...}``), as JSON.

    ``inputs``: files the output must not overwrite (the log it was fitted on).
    """
    if not models:
        raise InputError("no thermal model to save")
    d = {
        "format": THERMAL_FORMAT,
        "version": 1,
        "source": source,
        "imus": {str(int(k)): m.to_dict() for k, m in models.items()},
    }
    atomic_write_text(path, json.dumps(d, indent=2) + "\n", force=force, inputs=inputs)


def load_thermal(path_or_dict: str | os.PathLike[str] | dict[str, Any]) -> dict[int, ThermalDrift]:
    """``{imu instance: ThermalDrift}`` from :func:`save_thermal`'s JSON (path or parsed dict)."""
    d = path_or_dict
    if isinstance(d, (str, os.PathLike)):
        try:
            with open(d, encoding="utf-8") as fh:
                d = json.load(fh)
        except (OSError, ValueError) as exc:
            raise InputError(
                f"cannot read thermal model {os.fspath(path_or_dict)!r}: {exc}"  # type: ignore[arg-type]
            ) from None
    if not isinstance(d, dict) or d.get("format") != THERMAL_FORMAT:
        raise InputError(f"not a {THERMAL_FORMAT} file")
    return {int(k): ThermalDrift.from_dict(v) for k, v in d["imus"].items()}


def is_thermal_file(path):
    """True when ``path`` is a JSON file saved by :func:`save_thermal`."""
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh).get("format") == THERMAL_FORMAT
    except (OSError, ValueError, AttributeError):
        return False


def thermal_state_space(model: ThermalDrift, axis: int, dt: float) -> StateSpace:
    """The thermal part of one axis as a state space with a known input.

    One state ``c`` with ``F = 0``, ``Q = 0`` and input row ``B = [a_0..a_3]``:
    ``c[k+1] = B u_k`` with ``u_k = [1, d, d^2, d^3]``, ``d = T_c - t_ref`` the
    clamped temperature *at the end of step k* (the temperature is measured, so
    the filter knows it when it predicts). Add it to a stochastic model with
    :func:`driftkf.block_diag`; the drift read-out then is ``c(T) + s``.

    Parameters
    ----------
    model : ThermalDrift
    axis : int
    dt : float
        Step in seconds.

    Returns
    -------
    StateSpace
        With ``B`` of shape (1, 4) and ``x0`` = the curve at ``t_min_`` (any
        value: the first predict overwrites it; ``P0 = 0`` as it is known).
    """
    model._check_fitted()
    b = model.coef_[int(axis)].reshape(1, 4)
    x0 = model.predict([model.t_min_])[0, int(axis)]
    # StateSpace converts array_likes (its fields are annotated as the arrays they become)
    given: dict[str, Any] = {"F": [[0.0]], "Q": [[0.0]], "H": [1.0], "x0": [x0], "P0": [[0.0]]}
    return StateSpace(**given, dt=dt, names=["thermal"], B=b)


def thermal_inputs(model: ThermalDrift, temperature: npt.ArrayLike) -> np.ndarray:
    """Inputs (n, 4) of :func:`thermal_state_space`: ``[1, d, d^2, d^3]``, ``d = T_c - t_ref``."""
    Tc, _ = model.clamp(np.asarray(temperature, dtype=np.float64).reshape(-1))
    return _vander(Tc - model.t_ref_, 3)


def thermal_coefficient_states(
    dt: float,
    *,
    order: int = 3,
    prior_std: float | npt.ArrayLike,
    walk_std: float | npt.ArrayLike = 0.0,
    x0: npt.ArrayLike | None = None,
) -> StateSpace:
    """The curve's coefficients as filter states, so a filter learns ``c(T)`` causally.

    The states ``[a_0..a_order]`` are random constants (``walk_std = 0``) or slowly
    walking ones (random walk of ``walk_std`` rad/s/degC^k per sqrt(s)); the
    drift at temperature ``T`` is ``rows(T) @ x`` with the time-varying read-out
    row of :func:`thermal_rows`. A filter therefore updates with a different
    ``H`` at each step (filterpy: ``kf.update(z, H=rows[k:k+1])``); the
    returned ``H`` is the row at ``T = t_ref`` (the read-out of ``a_0``).

    Parameters
    ----------
    dt : float
        Step in seconds.
    order : int
        0..3.
    prior_std : float or sequence
        Prior standard deviation of each coefficient (rad/s/degC^k).
    walk_std : float or sequence
        Random-walk density of each coefficient (per sqrt(s)); 0 for constants.
    x0 : sequence, optional
        Prior mean (default 0; e.g. the coefficients of a bench calibration).

    Returns
    -------
    StateSpace
    """
    order = int(order)
    if not 0 <= order <= 3:
        raise ModelError(f"order must be 0..3, got {order}")
    n = order + 1
    sd = np.broadcast_to(np.asarray(prior_std, dtype=np.float64), (n,))
    walk = np.broadcast_to(np.asarray(walk_std, dtype=np.float64), (n,))
    if np.any(sd <= 0) or np.any(walk < 0):
        raise ModelError("prior_std must be positive and walk_std >= 0")
    H = np.zeros(n)
    H[0] = 1.0
    mean = np.zeros(n) if x0 is None else np.asarray(x0, dtype=np.float64).reshape(n)
    return StateSpace(
        F=np.eye(n),
        Q=np.diag(walk**2 * float(dt)),
        H=H,
        x0=mean,
        P0=np.diag(sd**2),
        dt=dt,
        names=[f"a{k}" for k in range(n)],
        continuous=(np.zeros((n, n)), np.diag(walk**2)),
    )


def thermal_rows(
    temperature: npt.ArrayLike,
    *,
    order: int = 3,
    t_ref: float = TEMPCAL_REF_DEGC,
    t_range: tuple[float, float] | None = None,
) -> np.ndarray:
    """Read-out rows ``[1, d, .., d^order]`` (n, order + 1), ``d = T - t_ref`` (T clipped)."""
    T = np.asarray(temperature, dtype=np.float64).reshape(-1)
    if t_range is not None:
        T = np.clip(T, float(t_range[0]), float(t_range[1]))
    return _vander(T - float(t_ref), int(order))
