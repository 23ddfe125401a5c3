"""Fitting drift models from a log: one model per gyro axis and sensor, on still segments.

The samples of a still segment are the gyro's output with the vehicle at
rest: drift plus noise, what a drift model is fitted on. The segment used
is the longest detected one (``segment="auto"``) or the interval given;
the model's step is the channel's nominal step times ``average``.

Methods
-------
``gm``
    White noise + one Gauss-Markov term (+ constant bias), fitted by GMWM
    (:class:`driftkf.models.NoiseSum`): the classical model of the
    autopilots' EKFs, robust on the short still periods of flight logs.
``arima``
    :class:`driftkf.ARIMADrift` (order selected by AIC).
``wavelet-ar``
    :class:`driftkf.WaveletARDrift` (causal protocol).
``noise``
    The sum of classical noise terms chosen among GMWM's default candidates by
    the GMWM-BIC criterion (:class:`driftkf.models.NoiseSum` ``components="auto"``).
``offset``
    White noise around a constant bias (:class:`driftkf.models.WhiteNoise`): one
    offset per axis, what remains possible on a still segment too short for ``gm``.
``auto``
    Fits every method the segment is long enough for and keeps the one
    with the smallest causal forecast error on the last third of the segment
    (models fitted on the first two thirds, forecasts from rolling origins
    that read only the past), with the information criteria where the
    models report them; the reason is recorded in the provenance.
"""

from __future__ import annotations

import math
import os

import numpy as np

from .. import models
from .._errors import InputError, ModelError
from .._output import sha256_file
from ..evaluation import evaluate
from ..models._modelset import ModelSet
from ._log_input import LogInput, load_log_input
from ._timegrid import nominal_step

__all__ = ["fit_log", "FIT_METHODS", "MIN_SAMPLES", "parse_segment", "nominal_fs"]

#: Smallest number of samples at the model step each method is fitted on.
MIN_SAMPLES = {"gm": 64, "noise": 128, "offset": 16, "arima": 128, "wavelet-ar": 640}

FIT_METHODS = ("auto", "gm", "noise", "offset", "arima", "wavelet-ar")

#: Horizon (model steps) of the causal forecast evaluation of ``auto``.
AUTO_HORIZON = 10


def _make_model(method, average):
    if method == "gm":
        return models.NoiseSum(components="wn+gm", average=average)
    if method == "noise":
        return models.NoiseSum(components="auto", average=average)
    if method == "offset":
        return models.WhiteNoise(bias="fit", average=average)
    if method == "arima":
        return models.ARIMADrift(average=average)
    if method == "wavelet-ar":
        return models.WaveletARDrift(average=average)
    raise InputError(f"unknown fit method {method!r}; use one of {', '.join(FIT_METHODS)}")


def parse_segment(text):
    """``"auto"`` -> None; ``"T0:T1"`` (seconds) -> (t0, t1). InputError otherwise."""
    if text is None or text == "auto":
        return None
    if isinstance(text, (tuple, list)) and len(text) == 2:
        t0, t1 = float(text[0]), float(text[1])
    else:
        try:
            a, b = str(text).split(":")
            t0, t1 = float(a), float(b)
        except ValueError:
            raise InputError(f"segment must be 'auto' or T0:T1 in seconds, got {text!r}") from None
    if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
        raise InputError(f"segment {text!r}: need finite T0 < T1")
    return (t0, t1)


def _segment_for(log, segment):
    if segment is not None:
        return segment, "given"
    if not log.still_segments:
        raise ModelError(
            f"{log.path}: no still segment detected to fit drift models on; give "
            f"one with --segment T0:T1 or fit on a stationary recording"
        )
    seg = max(log.still_segments, key=lambda s: s[1] - s[0])
    return seg, "longest detected still segment"


def _samples(channel, seg):
    """The channel's finite samples inside the segment: a NaN/inf sample is missing, and
    the model is fitted on the others as if consecutive (a few in thousands)."""
    sel = (channel.times >= seg[0]) & (channel.times <= seg[1]) & np.isfinite(channel.values)
    return channel.values[sel], channel.times[sel]


