"""driftkf._bootstrap: the one moving-block bootstrap of the package, and who uses it.

``driftkf evaluate`` (per-origin forecast errors), ``driftkf validate`` (per-origin
errors, blocks of about one horizon) and the scenarios (independent Monte-Carlo runs,
blocks of one run) resample with the same helper; their statistics differ (RMS, RMS
difference, ratio of pooled sums), not the resampling.
"""

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from scipy import stats

from driftkf._bootstrap import block_bootstrap_indices
from driftkf.correction._validation import (
    BOOTSTRAP_RESAMPLES,
    BOOTSTRAP_SEED,
    _block_length,
    block_bootstrap_rms,
    paired_difference,
)
from driftkf.scenarios import paired_ratio


@pytest.mark.parametrize(("n", "L"), [(23, 5), (40, 8), (7, 7)])
def test_resamples_are_blocks_of_consecutive_indices_with_uniform_starts(n, L):
    idx = block_bootstrap_indices(n, L, 4000, np.random.default_rng(1))
    assert idx.shape == (4000, n)
    # inside each block (the last one cut to fill n) the indices follow each other
    for j in range(0, n, L):
        block = idx[:, j : j + L]
        assert_array_equal(np.diff(block, axis=1), 1)
    starts = idx[:, ::L].ravel()
    # every start 0 .. n - L is drawn (Kuensch's moving blocks), nothing past it
    assert starts.min() == 0 and starts.max() == n - L
    counts = np.bincount(starts, minlength=n - L + 1)
    if counts.size > 1:
        assert stats.chisquare(counts).pvalue > 1e-4, counts


def test_blocks_of_one_are_the_iid_bootstrap():
    """L = 1 draws every index independently and uniformly (the scenarios' run bootstrap)."""
    n = 12
    idx = block_bootstrap_indices(n, 1, 5000, np.random.default_rng(2))
    counts = np.bincount(idx.ravel(), minlength=n)
    assert counts.size == n and stats.chisquare(counts).pvalue > 1e-4, counts
    # no dependence between neighbours in a resample: the lag-1 correlation is ~0
    r = np.corrcoef(idx[:, :-1].ravel(), idx[:, 1:].ravel())[0, 1]
    assert abs(r) < 0.01, r


def test_validation_intervals_resample_with_the_shared_helper():
    rng = np.random.default_rng(3)
    t = np.arange(50.0) * 5.0
    a = 1.0 + 0.2 * rng.standard_normal(50)
    b = a + 0.1 * rng.standard_normal(50)
    idx = block_bootstrap_indices(
        50, _block_length(t, 30.0), BOOTSTRAP_RESAMPLES, np.random.default_rng(BOOTSTRAP_SEED)
    )
    rms = np.sqrt(np.mean(a[idx] ** 2, axis=1))
    _, lo, hi, _ = block_bootstrap_rms(a, t, 30.0)
    assert (lo, hi) == (np.percentile(rms, 2.5), np.percentile(rms, 97.5))
    diff = rms - np.sqrt(np.mean(b[idx] ** 2, axis=1))
    p = paired_difference(a, b, t, 30.0)
    assert (p["ci_low"], p["ci_high"]) == (np.percentile(diff, 2.5), np.percentile(diff, 97.5))


def test_scenario_ratio_interval_resamples_runs_with_the_shared_helper():
    rng = np.random.default_rng(4)
    runs = 30
    sums_a = [{"att": float(x), "n": 100} for x in rng.uniform(1.0, 2.0, runs)]
    sums_b = [{"att": float(x), "n": 100} for x in rng.uniform(1.5, 2.5, runs)]
    got = paired_ratio(sums_a, sums_b, "att_rmse_deg", n_boot=3000, seed=7)
    a = np.array([s["att"] for s in sums_a])
    b = np.array([s["att"] for s in sums_b])
    idx = block_bootstrap_indices(runs, 1, 3000, np.random.default_rng(7))
    boot = np.sqrt(a[idx].sum(axis=1) / b[idx].sum(axis=1))
    lo, hi = np.quantile(boot, [0.025, 0.975])
    assert (got["ci_low"], got["ci_high"]) == (lo, hi)
    assert got["ci_low"] < got["ratio"] < got["ci_high"]
