"""Thermal gyro curves from logs: still segments of one IMU, or two IMUs against each other.

The functions here take a log's IMU (three gyro channels and its
temperature channel) and return arrays or fitted
:class:`~driftkf.models.ThermalDrift` curves; they are the building blocks
``driftkf fit LOG --method thermal`` uses, and what a correction or a
validation needs per window: :func:`thermal_drift_window` fits on a time
window and returns the per-sample thermal drift of the whole IMU stream.

References
----------
.. [1] ArduPilot, ``Tools/scripts/tempcal_IMU.py`` (every IMU sample of a
   still warm-up log, by instance).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ._errors import InputError, LogError, ModelError
from .logio import LogData, detect_still_segments, read_log
from .models._thermal import ThermalDrift, check_temperature

__all__ = ["imu_arrays", "fit_thermal_log", "thermal_drift_window", "fit_thermal_difference"]


def _as_log(log):
    return log if isinstance(log, LogData) else read_log(os.fspath(log))


def _imu_index(log, imu):
    """Index into ``log.imus`` of an instance number or a name (``IMU[1]``)."""
    names = [i.name for i in log.imus]
    if isinstance(imu, str):
        if imu not in names:
            raise InputError(f"{log.path}: no IMU {imu!r}; the log has {', '.join(names)}")
        return names.index(imu)
    k = int(imu)
    if not 0 <= k < len(names):
        raise InputError(f"{log.path}: no IMU instance {k}; the log has {len(names)}")
    return k


def imu_arrays(
    log: LogData | str | os.PathLike[str], imu: int | str = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t, gyro, temperature)`` of one IMU: (n,) s, (n, 3) rad/s, (n,) degC on the gyro's times.

    Raises
    ------
    InputError
        No such IMU, a dead gyro, or no usable temperature (missing, 0.0
        throughout, constant, outside -40..100 degC).
    """
    log = _as_log(log)
    ch = log.imus[_imu_index(log, imu)]
    if ch.dead:
        raise InputError(f"{log.path}: {ch.name} is dead (all gyro samples zero or equal)")
    t = np.asarray(ch.gyro[0].times, dtype=np.float64)
    order = np.argsort(t, kind="stable")
    t = t[order]
    gyro = np.column_stack([np.asarray(c.values, dtype=np.float64)[order] for c in ch.gyro])
    if ch.temperature is None:
        raise InputError(f"{log.path}: {ch.name} has no temperature channel")
    tt = np.asarray(ch.temperature.times, dtype=np.float64)
    T = np.asarray(ch.temperature.values, dtype=np.float64)
    if tt.size == t.size and np.array_equal(np.sort(tt), t):
        T = T[np.argsort(tt, kind="stable")]
    else:
        o = np.argsort(tt, kind="stable")
        T = np.interp(t, tt[o], T[o])
    check_temperature(T, name=f"{ch.name} temperature")
    return t, gyro, T


def _mask(t, segments):
    m = np.zeros(t.size, dtype=bool)
    for a, b in segments:
        m |= (t >= a) & (t <= b)
    return m


def _still(log):
    segs = [(float(a), float(b)) for a, b, *_ in detect_still_segments(log)]
    if not segs:
        raise ModelError(f"{log.path}: no still segment detected to fit a thermal curve on")
    return segs


def _segments(log, segments):
    if segments == "all":
        return None, "every sample (a still bench log)"
    if segments in (None, "still"):
        segs = _still(log)
        return segs, f"{len(segs)} detected still segments"
    return [(float(a), float(b)) for a, b in segments], "given segments"