def nominal_fs(channel):
    """1 / the channel's nominal step over the whole log: the step its correction grid
    runs at (:func:`driftkf.correction._timegrid.nominal_step`), so a model fitted on a
    log's own samples always runs on that log. The segment's own median interval can
    differ by the timestamp jitter (1e-4 relative on 25 Hz DataFlash logs) or more
    (telemetry logs whose stream rate changes: 15 % on the codelever tlogs); each still
    sample is one filter step either way."""
    try:
        return 1.0 / nominal_step(channel.times)
    except InputError:
        raise ModelError(f"{channel.name}: fewer than two distinct timestamps") from None


def _check_length(method, n, dt_model, channel_name, seg):
    need = MIN_SAMPLES[method]
    if n < need:
        raise ModelError(
            f"{channel_name}: the still segment {seg[0]:.1f}-{seg[1]:.1f} s has {n} samples at "
            f"the model step {dt_model:g} s ({n * dt_model:.1f} s); method {method} needs at "
            f"least {need} samples = {need * dt_model:.1f} s of still data"
        )


def _criterion(model):
    """(name, value) of the information criterion a fitted model reports, else (None, None)."""
    for attr in ("aic_", "bic_"):
        v = getattr(model, attr, None)
        if v is not None:
            return attr.rstrip("_"), float(v)
    g = getattr(model, "gmwm_", None)
    if isinstance(g, dict) and isinstance(g.get("criterion_gmwm_aic"), (int, float)):
        return "gmwm_aic", float(g["criterion_gmwm_aic"])
    return None, None


def _auto_select(values, fs, average, channel_name, seg):
    """Pick a method by :func:`driftkf.evaluate` (causal rolling-origin forecasts).

    Candidates are fitted on the first two thirds of the (block-averaged)
    segment and forecast 1..AUTO_HORIZON steps from origins in the last third,
    each reading only the past; the smallest RMSE wins. The models'
    information criteria are reported beside it (they are not comparable
    across model families, so they rank within a family only).
    """
    n_model = values.size // average
    dt_model = average / fs
    y = values[: n_model * average].reshape(n_model, average).mean(axis=1)
    candidates, skipped = {}, []
    for method in ("gm", "arima", "wavelet-ar"):
        need = MIN_SAMPLES[method] * 3 // 2
        if n_model < need:
            skipped.append(f"{method} (needs {need} samples for fit + evaluation, has {n_model})")
        else:
            candidates[method] = _make_model(method, average=1)
    if not candidates:
        _check_length("gm", n_model, dt_model, channel_name, seg)
    rows, table, baselines = [], [], {}
    # One evaluation per candidate, so a model that cannot be fitted on this
    # segment is reported and skipped instead of stopping the choice.
    for method, model in candidates.items():
        try:
            ev = evaluate(
                y,
                {method: model},
                horizon=AUTO_HORIZON,
                fs=1.0 / dt_model,
                fit_fraction=2.0 / 3.0,
                n_origins=50,
            )
        except (ModelError, InputError) as exc:
            skipped.append(f"{method} ({exc})")
            continue
        for r in ev.results:
            if r["method"] != method:
                baselines[r["method"]] = r["rmse"]
            elif math.isfinite(r["rmse"]):
                rows.append(r)
                crit, value = _criterion(ev.models.get((r["method"], r["protocol"])))
                table.append(
                    {
                        "method": method,
                        "forecast_rmse": r["rmse"],
                        "relative_to_mean": r["relative_to_mean"],
                        "criterion": crit,
                        "criterion_value": value,
                    }
                )
    if not rows:
        raise ModelError(
            f"{channel_name}: no candidate model could be fitted and evaluated: "
            + "; ".join(skipped)
        )
    best = min(rows, key=lambda r: r["rmse"])
    reason = (
        f"{best['method']}: smallest causal {AUTO_HORIZON}-step forecast RMSE "
        f"({best['rmse']:.3g} rad/s, {best['relative_to_mean']:.2f} x the past-mean "
        f"forecast) among " + ", ".join(f"{t['method']} {t['forecast_rmse']:.3g}" for t in table)
    )
    if skipped:
        reason += "; not tried: " + "; ".join(skipped)
    return best["method"], {
        "chosen": best["method"],
        "reason": reason,
        "candidates": table,
        "baselines": baselines,
        "skipped": skipped,
    }


