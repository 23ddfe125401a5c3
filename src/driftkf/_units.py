"""Angular-rate units. Everything inside driftkf is rad/s and seconds."""

import math

import numpy as np

from ._errors import InputError

__all__ = ["RATE_UNITS", "to_rad_s", "from_rad_s", "normalise_rate_unit"]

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
