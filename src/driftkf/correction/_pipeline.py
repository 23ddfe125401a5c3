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

import math
import os
from dataclasses import dataclass, field

import numpy as np

from .._errors import InputError, LogError
from .._procpool import exit_with_parent
from ..logio._timestamps import repair_timestamps
from ..models._modelset import ModelSet, load_models, sha256_file
from ._attitude_ref import drift_measurements, estimate_reference_noise, euler_to_quat
from ._drift_filter import (
    ATTITUDE_MIN_GYRO_HZ,
    _r_white,
    _still_mask,
    _white_variance_on_still,
    attitude_axis_filter,
    plan_step,
    run_readout,
    still_model,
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
from ._log_input import imu_for_core as _imu_for_core
from ._log_input import load_log_input
from ._metrics import bias_agreement, inter_imu_lowpass_rms, overlapping_adev, still_residuals
from ._robust import (
    bridge_nonfinite,
    count_nonfinite,
    drop_short_for_fit,
    finite_or_nan,
    nonfinite_warnings,
)
from ._timegrid import place_on_grid
from ._validation import (
    BASELINES,
    compare_with_baselines,
    drift_sentence,
    ekf_bias_series,
    headline_validation,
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

MODES = ("still", "attitude")
REFERENCES = ("auto", "none", "ATT", "AHR2", "ATTITUDE", "vehicle_attitude")

#: ``auto`` picks the attitude mode when the vehicle moves for more than this
#: fraction of the log (and an attitude reference is logged).
MOVING_FRACTION_FOR_ATTITUDE = 0.5

#: A drift estimate larger than this (rad/s, about 3 deg/s) is reported as
#: implausible: the gyro and the reference disagree for another reason
#: (sensor orientation, scale factor, a wrong reference).
IMPLAUSIBLE_DRIFT = 0.05


@dataclass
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

    @property
    def corrected(self):
        return self.raw - self.drift


@dataclass
class CorrectionResult:
    """Everything :func:`correct_log` found and computed (see :meth:`summary`)."""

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

    def channel(self, name):
        for c in self.channels:
            if c.name == name:
                return c
        raise KeyError(name)

    def summary(self):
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
                }
                for c in self.channels
            },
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
    plan = plan_step(model.state_space(), grid.dt)
    mask = _still_mask(grid.times, segments)
    values = finite_or_nan(channel.values)
    z = np.where(mask, values, np.nan)
    r = _r_white(channel)
    if not plan.R > 0:
        # A model without a white part (ARIMA, wavelet-AR) describes the whole
        # signal as drift; the gyro's own white noise is then estimated from
        # the still samples, so the filter does not copy every sample into
        # the drift.
        r += _white_variance_on_still(values, mask)
    mean, var, smoothed = run_readout(still_model(plan, r), grid.scatter(z), smooth=smooth)
    plan.estimate = "smoother" if smoothed else "filter"
    if progress is not None:
        progress(len(channel))
    return grid.gather(mean), np.sqrt(np.maximum(grid.gather(var), 0.0)), plan, grid


