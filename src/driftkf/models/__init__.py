"""Drift models: the paper's ARIMA and wavelet-AR models and the classical gyro noise models."""

from ._ar import AR_METHODS, fit_ar, select_ar_order
from ._ar_ols import ar_ols
from ._ar_result import ARResult
from ._arima import (
    ARIMADrift,
    LevelsAR,
    differences_from_levels,
    levels_from_differences,
    select_differencing,
)
from ._arma_ss import DIFFUSE_FACTOR, arima_state_space, arma_harvey
from ._base import DriftModel, load_model, model_from_dict, register_model
from ._burg import ar_burg
from ._gmwm import GMWMResult, NoiseSum, fit_gmwm, fit_gmwm_wv, select_gmwm
from ._guards import DRIFT_MIN_TAU_S, is_drift_free, is_drift_term, white_noise_floor, wv_adequacy
from ._noise import GaussMarkov, QuantizationNoise, RandomWalk, RateRamp, WhiteNoise
from ._thermal import (
    ThermalDrift,
    check_temperature,
    load_thermal,
    save_thermal,
    thermal_coefficient_states,
    thermal_inputs,
    thermal_rows,
    thermal_state_space,
)
from ._wavelet_ar import PROTOCOLS, WaveletARDrift, part_names, wavelet_parts
from ._yule_walker import ar_yule_walker

__all__ = [
    "DriftModel",
    "load_model",
    "model_from_dict",
    "register_model",
    "ARIMADrift",
    "WaveletARDrift",
    "wavelet_parts",
    "part_names",
    "PROTOCOLS",
    "LevelsAR",
    "levels_from_differences",
    "differences_from_levels",
    "select_differencing",
    "ARResult",
    "ar_ols",
    "ar_yule_walker",
    "ar_burg",
    "fit_ar",
    "select_ar_order",
    "AR_METHODS",
    "arima_state_space",
    "arma_harvey",
    "DIFFUSE_FACTOR",
    "WhiteNoise",
    "RandomWalk",
    "GaussMarkov",
    "RateRamp",
    "QuantizationNoise",
    "NoiseSum",
    "fit_gmwm",
    "fit_gmwm_wv",
    "select_gmwm",
    "GMWMResult",
    "DRIFT_MIN_TAU_S",
    "is_drift_free",
    "is_drift_term",
    "white_noise_floor",
    "wv_adequacy",
    "ThermalDrift",
    "check_temperature",
    "thermal_state_space",
    "thermal_inputs",
    "save_thermal",
    "load_thermal",
    "thermal_coefficient_states",
    "thermal_rows",
]
