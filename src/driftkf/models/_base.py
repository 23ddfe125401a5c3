"""The interface every drift model shares, and versioned JSON persistence.

A drift model follows scikit-learn's estimator conventions: hyper-parameters
are the ``__init__`` arguments and are stored unchanged; :meth:`fit` returns
``self``; learned values end with ``_``. Every model knows its own step
``dt_`` in seconds (``average / fs``), so a model fitted on block averages
says so and runs at that step unless converted.
"""

from __future__ import annotations

import inspect
import json
import math
import os
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .._checks import positive
from .._errors import InputError, ModelError, NotFittedError
from .._output import atomic_write_text, json_ready
from .._units import to_rad_s
from ..series import Series, block_average, check_fs, check_series

if TYPE_CHECKING:
    from typing_extensions import Self

    from ..statespace import StateSpace


__all__ = [
    "DriftModel",
    "register_model",
    "load_model",
    "model_from_dict",
    "MODEL_FORMAT",
    "MODEL_FORMAT_VERSION",
]

MODEL_FORMAT = "driftkf-model"
MODEL_FORMAT_VERSION = 1

_REGISTRY: dict[str, type[DriftModel]] = {}


def register_model(cls: type[DriftModel]) -> type[DriftModel]:
    """Class decorator: make ``cls`` loadable from JSON under ``cls.kind``."""
    if cls.kind in _REGISTRY and _REGISTRY[cls.kind] is not cls:
        raise RuntimeError(f"model kind {cls.kind!r} registered twice")
    _REGISTRY[cls.kind] = cls
    return cls