def _filter_attitude_axis(times, t_ref, z_ref, r_att, channel, model, segments, progress, smooth):
    grid = place_on_grid(times)
    plan, m, zs = attitude_axis_filter(grid, times, t_ref, z_ref, r_att, channel, model, segments)
    mean, var, smoothed = run_readout(m, zs, smooth=smooth)
    plan.estimate = "smoother" if smoothed else "filter"
    if progress is not None:
        progress(len(channel))
    return grid.gather(mean), np.sqrt(np.maximum(grid.gather(var), 0.0)), plan, grid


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
    path,
    *,
    models=None,
    fit="gm",
    average=1,
    reference="auto",
    causal=False,
    progress=False,
    source="auto",
    segment=None,
    validate=True,
):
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
        ``driftkf.correction._kalman_backend.SMOOTHER_MEMORY_LIMIT`` (then the filter,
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
    smooth = not causal
    digest = sha256_file(path)
    log = load_log_input(path)
    warnings = list(log.warnings)
    if models is None:
        drop_short_for_fit(log, fit, average, warnings)
        declare_still(log, segment)
    mode, ref, reason = _choose_mode(log, reference, warnings, prior=models is not None)
    vres = vreason = None
    baseline_for, choice = {}, None
    if validate and models is None and fit == "auto":
        vres, vreason = headline_validation(log, "auto")
        if vreason is None:
            choice, baseline_for = _models_for_choice(
                log, vres.chosen, average, source, segment, ref, warnings
            )
        else:
            warnings.append(
                f"--fit auto could not choose by validation ({vreason}); chose by "
                f"the forecast test on the still segment instead"
            )
    if choice is None:
        choice = _resolve_models(log, models, fit, average, source, segment, ref, warnings)
    modelset = choice.models
    missing = [
        c.name
        for imu in log.imus
        for c in imu.gyro
        if modelset.for_channel(c.name) is None and c.name not in choice.unobservable
    ]
    if missing:
        raise InputError(
            f"the model file has no model for {', '.join(missing)} (and no '*' "
            f"model for any channel)"
        )
    total = sum(len(c) for imu in log.imus for c in imu.gyro)
    job = {
        "log": log,
        "mode": mode,
        "ref": ref,
        "models": modelset,
        "smooth": smooth,
        "path": path,
        "r_ref": choice.r_ref,
    }
    if mode == "still":
        observability = {
            imu.name: {ax: "measured on still segments" for ax in "xyz"} for imu in log.imus
        }
    else:
        job["how"], why = _attitude_observability(log, ref)
        observability = {imu.name: why for imu in log.imus}
    bar = _progress_bar(total, progress, os.path.basename(path))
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
    for imu_name, method in baseline_for.items():
        _apply_baseline(channels, log, imu_name, method, vres)
    warnings.extend(nonfinite_warnings(channels))
    for c in channels:
        big = np.abs(c.drift) > IMPLAUSIBLE_DRIFT
        if big.any():
            warnings.append(
                f"{c.name}: drift estimate reaches {np.max(np.abs(c.drift)):.3g} rad/s "
                f"(> {IMPLAUSIBLE_DRIFT} rad/s) on {_share(big)} of the samples: "
                f"implausible for gyro drift; the gyro and the reference disagree "
                f"(sensor orientation, scale factor or the reference itself?)"
            )
    result = CorrectionResult(
        path,
        digest,
        log.format,
        mode,
        reason,
        ref,
        channels,
        modelset,
        list(log.still_segments),
        observability,
        warnings=warnings,
        log=log,
        source=choice.info,
    )
    result.metrics = compute_metrics(result)
    if validate:
        method = (
            "auto"
            if (models is None and fit == "auto")
            else ("model" if models is not None else fit)
        )
        if vres is None:
            vres, vreason = headline_validation(log, method, models=modelset)
        comparisons = [] if vreason else compare_with_baselines(vres, method)
        result.validation = None if vreason else validation_summary(vres, method, comparisons)
        result.validation_reason = vreason
        result.sentence = drift_sentence(channels, comparisons, method, None if vreason else vres)
    else:
        result.validation_reason = "not run (--no-validate)"
        result.sentence = drift_sentence(channels, [], None, None)
    return result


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
    """Replace the drift of sensor ``imu_name`` by the baseline ``auto`` chose for it."""
    for c in channels:
        if c.imu != imu_name:
            continue
        k = "xyz".index(c.axis)
        if method == "raw":
            drift = np.zeros_like(c.raw)
        elif method == "offset":
            drift = np.full_like(c.raw, vres.offsets[imu_name][k])
        else:
            drift = ekf_bias_series(log, imu_name, c.times)[:, k]
        c.drift = drift
        c.drift_std = np.full_like(c.raw, np.nan)
        c.step = dict(c.step, estimate=f"baseline {method} (chosen by validation)")


def _share(mask):
    """``k of n (p%)``: a share that never reads "0%" when some samples are in it."""
    k, n = int(np.count_nonzero(mask)), int(np.size(mask))
    pct = 100.0 * k / max(n, 1)
    return f"{k} of {n} ({pct:.2g}%)" if pct < 1 else f"{k} of {n} ({pct:.0f}%)"


#: Sensors are estimated in parallel (forked processes, one per sensor, at most
#: the number of CPUs) when a log has this many gyro samples or more.
PARALLEL_MIN_SAMPLES = 1_000_000

_FORK_JOB = None


def _estimate_imu(job, k):
    """Drift estimates of sensor ``k``: ([(drift, std, observable, step, grid)] per axis,
    warnings)."""
    log, imu = job["log"], job["log"].imus[k]
    models, smooth, segs = job["models"], job["smooth"], log.still_segments
    out, warnings = [], []

    def done(drift, std, observable, plan, grid):
        out.append(
            (
                np.asarray(drift, dtype=np.float64),
                np.asarray(std, dtype=np.float64),
                observable,
                plan.to_dict() if plan is not None else {},
                grid.report if grid is not None else {},
            )
        )
        if grid is not None:
            warnings.extend(f"{ch.name}: {w}" for w in grid.warnings)

    if job["mode"] == "still":
        for ch in imu.gyro:
            if models.for_channel(ch.name) is None:  # no model could be fitted: not corrected
                done(np.zeros(len(ch)), np.full(len(ch), np.nan), False, None, None)
                continue
            drift, std, plan, grid = _filter_still(
                ch, models.for_channel(ch.name), segs, None, smooth
            )
            done(drift, std, True, plan, grid)
        return out, warnings
    how, ref = job["how"], job["ref"]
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
        raise LogError(f"{job['path']}: {ref} does not overlap {imu.name}'s samples")
    r_att = estimate_reference_noise(z)
    # an in-flight fit estimated the reference noise with the drift model: use it
    fitted = job.get("r_ref", {}).get(imu.name, {})
    r_att = np.array([fitted.get(ch.axis, r_att[i]) for i, ch in enumerate(imu.gyro)])
    for i, ch in enumerate(imu.gyro):
        if how[ch.axis] is None or models.for_channel(ch.name) is None:
            done(np.zeros(len(ch)), np.full(len(ch), np.nan), False, None, None)
        elif how[ch.axis] == "still":
            drift, std, plan, grid = _filter_still(
                ch, models.for_channel(ch.name), segs, None, smooth
            )
            done(drift, std, True, plan, grid)
        else:
            drift, std, plan, grid = _filter_attitude_axis(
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
            done(drift, std, True, plan, grid)
    return out, warnings


def _estimate_in_child(k):
    return _estimate_imu(_FORK_JOB, k)


def _estimate_all(job, bar):
    """_estimate_imu for every sensor: in forked processes when that pays, else in turn."""
    global _FORK_JOB
    import multiprocessing

    log = job["log"]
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
        from concurrent.futures import ProcessPoolExecutor, as_completed

        _FORK_JOB = job
        try:
            # exit_with_parent: a killed parent must not leave these children running
            with ProcessPoolExecutor(
                max_workers=workers,
                mp_context=multiprocessing.get_context("fork"),
                initializer=exit_with_parent,
                initargs=(os.getpid(),),
            ) as pool:
                futures = {pool.submit(_estimate_in_child, k): k for k in range(n_imus)}
                for fut in as_completed(futures):
                    k = futures[fut]
                    results[k] = fut.result()
                    if bar is not None:
                        bar.update(sum(len(c) for c in log.imus[k].gyro))
            return results
        except (OSError, RuntimeError):  # no processes here (sandbox, limits): in turn
            pass
        finally:
            _FORK_JOB = None
    for k in range(n_imus):
        results[k] = _estimate_imu(job, k)
        if bar is not None:
            bar.update(sum(len(c) for c in log.imus[k].gyro))
    return results


def _progress_bar(total, enabled, desc):
    if not enabled or total <= 0:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=f"correct {desc}", unit="sample", unit_scale=True, leave=False)


# ----------------------------------------------------------------------------- metrics


def compute_metrics(result):
    """Still-segment residuals and Allan deviation, between-IMU RMS, XKF1 agreement."""
    metrics = {"still": {}, "allan": {}, "between_imus": {}, "autopilot_bias": {}}
    segs = result.still_segments
    longest = max(segs, key=lambda s: s[1] - s[0]) if segs else None
    for c in result.channels:
        if segs:
            r = still_residuals(_metric_times(c), c.raw, c.corrected, segs)
            if r is not None:
                metrics["still"][c.name] = r
        if longest is not None:
            t = _metric_times(c)
            sel = (t >= longest[0]) & (t <= longest[1]) & np.isfinite(c.raw)
            if sel.sum() >= 8:
                fs = 1.0 / float(np.median(np.diff(t[sel])))
                try:
                    taus, before = overlapping_adev(c.raw[sel], fs)
                    _, after = overlapping_adev(c.corrected[sel], fs, taus)
                except InputError as exc:  # e.g. a constant (quantised) still segment
                    note = f"{c.name}: no Allan deviation metric: {exc}"
                    if note not in result.warnings:  # metrics are recomputed after writing
                        result.warnings.append(note)
                    continue
                metrics["allan"][c.name] = {
                    "segment": [float(longest[0]), float(longest[1])],
                    "tau_s": taus.tolist(),
                    "raw": before.tolist(),
                    "corrected": after.tolist(),
                }
    by_imu = {}
    for c in result.channels:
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
    log = result.log
    for core, bias in log.bias.items() if log is not None else ():
        imu = _imu_for_core(imus, core)
        if imu is None:
            continue
        for k, ax in enumerate("xyz"):
            c = by_imu[imu].get(ax)
            if c is None:
                continue
            if np.ptp(bias["values"][:, k]) == 0:  # a dead estimate (all zeros) is not scored
                note = (
                    f"{bias['source']}.G{ax.upper()}: constant (dead) autopilot bias "
                    f"estimate: not scored"
                )
                if note not in result.warnings:
                    result.warnings.append(note)
                continue
            r = bias_agreement(_metric_times(c), c.drift, bias["t"], bias["values"][:, k])
            if r is not None:
                r["source"] = bias["source"]
                metrics["autopilot_bias"][c.name] = r
    return metrics


def _metric_times(c):
    """The channel's times with corrupt stamps repaired (as the filter saw them): masks and
    interpolation in the metrics need times in order."""
    return repair_timestamps(c.times)[0]
