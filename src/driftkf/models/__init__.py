"""Drift models: the paper's ARIMA and wavelet-AR models and the classical gyro noise models."""

from ._base import DriftModel, load_model, model_from_dict, register_model

__all__ = ["DriftModel", "load_model", "model_from_dict", "register_model"]