class DriftModel:
    """Base class of drift models.

    Subclasses set ``kind`` (the JSON tag), implement ``_fit(y)`` on a
    checked series at the model step, ``forecast``, ``state_space``,
    ``_fitted_state()`` / ``_set_fitted_state(d)`` for JSON, and may extend
    ``summary``.

    Parameters common to all models
    -------------------------------
    average : int
        Number of input samples averaged into one model step. The model's
        step is ``dt_ = average / fs``.
    """

    kind = "base"
    #: Smallest number of samples (at the model step) ``fit`` accepts.
    min_samples = 2

    # ---- scikit-learn style parameters ------------------------------------------------
    @classmethod
    def _param_names(cls):
        sig = inspect.signature(cls.__init__)
        return [
            p.name
            for p in sig.parameters.values()
            if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        ]

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Hyper-parameters as a dict (the ``__init__`` arguments), as scikit-learn's.

        ``deep`` is accepted for scikit-learn compatibility (driftkf models hold
        no nested estimators).
        """
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params: Any) -> Self:
        """Set hyper-parameters by name (scikit-learn semantics); returns ``self``.

        An unknown name is an :class:`InputError` naming the valid ones. As in
        scikit-learn, a fitted model keeps its fitted state: refit it for the new
        parameters to take effect.
        """
        valid = self._param_names()
        for name, value in params.items():
            if name not in valid:
                raise InputError(
                    f"invalid parameter {name!r} for {type(self).__name__}; "
                    f"valid: {', '.join(valid)}"
                )
            setattr(self, name, value)
        return self

    def __repr__(self):
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    # ---- fitting ------------------------------------------------------------------------
    def fit(
        self, y: npt.ArrayLike | Series, fs: float | None = None, *, units: str = "rad/s"
    ) -> Self:
        """Fit the model to a stationary-recording series.

        Parameters
        ----------
        y : array_like, shape (n,), or Series
            Gyro output of one axis, at ``fs`` Hz. A :class:`driftkf.Series`
            brings its own rate (rad/s values).
        fs : float, optional
            Sample rate of ``y`` in Hz (positional or ``fs=``); required for
            an array, taken from a Series when omitted.
        units : str
            Units of ``y``; converted to rad/s.

        Returns
        -------
        self
        """
        if isinstance(y, Series):
            if fs is not None and not math.isclose(float(fs), y.fs, rel_tol=1e-12):
                raise InputError(f"fs={fs} disagrees with the Series' own rate {y.fs} Hz")
            y, fs = y.values, y.fs  # type: ignore[attr-defined]  # y is the Series here
        if fs is None:
            raise InputError("fit needs the sample rate: fit(y, fs=HZ) (or a driftkf.Series)")
        fs = check_fs(fs)
        average = getattr(self, "average", 1)
        y = check_series(to_rad_s(check_series(y, name="fit series"), units), name="fit series")
        if average != 1:
            y = block_average(y, average)
        if y.size < self.min_samples:
            raise ModelError(
                f"{type(self).__name__} needs at least {self.min_samples} samples at its step "
                f"to fit; got {y.size}"
                + (f" (after averaging over {average})" if average != 1 else "")
            )
        check_series(y, name="fit series")
        self.fs_in_ = fs
        self.dt_ = average / fs
        self.n_fit_ = int(y.size)
        self._fit(y)
        return self

    def _fit(self, y):  # pragma: no cover - abstract
        raise NotImplementedError

    def _check_fitted(self):
        if not hasattr(self, "dt_"):
            raise NotFittedError(f"{type(self).__name__} is not fitted; call fit() first")

    # ---- use ----------------------------------------------------------------------------
    def forecast(self, steps: int, history: npt.ArrayLike | None = None) -> np.ndarray:
        """Forecast the drift 1..``steps`` model steps ahead.

        Parameters
        ----------
        steps : int
        history : array_like, optional
            Series at the model step (already averaged, rad/s), newest last.
            The forecast starts after its last value and reads nothing else.
            By default it starts after the end of the fit data.

        Returns
        -------
        ndarray, shape (steps,)
        """
        raise NotImplementedError

    def state_space(self) -> StateSpace:
        """The fitted model as a :class:`driftkf.StateSpace` at step ``dt_``."""
        raise NotImplementedError

    def summary(self) -> str:
        """Readable multi-line description of the fitted model."""
        self._check_fitted()
        lines = [
            f"{type(self).__name__}  ({self.kind})",
            f"  step dt = {self.dt_:g} s  (average {getattr(self, 'average', 1)} samples"
            f" at {self.fs_in_:g} Hz), fitted on {self.n_fit_} steps",
        ]
        return "\n".join(lines)

    # ---- persistence ----------------------------------------------------------------------
    def _fitted_state(self):
        """Learned values as a JSON-ready dict (subclasses extend)."""
        return {}

    def _set_fitted_state(self, state):
        """Inverse of :meth:`_fitted_state`."""

    def _check_loaded(self):
        """Raise ValueError (or ModelError) when a loaded fitted state is inconsistent.

        Called by :func:`model_from_dict` after :meth:`_set_fitted_state`;
        subclasses check what their state must satisfy (lengths, counts).
        """

    def to_dict(self) -> dict[str, Any]:
        """Versioned JSON-ready description: hyper-parameters and learned values."""
        d = {
            "format": MODEL_FORMAT,
            "version": MODEL_FORMAT_VERSION,
            "kind": self.kind,
            "params": json_ready(self.get_params()),
        }
        if hasattr(self, "dt_"):
            fitted = {"dt": self.dt_, "fs_in": self.fs_in_, "n_fit": self.n_fit_}
            fitted.update(self._fitted_state())
            d["fitted"] = json_ready(fitted)
        return d

    def save(self, path: str | os.PathLike[str], *, force: bool = False) -> None:
        """Write :meth:`to_dict` as JSON to ``path`` (atomically; refuses to overwrite)."""
        atomic_write_text(path, json.dumps(self.to_dict(), indent=2) + "\n", force=force)

    @classmethod
    def _from_params(cls, params):
        return cls(**params)


def model_from_dict(d: dict[str, Any]) -> DriftModel:
    """Rebuild a model (fitted or not) from :meth:`DriftModel.to_dict` output.

    This is the one place a model file is validated against its schema:
    ``dt`` and ``fs_in`` positive and finite, ``n_fit`` a count, the
    kind's own fitted state complete and consistent (e.g. a noise model's
    ``end_state`` has one value per state, a noise sum has terms matching its
    components).

    Raises
    ------
    InputError
        Not a driftkf model, unknown kind, a newer format version, or bad
        parameters or fitted state (naming what is wrong).
    """
    if not isinstance(d, dict) or d.get("format") != MODEL_FORMAT:
        raise InputError("not a driftkf model description (missing format: driftkf-model)")
    version = d.get("version")
    if not isinstance(version, int) or version > MODEL_FORMAT_VERSION:
        raise InputError(
            f"model format version {version!r} is not supported "
            f"(this driftkf reads up to {MODEL_FORMAT_VERSION})"
        )
    kind = d.get("kind")
    if kind not in _REGISTRY:
        raise InputError(f"unknown model kind {kind!r}; known: {', '.join(sorted(_REGISTRY))}")
    cls = _REGISTRY[kind]
    params = d.get("params", {})
    try:
        model = cls._from_params(params)
    except TypeError as exc:
        raise InputError(f"bad parameters for {kind}: {exc}") from None
    fitted = d.get("fitted")
    if fitted is not None:
        try:
            if not isinstance(fitted, dict):
                raise TypeError(f"fitted must be an object, got {type(fitted).__name__}")
            model.dt_ = positive("dt", fitted["dt"], unit="s")
            model.fs_in_ = positive("fs_in", fitted["fs_in"], unit="Hz")
            model.n_fit_ = int(fitted["n_fit"])
            if model.n_fit_ < 0:
                raise ValueError(f"n_fit must be >= 0, got {model.n_fit_}")
            model._set_fitted_state(fitted)
            model._check_loaded()
        except (InputError, ModelError) as exc:
            raise InputError(f"bad fitted state for {kind}: {exc}") from None
        except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
            raise InputError(f"bad fitted state for {kind}: {exc!r}") from None
    return model


def load_model(path: str | os.PathLike[str]) -> DriftModel:
    """Load a model saved with :meth:`DriftModel.save` (JSON, never pickle)."""
    return model_from_dict(read_json(path))


def read_json(path):
    """The JSON document in ``path``; InputError when it is not JSON."""
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path} is not valid JSON: {exc}") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{path} is not UTF-8 JSON ({exc.reason} at byte {exc.start})") from None
    except RecursionError:
        raise InputError(f"{path} is nested too deeply to be a driftkf file") from None
