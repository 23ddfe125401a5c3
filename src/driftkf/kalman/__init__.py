"""Fast exact Kalman filtering and RTS smoothing for time-invariant (or periodic) models.

The same results as filterpy's ``KalmanFilter.batch_filter`` / ``rts_smoother`` on the same
filter, compiled with numba (:mod:`._kernels`); the numerics and what makes them fast are
described in :mod:`._filter`. :class:`LinearModel` is the matrices a filter runs with (what
:func:`driftkf.augment.augment_matrices` builds from a host and drift models);
:func:`filter_readout` runs one and keeps only the drift readout (log correction);
:func:`end_state` filters a drift model to the end of a series (the noise models' state).
"""

from ._filter import (
    SMOOTHER_MEMORY_LIMIT,
    FilterResult,
    LinearModel,
    SmoothResult,
    batch_filter,
    batch_smoother,
    end_state,
    filter_readout,
    rts_smoother,
    smoother_fits,
)

__all__ = [
    "batch_filter",
    "rts_smoother",
    "batch_smoother",
    "filter_readout",
    "smoother_fits",
    "end_state",
    "FilterResult",
    "SmoothResult",
    "LinearModel",
    "SMOOTHER_MEMORY_LIMIT",
]
