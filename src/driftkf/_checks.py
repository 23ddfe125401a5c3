"""Checks of scalar arguments shared by every module: one message for one mistake."""

import math

from ._errors import InputError

__all__ = ["positive", "nonnegative"]


def _finite_float(name, value, unit):
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InputError(
            f"{name} must be a number{' in ' + unit if unit else ''}, got {value!r}"
        ) from None
    return value


def positive(name, value, *, unit=""):
    """``value`` as a positive finite float, or InputError naming ``name``."""
    value = _finite_float(name, value, unit)
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{name} must be positive and finite, got {value!r}")
    return value


def nonnegative(name, value):
    """``value`` as a finite float >= 0, or InputError naming ``name``."""
    value = _finite_float(name, value, "")
    if not (math.isfinite(value) and value >= 0):
        raise InputError(f"{name} must be >= 0 and finite, got {value!r}")
    return value
