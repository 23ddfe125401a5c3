"""Damaged samples in log correction: non-finite gyro values.

A NaN or infinite gyro sample (a corrupt record, a sensor fault) is a missing
measurement: it is left out of the fit (:func:`driftkf.correction._log_fit`),
of the white-noise estimate and of the filter (that step is predict-only, so
the drift there is the model's estimate and its uncertainty grows), and it is
counted per channel in ``summary.json`` (``nonfinite_samples``) and in the
warnings. Its corrected value is the logged one (NaN stays NaN, inf stays inf:
nothing can be subtracted from it); the drift reported for it is the estimate.
In the attitude mode the gyro integral bridges it by linear interpolation of
the rate between its finite neighbours (the integration error, ``dt`` times the
rate's change over the sample, adds to the reference noise).
"""

from __future__ import annotations

import numpy as np

from ._log_fit import MIN_SAMPLES

__all__ = ["finite_or_nan", "count_nonfinite", "bridge_nonfinite", "nonfinite_warnings"]


def finite_or_nan(values):
    """``values`` with every non-finite entry (NaN, +-inf) as NaN: a missing measurement."""
    values = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(values)
    return values if finite.all() else np.where(finite, values, np.nan)


def count_nonfinite(values):
    """Number of NaN or infinite entries."""
    return int(np.count_nonzero(~np.isfinite(np.asarray(values, dtype=np.float64))))


def bridge_nonfinite(t, values):
    """(n, k) values with each column's non-finite entries interpolated linearly in ``t``
    between the finite ones (held at the ends); an all-non-finite column becomes 0."""
    values = np.array(values, dtype=np.float64)
    for j in range(values.shape[1]):
        col = values[:, j]
        ok = np.isfinite(col)
        if ok.all():
            continue
        col[~ok] = np.interp(t[~ok], t[ok], col[ok]) if ok.any() else 0.0
    return values


def nonfinite_warnings(channels):
    """One warning per channel that had non-finite samples."""
    out = []
    for c in channels:
        n = count_nonfinite(c.raw)
        if n:
            out.append(
                f"{c.name}: {n} non-finite (NaN/inf) gyro samples of {c.raw.size} treated "
                f"as missing measurements (left out of the fit and the filter; their "
                f"corrected value is the logged one)"
            )
    return out


def drop_short_for_fit(log, method, average, warnings):
    """Skip the sensors whose whole gyro stream is shorter than a ``method`` fit needs,
    when another sensor of the log is long enough: reported in ``log.skipped_imus`` and
    ``warnings``, and the others are corrected. (When every sensor is too short the fit
    itself says how long the still segment must be.)"""
    need = MIN_SAMPLES.get("gm" if method == "auto" else method)
    if need is None:
        return  # an unknown method: fit_log names the valid ones
    need *= max(int(average), 1) if isinstance(average, int) else 1
    length = {imu.name: min(len(c) for c in imu.gyro) for imu in log.imus}
    keep = [imu for imu in log.imus if length[imu.name] >= need]
    if not keep or len(keep) == len(log.imus):
        return
    for imu in log.imus:
        if length[imu.name] < need:
            why = (
                f"too short to correct with a {method} fit: {length[imu.name]} samples, "
                f"the fit needs {need}"
            )
            log.skipped_imus[imu.name] = why
            warnings.append(f"{imu.name} not corrected: {why}")
    log.imus[:] = keep