def fit_thermal_log(
    log: LogData | str | os.PathLike[str],
    *,
    method: str = "select",
    segments: str | list[tuple[float, float]] = "still",
    imus: list[int | str] | None = None,
    **params: Any,
) -> tuple[dict[int, ThermalDrift], dict[str, Any]]:
    """One thermal curve per IMU of a log.

    Parameters
    ----------
    log : LogData or path
    method : {"select", "tempcal"}
        See :class:`~driftkf.models.ThermalDrift`. ``"tempcal"`` with
        ``segments="all"`` is tempcal_IMU.py's fit.
    segments : "still", "all" or list of (t0, t1)
        The samples to fit on (log seconds): the detected still segments
        (default), every sample (a bench warm-up), or given intervals.
    imus : list of int or str, optional
        IMU instances or names (default all with a usable temperature).
    **params
        Further ThermalDrift hyper-parameters.

    Returns
    -------
    models : dict
        ``{instance index: ThermalDrift}``.
    provenance : dict
        ``log``, ``segments``, ``choice``, ``imus`` (names), ``skipped``
        ({name: reason} for IMUs left out because their temperature is unusable).

    Raises
    ------
    InputError
        No IMU with a usable temperature (or a requested one without).
    ModelError
        No still segment, too little data.
    """
    log = _as_log(log)
    segs, choice = _segments(log, segments)
    wanted = range(len(log.imus)) if imus is None else [_imu_index(log, i) for i in imus]
    models, skipped, names = {}, {}, {}
    for k in wanted:
        name = log.imus[k].name
        try:
            t, g, T = imu_arrays(log, k)
        except InputError as exc:
            if imus is not None:
                raise
            skipped[name] = str(exc)
            continue
        mask = None if segs is None else _mask(t, segs)
        if mask is not None and not mask.any():
            raise ModelError(f"{log.path}: no sample of {name} in the segments")
        models[k] = ThermalDrift(method=method, **params).fit(t, g, T, mask=mask)
        names[k] = name
    if not models:
        raise InputError(
            f"{log.path}: no IMU with a usable temperature: " + "; ".join(skipped.values())
        )
    prov = {
        "log": os.fspath(log.path),
        "segments": segs,
        "choice": choice,
        "imus": {str(k): v for k, v in names.items()},
        "skipped": skipped,
        "method": method,
    }
    return models, prov


def thermal_drift_window(
    log: LogData | str | os.PathLike[str],
    imu: int | str,
    window: tuple[float, float],
    *,
    method: str = "select",
    still: bool = True,
    **params: Any,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, ThermalDrift]:
    """Fit the thermal curve of one IMU on a time window; its drift at every sample.

    Parameters
    ----------
    log : LogData or path
    imu : int or str
    window : (float, float)
        Log seconds ``(t0, t1)`` the curve is fitted on (e.g. before a
        validation origin).
    still : bool
        Use only the detected still samples inside the window (default), else all.

    Returns
    -------
    t : ndarray (n,)
        Every gyro sample time of the IMU.
    drift : ndarray (n, 3)
        ``c(T)`` in rad/s at each sample (clamped outside the fitted range).
    outside : ndarray of bool (n,)
        Samples whose temperature is outside the fitted range.
    model : ThermalDrift
    """
    log = _as_log(log)
    t, g, T = imu_arrays(log, imu)
    t0, t1 = float(window[0]), float(window[1])
    mask = (t >= t0) & (t <= t1)
    if still:
        mask &= _mask(t, _still(log))
    if not mask.any():
        raise ModelError(f"{log.path}: no {'still ' if still else ''}sample in {t0:g}..{t1:g} s")
    model = ThermalDrift(method=method, **params).fit(t, g, T, mask=mask)
    drift, outside = model.thermal_drift(T)
    return t, drift, outside, model


def fit_thermal_difference(
    log: LogData | str | os.PathLike[str], imu_a: int | str = 0, imu_b: int | str = 1, **params: Any
) -> ThermalDrift:
    """The difference of two IMUs' curves, from every sample (no still data needed).

    ``g_a - g_b = c_a(T_a) - c_b(T_b) + noise``: the true rotation cancels, so
    the whole log (flight included) observes the curves' difference. The
    two curves are only separable where the two temperatures do not move
    together; this fits the difference as one curve in ``T_a`` (the two
    temperatures of one board track each other), which is what a
    correction of IMU a against IMU b needs.

    Returns
    -------
    ThermalDrift
        Curve of ``g_a - g_b`` against ``T_a``.
    """
    log = _as_log(log)
    ta, ga, Ta = imu_arrays(log, imu_a)
    tb, gb, _ = imu_arrays(log, imu_b)
    gb_on_a = np.column_stack([np.interp(ta, tb, gb[:, j]) for j in range(3)])
    inside = (ta >= tb[0]) & (ta <= tb[-1])
    if inside.sum() < 10:
        raise LogError(f"{log.path}: the two IMUs barely overlap in time")
    return ThermalDrift(**params).fit(ta[inside], ga[inside] - gb_on_a[inside], Ta[inside])
