"""Honest forecast evaluation: a time split, rolling origins, and the naive yardsticks.

Models are fitted on the first part of the series (``fit_fraction``); k-step
forecasts are then made from many origins spread over the rest, each reading
only the data up to its origin, and scored by RMSE against what was measured.
Five naive forecasts are always in the same table, each using only what a
causal model may use (the fit part, and the data up to the origin):

``persistence``
    The last value.
``mean``
    The mean of all data up to the origin.
``trailing-mean``
    The mean of the last ``w`` steps up to the origin, ``w`` chosen on the fit
    part only (the window with the smallest rolling-origin RMSE there).
``offset``
    One constant: the mean of the fit part.
``ar1``
    An AR(1) around the fit-part mean, fitted on the fit part:
    ``mu + phi^k (y_o - mu)``.

A drift model that does not beat the best of them is not worth putting into
a filter. Every RMSE comes with a moving-block bootstrap 95% interval over the
origins, and every row with its ratio to the best baseline (the baseline of
smallest RMSE) and a paired interval of that ratio (one resampling of origins
for all methods at once).

Protocols
---------
``"causal"``
    Fit on the fit part only; every forecast reads data up to its origin only.
``"whole-record"``
    The paper's protocol: the model is fitted on the whole record (test part
    included), and a wavelet-AR model decomposes the whole record before
    forecasting from inside it. It has seen the future; it is there to
    reproduce the paper and to measure how much that is worth. Its rows are
    labelled ``whole-record (sees the test data)`` in the table, the JSON
    (``label``, ``sees_test_data``) and the plots.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ._bootstrap import block_starts, default_block_length, indices_from_starts, percentile_interval
from ._errors import InputError, ModelError
from .series import Series, check_fs, check_series

if TYPE_CHECKING:
    from .models import DriftModel


__all__ = ["evaluate", "Evaluation", "BASELINES", "EVAL_PROTOCOLS", "protocol_label"]

BASELINES = ("persistence", "mean", "trailing-mean", "offset", "ar1")
EVAL_PROTOCOLS = ("causal", "whole-record")
#: How each protocol is named where users read results (table, JSON ``label``, plots).
PROTOCOL_LABELS = {"causal": "causal", "whole-record": "whole-record (sees the test data)"}
#: Coverage of every interval.
CI_LEVEL = 0.95


def protocol_label(protocol: str) -> str:
    """The protocol's name as printed: ``whole-record`` says that it sees the test data."""
    return PROTOCOL_LABELS.get(protocol, protocol)


