"""driftkf: gyroscope random drift models, their Kalman-filter states, and log correction.

The package is arranged by concern:

- :mod:`driftkf.series` -- input series, units and block averaging;
- :mod:`driftkf.models` -- drift models (the paper's ARIMA and wavelet-AR, noise models);
- :mod:`driftkf.allan` -- Allan and Haar wavelet variance, IEEE 952 noise coefficients;
- :mod:`driftkf.exports` -- noise parameters for Kalibr, ArduPilot EKF3, PX4 EKF2;
- :mod:`driftkf.statespace` -- the (F, Q, H, x0, P0) form every model turns into;
- :mod:`driftkf.cli` -- the ``driftkf`` command.
"""

__version__ = "0.1.0"

from ._errors import (DriftKFError, InputError, LogError, ModelError, NotFittedError,
                      OutputExistsError, StepError)
from .models import DriftModel, load_model, model_from_dict
from .models import (GaussMarkov, GMWMResult, NoiseSum, QuantizationNoise, RandomWalk, RateRamp,
                     WhiteNoise, fit_gmwm, select_gmwm)
from .allan import (AllanVariance, WaveletVariance, allan_variance, noise_coefficients,
                    plot_allan, wavelet_variance)
from .exports import (export_model, from_ardupilot, from_kalibr, from_px4, noise_densities,
                      parse_export, to_ardupilot, to_kalibr, to_px4)
from .series import Series, block_average, load_series
from .statespace import StateSpace, block_diag

__all__ = [
    "__version__",
    "DriftKFError", "InputError", "LogError", "ModelError", "NotFittedError",
    "OutputExistsError", "StepError",
    "DriftModel", "load_model", "model_from_dict",
    "Series", "block_average", "load_series",
    "StateSpace", "block_diag",
    "WhiteNoise", "RandomWalk", "GaussMarkov", "RateRamp", "QuantizationNoise", "NoiseSum",
    "fit_gmwm", "select_gmwm", "GMWMResult",
    "allan_variance", "wavelet_variance", "noise_coefficients", "plot_allan",
    "AllanVariance", "WaveletVariance",
    "noise_densities", "export_model", "parse_export", "to_kalibr", "from_kalibr",
    "to_ardupilot", "from_ardupilot", "to_px4", "from_px4",
]
