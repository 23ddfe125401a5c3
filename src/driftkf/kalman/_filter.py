"""Fast exact Kalman filter and RTS smoother for time-invariant (or periodic) linear models.

:func:`batch_filter` and :func:`rts_smoother` give the same results as
filterpy's ``KalmanFilter.batch_filter`` and ``KalmanFilter.rts_smoother`` on
the same filter (to about 1e-12 relative; tested to 1e-9), compiled with
numba. What makes them fast without changing the answer:

- ``F`` is applied as a list of its non-zero entries (companion and block
  diagonal drift models are mostly zeros): ``F P F'`` costs ``2 nnz(F) n``
  instead of ``2 n^3``;
- the update is the Joseph form evaluated as rank-m corrections, ``O(n^2 m)``,
  with no matrix inverse for scalar measurements;
- steady state: once the covariance carried from one step to the next
  repeats to ``steady_tol`` (relative per element, default 1e-15, a few ulps), the
  filter stops propagating it and reuses the gain, so a step costs one
  ``F x`` and one ``K y``. A missing measurement breaks the steady state
  (the covariance grows) and the full recursion resumes from the frozen
  covariance until it has converged again.

:func:`batch_smoother` smooths batches too long to keep every covariance
(checkpoints every ``sqrt(n_steps)`` steps, segments re-filtered on the way
back): the same answer in ``O(sqrt(n_steps))`` memory.

Shapes follow the package convention: vectors are ``(n,)``, so filtered
means are ``(n_steps, n)`` even when the filterpy host keeps ``x`` as a
column ``(n, 1)`` (filterpy's batch_filter then returns ``(n_steps, n, 1)``).

Missing measurements: ``zs`` may be a list with ``None`` entries (filterpy's
convention: the update is skipped) or a float array with NaN. A step whose
measurement is all NaN is skipped exactly like ``None``. A step where only
some components are NaN is updated with the observed components (the same
as filterpy's ``update`` with ``H`` and ``R`` restricted to those rows).

References
----------
R. E. Kalman, "A new approach to linear filtering and prediction problems", 1960.
H. E. Rauch, F. Tung, C. T. Striebel, "Maximum likelihood estimates of linear
dynamic systems", AIAA Journal 3(8), 1965.
R. Labbe, FilterPy, https://github.com/rlabbe/filterpy (the reference results).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._errors import InputError, ModelError
from . import _kernels as kn
from ._events import MAX_GAP, event_end_state, event_plan, event_readout, event_steps
from ._events import sparse_csr as _sparse_F

__all__ = [
    "batch_filter",
    "rts_smoother",
    "batch_smoother",
    "filter_readout",
    "smoother_fits",
    "end_state",
    "FilterResult",
    "SmoothResult",
    "LinearModel",
    "SMOOTHER_MEMORY_LIMIT",
]

#: Largest memory (bytes) the smoother's stored covariances may take in
#: :func:`filter_readout`; above it the filtered readout is returned instead.
SMOOTHER_MEMORY_LIMIT = 768 * 2**20

_STORES = ("full", "states", "readout")


@dataclass
class LinearModel:
    """The matrices of a linear Kalman filter: process and measurement model (all float64).

    What :func:`batch_filter` runs and :func:`driftkf.augment.augment_matrices`
    returns. A drift model on its own is a :class:`~driftkf.StateSpace` (one
    read-out row, the white part a scalar, a step, state names, a continuous
    form); a filter's model has any number of measurement rows ``H`` with
    their covariance ``R`` and may be periodic. The constructor takes
    ``(n, n)`` matrices for a time-invariant model, a scalar ``R`` or an
    ``(n,)`` ``H`` for one measurement row.

    Attributes
    ----------
    F : ndarray, shape (p, n, n)
        Transition; step ``i`` (0-based) uses ``F[i % p]``; ``p = 1`` for a
        time-invariant model, ``p > 1`` for a periodic one (a held drift model,
        :class:`~driftkf.statespace.HoldSchedule`).
    Q : ndarray, shape (p, n, n)
    H : ndarray, shape (m, n)
    R : ndarray, shape (m, m)
    x0 : ndarray, shape (n,)
        State before the first step.
    P0 : ndarray, shape (n, n)
    B : ndarray, shape (n, n_u) or None
    alpha_sq : float
        filterpy's fading-memory factor ``alpha**2`` (1 = ordinary filter).
    """

    F: np.ndarray
    Q: np.ndarray
    H: np.ndarray
    R: np.ndarray
    x0: np.ndarray
    P0: np.ndarray
    B: np.ndarray | None = None
    alpha_sq: float = 1.0

    def __post_init__(self) -> None:
        self.F = np.asarray(self.F, dtype=np.float64)
        if self.F.ndim == 2:
            self.F = self.F[None]
        self.Q = np.asarray(self.Q, dtype=np.float64)
        if self.Q.ndim == 2:
            self.Q = np.broadcast_to(self.Q, self.F.shape).copy()
        self.H = np.asarray(self.H, dtype=np.float64)
        if self.H.ndim == 1:
            self.H = self.H.reshape(1, -1)
        self.R = np.asarray(self.R, dtype=np.float64)
        if self.R.ndim == 0:
            self.R = self.R.reshape(1, 1)
        self.x0 = np.asarray(self.x0, dtype=np.float64).reshape(-1)
        self.P0 = np.asarray(self.P0, dtype=np.float64)
        self.alpha_sq = float(self.alpha_sq)

    @property
    def n_states(self) -> int:
        """Number of states ``n``."""
        return self.F.shape[1]

    @property
    def period(self) -> int:
        """Number of distinct steps ``p`` (1 for a time-invariant model)."""
        return self.F.shape[0]


@dataclass
class FilterResult:
    """What :func:`batch_filter` returns.

    Attributes
    ----------
    x : ndarray, shape (n_steps, n), or None
        Filtered (posterior) means, as filterpy's ``means``.
    P : ndarray, shape (n_steps, n, n), or None
        Filtered covariances (``store="full"`` only).
    x_prior : ndarray, shape (n_steps, n), or None
        Predicted (prior) means, as filterpy's ``means_p``.
    P_prior : ndarray, shape (n_steps, n, n), or None
        Predicted covariances (``store="full"`` only).
    loglik : float
        Sum over the updated steps of ``log N(y; 0, S)`` (the innovations),
        what summing filterpy's ``kf.log_likelihood`` after each update gives.
        Skipped steps add nothing.
    readout_mean : ndarray, shape (n_steps,) or (n_steps, n_readout), or None
        ``r @ x`` of the filtered means for the ``readout`` row(s) ``r``.
    readout_var : ndarray, same shape as readout_mean, or None
        ``r @ P @ r`` of the filtered covariances.
    x_last : ndarray, shape (n,)
        Filtered mean after the last step (``x_prior`` of the last step with
        ``update_first=True``): where a following batch starts.
    P_last : ndarray, shape (n, n)
    n_steady : int
        Steps served from the steady state (diagnostic; 0 with
        ``steady_state=False``).
    model : LinearModel
        The matrices used (what :func:`rts_smoother` needs).
    update_first : bool
    n_steps : int
    """

    x: np.ndarray | None
    P: np.ndarray | None
    x_prior: np.ndarray | None
    P_prior: np.ndarray | None
    loglik: float
    readout_mean: np.ndarray | None
    readout_var: np.ndarray | None
    x_last: np.ndarray
    P_last: np.ndarray
    n_steady: int
    model: LinearModel
    update_first: bool = False
    n_steps: int = 0

    def __repr__(self):
        stored = [
            k
            for k in ("x", "P", "x_prior", "P_prior", "readout_mean")
            if getattr(self, k) is not None
        ]
        return (
            f"FilterResult(n_states={self.model.n_states}, loglik={self.loglik!r}, "
            f"n_steady={self.n_steady}, stored={stored})"
        )


@dataclass
class SmoothResult:
    """What :func:`rts_smoother` returns.

    Attributes
    ----------
    x : ndarray, shape (n_steps, n), or None
        Smoothed means (filterpy's first output).
    P : ndarray, shape (n_steps, n, n), or None
        Smoothed covariances (``store="full"``).
    K : ndarray, shape (n_steps, n, n), or None
        Smoother gains, ``K[-1] = 0`` (``store="full"``).
    P_pred : ndarray, shape (n_steps, n, n), or None
        ``F P_k F' + Q`` used at each step, ``P_pred[-1]`` = the last filtered
        covariance, as filterpy's ``Pp`` (``store="full"``).
    readout_mean, readout_var : ndarray, shape (n_steps,) or (n_steps, n_readout), or None
        ``r @ x`` and ``r @ P @ r`` of the smoothed states.
    n_singular : int
        Steps whose predicted covariance ``F P F' + Q`` was singular (a
        Cholesky pivot below 1e-12 of its diagonal entry), where the gain used
        a generalised inverse instead of the Cholesky factor (see
        :func:`rts_smoother`).
    """

    x: np.ndarray | None
    P: np.ndarray | None
    K: np.ndarray | None
    P_pred: np.ndarray | None
    readout_mean: np.ndarray | None
    readout_var: np.ndarray | None
    n_singular: int = 0


# ---------------------------------------------------------------- inputs


def _as_float(a, what):
    try:
        return np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} must be numeric: {exc}") from None


def _model_from(kf, F, H, Q, R, x0, P0, B, alpha):
    """Merge a filterpy KalmanFilter with explicit matrices (explicit ones win)."""
    if kf is not None:
        F = kf.F if F is None else F
        H = kf.H if H is None else H
        Q = kf.Q if Q is None else Q
        R = kf.R if R is None else R
        x0 = kf.x if x0 is None else x0
        P0 = kf.P if P0 is None else P0
        B = kf.B if B is None else B
        alpha_sq = float(getattr(kf, "_alpha_sq", 1.0)) if alpha is None else float(alpha) ** 2
    else:
        missing = [
            nm
            for nm, v in (("F", F), ("H", H), ("Q", Q), ("R", R), ("x0", x0), ("P0", P0))
            if v is None
        ]
        if missing:
            raise InputError(
                f"give a filterpy KalmanFilter or all of F, H, Q, R, x0, P0 "
                f"(missing: {', '.join(missing)})"
            )
        alpha_sq = 1.0 if alpha is None else float(alpha) ** 2
    x0 = _as_float(x0, "x0").reshape(-1)
    n = x0.size
    F = _as_float(F, "F")
    if F.ndim == 2:
        F = F[None]
    if F.ndim != 3 or F.shape[1:] != (n, n):
        raise InputError(f"F must be ({n}, {n}) or (period, {n}, {n}), got shape {F.shape}")
    Q = _as_float(Q, "Q")
    if Q.ndim == 2:
        Q = np.broadcast_to(Q, (F.shape[0],) + Q.shape).copy()
    if Q.shape != F.shape:
        raise InputError(f"Q must be ({n}, {n}) or match F's shape {F.shape}, got {Q.shape}")
    H = _as_float(H, "H")
    if H.ndim == 1:
        H = H.reshape(1, -1)
    if H.ndim != 2 or H.shape[1] != n:
        raise InputError(f"H must be (m, {n}), got shape {H.shape}")
    m = H.shape[0]
    R = _as_float(R, "R")
    if R.ndim == 0 and m == 1:
        R = R.reshape(1, 1)
    if R.shape != (m, m):
        raise InputError(f"R must be ({m}, {m}), got shape {R.shape}")
    P0 = _as_float(P0, "P0")
    if P0.shape != (n, n):
        raise InputError(f"P0 must be ({n}, {n}), got shape {P0.shape}")
    if B is not None:
        B = _as_float(B, "B")
        if B.ndim == 1:
            B = B.reshape(n, -1) if B.size % n == 0 else B
        if B.ndim != 2 or B.shape[0] != n:
            raise InputError(f"B must be ({n}, n_u), got shape {B.shape}")
    for nm, a in (("F", F), ("Q", Q), ("H", H), ("R", R), ("x0", x0), ("P0", P0)):
        if not np.all(np.isfinite(a)):
            raise InputError(f"{nm} has NaN or infinite entries")
    if not alpha_sq > 0:
        raise InputError(f"alpha must be non-zero, got alpha**2 = {alpha_sq}")
    return LinearModel(
        F=np.ascontiguousarray(F),
        Q=np.ascontiguousarray(Q),
        H=np.ascontiguousarray(H),
        R=np.ascontiguousarray(R),
        x0=x0.copy(),
        P0=np.ascontiguousarray(P0),
        B=B,
        alpha_sq=alpha_sq,
    )


def _measurements(zs, m):
    """zs as an (n_steps, m) float array, NaN where missing (None entries included)."""
    Z = None
    if isinstance(zs, np.ndarray) and zs.dtype != object:
        Z = zs.astype(np.float64, copy=False)
    else:
        try:  # a list of numbers or equal-sized arrays without None: one conversion
            Z = np.asarray(zs, dtype=np.float64)
        except (TypeError, ValueError):
            Z = None
    if Z is None:
        rows = []
        for k, z in enumerate(zs):
            if z is None:
                rows.append(np.full(m, np.nan))
                continue
            a = np.asarray(z, dtype=object).reshape(-1)
            if a.size != m:
                raise InputError(f"measurement {k} has {a.size} values, the filter expects {m}")
            rows.append(np.array([np.nan if v is None else float(v) for v in a]))
        Z = np.array(rows, dtype=np.float64).reshape(len(rows), m)
    if Z.size == 0:
        Z = np.zeros((0, m))
    if Z.ndim == 1 and m == 1:
        Z = Z.reshape(-1, 1)
    elif Z.ndim == 3 and Z.shape[1:] == (m, 1):
        Z = Z[:, :, 0]
    if Z.ndim != 2 or Z.shape[1] != m:
        raise InputError(
            f"zs must be (n_steps, {m}) (or (n_steps,) for scalar measurements), "
            f"got shape {Z.shape}"
        )
    if np.isinf(Z).any():
        raise InputError("zs has infinite values (use NaN or None for a missing measurement)")
    return np.ascontiguousarray(Z)


def _inputs(us, model, n_steps):
    if us is None:
        return np.zeros((0, 0)), False
    if model.B is None:
        raise InputError("inputs us were given but the model has no B")
    n_u = model.B.shape[1]
    U = _as_float(us, "us")
    if U.ndim == 1 and n_u == 1:
        U = U.reshape(-1, 1)
    elif U.ndim == 3 and U.shape[1:] == (n_u, 1):
        U = U[:, :, 0]
    if U.shape != (n_steps, n_u):
        raise InputError(f"us must be ({n_steps}, {n_u}), got shape {U.shape}")
    if not np.all(np.isfinite(U)):
        raise InputError("us has NaN or infinite values")
    return np.ascontiguousarray(U), True


def _readout_rows(readout, n):
    if readout is None:
        return np.zeros((0, n)), False, False
    r = _as_float(readout, "readout")
    vector = r.ndim == 1
    r = r.reshape(1, -1) if vector else r
    if r.ndim != 2 or r.shape[1] != n:
        raise InputError(f"readout must be ({n},) or (n_readout, {n}), got shape {r.shape}")
    return np.ascontiguousarray(r), True, vector


# ---------------------------------------------------------------- public functions


def batch_filter(
    zs: ArrayLike | Sequence[Any],
    kf: Any = None,
    *,
    F: ArrayLike | None = None,
    H: ArrayLike | None = None,
    Q: ArrayLike | None = None,
    R: ArrayLike | None = None,
    x0: ArrayLike | None = None,
    P0: ArrayLike | None = None,
    B: ArrayLike | None = None,
    us: ArrayLike | None = None,
    alpha: float | None = None,
    update_first: bool = False,
    store: str = "full",
    readout: ArrayLike | None = None,
    steady_state: bool = True,
    steady_tol: float = 1e-15,
) -> FilterResult:
    """Run a linear Kalman filter over a batch of measurements.

    The same recursion as filterpy's ``KalmanFilter.batch_filter`` (predict
    then update, Joseph-form covariance update, fading memory ``alpha``), so
    the same results; ``kf`` itself is not modified.

    Parameters
    ----------
    zs : array_like, shape (n_steps,) or (n_steps, m), or list
        Measurements; ``None`` entries or NaN rows are missing (no update);
        NaN in some components only updates with the others.
    kf : filterpy.kalman.KalmanFilter, optional
        Supplies F, H, Q, R, x (as ``x0``), P (as ``P0``), B and alpha; any
        matrix given explicitly overrides the filter's.
    F : array_like, shape (n, n) or (p, n, n)
        Transition; a stack of ``p`` matrices is a periodic model (step ``i``
        uses ``F[i % p]``), e.g. :attr:`driftkf.augment.AugmentIndex.periodic`.
    H : array_like, shape (m, n)
    Q : array_like, shape (n, n) or (p, n, n)
    R : array_like, shape (m, m) (a scalar when m = 1)
    x0 : array_like, shape (n,) or (n, 1)
        State before the first step (filterpy's ``kf.x``).
    P0 : array_like, shape (n, n)
    B : array_like, shape (n, n_u), optional
    us : array_like, shape (n_steps, n_u) (or (n_steps,) when n_u = 1), optional
        Control inputs: ``x = F x + B u`` at each predict.
    alpha : float, optional
        Fading-memory factor (``P = alpha^2 F P F' + Q``); default the
        filter's, else 1.
    update_first : bool
        Update then predict at each step (filterpy's ``update_first``).
    store : {"full", "states", "readout"}
        What to keep per step: ``"full"`` the means and covariances (memory
        ``2 n_steps n^2`` floats), ``"states"`` the means only, ``"readout"``
        nothing but the readout (an hour of 400 Hz data with 17 states needs
        3 GB per covariance array: use ``"readout"`` or ``"states"``).
    readout : array_like, shape (n,) or (n_readout, n), optional
        Row(s) ``r``: the result then has ``r @ x`` and ``r @ P @ r`` of the
        filtered states at every step (e.g. ``AugmentIndex.readout(0)``).
    steady_state : bool
        Freeze the covariance once it has converged (see the module notes).
    steady_tol : float
        Convergence test: every element of the carried covariance changed
        by at most ``steady_tol * sqrt(P_aa P_bb)`` (scale-free per state)
        over one period of fully observed steps. 0 means bitwise equality.
        Steps after the freeze differ from the full recursion by about the
        rounding noise of the recursion itself (1e-13 relative or less in
        the benchmark, against filterpy's own 1e-13 difference).

    Returns
    -------
    FilterResult

    Raises
    ------
    InputError
        Inconsistent shapes, non-finite matrices or inputs, an unknown store.
    ModelError
        The innovation covariance is not positive definite at some step.
    """
    if store not in _STORES:
        raise InputError(f"store must be one of {_STORES}, got {store!r}")
    model = _model_from(kf, F, H, Q, R, x0, P0, B, alpha)
    m, n = model.H.shape
    Z = _measurements(zs, m)
    n_steps = Z.shape[0]
    U, has_u = _inputs(us, model, n_steps)
    Rr, has_ro, ro_vector = _readout_rows(readout, n)
    steady_tol = float(steady_tol)
    if not steady_tol >= 0:
        raise InputError(f"steady_tol must be >= 0, got {steady_tol}")
    store_x = store in ("full", "states")
    store_P = store == "full"
    return _run_filter(
        model,
        Z,
        U,
        has_u,
        Rr,
        has_ro,
        ro_vector,
        bool(update_first),
        store_x,
        store_P,
        bool(steady_state),
        steady_tol,
    )


def rts_smoother(
    filtered: FilterResult | tuple[ArrayLike, ArrayLike],
    kf: Any = None,
    *,
    F: ArrayLike | None = None,
    Q: ArrayLike | None = None,
    store: str = "full",
    readout: ArrayLike | None = None,
) -> SmoothResult:
    """Rauch-Tung-Striebel smoother over a filtered batch.

    The same recursion as filterpy's ``KalmanFilter.rts_smoother`` (which
    ignores ``alpha``), so the same results.

    Singular predicted covariances are handled: the gain ``K = P F' Pp^-1``
    is computed through the Cholesky factor of ``Pp = F P F' + Q``, and
    where ``Pp`` is singular (a pivot below 1e-12 of its diagonal entry: an
    ARIMA companion's fixed mean or integrated states, a rank-deficient
    ``Q``) through a generalised inverse instead: ``S C^+ S``, with ``S`` the
    inverse standard deviations of the states with a positive predicted
    variance and ``C^+`` the eigen pseudo-inverse of their correlation matrix
    (cut-off 1e-12 of its largest eigenvalue). The smoothed means and
    covariances do not depend on which generalised inverse is used (the
    smoother only acts on ``range(Pp)``), so this is the exact smoother, not
    a regularised one; states with zero predicted variance get no gain.
    ``n_singular`` of the result counts those steps. A ``Pp`` that is not
    finite or is indefinite (an eigenvalue below -1e-8 of the largest after
    scaling) is an error.

    Parameters
    ----------
    filtered : FilterResult or tuple (Xs, Ps)
        A :func:`batch_filter` result with ``store="full"``, or filterpy's
        ``(means, covariances)`` (``Xs`` of shape ``(n_steps, n)`` or
        ``(n_steps, n, 1)``, ``Ps`` of shape ``(n_steps, n, n)``).
    kf : filterpy.kalman.KalmanFilter, optional
        Supplies F and Q when ``filtered`` is a tuple.
    F, Q : array_like, shape (n, n) or (p, n, n), optional
        Override the model's (step ``k`` uses ``F[k % p]``).
    store : {"full", "states", "readout"}
        ``"full"``: smoothed means, covariances, gains and predicted
        covariances; ``"states"``: the means only; ``"readout"``: the readout
        only (the smoothed covariance is then carried, not stored).
    readout : array_like, shape (n,) or (n_readout, n), optional

    Returns
    -------
    SmoothResult

    Raises
    ------
    InputError
        A result without covariances, inconsistent shapes, no F/Q.
    ModelError
        A predicted covariance that is not finite or is indefinite.
    """
    if store not in _STORES:
        raise InputError(f"store must be one of {_STORES}, got {store!r}")
    if isinstance(filtered, FilterResult):
        if filtered.P is None or filtered.x is None:
            raise InputError(
                "rts_smoother needs the filtered covariances: run batch_filter with store='full'"
            )
        if filtered.update_first:
            raise InputError(
                "rts_smoother needs a predict-then-update filter "
                "(batch_filter with update_first=False)"
            )
        Xs, Ps = filtered.x, filtered.P
        F = filtered.model.F if F is None else F
        Q = filtered.model.Q if Q is None else Q
    else:
        try:
            Xs, Ps = filtered
        except (TypeError, ValueError):
            raise InputError("filtered must be a FilterResult or a tuple (Xs, Ps)") from None
        if kf is not None:
            F = kf.F if F is None else F
            Q = kf.Q if Q is None else Q
        if F is None or Q is None:
            raise InputError("give F and Q (or kf) with a (Xs, Ps) tuple")
    Xs = _as_float(Xs, "Xs")
    if Xs.ndim == 3 and Xs.shape[2] == 1:
        Xs = Xs[:, :, 0]
    Ps = _as_float(Ps, "Ps")
    if Xs.ndim != 2 or Ps.shape != (Xs.shape[0], Xs.shape[1], Xs.shape[1]):
        raise InputError(
            f"Xs must be (n_steps, n) and Ps (n_steps, n, n), got {Xs.shape} and {Ps.shape}"
        )
    n = Xs.shape[1]
    F = _as_float(F, "F")
    F = F[None] if F.ndim == 2 else F
    Q = _as_float(Q, "Q")
    Q = np.broadcast_to(Q, F.shape).copy() if Q.ndim == 2 else Q
    if F.ndim != 3 or F.shape[1:] != (n, n) or Q.shape != F.shape:
        raise InputError(f"F and Q must be ({n}, {n}) or (p, {n}, {n}), got {F.shape}, {Q.shape}")
    Rr, has_ro, ro_vector = _readout_rows(readout, n)
    return _run_smoother(
        np.ascontiguousarray(Xs),
        np.ascontiguousarray(Ps),
        np.ascontiguousarray(F),
        np.ascontiguousarray(Q),
        store,
        Rr,
        has_ro,
        ro_vector,
    )


def batch_smoother(
    zs: ArrayLike | Sequence[Any],
    kf: Any = None,
    *,
    F: ArrayLike | None = None,
    H: ArrayLike | None = None,
    Q: ArrayLike | None = None,
    R: ArrayLike | None = None,
    x0: ArrayLike | None = None,
    P0: ArrayLike | None = None,
    B: ArrayLike | None = None,
    us: ArrayLike | None = None,
    alpha: float | None = None,
    store: str = "readout",
    readout: ArrayLike | None = None,
    segment: int | None = None,
    steady_state: bool = True,
    steady_tol: float = 1e-15,
) -> SmoothResult:
    """Filter and RTS-smooth a long batch in O(sqrt(n_steps)) memory.

    :func:`rts_smoother` needs every filtered covariance (``n_steps n^2``
    floats: 3.3 GB for an hour of 400 Hz data with 17 states). This runs
    the filter forward keeping only a checkpoint ``(x, P)`` every
    ``segment`` steps, then goes backwards segment by segment: re-filters the
    segment from its checkpoint with the covariances kept, and smooths it
    from the smoothed state of the segment after it. Twice the filter's
    work; the same answer as ``rts_smoother(batch_filter(...))`` (to the
    steady-state tolerance: within a segment the steady state is detected
    afresh, which changes the covariances by a few ulps).

    Parameters
    ----------
    zs, kf, F, H, Q, R, x0, P0, B, us, alpha, readout, steady_state, steady_tol
        As for :func:`batch_filter` (predict then update; ``alpha`` is used
        by the filter, and as in filterpy not by the smoother).
    store : {"states", "readout"}
        ``"states"``: smoothed means ``(n_steps, n)``; ``"readout"``: only
        the smoothed readout mean and variance.
    segment : int, optional
        Steps per segment; default ``ceil(sqrt(n_steps))`` (at least 64).

    Returns
    -------
    SmoothResult
        ``P``, ``K`` and ``P_pred`` are None; ``readout_mean`` /
        ``readout_var`` when ``readout`` is given.

    Raises
    ------
    InputError, ModelError
        As for :func:`batch_filter` and :func:`rts_smoother`.
    """
    if store not in ("states", "readout"):
        raise InputError(
            f"batch_smoother keeps 'states' or 'readout', got {store!r} "
            f"(for covariances use rts_smoother(batch_filter(..., store='full')))"
        )
    model = _model_from(kf, F, H, Q, R, x0, P0, B, alpha)
    m, n = model.H.shape
    Z = _measurements(zs, m)
    n_steps = Z.shape[0]
    U, has_u = _inputs(us, model, n_steps)
    Rr, has_ro, ro_vector = _readout_rows(readout, n)
    if segment is None:
        segment = max(64, math.ceil(math.sqrt(max(n_steps, 1))))
    segment = int(segment)
    if segment < 1:
        raise InputError(f"segment must be >= 1, got {segment}")
    if store == "readout" and not has_ro:
        raise InputError("store='readout' needs a readout row")
    starts = list(range(0, n_steps, segment))
    # forward: checkpoints = the filtered (x, P) before each segment
    checkpoints = []
    x, P = model.x0, model.P0
    for a in starts:
        checkpoints.append((x, P))
        b = min(a + segment, n_steps)
        seg_model = LinearModel(model.F, model.Q, model.H, model.R, x, P, model.B, model.alpha_sq)
        res = _run_filter(
            seg_model,
            Z[a:b],
            U[a:b] if has_u else U,
            has_u,
            Rr,
            False,
            False,
            False,
            False,
            False,
            steady_state,
            float(steady_tol),
            i_offset=a,
        )
        x, P = res.x_last, res.P_last
    rowptr, cols, vals = _sparse_F(model.F)
    keep_x = store == "states"
    xs = np.empty((n_steps if keep_x else 0, n))
    nr = Rr.shape[0]
    ro_m = np.empty((n_steps if has_ro else 0, nr))
    ro_v = np.empty_like(ro_m)
    x_next, P_next = np.empty(n), np.empty((n, n))
    n_singular = np.zeros(1, dtype=np.int64)
    # one set of segment buffers, reused (fresh arrays per segment cost page faults)
    seg = min(segment, max(n_steps, 1))
    fx, fxp = np.empty((seg, n)), np.empty((seg, n))
    fP, fPp = np.empty((seg, n, n)), np.empty((seg, n, n))
    x_last, P_last = np.empty(n), np.empty((n, n))
    B = np.ascontiguousarray(model.B) if model.B is not None else np.zeros((n, 0))
    none2 = np.empty((0, max(nr, 1)))
    empty3 = np.empty((0, n, n))
    for j in range(len(starts) - 1, -1, -1):
        a = starts[j]
        b = min(a + segment, n_steps)
        L = b - a
        xc, Pc = checkpoints[j]
        kn.before_kernel_call()
        status, _, _ = kn.filter_kernel(
            rowptr,
            cols,
            vals,
            model.Q,
            model.H,
            model.R,
            np.ascontiguousarray(xc),
            np.ascontiguousarray(Pc),
            B,
            U[a:b] if has_u else U,
            has_u,
            Z[a:b],
            model.alpha_sq,
            False,
            bool(steady_state),
            float(steady_tol),
            Rr,
            True,
            True,
            fx[:L],
            fP[:L],
            fxp[:L],
            fPp[:L],
            none2,
            none2,
            x_last,
            P_last,
            a,
        )
        if status >= 0:
            raise ModelError(
                f"the innovation covariance S is not positive definite at step {status + a}"
            )
        kn.before_kernel_call()
        status = kn.smoother_kernel(
            rowptr,
            cols,
            vals,
            model.F,
            model.Q,
            fx[:L],
            fP[:L],
            Rr,
            keep_x,
            False,
            xs[a:b] if keep_x else xs,
            empty3,
            empty3,
            empty3,
            ro_m[a:b] if has_ro else ro_m,
            ro_v[a:b] if has_ro else ro_v,
            a,
            j < len(starts) - 1,
            x_next,
            P_next,
            n_singular,
        )
        if status >= 0:
            raise ModelError(
                f"the predicted covariance F P F' + Q is not finite or is "
                f"indefinite at step {status + a}"
            )
    if has_ro and ro_vector:
        ro_m, ro_v = ro_m[:, 0], ro_v[:, 0]
    return SmoothResult(
        x=xs if keep_x else None,
        P=None,
        K=None,
        P_pred=None,
        readout_mean=ro_m if has_ro else None,
        readout_var=ro_v if has_ro else None,
        n_singular=int(n_singular[0]),
    )


def smoother_fits(steps: int, n: int) -> bool:
    """True when RTS-smoothing ``steps`` steps of an ``n``-state model keeps its stored
    covariances (``3 * steps * n^2`` floats) under :data:`SMOOTHER_MEMORY_LIMIT` bytes.

    The per-step smoother's budget: :func:`filter_readout` only uses it for periodic models
    (a time-invariant one is smoothed over its events, :func:`event_smoother_fits`)."""
    return 3 * 8 * int(steps) * int(n) * int(n) <= SMOOTHER_MEMORY_LIMIT


def event_smoother_fits(n_events: int, n: int, m: int = 1) -> bool:
    """True when the event smoother's stored filtered states and gains (``n_events (n^2 + n
    + m (n + 2))`` floats, one per step with a measurement, ``m`` measurement rows) stay
    under :data:`SMOOTHER_MEMORY_LIMIT` bytes."""
    n, m = int(n), int(m)
    return 8 * int(n_events) * (n * n + n + m * (n + 2)) <= SMOOTHER_MEMORY_LIMIT


def _runs_on_events(model: LinearModel) -> bool:
    """The event filter applies: one F and Q (time-invariant), a diagonal R, no fading."""
    R = model.R
    return (
        model.period == 1
        and model.alpha_sq == 1.0
        and np.array_equal(R, np.diag(np.diag(R)))
        and model.n_states > 0
    )


def filter_readout(
    zs: ArrayLike, model: LinearModel, readout: ArrayLike, *, smooth: bool = False
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Filtered (or smoothed) ``readout @ x`` and its variance at every step, nothing else.

    A time-invariant model (one ``F`` and ``Q``, a diagonal ``R``) runs on its events only
    (:mod:`._events`): the steps with a measurement, joined by exact multi-step predicts,
    with the readout of the steps in between interpolated exactly; the same numbers as
    :func:`batch_filter` on every step (to rounding, tested to 1e-9 relative), and for the
    smoother those of a fixed-interval smoother that inverts no covariance (the modified
    Bryson-Frazier form), which :func:`rts_smoother` equals where its gains are
    well-conditioned. The smoother keeps the filtered state of each event and its
    updates' gains (``n^2 + n + m (n + 2)`` floats), so it runs unless that exceeds
    :data:`SMOOTHER_MEMORY_LIMIT` (:func:`event_smoother_fits`), which a 400 Hz log only
    reaches with hundreds of thousands of measured steps of a large model.

    Where ``F``'s multi-step powers lose digits (strongly non-normal:
    :func:`._events.power_table_error` above :data:`._events.POWER_RTOL`), every step is an
    event: one-step predicts, the per-step recursion's filter, with the same smoother.

    A periodic model (a :class:`~driftkf.statespace.HoldSchedule`'s ``F`` with a period
    axis) or a correlated ``R`` runs the full per-step recursion (:func:`batch_filter`
    with ``store="readout"``, and for the smoother ``store="full"`` and
    :func:`rts_smoother`, when :func:`smoother_fits`).

    Parameters
    ----------
    zs : array_like, shape (n_steps,) or (n_steps, m)
        Measurements, NaN where missing (per component).
    model : LinearModel
        E.g. the first value of :func:`driftkf.augment.augment_matrices`.
    readout : array_like, shape (n,)
        E.g. :meth:`driftkf.augment.AugmentIndex.readout`.
    smooth : bool
        RTS-smooth (every measurement, past and future, informs each step).

    Returns
    -------
    mean, var : ndarray, shape (n_steps,)
    smoothed : bool
        True when the smoother ran.

    Raises
    ------
    InputError
        Inconsistent shapes, infinite measurements.
    ModelError
        An innovation variance that is not positive, a smoothed covariance that is not
        finite (the per-step smoother: a predicted covariance that is indefinite).
    """
    zs = np.asarray(zs, dtype=np.float64)
    if zs.ndim == 1:
        zs = zs[:, None]
    if not _runs_on_events(model):
        return _per_step_readout(zs, model, readout, smooth=smooth)
    Z = _measurements(zs, model.H.shape[0])
    n = model.n_states
    readout = _as_float(readout, "readout").reshape(-1)
    if readout.shape != (n,):
        raise InputError(f"readout must be ({n},), got shape {readout.shape}")
    F1, Q1 = np.ascontiguousarray(model.F[0]), np.ascontiguousarray(model.Q[0])
    plan = event_plan(F1, Q1, event_steps(Z, MAX_GAP))
    smooth = bool(smooth) and event_smoother_fits(plan.events.size, n, Z.shape[1])
    mean, var, failed = event_readout(
        F1, Q1, model.H, np.diag(model.R), model.x0, model.P0, Z, readout, smooth, plan
    )
    if failed is not None:
        what, step = failed
        if what == "filter":
            raise ModelError(
                f"the innovation covariance S is not positive definite at step {step}: "
                f"check R and P0"
            )
        raise ModelError(f"the smoothed covariance is not finite at step {step}")
    return mean, var, smooth


def _per_step_readout(
    zs: ArrayLike, model: LinearModel, readout: ArrayLike, *, smooth: bool = False
) -> tuple[np.ndarray, np.ndarray, bool]:
    """:func:`filter_readout` by the full per-step recursion (every step predicted and
    updated, :func:`batch_filter` then :func:`rts_smoother`): periodic models, and the
    reference the event path is tested against."""
    zs = np.asarray(zs, dtype=np.float64)
    if zs.ndim == 1:
        zs = zs[:, None]
    steps = zs.shape[0]
    smooth = bool(smooth) and smoother_fits(steps, model.n_states)
    readout = np.asarray(readout, dtype=np.float64)
    res = batch_filter(
        zs,
        F=model.F,
        H=model.H,
        Q=model.Q,
        R=model.R,
        x0=model.x0,
        P0=model.P0,
        B=model.B,
        store="full" if smooth else "readout",
        readout=readout,
    )
    if smooth:
        filtered = res
        res = rts_smoother(filtered, store="readout", readout=readout)
        del filtered
    return (
        np.asarray(res.readout_mean, dtype=np.float64).reshape(steps),
        np.asarray(res.readout_var, dtype=np.float64).reshape(steps),
        smooth,
    )


def end_state(
    ss: Any, y: ArrayLike, x: ArrayLike | None = None, P: ArrayLike | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Filtered state and covariance of a drift model after the last sample of ``y``.

    Runs the Kalman filter of ``ss`` (a :class:`~driftkf.StateSpace`: drift ``H x``
    plus white ``R``) over ``y``, starting from ``x`` / ``P`` (default ``ss.x0`` /
    ``ss.P0``) as the prior of the state at the first sample: the first sample updates
    that prior itself (nothing is predicted before it), the rest is :func:`batch_filter`'s
    predict-then-update recursion.

    Returns
    -------
    x : ndarray, shape (n,)
    P : ndarray, shape (n, n)
    """
    y = np.ascontiguousarray(y, dtype=np.float64)
    x = np.array(ss.x0 if x is None else x, dtype=np.float64)
    P = np.array(ss.P0 if P is None else P, dtype=np.float64)
    if ss.n_states == 0 or y.size == 0:
        return x, P
    x, P = _scalar_update(ss, x, P, y[0])
    if y.size == 1:
        return x, P
    # the forward pass of the event filter (every sample is an event): the same filter as
    # batch_filter without its steady-state freeze, and the kernel the correction runs
    # (batch_filter's kernel is then not compiled on the correction's path)
    x, P, failed = event_end_state(
        np.asarray(ss.F, dtype=np.float64),
        np.asarray(ss.Q, dtype=np.float64),
        np.asarray(ss.H, dtype=np.float64).reshape(1, -1),
        np.array([float(ss.R)]),
        x,
        P,
        y[1:].reshape(-1, 1),
    )
    if failed is not None:
        raise ModelError(
            f"the innovation covariance S is not positive definite at step {failed + 1}: "
            f"check R and P0"
        )
    return x, P


def _scalar_update(ss, x, P, z):
    """Kalman update of (x, P) with one scalar drift measurement ``z`` (skipped when S = 0)."""
    PH = P @ ss.H
    s = ss.H @ PH + ss.R
    if s <= 1e-300:  # no uncertainty to update (e.g. a zero prior and no white noise)
        return x, P
    K = PH / s
    I_KH = np.eye(x.size) - np.outer(K, ss.H)
    P = I_KH @ P @ I_KH.T + ss.R * np.outer(K, K)  # Joseph form, as the batch filter
    return x + K * (z - ss.H @ x), 0.5 * (P + P.T)


# ---------------------------------------------------------------- drivers


def _run_filter(
    model,
    Z,
    U,
    has_u,
    Rr,
    has_ro,
    ro_vector,
    update_first,
    store_x,
    store_P,
    steady_state,
    steady_tol,
    i_offset=0,
):
    n_steps, m = Z.shape
    n = model.n_states
    rowptr, cols, vals = _sparse_F(model.F)
    B = model.B if model.B is not None else np.zeros((n, 0))
    B = np.ascontiguousarray(B)
    ns = n_steps if store_x else 0
    nP = n_steps if store_P else 0
    xs = np.empty((ns, n))
    xps = np.empty((ns, n))
    Ps = np.empty((nP, n, n))
    Pps = np.empty((nP, n, n))
    nr = Rr.shape[0]
    ro_m = np.empty((n_steps if has_ro else 0, nr))
    ro_v = np.empty_like(ro_m)
    x_last = np.empty(n)
    P_last = np.empty((n, n))
    kn.before_kernel_call()
    status, loglik, n_steady = kn.filter_kernel(
        rowptr,
        cols,
        vals,
        model.Q,
        model.H,
        model.R,
        model.x0,
        model.P0,
        B,
        U,
        has_u,
        Z,
        model.alpha_sq,
        update_first,
        steady_state,
        steady_tol,
        Rr,
        store_x,
        store_P,
        xs,
        Ps,
        xps,
        Pps,
        ro_m,
        ro_v,
        x_last,
        P_last,
        int(i_offset),
    )
    if status >= 0:
        raise ModelError(
            f"the innovation covariance S is not positive definite at step "
            f"{status + i_offset}: "
            f"check R and P0"
        )
    if has_ro and ro_vector:
        ro_m, ro_v = ro_m[:, 0], ro_v[:, 0]
    res = FilterResult(
        x=xs if store_x else None,
        P=Ps if store_P else None,
        x_prior=xps if store_x else None,
        P_prior=Pps if store_P else None,
        loglik=float(loglik),
        readout_mean=ro_m if has_ro else None,
        readout_var=ro_v if has_ro else None,
        x_last=x_last,
        P_last=P_last,
        n_steady=int(n_steady),
        model=model,
        update_first=update_first,
        n_steps=n_steps,
    )
    return res


def _run_smoother(Xs, Ps, F, Q, store, Rr, has_ro, ro_vector):
    n_steps, n = Xs.shape
    full = store == "full"
    keep_x = store in ("full", "states")
    rowptr, cols, vals = _sparse_F(F)
    xs = np.empty((n_steps if keep_x else 0, n))
    Pss = np.empty((n_steps if full else 0, n, n))
    Ks = np.empty_like(Pss)
    Pps = np.empty_like(Pss)
    nr = Rr.shape[0]
    ro_m = np.empty((n_steps if has_ro else 0, nr))
    ro_v = np.empty_like(ro_m)
    n_singular = np.zeros(1, dtype=np.int64)
    kn.before_kernel_call()
    status = kn.smoother_kernel(
        rowptr,
        cols,
        vals,
        F,
        Q,
        Xs,
        Ps,
        Rr,
        keep_x,
        full,
        xs,
        Pss,
        Ks,
        Pps,
        ro_m,
        ro_v,
        0,
        False,
        np.empty(n),
        np.empty((n, n)),
        n_singular,
    )
    if status >= 0:
        raise ModelError(
            f"the predicted covariance F P F' + Q is not finite or is indefinite at step {status}"
        )
    if has_ro and ro_vector:
        ro_m, ro_v = ro_m[:, 0], ro_v[:, 0]
    return SmoothResult(
        x=xs if keep_x else None,
        P=Pss if full else None,
        K=Ks if full else None,
        P_pred=Pps if full else None,
        readout_mean=ro_m if has_ro else None,
        readout_var=ro_v if has_ro else None,
        n_singular=int(n_singular[0]),
    )
