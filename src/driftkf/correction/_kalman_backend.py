"""Readout-only Kalman filtering/smoothing for log correction, on the project's fast exact filter.

A thin adapter over :func:`driftkf.kalman.batch_filter` and
:func:`driftkf.kalman.rts_smoother`:

- filter (causal): ``store="readout"``, only the drift ``readout @ x`` and
  its variance per step are kept, never the state history;
- smoother (offline, default of log correction): the RTS smoother needs the
  filtered covariances of every step, ``3 * steps * n^2`` floats; above
  :data:`SMOOTHER_MEMORY_LIMIT` bytes it is not run and the caller falls back
  to the filter (and says so).
"""

from __future__ import annotations

import numpy as np

__all__ = ["filter_readout", "smoother_fits"]

#: Largest memory (bytes) the smoother's stored covariances may take.
SMOOTHER_MEMORY_LIMIT = 768 * 2**20


def smoother_fits(steps, n):
    """True when smoothing ``steps`` steps of an ``n``-state model stays under the limit."""
    return 3 * 8 * int(steps) * int(n) * int(n) <= SMOOTHER_MEMORY_LIMIT


def filter_readout(F, Q, H, R, x0, P0, zs, readout, *, smooth=False):
    """Filtered (or smoothed) ``readout @ x`` and its variance.

    Parameters
    ----------
    F, Q : ndarray, shape (n, n) or (p, n, n)
        A stack of ``p`` is periodic (step ``i`` uses index ``i % p``).
    H : ndarray, shape (n,) or (m, n)
        Measurement row(s).
    R : float or ndarray, shape (m, m)
    x0, P0 : ndarray
        Prior before the first step (filterpy convention: the first
        measurement follows one predict).
    zs : ndarray, shape (steps,) or (steps, m)
        Measurements, NaN where missing (per component).
    readout : ndarray, shape (n,)
    smooth : bool
        RTS-smooth the filtered states (uses every measurement, past and
        future); check :func:`smoother_fits` first.

    Returns
    -------
    mean, var : ndarray, shape (steps,)
    """
    from ..kalman import batch_filter, rts_smoother

    H = np.atleast_2d(np.asarray(H, dtype=np.float64))
    m = H.shape[0]
    R = np.asarray(R, dtype=np.float64).reshape(m, m) if np.ndim(R) else np.array([[float(R)]])
    zs = np.asarray(zs, dtype=np.float64)
    if zs.ndim == 1:
        zs = zs[:, None]
    readout = np.asarray(readout, dtype=np.float64)
    res = batch_filter(
        zs,
        F=F,
        H=H,
        Q=Q,
        R=R,
        x0=np.asarray(x0, dtype=np.float64),
        P0=np.asarray(P0, dtype=np.float64),
        store="full" if smooth else "readout",
        readout=readout,
    )
    if smooth:
        filtered = res
        res = rts_smoother(filtered, store="readout", readout=readout)
        del filtered
    steps = zs.shape[0]
    return (
        np.asarray(res.readout_mean, dtype=np.float64).reshape(steps),
        np.asarray(res.readout_var, dtype=np.float64).reshape(steps),
    )
