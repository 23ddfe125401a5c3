"""A fleet model: one noise model per IMU channel fitted on the still segments of many logs.

A vehicle's gyro drifts the same way flight after flight, but each flight
only has a few tens of seconds of still data, too little to see the slow
terms. :func:`fit_pooled` pools the still segments of many logs per channel
group and fits one white noise + Gauss-Markov model (GMWM,
:class:`driftkf.models.NoiseSum`) per group on the pooled Haar wavelet
variance.

The segments are never concatenated: a join would put a step (the turn-on
bias changes from flight to flight) and a time jump into the series. Instead
:func:`pooled_wavelet_variance` computes the wavelet coefficients inside each
segment only (no coefficient straddles a join), and pools them: at level j
the pooled variance is the mean of the squared coefficients of all segments,
``sum_s M_js nu_js / sum_s M_js`` (``M_js`` coefficients of segment s), with
``sum_s edf_js`` degrees of freedom (independent segments). The Haar
coefficients do not see a constant, so each segment's own bias drops out.

Groups (``group=``):

``channel`` (default)
    By channel name (``IMU[0].GyrX`` of every log): the same IMU instance
    and axis of one vehicle type, what ``driftkf correct --model`` looks up.
``axis``
    Every IMU instance's axis together (all ``GyrX``): for vehicles whose
    IMUs are the same part. The file then holds the axis model under each
    channel name seen.

Only segments logged at the group's rate (within 1 %) are pooled; the
others are reported as excluded.

References
----------
.. [1] D. B. Percival, "On estimation of the wavelet variance", Biometrika
   82(3), 1995 (edf of the wavelet variance).
.. [2] S. Guerrier et al., "Wavelet-variance-based estimation for composite
   stochastic processes", JASA 108, 2013 (GMWM).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from ._errors import InputError, ModelError
from .allan import WaveletVariance, chi2_interval, wavelet_variance
from .correction._log_fit import nominal_fs
from .correction._log_input import load_log_input
from .models import NoiseSum
from .models._gmwm import fit_gmwm_wv
from .models._modelset import ModelSet

if TYPE_CHECKING:
    from .allan import WaveletVariance
    from .models._modelset import ModelSet


__all__ = [
    "pooled_wavelet_variance",
    "fit_pooled",
    "PooledSegment",
    "POOL_GROUPS",
    "MIN_SEGMENT_SAMPLES",
]

POOL_GROUPS = ("channel", "axis")

#: A still segment shorter than this (samples at the model step) is not pooled.
MIN_SEGMENT_SAMPLES = 16

#: Relative rate difference above which a segment is not pooled with its group.
RATE_TOLERANCE = 0.01


@dataclass
class PooledSegment:
    """One still segment of one channel of one log, as pooled."""

    log: str
    channel: str
    t0: float
    t1: float
    values: np.ndarray = field(repr=False)
    fs: float

    @property
    def seconds(self) -> float:
        return self.values.size / self.fs


def pooled_wavelet_variance(
    segments: Sequence[npt.ArrayLike], fs: float, *, alpha: float = 0.05
) -> WaveletVariance:
    """Haar wavelet variance pooled over independent segments of one process.

    Parameters
    ----------
    segments : sequence of array_like
        Rate series (rad/s) sampled at ``fs``, each at least 4 samples; never
        joined.
    fs : float
        Sample rate (Hz) of every segment.
    alpha : float
        One minus the confidence level of the intervals.

    Returns
    -------
    WaveletVariance
        Levels 1..J with J the largest level of the longest segment's
        default; level j pools the segments long enough to have it.
        ``n`` is the total number of samples.

    Raises
    ------
    InputError
        No segment, or a bad one.
    """
    segs = [np.asarray(s, dtype=np.float64) for s in segments]
    if not segs:
        raise InputError("no segment to pool")
    per = [
        wavelet_variance(s, fs, levels=max(int(math.floor(math.log2(s.size))) - 1, 1)) for s in segs
    ]
    n_levels = max(w.levels.size for w in per)
    js = np.arange(1, n_levels + 1)
    weighted = np.zeros(n_levels)
    n_coef = np.zeros(n_levels, dtype=np.int64)
    edf = np.zeros(n_levels)
    for w in per:
        k = w.levels.size
        weighted[:k] += w.n_coef * w.variance
        n_coef[:k] += w.n_coef
        edf[:k] += w.edf
    var = weighted / n_coef
    lo, hi = chi2_interval(var, edf, alpha)
    return WaveletVariance(
        js,
        2.0**js / float(fs),
        var,
        lo,
        hi,
        edf,
        n_coef,
        False,
        None,
        float(fs),
        int(sum(s.size for s in segs)),
        float(alpha),
    )


def _block_average(values, average):
    n = values.size // average
    return values[: n * average].reshape(n, average).mean(axis=1)


def _group_key(channel, group):
    if group == "channel":
        return channel.name
    return channel.name.rsplit(".", 1)[-1] if "." in channel.name else channel.axis


def _collect(paths, group, average, channels, report):
    """{group key: [PooledSegment]} over every still segment of every log."""
    groups = {}
    for path in paths:
        log = load_log_input(os.fspath(path))
        if not log.still_segments:
            report["logs_without_still"].append(os.fspath(path))
            continue
        for imu in log.imus:
            for ch in imu.gyro:
                if channels and ch.name not in channels and imu.name not in channels:
                    continue
                # the log's nominal rate, as a single-log fit uses (a model runs on its log)
                fs_log = nominal_fs(ch)
                for a, b in log.still_segments:
                    sel = (ch.times >= a) & (ch.times <= b) & np.isfinite(ch.values)
                    if sel.sum() < 2:
                        continue
                    fs = fs_log / average
                    values = _block_average(ch.values[sel], average)
                    if values.size < MIN_SEGMENT_SAMPLES:
                        report["short_segments"] += 1
                        continue
                    groups.setdefault(_group_key(ch, group), []).append(
                        PooledSegment(os.fspath(path), ch.name, float(a), float(b), values, fs)
                    )
    return groups


def _fit_group(key, segs, average, report):
    fs = float(np.median([s.fs for s in segs]))
    keep = [s for s in segs if abs(s.fs / fs - 1.0) <= RATE_TOLERANCE]
    for s in segs:
        if s not in keep:
            report["excluded"].append(
                {
                    "group": key,
                    "log": s.log,
                    "channel": s.channel,
                    "reason": f"logged at {s.fs:.4g} Hz, the group at {fs:.4g} Hz",
                }
            )
    n_total = sum(s.values.size for s in keep)
    if n_total < 64:
        raise ModelError(
            f"{key}: {n_total} pooled still samples "
            f"({n_total / fs:.1f} s); a GMWM noise model needs at least 64"
        )
    wv = pooled_wavelet_variance([s.values - s.values.mean() for s in keep], fs)
    res = fit_gmwm_wv(wv, ["white-noise", "gauss-markov"])
    all_values = np.concatenate([s.values for s in keep])  # for the moments only
    model = NoiseSum.from_terms(res.terms, mean=float(all_values.mean()), bias="fit")
    # the bias prior spans the flight-to-flight spread of the turn-on bias, as the
    # single-log fit's level variance spans its segment
    model.level_var_ = float(all_values.var())
    model.n_fit_ = int(all_values.size)
    model.average = int(average)
    model.fs_in_ = fs * average
    model.gmwm_ = res.summary_dict()
    pooled = {
        "seconds": float(sum(s.seconds for s in keep)),
        "samples": int(all_values.size),
        "logs": len({s.log for s in keep}),
        "segments": len(keep),
        "channels": sorted({s.channel for s in keep}),
        "fs": fs,
    }
    return model, pooled


def fit_pooled(
    paths: Sequence[str | os.PathLike[str]],
    *,
    group: str = "channel",
    average: int = 1,
    channels: Sequence[str] | None = None,
    min_logs: int = 1,
) -> ModelSet:
    """Fit one white noise + Gauss-Markov model per channel group from many logs.

    Parameters
    ----------
    paths : sequence of str or path-like
        DataFlash or tlog logs (never modified).
    group : {"channel", "axis"}
        How channels are grouped (see the module docstring).
    average : int
        Block averaging inside each segment (model step ``average / fs``).
    channels : sequence of str, optional
        Only these channels or sensors (``IMU[0]``).
    min_logs : int
        A group needs still data from at least this many logs.

    Returns
    -------
    ModelSet
        Models by channel name; ``provenance["pooled"][key]`` says how much
        was pooled (``seconds``, ``samples``, ``logs``, ``segments``,
        ``channels``, ``fs``), and ``provenance["excluded"]`` what was not.

    Raises
    ------
    InputError
        Bad arguments, or a log that cannot be read.
    ModelError
        No still segment long enough in any log, or too little data for a
        group.
    """
    if group not in POOL_GROUPS:
        raise InputError(f"unknown group {group!r}; use one of {', '.join(POOL_GROUPS)}")
    if isinstance(average, bool) or int(average) != average or average < 1:
        raise InputError(f"average must be a positive integer, got {average!r}")
    paths = [os.fspath(p) for p in paths]
    if not paths:
        raise InputError("no log to pool")
    report = {"logs_without_still": [], "short_segments": 0, "excluded": []}
    groups = _collect(paths, group, int(average), set(channels or ()), report)
    if not groups:
        raise ModelError(
            f"no still segment of at least {MIN_SEGMENT_SAMPLES} samples in any "
            f"of the {len(paths)} logs: nothing to pool"
        )
    models, pooled = {}, {}
    for key, segs in groups.items():
        model, info = _fit_group(key, segs, int(average), report)
        if info["logs"] < min_logs:
            raise ModelError(
                f"{key}: still data from {info['logs']} logs, at least {min_logs} asked"
            )
        pooled[key] = info
        for ch in info["channels"]:
            models[ch] = model
    provenance = {
        "method": "gm",
        "pool": True,
        "group": group,
        "average": int(average),
        "logs": paths,
        "pooled": pooled,
        **report,
    }
    return ModelSet(models, provenance)
