"""Moving-block bootstrap over a sequence of (correlated) per-origin scores.

One resampling of block starts is drawn and applied to every method at once,
so that ratios between methods are *paired*: each bootstrap replicate compares
all methods on the same resampled origins.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "block_bootstrap_indices",
    "block_starts",
    "indices_from_starts",
    "default_block_length",
    "percentile_interval",
]


def default_block_length(n, correlation_span=1):
    """Block length for ``n`` scores whose neighbours are correlated over ``correlation_span``.

    ``max(correlation_span, round(n ** (1/3)))``, at most ``n``: the n^(1/3)
    rate of Kuensch (1989) / Hall, Horowitz and Jing (1995) for variance-type
    statistics, and never shorter than the span over which neighbouring scores
    share data (overlapping forecast windows).
    """
    return int(min(n, max(int(correlation_span), int(round(n ** (1.0 / 3.0))), 1)))


def block_starts(n, block_length, n_boot, rng):
    """Block starts ``(n_boot, ceil(n / block_length))`` of moving-block bootstrap resamples,
    uniform in ``0 .. n - block_length`` (Kuensch 1989)."""
    b = int(block_length)
    return rng.integers(0, n - b + 1, size=(int(n_boot), int(math.ceil(n / b))))


def indices_from_starts(starts, block_length, n):
    """Resample indices ``(len(starts), n)``: the blocks at ``starts`` joined, cut to ``n``."""
    b = int(block_length)
    idx = (starts[:, :, None] + np.arange(b)[None, None, :]).reshape(starts.shape[0], -1)
    return idx[:, :n]


def block_bootstrap_indices(n, block_length, n_boot, rng):
    """Indices ``(n_boot, n)`` of moving-block bootstrap resamples of ``range(n)``: each
    concatenates ``ceil(n / block_length)`` blocks of consecutive indices with uniformly drawn
    starts and is cut to ``n`` (Kuensch 1989)."""
    return indices_from_starts(block_starts(n, block_length, n_boot, rng), block_length, n)


def percentile_interval(samples, level=0.95):
    """(low, high) percentile interval of bootstrap ``samples`` along the first axis."""
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(samples, [a, 1.0 - a], axis=0)
    return lo, hi
