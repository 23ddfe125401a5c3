"""Readout-only Kalman filtering with a scalar measurement (used by log correction).

Uses the project's fast exact batch filter (:mod:`driftkf.kalman`) when it
offers a readout-only run; otherwise a compiled loop here with the same
convention as filterpy's ``batch_filter`` (predict, then update on every
finite measurement; Joseph-form covariance update).
"""

from __future__ import annotations

import numpy as np

__all__ = ["filter_readout"]

try:  # numba is a dependency; keep import errors readable anyway
    import numba
except ImportError:  # pragma: no cover
    numba = None


def filter_readout(F, Q, h, R, x0, P0, zs, readout, *, progress=None, chunk=200_000, phase=0):
    """Filtered ``readout @ x`` and its variance for scalar measurements ``zs``.

    Parameters
    ----------
    F, Q : ndarray, shape (n, n) or (p, n, n)
        Transition and process noise; a stack of ``p`` is periodic: step
        ``i`` (0-based) predicts with ``F[(i + phase) % p]``, as
        :meth:`driftkf.HoldSchedule.periodic` describes a model held between
        its steps.
    h : ndarray, shape (n,)
        Measurement row.
    R : float
        Measurement noise variance.
    x0, P0 : ndarray
        Prior before the first step (filterpy convention: the first
        measurement follows one predict).
    zs : ndarray, shape (m,)
        Measurements, NaN where missing.
    readout : ndarray, shape (n,)
    progress : callable, optional
        Called with the number of steps done after each chunk.
    phase : int
        Index into a periodic ``F``/``Q`` stack of the first step.

    Returns
    -------
    mean, var : ndarray, shape (m,)
    """
    F = np.asarray(F, dtype=np.float64)
    Q = np.asarray(Q, dtype=np.float64)
    if F.ndim == 2:
        F = F[None]
    if Q.ndim == 2:
        Q = np.broadcast_to(Q, F.shape)
    F = np.ascontiguousarray(F)
    Q = np.ascontiguousarray(Q)
    if F.shape != Q.shape or F.shape[1] != F.shape[2]:
        raise ValueError(f"F {F.shape} and Q {Q.shape} must be (n, n) or (p, n, n) alike")
    h = np.ascontiguousarray(h, dtype=np.float64)
    c = np.ascontiguousarray(readout, dtype=np.float64)
    zs = np.ascontiguousarray(zs, dtype=np.float64)
    x = np.ascontiguousarray(x0, dtype=np.float64).copy()
    P = np.ascontiguousarray(P0, dtype=np.float64).copy()
    m = zs.shape[0]
    mean = np.empty(m)
    var = np.empty(m)
    fast = _project_batch_filter()
    if fast is not None:
        res = fast(zs, F=F if F.shape[0] > 1 else F[0], H=h[None, :],
                   Q=Q if Q.shape[0] > 1 else Q[0], R=np.array([[float(R)]]), x0=x, P0=P,
                   store="readout", readout=c)
        if progress is not None:
            progress(m)
        return (np.asarray(res.readout_mean, dtype=np.float64).reshape(m),
                np.asarray(res.readout_var, dtype=np.float64).reshape(m))
    kernel = _get_kernel()
    # Run in chunks so a progress bar can move; x and P are updated in place,
    # so each chunk starts exactly where the previous one ended.
    for start in range(0, m, chunk):
        stop = min(m, start + chunk)
        kernel(F, Q, h, float(R), x, P, zs[start:stop], c, mean[start:stop], var[start:stop],
               (start + phase) % F.shape[0])
        if progress is not None:
            progress(stop - start)
    return mean, var


def _project_batch_filter():
    """:func:`driftkf.kalman.batch_filter` when this driftkf has it (readout-only store)."""
    try:
        from .kalman import batch_filter
    except ImportError:
        return None
    return batch_filter


_compiled = None


def _get_kernel():
    global _compiled
    if _compiled is None:
        _compiled = (numba.njit(cache=True, nogil=True)(_kernel_inplace) if numba is not None
                     else _kernel_inplace)
    return _compiled


def _kernel_inplace(Fs, Qs, h, R, x, P, zs, c, mean_out, var_out, phase):
    """Predict/update over ``zs``; x and P updated in place; readout written out."""
    p = Fs.shape[0]
    n = Fs.shape[1]
    FP = np.empty((n, n))
    K = np.empty(n)
    Ph = np.empty(n)
    xn = np.empty(n)
    for k in range(zs.shape[0]):
        F = Fs[(k + phase) % p]
        Q = Qs[(k + phase) % p]
        for i in range(n):
            s = 0.0
            for m in range(n):
                s += F[i, m] * x[m]
            xn[i] = s
        for i in range(n):
            x[i] = xn[i]
        for i in range(n):
            for j in range(n):
                s = 0.0
                for m in range(n):
                    s += F[i, m] * P[m, j]
                FP[i, j] = s
        for i in range(n):
            for j in range(n):
                s = Q[i, j]
                for m in range(n):
                    s += FP[i, m] * F[j, m]
                P[i, j] = s
        z = zs[k]
        if z == z:
            for i in range(n):
                s = 0.0
                for m in range(n):
                    s += P[i, m] * h[m]
                Ph[i] = s
            S = R
            y = z
            for i in range(n):
                S += h[i] * Ph[i]
                y -= h[i] * x[i]
            for i in range(n):
                K[i] = Ph[i] / S
                x[i] += K[i] * y
            for i in range(n):
                for j in range(n):
                    P[i, j] = P[i, j] - K[i] * Ph[j] - Ph[i] * K[j] + S * K[i] * K[j]
            for i in range(n):
                for j in range(i + 1, n):
                    a = 0.5 * (P[i, j] + P[j, i])
                    P[i, j] = a
                    P[j, i] = a
        m_ = 0.0
        for i in range(n):
            m_ += c[i] * x[i]
        mean_out[k] = m_
        v = 0.0
        for i in range(n):
            s = 0.0
            for j in range(n):
                s += P[i, j] * c[j]
            v += c[i] * s
        var_out[k] = v
