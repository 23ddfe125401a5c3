"""Offline correction of recorded gyro channels: fit on still segments, filter, write outputs.

- :mod:`._pipeline` -- :func:`correct_log`: choose the mode (still segments or attitude
  reference), run the augmented Kalman filter over every gyro channel, compute the metrics;
- :mod:`._log_input`, :mod:`._timegrid` -- what a log gives the correction, on a uniform step;
- :mod:`._drift_filter`, :mod:`._attitude_ref` -- the two filter set-ups (built by
  :func:`driftkf.augment.augment_matrices`, run by :func:`driftkf.kalman.filter_readout`);
- :mod:`._log_fit` -- :func:`fit_log`: one drift model per gyro channel from still segments;
- :mod:`._inflight` -- :func:`fit_inflight`: the drift model identified in flight (likelihood of
  the attitude-mode filter), and where the models of a correction come from (``--source``);
- :mod:`._validation` -- :func:`validate_log`: the out-of-sample aiding-outage test;
- :mod:`._metrics` -- residual bias, Allan deviation, inter-IMU and autopilot-bias agreement;
- :mod:`._outputs`, :mod:`._csv`, :mod:`._log_rewrite`, :mod:`._tlog_rewrite`, :mod:`._plots` --
  ``corrected.csv``, the corrected copy of the log, ``summary.json`` and the plots.

Many logs at once: :func:`correct_logs` (:mod:`driftkf.fleet`).
"""

from ..fleet import correct_logs
from ..models._modelset import ModelSet, load_models
from ._inflight import SOURCES, InflightFit, fit_inflight
from ._log_fit import FIT_METHODS, fit_log
from ._outputs import write_correction
from ._pipeline import (
    MODES,
    REFERENCES,
    ChannelCorrection,
    CorrectionResult,
    compute_metrics,
    correct_log,
)
from ._validation import VALIDATION_METHODS, ValidationResult, validate_log

__all__ = [
    "correct_log",
    "CorrectionResult",
    "ChannelCorrection",
    "compute_metrics",
    "write_correction",
    "correct_logs",
    "fit_log",
    "FIT_METHODS",
    "ModelSet",
    "load_models",
    "MODES",
    "REFERENCES",
    "SOURCES",
    "fit_inflight",
    "InflightFit",
    "validate_log",
    "ValidationResult",
    "VALIDATION_METHODS",
]
