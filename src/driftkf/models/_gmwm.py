"""GMWM: fit a sum of noise terms by matching its Haar wavelet variance to the empirical one.

The model of such a sum, :class:`NoiseSum`, is here too: it is fitted by GMWM and the GMWM
result is one (the two were an import circle in separate modules).

The Generalized Method of Wavelet Moments (Guerrier et al. 2013) estimates
the parameters theta of a composite process by

.. math::

    \\hat\\theta = \\arg\\min_\\theta \\; (\\hat\\nu - \\nu(\\theta))^T \\Omega
                   (\\hat\\nu - \\nu(\\theta)),

where :math:`\\hat\\nu` is the empirical Haar wavelet variance at scales
:math:`\\tau_j = 2^j` samples, :math:`\\nu(\\theta)` the sum of the terms'
closed-form Haar wavelet variances, and :math:`\\Omega` a weight matrix. As
in the R packages ``gmwm`` / ``simts`` (their default "fast" estimator),
Omega is diagonal with the inverse variance of each estimate, read from its
chi-square confidence interval: ``var_j = ((hi_j - lo_j) / (2 z_{0.975}))^2``
(proportional to ``gmwm``'s ``1 / (hi - lo)^2``, so the same minimiser).

Closed forms (per sample, tau = 2^j; Guerrier et al. 2013, Zhang 2008):

=====================  =====================================================
white noise sigma^2    sigma^2 / tau
random walk gamma^2    gamma^2 (tau^2 + 2) / (12 tau)
quantisation q^2       6 q^2 / tau^2
drift (ramp) omega     omega^2 tau^2 / 16     (omega = slope per sample)
AR(1) phi, sigma^2     (V_m - C_m) / (2 m^2), m = tau / 2, with
                       V_m = g0 [m (1+phi)/(1-phi) - 2 phi (1-phi^m)/(1-phi)^2],
                       C_m = g0 phi (1-phi^m)^2 / (1-phi)^2,  g0 = sigma^2/(1-phi^2)
=====================  =====================================================

(V_m is the variance of a sum of m consecutive AR(1) values and C_m the
covariance of two adjacent such sums; the Haar coefficient is their half
difference of means.)

Every term's wavelet variance is linear in its variance parameter, so for
fixed Gauss-Markov coefficients phi the problem is a non-negative weighted
least-squares problem. The estimator uses this (variable projection): the
outer search is over the Gauss-Markov correlation times only, from a grid
of starting points spread over the scales, refined by Nelder-Mead; the inner
problem is solved exactly by NNLS. That makes it deterministic (no random
starting values) and fast.

References
----------
.. [1] S. Guerrier, J. Skaloud, Y. Stebler, M.-P. Victoria-Feser, "Wavelet-
   variance-based estimation for composite stochastic processes", Journal of
   the American Statistical Association 108(503), 2013.
.. [2] S. Guerrier, R. Molinari, M.-P. Victoria-Feser, "Robust inference for
   time series models: a wavelet-based framework", 2014 (robust GMWM).
.. [3] J. Balamuta, S. Guerrier, R. Molinari et al., R packages ``gmwm`` and
   ``simts`` (SMAC-Group).
.. [4] D. W. K. Andrews, "Consistent moment selection procedures for
   generalized method of moments estimation", Econometrica 67(3), 1999.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from math import comb
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.optimize
import scipy.special

from .._errors import InputError, ModelError
from .._units import to_rad_s
from ..allan import WaveletVariance, wavelet_variance
from ..kalman import end_state
from ..series import check_series
from ..statespace import block_diag
from ._base import DriftModel, model_from_dict, register_model
from ._guards import (
    DRIFT_MIN_TAU_S,
    drift_free_warning,
    fold_fast_terms,
    is_drift_free,
    white_noise_floor,
    wv_adequacy,
)
from ._noise import (
    NOISE_COMPONENTS,
    GaussMarkov,
    QuantizationNoise,
    RandomWalk,
    RateRamp,
    WhiteNoise,
    _empty_ss,
    _NoiseModel,
    _with_R,
    normalise_components,
)

__all__ = [
    "GMWMResult",
    "NoiseSum",
    "fit_gmwm",
    "fit_gmwm_wv",
    "select_gmwm",
    "haar_wv_white",
    "haar_wv_random_walk",
    "haar_wv_ar1",
    "haar_wv_drift",
    "haar_wv_quantization",
    "DEFAULT_CANDIDATES",
]


# ----------------------------------------------------------------------------------------------
# closed-form Haar wavelet variances (tau in samples, parameters per sample)
# ----------------------------------------------------------------------------------------------
def haar_wv_white(sigma2, tau):
    """Haar WV of white noise of variance ``sigma2``: sigma2 / tau."""
    return sigma2 / np.asarray(tau, dtype=np.float64)


def haar_wv_random_walk(gamma2, tau):
    """Haar WV of a random walk with increment variance ``gamma2``."""
    tau = np.asarray(tau, dtype=np.float64)
    return gamma2 * (tau * tau + 2.0) / (12.0 * tau)


def haar_wv_quantization(q2, tau):
    """Haar WV of quantisation noise e[k] - e[k-1], var(e) = ``q2``: 6 q2 / tau^2."""
    tau = np.asarray(tau, dtype=np.float64)
    return 6.0 * q2 / (tau * tau)


def haar_wv_drift(omega, tau):
    """Haar WV of a deterministic drift omega * k (omega per sample): omega^2 tau^2 / 16."""
    tau = np.asarray(tau, dtype=np.float64)
    return omega * omega * tau * tau / 16.0


_SERIES_ORDER = 24
_SERIES_LIMIT = 0.5  # use the series where m * ell < this; the closed form elsewhere
_MOMENT_POLYS: list[np.ndarray] = []  # the one coefficient table, built on first use


def _weight_moment_polys():
    """Coefficient matrix C (rows r = 1.._SERIES_ORDER, columns powers of m, lowest first)
    of the exact polynomials M_r(m) = sum_{k=1}^{2m-1} w_k k^r with w_k = 2m - 3k (k < m),
    k - 2m (m <= k < 2m): the Haar weights of the AR(1) autocovariance.

    M_r = 2m P_r(m-1) - 3 P_{r+1}(m-1) + P_{r+1}(2m-1) - P_{r+1}(m-1)
          - 2m (P_r(2m-1) - P_r(m-1)), with the Faulhaber polynomials P_s(n) = sum_{k<=n} k^s;
    built once in exact rational arithmetic.
    """
    if _MOMENT_POLYS:
        return _MOMENT_POLYS[0]
    top = _SERIES_ORDER + 2
    # Bernoulli numbers with B_1 = +1/2 (Akiyama-Tanigawa)
    bern, a = [], [Fraction(0)] * (top + 1)
    for mm in range(top + 1):
        a[mm] = Fraction(1, mm + 1)
        for j in range(mm, 0, -1):
            a[j - 1] = j * (a[j - 1] - a[j])
        bern.append(a[0])

    def padd(p, q):
        n = max(len(p), len(q))
        return [(p[i] if i < len(p) else 0) + (q[i] if i < len(q) else 0) for i in range(n)]

    def pscale(p, c):
        return [c * x for x in p]

    def faulhaber_at(s_, a_, b_):
        """P_s(a m + b) as coefficients in m."""
        out = [Fraction(0)]
        for j in range(s_ + 1):
            c = comb(s_ + 1, j) * bern[j] / (s_ + 1)
            p = s_ + 1 - j  # c (a m + b)^p; the binomial terms are integers
            poly = [c * (comb(p, i) * a_**i * b_ ** (p - i)) for i in range(p + 1)]
            out = padd(out, poly)
        return out

    rows = []
    for r in range(1, _SERIES_ORDER + 1):
        Pr_m1, Pr_2m1 = faulhaber_at(r, 1, -1), faulhaber_at(r, 2, -1)
        Pq_m1, Pq_2m1 = faulhaber_at(r + 1, 1, -1), faulhaber_at(r + 1, 2, -1)
        two_m = lambda p: [Fraction(0)] + pscale(p, 2)  # noqa: E731  (multiply by 2m)
        M = padd(two_m(Pr_m1), pscale(Pq_m1, -3))
        M = padd(M, padd(Pq_2m1, pscale(Pq_m1, -1)))
        M = padd(M, pscale(two_m(padd(Pr_2m1, pscale(Pr_m1, -1))), -1))
        rows.append([float(x) for x in M])
    width = max(len(rw) for rw in rows)
    C = np.zeros((len(rows), width))
    for i, rw in enumerate(rows):
        C[i, : len(rw)] = rw
    _MOMENT_POLYS.append(C)
    return C


def _ar1_series(m, ell):
    """sum_k w_k (exp(-k ell) - 1) = sum_r (-ell)^r / r! M_r(m), for m * ell < 0.5.

    The weights add up to zero, which is what makes the closed form cancel near
    phi = 1; the moment series has no such cancellation (each order is a clean
    term, the r-th of size ~ m^2 (2 m ell)^r / r!)."""
    C = _weight_moment_polys()
    m = np.asarray(m, dtype=np.float64)
    powers = m[:, None] ** np.arange(C.shape[1])[None, :]
    r = np.arange(1, C.shape[0] + 1)
    coef = np.exp(r * math.log(ell) - scipy.special.gammaln(r + 1)) * (-1.0) ** r
    return (powers @ C.T) @ coef


def haar_wv_ar1(phi, sigma2, tau):
    """Haar WV of a stationary AR(1) with coefficient ``phi`` and innovation variance ``sigma2``.

    ``tau`` must be even (2^j, j >= 1). See the module docstring for the
    closed form. Near phi = 1 it loses digits as (m (1 - phi))^-2; where
    m (1 - phi) < 0.05 the exact sum over the autocovariance is used instead
    (a few thousand terms at most in practice), so every value is accurate
    to about 1e-12 relative.
    """
    tau = np.atleast_1d(np.asarray(tau, dtype=np.float64))
    phi = float(phi)
    if not -1.0 < phi < 1.0:
        raise ModelError(f"AR(1) coefficient must be in (-1, 1), got {phi}")
    if phi == 0.0:
        return sigma2 / tau
    m = tau / 2.0
    g0 = sigma2 / ((1.0 - phi) * (1.0 + phi))
    d = 1.0 - phi
    if phi > 0:
        ell = -math.log(phi)
        one_m_phim = -np.expm1(-m * ell)
    else:
        ell = np.inf
        one_m_phim = 1.0 - phi**m
    var_sum = g0 * (m * (1.0 + phi) / d - 2.0 * phi * one_m_phim / (d * d))
    cov_adj = g0 * phi * one_m_phim * one_m_phim / (d * d)
    out = (var_sum - cov_adj) / (2.0 * m * m)
    small = m * ell < _SERIES_LIMIT
    if np.any(small):
        ms = m[small]
        out[small] = g0 * _ar1_series(ms, ell) / (2.0 * ms * ms)
    return out


# ----------------------------------------------------------------------------------------------
# result
# ----------------------------------------------------------------------------------------------
@dataclass
class GMWMResult:
    """A GMWM fit.

    Attributes
    ----------
    components : list of str
        Canonical component names, Gauss-Markov terms sorted by decreasing
        correlation time.
    terms : list of DriftModel
        The fitted zero-mean terms at step ``dt``.
    params : list of dict
        Per-sample parameters of each term (``phi``, ``sigma2``, ``gamma2``,
        ``omega``, ``q2``), in ``components`` order.
    wv : WaveletVariance
        The empirical (classical or robust) wavelet variance that was matched.
    theo : ndarray
        Wavelet variance of the fitted sum at ``wv.scales``.
    theo_by_term : list of ndarray
    objective : float
        Weighted sum of squares at the optimum (weights 1/var_j).
    n_params : int
    dt : float
        Step of the series (s).
    dropped : list of str
        Components whose variance went to zero (not supported by the data).
    warnings : list of str
        What the guards (:mod:`driftkf.models._guards`) changed or flagged:
        Gauss-Markov terms faster than 1 s folded into white noise, a white
        noise pinned at its floor, an inadequate fit, a drift-free model.
    adequacy : dict
        :func:`driftkf.models._guards.wv_adequacy` of the final fit.
    white_floor : float
        The white-noise floor (per sample, (rad/s)^2) the fit was held to.
    """

    components: list
    terms: list
    params: list
    wv: WaveletVariance
    theo: np.ndarray
    theo_by_term: list
    objective: float
    n_params: int
    dt: float
    dropped: list = field(default_factory=list)
    se: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    adequacy: dict = field(default_factory=dict)
    white_floor: float = 0.0

    @property
    def drift_free(self) -> bool:
        """No component is drift by the one rule (:func:`driftkf.models._guards.is_drift_free`)."""
        return is_drift_free(self.model)

    def criterion(self) -> float:
        """GMWM-BIC: ``objective + n_params * ln(n)``, n the series length (smaller is better;
        see :func:`select_gmwm`)."""
        return self.objective + self.n_params * math.log(self.wv.n)

    @property
    def model(self) -> NoiseSum:
        """The fit as a zero-mean :class:`NoiseSum` (``bias='none'``)."""
        return NoiseSum.from_terms(self.terms, bias="none")

    def relative_wv_error(self) -> np.ndarray:
        """|theo / empirical - 1| at each scale."""
        return np.abs(self.theo / self.wv.variance - 1.0)

    def summary_dict(self) -> dict[str, Any]:
        return {
            "components": list(self.components),
            "params": self.params,
            "objective": self.objective,
            "n_params": self.n_params,
            "criterion_gmwm_bic": self.criterion(),
            "n_scales": int(self.wv.levels.size),
            "robust": self.wv.robust,
            "eff": self.wv.eff,
            "dropped": list(self.dropped),
            "scales_s": self.wv.scales.tolist(),
            "wv_empirical": self.wv.variance.tolist(),
            "wv_model": self.theo.tolist(),
            "se": self.se,
            "warnings": list(self.warnings),
            "adequacy": self.adequacy,
            "white_floor": self.white_floor,
            "drift_free": self.drift_free,
        }


# ----------------------------------------------------------------------------------------------
# the estimator
# ----------------------------------------------------------------------------------------------
def _linear_column(kind, tau):
    if kind == "white-noise":
        return haar_wv_white(1.0, tau)
    if kind == "random-walk":
        return haar_wv_random_walk(1.0, tau)
    if kind == "quantization-noise":
        return haar_wv_quantization(1.0, tau)
    if kind == "rate-ramp":
        return haar_wv_drift(1.0, tau)  # coefficient is omega^2
    raise AssertionError(kind)


def _design(comps, phis, tau, cache=None):
    cols, k = [], 0
    for c in comps:
        if c == "gauss-markov":
            phi = float(phis[k])
            col = None if cache is None else cache.get(phi)
            if col is None:
                col = haar_wv_ar1(phi, 1.0, tau)
                if cache is not None:
                    cache[phi] = col
            cols.append(col)
            k += 1
        else:
            cols.append(_linear_column(c, tau))
    return np.column_stack(cols)


def _nnls(X, nu, sw):
    """Weighted NNLS with column scaling; returns (beta, objective)."""
    A = X * sw[:, None]
    b = nu * sw
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    beta_s, rnorm = scipy.optimize.nnls(A / scale, b, maxiter=50 * A.shape[1])
    return beta_s / scale, float(rnorm * rnorm)


def _grid_objectives(comps, starts, tau, nu, sw, cache):
    """The NNLS objective of :func:`_nnls` at every row of ``starts`` (log correlation times).

    All rows are solved at once as unconstrained weighted least squares (batched SVD): where
    that optimum has no negative coefficient it is the NNLS optimum too, with the same
    objective. Only the other rows go through scipy's NNLS, one by one. The starting grid of
    a two-term fit has thousands of rows, which made this the cost of the whole fit.
    """
    X = np.stack([_design(comps, _phi_from_logT(u), tau, cache) for u in starts])
    A = X * sw[None, :, None]
    b = nu * sw
    scale = np.linalg.norm(A, axis=1, keepdims=True)
    scale[scale == 0] = 1.0
    As = A / scale
    beta = np.einsum("mps,s->mp", np.linalg.pinv(As), b)
    resid = b[None, :] - np.einsum("msp,mp->ms", As, beta)
    obj = np.einsum("ms,ms->m", resid, resid)
    for i in np.flatnonzero(~np.all(beta >= 0.0, axis=1) | ~np.isfinite(obj)):
        obj[i] = _nnls(X[i], nu, sw)[1]
    return obj


def _phi_from_logT(u):
    return np.exp(-np.exp(-np.asarray(u, dtype=np.float64)))


def fit_gmwm(
    y: npt.ArrayLike,
    fs: float,
    components: Sequence[str] | str,
    *,
    units: str = "rad/s",
    robust: bool = False,
    eff: float = 0.6,
    levels: int | None = None,
    demean: bool = True,
    n_starts: int = 3,
    quant_step: float | None = None,
    guards: bool = True,
    min_scale_s: float | None = None,
) -> GMWMResult:
    """Fit a sum of noise terms to a series by GMWM.

    Parameters
    ----------
    y : array_like, shape (n,)
        Rate series at ``fs`` Hz.
    fs : float
    components : sequence of str or str
        Noise terms (see :func:`driftkf.models.NoiseSum`): ``white-noise``,
        ``random-walk``, ``gauss-markov`` (any number), ``rate-ramp``,
        ``quantization-noise``; aliases and ``"wn+rw+2*gm"`` work.
    units : str
    robust : bool
        Match the robust (biweight) wavelet variance: for data with outliers.
    eff : float
        Gaussian efficiency of the robust wavelet variance.
    levels : int, optional
        Number of Haar levels (default ``floor(log2(n)) - 1``).
    demean : bool
        Remove the mean first (the wavelet variance ignores it anyway; the
        ramp's sign is read from the mean first difference).
    n_starts : int
        How many of the best grid starting points are refined.
    quant_step : float, optional
        Rate quantisation step of the data (rad/s), for the white-noise floor.
    guards : bool
        Apply the guards (default). ``False`` gives the raw GMWM estimate, for
        comparison with other implementations only (``NoiseSum`` always guards).
    min_scale_s : float, optional
        Fit only the scales of at least this many seconds (default: all). The
        shortest scales of a 100 Hz MEMS gyro carry its internal filter and
        quantisation, which no white + drift sum describes and which, being
        the best-known scales, dominate the fit.

    Returns
    -------
    GMWMResult
        After the guards (see :func:`fit_gmwm_wv`).

    Raises
    ------
    InputError
        Bad series or components.
    ModelError
        More parameters than scales.
    """
    comps = normalise_components(components)
    try:
        fs = float(fs)
    except (TypeError, ValueError):
        raise InputError(f"fs must be a number in Hz, got {fs!r}") from None
    y = to_rad_s(check_series(y, name="GMWM series", min_length=16), units)
    if demean:
        y = y - y.mean()
    wv = wavelet_variance(y, fs, levels=levels, robust=robust, eff=eff)
    ramp_sign = 1.0 if np.mean(np.diff(y)) >= 0 else -1.0
    return fit_gmwm_wv(
        wv,
        comps,
        n_samples=y.size,
        ramp_sign=ramp_sign,
        n_starts=n_starts,
        series_variance=float(np.var(y)),
        quant_step=quant_step,
        guards=guards,
        min_scale_s=min_scale_s,
    )


def fit_gmwm_wv(
    wv: WaveletVariance,
    components: Sequence[str] | str,
    *,
    n_samples: int | None = None,
    ramp_sign: float = 1.0,
    n_starts: int = 3,
    series_variance: float | None = None,
    quant_step: float | None = None,
    guards: bool = True,
    min_scale_s: float | None = None,
) -> GMWMResult:
    """Fit a sum of noise terms to an empirical wavelet variance by GMWM.

    What :func:`fit_gmwm` does after computing the wavelet variance, for a
    wavelet variance obtained otherwise (e.g. pooled over several
    independent segments, :func:`driftkf.pooling.pooled_wavelet_variance`).

    Parameters
    ----------
    wv : WaveletVariance
    components : sequence of str or str
    n_samples : int, optional
        Samples behind ``wv`` (bounds the longest correlation time searched);
        default ``wv.n``.
    ramp_sign : float
        Sign of a ``rate-ramp`` term (the wavelet variance does not see it).
    n_starts : int
    series_variance : float, optional
        Variance of the series, (rad/s)^2, for the white-noise floor; default
        the sum of the wavelet variances over the scales (the part of the
        variance the scales see).
    quant_step : float, optional
        Rate quantisation step (rad/s); the floor is at least ``q^2 / 12``.
    guards : bool
        See :func:`fit_gmwm`.
    min_scale_s : float, optional
        See :func:`fit_gmwm`; the result's ``wv`` holds the fitted scales only.

    Returns
    -------
    GMWMResult
        After the guards of :mod:`driftkf.models._guards`, each said in
        ``warnings``: Gauss-Markov terms with tau < 1 s are folded into the
        white noise (their long-run variance ``sigma2 / (1 - phi)^2``); a
        white-noise variance below the floor is pinned at it (the other terms
        unchanged); the fit is
        flagged when it leaves the 95% interval of the wavelet variance at
        more than a quarter of the scales, and when it has no drift term.
    """
    comps = normalise_components(components)
    if series_variance is None:
        series_variance = float(np.sum(wv.variance))  # before the short scales are dropped
    wv = _from_scale(wv, min_scale_s)
    fs = float(wv.fs)
    n_samples = int(wv.n if n_samples is None else n_samples)
    n_gm = comps.count("gauss-markov")
    n_params = len(comps) + n_gm
    if n_params > wv.levels.size:
        raise ModelError(
            f"{n_params} parameters but only {wv.levels.size} wavelet scales: "
            "use a longer series or fewer components"
        )
    tau = wv.scales_samples
    nu = wv.variance
    sd = wv.sd
    sw = 1.0 / sd

    cache: dict[Any, Any] = {}  # Gauss-Markov columns of the starting grid, computed once

    def inner(u):
        phis = _phi_from_logT(u)
        X = _design(comps, phis, tau, cache if len(cache) < 4096 else None)
        beta, obj = _nnls(X, nu, sw)
        return beta, obj

    def outer(u):
        return inner(np.sort(u)[::-1])[1]

    if n_gm:
        # starting grid of correlation times (samples) over the scales: quarter octaves for
        # one or two terms (the objective can be sharp in a short correlation time, where
        # the wavelet variance is known to a fraction of a percent), coarser for more terms
        step = {1: 0.25, 2: 0.25, 3: 0.5}.get(n_gm, 1.0)
        logT = np.log(2.0) * np.arange(-4.0, wv.levels[-1] + 1.5, step)
        lo, hi = math.log(0.02), math.log(20.0 * n_samples)
        grid = np.array(list(itertools.combinations(logT[::-1], n_gm)))
        objectives = _grid_objectives(comps, grid, tau, nu, sw, cache)
        starts = [(objectives[i], grid[i]) for i in np.argsort(objectives, kind="stable")]
        best_u, best_obj = None, np.inf
        for obj0, u0 in starts[: max(1, int(n_starts))]:
            res = scipy.optimize.minimize(
                lambda u: outer(np.clip(u, lo, hi)),
                u0,
                method="Nelder-Mead",
                options={"xatol": 1e-7, "fatol": 1e-10 * max(1.0, abs(obj0)), "maxiter": 4000},
            )
            u = np.sort(np.clip(res.x, lo, hi))[::-1]
            obj = outer(u)
            if obj < best_obj:
                best_u, best_obj = u, obj
        phis = _phi_from_logT(best_u)
    else:
        phis = np.zeros(0)
    X = _design(comps, phis, tau)
    beta, objective = _nnls(X, nu, sw)
    res = _build_result(comps, phis, beta, X, wv, ramp_sign, fs, objective, n_params)
    if not guards:
        res.adequacy = wv_adequacy(res.wv, res.theo)
        res.warnings = ["raw GMWM estimate: the guards were not applied (guards=False)"]
        return res
    return _guard(res, white_noise_floor(float(series_variance), quant_step), ramp_sign)


def _from_scale(wv, min_scale_s):
    """The wavelet variance at the scales of at least ``min_scale_s`` seconds (all for None)."""
    if min_scale_s is None:
        return wv
    try:
        min_scale_s = float(min_scale_s)
    except (TypeError, ValueError):
        raise InputError(f"min_scale_s must be a number of seconds, got {min_scale_s!r}") from None
    if not math.isfinite(min_scale_s) or min_scale_s < 0:
        raise InputError(
            f"min_scale_s must be a non-negative number of seconds, got {min_scale_s!r}"
        )
    keep = wv.scales >= min_scale_s
    if not keep.any():
        raise ModelError(
            f"no wavelet scale of {min_scale_s:g} s or more: the longest is {wv.scales[-1]:g} s"
        )
    per_scale = {
        f.name: getattr(wv, f.name)[keep]
        for f in dataclasses.fields(wv)
        if isinstance(getattr(wv, f.name), np.ndarray)
    }
    return dataclasses.replace(wv, **per_scale)


def _rebuild(terms, res, ramp_sign, pin_white=None):
    """GMWMResult of ``terms`` with their own parameters, the white-noise variance set to
    ``pin_white`` when given."""
    comps = [t.kind for t in terms]
    phis = np.array([t.phi_ for t in terms if t.kind == "gauss-markov"])
    tau, nu, sw = res.wv.scales_samples, res.wv.variance, 1.0 / res.wv.sd
    X = _design(comps, phis, tau)
    beta = np.array([_variance_of(t) for t in terms])
    if pin_white is not None:
        # only the white noise is raised to the floor: re-solving the others would let the
        # short scales (the best-known ones) pull the drift terms down to compensate
        beta[comps.index("white-noise")] = pin_white
    objective = float(np.sum(((nu - X @ beta) * sw) ** 2))
    n_params = len(comps) + comps.count("gauss-markov")
    return _build_result(comps, phis, beta, X, res.wv, ramp_sign, 1.0 / res.dt, objective, n_params)


def _variance_of(t):
    if t.kind == "rate-ramp":
        return (t.slope_ * t.dt_) ** 2  # omega^2, omega per sample
    v = {
        "white-noise": "sigma2_",
        "random-walk": "gamma2_",
        "gauss-markov": "sigma2_",
        "quantization-noise": "q2_",
    }[t.kind]
    value = getattr(t, v)
    return 0.0 if value <= np.finfo(float).tiny else value


def _guard(res, floor, ramp_sign):
    """Apply the guards of :mod:`driftkf.models._guards` to a fit; say each in ``warnings``."""
    warnings = []
    terms, folded = fold_fast_terms(res.terms)
    if folded:
        res = _rebuild(terms, res, ramp_sign)
        warnings.append(
            f"{len(folded)} Gauss-Markov term(s) with tau = "
            + ", ".join(f"{t:.3g}" for t in folded)
            + f" s < {DRIFT_MIN_TAU_S:g} s are not drift (the sensor's filter or white noise "
            "seen at the sample rate): folded into the white noise as sigma2 / (1 - phi)^2"
        )
    white = next((t for t in res.terms if t.kind == "white-noise"), None)
    if white is not None and white.sigma2_ < floor:
        before = white.sigma2_
        res = _rebuild(res.terms, res, ramp_sign, pin_white=floor)
        warnings.append(
            f"white-noise variance {before:.3g} (rad/s)^2 per sample collapsed below the physical "
            f"floor {floor:.3g} (1e-3 of the series variance, or the quantisation step^2 / 12): "
            "pinned at the floor, the other terms unchanged"
        )
    res.adequacy = wv_adequacy(res.wv, res.theo)
    if not res.adequacy["adequate"]:
        a = res.adequacy
        warnings.append(
            f"inadequate fit: the model's wavelet variance is outside the 95% interval at "
            f"{a['outside']} of {a['n_scales']} scales (more than a quarter)"
            + (
                "; if the short scales carry the sensor's filter, fit only the scales that matter "
                "for drift (min_scale_s, --wv-min-scale 0.5)"
                if res.wv.scales[0] < 0.5
                else ""
            )
        )
    if res.drift_free:
        warnings.append(drift_free_warning(res.model))
    res.warnings = warnings
    res.white_floor = float(floor)
    return res


def _build_result(comps, phis, beta, X, wv, ramp_sign, fs, objective, n_params):
    dt = 1.0 / fs
    tiny = np.finfo(float).tiny
    terms, params, theo_by_term, dropped = [], [], [], []
    k = 0
    # sort Gauss-Markov terms by decreasing correlation time, keeping the others in place
    for i, c in enumerate(comps):
        b = float(beta[i])
        theo_by_term.append(X[:, i] * b)
        if b <= 0:
            dropped.append(c)
            b = tiny
        if c == "gauss-markov":
            phi = float(phis[k])
            k += 1
            phi = min(max(phi, 1e-300), 1.0 - 1e-16)
            terms.append(GaussMarkov.from_params(dt=dt, bias="none", phi=phi, sigma2=b))
            params.append({"phi": phi, "sigma2": b})
        elif c == "white-noise":
            terms.append(WhiteNoise.from_params(dt=dt, bias="none", sigma2=b))
            params.append({"sigma2": b})
        elif c == "random-walk":
            terms.append(RandomWalk.from_params(dt=dt, gamma2=b))
            params.append({"gamma2": b})
        elif c == "quantization-noise":
            terms.append(QuantizationNoise.from_params(dt=dt, bias="none", q2=b))
            params.append({"q2": b})
        elif c == "rate-ramp":
            omega = float(ramp_sign) * math.sqrt(b)
            terms.append(RateRamp.from_params(dt=dt, slope=omega / dt, level=0.0))
            params.append({"omega": omega, "omega2": b})
    theo = X @ beta
    se = _standard_errors(comps, phis, beta, wv)
    return GMWMResult(
        comps, terms, params, wv, theo, theo_by_term, float(objective), n_params, dt, dropped, se
    )


def _standard_errors(comps, phis, beta, wv):
    """Asymptotic standard errors (D' W D)^-1 with W = diag(1/var_j), ignoring the
    correlation between scales (the "diag" approximation). Per parameter, in
    ``params`` order; None where the information matrix is singular."""
    tau = wv.scales_samples

    def model(theta):
        out, i = np.zeros(tau.size), 0
        for c in comps:
            if c == "gauss-markov":
                out += haar_wv_ar1(theta[i], theta[i + 1], tau)
                i += 2
            else:
                out += theta[i] * _linear_column(c, tau)
                i += 1
        return out

    theta, k = [], 0
    for i, c in enumerate(comps):
        if c == "gauss-markov":
            theta += [float(phis[k]), float(beta[i])]
            k += 1
        else:
            theta.append(float(beta[i]))
    theta = np.array(theta)
    D = np.empty((tau.size, theta.size))
    for p in range(theta.size):
        h = 1e-6 * (abs(theta[p]) if theta[p] != 0 else 1e-12)
        tp, tm = theta.copy(), theta.copy()
        tp[p] += h
        tm[p] -= h
        try:
            D[:, p] = (model(tp) - model(tm)) / (2 * h)
        except ModelError:  # phi stepped out of (-1, 1)
            D[:, p] = (model(theta) - model(tm)) / h
    W = 1.0 / wv.sd**2
    info = D.T @ (D * W[:, None])
    try:
        cov = np.linalg.inv(info)
    except np.linalg.LinAlgError:
        return [None] * theta.size
    d = np.diag(cov)
    return [float(math.sqrt(v)) if v > 0 and math.isfinite(v) else None for v in d]


#: Candidate sums tried by :func:`select_gmwm` by default.
DEFAULT_CANDIDATES = (
    ("white-noise",),
    ("white-noise", "random-walk"),
    ("white-noise", "gauss-markov"),
    ("white-noise", "random-walk", "gauss-markov"),
    ("white-noise", "gauss-markov", "gauss-markov"),
    ("white-noise", "random-walk", "gauss-markov", "gauss-markov"),
    ("quantization-noise", "white-noise", "random-walk", "gauss-markov"),
    ("white-noise", "random-walk", "rate-ramp"),
)


def select_gmwm(
    y: npt.ArrayLike,
    fs: float,
    candidates: Sequence[Sequence[str]] = DEFAULT_CANDIDATES,
    *,
    units: str = "rad/s",
    robust: bool = False,
    eff: float = 0.6,
    levels: int | None = None,
    min_scale_s: float | None = None,
) -> tuple[GMWMResult, list[dict[str, Any]]]:
    """Fit every candidate sum by GMWM and pick the one with the smallest GMWM-BIC.

    Criterion: ``J + p ln(n)``, where J is the GMWM objective (a sum of squared
    standardised wavelet-variance residuals, roughly chi-square with
    n_scales - p degrees of freedom when the model is right; it grows in
    proportion to n when it is wrong), p the number of parameters and n the
    series length: the BIC-type criterion of Andrews (1999) for GMM, which is
    consistent (the penalty grows without bound but slower than the misfit of
    a wrong model). An AIC-type penalty (2 p) was tried and rejected: on pure
    white noise it picks white + Gauss-Markov, because fitting sampling noise
    on the longest scales lowers J by more than 4. It is not Guerrier's WIC
    (which estimates the prediction error of the wavelet variance by a trace
    term and needs a bootstrap).

    Returns
    -------
    best : GMWMResult
    table : list of dict
        One row per candidate: components, objective, n_params, criterion
        (or the error that made it fail), sorted by criterion.
    """
    rows: list[dict[str, Any]] = []
    fits: list[GMWMResult] = []
    for cand in candidates:
        try:
            res = fit_gmwm(
                y,
                fs,
                cand,
                units=units,
                robust=robust,
                eff=eff,
                levels=levels,
                min_scale_s=min_scale_s,
            )
        except ModelError as exc:
            rows.append({"components": list(normalise_components(cand)), "error": str(exc)})
            continue
        fits.append(res)
        rows.append(
            {
                "components": res.components,
                "asked": list(normalise_components(cand)),
                "objective": res.objective,
                "n_params": res.n_params,
                "criterion": res.criterion(),
                "dropped": res.dropped,
                "drift_free": res.drift_free,
                "adequate": res.adequacy["adequate"],
                "warnings": res.warnings,
            }
        )
    if not fits:
        raise ModelError("no candidate noise sum could be fitted")
    best = min(fits, key=lambda r: r.criterion())
    rows.sort(key=lambda r: r.get("criterion", np.inf))
    if best.drift_free:
        best.warnings.append(
            "selection chose a drift-free model: no candidate with a drift term "
            "was better by the GMWM-BIC criterion"
        )
    return best, rows


@register_model
class NoiseSum(_NoiseModel):
    """Sum of independent noise terms, fitted by GMWM (bias instability as Gauss-Markov terms).

    Parameters
    ----------
    components : sequence of str or str
        E.g. ``("white-noise", "random-walk", "gauss-markov", "gauss-markov")``
        or ``"wn+rw+2*gm"``. At most one each of white noise, random walk,
        rate ramp and quantisation noise; any number of Gauss-Markov terms.
        ``"auto"``: choose among :data:`driftkf.models._gmwm.DEFAULT_CANDIDATES`
        by the GMWM-BIC criterion (:func:`select_gmwm`).
    bias : {"fit", "none"}
        Constant bias state around the mean (ignored when a random walk or
        rate ramp gives the sum a level of its own).
    robust : bool
        Fit on the robust wavelet variance (for data with outliers).
    eff : float
        Efficiency of the robust wavelet variance.
    levels : int, optional
        Haar levels used by GMWM (default: all but the last).
    average : int
    min_scale_s : float, optional
        Fit only the wavelet scales of at least this many seconds (default all;
        see :func:`driftkf.models.fit_gmwm`).

    Attributes
    ----------
    components_ : list of str
        The canonical components fitted (the selected ones for ``"auto"``).
    terms_ : list of DriftModel
        The fitted terms (zero-mean, ``bias="none"``), in ``components_`` order
        with Gauss-Markov terms sorted by decreasing correlation time.
    gmwm_ : dict
        Objective value, number of parameters, criterion, wavelet variances,
        and what the guards did (``warnings``, ``adequacy``, ``drift_free``,
        ``white_floor``; see :func:`driftkf.models.fit_gmwm_wv`).
    warnings_ : list of str
        The guards' warnings, also printed by :meth:`summary`.
    """

    kind = "noise-sum"
    min_samples = 16
    _learned_keys = ()

    def __init__(
        self,
        components: Sequence[str] | str = ("white-noise", "random-walk", "gauss-markov"),
        bias: str = "fit",
        robust: bool = False,
        eff: float = 0.6,
        levels: int | None = None,
        average: int = 1,
        min_scale_s: float | None = None,
    ) -> None:
        self.components = components
        self.bias = bias
        self.robust = robust
        self.eff = eff
        self.levels = levels
        self.average = average
        self.min_scale_s = min_scale_s

    def _is_auto(self):
        return isinstance(self.components, str) and self.components.strip().lower() == "auto"

    @property
    def has_level(self) -> bool:  # type: ignore[override]  # a class attribute elsewhere
        if hasattr(self, "components_"):
            comps = self.components_
        elif self._is_auto():
            return False
        else:
            comps = normalise_components(self.components)
        return any(t in ("random-walk", "rate-ramp") for t in comps)

    @classmethod
    def from_terms(
        cls, terms: Sequence[DriftModel], *, mean: float = 0.0, bias: str = "fit"
    ) -> NoiseSum:
        """A sum of already-built terms (e.g. from ``from_params``), as if fitted."""
        if not terms:
            raise InputError("a noise sum needs at least one term")
        dts = {t.dt_ for t in terms}
        if len(dts) != 1:
            raise ModelError(f"terms have different steps {sorted(dts)}")
        model = cls(components=[t.kind for t in terms], bias=bias)
        model.dt_ = terms[0].dt_
        model.fs_in_ = 1.0 / model.dt_
        model.n_fit_ = 0
        model.mean_ = float(mean) if model._fits_bias() else 0.0
        model.level_var_ = 0.0
        model.terms_ = list(terms)
        model.components_ = [t.kind for t in terms]
        model.gmwm_ = {}
        model._end_state_ = model._core_state_space().x0
        return model

    def _fit(self, y):
        fs = 1.0 / self.dt_
        res = rows = None
        if self._is_auto():
            # the wavelet variance ignores the mean, so select first, then set up the bias
            res, rows = select_gmwm(
                y - y.mean(),
                fs,
                robust=self.robust,
                eff=self.eff,
                levels=self.levels,
                min_scale_s=self.min_scale_s,
            )
            self.components_ = list(res.components)
        else:
            self.components_ = normalise_components(self.components)
        z = self._fit_common(y)
        if res is None:
            res = fit_gmwm(
                z,
                fs,
                self.components_,
                robust=self.robust,
                eff=self.eff,
                levels=self.levels,
                demean=False,
                min_scale_s=self.min_scale_s,
            )
        # the guards may fold terms into the white noise: the fitted components are the result's
        self.components_ = list(res.components)
        self.terms_ = res.terms
        self.gmwm_ = res.summary_dict()
        if rows is not None:
            self.gmwm_["selection"] = rows
        if any(t.kind in ("random-walk", "rate-ramp") for t in self.terms_):
            # the level is a state of these terms: start them at the first value
            self._seed_levels(z)
        self._finish_fit(z)

    def _seed_levels(self, z):
        for t in self.terms_:
            t.level_var_ = float(np.var(z))
            if t.kind == "rate-ramp":
                t.level_ = float(z[0])

    @property
    def warnings_(self) -> list[str]:
        """What the fit's guards changed or flagged (:mod:`driftkf.models._guards`); [] if none."""
        return list(self.gmwm_.get("warnings", [])) if hasattr(self, "gmwm_") else []

    def _set_learned(self, **kw):
        pass

    def _learned(self):
        return {}

    def _physical(self):
        return {}

    def parameters(self) -> dict[str, Any]:
        self._check_fitted()
        return {
            "kind": self.kind,
            "dt_s": self.dt_,
            "mean_rad_s": self.mean_,
            "terms": [t.parameters() for t in self.terms_],
            "gmwm": self.gmwm_,
        }

    def summary(self) -> str:
        lines = [
            DriftModel.summary(self),
            f"  bias (mean) = {self.mean_:.6g} rad/s"
            + ("" if self._fits_bias() else "  (level in the terms)"),
        ]
        for t in self.terms_:
            p = t.parameters()
            lines.append(
                f"  + {t.kind}: "
                + ", ".join(
                    f"{k} = {v:.6g}" for k, v in {**p["per_sample"], **p["physical"]}.items()
                )
            )
        if self.gmwm_:
            lines.append(
                f"  GMWM objective {self.gmwm_.get('objective', float('nan')):.6g} on "
                f"{self.gmwm_.get('n_scales')} scales"
                + (" (robust WV)" if self.gmwm_.get("robust") else "")
            )
        lines += [f"  WARNING: {w}" for w in self.warnings_]
        return "\n".join(lines)

    def _core_state_space(self):
        parts = [t._core_state_space() for t in self.terms_]
        R = sum(p.R for p in parts)
        with_states = [p for p in parts if p.n_states]
        if not with_states:
            return _empty_ss(self.dt_, R)
        names = [
            f"{t.kind}{i}."
            for i, (t, p) in enumerate(zip(self.terms_, parts, strict=True))
            if p.n_states
        ]
        ss = block_diag(*with_states, prefixes=names)
        return _with_R(ss, R - ss.R)

    def _end_state(self, z):
        ss = self._core_state_space()
        if ss.n_states == 0:
            return np.zeros(0)
        x0 = ss.x0.copy()
        # random-walk / ramp levels start at the first value
        i = 0
        for t in self.terms_:
            n = t._core_state_space().n_states
            if t.kind == "random-walk" or t.kind == "rate-ramp":
                x0[i] = z[0]
            i += n
        return end_state(ss, z, x=x0)[0]

    def _fitted_state(self):
        d = super()._fitted_state()
        d["terms"] = [t.to_dict() for t in self.terms_]
        d["components"] = list(self.components_)
        d["gmwm"] = self.gmwm_
        return d

    def _set_fitted_state(self, d):
        terms = d["terms"]
        # the terms are the basic models, never sums (a file cannot nest sums without end)
        bad = [
            t.get("kind") if isinstance(t, dict) else t
            for t in terms
            if not isinstance(t, dict) or t.get("kind") not in NOISE_COMPONENTS
        ]
        if bad:
            raise ModelError(
                f"noise-sum terms must be of the kinds {', '.join(NOISE_COMPONENTS)}; "
                f"got {bad[0]!r}"
            )
        self.terms_ = [model_from_dict(t) for t in terms]
        self.components_ = [str(c) for c in d.get("components", [t.kind for t in self.terms_])]
        self.gmwm_ = dict(d.get("gmwm") or {})
        super()._set_fitted_state(d)

    def _check_loaded(self):
        if not self.terms_:
            raise ModelError("a noise sum needs at least one term; this one has none")
        kinds = [t.kind for t in self.terms_]
        if self.components_ != kinds:
            raise ModelError(f"components {self.components_} do not match the terms {kinds}")
        steps = sorted({t.dt_ for t in self.terms_})
        if any(not math.isclose(s, self.dt_, rel_tol=1e-9) for s in steps):
            raise ModelError(f"terms have steps {steps} s; the sum has {self.dt_} s")
        super()._check_loaded()
