"""Fast exact Kalman filtering and RTS smoothing for time-invariant (or periodic) models.

The same results as filterpy's ``KalmanFilter.batch_filter`` / ``rts_smoother`` on the same
filter, compiled with numba (:mod:`._kernels`); the numerics and what makes them fast are
described in :mod:`._filter`.
"""

from ._filter import (
    FilterResult,
    LinearModel,
    SmoothResult,
    batch_filter,
    batch_smoother,
    rts_smoother,
)

__all__ = [
    "batch_filter",
    "rts_smoother",
    "batch_smoother",
    "FilterResult",
    "SmoothResult",
    "LinearModel",
]
