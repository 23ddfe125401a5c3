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
import re
from typing import Any

import numpy as np
import numpy.typing as npt

from ._errors import InputError, LogError, ModelError
from .logio import LogData, detect_still_segments, read_log
from .models._thermal import ThermalDrift, check_temperature

__all__ = [
    "imu_arrays",
    "fit_thermal_log",
    "thermal_drift_window",
    "fit_thermal_difference",
    "enabled_tcal",
    "imu_instance",
]

#: ArduPilot's INS_TCALn_GYRp_* are the coefficients times this (tempcal_IMU.py's SCALE_FACTOR).
_TCAL_SCALE = 1.0e6
#: Reference temperature of ArduPilot's INS_TCAL polynomials (degC).
_TCAL_REF = 35.0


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


def imu_instance(name: str, index: int) -> int:
    """ArduPilot's IMU instance (0-based) of an IMU named ``IMU[k]``, ``IMU``, ``IMU2``..."""
    m = re.fullmatch(r"\w*?\[(\d+)\]", name) or re.fullmatch(r"IMU(\d?)", name)
    if m is None:
        return int(index)
    k = m.group(1)
    if "[" in name:
        return int(k)
    return int(k) - 1 if k else 0


def enabled_tcal(params: dict[str, float], instance: int) -> dict[str, Any] | None:
    """The INS_TCAL curve the firmware applied to IMU ``instance``, or None when not enabled.

    Parameters
    ----------
    params : dict
        The log's parameters (name -> last logged value).
    instance : int
        0-based IMU instance (``INS_TCAL{instance + 1}_*``).

    Returns
    -------
    dict or None
        ``tmin``, ``tmax`` (degC), ``cal_temp`` (INS_GYRn_CALTEMP, degC; 35 when not
        logged, as tempcal_IMU.py assumes) and ``gyr`` (3 orders, 3 axes) rad/s/degC^k,
        when ``INS_TCALn_ENABLE`` is 1 (2 is the learning mode: nothing applied).
    """
    pre = f"INS_TCAL{instance + 1}_"
    if params.get(pre + "ENABLE") != 1:
        return None
    gyr = np.array(
        [[float(params.get(f"{pre}GYR{p}_{ax}", 0.0)) for ax in "XYZ"] for p in (1, 2, 3)]
    )
    return {
        "tmin": float(params.get(pre + "TMIN", -100.0)),
        "tmax": float(params.get(pre + "TMAX", -100.0)),
        "cal_temp": float(params.get(f"INS_GYR{instance + 1}_CALTEMP", _TCAL_REF)),
        "gyr": gyr / _TCAL_SCALE,
    }


def tcal_applied(tcal: dict[str, Any], temperature: npt.ArrayLike) -> np.ndarray:
    """What the firmware subtracted from the gyro (n, 3) rad/s: ``p(T_c - 35) - p(CAL_c - 35)``.

    ``p`` is the INS_TCAL polynomial without constant; both temperatures are clipped to
    TMIN..TMAX; a calibration temperature below -80 degC (unset) applies nothing, as in
    ArduPilot's ``tempcal_IMU.py`` ``correction()``.
    """
    T = np.asarray(temperature, dtype=np.float64).reshape(-1)
    if tcal["cal_temp"] < -80:
        return np.zeros((T.size, 3))
    lo, hi = tcal["tmin"], tcal["tmax"]

    def poly(x):
        d = np.clip(np.atleast_1d(x), lo, hi) - _TCAL_REF
        return np.column_stack([d, d * d, d * d * d]) @ tcal["gyr"]

    return poly(T) - poly(tcal["cal_temp"])


def imu_arrays(
    log: LogData | str | os.PathLike[str], imu: int | str = 0, *, undo_tcal: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t, gyro, temperature)`` of one IMU: (n,) s, (n, 3) rad/s, (n,) degC on the gyro's times.

    ``undo_tcal``: where the log's parameters have ``INS_TCALn_ENABLE = 1``, the
    logged gyro was already corrected by that curve; add it back (as ArduPilot's
    ``tempcal_IMU.py`` does before fitting), so the fit finds the sensor's own curve.
    The last logged value of each parameter is used.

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
    if undo_tcal:
        k = _imu_index(log, imu)
        tcal = enabled_tcal(getattr(log, "params", None) or {}, imu_instance(ch.name, k))
        if tcal is not None:
            gyro = gyro + tcal_applied(tcal, T)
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
    undo_tcal: bool = True,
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
    undo_tcal : bool
        Add back the INS_TCAL curve of IMUs whose ``INS_TCALn_ENABLE`` is 1 in the
        log's parameters before fitting (the logged gyro was corrected by it; see
        :func:`imu_arrays`), so the fitted curve is the sensor's own and its export
        replaces the old parameters. Default True, as tempcal_IMU.py.
    **params
        Further ThermalDrift hyper-parameters.

    Returns
    -------
    models : dict
        ``{instance index: ThermalDrift}``.
    provenance : dict
        ``log``, ``segments``, ``choice``, ``imus`` (names), ``skipped``
        ({name: reason} for IMUs left out because their temperature is unusable),
        ``tcal_undone`` ({name: the enabled INS_TCAL curve added back}).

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
    models, skipped, names, undone = {}, {}, {}, {}
    for k in wanted:
        name = log.imus[k].name
        try:
            t, g, T = imu_arrays(log, k, undo_tcal=undo_tcal)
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
        tcal = enabled_tcal(getattr(log, "params", None) or {}, imu_instance(name, k))
        if undo_tcal and tcal is not None:
            undone[name] = {
                "parameters": f"INS_TCAL{imu_instance(name, k) + 1}_*",
                "tmin_degC": tcal["tmin"],
                "tmax_degC": tcal["tmax"],
                "cal_temp_degC": tcal["cal_temp"],
                "gyr_rad_s_per_degC_k": tcal["gyr"].tolist(),
            }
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
        "tcal_undone": undone,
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
