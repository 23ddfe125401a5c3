"""driftkf: gyroscope random drift models, their Kalman-filter states, and log correction.

The package is arranged by concern:

- :mod:`driftkf.series` -- input series, units and block averaging;
- :mod:`driftkf.models` -- drift models (the paper's ARIMA and wavelet-AR, noise models);
- :mod:`driftkf.statespace` -- the (F, Q, H, x0, P0) form every model turns into;
- :mod:`driftkf.augment` -- drift states added to a filterpy filter (:func:`augment`);
- :mod:`driftkf.kalman` -- fast exact batch Kalman filter and RTS smoother;
- :mod:`driftkf.logio` -- MAVLink logs (DataFlash, tlog): gyro channels, still segments;
- :mod:`driftkf.cli` -- the ``driftkf`` command.
"""

__version__ = "0.1.0"

from ._errors import (DriftKFError, InputError, LogError, ModelError, NotFittedError,
                      OutputExistsError, StepError)
from .models import ARIMADrift, DriftModel, WaveletARDrift, load_model, model_from_dict
from .logio import (Channel, LogData, detect_still_segments, read_log, rewrite_dataflash,
                    write_dataflash)
from .series import Series, block_average, load_series
from .statespace import HoldSchedule, StateSpace, block_diag
from .augment import AugmentIndex, augment
from . import kalman
from . import simulation
from .attitude import AttitudeEstimator
from .scenarios import load_scenario
from ._runner import ScenarioReport, run_scenario

__all__ = [
    "__version__",
    "DriftKFError", "InputError", "LogError", "ModelError", "NotFittedError",
    "OutputExistsError", "StepError",
    "DriftModel", "load_model", "model_from_dict",
    "ARIMADrift", "WaveletARDrift",
    "Series", "block_average", "load_series",
    "StateSpace", "HoldSchedule", "block_diag",
    "augment", "AugmentIndex", "kalman",
    "read_log", "LogData", "Channel", "detect_still_segments", "rewrite_dataflash",
    "simulation", "AttitudeEstimator", "load_scenario", "run_scenario", "ScenarioReport",
    "write_dataflash",
]
