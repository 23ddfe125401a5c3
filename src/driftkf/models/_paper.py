"""The numbers the project's source paper publishes for its ARIMA model (private).

Source: Xie, Zhu, Hu, "Data processing of gyro random drift as a non-stationary time
series", Journal of Air Force Engineering University, 2008, eq. (4) (restated in English in
``shared/paper/METHOD.md``): the AR(15) fitted to the first differences of a flexible gyro's
drift, turned into an AR(16) on the drift itself, with its intercept,

    x_t = 0.0029 + 0.2997 x_{t-1} + ... + 0.13863 x_{t-16} + a_t.

The coefficients are as printed (five significant digits): they sum to 1.000004, not to 1,
the rounding of the unit root of ``(1 - B)``. They are written here once, for the tests that
check the levels form against the paper and the benchmarks that filter with the paper's
model (``tests/test_paper_values.py`` checks them against the paper's text).
"""

from __future__ import annotations

import numpy as np

__all__ = ["PAPER_AR16", "PAPER_INTERCEPT"]

#: The intercept of eq. (4) (units of the paper's drift record).
PAPER_INTERCEPT = 0.0029

#: The AR(16) coefficients of eq. (4), lag 1 first; read-only, as it is shared.
PAPER_AR16 = np.array(
    [
        0.2997,
        0.14496,
        0.13799,
        -0.10757,
        -0.042046,
        0.020433,
        -0.023312,
        0.016167,
        0.10329,
        0.077241,
        0.062641,
        0.027448,
        -0.081581,
        0.15623,
        0.069783,
        0.13863,
    ]
)
PAPER_AR16.setflags(write=False)
