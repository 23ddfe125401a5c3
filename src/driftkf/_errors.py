"""Exception types raised by driftkf.

Every error that bad input can cause is one of these, so callers can catch
:class:`DriftKFError` and the command line can turn it into a one-line
message with exit code 2.
"""

__all__ = [
    "DriftKFError",
    "InputError",
    "ModelError",
    "NotFittedError",
    "StepError",
    "LogError",
    "OutputExistsError",
    "UnsafeOutputError",
]


class DriftKFError(Exception):
    """Base class of every error driftkf raises on purpose."""


class InputError(DriftKFError, ValueError):
    """The input data or file is unusable (empty, NaN, wrong type, missing column...)."""


class ModelError(DriftKFError, ValueError):
    """A model cannot be fitted or used as asked (series too short for the order...)."""


class NotFittedError(ModelError):
    """A fitted attribute was needed before ``fit`` was called."""


class StepError(DriftKFError, ValueError):
    """A model's step and the step it is asked to run at cannot be reconciled."""


class LogError(InputError):
    """A MAVLink log holds nothing usable (not a log, no gyro channel, all corrupt)."""


class OutputExistsError(DriftKFError, FileExistsError):
    """An output exists and ``force`` was not given."""


class UnsafeOutputError(OutputExistsError):
    """An output that would destroy data, refused even with ``force``: it is an input,
    a folder holding an input, or a folder driftkf did not write (see
    :func:`driftkf._output.check_output`)."""
