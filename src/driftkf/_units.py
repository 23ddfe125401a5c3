"""Units: angular rates and the datasheet units of gyro noise. Everything inside driftkf is
rad/s and seconds."""

import math

import numpy as np
import numpy.typing as npt

from ._errors import InputError

__all__ = [
    "RATE_UNITS",
    "NOISE_DENSITY_UNITS",
    "RRW_UNITS",
    "to_rad_s",
    "from_rad_s",
    "normalise_rate_unit",
    "noise_density",
    "bias_instability",
    "rate_random_walk",
]

#: Factor that converts one unit of each name to rad/s.
RATE_UNITS = {
    "rad/s": 1.0,
    "mrad/s": 1e-3,
    "deg/s": math.pi / 180.0,
    "mdeg/s": math.pi / 180.0e3,
    "deg/h": math.pi / 180.0 / 3600.0,
}

_ALIASES = {
    "rad/sec": "rad/s",
    "rads": "rad/s",
    "rad_s": "rad/s",
    "rps": "rad/s",
    "mrad/sec": "mrad/s",
    "mrad_s": "mrad/s",
    "deg/sec": "deg/s",
    "dps": "deg/s",
    "deg_s": "deg/s",
    "°/s": "deg/s",
    "deg/hr": "deg/h",
    "deg_h": "deg/h",
    "dph": "deg/h",
    "°/h": "deg/h",
}


def normalise_rate_unit(unit):
    """Return the canonical name of an angular-rate unit, or raise InputError."""
    key = str(unit).strip().lower()
    key = _ALIASES.get(key, key)
    if key not in RATE_UNITS:
        raise InputError(f"unknown angular-rate unit {unit!r}; use one of {', '.join(RATE_UNITS)}")
    return key


def to_rad_s(values, unit):
    """Convert ``values`` given in ``unit`` to rad/s (float64 array)."""
    return np.asarray(values, dtype=np.float64) * RATE_UNITS[normalise_rate_unit(unit)]


def from_rad_s(values, unit):
    """Convert ``values`` in rad/s to ``unit``."""
    return np.asarray(values, dtype=np.float64) / RATE_UNITS[normalise_rate_unit(unit)]


# ---- datasheet noise units -----------------------------------------------------------

_DEG = math.pi / 180.0

#: Noise density (angle random walk) units -> factor to rad/s/sqrt(Hz) (= rad/sqrt(s)).
NOISE_DENSITY_UNITS = {
    "rad/s/sqrt(hz)": 1.0,
    "rad/sqrt(s)": 1.0,
    "deg/s/sqrt(hz)": _DEG,
    "mdeg/s/sqrt(hz)": _DEG * 1e-3,
    "deg/sqrt(s)": _DEG,
    "deg/sqrt(h)": _DEG / 60.0,  # 1 deg/sqrt(h) = (pi/180) rad / sqrt(3600 s)
    "deg/h/sqrt(hz)": _DEG / 3600.0,  # deg/h per sqrt(Hz): rate unit deg/h
}

#: Rate random walk units -> factor to rad/s/sqrt(s) (= rad/s^2/sqrt(Hz)).
RRW_UNITS = {
    "rad/s/sqrt(s)": 1.0,
    "rad/s^2/sqrt(hz)": 1.0,
    "deg/s/sqrt(s)": _DEG,
    "deg/h/sqrt(h)": _DEG / 3600.0 / 60.0,  # (deg/h) / sqrt(3600 s)
    "deg/s/sqrt(h)": _DEG / 60.0,
}


def _unit_key(unit):
    return str(unit).strip().lower().replace(" ", "").replace("\u221a", "sqrt").replace("**", "^")


def noise_density(value: npt.ArrayLike, unit: str) -> np.ndarray:
    """Angle random walk / noise density in rad/s/sqrt(Hz) (numerically rad/sqrt(s)).

    Parameters
    ----------
    value : float or array_like
    unit : str
        One of ``rad/s/sqrt(Hz)``, ``rad/sqrt(s)``, ``deg/s/sqrt(Hz)``,
        ``mdeg/s/sqrt(Hz)``, ``deg/sqrt(s)``, ``deg/sqrt(h)``, ``deg/h/sqrt(Hz)``.

    Notes
    -----
    ``1 deg/sqrt(h) = (pi/180) / 60 rad/sqrt(s) = 2.909e-4 rad/s/sqrt(Hz)``.
    The standard deviation of one sample at ``fs`` Hz is ``N * sqrt(fs)``.
    """
    key = _unit_key(unit)
    if key not in NOISE_DENSITY_UNITS:
        raise InputError(
            f"unknown noise-density unit {unit!r}; use one of {', '.join(NOISE_DENSITY_UNITS)}"
        )
    return np.asarray(value, dtype=np.float64) * NOISE_DENSITY_UNITS[key]


def bias_instability(value: npt.ArrayLike, unit: str) -> np.ndarray:
    """Bias instability (the flicker floor B, IEEE 952) in rad/s.

    ``unit`` is any angular-rate unit of :mod:`driftkf._units` (``deg/h`` is
    the datasheet one: ``1 deg/h = 4.848e-6 rad/s``).
    """
    return to_rad_s(value, unit)


def rate_random_walk(value: npt.ArrayLike, unit: str) -> np.ndarray:
    """Rate random walk K in rad/s/sqrt(s).

    ``unit``: ``rad/s/sqrt(s)``, ``rad/s^2/sqrt(Hz)``, ``deg/s/sqrt(s)``,
    ``deg/s/sqrt(h)`` or ``deg/h/sqrt(h)`` (``1 deg/h/sqrt(h) = 8.081e-8
    rad/s/sqrt(s)``). A random walk with this K has increments of variance
    ``K^2 dt`` over ``dt`` seconds.
    """
    key = _unit_key(unit)
    if key not in RRW_UNITS:
        raise InputError(
            f"unknown rate-random-walk unit {unit!r}; use one of {', '.join(RRW_UNITS)}"
        )
    return np.asarray(value, dtype=np.float64) * RRW_UNITS[key]
