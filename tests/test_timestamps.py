"""median_step: the nominal sample step of a log, against the standard library's median."""

import math
import statistics

import numpy as np
import pytest

from driftkf.logio._timestamps import median_step


def _reference(t):
    """statistics.median of the positive differences of ``t``, nan when there is none."""
    t = [float(v) for v in t]
    d = [b - a for a, b in zip(t[:-1], t[1:], strict=True) if b - a > 0]
    return statistics.median(d) if d else math.nan


CASES = {
    "regular 400 Hz": np.arange(1000) * 0.0025,
    "jitter, odd count": np.cumsum(np.random.default_rng(1).uniform(0.002, 0.003, 1001)),
    "jitter, even count": np.cumsum(np.random.default_rng(2).uniform(0.002, 0.003, 1000)),
    "repeated and backward stamps": np.array([0.0, 0.01, 0.01, 0.02, 0.015, 0.03, 0.05, 0.05]),
    "a NaN stamp": np.array([0.0, 0.01, np.nan, 0.03, 0.04, 0.06]),
    "integer microseconds": np.array([0, 2500, 5000, 7500, 12500], dtype=np.int64),
    "a list": [0.0, 0.1, 0.3, 0.4],
}


@pytest.mark.parametrize("t", CASES.values(), ids=CASES.keys())
def test_median_step_is_the_median_of_the_positive_differences(t):
    got = median_step(t)
    assert isinstance(got, float)
    assert got == _reference(t)  # the same two middle values, averaged the same way


@pytest.mark.parametrize(
    "t",
    [
        np.array([]),
        np.array([5.0]),
        np.array([3.0, 3.0, 3.0]),
        np.array([2.0, 1.0, 0.0]),
        np.array([np.nan, np.nan]),
    ],
    ids=["empty", "one sample", "all equal", "all backward", "all NaN"],
)
def test_median_step_is_nan_without_a_positive_difference(t):
    assert math.isnan(median_step(t))


def test_median_step_leaves_its_input_alone():
    t = np.array([0.0, 0.02, 0.01, 0.03])
    before = t.copy()
    median_step(t)
    np.testing.assert_array_equal(t, before)
