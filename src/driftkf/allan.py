"""Allan variance, Haar wavelet variance and the IEEE 952 noise coefficients of a gyro.

Three plain functions, each returning a small frozen result object:

- :func:`allan_variance` -- maximal-overlap ("overlapping") Allan variance at
  octave, all, or given cluster times, with chi-square confidence intervals;
- :func:`wavelet_variance` -- Haar MODWT wavelet variance (classical, or the
  robust Tukey-biweight estimator of Guerrier et al.), with chi-square
  confidence intervals;
- :func:`noise_coefficients` -- the slope-based IEEE Std 952 reading of the
  Allan deviation curve: quantisation Q, angle random walk N, bias
  instability B, rate random walk K and rate ramp R, each with the tau region
  it was read on.

Both variances are computed from cumulative sums, so each cluster time costs
a few vector operations on the series (1,000,000 samples: tens of
milliseconds for all octaves). Rates are rad/s and times seconds: a series in
other units is converted with ``units=``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.integrate
import scipy.optimize
import scipy.stats

from ._errors import InputError
from ._figures import legend_drawn, new_figure, note_empty, save_png
from ._output import atomic_path
from ._units import to_rad_s
from .series import check_fs, check_series

__all__ = [
    "AllanVariance",
    "WaveletVariance",
    "NoiseCoefficient",
    "NoiseCoefficients",
    "allan_variance",
    "wavelet_variance",
    "noise_coefficients",
    "plot_allan",
    "haar_modwt_coefficients",
    "biweight_tuning_constant",
    "chi2_interval",
]

#: Largest number of (series sample x cluster time) products ``taus="all"`` accepts.
_ALL_TAUS_WORK_LIMIT = 2e9

# Noise types of the chi-square EDF formulas (Riley, Handbook, Table 5), by the
# slope mu of AVAR(tau) ~ tau**mu that identifies them on a gyro's Allan curve.
_NOISE_BY_SLOPE = {-2: "white-pm", -1: "white-fm", 0: "flicker-fm", 1: "rw-fm", 2: "rw-fm"}
_EDF_NOISES = ("auto", "white-pm", "white-fm", "flicker-fm", "rw-fm")


# ------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------
def _prepare(y, fs, units, name):
    fs = check_fs(fs)
    y = check_series(y, name=name, min_length=4)
    y = to_rad_s(y, units)
    # The mean changes neither variance; removing it keeps the cumulative sums small,
    # so differences of them lose fewer digits on long records with a large bias.
    return y - y.mean(), fs


def _cumsum0(y):
    """Cumulative sum with a leading 0: ``c[k] = y[0] + ... + y[k-1]``."""
    c = np.empty(y.size + 1)
    c[0] = 0.0
    np.cumsum(y, out=c[1:])
    return c


def _sum_sq_second_diff_py(x, m, count):
    d = x[2 * m : 2 * m + count] - 2.0 * x[m : m + count] + x[:count]
    return float(np.dot(d, d))


try:  # one fused pass per tau instead of three temporaries: ~3x faster on long series
    import numba

    @numba.njit(cache=True)
    def _sum_sq_second_diff(x, m, count):  # pragma: no cover - compiled
        # four partial sums: faster, and the rounding error grows more slowly
        a0 = a1 = a2 = a3 = 0.0
        k = 0
        while k + 4 <= count:
            d0 = x[k + 2 * m] - 2.0 * x[k + m] + x[k]
            d1 = x[k + 1 + 2 * m] - 2.0 * x[k + 1 + m] + x[k + 1]
            d2 = x[k + 2 + 2 * m] - 2.0 * x[k + 2 + m] + x[k + 2]
            d3 = x[k + 3 + 2 * m] - 2.0 * x[k + 3 + m] + x[k + 3]
            a0 += d0 * d0
            a1 += d1 * d1
            a2 += d2 * d2
            a3 += d3 * d3
            k += 4
        while k < count:
            d0 = x[k + 2 * m] - 2.0 * x[k + m] + x[k]
            a0 += d0 * d0
            k += 1
        return (a0 + a1) + (a2 + a3)
except ImportError:  # pragma: no cover
    _sum_sq_second_diff = _sum_sq_second_diff_py  # type: ignore[assignment]


def _cluster_sizes(taus, n, fs, *, min_pairs):
    """Integer cluster sizes m (samples) from ``taus``; at least ``min_pairs`` differences each."""
    m_max = (n + 1 - min_pairs) // 2
    if isinstance(taus, str):
        if taus == "octave":
            k_max = int(math.floor(math.log2(m_max))) if m_max >= 1 else -1
            return 2 ** np.arange(k_max + 1, dtype=np.int64)
        if taus == "all":
            if n * m_max > _ALL_TAUS_WORK_LIMIT:
                raise InputError(
                    f"taus='all' on {n} samples means {m_max} cluster times of O(n) work each; "
                    "use taus='octave' or give the cluster times you need"
                )
            return np.arange(1, m_max + 1, dtype=np.int64)
        raise InputError(f"taus must be 'octave', 'all' or an array of seconds, got {taus!r}")
    t = np.atleast_1d(np.asarray(taus, dtype=np.float64))
    if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)) or np.any(t <= 0):
        raise InputError("taus must be positive finite cluster times in seconds")
    m = np.rint(t * fs)
    if np.any(np.abs(m - t * fs) > 1e-6 * np.maximum(1.0, m)) or np.any(m < 1):
        raise InputError(f"every tau must be a whole number of sample periods 1/fs = {1 / fs:g} s")
    m = m.astype(np.int64)
    if np.any(m > m_max):
        raise InputError(
            f"tau = {m.max() / fs:g} s is too long for {n} samples (longest: {m_max / fs:g} s)"
        )
    return np.unique(m)


# ------------------------------------------------------------------------------------------
# Allan variance
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class AllanVariance:
    """Overlapping Allan variance of a rate series.

    Attributes
    ----------
    taus : ndarray, shape (k,)
        Cluster times in seconds (``m / fs``).
    m : ndarray of int, shape (k,)
        Cluster sizes in samples.
    avar : ndarray, shape (k,)
        Allan variance in (rad/s)^2.
    n_terms : ndarray of int
        Number of overlapping second differences averaged at each tau.
    edf : ndarray
        Equivalent chi-square degrees of freedom used for the interval.
    ci_low, ci_high : ndarray
        Confidence interval of ``avar`` at level ``1 - alpha``.
    noise : list of str
        Noise type assumed for the EDF at each tau.
    fs : float
    n : int
        Length of the series.
    convention : str
        ``"standard"`` or ``"avar-r"`` (see :func:`allan_variance`).
    alpha : float
    """

    taus: np.ndarray
    m: np.ndarray
    avar: np.ndarray
    n_terms: np.ndarray
    edf: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    noise: list
    fs: float
    n: int
    convention: str
    alpha: float

    @property
    def adev(self) -> np.ndarray:
        """Allan deviation in rad/s."""
        return np.sqrt(self.avar)

    def to_dict(self) -> dict[str, Any]:
        return {
            "taus_s": self.taus.tolist(),
            "m": self.m.tolist(),
            "avar": self.avar.tolist(),
            "adev": self.adev.tolist(),
            "n_terms": self.n_terms.tolist(),
            "edf": self.edf.tolist(),
            "ci_low": self.ci_low.tolist(),
            "ci_high": self.ci_high.tolist(),
            "noise": list(self.noise),
            "fs_hz": self.fs,
            "n": self.n,
            "convention": self.convention,
            "alpha": self.alpha,
            "units": "(rad/s)^2",
        }


def _edf_overlapping_avar(noise, n_phase, m):
    """EDF of the overlapping AVAR for one power-law noise (Riley, Handbook, Table 5).

    ``n_phase`` is the number of phase (integrated rate) points, N + 1 for N
    rate samples.
    """
    N, m = float(n_phase), float(m)
    if noise == "white-pm":
        return (N + 1) * (N - 2 * m) / (2 * (N - m))
    if noise == "white-fm":
        return (3 * (N - 1) / (2 * m) - 2 * (N - 2) / N) * (4 * m * m) / (4 * m * m + 5)
    if noise == "flicker-fm":
        if m == 1:
            # NIST SP 1065 Table 5 squares (N - 2); allantools' edf_simple does not, which
            # would give about one degree of freedom for any N
            return 2 * (N - 2) ** 2 / (2.3 * N - 4.9)
        return 5 * N * N / (4 * m * (N + 3 * m))
    if noise == "rw-fm":
        return (N - 2) / (m * (N - 3) ** 2) * ((N - 1) ** 2 - 3 * m * (N - 1) + 4 * m * m)
    raise InputError(f"unknown noise type {noise!r}; use one of {', '.join(_EDF_NOISES)}")


def _noise_from_slopes(taus, var):
    """Per-tau noise type from the local log-log slope of a variance curve."""
    if taus.size < 2:
        return ["white-fm"] * taus.size
    logt, logv = np.log(taus), np.log(np.maximum(var, np.finfo(float).tiny))
    slope = np.gradient(logv, logt)
    mu = np.clip(np.rint(slope), -2, 2).astype(int)
    return [_NOISE_BY_SLOPE[int(k)] for k in mu]


def chi2_interval(
    var: npt.ArrayLike, edf: npt.ArrayLike, alpha: float
) -> tuple[np.ndarray, np.ndarray]:
    """Two-sided ``1 - alpha`` chi-square confidence interval (lo, hi) of variances ``var``
    with ``edf`` equivalent degrees of freedom (EDF below 1e-3 is taken as 1e-3)."""
    edf = np.maximum(edf, 1e-3)
    lo = var * edf / scipy.stats.chi2.ppf(1 - alpha / 2, edf)
    hi = var * edf / scipy.stats.chi2.ppf(alpha / 2, edf)
    return lo, hi


def allan_variance(
    y: npt.ArrayLike,
    fs: float,
    *,
    taus: str | npt.ArrayLike = "octave",
    units: str = "rad/s",
    convention: str = "standard",
    noise: str = "auto",
    alpha: float = 0.3173105078629141,
) -> AllanVariance:
    r"""Maximal-overlap Allan variance of a rate series.

    With the integrated rate :math:`x_k = \sum_{i<k} y_i` (k = 0..N) and the
    cluster size m (tau = m / fs), the estimator is

    .. math::

        \sigma^2(\tau) = \frac{1}{2 m^2 M} \sum_{k=0}^{M-1}
            (x_{k+2m} - 2 x_{k+m} + x_k)^2, \qquad M = N - 2m + 1,

    i.e. half the mean square difference of adjacent m-sample means over all
    N - 2m + 1 overlapping pairs (IEEE Std 952-1997, Annex C; Riley eq. 11).

    Parameters
    ----------
    y : array_like, shape (n,)
        Rate samples at ``fs`` Hz.
    fs : float
        Sample rate in Hz.
    taus : {"octave", "all"} or array_like
        ``"octave"``: m = 1, 2, 4, ... while a pair of clusters fits;
        ``"all"``: every m from 1 to (n - 1) // 2 + 1 (O(n^2) work: refused
        for long series); or cluster times in seconds (whole multiples of
        1/fs).
    units : str
        Units of ``y``; converted to rad/s.
    convention : {"standard", "avar-r"}
        ``"standard"`` is the estimator above. ``"avar-r"`` reproduces the R
        package ``avar`` (``avar(x, type = "mo")``, Guerrier, Molinari et
        al.), whose sum stops one pair early (M - 1 terms) but still divides
        by M; the two differ by about 1/M relative. The published ADIS16405
        reference values were made with it.
    noise : {"auto", "white-pm", "white-fm", "flicker-fm", "rw-fm"}
        Power-law noise assumed for the equivalent degrees of freedom.
        ``"auto"`` reads it at each tau from the local slope mu of
        AVAR ~ tau^mu: -2 white PM (quantisation), -1 white FM (angle random
        walk), 0 flicker FM (bias instability), +1 and above random-walk FM
        (rate random walk, ramp).
    alpha : float
        One minus the confidence level (default: the 1-sigma 68.3 % interval).

    Returns
    -------
    AllanVariance

    Raises
    ------
    InputError
        Non-finite, constant or too short series; a bad ``fs``, ``taus``,
        ``convention`` or ``noise``.

    Notes
    -----
    The interval is chi-square with EDF from the simple formulas for the
    overlapping Allan variance (Riley, Handbook, Table 5, after Howe, Allan
    and Barnes 1981): ``AVAR * edf / chi2(1 - alpha/2, edf)`` to
    ``AVAR * edf / chi2(alpha/2, edf)``.

    References
    ----------
    .. [1] IEEE Std 952-1997, "IEEE Standard Specification Format Guide and
       Test Procedure for Single-Axis Interferometric Fiber Optic Gyros",
       Annex C (Allan variance).
    .. [2] W. J. Riley, "Handbook of Frequency Stability Analysis", NIST
       Special Publication 1065, 2008, sections 5.2.4 and 5.3.
    .. [3] S. Guerrier, R. Molinari et al., R package ``avar``
       (SMAC-Group/avar), ``avar_mo_cpp``.
    """
    if convention not in ("standard", "avar-r"):
        raise InputError(f"convention must be 'standard' or 'avar-r', got {convention!r}")
    if noise not in _EDF_NOISES:
        raise InputError(f"noise must be one of {', '.join(_EDF_NOISES)}, got {noise!r}")
    if not 0 < alpha < 1:
        raise InputError(f"alpha must be in (0, 1), got {alpha!r}")
    y, fs = _prepare(y, fs, units, "Allan variance series")
    n = y.size
    min_pairs = 2 if convention == "avar-r" else 1
    m = _cluster_sizes(taus, n, fs, min_pairs=min_pairs)
    if m.size == 0:
        raise InputError(f"series of {n} samples is too short for an Allan variance")
    x = _cumsum0(y)
    avar = np.empty(m.size)
    n_terms = np.empty(m.size, dtype=np.int64)
    for i, mi in enumerate(m):
        mi = int(mi)
        M = n - 2 * mi + 1  # number of overlapping pairs
        count = M - 1 if convention == "avar-r" else M
        avar[i] = _sum_sq_second_diff(x, mi, count) / (2.0 * mi * mi * M)
        n_terms[i] = count
    taus_s = m / fs
    noises = _noise_from_slopes(taus_s, avar) if noise == "auto" else [noise] * m.size
    edf = np.array([_edf_overlapping_avar(nz, n + 1, mi) for nz, mi in zip(noises, m, strict=True)])
    lo, hi = chi2_interval(avar, edf, alpha)
    return AllanVariance(
        taus_s, m, avar, n_terms, edf, lo, hi, noises, fs, n, convention, float(alpha)
    )


# ------------------------------------------------------------------------------------------
# Haar wavelet variance
# ------------------------------------------------------------------------------------------
def haar_modwt_coefficients(y: np.ndarray, level: int) -> np.ndarray:
    r"""Haar MODWT wavelet coefficients at ``level`` j, boundary coefficients removed.

    The level-j Haar MODWT filter has width L = 2^j: the coefficient is half
    the difference of the means of two adjacent blocks of L/2 samples,

    .. math::

        W_{j,t} = \frac{1}{L}\Big(\sum_{i=0}^{L/2-1} y_{t-i} - \sum_{i=L/2}^{L-1} y_{t-i}\Big),

    for t = L-1 .. n-1 (the N - L + 1 coefficients that do not wrap around a
    periodic boundary, Percival and Walden's "brick wall"). Computed from one
    cumulative sum. The sign convention does not matter for variances.
    """
    L = 2 ** int(level)
    h = L // 2
    if y.size < L:
        raise InputError(f"Haar level {level} needs {L} samples; the series has {y.size}")
    c = _cumsum0(np.asarray(y, dtype=np.float64))
    return ((c[L:] - c[h:-h]) - (c[h:-h] - c[:-L])) / L


def _biweight_a(c):
    """E[psi_c(Z)^2] for Z ~ N(0, 1) and psi_c(z) = z (1 - z^2/c^2)^2 on |z| <= c."""
    return scipy.integrate.quad(
        lambda z: (z * (1 - z * z / (c * c)) ** 2) ** 2 * scipy.stats.norm.pdf(z), -c, c
    )[0]


def _biweight_efficiency(c):
    """Gaussian efficiency of the biweight scale estimator solving mean(psi^2) = a(c).

    For the estimating function chi = psi^2 - a the asymptotic variance of the
    variance estimate is 4 sigma^4 E[chi^2] / E[Z chi'(Z)]^2, against
    2 sigma^4 for the sample variance; E[Z chi'] = E[(Z^2 - 1) psi^2] by
    Gaussian integration by parts.
    """
    pdf = scipy.stats.norm.pdf
    psi2 = lambda z: (z * (1 - z * z / (c * c)) ** 2) ** 2  # noqa: E731
    a = scipy.integrate.quad(lambda z: psi2(z) * pdf(z), -c, c)[0]
    e_chi2 = scipy.integrate.quad(lambda z: psi2(z) ** 2 * pdf(z), -c, c)[0] - a * a
    e_zchi = scipy.integrate.quad(lambda z: (z * z - 1) * psi2(z) * pdf(z), -c, c)[0]
    return 0.5 * e_zchi**2 / e_chi2


_TUNING_CACHE: dict[float, float] = {}


def biweight_tuning_constant(eff: float) -> float:
    """Tuning constant c of the biweight scale estimator with Gaussian efficiency ``eff``."""
    if not 0 < eff < 0.99:
        raise InputError(f"robust efficiency must be in (0, 0.99), got {eff!r}")
    key = round(float(eff), 12)
    if key not in _TUNING_CACHE:
        _TUNING_CACHE[key] = scipy.optimize.brentq(
            lambda c: _biweight_efficiency(c) - eff, 0.5, 50.0, xtol=1e-12
        )
    return _TUNING_CACHE[key]


def _biweight_mean_py(w2, k, r, cc):
    t = w2[:k] / r
    u = 1.0 - t / cc
    u *= u
    return float(np.dot(t, u * u))


try:  # one pass instead of five temporaries: the robust WV of 1e6 samples in ~0.5 s
    import numba

    @numba.njit(cache=True)
    def _biweight_mean(w2, k, r, cc):  # pragma: no cover - compiled
        acc = 0.0
        for i in range(k):
            t = w2[i] / r
            u = 1.0 - t / cc
            u *= u
            acc += t * u * u
        return acc
except ImportError:  # pragma: no cover
    _biweight_mean = _biweight_mean_py  # type: ignore[assignment]


def _robust_scale2(w, c, a):
    """Biweight M-estimate of the variance of the (zero-mean) coefficients ``w``.

    Solves ``mean(psi_c(w / s)^2) = a(c)`` for s^2, the estimator of the
    robust wavelet variance of Guerrier et al. (no centring: Haar wavelet
    coefficients of a stationary or difference-stationary process have mean 0).
    """
    v0 = float(np.dot(w, w) / w.size)
    if v0 == 0.0:
        return 0.0
    w2 = np.sort((w * w) / v0)  # scale-free and sorted; solve for the ratio r = s^2 / v0
    n = w.size
    cc = c * c

    def g(r):
        k = int(np.searchsorted(w2, r * cc, side="right"))
        return _biweight_mean(w2, k, r, cc) / n - a

    # g(r) -> -a both as r -> 0 (every point rejected) and r -> inf (psi -> 0): it rises
    # to a peak and falls. The scale estimate is the root on the falling branch: walk down
    # from the classical variance until g turns positive, then bracket. When g never
    # turns positive (very heavy tails for this c) its peak is the closest approach, as
    # minimising g^2 (what the R package wv does) would give.
    hi = 1.0
    while g(hi) > 0:
        hi *= 2.0
    lo = hi / 2.0
    for _ in range(60):
        if g(lo) > 0:
            return v0 * scipy.optimize.brentq(g, lo, hi, xtol=1e-14, rtol=1e-12)
        hi, lo = lo, lo / 2.0
    peak = scipy.optimize.minimize_scalar(
        lambda s_: -g(math.exp(s_)), bounds=(-60.0, 0.0), method="bounded", options={"xatol": 1e-10}
    )
    return v0 * math.exp(peak.x)


@dataclass(frozen=True)
class WaveletVariance:
    """Haar MODWT wavelet variance of a rate series.

    Attributes
    ----------
    levels : ndarray of int
        Levels j = 1..J.
    scales : ndarray
        Filter widths 2^j / fs in seconds (the convention of the R ``wv``
        package and of GMWM: level j is "scale tau_j = 2^j").
    variance : ndarray
        Wavelet variance in (rad/s)^2.
    ci_low, ci_high : ndarray
        Confidence interval at level ``1 - alpha``.
    edf : ndarray
        Chi-square EDF ``max(M_j / 2^j, 1)`` (Percival's eta_3).
    n_coef : ndarray of int
        Number of non-boundary coefficients M_j = n - 2^j + 1.
    robust : bool
    eff : float or None
        Gaussian efficiency of the robust estimator.
    fs : float
    n : int
    alpha : float
    """

    levels: np.ndarray
    scales: np.ndarray
    variance: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    edf: np.ndarray
    n_coef: np.ndarray
    robust: bool
    eff: float | None
    fs: float
    n: int
    alpha: float

    @property
    def scales_samples(self) -> np.ndarray:
        """Filter widths 2^j in samples."""
        return 2.0**self.levels

    @property
    def sd(self) -> np.ndarray:
        """Standard error of each estimate, from the interval: (hi - lo) / (2 z_{1-alpha/2})."""
        return (self.ci_high - self.ci_low) / (2.0 * scipy.stats.norm.ppf(1 - self.alpha / 2))

    def to_dict(self) -> dict[str, Any]:
        return {
            "levels": self.levels.tolist(),
            "scales_s": self.scales.tolist(),
            "variance": self.variance.tolist(),
            "ci_low": self.ci_low.tolist(),
            "ci_high": self.ci_high.tolist(),
            "edf": self.edf.tolist(),
            "n_coef": self.n_coef.tolist(),
            "robust": self.robust,
            "eff": self.eff,
            "fs_hz": self.fs,
            "n": self.n,
            "alpha": self.alpha,
            "units": "(rad/s)^2",
        }


def wavelet_variance(
    y: npt.ArrayLike,
    fs: float,
    *,
    levels: int | None = None,
    units: str = "rad/s",
    robust: bool = False,
    eff: float = 0.6,
    alpha: float = 0.05,
) -> WaveletVariance:
    r"""Haar MODWT wavelet variance (classical or robust).

    The classical estimator at level j is the mean square of the M_j =
    n - 2^j + 1 non-boundary Haar MODWT coefficients
    (:func:`haar_modwt_coefficients`),

    .. math:: \hat\nu_j^2 = \frac{1}{M_j} \sum_t W_{j,t}^2,

    which equals half the overlapping Allan variance at tau = 2^{j-1}/fs
    (Percival and Guttorp 1994). The scale of level j is reported as the
    filter width 2^j / fs seconds, as the R ``wv`` package does.

    Parameters
    ----------
    y : array_like, shape (n,)
    fs : float
        Sample rate in Hz.
    levels : int, optional
        Number of levels J (default ``floor(log2(n)) - 1``, the ``wv``
        default; at most ``floor(log2(n))``).
    units : str
    robust : bool
        Use the robust M-estimator of scale with Tukey's biweight (Guerrier,
        Molinari and Victoria-Feser 2014) instead of the mean square. It
        bounds the influence of outliers; it is consistent for Gaussian
        coefficients.
    eff : float
        Gaussian efficiency of the robust estimator (0.6 as in ``wv``).
    alpha : float
        One minus the confidence level (default 95 %).

    Returns
    -------
    WaveletVariance

    Raises
    ------
    InputError
        Bad series, ``fs``, ``levels``, ``eff`` or ``alpha``.

    Notes
    -----
    Intervals are chi-square with eta_3 = max(M_j / 2^j, 1) degrees of
    freedom (Percival 1995). For the robust estimator the classical relative
    interval half-widths are widened by ``sqrt(1/eff)`` around the robust
    estimate, as ``wv`` does (the lower end kept positive).

    References
    ----------
    .. [1] D. B. Percival and P. Guttorp, "Long-memory processes, the Allan
       variance and wavelets", in Wavelets in Geophysics, 1994.
    .. [2] D. B. Percival, "On estimation of the wavelet variance",
       Biometrika 82(3), 1995.
    .. [3] S. Guerrier, R. Molinari, M.-P. Victoria-Feser, "Robust inference
       for time series models: a wavelet-based framework", 2014; R package
       ``wv`` (SMAC-Group/wv).
    """
    if not 0 < alpha < 1:
        raise InputError(f"alpha must be in (0, 1), got {alpha!r}")
    y, fs = _prepare(y, fs, units, "wavelet variance series")
    n = y.size
    j_max = int(math.floor(math.log2(n)))
    if levels is None:
        levels = max(j_max - 1, 1)
    if isinstance(levels, bool) or int(levels) != levels or not 1 <= levels <= j_max:
        raise InputError(
            f"levels must be an integer from 1 to {j_max} for {n} samples, got {levels!r}"
        )
    js = np.arange(1, int(levels) + 1)
    if robust:
        c = biweight_tuning_constant(eff)
        a = _biweight_a(c)
    c_sum = _cumsum0(y)
    var = np.empty(js.size)
    var_classical = np.empty(js.size)
    n_coef = np.empty(js.size, dtype=np.int64)
    for i, j in enumerate(js):
        L = 2 ** int(j)
        h = L // 2
        # W = (c[t+L] - 2 c[t+h] + c[t]) / L: the Allan second difference at m = L/2
        n_coef[i] = n - L + 1
        var_classical[i] = _sum_sq_second_diff(c_sum, h, n - L + 1) / (L * L * n_coef[i])
        if robust:
            w = ((c_sum[L:] - c_sum[h:-h]) - (c_sum[h:-h] - c_sum[:-L])) / L
            var[i] = _robust_scale2(w, c, a)
        else:
            var[i] = var_classical[i]
    edf = np.maximum(n_coef / 2.0**js, 1.0)
    lo_c, hi_c = chi2_interval(var_classical, edf, alpha)
    if robust:
        k = math.sqrt(1.0 / eff)
        rel_lo = (var_classical - lo_c) / var_classical
        rel_hi = (hi_c - var_classical) / var_classical
        lo = var * (1 - k * rel_lo)
        hi = var * (1 + k * rel_hi)
        lo = np.where(lo > 0, lo, var / 2.0)
    else:
        lo, hi = lo_c, hi_c
    return WaveletVariance(
        js,
        2.0**js / fs,
        var,
        lo,
        hi,
        edf,
        n_coef,
        bool(robust),
        float(eff) if robust else None,
        fs,
        n,
        float(alpha),
    )


# ------------------------------------------------------------------------------------------
# IEEE 952 noise coefficients from the Allan deviation
# ------------------------------------------------------------------------------------------
# term: (Allan-deviation log-log slope, sigma(tau) from the coefficient C, units)
#   Q: sigma = sqrt(3) Q / tau        N: sigma = N / sqrt(tau)
#   B: sigma = sqrt(2 ln 2 / pi) B    K: sigma = K sqrt(tau / 3)      R: sigma = R tau / sqrt(2)
_TERMS = {
    "Q": (-1.0, lambda tau: math.sqrt(3.0) / tau, "rad", "quantisation noise"),
    "N": (
        -0.5,
        lambda tau: 1.0 / math.sqrt(tau),
        "rad/sqrt(s)  (= rad/s/sqrt(Hz))",
        "angle random walk",
    ),
    "B": (0.0, lambda tau: math.sqrt(2.0 * math.log(2.0) / math.pi), "rad/s", "bias instability"),
    "K": (
        0.5,
        lambda tau: math.sqrt(tau / 3.0),
        "rad/s/sqrt(s)  (= rad/s^2/sqrt(Hz))",
        "rate random walk",
    ),
    "R": (1.0, lambda tau: tau / math.sqrt(2.0), "rad/s^2", "rate ramp"),
}


#: Power-law noise of each term, for its EDF (Riley Table 5 has no ramp: the random-walk FM
#: formula, the fewest degrees of freedom of the table at long tau, stands in for it).
_TERM_NOISE = {"Q": "white-pm", "N": "white-fm", "B": "flicker-fm", "K": "rw-fm", "R": "rw-fm"}


def _term_edf(noise, av, mask):
    """EDF of the overlapping AVAR at the cluster sizes ``av.m[mask]`` for one noise type."""
    return np.array([_edf_overlapping_avar(noise, av.n + 1, int(m)) for m in av.m[mask]])


def _conservative_edf(av):
    """At each tau the smallest EDF over the noise types: for points whose noise is not known
    (the automatic per-tau choice reads a noisy local slope, and a spurious -2 at the last
    points would give them white-PM's EDF of about n / 3)."""
    all_ = np.ones(av.m.size, dtype=bool)
    return np.min([_term_edf(nz, av, all_) for nz in _EDF_NOISES[1:]], axis=0)


@dataclass(frozen=True)
class NoiseCoefficient:
    """One IEEE 952 noise term read off the Allan deviation.

    ``value`` is None when the term is not resolved (no region of the curve
    has its slope, within the slope's 95% interval; for B, no flat part past
    the minimum): ``upper_bound`` then bounds it from above. ``ci_low`` /
    ``ci_high`` are the 95% chi-square interval of a resolved value.
    ``tau_range`` is the (first, last) cluster time in seconds of the points
    used; ``slope`` the Allan-deviation log-log slope that identifies the
    term, ``slope_fit`` / ``slope_ci`` the slope measured on the region.
    """

    name: str
    description: str
    value: float | None
    units: str
    slope: float
    tau_range: tuple | None
    n_points: int
    ci_low: float | None = None
    ci_high: float | None = None
    edf: float | None = None
    upper_bound: float | None = None
    slope_fit: float | None = None
    slope_ci: tuple | None = None
    note: str = ""

    @property
    def resolved(self) -> bool:
        """Whether the term was resolved (``value`` set), not only bounded."""
        return self.value is not None

    def line(self, taus: npt.ArrayLike) -> np.ndarray:
        """The term's Allan deviation sigma(tau) in rad/s, for plotting."""
        f = _TERMS[self.name][1]
        return np.array([self.value * f(t) for t in np.atleast_1d(taus)])


@dataclass(frozen=True)
class NoiseCoefficients:
    """The five IEEE 952 terms; ``terms[name]`` for name in Q, N, B, K, R."""

    terms: dict = field(default_factory=dict)
    method: str = ""
    level: float = 0.95

    def __getitem__(self, name):
        return self.terms[name]

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "level": self.level,
            "terms": {
                k: {
                    "value": t.value,
                    "ci_low": t.ci_low,
                    "ci_high": t.ci_high,
                    "edf": t.edf,
                    "resolved": t.resolved,
                    "upper_bound": t.upper_bound,
                    "units": t.units,
                    "description": t.description,
                    "slope": t.slope,
                    "slope_fit": t.slope_fit,
                    "slope_ci": list(t.slope_ci) if t.slope_ci else None,
                    "tau_range_s": list(t.tau_range) if t.tau_range else None,
                    "n_points": t.n_points,
                    "note": t.note,
                }
                for k, t in self.terms.items()
            },
        }


def _one_run(sel, sig):
    """Keep one contiguous run of True in ``sel``: the longest, and of equally long runs
    the one reaching the lowest ``sig``."""
    idx = np.flatnonzero(sel)
    if idx.size == 0:
        return sel
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    best = max(runs, key=lambda r: (len(r), -float(np.min(sig[r]))))
    out = np.zeros_like(sel)
    out[best] = True
    return out


def _slope_with_interval(taus, sig, edf, z):
    """Weighted least-squares slope of log sigma on log tau and its ``z`` interval.

    Var(log sigma_i) = 1 / (2 edf_i) (delta method on the chi-square AVAR);
    the points are treated as independent.
    """
    x, yv, w = np.log(taus), np.log(sig), 2.0 * np.asarray(edf, dtype=np.float64)
    xm = np.sum(w * x) / np.sum(w)
    sxx = np.sum(w * (x - xm) ** 2)
    b = float(np.sum(w * (x - xm) * yv) / sxx)
    se = 1.0 / math.sqrt(sxx)
    return b, (b - z * se, b + z * se)


def _slope_resolved(slope, lo, hi, tolerance):
    """The measured slope's interval [lo, hi] identifies the term: it excludes the neighbouring
    terms' slopes (slope +- 1/2) and contains the term's slope, or, when it is narrower than
    the region tolerance (very many degrees of freedom: the neighbouring terms always add a
    little), lies within slope +- tolerance."""
    if not (lo > slope - 0.5 and hi < slope + 0.5):
        return False
    return lo <= slope <= hi or (slope - tolerance <= lo and hi <= slope + tolerance)


def _coefficient_interval(value, edf, level):
    """Chi-square interval of a coefficient C whose square has ``edf`` degrees of freedom."""
    a = 1.0 - level
    lo = value * math.sqrt(edf / scipy.stats.chi2.ppf(1 - a / 2, edf))
    hi = value * math.sqrt(edf / scipy.stats.chi2.ppf(a / 2, edf))
    return lo, hi


def _upper_bound(taus, sig_hi, f, ok):
    """Largest coefficient compatible with the curve: the term's sigma(tau) cannot exceed the
    upper 95% bound of the total anywhere (the Allan variances of independent terms add)."""
    if not ok.any():
        return None
    return float(min(sig_hi[i] / f(taus[i]) for i in np.flatnonzero(ok)))


def _flat_region(sig_lo, sig_hi, i0, ok):
    """Largest contiguous run of usable points around ``i0`` that one horizontal line crosses
    inside every interval (max lower bound <= min upper bound)."""
    a = b = i0
    while True:
        grown = False
        for c in (a - 1, b + 1):
            if 0 <= c < ok.size and ok[c]:
                lo, hi = min(a, c), max(b, c)
                if np.max(sig_lo[lo : hi + 1]) <= np.min(sig_hi[lo : hi + 1]):
                    a, b, grown = lo, hi, True
        if not grown:
            return a, b


def noise_coefficients(
    av: AllanVariance, *, slope_tolerance: float = 0.15, min_edf: float = 5.0, level: float = 0.95
) -> NoiseCoefficients:
    """IEEE Std 952 noise coefficients from an Allan variance, with 95% intervals.

    The Allan deviation of a sum of independent terms is dominated, in some
    tau region, by one term whose log-log slope is its signature
    (Q: -1, N: -1/2, B: 0, K: +1/2, R: +1). The method:

    1. local slopes of log sigma(tau) against log tau between neighbouring
       cluster times; for each slope term (Q, N, K, R) the candidate region
       is the longest contiguous run of points next to a segment whose slope
       is within ``slope_tolerance`` of the term's (points with fewer than
       ``min_edf`` degrees of freedom are not used);
    2. the region is *resolved* when it has at least two points and the
       ``level`` interval of its measured slope (weighted least squares,
       Var(log sigma_i) = 1 / (2 edf_i)) contains the term's slope (or, when
       narrower than the tolerance, lies within slope +- ``slope_tolerance``)
       and excludes its neighbours' (slope +- 1/2): otherwise one or two
       noisy points of a curve in transition would be read as a term;
    3. a resolved term's coefficient is the fixed-slope least-squares line
       in log-log (intercept = the mean of ``log sigma - slope log tau``,
       weighted by the points' EDF for Q and N, whose best-known points are
       the farthest from the other terms; equal weights for K and R, whose
       best-known points are the closest to N and B) through
       the IEEE 952 relation sigma = sqrt(3) Q / tau, N / sqrt(tau),
       K sqrt(tau / 3), R tau / sqrt(2); its interval is the chi-square
       interval with the EDF of the region's best point (the largest EDF; not
       the sum, because estimates at neighbouring cluster times overlap and
       are correlated, so the sum would overstate what is known), computed
       for the term's own power-law noise (Q white PM, N white FM, B flicker
       FM, K and R random-walk FM; Riley Table 5);
    4. B where the curve is flat within its intervals: from the minimum of
       sigma, the largest run of points that one horizontal line crosses
       inside every ``level`` interval; resolved when that run has at least
       two points and the minimum is not the last usable point (a curve
       still falling there has not flattened). B = min sigma / 0.664
       (IEEE 952, C.4), interval from the minimum's chi-square interval;
    5. a term that is not resolved gets no value but an **upper bound**: the
       largest coefficient whose own sigma(tau) stays below the upper
       ``level`` bound of the curve at every usable tau (the Allan variances
       of independent terms add, so no term can exceed the total). Where the
       noise type is not known (the bound, B's flatness), every point's
       interval uses the smallest EDF over the noise types.

    Parameters
    ----------
    av : AllanVariance
    slope_tolerance : float
    min_edf : float
    level : float
        Confidence level of every interval (independent of ``av.alpha``).

    Returns
    -------
    NoiseCoefficients
        Values in SI units: Q rad, N rad/sqrt(s), B rad/s, K rad/s/sqrt(s)
        (= rad/s^2/sqrt(Hz)), R rad/s^2.

    References
    ----------
    .. [1] IEEE Std 952-1997, Annex C, Table C.1 and Figure C.2.
    .. [2] N. El-Sheimy, H. Hou, X. Niu, "Analysis and modeling of inertial
       sensors using Allan variance", IEEE Trans. Instrum. Meas. 57(1), 2008.
    .. [3] W. J. Riley, NIST SP 1065 (2008), sections 5.3 (EDF) and 12 (intervals).
    """
    if not isinstance(av, AllanVariance):
        raise InputError("noise_coefficients needs an AllanVariance (from allan_variance)")
    if not 0 < level < 1:
        raise InputError(f"level must be in (0, 1), got {level!r}")
    taus, sig = av.taus, av.adev
    edf_any = _conservative_edf(av)
    ok = (edf_any >= min_edf) & (sig > 0)
    lo_var, hi_var = chi2_interval(av.avar, edf_any, 1.0 - level)
    sig_lo, sig_hi = np.sqrt(lo_var), np.sqrt(hi_var)
    z = float(scipy.stats.norm.ppf(0.5 + level / 2))
    nan = np.full(taus.size, np.nan)
    if taus.size >= 2:
        mid = np.diff(np.log(np.maximum(sig, np.finfo(float).tiny))) / np.diff(np.log(taus))
        # a point belongs to a slope region when the segment on either side has that slope
        left, right = np.concatenate([[np.nan], mid]), np.concatenate([mid, [np.nan]])
    else:
        left = right = nan
    terms = {}
    for name, (slope, f, units, desc) in _TERMS.items():
        bound = _upper_bound(taus, sig_hi, f, ok)
        if name == "B":
            terms[name] = _bias_instability(
                av, sig, sig_lo, sig_hi, edf_any, ok, f, units, desc, bound, level
            )
            continue
        with np.errstate(invalid="ignore"):
            near = (np.abs(left - slope) <= slope_tolerance) | (
                np.abs(right - slope) <= slope_tolerance
            )
        sel = _one_run(ok & near, sig)
        if sel.sum() < 2:
            note = (
                "no region with this slope"
                if not sel.any()
                else "one point only: no slope can be measured"
            )
            terms[name] = NoiseCoefficient(
                name, desc, None, units, slope, None, int(sel.sum()), upper_bound=bound, note=note
            )
            continue
        # inside its region the term dominates: its own noise type gives the EDF
        t_sel, s_sel, e_sel = taus[sel], sig[sel], _term_edf(_TERM_NOISE[name], av, sel)
        b, (b_lo, b_hi) = _slope_with_interval(t_sel, s_sel, e_sel, z)
        rng = (float(t_sel[0]), float(t_sel[-1]))
        if not _slope_resolved(slope, b_lo, b_hi, slope_tolerance):
            terms[name] = NoiseCoefficient(
                name,
                desc,
                None,
                units,
                slope,
                rng,
                int(sel.sum()),
                upper_bound=bound,
                slope_fit=b,
                slope_ci=(b_lo, b_hi),
                note=f"slope not resolved: {b:.2f} [{b_lo:.2f}, {b_hi:.2f}] must contain "
                f"{slope:+g} and exclude {slope - 0.5:+g} and {slope + 0.5:+g}",
            )
            continue
        # fixed-slope line. Q and N: each point weighted by its EDF (the inverse variance of
        # log sigma), so the short-tau end, best known and farthest from the longer-tau terms,
        # carries the value. K and R: equal weights, because their EDF grows toward the short
        # end of their region, where N and B add to the curve and would bias the value up.
        weights = e_sel if slope < 0 else None
        value = float(
            math.exp(np.average(np.log(s_sel) - np.log([f(t) for t in t_sel]), weights=weights))
        )
        edf = float(e_sel.max())
        c_lo, c_hi = _coefficient_interval(value, edf, level)
        terms[name] = NoiseCoefficient(
            name,
            desc,
            value,
            units,
            slope,
            rng,
            int(sel.sum()),
            ci_low=c_lo,
            ci_high=c_hi,
            edf=edf,
            slope_fit=b,
            slope_ci=(b_lo, b_hi),
        )
    method = (
        f"IEEE 952 slope method: regions of neighbouring log-log slope within "
        f"{slope_tolerance} of the term's (edf >= {min_edf}), resolved when the slope's "
        f"{100 * level:g}% interval contains the term's slope and excludes its neighbours'; "
        "fixed-slope least-squares line in log-log; B = min sigma / 0.664 where the curve is "
        f"flat within its {100 * level:g}% intervals; chi-square intervals with the EDF of "
        "the region's best point; unresolved terms: upper bounds from the curve's upper bound"
    )
    return NoiseCoefficients(terms, method, float(level))


def _bias_instability(av, sig, sig_lo, sig_hi, edf_any, ok, f, units, desc, bound, level):
    """B where the curve is flat within its intervals (see :func:`noise_coefficients`)."""
    taus = av.taus
    if not ok.any():
        return NoiseCoefficient(
            "B", desc, None, units, 0.0, None, 0, upper_bound=bound, note="no usable point"
        )
    usable = np.flatnonzero(ok)
    i0 = int(usable[np.argmin(sig[usable])])
    a, b = _flat_region(sig_lo, sig_hi, i0, ok)
    rng = (float(taus[a]), float(taus[b]))
    if b == a or i0 == usable[-1]:
        why = (
            "the curve is still falling at its last usable point (no minimum)"
            if i0 == usable[-1]
            else "the minimum is a single point: not flat within intervals"
        )
        return NoiseCoefficient(
            "B", desc, None, units, 0.0, rng, int(b - a + 1), upper_bound=bound, note=why
        )
    # flicker FM dominates a flat region: its EDF at the minimum gives the interval
    edf = float(_term_edf(_TERM_NOISE["B"], av, np.arange(taus.size) == i0)[0])
    value = float(sig[i0] / f(1.0))
    c_lo, c_hi = _coefficient_interval(value, edf, level)
    return NoiseCoefficient(
        "B", desc, value, units, 0.0, rng, int(b - a + 1), ci_low=c_lo, ci_high=c_hi, edf=edf
    )


def draw_allan(ax, av, coefficients=None):
    """Draw the Allan deviation, its interval and the fitted IEEE 952 lines on ``ax``.

    A record with no finite Allan deviation (a dead, constant axis) gets a note
    in the panel instead of an empty plot.
    """
    ax.set_xlabel("cluster time tau [s]")
    ax.set_ylabel("Allan deviation [rad/s]")
    adev = np.asarray(av.adev, dtype=np.float64)
    if not np.any(np.isfinite(adev) & (adev > 0)):
        note_empty(ax, "no Allan deviation to draw: the record is constant (a dead axis?)")
        return
    lo, hi = np.sqrt(av.ci_low), np.sqrt(av.ci_high)
    ax.fill_between(av.taus, lo, hi, color="0.85", label=f"{100 * (1 - av.alpha):.1f}% CI")
    ax.loglog(av.taus, adev, "k.-", label="Allan deviation")
    if coefficients is not None:
        for name, term in coefficients.terms.items():
            if term.value is None:
                continue
            t0, t1 = term.tau_range
            t = np.geomspace(t0 / 3, t1 * 3, 20)
            t = t[(t >= av.taus[0]) & (t <= av.taus[-1])]
            ax.loglog(
                t, term.line(t), "--", label=f"{name} = {term.value:.3g} {term.units.split()[0]}"
            )
    ax.grid(True, which="both", alpha=0.3)
    legend_drawn(ax)


def plot_allan(
    av: AllanVariance,
    path: str | os.PathLike[str],
    *,
    coefficients: NoiseCoefficients | None = None,
    force: bool = False,
    title: str | None = None,
) -> None:
    """Log-log plot of the Allan deviation with its interval and fitted IEEE 952 lines.

    Drawn by :func:`draw_allan` on a figure of :mod:`driftkf._figures` (no
    backend switch, no pyplot state).

    Parameters
    ----------
    av : AllanVariance
    path : str or os.PathLike
        PNG file to write (atomically; refused if it exists unless ``force``).
    coefficients : NoiseCoefficients, optional
        Lines of the terms that were found, each drawn over its tau region
        extended a little.
    """
    fig, axes = new_figure(1, 1, width=7, row_height=4.8)
    ax = axes[0, 0]
    draw_allan(ax, av, coefficients)
    ax.set_title(title or f"Allan deviation ({av.n} samples at {av.fs:g} Hz)")
    with atomic_path(path, force=force) as tmp:
        save_png(fig, tmp, dpi=110)
