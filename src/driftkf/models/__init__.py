"""Drift models: the paper's ARIMA and wavelet-AR models and the classical gyro noise models."""

from ._base import DriftModel, load_model, model_from_dict, register_model
from ._gmwm import GMWMResult, fit_gmwm, select_gmwm
from ._noise import (GaussMarkov, NoiseSum, QuantizationNoise, RandomWalk, RateRamp,
                     WhiteNoise)

__all__ = ["DriftModel", "load_model", "model_from_dict", "register_model",
           "WhiteNoise", "RandomWalk", "GaussMarkov", "RateRamp", "QuantizationNoise",
           "NoiseSum", "fit_gmwm", "select_gmwm", "GMWMResult"]
