"""The thermal term of a correction: ``drift = c(T) + s`` where held-out evidence keeps it.

``driftkf correct --temperature auto|on|off`` (docs/temperature.md):

- ``off`` (default): today's correction; nothing here runs.
- ``auto``: per IMU with a usable temperature, a :class:`~driftkf.models.ThermalDrift`
  (``method="select"``) is fitted on the drift *observations* of the log and its own held-out
  evidence (blocked cross-validation and a forward check against the constant offset) keeps
  or declines the term per axis. Where kept, the filter runs on ``gyro - c(T)`` and the
  applied drift is ``c(T) + s``; elsewhere the channel's correction is today's, exactly.
- ``on``: the same with at least order 1 on every axis (no decline); an error when an IMU
  has no usable temperature.

Drift observations: on still samples the gyro itself; in attitude mode, also the attitude
reference over windows of :data:`WINDOW_S` (``z = -(integral of the drift)`` between two
reference samples, :func:`~driftkf.correction._attitude_ref.drift_measurements`, so minus its
slope over a window is the window's mean drift). The z axis without a heading reference is
observed on still samples only.

A temperature that is missing, 0.0 throughout, dead (constant) or outside -40..100 degC
counts as missing (exact-0.0 records of an otherwise warm sensor are dropped first:
:func:`~driftkf.models._thermal.drop_unfilled_zeros`): the term is off for that IMU with
the reason (``auto``), or an :class:`~driftkf.InputError` (``on``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .._errors import InputError, ModelError
from .._geometry import euler_to_quat
from ..models._thermal import ThermalDrift, check_temperature, drop_unfilled_zeros
from ._attitude_ref import drift_measurements
from ._robust import bridge_nonfinite
from ._timegrid import place_on_grid

__all__ = [
    "TEMPERATURE_SETTINGS",
    "ThermalTerms",
    "thermal_terms",
    "imu_terms",
    "imu_temperature",
]

TEMPERATURE_SETTINGS = ("auto", "on", "off")

#: Seconds of attitude reference per drift observation (the thermal curve is slow; a window
#: much longer than the reference interval averages the reference noise down).
WINDOW_S = 1.0


def imu_temperature(imu, times=None):
    """The IMU's temperature (degC) at ``times`` (default its gyro's times), checked.

    Raises
    ------
    InputError
        No temperature channel, or one that counts as missing
        (:func:`~driftkf.models.check_temperature`).
    """
    times = np.asarray(imu.gyro[0].times if times is None else times, dtype=np.float64)
    if imu.temperature is None or len(imu.temperature.values) < 2:
        raise InputError(f"{imu.name} has no temperature channel")
    tt, T = drop_unfilled_zeros(imu.temperature.times, imu.temperature.values)
    check_temperature(T, name=f"{imu.name} temperature")
    o = np.argsort(tt, kind="stable")
    return np.interp(times, tt[o], T[o])


def _still_mask(times, segments):
    m = np.zeros(times.size, bool)
    for a, b in segments:
        m |= (times >= a) & (times <= b)
    return m


def _window_observations(t_ref, z, window_s):
    """Mean drift (k, 3) over consecutive windows of about ``window_s`` of reference
    samples, at the windows' mid times: ``-(z[j1] - z[j0]) / (t[j1] - t[j0])``."""
    edges = [0]
    for j in range(1, t_ref.size):
        if t_ref[j] - t_ref[edges[-1]] >= window_s:
            edges.append(j)
    e = np.asarray(edges)
    if e.size < 2:
        return np.zeros(0), np.zeros((0, 3))
    dt = t_ref[e[1:]] - t_ref[e[:-1]]
    keep = dt <= 3.0 * window_s  # a reference gap is not one observation
    y = -(z[e[1:]] - z[e[:-1]]) / dt[:, None]
    mid = 0.5 * (t_ref[e[1:]] + t_ref[e[:-1]])
    return mid[keep], y[keep]


def _observations(log, imu, mode, ref):
    """Per axis ``(t, y, valid)``: drift observations of ``imu`` for the thermal fit."""
    times = place_on_grid(np.asarray(imu.gyro[0].times, dtype=np.float64)).times
    gyro = bridge_nonfinite(times, np.stack([c.values for c in imu.gyro], axis=1))
    still = _still_mask(times, log.still_segments)
    out = {}
    t_obs = y_obs = None
    heading = False
    if mode == "attitude" and ref in log.attitude:
        att = log.attitude[ref]
        yaw = np.asarray(att["yaw"], dtype=np.float64)
        heading = bool(np.ptp(yaw) > 0)
        q = euler_to_quat(att["roll"], att["pitch"], yaw if heading else np.zeros_like(yaw))
        t_ref, z = drift_measurements(times, gyro, att["t"], q, log.still_segments)
        t_obs, y_obs = _window_observations(t_ref, z, WINDOW_S)
    for i, ch in enumerate(imu.gyro):
        if t_obs is not None and t_obs.size and (ch.axis != "z" or heading):
            out[ch.axis] = (t_obs, y_obs[:, i], "attitude reference over 1 s windows")
        elif still.any():
            out[ch.axis] = (times[still], gyro[still, i], "still samples")
        else:
            out[ch.axis] = None
    return out


