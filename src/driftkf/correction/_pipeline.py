"""Offline correction of the gyro channels of a MAVLink log.

:func:`correct_log` runs the augmented Kalman filter over every gyro channel
of a DataFlash (``.bin``) or telemetry (``.tlog``) log and gives, per
sample, the drift estimate, its standard deviation and the corrected gyro
``raw - drift``. :func:`write_correction` writes the outputs (CSV/Parquet
table, a corrected copy of the log in its own format, ``summary.json``,
plots); :func:`correct_logs` does many logs (see :mod:`driftkf.fleet`);
:func:`fit_log` fits one drift model per gyro channel from the log's still
segments.

Two modes, chosen automatically (``reference="auto"``) and reported:

``still``
    On still segments the gyro measures drift + white noise (measurement
    coupling); elsewhere the drift is predicted by its model. Every axis is
    observable on still segments.
``attitude``
    The gyro drives an attitude propagation and the logged attitude (ATT,
    AHR2, ATTITUDE) is the measurement; the drift states are augmented by
    input coupling (the "plug into an attitude estimator" path). The x and
    y axes need roll and pitch; z (yaw) needs a heading reference: a logged
    yaw that is constant or zero is none, and that axis is then left
    uncorrected (drift 0, reported unobservable).

``auto`` picks ``attitude`` when an attitude reference is logged, the gyro
is logged fast enough to integrate (10 Hz or more: not telemetry snapshots)
and the vehicle moves for more than half of the log; ``still`` when there is
a still segment; and fails clearly when there is neither. In ``attitude``
mode the still samples are measurements too (the reference's own
increments are replaced by zero rotation there).

Steps: a model fitted at one step and a log at another are reconciled by
:meth:`driftkf.StateSpace.to_step` (exact conversion or an explicit hold),
never by assuming the same rate. Irregular timestamps are placed on the
log's nominal step as :mod:`driftkf.correction._timegrid` documents (jitter absorbed,
gaps become predict-only steps, duplicates keep their own step).

References
----------
.. [1] Xie, Zhu, Hu, "Data processing of gyro random drift as a
   non-stationary time series", J. Air Force Eng. Univ., 2008.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import multiprocessing
import os
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from .._errors import InputError, LogError
from .._output import sha256_file
from .._procpool import run_tasks
from ..kalman import filter_readout
from ..kalman._events import event_forward
from ..kalman._kernels import before_kernel_call
from ..logio._corrected import CorrectedCopy
from ..logio._timestamps import median_step, repair_timestamps
from ..models._modelset import ModelSet, load_models
from ._attitude_ref import drift_measurements, estimate_reference_noise, euler_to_quat
from ._drift_filter import (
    ATTITUDE_MIN_GYRO_HZ,
    _r_white,
    _still_mask,
    _white_variance_on_still,
    attitude_axis_filter,
    drift_at_log_step,
    step_report,
    still_filter_model,
)
from ._inflight import (
    WHAT_WOULD_WORK,
    SourceChoice,
    declare_still,
    rate_at_least,
    resolve_source,
    usable_reference,
)
from ._log_fit import FIT_METHODS
from ._log_input import LogInput, load_log_input
from ._log_input import imu_for_core as _imu_for_core
from ._log_rewrite import round_to_stored
from ._metrics import bias_agreement, inter_imu_lowpass_rms, overlapping_adev, still_residuals
from ._robust import (
    bridge_nonfinite,
    count_nonfinite,
    drop_short_for_fit,
    finite_or_nan,
    nonfinite_warnings,
)
from ._thermal_term import ThermalTerms, thermal_terms
from ._timegrid import place_on_grid
from ._validation import (
    BASELINES,
    compare_with_baselines,
    drift_sentence,
    ekf_bias_series,
    headline_validation,
    heldout_comparison,
    validation_summary,
)

__all__ = [
    "correct_log",
    "CorrectionResult",
    "ChannelCorrection",
    "compute_metrics",
    "MODES",
    "REFERENCES",
]

MODES: tuple[str, ...] = ("still", "attitude")
REFERENCES: tuple[str, ...] = ("auto", "none", "ATT", "AHR2", "ATTITUDE", "vehicle_attitude")

#: ``auto`` picks the attitude mode when the vehicle moves for more than this
#: fraction of the log (and an attitude reference is logged).
MOVING_FRACTION_FOR_ATTITUDE = 0.5

#: A drift estimate larger than this (rad/s, about 3 deg/s) is reported as
#: implausible: the gyro and the reference disagree for another reason
#: (sensor orientation, scale factor, a wrong reference).
IMPLAUSIBLE_DRIFT = 0.05


@dataclass(frozen=True)
class ChannelCorrection:
    """Correction of one gyro channel.

    Attributes
    ----------
    name : str
        Channel name (``IMU[0].GyrX``).
    imu : str
        Sensor name (``IMU[0]``).
    axis : str
        ``x``, ``y`` or ``z``.
    times : ndarray, shape (n,)
        Sample times (s since the log's time origin), as logged.
    raw : ndarray
        Logged gyro (rad/s).
    drift : ndarray
        Drift estimate applied (rad/s): ``raw - corrected`` exactly, after the
        corrected value is rounded to the log's stored type.
    drift_std : ndarray
        Standard deviation of the drift estimate (rad/s).
    corrected : ndarray
        ``raw - drift`` as stored in the corrected log.
    observable : bool
        False when the mode cannot estimate this axis; then it is not
        corrected (drift 0) and ``drift_std`` is NaN.
    step : dict
        Model step, log step and how they were reconciled.
    grid : dict
        Timestamp handling report (:mod:`driftkf.correction._timegrid`).
    """

    name: str
    imu: str
    axis: str
    times: np.ndarray
    raw: np.ndarray
    drift: np.ndarray
    drift_std: np.ndarray
    observable: bool = True
    step: dict = field(default_factory=dict)
    grid: dict = field(default_factory=dict)
    source: tuple = ("", "")
    rows: np.ndarray | None = None
    thermal: dict | None = None

    @property
    def corrected(self) -> np.ndarray:
        return self.raw - self.drift


@dataclass(frozen=True)
class CorrectionResult:
    """Everything :func:`correct_log` found and computed (see :meth:`summary`).

    Never changed once made: :func:`driftkf.correction.write_correction` writes it as it
    is. ``copy`` is the corrected copy of the log, worked out (the values it stores are
    the channels' ``corrected``) but not written.
    """

    input: str
    sha256: str
    log_format: str
    mode: str
    mode_reason: str
    reference: str | None
    channels: list
    models: ModelSet
    still_segments: list
    observability: dict
    metrics: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    log: object = None
    source: dict = field(default_factory=dict)
    validation: dict | None = None
    validation_reason: str | None = None
    sentence: str = ""
    copy: CorrectedCopy | None = None
    thermal: ThermalTerms | None = None

    def channel(self, name: str) -> ChannelCorrection:
        for c in self.channels:
            if c.name == name:
                return c
        raise KeyError(name)

    def summary(self) -> dict:
        """JSON-ready dict: input and its hash, models, mode, metrics, warnings."""
        return {
            "input": os.path.abspath(self.input),
            "sha256": self.sha256,
            "log_format": self.log_format,
            "mode": self.mode,
            "mode_reason": self.mode_reason,
            "reference": self.reference,
            "still_segments": [[float(a), float(b)] for a, b in self.still_segments],
            "observability": self.observability,
            "channels": {
                c.name: {
                    "imu": c.imu,
                    "axis": c.axis,
                    "samples": int(c.raw.size),
                    "nonfinite_samples": count_nonfinite(c.raw),
                    "observable": c.observable,
                    "step": c.step,
                    "timestamps": c.grid,
                    **({} if c.thermal is None else {"thermal": c.thermal}),
                }
                for c in self.channels
            },
            # only with --temperature auto|on: off keeps today's summary byte for byte
            **({} if self.thermal is None else {"temperature": self.thermal.summary()}),
            "skipped_sensors": dict(getattr(self.log, "skipped_imus", None) or {}),
            "models": self.models.to_dict(),
            "source": self.source,
            # The headline is the out-of-sample validation; what was measured on the data
            # the models were fitted on (fit segments, whole log) is labelled in_sample.
            "metrics": {"validation": self.validation, "validation_reason": self.validation_reason},
            "drift_sentence": self.sentence,
            "in_sample": self.metrics,
            "warnings": list(self.warnings),
        }


# ------------------------------------------------------------------------------- modes


def _moving_fraction(t0, t1, segments):
    span = max(t1 - t0, 1e-12)
    still = sum(max(0.0, min(b, t1) - max(a, t0)) for a, b in segments)
    return max(0.0, 1.0 - still / span)


def _gyro_rate(log):
    rates = [c.rate_hz for imu in log.imus for c in imu.gyro if math.isfinite(c.rate_hz)]
    return min(rates) if rates else math.nan


def _choose_mode(log, reference, warnings, *, prior=False):
    """(mode, reference name or None, reason) for ``reference`` in REFERENCES.

    ``prior``: models are given, so a log with neither a still segment nor a
    usable reference is still corrected by the models' prediction alone.
    """
    if reference not in REFERENCES:
        raise InputError(f"unknown reference {reference!r}; use one of {', '.join(REFERENCES)}")
    t0, t1 = log.time_span
    segments = log.still_segments
    rate = _gyro_rate(log)
    slow = not rate_at_least(rate, ATTITUDE_MIN_GYRO_HZ)
    prior_reason = (
        "prior model only: no still segment and no usable attitude reference; "
        "the drift is the models' prediction, its std grows with time"
    )
    if reference == "none":
        if not segments:
            if prior:
                return "still", None, prior_reason
            raise LogError(
                f"{log.path}: no still segment was detected and --reference none "
                f"forbids an attitude reference: the drift cannot be estimated; "
                f"{WHAT_WOULD_WORK}"
            )
        return "still", None, "reference 'none' asked: still segments only"
    if reference != "auto":
        name, why = usable_reference(log.attitude, reference)
        if name is None:
            raise LogError(f"{log.path}: {why}")
        if slow:
            warnings.append(
                f"the gyro is logged at {rate:.3g} Hz only: integrating it between "
                f"attitude samples is unreliable below {ATTITUDE_MIN_GYRO_HZ:g} Hz"
            )
        return "attitude", reference, f"reference {reference} asked"
    ref, why_none = usable_reference(log.attitude, names=REFERENCES[2:])
    if ref is None and log.attitude:
        warnings.append(f"attitude reference not used: {why_none}")
    moving = _moving_fraction(t0, t1, segments)
    if ref is not None and slow:
        if segments:
            return (
                "still",
                None,
                (
                    f"still-segment mode: {ref} is logged but the gyro rate "
                    f"({rate:.3g} Hz) is too low to integrate between attitude "
                    f"samples (needs {ATTITUDE_MIN_GYRO_HZ:g} Hz)"
                ),
            )
        if prior:
            return "still", None, prior_reason
        raise LogError(
            f"{log.path}: no still segment, and the gyro ({rate:.3g} Hz) is too "
            f"slow for the attitude mode (needs {ATTITUDE_MIN_GYRO_HZ:g} Hz); "
            f"{WHAT_WOULD_WORK}"
        )
    if ref is not None and moving > MOVING_FRACTION_FOR_ATTITUDE:
        return (
            "attitude",
            ref,
            (
                f"the vehicle moves for {moving:.0%} of the log and {ref} "
                f"is logged: attitude-reference mode"
            ),
        )
    if segments:
        return (
            "still",
            None,
            (f"still segments cover {1 - moving:.0%} of the log: still-segment mode"),
        )
    if ref is not None:
        return "attitude", ref, f"no still segment; {ref} is logged: attitude-reference mode"
    if prior:
        return "still", None, prior_reason
    raise LogError(
        f"{log.path}: no still segment and no usable attitude reference (ATT, AHR2, "
        f"ATTITUDE: {why_none}): the drift cannot be estimated; {WHAT_WOULD_WORK}"
    )


# ------------------------------------------------------------------------- filtering


def _filter_still(channel, model, segments, progress, smooth):
    grid = place_on_grid(channel.times)
    ss = model.state_space()
    drift, how = drift_at_log_step(ss, grid.dt)
    mask = _still_mask(grid.times, segments)
    values = finite_or_nan(channel.values)
    z = np.where(mask, values, np.nan)
    r = _r_white(channel)
    if not drift.R > 0:
        # A model without a white part (ARIMA, wavelet-AR) describes the whole
        # signal as drift; the gyro's own white noise is then estimated from
        # the still samples, so the filter does not copy every sample into
        # the drift.
        r += _white_variance_on_still(values, mask)
    lm, index = still_filter_model(drift, grid.dt, r)
    mean, var, smoothed = filter_readout(grid.scatter(z), lm, index.readout(0), smooth=smooth)
    step = step_report(ss, grid.dt, how, smoothed)
    if progress is not None:
        progress(len(channel))
    return grid.gather(mean), np.sqrt(np.maximum(grid.gather(var), 0.0)), step, grid


def _filter_attitude_axis(times, t_ref, z_ref, r_att, channel, model, segments, progress, smooth):
    grid = place_on_grid(times)
    lm, index, how, zs = attitude_axis_filter(
        grid, times, t_ref, z_ref, r_att, channel, model, segments
    )
    mean, var, smoothed = filter_readout(zs, lm, index.readout(0), smooth=smooth)
    step = step_report(model.state_space(), grid.dt, how, smoothed)
    if progress is not None:
        progress(len(channel))
    return grid.gather(mean), np.sqrt(np.maximum(grid.gather(var), 0.0)), step, grid


def _yaw_is_heading(yaw):
    yaw = np.asarray(yaw)
    return bool(yaw.size > 1 and np.ptp(yaw) > 0 and np.any(yaw != 0))


def _attitude_observability(log, ref):
    """Per axis: 'attitude' (reference + still samples), 'still' (still samples only) or None."""
    att = log.attitude[ref]
    heading = _yaw_is_heading(att["yaw"])
    still = bool(log.still_segments)
    how = {
        "x": "attitude",
        "y": "attitude",
        "z": "attitude" if heading else ("still" if still else None),
    }
    why = {
        "x": f"observable: roll/pitch from {ref}" + (" and still segments" if still else ""),
        "y": f"observable: roll/pitch from {ref}" + (" and still segments" if still else ""),
    }
    if heading:
        why["z"] = f"observable: heading from {ref}.yaw" + (" and still segments" if still else "")
    elif still:
        why["z"] = (
            f"{ref}.yaw is constant or zero (no heading reference): yaw drift estimated "
            f"on still segments only, predicted elsewhere"
        )
    else:
        why["z"] = (
            f"NOT observable: {ref}.yaw is constant or zero (no heading reference) and "
            f"there is no still segment; z is not corrected"
        )
    return how, why


# --------------------------------------------------------------------------- the job


def _resolve_models(log, models, fit, average, source, segment, ref, warnings):
    """SourceChoice: the given models, or fitted from ``source`` (:func:`resolve_source`)."""
    if models is not None:
        if not isinstance(models, ModelSet):
            models = load_models(models)
        return SourceChoice(models, {"source": "model", "reason": "models given"})
    if fit is None:
        raise InputError("give a model file (models=...) or fit='auto'/a fit method")
    return resolve_source(
        log,
        fit=fit,
        average=average,
        source=source,
        segment=segment,
        reference=ref or "auto",
        warnings=warnings,
    )


def correct_log(
    path: str | os.PathLike,
    *,
    models: ModelSet | str | os.PathLike | None = None,
    fit: str | None = "gm",
    average: int = 1,
    reference: str = "auto",
    causal: bool = False,
    progress: bool = False,
    source: str = "auto",
    segment: tuple[float, float] | str | None = None,
    validate: bool = True,
    temperature: str = "off",
) -> CorrectionResult:
    """Correct the gyro channels of one log.

    Parameters
    ----------
    path : str or path-like
        DataFlash ``.bin``/``.log`` or telemetry ``.tlog`` (recognised by
        content). Never modified.
    models : ModelSet, str or path-like, optional
        Drift models by channel (a ``driftkf-models`` file, or one
        ``driftkf-model`` for all channels). By default they are fitted on
        the log's own still segments with method ``fit``.
    fit : {"auto", "gm", "noise", "offset", "arima", "wavelet-ar"}
        Fit method when ``models`` is not given.
    average : int
        Block averaging of the fit (model step ``average / fs``).
    reference : {"auto", "none", "ATT", "AHR2", "ATTITUDE"}
    causal : bool
        Give the filtered drift (each estimate uses only the samples up to
        it: what an on-board estimator has). By default the RTS-smoothed
        drift (each estimate uses the whole log: the best offline estimate),
        except where the smoother's memory would exceed
        ``driftkf.kalman.SMOOTHER_MEMORY_LIMIT`` (then the filter,
        reported per channel in ``step["estimate"]``).
    progress : bool
        Show a tqdm progress bar.
    source : {"auto", "still", "segment", "inflight"}
        Where the models' parameters come from when ``models`` is not given
        (:func:`driftkf.correction._inflight.resolve_source`): ``auto`` uses
        the still segments when long enough for ``fit``, else identifies the
        model in flight from the attitude reference.
    segment : (t0, t1) or "T0:T1", optional
        Still interval (s) to fit on (``source="segment"``).
    validate : bool
        Run the out-of-sample validation (:mod:`driftkf.correction._validation`, horizons
        10 and 30 s) of the method against raw, offset and ekf: ``result.validation``, the
        headline ``metrics`` of ``summary.json``. With ``fit="auto"`` the method is chosen by
        that validation's inner test on the data before its first origin (per sensor; a
        baseline may win, and is then what the correction applies).
    temperature : {"off", "auto", "on"}
        The thermal term ``c(T)`` of each channel's drift
        (:mod:`driftkf.correction._thermal_term`): ``off`` (default) today's correction;
        ``auto`` where the held-out evidence on the log keeps it; ``on`` on every channel
        (an error without a usable temperature).

    Returns
    -------
    CorrectionResult

    Raises
    ------
    LogError
        No gyro channel, or nothing to estimate the drift from.
    ModelError
        No model can be fitted from the log (no still segment long enough and no
        in-flight identification possible; the message lists what would work).
    StepError
        A model's step cannot be reconciled with the log's.
    InputError
        Bad arguments or model file.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no such file: {path}")
    # read
    digest = sha256_file(path)
    log = load_log_input(path)
    warnings = list(log.warnings)
    if models is None:
        drop_short_for_fit(log, fit, average, warnings)
        declare_still(log, segment)
    # choose the mode, and the models
    mode, ref, reason = _choose_mode(log, reference, warnings, prior=models is not None)
    by_validation = validate and models is None and fit == "auto"
    choice, baseline_for, (vres, vreason) = _choose_models(
        log, models, fit, average, source, segment, ref, warnings, by_validation
    )
    modelset = choice.models
    _check_models_cover(log, modelset, choice.unobservable)
    how, observability = _observability(log, mode, ref)
    thermal = thermal_terms(log, mode, ref, temperature)
    # estimate: the filter runs on gyro - c(T) where the thermal term is used
    filtered = thermal.log_without(log) if thermal is not None else log
    job = _EstimateJob(filtered, mode, ref, modelset, not causal, path, choice.r_ref, how)
    channels = _estimate_channels(job, log, progress, warnings)
    if thermal is not None:
        channels = thermal.applied_to(channels)  # drift = c(T) + s
    for imu_name, method in baseline_for.items():
        channels = _apply_baseline(channels, log, imu_name, method, vres)
    warnings.extend(nonfinite_warnings(channels))
    warnings.extend(_implausible_drift_warnings(channels))
    if validate:
        method = "auto" if by_validation else ("model" if models is not None else fit)
        validation, vreason, sentence = _validation_report(
            log, channels, method, modelset, vres, vreason
        )
        if thermal is not None:  # out-of-sample: thermal+<method> against <method>
            thermal = thermal.with_validation(
                heldout_comparison(log, method, thermal.setting, modelset)
            )
    else:
        validation, vreason = None, "not run (--no-validate)"
        sentence = drift_sentence(channels, [], None, None)
    # round to the stored type, then the metrics on the values as stored
    channels, copy = round_to_stored(path, channels, log)
    segments = list(log.still_segments)
    metrics, notes = in_sample_metrics(channels, segments, log)
    # listed as before the stages were in line: the metrics' notes, then the copy's
    warnings.extend(n for n in dict.fromkeys(notes) if n not in warnings)
    if copy.note:
        warnings.append(copy.note)
    return CorrectionResult(
        path,
        digest,
        log.format,
        mode,
        reason,
        ref,
        channels,
        modelset,
        segments,
        observability,
        metrics=metrics,
        warnings=warnings,
        log=log,
        source=choice.info,
        validation=validation,
        validation_reason=vreason,
        sentence=sentence,
        copy=copy,
        thermal=thermal,
    )


def _choose_models(log, models, fit, average, source, segment, ref, warnings, by_validation):
    """(SourceChoice, {sensor: baseline method}, (validation result, reason it failed)).

    ``by_validation`` (``fit="auto"`` with validation): each sensor's method is the one the
    validation's inner test chose; otherwise, or when that validation cannot run, the
    models given or fitted by :func:`_resolve_models`.
    """
    vres = vreason = None
    if by_validation:
        vres, vreason = headline_validation(log, "auto")
        if vreason is None:
            choice, baseline_for = _models_for_choice(
                log, vres.chosen, average, source, segment, ref, warnings
            )
            return choice, baseline_for, (vres, vreason)
        warnings.append(
            f"--fit auto could not choose by validation ({vreason}); chose by "
            f"the forecast test on the still segment (without one: in flight, by AIC, or "
            f"the offset alone on a short flight) instead"
        )
    choice = _resolve_models(log, models, fit, average, source, segment, ref, warnings)
    return choice, {}, (vres, vreason)


def _observability(log, mode, ref):
    """(per axis what observes it in attitude mode or None, the report per sensor)."""
    if mode == "still":
        return None, {
            imu.name: {ax: "measured on still segments" for ax in "xyz"} for imu in log.imus
        }
    how, why = _attitude_observability(log, ref)
    return how, {imu.name: why for imu in log.imus}


def _validation_report(log, channels, method, modelset, vres, vreason):
    """(validation summary or None, why there is none, the drift sentence) of the estimate.

    ``vres``/``vreason``: the validation run to choose the models (``auto``); when it gave
    no result (``vres`` None) the validation is run here.
    """
    if vres is None:
        vres, vreason = headline_validation(log, method, models=modelset)
    comparisons = [] if vreason else compare_with_baselines(vres, method)
    validation = None if vreason else validation_summary(vres, method, comparisons)
    sentence = drift_sentence(channels, comparisons, method, None if vreason else vres)
    return validation, vreason, sentence


def _check_models_cover(log: LogInput, modelset: ModelSet, unobservable) -> None:
    """InputError unless every gyro channel has a model (or is unobservable)."""
    missing = [
        c.name
        for imu in log.imus
        for c in imu.gyro
        if modelset.for_channel(c.name) is None and c.name not in unobservable
    ]
    if missing:
        raise InputError(
            f"the model file has no model for {', '.join(missing)} (and no '*' "
            f"model for any channel)"
        )


def _implausible_drift_warnings(channels) -> list:
    out = []
    for c in channels:
        big = np.abs(c.drift) > IMPLAUSIBLE_DRIFT
        if big.any():
            out.append(
                f"{c.name}: drift estimate reaches {np.max(np.abs(c.drift)):.3g} rad/s "
                f"(> {IMPLAUSIBLE_DRIFT} rad/s) on {_share(big)} of the samples: "
                f"implausible for gyro drift; the gyro and the reference disagree "
                f"(sensor orientation, scale factor or the reference itself?)"
            )
    return out


def _estimate_channels(job, log: LogInput, progress: bool, warnings: list) -> list:
    """ChannelCorrection per gyro channel of every sensor (the estimate, before rounding).

    ``log``: the log as read (the channels' ``raw``); ``job.log`` is what the filter runs
    on (the same, or with the thermal term removed).
    """
    total = sum(len(c) for imu in log.imus for c in imu.gyro)
    bar = _progress_bar(total, progress, os.path.basename(job.path))
    try:
        estimates = _estimate_all(job, bar)
    finally:
        if bar is not None:
            bar.close()
    channels = []
    for imu, (per_channel, imu_warnings) in zip(log.imus, estimates, strict=True):
        warnings.extend(imu_warnings)
        for ch, (drift, std, observable, step, grid) in zip(imu.gyro, per_channel, strict=True):
            channels.append(
                ChannelCorrection(
                    name=ch.name,
                    imu=imu.name,
                    axis=ch.axis,
                    times=ch.times,
                    raw=ch.values,
                    drift=drift,
                    drift_std=std,
                    observable=observable,
                    step=step,
                    grid=grid,
                    source=tuple(ch.source),
                    rows=ch.rows,
                )
            )
    return channels


def _models_for_choice(log, chosen, average, source, segment, ref, warnings):
    """Models for the per-sensor choices of ``auto`` (and which sensors take a baseline).

    Each chosen model is fitted as ``--fit`` would fit it (:func:`_resolve_models`, from the
    same source); a sensor whose choice is a baseline (raw, offset, ekf) still gets a ``gm``
    model, so the filter runs, and its drift is then replaced by the baseline's.
    """
    per_method, selection, baseline_for = {}, {}, {}
    for imu in log.imus:
        choice = chosen.get(imu.name, {})
        method = choice.get("chosen")
        selection[imu.name] = choice
        if method in BASELINES:
            baseline_for[imu.name] = method
            method = "gm"
        elif method not in FIT_METHODS or method == "auto":
            if method is not None:
                warnings.append(
                    f"{imu.name}: validation chose {method}, which the log fit does "
                    f"not offer; gm is used"
                )
            method = "gm"
        per_method.setdefault(method, []).append(imu.name)
    fitted, info, unobservable, r_ref = {}, {}, set(), {}
    for method, imus in per_method.items():
        c = _resolve_models(log, None, method, average, source, segment, ref, warnings)
        names = {ch.name for imu in log.imus if imu.name in imus for ch in imu.gyro}
        fitted.update({k: m for k, m in c.models.models.items() if k in names})
        r_ref.update({k: v for k, v in c.r_ref.items() if k in imus})
        unobservable |= set(c.unobservable) & names
        info[method] = dict(c.info, imus=imus)
    provenance = {
        "log": os.path.abspath(log.path),
        "method": "auto",
        "selection": {"by": "validation before the first origin", **selection},
    }
    source_info = {
        "source": "auto by validation",
        "reason": "per sensor: "
        + "; ".join(
            f"{', '.join(v['imus'])}: {m} ({v.get('source', '')})" for m, v in info.items()
        ),
        "fits": info,
    }
    return SourceChoice(
        ModelSet(fitted, provenance), source_info, r_ref, unobservable
    ), baseline_for


def _apply_baseline(channels, log, imu_name, method, vres):
    """The channels with sensor ``imu_name``'s drift replaced by the baseline ``auto`` chose."""
    out = []
    for c in channels:
        if c.imu == imu_name:
            k = "xyz".index(c.axis)
            if method == "raw":
                drift = np.zeros_like(c.raw)
            elif method == "offset":
                drift = np.full_like(c.raw, vres.offsets[imu_name][k])
            else:
                drift = ekf_bias_series(log, imu_name, c.times)[:, k]
            c = dataclasses.replace(
                c,
                drift=drift,
                drift_std=np.full_like(c.raw, np.nan),
                step=dict(c.step, estimate=f"baseline {method} (chosen by validation)"),
            )
            if c.thermal is not None and c.thermal.get("used"):
                c = dataclasses.replace(
                    c,
                    thermal=dict(c.thermal, used=False, reason="validation chose a baseline here"),
                )
        out.append(c)
    return out


def _share(mask):
    """``k of n (p%)``: a share that never reads "0%" when some samples are in it."""
    k, n = int(np.count_nonzero(mask)), int(np.size(mask))
    pct = 100.0 * k / max(n, 1)
    return f"{k} of {n} ({pct:.2g}%)" if pct < 1 else f"{k} of {n} ({pct:.0f}%)"


#: Sensors are estimated in parallel (forked processes, one per sensor, at most
#: the number of CPUs) when a log has this many gyro samples or more.
PARALLEL_MIN_SAMPLES = 1_000_000


@dataclass(frozen=True)
class _EstimateJob:
    """What every sensor's estimate needs (inherited by forked workers, never pickled)."""

    log: LogInput
    mode: str
    ref: str | None
    models: ModelSet
    smooth: bool
    path: str
    r_ref: dict
    how: dict | None  # attitude mode: per axis, what observes it (_attitude_observability)


def _estimate_imu(job, k):
    """Drift estimates of sensor ``k``: ([(drift, std, observable, step, grid)] per axis,
    warnings)."""
    log, imu = job.log, job.log.imus[k]
    models, smooth, segs = job.models, job.smooth, log.still_segments
    out, warnings = [], []

    def done(drift, std, observable, step, grid):
        out.append(
            (
                np.asarray(drift, dtype=np.float64),
                np.asarray(std, dtype=np.float64),
                observable,
                step if step is not None else {},
                grid.report if grid is not None else {},
            )
        )
        if grid is not None:
            warnings.extend(f"{ch.name}: {w}" for w in grid.warnings)

    if job.mode == "still":
        for ch in imu.gyro:
            if models.for_channel(ch.name) is None:  # no model could be fitted: not corrected
                done(np.zeros(len(ch)), np.full(len(ch), np.nan), False, None, None)
                continue
            drift, std, step, grid = _filter_still(
                ch, models.for_channel(ch.name), segs, None, smooth
            )
            done(drift, std, True, step, grid)
        return out, warnings
    how, ref = job.how, job.ref
    att = log.attitude[ref]
    q_ref = euler_to_quat(
        att["roll"],
        att["pitch"],
        att["yaw"] if how["z"] == "attitude" else np.zeros_like(att["yaw"]),
    )
    times = imu.gyro[0].times
    t_fixed = place_on_grid(times).times  # corrupt stamps repaired (see _timegrid)
    gyro = bridge_nonfinite(t_fixed, np.stack([c.values for c in imu.gyro], axis=1))
    if not bool(np.all(np.diff(t_fixed) > 0)):
        warnings.append(
            f"{imu.name}: duplicate timestamps; attitude-mode integration "
            f"uses them in logging order"
        )
    t_ref, z = drift_measurements(t_fixed, gyro, att["t"], q_ref, segs)
    if t_ref.size < 2:
        raise LogError(f"{job.path}: {ref} does not overlap {imu.name}'s samples")
    r_att = estimate_reference_noise(z)
    # an in-flight fit estimated the reference noise with the drift model: use it
    fitted = (job.r_ref or {}).get(imu.name, {})
    r_att = np.array([fitted.get(ch.axis, r_att[i]) for i, ch in enumerate(imu.gyro)])
    for i, ch in enumerate(imu.gyro):
        if how[ch.axis] is None or models.for_channel(ch.name) is None:
            done(np.zeros(len(ch)), np.full(len(ch), np.nan), False, None, None)
        elif how[ch.axis] == "still":
            drift, std, step, grid = _filter_still(
                ch, models.for_channel(ch.name), segs, None, smooth
            )
            done(drift, std, True, step, grid)
        else:
            drift, std, step, grid = _filter_attitude_axis(
                times,
                t_ref,
                z[:, i],
                float(r_att[i]),
                ch,
                models.for_channel(ch.name),
                segs,
                None,
                smooth,
            )
            done(drift, std, True, step, grid)
    return out, warnings


def _estimate_or_exception(job, k):
    """_estimate_imu in a worker: the exception it raised is returned, to raise it here."""
    try:
        return True, _estimate_imu(job, k)
    except Exception as exc:
        return False, exc


def _estimate_in_workers(job, workers, bar):
    """_estimate_imu of every sensor in forked workers (:func:`driftkf._procpool.run_tasks`,
    the fleet's pool); None for a sensor whose worker was lost (estimated in turn then)."""
    log = job.log

    def tick(k, outcome):
        if bar is not None and outcome.done:
            bar.update(sum(len(c) for c in log.imus[k].gyro))

    # forked: the workers inherit the job (the log's arrays) instead of unpickling it, and
    # the kernels being compiled in the background, once they are (each worker would compile
    # them again otherwise; the first-run notice is written here, not by both workers)
    before_kernel_call(event_forward)
    outcomes = run_tasks(
        functools.partial(_estimate_or_exception, job),
        [(k,) for k in range(len(log.imus))],
        workers,
        resubmit=0,
        on_finish=tick,
        start_method="fork",
    )
    results = []
    for o in outcomes:
        if o.done and not o.error:
            ok, value = o.value
            if not ok:
                raise value
            results.append(value)
        else:
            results.append(None)
    return results


def _estimate_all(job, bar):
    """_estimate_imu for every sensor: in forked processes when that pays, else in turn."""
    log = job.log
    n_imus = len(log.imus)
    total = sum(len(c) for imu in log.imus for c in imu.gyro)
    workers = min(n_imus, os.cpu_count() or 1)
    parallel = (
        workers > 1
        and total >= PARALLEL_MIN_SAMPLES
        and "fork" in multiprocessing.get_all_start_methods()
        and multiprocessing.parent_process() is None
    )
    results = [None] * n_imus
    if parallel:
        with contextlib.suppress(OSError):  # no processes here (sandbox, limits): in turn
            results = _estimate_in_workers(job, workers, bar)
    for k in range(n_imus):
        if results[k] is None:  # in turn: not parallel, or no process could run it
            results[k] = _estimate_imu(job, k)
            if bar is not None:
                bar.update(sum(len(c) for c in log.imus[k].gyro))
    return results


def _progress_bar(total, enabled, desc):
    if not enabled or total <= 0:
        return None
    return tqdm(total=total, desc=f"correct {desc}", unit="sample", unit_scale=True, leave=False)


# ----------------------------------------------------------------------------- metrics


def compute_metrics(result: CorrectionResult) -> dict:
    """Still-segment residuals and Allan deviation, between-IMU RMS, XKF1 agreement.

    The in-sample metrics of ``result`` (:func:`in_sample_metrics`, as ``correct_log``
    computed them); notes on what could not be scored are added to ``result.warnings``
    when not there yet.
    """
    metrics, notes = in_sample_metrics(result.channels, result.still_segments, result.log)
    result.warnings.extend(n for n in dict.fromkeys(notes) if n not in result.warnings)
    return metrics


def in_sample_metrics(channels, segments, log) -> tuple[dict, list]:
    """(metrics, notes): still-segment residuals and Allan deviation, between-IMU RMS and
    agreement with the autopilot's bias estimate, of the channels as given; the notes say
    what could not be scored."""
    metrics: dict[str, dict] = {"still": {}, "allan": {}, "between_imus": {}, "autopilot_bias": {}}
    notes = []
    segs = segments
    longest = max(segs, key=lambda s: s[1] - s[0]) if segs else None
    for c in channels:
        if segs:
            r = still_residuals(_metric_times(c), c.raw, c.corrected, segs)
            if r is not None:
                metrics["still"][c.name] = r
        if longest is not None:
            t = _metric_times(c)
            sel = (t >= longest[0]) & (t <= longest[1]) & np.isfinite(c.raw)
            if sel.sum() >= 8:
                fs = 1.0 / median_step(t[sel])  # nan (no step): an InputError below
                try:
                    taus, before = overlapping_adev(c.raw[sel], fs)
                    _, after = overlapping_adev(c.corrected[sel], fs, taus)
                except InputError as exc:  # e.g. a constant (quantised) still segment
                    notes.append(f"{c.name}: no Allan deviation metric: {exc}")
                    continue
                metrics["allan"][c.name] = {
                    "segment": [float(longest[0]), float(longest[1])],
                    "tau_s": taus.tolist(),
                    "raw": before.tolist(),
                    "corrected": after.tolist(),
                }
    by_imu: dict = {}
    for c in channels:
        by_imu.setdefault(c.imu, {})[c.axis] = c
    imus = list(by_imu)
    for i in range(len(imus)):
        for j in range(i + 1, len(imus)):
            for ax in "xyz":
                a, b = by_imu[imus[i]].get(ax), by_imu[imus[j]].get(ax)
                if a is None or b is None:
                    continue
                r = inter_imu_lowpass_rms(
                    _metric_times(a), a.raw, a.corrected, _metric_times(b), b.raw, b.corrected
                )
                if r is not None:
                    metrics["between_imus"][f"{imus[i]}-{imus[j]}.{ax}"] = r
    for core, bias in log.bias.items() if log is not None else ():
        imu = _imu_for_core(imus, core)
        if imu is None:
            continue
        for k, ax in enumerate("xyz"):
            c = by_imu[imu].get(ax)
            if c is None:
                continue
            if np.ptp(bias["values"][:, k]) == 0:  # a dead estimate (all zeros) is not scored
                notes.append(
                    f"{bias['source']}.G{ax.upper()}: constant (dead) autopilot bias "
                    f"estimate: not scored"
                )
                continue
            r = bias_agreement(_metric_times(c), c.drift, bias["t"], bias["values"][:, k])
            if r is not None:
                r["source"] = bias["source"]
                metrics["autopilot_bias"][c.name] = r
    return metrics, notes


def _metric_times(c):
    """The channel's times with corrupt stamps repaired (as the filter saw them): masks and
    interpolation in the metrics need times in order."""
    return repair_timestamps(c.times)[0]
