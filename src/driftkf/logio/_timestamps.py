"""Repair of corrupt timestamps (a zeroed stamp, a stamp set far ahead and back).

Used by the still-segment detector and by the correction's time grid, so both
see the same times. See :func:`repair_timestamps`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["repair_timestamps", "median_step"]


def median_step(t: npt.ArrayLike) -> float:
    """Nominal sample step (s) of times ``t``: the median of their positive differences, so
    jitter, repeated and backward timestamps do not move it; nan when no difference is
    positive. The one definition of a log's step (readers, still segments, time grid).

    Plain numpy: no caller is compiled, and numba's ``np.diff`` and ``np.median`` cost
    about 6 s of compilation on the first run for a millisecond of work.
    """
    d = np.diff(np.asarray(t, dtype=np.float64))
    d = d[d > 0]
    return float(np.median(d)) if d.size else float("nan")


def _longest_nondecreasing(t):
    """Mask of one longest non-decreasing subsequence of ``t`` (patience sorting, O(n log n))."""
    n = t.size
    tails = np.empty(n, dtype=np.int64)  # index of the smallest tail of each length
    prev = np.full(n, -1, dtype=np.int64)
    length = 0
    for i in range(n):
        lo, hi = 0, length  # first tail > t[i] (non-decreasing: ties extend)
        while lo < hi:
            mid = (lo + hi) // 2
            if t[tails[mid]] <= t[i]:
                lo = mid + 1
            else:
                hi = mid
        if lo > 0:
            prev[i] = tails[lo - 1]
        tails[lo] = i
        if lo == length:
            length += 1
    keep = np.zeros(n, dtype=np.bool_)
    k = tails[length - 1]
    while k >= 0:
        keep[k] = True
        k = prev[k]
    return keep


#: Longest run of consecutive out-of-order samples that is repaired as corrupt
#: stamps. A longer run is a clock reset (a reboot, two logs in one file: the
#: times start again from near zero and then run regularly): kept as it was,
#: and repaired within itself.
MAX_REPAIR_RUN = 32


def repair_timestamps(t, dt=None):
    """Times with the corrupt stamps replaced; and how many were.

    Nothing is done when the times never go backwards. Otherwise the samples
    outside one longest non-decreasing subsequence of the times are out of
    order. A run of at most :data:`MAX_REPAIR_RUN` consecutive such samples is
    corrupt (a stamp zeroed or set far ahead breaks the order, a good run of
    thousands of samples does not): each gets the time interpolated by sample
    index between its nearest neighbours that are kept (extrapolated by
    ``dt`` per sample before the first / after the last one). A longer run is
    a clock reset: kept as logged (the time grid then continues in logging
    order), after the same repair within it.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Times in logging order (s); returned unchanged when any is not finite.
    dt : float, optional
        Nominal step (s) used to extrapolate at the ends; default the median
        positive interval.

    Returns
    -------
    times : ndarray, shape (n,)
    repaired : int
        Number of samples whose time was replaced.
    """
    t = np.asarray(t, dtype=np.float64)
    if t.size < 2 or not np.all(np.isfinite(t)) or not np.any(np.diff(t) < 0):
        return t, 0
    if dt is None:
        dt = median_step(t)
        dt = 1.0 if np.isnan(dt) else dt
    keep = _longest_nondecreasing(t)
    fixed = t.copy()
    bad = ~keep
    n_repaired = 0
    # runs of consecutive out-of-order samples: [starts, ends)
    edge = np.diff(np.concatenate([[0], bad.astype(np.int8), [0]]))
    for a, b in zip(np.flatnonzero(edge == 1), np.flatnonzero(edge == -1), strict=True):
        if b - a > MAX_REPAIR_RUN:  # a clock reset: its own times, repaired inside
            fixed[a:b], n = repair_timestamps(t[a:b], dt)
            n_repaired += n
            bad[a:b] = False
    if not bad.any():
        return fixed, n_repaired
    idx = np.arange(t.size, dtype=np.float64)
    good = np.flatnonzero(~bad)
    fixed[bad] = np.interp(idx[bad], idx[good], fixed[good])
    before = bad & (idx < good[0])
    after = bad & (idx > good[-1])
    fixed[before] = fixed[good[0]] - (good[0] - idx[before]) * dt
    fixed[after] = fixed[good[-1]] + (idx[after] - good[-1]) * dt
    return fixed, n_repaired + int(bad.sum())
