"""State-space constructors for ARMA and ARIMA drift models (Harvey form, differencing kept).

The layout is statsmodels' SARIMAX one (``simple_differencing=False``), so
the matrices can be checked against it term by term. For ARIMA(p, d, q) with
mean ``mu`` of the differences the state at time t is::

    x_t = [y_{t-1}, (1-B) y_{t-1}, ..., (1-B)^{d-1} y_{t-1},   # d integrators
           s_t[0], ..., s_t[r-1],                             # ARMA(p, q), r = max(p, q+1)
           mu]                                                # constant (only if mu != 0)

with ``s_t[0] = w_t = (1-B)^d y_t - mu`` and ``y_t = H x_t``. The integrators
carry the unit roots of the differencing; they get the explicit diffuse
initial variance :data:`DIFFUSE_FACTOR` times a variance scale. The ARMA
block's initial covariance solves the discrete Lyapunov equation
``P = T P T' + sigma2 R R'``; the constant state is known (variance 0).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import scipy.linalg
import scipy.signal

from .._errors import ModelError
from ..statespace import StateSpace

__all__ = [
    "DIFFUSE_FACTOR",
    "arma_harvey",
    "arma_state",
    "arma_residuals",
    "arima_state_space",
    "arima_state",
]

#: Initial variance of the non-stationary (integrator) states, in units of the
#: variance scale passed to :func:`arima_state_space` (the variance of the fit
#: series at the model step, for fitted models). Large enough that the first
#: few measurements dominate it, small enough to stay well conditioned.
DIFFUSE_FACTOR = 1e6


def _as_poly(coefs):
    return np.asarray(coefs, dtype=np.float64).reshape(-1)


def arma_harvey(ar: npt.ArrayLike, ma: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Harvey-form ``T`` (r x r) and ``R`` (r,) of an ARMA(p, q), r = max(p, q + 1).

    ``s_{t+1} = T s_t + R e_{t+1}``, ``w_t = s_t[0]``; ``T`` has the AR
    coefficients in its first column and ones on the superdiagonal,
    ``R = [1, theta_1, ..., theta_{r-1}]``.
    """
    ar, ma = _as_poly(ar), _as_poly(ma)
    r = max(ar.size, ma.size + 1)
    T = np.zeros((r, r))
    T[: ar.size, 0] = ar
    T[np.arange(r - 1), np.arange(1, r)] = 1.0
    R = np.zeros(r)
    R[0] = 1.0
    R[1 : ma.size + 1] = ma
    return T, R


def arma_residuals(w, ar, ma):
    """Innovations ``e`` of ``phi(B) w = theta(B) e`` with zero pre-sample values."""
    ar, ma = _as_poly(ar), _as_poly(ma)
    return scipy.signal.lfilter(np.r_[1.0, -ar], np.r_[1.0, ma], w)


def arma_state(w_tail, e_tail, ar, ma):
    """Harvey state ``s_t`` from the last values of ``w`` and ``e`` (newest last).

    ``s_t[i] = sum_{k=i}^{r-1} (phi_{k+1} w_{t-1-k+i} + theta_k e_{t-k+i})`` for
    i >= 1 and ``s_t[0] = w_t``. Needs the last ``r`` values of both (zeros
    stand in for values before the start). Works on stacked tails too:
    ``w_tail`` of shape (m, r) gives states of shape (m, r).
    """
    ar, ma = _as_poly(ar), _as_poly(ma)
    r = max(ar.size, ma.size + 1)
    w_tail = np.asarray(w_tail, dtype=np.float64)
    e_tail = np.asarray(e_tail, dtype=np.float64)
    phi = np.zeros(r + 1)
    phi[1 : ar.size + 1] = ar  # phi[j] = phi_j
    theta = np.zeros(r)
    theta[0] = 1.0
    theta[1 : ma.size + 1] = ma  # theta[k] = theta_k, theta_0 = 1
    w_lag = w_tail[..., ::-1]  # w_lag[..., j] = w_{t-j}
    e_lag = e_tail[..., ::-1]
    s = np.zeros(w_tail.shape[:-1] + (r,))
    s[..., 0] = w_lag[..., 0]
    for i in range(1, r):
        k = np.arange(i, r)
        s[..., i] = w_lag[..., k - i + 1] @ phi[k + 1] + e_lag[..., k - i] @ theta[k]
    return s


