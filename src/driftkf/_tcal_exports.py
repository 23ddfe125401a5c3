"""Thermal gyro curves as ArduPilot ``INS_TCALn_*`` and PX4 ``TC_G*`` parameters.

ArduPilot (``ardupilot-tcal``, a ``.parm`` file)
    ``INS_TCALn_ENABLE 1``, ``INS_TCALn_TMIN``/``TMAX`` (degC) and
    ``INS_TCALn_GYRk_X|Y|Z = 1e6 a_k`` for k = 1..3, with ``a_k`` the
    coefficients in powers of ``T - 35`` (n = IMU instance + 1), as
    ``Tools/scripts/tempcal_IMU.py`` writes them. The constant term is not
    stored: the firmware subtracts ``p(T_c - 35) - p(CAL_c - 35)`` (``p`` the
    polynomial without constant, ``T_c``, ``CAL_c`` clipped to TMIN..TMAX)
    after the constant offset ``INS_GYROFFS`` (``INS_GYRnOFFS`` for n > 1) that it
    measures at boot at the temperature ``INS_GYRn_CALTEMP``; together they
    remove ``c(T_c)``.
PX4 (``px4-tc``, ``param set`` lines)
    ``TC_G_ENABLE 1``, ``TC_Gi_TREF``, ``TC_Gi_TMIN``, ``TC_Gi_TMAX`` and
    ``TC_Gi_Xk_j`` (k = 0..3, axis j = 0, 1, 2) with ``offset = X0 + X1 dT +
    X2 dT^2 + X3 dT^3``, ``dT = clip(T, TMIN, TMAX) - TREF``, subtracted from
    the raw gyro: the ``Xk`` are the coefficients of ``c`` about TREF,
    constant included. ``TC_Gi_ID`` (the sensor's device id) is left to the user.

The exported range is the fitted range rounded inwards to 0.1 degC
(ArduPilot's precision), so the autopilot never extrapolates further than
the model. See ``docs/temperature.md``.

References
----------
.. [1] ArduPilot ``Tools/scripts/tempcal_IMU.py`` (parameter names, 1e6 scale,
   TEMP_REF = 35) and ``libraries/AP_InertialSensor/AP_InertialSensor_tempcal.cpp``.
.. [2] PX4 user guide, "Thermal Calibration and Compensation" (TC_* parameters).
"""

from __future__ import annotations

import math
import re

import numpy as np

from ._errors import InputError
from .models._thermal import TEMPCAL_REF_DEGC, ThermalDrift

__all__ = [
    "TCAL_FORMATS",
    "to_ardupilot_tcal",
    "to_px4_tc",
    "parse_ardupilot_tcal",
    "parse_px4_tc",
    "ardupilot_tcal_offset",
    "px4_tc_offset",
    "export_thermal",
]

TCAL_FORMATS = ("ardupilot-tcal", "px4-tc")
#: tempcal_IMU.py's SCALE_FACTOR.
ARDUPILOT_TCAL_SCALE = 1.0e6
_AXES = "XYZ"
_NUM = r"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)"


def _check(models):
    if not models:
        raise InputError("no thermal curve to export")
    for k, m in models.items():
        if not isinstance(m, ThermalDrift) or not hasattr(m, "coef_"):
            raise InputError(f"IMU {k}: not a fitted ThermalDrift")
        if m.coef_.shape[0] != 3:
            raise InputError(f"IMU {k}: the curve has {m.coef_.shape[0]} axes; exports need 3")
        if not 0 <= int(k) <= 2:
            raise InputError(f"IMU instance {k}: autopilots take instances 0..2")
    return dict(sorted((int(k), m) for k, m in models.items()))


def _range(m):
    """Fitted range rounded inwards to 0.1 degC."""
    lo, hi = math.ceil(m.t_min_ * 10 - 1e-9) / 10, math.floor(m.t_max_ * 10 + 1e-9) / 10
    if hi <= lo:
        raise InputError(
            f"the fitted range {m.t_min_:.2f}..{m.t_max_:.2f} degC is narrower "
            f"than 0.1 degC: nothing to export"
        )
    return lo, hi


def _header(models, what):
    lines = [f"# driftkf thermal gyro calibration: {what}"]
    for k, m in models.items():
        lines.append(
            f"# IMU {k}: method {m.method}, order {m.order_.tolist()}, fitted "
            f"{m.t_min_:.2f}..{m.t_max_:.2f} degC"
            + ("  (held-out evidence declined the thermal term)" if m.is_constant else "")
        )
    return lines


def to_ardupilot_tcal(models):
    """ArduPilot ``.parm`` text of ``{instance: ThermalDrift}``."""
    models = _check(models)
    lines = _header(models, "ArduPilot INS_TCALn_* (tempcal_IMU.py convention, 35 degC reference)")
    lines.append(
        "# The constant part is left to INS_GYROFFS / INS_GYRn_CALTEMP (measured at boot)."
    )
    for k, m in models.items():
        a = m.coefficients_about(TEMPCAL_REF_DEGC)
        lo, hi = _range(m)
        n = k + 1
        offs = "INS_GYROFFS" if k == 0 else f"INS_GYR{n}OFFS"
        c35 = m.predict([TEMPCAL_REF_DEGC])[0]
        lines.append(
            f"# IMU {k}: c(35 degC) = {c35[0]:.6g} {c35[1]:.6g} {c35[2]:.6g} rad/s "
            f"(what {offs}_X/Y/Z measure at 35 degC)"
        )
        lines += [
            f"INS_TCAL{n}_ENABLE 1",
            f"INS_TCAL{n}_TMIN {lo:.1f}",
            f"INS_TCAL{n}_TMAX {hi:.1f}",
        ]
        for p in (1, 2, 3):
            for j, ax in enumerate(_AXES):
                lines.append(f"INS_TCAL{n}_GYR{p}_{ax} {a[j, p] * ARDUPILOT_TCAL_SCALE:.9f}")
    return "\n".join(lines) + "\n"


