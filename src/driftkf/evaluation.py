"""Honest forecast evaluation: a time split, rolling origins, and the naive yardsticks.

Models are fitted on the first part of the series (``fit_fraction``); k-step
forecasts are then made from many origins spread over the rest, each reading
only the data up to its origin, and scored by RMSE against what was measured.
The ``persistence`` (last value) and ``mean`` (mean of the past) forecasts are
always in the same table: a drift model that does not beat them is not worth
putting into a filter.

Protocols
---------
``"causal"``
    Fit on the fit part only; every forecast reads data up to its origin only.
``"whole-record"``
    The paper's protocol: the model is fitted on the whole record (test part
    included), and a wavelet-AR model decomposes the whole record before
    forecasting from inside it. It has seen the future; it is there to
    reproduce the paper and to measure how much that is worth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ._errors import InputError, ModelError
from .series import Series, check_fs, check_series

__all__ = ["evaluate", "Evaluation", "BASELINES", "EVAL_PROTOCOLS"]

BASELINES = ("persistence", "mean")
EVAL_PROTOCOLS = ("causal", "whole-record")


@dataclass
class Evaluation:
    """Result of :func:`evaluate`.

    Attributes
    ----------
    results : list of dict
        ``{"method", "protocol", "horizon", "rmse", "origins", "rmse_by_step",
        "relative_to_mean"}`` per method and protocol; RMSE in rad/s over all
        origins and steps 1..horizon.
    horizon : int
        Steps ahead.
    dt : float
        Step in seconds.
    n, n_fit : int
        Series length and the length of the fit part, in steps.
    origins : ndarray
        Index of the last sample each forecast could read.
    forecasts : dict
        ``(method, protocol) -> ndarray (len(origins), horizon)``, for plots.
    models : dict
        ``(method, protocol) -> fitted model``.
    """

    results: list
    horizon: int
    dt: float
    n: int
    n_fit: int
    origins: np.ndarray
    forecasts: dict = field(default_factory=dict, repr=False)
    models: dict = field(default_factory=dict, repr=False)

    def to_dict(self):
        """JSON-ready summary (no arrays but the per-step RMSE)."""
        return {"results": self.results, "horizon": self.horizon, "dt_s": self.dt,
                "samples": self.n, "fit_samples": self.n_fit, "origins": int(self.origins.size),
                "first_origin": int(self.origins[0]), "last_origin": int(self.origins[-1]),
                "units": "rad/s"}

    def table(self):
        """The results as a text table (RMSE in rad/s, and relative to the mean forecast)."""
        head = f"{'method':<14} {'protocol':<13} {'horizon':>7} {'origins':>7} {'rmse [rad/s]':>13} {'/ mean':>7}"
        lines = [head, "-" * len(head)]
        for r in self.results:
            lines.append(f"{r['method']:<14} {r['protocol']:<13} {r['horizon']:>7d} {r['origins']:>7d} "
                         f"{r['rmse']:>13.5g} {r['relative_to_mean']:>7.3f}")
        lines.append(f"fit on the first {self.n_fit} of {self.n} steps (dt = {self.dt:g} s); "
                     f"{self.origins.size} origins from step {self.origins[0]} to {self.origins[-1]}")
        return "\n".join(lines)

    def __str__(self):
        return self.table()


def _origins(n, n_fit, horizon, n_origins):
    first, last = n_fit - 1, n - 1 - horizon
    if last < first:
        raise ModelError(f"no forecast origin: {n} steps leave nothing to forecast after the "
                         f"{n_fit} fit steps with horizon {horizon}")
    if isinstance(n_origins, bool) or int(n_origins) != n_origins or n_origins < 1:
        raise ModelError(f"n_origins must be a positive integer, got {n_origins!r}")
    # more origins than steps in [first, last] repeat steps: bound the work by the series
    count = min(int(n_origins), last - first + 1)
    return np.unique(np.linspace(first, last, count).round().astype(np.int64))


def _truth(y, origins, horizon):
    idx = origins[:, None] + np.arange(1, horizon + 1)
    return y[idx]


def _baselines(y, origins, horizon):
    cum = np.cumsum(y)
    persistence = np.repeat(y[origins][:, None], horizon, axis=1)
    mean = np.repeat((cum[origins] / (origins + 1))[:, None], horizon, axis=1)
    return {"persistence": persistence, "mean": mean}


def _clone(model, protocol):
    params = model.get_params()
    if "protocol" in params:
        params["protocol"] = protocol
    return type(model)(**params)


def _forecast(model, y, origins, horizon):
    if hasattr(model, "forecast_origins"):
        return model.forecast_origins(y, origins, horizon)
    # any DriftModel: one forecast per origin, from the history up to it
    return np.array([model.forecast(horizon, history=y[: o + 1]) for o in origins])


def _named(models):
    if isinstance(models, dict):
        return list(models.items())
    if not isinstance(models, (list, tuple)):
        models = [models]
    named, seen = [], {}
    for m in models:
        name = m.kind
        seen[name] = seen.get(name, 0) + 1
        named.append((name if seen[name] == 1 else f"{name}#{seen[name]}", m))
    return named


def evaluate(y, models, horizon=10, fs=None, *, fit_fraction=0.5, n_origins=200, protocols=None):
    """Rolling-origin k-step forecast evaluation of drift models against naive baselines.

    Parameters
    ----------
    y : array_like, shape (n,), or Series
        Series at the models' step, rad/s (block-average it first: models
        are evaluated at the step of ``y``).
    models : DriftModel, list of DriftModel, or dict name -> DriftModel
        Unfitted (they are cloned and fitted here). Names default to the model kinds.
    horizon : int
        Steps ahead; RMSE is over steps 1..horizon of every origin.
    fs : float
        Sample rate of ``y`` in Hz (taken from a Series when omitted).
    fit_fraction : float
        Models are fitted on the first ``fit_fraction`` of ``y``; origins lie in the rest.
    n_origins : int
        Origins spread evenly from the end of the fit part to ``n - 1 - horizon``.
    protocols : sequence of {"causal", "whole-record"}, optional
        Run every model under each. Default: each model's own ``protocol``
        parameter if it has one, else ``"causal"``. Baselines are causal.

    Returns
    -------
    Evaluation

    Raises
    ------
    InputError
        Bad series (NaN, constant, too short) or sample rate.
    ModelError
        Bad horizon/fraction/protocol, a model with ``average != 1``, or
        nothing left to forecast.
    """
    if isinstance(y, Series):
        fs = y.fs if fs is None else fs
        y = y.values
    if fs is None:
        raise InputError("evaluate needs the sample rate fs of the series (Hz)")
    fs = check_fs(fs)
    y = check_series(y, name="evaluation series", min_length=4)
    if isinstance(horizon, bool) or int(horizon) != horizon or horizon < 1:
        raise ModelError(f"horizon must be a positive integer number of steps, got {horizon!r}")
    horizon = int(horizon)
    if not 0 < fit_fraction < 1:
        raise ModelError(f"fit_fraction must be between 0 and 1, got {fit_fraction!r}")
    if protocols is not None:
        protocols = [protocols] if isinstance(protocols, str) else list(protocols)
        for p in protocols:
            if p not in EVAL_PROTOCOLS:
                raise ModelError(f"protocol must be one of {EVAL_PROTOCOLS}, got {p!r}")
    n = y.size
    n_fit = int(round(fit_fraction * n))
    origins = _origins(n, n_fit, horizon, n_origins)
    truth = _truth(y, origins, horizon)
    forecasts, fitted = {}, {}
    for name, model in _named(models):
        if getattr(model, "average", 1) != 1:
            raise ModelError(f"{name} has average={model.average}; evaluate block-averaged data "
                             "with average=1 models (the step is the step of y)")
        own = [getattr(model, "protocol", "causal")]
        for protocol in (protocols if protocols is not None else own):
            m = _clone(model, protocol)
            m.fit(y if protocol == "whole-record" else y[:n_fit], fs=fs)
            forecasts[(name, protocol)] = _forecast(m, y, origins, horizon)
            fitted[(name, protocol)] = m
    for name, f in _baselines(y, origins, horizon).items():
        forecasts[(name, "causal")] = f
    rmse_mean = float(np.sqrt(np.mean((forecasts[("mean", "causal")] - truth) ** 2)))
    results = []
    for (name, protocol), f in forecasts.items():
        err2 = (f - truth) ** 2
        rmse = float(np.sqrt(err2.mean()))
        results.append({"method": name, "protocol": protocol, "horizon": horizon, "rmse": rmse,
                        "origins": int(origins.size),
                        "rmse_by_step": np.sqrt(err2.mean(axis=0)).tolist(),
                        "relative_to_mean": rmse / rmse_mean if rmse_mean > 0 else math.inf})
    return Evaluation(results, horizon, 1.0 / fs, n, n_fit, origins, forecasts, fitted)