@dataclass
class ThermalTerms:
    """The thermal term chosen for each channel of a log (see the module docstring).

    Attributes
    ----------
    setting : str
        ``auto`` or ``on``.
    channels : dict
        Channel name -> summary (``used``, ``order``, ``t_min_degC``/``t_max_degC``,
        ``coef_ascending``, ``evidence`` or ``reason``).
    curves : dict
        Channel name -> ``c(T)`` (n,) rad/s at the channel's samples, only where used.
    validation : dict or None
        The out-of-sample comparison of the correction with and without the term.
    """

    setting: str
    channels: dict = field(default_factory=dict)
    curves: dict = field(default_factory=dict)
    validation: dict | None = None

    @property
    def any_used(self):
        return bool(self.curves)

    def log_without(self, log):
        """A copy of ``log`` whose gyro channels have ``c(T)`` removed where it is used
        (the input of the filter; the log itself is not modified)."""
        imus = []
        for imu in log.imus:
            gyro = [
                replace(c, values=c.values - self.curves[c.name]) if c.name in self.curves else c
                for c in imu.gyro
            ]
            imus.append(replace(imu, gyro=gyro))
        return replace(log, imus=imus)

    def applied_to(self, channels):
        """New channels: ``c(T)`` added to the drift where it is used, the summaries attached
        (the channels given are not changed)."""
        out = []
        for c in channels:
            changes = {}
            if c.name in self.curves:
                changes["drift"] = c.drift + self.curves[c.name]
            if c.name in self.channels:
                changes["thermal"] = self.channels[c.name]
            out.append(replace(c, **changes) if changes else c)
        return out

    def with_validation(self, validation):
        """A copy with the out-of-sample comparison ``validation`` (thermal+<method> against
        <method>, :func:`~driftkf.correction._validation.heldout_comparison`)."""
        return replace(self, validation=validation)

    def summary(self):
        out = {"setting": self.setting, "used": sorted(self.curves)}
        if self.validation is not None:
            out["validation"] = self.validation
        return out


def _evidence(m):
    h = m.summary().get("heldout_rms_rad_s", {})
    return {
        "heldout_rms_offset_rad_s": h.get("constant", [None])[0],
        "heldout_rms_curve_rad_s": h.get("chosen", [None])[0],
        "cv_rms_by_order_rad_s": (h.get("by_order") or [None])[0],
        "forward_rms_by_order_rad_s": (h.get("forward_by_order") or [None])[0],
        "by": "blocked 5-fold cross-validation (30 s blocks) and a forward check "
        "(fit on the first 70 %, predict the last 30 %) against the constant offset",
    }


def thermal_terms(log, mode, ref, setting):
    """Fit and choose the thermal term of every channel (None for ``off``).

    Parameters
    ----------
    log : LogInput
    mode : {"still", "attitude"}
        The correction's mode; ``ref`` its attitude reference (attitude mode).
    setting : {"auto", "on", "off"}

    Returns
    -------
    ThermalTerms or None

    Raises
    ------
    InputError
        Unknown setting; ``on`` with an IMU whose temperature is unusable or whose
        drift observations cannot fit a curve.
    """
    if setting not in TEMPERATURE_SETTINGS:
        raise InputError(
            f"--temperature must be one of {', '.join(TEMPERATURE_SETTINGS)}, got {setting!r}"
        )
    if setting == "off":
        return None
    terms = ThermalTerms(setting)
    for imu in log.imus:
        imu_terms(terms, log, imu, mode, ref, forced=setting == "on")
    return terms


def imu_terms(terms, log, imu, mode, ref, *, forced=False, t_end=None):
    """Fit and choose the thermal term of each channel of ``imu`` into ``terms``.

    ``t_end``: fit on the drift observations up to this time only (a validation's fit
    data, before its first origin); ``c(T)`` is still evaluated at every sample (the
    temperature is known as it is logged).
    """
    try:
        imu_temperature(imu)  # raises when the temperature counts as missing
    except InputError as exc:
        if forced:
            raise InputError(f"--temperature on: {exc}") from None
        for c in imu.gyro:
            terms.channels[c.name] = {
                "used": False,
                "reason": f"no usable temperature ({exc}): counted as missing",
            }
        return
    obs = _observations(log, imu, mode, ref)
    for ch in imu.gyro:
        o = obs[ch.axis]
        if o is not None and t_end is not None:
            keep = o[0] <= t_end
            o = (o[0][keep], o[1][keep], o[2]) if keep.sum() >= 2 else None
        if o is None:
            why = "no drift observation (no still sample, no reference for this axis)"
            if forced:
                raise InputError(f"--temperature on: {ch.name}: {why}")
            terms.channels[ch.name] = {"used": False, "reason": why}
            continue
        t, y, what = o
        try:
            m = ThermalDrift(min_order=1 if forced else 0).fit(t, y, imu_temperature(imu, t))
        except (InputError, ModelError) as exc:
            if forced:
                raise InputError(f"--temperature on: {ch.name}: {exc}") from None
            terms.channels[ch.name] = {"used": False, "reason": f"no curve fitted: {exc}"}
            continue
        used = int(m.order_[0]) > 0
        if forced:
            reason = "forced (--temperature on)"
        elif used:
            reason = "held-out evidence keeps it"
        else:
            reason = "declined: the held-out evidence does not beat the offset"
        terms.channels[ch.name] = {
            "used": used,
            "order": int(m.order_[0]),
            "t_min_degC": m.t_min_,
            "t_max_degC": m.t_max_,
            "t_ref_degC": m.t_ref_,
            "coef_ascending": m.coef_[0].tolist(),
            "observations": f"{t.size} ({what})",
            "evidence": _evidence(m),
            "reason": reason,
        }
        if used:
            T_ch = imu_temperature(imu, ch.times)
            terms.curves[ch.name] = m.predict(T_ch)[:, 0]
            terms.channels[ch.name]["outside_range_samples"] = int(
                np.count_nonzero(m.clamp(T_ch)[1])
            )