def to_px4_tc(models):
    """PX4 ``param set`` lines (TC_G*) of ``{instance: ThermalDrift}``."""
    models = _check(models)
    lines = _header(models, "PX4 TC_G* thermal compensation (offset subtracted from the gyro)")
    lines.append("# Set TC_Gi_ID to the gyro's device id (DEV_ID) before use.")
    lines.append("param set TC_G_ENABLE 1")
    for k, m in models.items():
        lo, hi = _range(m)
        a = m.coefficients_about(m.t_ref_)
        lines += [
            f"param set TC_G{k}_TREF {m.t_ref_:.9g}",
            f"param set TC_G{k}_TMIN {lo:.1f}",
            f"param set TC_G{k}_TMAX {hi:.1f}",
        ]
        for p in (3, 2, 1, 0):
            for j in range(3):
                lines.append(f"param set TC_G{k}_X{p}_{j} {a[j, p]:.12g}")
    return "\n".join(lines) + "\n"


def export_thermal(models, fmt):
    """Text of ``{instance: ThermalDrift}`` in one of :data:`TCAL_FORMATS`."""
    if fmt == "ardupilot-tcal":
        return to_ardupilot_tcal(models)
    if fmt == "px4-tc":
        return to_px4_tc(models)
    raise InputError(f"unknown thermal export format {fmt!r}; use one of {', '.join(TCAL_FORMATS)}")


def _params(text, pattern):
    out = {}
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        m = re.match(r"^(?:param set\s+)?([A-Z0-9_]+)[\s,]+" + _NUM + r"\s*$", line)
        if m and re.match(pattern, m.group(1)):
            out[m.group(1)] = float(m.group(2))
    return out


def parse_ardupilot_tcal(text):
    """``{instance: {"enable", "tmin", "tmax", "gyr": (3 orders, 3 axes) scaled back to SI}}``."""
    p = _params(text, r"^INS_TCAL\d_")
    out = {}
    for n in sorted({int(k[8]) for k in p}):
        pre = f"INS_TCAL{n}_"
        try:
            gyr = np.array([[p[f"{pre}GYR{o}_{ax}"] for ax in _AXES] for o in (1, 2, 3)])
            out[n - 1] = {
                "enable": p[pre + "ENABLE"],
                "tmin": p[pre + "TMIN"],
                "tmax": p[pre + "TMAX"],
                "gyr": gyr / ARDUPILOT_TCAL_SCALE,
            }
        except KeyError as exc:
            raise InputError(f"INS_TCAL{n}: missing parameter {exc}") from None
    if not out:
        raise InputError("no INS_TCALn_* parameter found")
    return out


def ardupilot_tcal_offset(params, temperature, cal_temp, gyro_offset):
    """The offset (n, 3) rad/s ArduPilot removes from the gyro at ``temperature``.

    ``gyro_offset`` (3,) is INS_GYROFFS measured at ``cal_temp``; the
    temperature part is ``p(T_c - 35) - p(CAL_c - 35)``, both clipped to TMIN..TMAX.
    """
    T = np.clip(
        np.asarray(temperature, dtype=np.float64).reshape(-1), params["tmin"], params["tmax"]
    )
    cal = float(np.clip(cal_temp, params["tmin"], params["tmax"]))

    def poly(x):
        return (
            np.vander(np.atleast_1d(x - TEMPCAL_REF_DEGC), 4, increasing=True)[:, 1:]
            @ params["gyr"]
        )

    if params["enable"] != 1:
        return np.broadcast_to(np.asarray(gyro_offset, dtype=np.float64), (T.size, 3)).copy()
    return np.asarray(gyro_offset, dtype=np.float64) + poly(T) - poly(cal)


def parse_px4_tc(text):
    """``{instance: {"tref", "tmin", "tmax", "X": (4 orders ascending, 3 axes)}}``."""
    p = _params(text, r"^TC_G")
    out = {}
    for i in sorted({int(k[4]) for k in p if re.match(r"^TC_G\d_", k)}):
        pre = f"TC_G{i}_"
        try:
            X = np.array([[p[f"{pre}X{o}_{j}"] for j in range(3)] for o in range(4)])
            out[i] = {
                "tref": p[pre + "TREF"],
                "tmin": p[pre + "TMIN"],
                "tmax": p[pre + "TMAX"],
                "X": X,
                "enable": p.get("TC_G_ENABLE", 0.0),
            }
        except KeyError as exc:
            raise InputError(f"TC_G{i}: missing parameter {exc}") from None
    if not out:
        raise InputError("no TC_Gi_* parameter found")
    return out


def px4_tc_offset(params, temperature):
    """PX4's offset (n, 3) rad/s: ``X0 + X1 dT + X2 dT^2 + X3 dT^3``, ``dT = clip(T) - TREF``."""
    T = np.clip(
        np.asarray(temperature, dtype=np.float64).reshape(-1), params["tmin"], params["tmax"]
    )
    return np.vander(T - params["tref"], 4, increasing=True) @ params["X"]
