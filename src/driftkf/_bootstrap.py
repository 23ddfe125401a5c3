"""Moving-block bootstrap over a sequence of (correlated) per-origin scores.

One resampling of block starts is drawn and applied to every method at once,
so that ratios between methods are *paired*: each bootstrap replicate compares
all methods on the same resampled origins.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["block_bootstrap_indices", "default_block_length", "percentile_interval"]


def default_block_length(n, correlation_span=1):
    """Block length for ``n`` scores whose neighbours are correlated over ``correlation_span``.

    ``max(correlation_span, round(n ** (1/3)))``, at most ``n``: the n^(1/3)
    rate of Kuensch (1989) / Hall, Horowitz and Jing (1995) for variance-type
    statistics, and never shorter than the span over which neighbouring scores
    share data (overlapping forecast windows).
    """
    return int(min(n, max(int(correlation_span), int(round(n ** (1.0 / 3.0))), 1)))


def block_bootstrap_indices(n, block_length, n_boot, rng):
    """Indices ``(n_boot, n)`` of moving-block bootstrap resamples of ``range(n)``.

    Each resample concatenates ``ceil(n / block_length)`` blocks of consecutive
    indices with uniformly drawn starts in ``0 .. n - block_length`` and is cut
    to ``n`` (Kuensch 1989).
    """
    b = int(block_length)
    n_blocks = int(math.ceil(n / b))
    starts = rng.integers(0, n - b + 1, size=(int(n_boot), n_blocks))
    idx = (starts[:, :, None] + np.arange(b)[None, None, :]).reshape(int(n_boot), -1)
    return idx[:, :n]


def percentile_interval(samples, level=0.95):
    """(low, high) percentile interval of bootstrap ``samples`` along the first axis."""
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(samples, [a, 1.0 - a], axis=0)
    return lo, hi
