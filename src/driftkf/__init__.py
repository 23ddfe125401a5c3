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

from . import kalman, simulation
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
    correct_logs,
    fit_log,
    load_models,
    validate_log,
    write_correction,
)
from .evaluation import Evaluation, evaluate
from .exports import (
    export_model,
    from_ardupilot,
    from_kalibr,
    from_px4,
    noise_densities,
    parse_export,
    to_ardupilot,
    to_kalibr,
    to_px4,
)
from .fleet import FleetReport, run_fleet
from .logio import (
    Channel,
    LogData,
    detect_still_segments,
    read_log,
    rewrite_dataflash,
    write_dataflash,
)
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
    fit_gmwm,
    load_model,
    model_from_dict,
    select_gmwm,
)
from .pooling import fit_pooled, pooled_wavelet_variance
from .scenarios import ScenarioReport, load_scenario, run_scenario
from .series import Series, block_average, load_series
from .statespace import HoldSchedule, StateSpace, block_diag
from ._version import __version__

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
    "HoldSchedule",
    "block_diag",
    "augment",
    "AugmentIndex",
    "kalman",
    "read_log",
    "LogData",
    "Channel",
    "detect_still_segments",
    "rewrite_dataflash",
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
    "to_kalibr",
    "from_kalibr",
    "to_ardupilot",
    "from_ardupilot",
    "to_px4",
    "from_px4",
    "simulation",
    "AttitudeEstimator",
    "load_scenario",
    "run_scenario",
    "ScenarioReport",
    "write_dataflash",
    "correct_log",
    "correct_logs",
    "write_correction",
    "fit_log",
    "ModelSet",
    "load_models",
    "validate_log",
    "ValidationResult",
    "CorrectionResult",
    "ChannelCorrection",
    "run_fleet",
    "FleetReport",
    "fit_pooled",
    "pooled_wavelet_variance",
]