def arima_state(y_tail, ar, ma, d, mean, e_tail=None):
    """ARIMA state ``x_t`` (without the constant) at the last sample of ``y_tail``.

    ``y_tail`` holds at least ``r + d`` levels (newest last), ``e_tail`` the
    last ``r`` innovations (zeros when omitted: exact for pure AR).
    """
    ar, ma = _as_poly(ar), _as_poly(ma)
    r = max(ar.size, ma.size + 1)
    y_tail = np.asarray(y_tail, dtype=np.float64)
    if y_tail.shape[-1] < r + d:
        raise ModelError(
            f"need the last {r + d} values for the ARIMA state, got {y_tail.shape[-1]}"
        )
    diffs = [y_tail]
    for _ in range(d):
        diffs.append(np.diff(diffs[-1], axis=-1))
    integrators = [diffs[j][..., -2] for j in range(d)]  # (1-B)^j y_{t-1}
    w_tail = diffs[d][..., -r:] - mean
    if e_tail is None:
        e_tail = np.zeros_like(w_tail)
    s = arma_state(w_tail, e_tail, ar, ma)
    return np.concatenate([np.stack(integrators, axis=-1) if d else s[..., :0], s], axis=-1)


def arima_state_space(
    ar: npt.ArrayLike,
    ma: npt.ArrayLike,
    d: int,
    mean: float,
    sigma2: float,
    dt: float,
    *,
    x0: npt.ArrayLike | None = None,
    variance_scale: float = 1.0,
    include_mean: bool | None = None,
    nonstationary: str = "raise",
) -> StateSpace:
    """StateSpace of ARIMA(p, d, q) with mean ``mean`` of the d-th differences.

    Parameters
    ----------
    ar, ma : array_like
        phi_1..phi_p and theta_1..theta_q (unitless).
    d : int
        Order of differencing; its unit roots are kept as integrator states.
    mean : float
        Mean of the d-th differences (rad/s per step^d... i.e. rad/s for d = 0, 1).
    sigma2 : float
        Innovation variance, (rad/s)^2.
    dt : float
        Step in seconds.
    x0 : array_like, optional
        Initial state without the constant (from :func:`arima_state`); zeros by default.
    variance_scale : float
        The diffuse initial variance of the integrators is
        ``DIFFUSE_FACTOR * variance_scale``.
    include_mean : bool, optional
        Add the constant state; default: when ``mean != 0``.
    nonstationary : {"raise", "diffuse"}
        What to do when the ARMA part has a root on or inside the unit circle
        (no stationary covariance exists): raise :class:`ModelError`, or give
        that block the diffuse variance too.

    Returns
    -------
    StateSpace
    """
    ar, ma = _as_poly(ar), _as_poly(ma)
    T, R = arma_harvey(ar, ma)
    r = T.shape[0]
    if include_mean is None:
        include_mean = mean != 0.0
    m = int(bool(include_mean))
    n = d + r + m
    F = np.zeros((n, n))
    F[:d, :d] = np.triu(np.ones((d, d)))
    F[:d, d] = 1.0  # each integrator adds w_t
    F[d : d + r, d : d + r] = T
    H = np.zeros(n)
    H[:d] = 1.0
    H[d] = 1.0
    Q = np.zeros((n, n))
    Q[d : d + r, d : d + r] = sigma2 * np.outer(R, R)
    P0 = np.zeros((n, n))
    P0[:d, :d] = DIFFUSE_FACTOR * variance_scale * np.eye(d)
    if np.all(np.abs(np.linalg.eigvals(T)) < 1.0):
        P0[d : d + r, d : d + r] = scipy.linalg.solve_discrete_lyapunov(T, sigma2 * np.outer(R, R))
    elif nonstationary == "diffuse":
        P0[d : d + r, d : d + r] = DIFFUSE_FACTOR * variance_scale * np.eye(r)
    else:
        raise ModelError(
            "the ARMA part is not stationary (an AR root on or inside the unit "
            "circle): no stationary initial covariance; difference once more"
        )
    names = [("y" if j == 0 else f"diff{j}") + "[t-1]" for j in range(d)]
    names += ["w[t]"] + [f"arma{i}" for i in range(1, r)]
    state = np.zeros(n)
    if x0 is not None:
        state[: d + r] = np.asarray(x0, dtype=np.float64).reshape(d + r)
    if m:
        F[:d, -1] = 1.0  # the mean adds to the d-th difference
        F[-1, -1] = 1.0
        H[-1] = 1.0  # (1-B)^d y_t = mean + w_t
        state[-1] = mean
        names.append("mean")
    return StateSpace(F=F, Q=Q, H=H, x0=state, P0=P0, dt=dt, names=names)
