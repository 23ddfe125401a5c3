"""Repair of corrupt timestamps (a zeroed stamp, a stamp set far ahead and back).

Used by the still-segment detector and by the correction's time grid, so both
see the same times. See :func:`repair_timestamps`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["repair_timestamps"]


@njit(cache=True)
def _longest_nondecreasing(t):
    """Mask of one longest non-decreasing subsequence of ``t`` (patience sorting, O(n log n))."""
    n = t.size
    tails = np.empty(n, dtype=np.int64)     # index of the smallest tail of each length
    prev = np.full(n, -1, dtype=np.int64)
    length = 0
    for i in range(n):
        lo, hi = 0, length                  # first tail > t[i] (non-decreasing: ties extend)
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


def repair_timestamps(t, dt=None):
    """Times with the corrupt stamps replaced; and how many were.

    Nothing is done when the times never go backwards. Otherwise the samples
    outside one longest non-decreasing subsequence of the times are corrupt
    (a stamp zeroed or set far ahead breaks the order at least once, a good
    run of thousands of samples does not); each gets the time interpolated by
    sample index between its nearest kept neighbours (extrapolated by ``dt``
    per sample before the first / after the last kept one).

    Parameters
    ----------
    t : ndarray, shape (n,)
        Finite times in logging order (s).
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
        d = np.diff(t)
        d = d[d > 0]
        dt = float(np.median(d)) if d.size else 1.0
    keep = _longest_nondecreasing(t)
    idx = np.arange(t.size, dtype=np.float64)
    good = np.flatnonzero(keep)
    fixed = t.copy()
    bad = ~keep
    fixed[bad] = np.interp(idx[bad], idx[good], t[good])
    before = bad & (idx < good[0])
    after = bad & (idx > good[-1])
    fixed[before] = t[good[0]] - (good[0] - idx[before]) * dt
    fixed[after] = t[good[-1]] + (idx[after] - good[-1]) * dt
    return fixed, int(bad.sum())
