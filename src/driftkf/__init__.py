"""driftkf: gyroscope random drift models, their Kalman-filter states, and log correction.

The package is arranged by concern:

- :mod:`driftkf.series` -- input series, units and block averaging;
- :mod:`driftkf.models` -- drift models (the paper's ARIMA and wavelet-AR, noise models);
- :mod:`driftkf.allan` -- Allan and Haar wavelet variance, IEEE 952 noise coefficients;
- :mod:`driftkf.exports` -- noise parameters for Kalibr, ArduPilot EKF3, PX4 EKF2;
- :mod:`driftkf.statespace` -- the (F, Q, H, x0, P0) form every model turns into;
- :mod:`driftkf.augment` -- drift states added to a filterpy filter (:func:`augment`);
- :mod:`driftkf.kalman` -- fast exact batch Kalman filter and RTS smoother;
- :mod:`driftkf.logio` -- MAVLink logs (DataFlash, tlog): gyro channels, still segments;
- :mod:`driftkf.correction` -- fitting models from logs and correcting their gyro channels;
- :mod:`driftkf.fleet` -- many logs: serial, local processes or a Dask cluster, fleet summary;
- :mod:`driftkf.pooling` -- fleet models from the still segments of many logs;
- :mod:`driftkf.cli` -- the ``driftkf`` command.
"""

import warnings

from . import exports, fleet, kalman, logio, pooling, simulation, statespace
from ._errors import (
    DriftKFError,
    InputError,
    LogError,
    ModelError,
    NotFittedError,
    OutputExistsError,
    StepError,
    UnsafeOutputError,
)
from ._version import __version__
from .allan import (
    AllanVariance,
    WaveletVariance,
    allan_variance,
    noise_coefficients,
    plot_allan,
    wavelet_variance,
)
from .attitude import AttitudeEstimator
from .augment import AugmentIndex, augment
from .correction import (
    ChannelCorrection,
    CorrectionResult,
    ModelSet,
    ValidationResult,
    correct_log,
    fit_log,
    validate_log,
    write_correction,
)
from .evaluation import Evaluation, evaluate
from .exports import export_model, noise_densities, parse_export
from .fleet import FleetReport, run_fleet
from .logio import Channel, LogData, detect_still_segments, read_log
from .models import (
    ARIMADrift,
    DriftModel,
    GaussMarkov,
    GMWMResult,
    NoiseSum,
    QuantizationNoise,
    RandomWalk,
    RateRamp,
    ThermalDrift,
    WaveletARDrift,
    WhiteNoise,
    _modelset,
    fit_gmwm,
    load_model,
    model_from_dict,
    select_gmwm,
)
from .pooling import fit_pooled
from .scenarios import ScenarioReport, load_scenario, run_scenario
from .series import Series, block_average, load_series
from .statespace import StateSpace

__all__ = [
    "__version__",
    "DriftKFError",
    "InputError",
    "LogError",
    "ModelError",
    "NotFittedError",
    "OutputExistsError",
    "StepError",
    "UnsafeOutputError",
    "DriftModel",
    "load_model",
    "model_from_dict",
    "ARIMADrift",
    "WaveletARDrift",
    "evaluate",
    "Evaluation",
    "Series",
    "block_average",
    "load_series",
    "StateSpace",
    "augment",
    "AugmentIndex",
    "kalman",
    "read_log",
    "LogData",
    "Channel",
    "detect_still_segments",
    "WhiteNoise",
    "RandomWalk",
    "GaussMarkov",
    "RateRamp",
    "QuantizationNoise",
    "NoiseSum",
    "ThermalDrift",
    "fit_gmwm",
    "select_gmwm",
    "GMWMResult",
    "allan_variance",
    "wavelet_variance",
    "noise_coefficients",
    "plot_allan",
    "AllanVariance",
    "WaveletVariance",
    "noise_densities",
    "export_model",
    "parse_export",
    "simulation",
    "AttitudeEstimator",
    "load_scenario",
    "run_scenario",
    "ScenarioReport",
    "correct_log",
    "write_correction",
    "fit_log",
    "ModelSet",
    "validate_log",
    "ValidationResult",
    "CorrectionResult",
    "ChannelCorrection",
    "run_fleet",
    "FleetReport",
    "fit_pooled",
]

#: Names that left the top level (issue 14: the public API made smaller): where each lives now.
#: ``driftkf.<name>`` still works for them, with a DeprecationWarning.
_MOVED = {
    "correct_logs": ("fleet", "driftkf.run_fleet(paths, outdir, ...).outcomes (the same job)"),
    "load_models": ("models._modelset", "driftkf.ModelSet.load(path)"),
    "pooled_wavelet_variance": ("pooling", "driftkf.pooling.pooled_wavelet_variance"),
    "block_diag": ("statespace", "driftkf.statespace.block_diag"),
    "HoldSchedule": ("statespace", "driftkf.statespace.HoldSchedule"),
    "rewrite_dataflash": ("logio", "driftkf.logio.rewrite_dataflash"),
    "write_dataflash": ("logio", "driftkf.logio.write_dataflash"),
}
# (N, K) <-> autopilot parameter dicts: driftkf.export_model / parse_export do the whole job
for _target in ("kalibr", "ardupilot", "px4"):
    _MOVED[f"to_{_target}"] = ("exports", f"driftkf.exports.to_{_target} (or export_model)")
    _MOVED[f"from_{_target}"] = ("exports", f"driftkf.exports.from_{_target} (or parse_export)")
del _target
_HOMES = {
    "exports": exports,
    "fleet": fleet,
    "logio": logio,
    "models._modelset": _modelset,
    "pooling": pooling,
    "statespace": statespace,
}


def __getattr__(name):
    """The deprecated top-level names (module ``__getattr__``, PEP 562): the same object as
    before, from its home module, with a DeprecationWarning that says what to use."""
    if name in _MOVED:
        home, advice = _MOVED[name]
        warnings.warn(
            f"driftkf.{name} is deprecated and will be removed; use {advice}",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(_HOMES[home], name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
