"""Offline correction of recorded gyro channels: fit on still segments, filter, write outputs.

- :mod:`._pipeline` -- :func:`correct_log`: choose the mode (still segments or attitude
  reference), run the augmented Kalman filter over every gyro channel, compute the metrics;
- :mod:`._log_input`, :mod:`._timegrid` -- what a log gives the correction, on a uniform step;
- :mod:`._drift_filter`, :mod:`._attitude_ref` -- the two filter set-ups (built by
  :func:`driftkf.augment.augment_matrices`, run by :func:`driftkf.kalman.filter_readout`);
- :mod:`._thermal_term` -- the thermal term ``c(T)`` of the drift (``temperature=``);
- :mod:`._log_rewrite` -- the corrected gyro rounded as the log's copy stores it
  (the formats themselves: :mod:`driftkf.logio._corrected`);
- :mod:`._log_fit` -- :func:`fit_log`: one drift model per gyro channel from still segments;
- :mod:`._inflight` -- :func:`fit_inflight`: the drift model identified in flight (likelihood of
  the attitude-mode filter), and where the models of a correction come from (``--source``);
- :mod:`._validation` -- :func:`validate_log`: the out-of-sample aiding-outage test;
- :mod:`._metrics` -- residual bias, Allan deviation, inter-IMU and autopilot-bias agreement;
- :mod:`._outputs`, :mod:`._plots` -- ``corrected.csv``/``.parquet``, the corrected copy of
  the log, ``summary.json`` and the plots (:mod:`._csv`: the previous CSV formatter, kept as
  the tests' reference).

Many logs at once: :func:`driftkf.run_fleet` (:mod:`driftkf.fleet`, which uses this
package; this package does not use it). ``driftkf.correction.correct_logs`` still works,
with a ``DeprecationWarning``.
"""

import importlib as _importlib
import warnings as _warnings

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


def __getattr__(name: str):
    """``correct_logs``: deprecated here, it is :func:`driftkf.fleet.correct_logs`.

    Looked up when asked for (:func:`importlib.import_module`), not imported with this
    package: :mod:`driftkf.fleet` imports this package, so importing it here would be an
    import circle.
    """
    if name == "correct_logs":
        _warnings.warn(
            "driftkf.correction.correct_logs is deprecated: use "
            "driftkf.run_fleet(paths, outdir, ...).outcomes (the same job)",
            DeprecationWarning,
            stacklevel=2,
        )
        return _importlib.import_module("driftkf.fleet").correct_logs
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
