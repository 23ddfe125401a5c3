"""Metrics of a log correction, computed without ground truth.

- Residual mean on still segments, before and after: on a still vehicle the
  gyro should read zero, so whatever mean is left is drift not removed.
- Allan deviation on still segments, before and after
  (:func:`driftkf.allan_variance`, the maximal-overlap estimator).
- Between IMUs: both see the same motion, so the difference of two IMUs'
  gyros low-passed below 0.1 Hz is (mostly) the difference of their drifts;
  its RMS before and after says how much drift the correction removed.
- Agreement with the autopilot's own gyro-bias estimate (EKF3 ``XKF1``
  GX/GY/GZ) where it was logged.

The between-IMU and XKF1 metrics interpolate one series at the other's
times (linear): that is for the metric only, never for the corrected data.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.signal

from ..allan import allan_variance
from ..logio._timestamps import median_step
from ._drift_filter import _in_segments

__all__ = ["still_residuals", "overlapping_adev", "inter_imu_lowpass_rms", "bias_agreement"]


def _finite_or_none(x):
    x = float(x)
    return x if math.isfinite(x) else None


def still_residuals(
    t: np.ndarray, raw: np.ndarray, corrected: np.ndarray, segments: list
) -> dict | None:
    """Mean of raw and corrected gyro over the samples inside ``segments``.

    Returns
    -------
    dict or None
        ``{"samples", "raw_mean", "corrected_mean", "raw_abs_mean_reduced"}``
        (rad/s); None when no sample is inside a segment.
    """

    # non-finite samples are missing measurements: not part of any mean
    mask = _in_segments(np.asarray(t), segments) & np.isfinite(raw) & np.isfinite(corrected)
    if not mask.any():
        return None
    rm = float(np.mean(raw[mask]))
    cm = float(np.mean(corrected[mask]))
    return {
        "samples": int(mask.sum()),
        "raw_mean": rm,
        "corrected_mean": cm,
        "reduced": bool(abs(cm) < abs(rm)),
    }


def overlapping_adev(
    y: np.ndarray, fs: float, taus: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping Allan deviation of the rate series ``y`` (rad/s) at ``fs`` Hz.

    :func:`driftkf.allan_variance` (IEEE Std 952 maximal-overlap estimator) on
    octave-spaced cluster times, or on ``taus`` (seconds) when given, so the
    before and after curves share their cluster times.

    Returns
    -------
    taus, adev : ndarray
    """
    av = allan_variance(
        np.asarray(y, dtype=np.float64), fs, taus="octave" if taus is None else np.asarray(taus)
    )
    return np.asarray(av.taus), np.sqrt(np.asarray(av.avar))


def _lowpass(y, fs, cutoff, order=4):
    sos = scipy.signal.butter(order, cutoff, btype="low", fs=fs, output="sos")
    padlen = 3 * (2 * len(sos) + 1)
    if y.size <= padlen:
        return None
    return scipy.signal.sosfiltfilt(sos, y)


def inter_imu_lowpass_rms(
    t_a: np.ndarray,
    a_raw: np.ndarray,
    a_corr: np.ndarray,
    t_b: np.ndarray,
    b_raw: np.ndarray,
    b_corr: np.ndarray,
    *,
    cutoff: float = 0.1,
) -> dict | None:
    """RMS of (IMU A - IMU B) low-passed below ``cutoff`` Hz, before and after correction.

    B is interpolated linearly at A's times inside their common span; the
    difference is low-passed with a zero-phase 4th-order Butterworth
    (``scipy.signal.sosfiltfilt``) at A's nominal rate.

    Returns
    -------
    dict or None
        ``{"cutoff_hz", "samples", "raw_rms", "corrected_rms"}``; None if
        the overlap is too short to filter or the rate too low for the cutoff.
    """
    t_a = np.asarray(t_a, dtype=np.float64)
    t_b = np.asarray(t_b, dtype=np.float64)
    lo, hi = max(t_a[0], t_b[0]), min(t_a[-1], t_b[-1])
    sel = (t_a >= lo) & (t_a <= hi) & np.isfinite(a_raw) & np.isfinite(a_corr)
    fin_b = np.isfinite(b_raw) & np.isfinite(b_corr)  # non-finite samples are missing
    t_b, b_raw, b_corr = t_b[fin_b], np.asarray(b_raw)[fin_b], np.asarray(b_corr)[fin_b]
    if sel.sum() < 16 or t_b.size < 2:
        return None
    t = t_a[sel]
    fs = 1.0 / median_step(t)
    if not cutoff < fs / 2:  # also no step at all (fs nan)
        return None
    res = {"cutoff_hz": cutoff, "samples": int(sel.sum())}
    for key, a, b in (("raw_rms", a_raw, b_raw), ("corrected_rms", a_corr, b_corr)):
        diff = np.asarray(a)[sel] - np.interp(t, t_b, np.asarray(b))
        low = _lowpass(diff, fs, cutoff)
        if low is None:
            return None
        res[key] = float(np.sqrt(np.mean(low * low)))
    return res


def bias_agreement(
    t: np.ndarray, drift: np.ndarray, t_ref: np.ndarray, bias: np.ndarray
) -> dict | None:
    """Compare our drift estimate with an autopilot's logged bias estimate.

    Our drift is interpolated at ``t_ref`` inside our time span.

    Returns
    -------
    dict or None
        ``{"samples", "rms_difference", "mean_ours", "mean_autopilot",
        "correlation"}`` (rad/s); None without overlap.
    """
    t_ref = np.asarray(t_ref, dtype=np.float64)
    bias = np.asarray(bias, dtype=np.float64)
    sel = (t_ref >= t[0]) & (t_ref <= t[-1]) & np.isfinite(bias)
    if sel.sum() < 2:
        return None
    ours = np.interp(t_ref[sel], t, drift)
    theirs = bias[sel]
    corr = None
    if np.std(ours) > 0 and np.std(theirs) > 0:
        corr = _finite_or_none(np.corrcoef(ours, theirs)[0, 1])
    return {
        "samples": int(sel.sum()),
        "rms_difference": float(np.sqrt(np.mean((ours - theirs) ** 2))),
        "mean_ours": float(np.mean(ours)),
        "mean_autopilot": float(np.mean(theirs)),
        "correlation": corr,
    }