def fit_log(log, *, method="auto", channels=None, segment="auto", average=1, warnings=None):
    """Fit one drift model per gyro channel of a log on a still segment.

    Parameters
    ----------
    log : str, path-like or LogInput
        The log (DataFlash or tlog), or what
        :func:`driftkf.correction._log_input.load_log_input` gave.
    method : {"auto", "gm", "noise", "offset", "arima", "wavelet-ar"}
    channels : sequence of str, optional
        Channel names (``IMU[0].GyrX``) or sensor names (``IMU[0]``) to fit;
        default every gyro channel that will be corrected.
    segment : "auto" or (t0, t1) or "T0:T1"
        Still interval in seconds; ``auto`` takes the longest detected one.
    average : int
        Block averaging; the model step is ``average`` nominal log steps.
    warnings : list, optional
        Appended with what was noticed.

    Returns
    -------
    ModelSet
        Models by channel name, provenance: log, sha256, segment, step, method
        (and for ``auto`` the reason per channel).

    Raises
    ------
    ModelError
        No still segment, or the segment is too short for the method (the
        message says how long it must be).
    InputError
        Unknown method or channel, bad segment.
    """
    if method not in FIT_METHODS:
        raise InputError(f"unknown fit method {method!r}; use one of {', '.join(FIT_METHODS)}")
    if isinstance(average, bool) or int(average) != average or average < 1:
        raise InputError(f"average must be a positive integer, got {average!r}")
    average = int(average)
    if not isinstance(log, LogInput):
        log = load_log_input(os.fspath(log))
    seg, seg_how = _segment_for(log, parse_segment(segment))
    chans = [c for imu in log.imus for c in imu.gyro]
    if channels:
        wanted = set(channels)
        chans = [c for imu in log.imus for c in imu.gyro if c.name in wanted or imu.name in wanted]
        known = {c.name for imu in log.imus for c in imu.gyro} | {imu.name for imu in log.imus}
        unknown = sorted(wanted - known)
        if unknown:
            raise InputError(
                f"no gyro channel {', '.join(unknown)} in {log.path}; "
                f"channels: {', '.join(sorted(known))}"
            )
    fitted, selection, steps = {}, {}, {}
    for ch in chans:
        values, times = _samples(ch, seg)
        if values.size < 2:
            raise ModelError(f"{ch.name}: no samples in the segment {seg[0]:.1f}-{seg[1]:.1f} s")
        fs = nominal_fs(ch)
        dt_model = average / fs
        chosen = method
        if method == "auto":
            chosen, selection[ch.name] = _auto_select(values, fs, average, ch.name, seg)
        _check_length(chosen, values.size // average, dt_model, ch.name, seg)
        fitted[ch.name] = _make_model(chosen, average).fit(values, fs)
        steps[ch.name] = dt_model
        if warnings is not None:
            # what the noise-model guards folded, pinned or flagged goes into summary.json
            warnings.extend(f"{ch.name}: {w}" for w in getattr(fitted[ch.name], "warnings_", []))
    provenance = {
        "log": os.path.abspath(log.path),
        "sha256": sha256_file(log.path),
        "segments": [[float(seg[0]), float(seg[1])]],
        "segment_choice": seg_how,
        "step": steps,
        "average": average,
        "method": method,
    }
    if selection:
        provenance["selection"] = selection
    return ModelSet(fitted, provenance)