@dataclass
class Evaluation:
    """Result of :func:`evaluate`.

    Attributes
    ----------
    results : list of dict
        Per method and protocol: ``method``, ``protocol``, ``label`` (the
        protocol as printed), ``sees_test_data``, ``baseline`` (bool),
        ``horizon``, ``origins``, ``rmse`` with its bootstrap interval
        ``ci_low`` / ``ci_high``, ``ratio_to_best_baseline`` with
        ``ratio_ci_low`` / ``ratio_ci_high`` (paired), ``relative_to_mean``
        and ``rmse_by_step``. RMSE in rad/s over all origins and steps 1..horizon.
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
    best_baseline : str
        The baseline of smallest RMSE, the denominator of every ratio.
    baselines : dict
        What each baseline learned from the fit part (window, constant, phi).
    bootstrap : dict
        ``n_boot``, ``block_length`` (origins), ``level``, ``seed``.
    """

    results: list
    horizon: int
    dt: float
    n: int
    n_fit: int
    origins: np.ndarray
    forecasts: dict = field(default_factory=dict, repr=False)
    models: dict = field(default_factory=dict, repr=False)
    best_baseline: str = "mean"
    baselines: dict = field(default_factory=dict)
    bootstrap: dict = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no arrays but the per-step RMSE)."""
        return {
            "results": self.results,
            "horizon": self.horizon,
            "dt_s": self.dt,
            "samples": self.n,
            "fit_samples": self.n_fit,
            "origins": int(self.origins.size),
            "first_origin": int(self.origins[0]),
            "last_origin": int(self.origins[-1]),
            "best_baseline": self.best_baseline,
            "baselines": self.baselines,
            "bootstrap": self.bootstrap,
            "units": "rad/s",
        }

    def table(self) -> str:
        """The results as a text table: RMSE in rad/s and the ratio to the best baseline,
        each with its bootstrap interval."""
        pct = f"{100 * self.bootstrap.get('level', CI_LEVEL):g}%"
        head = (
            f"{'method':<14} {'protocol':<33} {'horizon':>7} {'origins':>7} "
            f"{'rmse [rad/s]':>12} {pct + ' interval':>23} "
            f"{'/ ' + self.best_baseline:>16} {pct + ' interval':>17}"
        )
        lines = [head, "-" * len(head)]
        for r in self.results:
            lines.append(
                f"{r['method']:<14} {r['label']:<33} {r['horizon']:>7d} {r['origins']:>7d} "
                f"{r['rmse']:>12.5g} {_interval(r['ci_low'], r['ci_high'], '.4g'):>23} "
                f"{r['ratio_to_best_baseline']:>16.3f} "
                f"{_interval(r['ratio_ci_low'], r['ratio_ci_high'], '.3f'):>17}"
            )
        lines.append(
            f"fit on the first {self.n_fit} of {self.n} steps (dt = {self.dt:g} s); "
            f"{self.origins.size} origins from step {self.origins[0]} to {self.origins[-1]}"
        )
        lines.append(
            f"ratios to the best baseline ({self.best_baseline}); intervals: moving-block "
            f"bootstrap over origins ({self.bootstrap.get('n_boot')} resamples, blocks of "
            f"{self.bootstrap.get('block_length')} origins), paired across methods"
        )
        if "trailing-mean" in self.baselines:
            lines.append(
                f"trailing-mean window {self.baselines['trailing-mean']['window']} steps "
                "(chosen on the fit part)"
            )
        if any(r["sees_test_data"] for r in self.results):
            lines.append(
                "whole-record rows were fitted on the whole record, test part included: "
                "they have seen the data they forecast"
            )
        return "\n".join(lines)

    def __str__(self):
        return self.table()


def _interval(lo, hi, fmt):
    return f"[{lo:{fmt}}, {hi:{fmt}}]"


def _origins(n, n_fit, horizon, n_origins):
    first, last = n_fit - 1, n - 1 - horizon
    if last < first:
        raise ModelError(
            f"no forecast origin: {n} steps leave nothing to forecast after the "
            f"{n_fit} fit steps with horizon {horizon}"
        )
    if isinstance(n_origins, bool) or int(n_origins) != n_origins or n_origins < 1:
        raise ModelError(f"n_origins must be a positive integer, got {n_origins!r}")
    # more origins than steps in [first, last] repeat steps: bound the work by the series
    count = min(int(n_origins), last - first + 1)
    return np.unique(np.linspace(first, last, count).round().astype(np.int64))


def _truth(y, origins, horizon):
    idx = origins[:, None] + np.arange(1, horizon + 1)
    return y[idx]


#: Most fit-part origins scored per candidate window of the trailing mean.
_WINDOW_ORIGINS = 4000


def _trailing_means(cum, origins, w):
    """Mean of the ``w`` values up to each origin; ``cum`` is cumsum with a leading 0."""
    return (cum[origins + 1] - cum[origins + 1 - w]) / w


def _choose_window(y_fit, horizon):
    """Trailing-mean window (steps) of smallest rolling-origin RMSE inside ``y_fit`` alone.

    Candidates: about 20 windows spaced geometrically from 2 to a quarter of
    the fit part; every candidate is scored on the same fit-part origins (those
    that have the longest window behind them), so the choice reads nothing
    after the fit part.
    """
    n = y_fit.size
    w_max = max(2, (n - horizon) // 4)
    windows = np.unique(np.geomspace(2, w_max, 20).round().astype(np.int64))
    first, last = int(windows[-1]) - 1, n - 1 - horizon
    if last < first:
        return int(windows[0])
    origins = np.unique(
        np.linspace(first, last, min(_WINDOW_ORIGINS, last - first + 1)).round().astype(np.int64)
    )
    truth = _truth(y_fit, origins, horizon)
    cum = np.concatenate([[0.0], np.cumsum(y_fit)])
    scores = [
        np.mean((_trailing_means(cum, origins, int(w))[:, None] - truth) ** 2) for w in windows
    ]
    return int(windows[int(np.argmin(scores))])


def _baselines(y, n_fit, origins, horizon):
    """Forecasts ``(len(origins), horizon)`` of every baseline, and what each learned."""
    fit = y[:n_fit]
    cum = np.concatenate([[0.0], np.cumsum(y)])
    steps = np.arange(1, horizon + 1)
    w = min(_choose_window(fit, horizon), n_fit)  # never reaches before the first sample
    mu = float(fit.mean())
    z = fit - mu
    den = float(np.dot(z[:-1], z[:-1]))
    # OLS lag-1 coefficient, kept in [-1, 1] (1 is persistence around nothing)
    phi = float(np.clip(np.dot(z[:-1], z[1:]) / den, -1.0, 1.0)) if den > 0 else 0.0
    level = y[origins][:, None]
    forecasts = {
        "persistence": np.repeat(level, horizon, axis=1),
        "mean": np.repeat((cum[origins + 1] / (origins + 1))[:, None], horizon, axis=1),
        "trailing-mean": np.repeat(_trailing_means(cum, origins, w)[:, None], horizon, axis=1),
        "offset": np.full((origins.size, horizon), mu),
        "ar1": mu + phi ** steps[None, :] * (level - mu),
    }
    info = {
        "trailing-mean": {"window": w},
        "offset": {"value_rad_s": mu},
        "ar1": {"phi": phi, "mean_rad_s": mu},
    }
    return forecasts, info


def _score(forecasts, truth, origins, horizon, n_boot, seed, baselines):
    """RMSE, ratio to the best baseline and their paired block-bootstrap intervals."""
    keys = list(forecasts)
    mse = np.array([np.mean((forecasts[k] - truth) ** 2, axis=1) for k in keys])  # (k, m)
    rmse = np.sqrt(mse.mean(axis=1))
    base = [i for i, k in enumerate(keys) if k[0] in baselines and k[1] == "causal"]
    best = min(base, key=lambda i: rmse[i])
    m = origins.size
    # the spacing of the forecast origins, not a log's sample step (logio's median_step):
    # the origins are distinct and increasing, so every difference is a spacing
    spacing = float(np.median(np.diff(origins))) if m > 1 else 1.0
    # forecasts from origins closer than the horizon share truth samples: keep them in one block
    block = default_block_length(m, math.ceil(horizon / max(spacing, 1.0)))
    starts = block_starts(m, block, n_boot, np.random.default_rng(seed))
    # (k, n_boot) in chunks of resamples, so memory stays ~ 2e6 values for any origin count
    chunk = max(1, int(2e6 // (mse.shape[0] * m)))
    boot = np.concatenate(
        [
            np.sqrt(mse[:, indices_from_starts(starts[i : i + chunk], block, m)].mean(axis=2))
            for i in range(0, n_boot, chunk)
        ],
        axis=1,
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = rmse / rmse[best]
        boot_ratio = boot / boot[best]
    lo, hi = percentile_interval(boot.T, CI_LEVEL)
    rlo, rhi = percentile_interval(boot_ratio.T, CI_LEVEL)
    stats = {
        k: (
            float(rmse[i]),
            float(lo[i]),
            float(hi[i]),
            float(ratio[i]),
            float(rlo[i]),
            float(rhi[i]),
        )
        for i, k in enumerate(keys)
    }
    return (
        stats,
        keys[best][0],
        {"n_boot": int(n_boot), "block_length": int(block), "level": CI_LEVEL, "seed": seed},
    )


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


def evaluate(
    y: npt.ArrayLike | Series,
    models: DriftModel | Sequence[DriftModel] | dict[str, DriftModel],
    horizon: int = 10,
    fs: float | None = None,
    *,
    fit_fraction: float = 0.5,
    n_origins: int = 200,
    protocols: Sequence[str] | None = None,
    n_boot: int = 2000,
    seed: int = 0,
) -> Evaluation:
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
    n_boot : int
        Moving-block bootstrap resamples of the origins for the intervals.
    seed : int
        Seed of the bootstrap (the intervals are reproducible).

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
    if isinstance(n_boot, bool) or int(n_boot) != n_boot or n_boot < 1:
        raise ModelError(f"n_boot must be a positive integer, got {n_boot!r}")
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
        if name in BASELINES:
            raise ModelError(f"a model may not be named {name!r}: that is a baseline's name")
        if getattr(model, "average", 1) != 1:
            raise ModelError(
                f"{name} has average={model.average}; evaluate block-averaged data "
                "with average=1 models (the step is the step of y)"
            )
        own = [getattr(model, "protocol", "causal")]
        for protocol in protocols if protocols is not None else own:
            m = _clone(model, protocol)
            m.fit(y if protocol == "whole-record" else y[:n_fit], fs=fs)
            forecasts[(name, protocol)] = _forecast(m, y, origins, horizon)
            fitted[(name, protocol)] = m
    base_forecasts, base_info = _baselines(y, n_fit, origins, horizon)
    for name, f in base_forecasts.items():
        forecasts[(name, "causal")] = f
    stats, best, boot = _score(forecasts, truth, origins, horizon, int(n_boot), seed, BASELINES)
    rmse_mean = stats[("mean", "causal")][0]
    results = []
    for (name, protocol), f in forecasts.items():
        rmse, lo, hi, ratio, rlo, rhi = stats[(name, protocol)]
        err2 = (f - truth) ** 2
        results.append(
            {
                "method": name,
                "protocol": protocol,
                "label": protocol_label(protocol),
                "sees_test_data": protocol == "whole-record",
                "baseline": name in BASELINES,
                "horizon": horizon,
                "rmse": rmse,
                "ci_low": lo,
                "ci_high": hi,
                "origins": int(origins.size),
                "ratio_to_best_baseline": ratio,
                "ratio_ci_low": rlo,
                "ratio_ci_high": rhi,
                "rmse_by_step": np.sqrt(err2.mean(axis=0)).tolist(),
                "relative_to_mean": rmse / rmse_mean if rmse_mean > 0 else math.inf,
            }
        )
    return Evaluation(
        results, horizon, 1.0 / fs, n, n_fit, origins, forecasts, fitted, best, base_info, boot
    )
