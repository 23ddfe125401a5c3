"""Classical gyro noise models: white noise, random walk, Gauss-Markov, rate ramp,
quantisation noise (their sums, :class:`NoiseSum`, live with their estimator in
:mod:`driftkf.models._gmwm`).

Every model is a :class:`~driftkf.models.DriftModel` (fit, forecast,
state_space, JSON), so it plugs into the same filters as the ARIMA and
wavelet-AR models. Each reports its parameters twice:

- per sample, at the model step ``dt_`` (what a discrete filter uses):
  white variance ``sigma2``, Gauss-Markov ``phi`` and innovation variance
  ``sigma2``, random-walk increment variance ``gamma2`` ...;
- physically, independent of the step: the angle random walk
  ``N = sigma sqrt(dt)`` in rad/sqrt(s) (= rad/s/sqrt(Hz)), the Gauss-Markov
  correlation time ``tau = -dt / ln(phi)`` in s and standard deviation
  ``sigma_b`` in rad/s, the rate random walk ``K = gamma / sqrt(dt)`` in
  rad/s/sqrt(s) (= rad/s^2/sqrt(Hz)), the ramp in rad/s^2, the quantisation
  ``Q`` in rad.

The mean of a gyro at rest is its bias, which is not zero. It is handled
explicitly: with ``bias="fit"`` (the default) a model is fitted around the
sample mean and its state space carries a constant *bias* state (F = 1,
Q = 0) whose initial value is that mean; with ``bias="none"`` the model is
zero-mean (the form used for the terms inside a :class:`NoiseSum`). Models
that already have a level (random walk, rate ramp) need no bias state: the
level is their state.

State-space conventions (all models): ``x0`` is the state at the end of the
fit data, so ``state_space().forecast(k)`` equals ``forecast(k)``; ``P0`` is
a prior for a new run: the stationary variance of Gauss-Markov states, and
the fit series' variance for levels that are not stationary (bias, random
walk, ramp level), because the turn-on bias of another run is not known from
this one. ``continuous = (A, Qc)`` is set wherever the model has a
continuous-time form (all but quantisation noise); white noise goes into ``R``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from .._checks import positive
from .._errors import InputError, ModelError
from ..kalman import end_state
from ..statespace import StateSpace, block_diag
from ._base import DriftModel, register_model

if TYPE_CHECKING:
    pass


__all__ = [
    "WhiteNoise",
    "RandomWalk",
    "GaussMarkov",
    "RateRamp",
    "QuantizationNoise",
    "NOISE_COMPONENTS",
]

_BIAS_CHOICES = ("fit", "none")


def _check_bias(bias):
    if bias not in _BIAS_CHOICES:
        raise InputError(f"bias must be 'fit' or 'none', got {bias!r}")


def _history(model, history):
    """The series a forecast starts after: ``history`` (checked) or the fit data's tail state."""
    if history is None:
        return None
    h = np.asarray(history, dtype=np.float64)
    if h.ndim != 1 or h.size == 0 or not np.all(np.isfinite(h)):
        raise InputError("history must be a non-empty finite 1-D series at the model step (rad/s)")
    return h


def _steps(steps):
    if isinstance(steps, bool) or int(steps) != steps or steps < 1:
        raise InputError(f"steps must be a positive integer, got {steps!r}")
    return int(steps)


# ----------------------------------------------------------------------------------------------
# shared behaviour
# ----------------------------------------------------------------------------------------------
class _NoiseModel(DriftModel):
    """Common parts: explicit construction from parameters, bias state, forecasts."""

    #: does the model carry its own level (no separate bias state)?
    has_level = False

    @classmethod
    def from_params(cls, *, dt, mean=0.0, **params):
        """A model with given per-sample parameters at step ``dt`` s, as if fitted.

        ``params`` are the learned attributes without the trailing underscore
        (e.g. ``GaussMarkov.from_params(dt=0.01, phi=0.99, sigma2=1e-8)``).
        The model has no fit data: ``n_fit_ = 0``, its state starts at 0 (or
        ``mean``) and ``fs_in_ = 1 / dt``.
        """
        init = {k: v for k, v in params.items() if k in cls._param_names()}
        model = cls(**init)
        model.dt_ = positive("dt", dt)
        model.fs_in_ = 1.0 / model.dt_
        model.n_fit_ = 0
        model.mean_ = float(mean) if model._fits_bias() else 0.0
        if mean and not model._fits_bias():
            raise InputError(
                f"{cls.__name__} with bias='none' (or a level of its own) has no mean; "
                f"got mean={mean!r}"
            )
        learned = {k: v for k, v in params.items() if k not in init}
        model.level_var_ = 0.0
        model._set_learned(**learned)
        model._end_state_ = model._prior_state()
        return model

    def _set_learned(self, **kw):  # pragma: no cover - abstract
        raise NotImplementedError

    # bias --------------------------------------------------------------------------------
    def _fits_bias(self):
        return getattr(self, "bias", "none") == "fit" and not self.has_level

    def _bias_block(self):
        var = max(self.level_var_, 0.0)
        return StateSpace(
            [[1.0]],
            [[0.0]],
            [1.0],
            [self.mean_],
            [[var]],
            self.dt_,
            ["bias"],
            0.0,
            ([[0.0]], [[0.0]]),
        )

    def _core_state_space(self):  # pragma: no cover - abstract
        """State space of the zero-mean part, x0 = its prior mean."""
        raise NotImplementedError

    def _prior_state(self):
        return self._core_state_space().x0

    def _end_state(self, z):
        """State of the zero-mean part after the series ``z`` (bias already removed)."""
        ss = self._core_state_space()
        return end_state(ss, z)[0]

    def _fit_common(self, y):
        """Record mean and level variance; return the series the core model is fitted on."""
        _check_bias(getattr(self, "bias", "none"))
        self.mean_ = float(np.mean(y)) if self._fits_bias() else 0.0
        self.level_var_ = float(np.var(y))
        return y - self.mean_

    def _finish_fit(self, z):
        self._end_state_ = np.asarray(self._end_state(z), dtype=np.float64)

    # use -----------------------------------------------------------------------------------
    def state_space(self):
        self._check_fitted()
        core = self._core_state_space()
        core = StateSpace(
            core.F,
            core.Q,
            core.H,
            self._end_state_,
            core.P0,
            core.dt,
            core.names,
            core.R,
            core.continuous,
        )
        if self._fits_bias():
            return (
                block_diag(self._bias_block(), core, prefixes=["", ""])
                if core.n_states
                else _with_R(self._bias_block(), core.R)
            )
        return core

    def forecast(  # type: ignore[override]  # return_std adds the (mean, std) pair
        self, steps: int, history: Any = None, *, return_std: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Forecast 1..``steps`` model steps ahead (rad/s).

        Parameters
        ----------
        steps : int
        history : array_like, optional
            Series at the model step, newest last; the forecast starts after it.
            Default: the end of the fit data.
        return_std : bool
            Also return the standard deviation of the forecast error of the
            observed rate at each lead (see :meth:`forecast_std`).

        Returns
        -------
        forecast : ndarray, shape (steps,)
        std : ndarray, shape (steps,)
            Only with ``return_std``.
        """
        self._check_fitted()
        steps = _steps(steps)
        h = _history(self, history)
        ss = self.state_space()
        if ss.n_states == 0:
            mean = np.full(steps, self.mean_)
        elif h is None:
            mean = ss.forecast(steps)
        else:
            x_end = self._end_state(h - self.mean_)
            x = np.concatenate([[self.mean_], x_end]) if self._fits_bias() else x_end
            mean = ss.forecast(steps, x)
        if not return_std:
            return mean
        return mean, self.forecast_std(steps, None if h is None else h.size)

    def forecast_std(self, steps: int, n_history: int | None = None) -> np.ndarray:
        """Standard deviation (rad/s) of the 1..``steps``-step forecast errors.

        The Kalman filter's closed form for the observed rate ``y = H x + v``:
        ``sqrt(H P_k H' + R)`` with ``P_k = F P_k-1 F' + Q`` from ``P_0``, the
        filtered covariance after the history (its recursion does not depend on
        the values, only on their number: ``n_history``, default the fit data's
        ``n_fit_``; 0 gives the prior ``P0``). The parameters and the mean
        (the bias) are taken as known, as statsmodels' ``se_mean`` does.
        Examples: white noise ``sqrt(sigma2)`` at every lead; a Gauss-Markov term
        observed alone ``sigma_b sqrt(1 - phi^(2k))``; a random walk ``sqrt(k gamma2)``;
        a rate ramp (deterministic) 0.
        """
        self._check_fitted()
        steps = _steps(steps)
        n = self.n_fit_ if n_history is None else int(n_history)
        core = self._core_state_space()
        if core.n_states == 0:
            return np.full(steps, math.sqrt(max(core.R, 0.0)))
        F, Q, H = core.F, core.Q, core.H
        if not np.any(Q) and core.R <= 0.0:
            return np.zeros(steps)  # deterministic (a rate ramp alone): no forecast error
        P = end_state(core, np.zeros(n))[1] if n > 0 else np.array(core.P0, dtype=float)
        var = np.empty(steps)
        for k in range(steps):
            P = F @ P @ F.T + Q
            var[k] = H @ P @ H + core.R
        return np.sqrt(np.maximum(var, 0.0))

    # persistence -------------------------------------------------------------------------
    def _learned(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def _fitted_state(self):
        d = {
            "mean": self.mean_,
            "level_var": self.level_var_,
            "end_state": np.asarray(self._end_state_).tolist(),
        }
        d.update(self._learned())
        return d

    def _set_fitted_state(self, d):
        self.mean_ = float(d["mean"])
        self.level_var_ = float(d["level_var"])
        learned = {k: d[k] for k in self._learned_keys}
        self._set_learned(**learned)
        self._end_state_ = np.asarray(d["end_state"], dtype=np.float64)

    def _check_loaded(self):
        n = self._core_state_space().n_states
        if self._end_state_.shape != (n,):
            raise ModelError(
                f"end_state has shape {self._end_state_.shape}; the model has {n} states"
            )
        if not (
            np.isfinite(self._end_state_).all()
            and math.isfinite(self.mean_)
            and math.isfinite(self.level_var_)
        ):
            raise ModelError("mean, level_var and end_state must be finite")

    def parameters(self):
        """Per-sample and physical parameters as a JSON-ready dict (see module docstring)."""
        self._check_fitted()
        return {
            "kind": self.kind,
            "dt_s": self.dt_,
            "mean_rad_s": self.mean_,
            "per_sample": self._learned(),
            "physical": self._physical(),
        }

    def summary(self):
        lines = [super().summary()]
        p = self.parameters()
        lines.append(
            f"  bias (mean) = {self.mean_:.6g} rad/s"
            + ("" if self._fits_bias() else "  (not a state)")
        )
        lines.append(
            "  per sample: " + ", ".join(f"{k} = {v:.6g}" for k, v in p["per_sample"].items())
        )
        lines.append(
            "  physical:   " + ", ".join(f"{k} = {v:.6g}" for k, v in p["physical"].items())
        )
        return "\n".join(lines)


def _with_R(ss, R):
    return StateSpace(ss.F, ss.Q, ss.H, ss.x0, ss.P0, ss.dt, ss.names, ss.R + R, ss.continuous)


def _empty_ss(dt, R):
    z = np.zeros((0, 0))
    return StateSpace(z, z, np.zeros(0), np.zeros(0), z, dt, [], R, (z, z))


# ----------------------------------------------------------------------------------------------
# the terms
# ----------------------------------------------------------------------------------------------
@register_model
class WhiteNoise(_NoiseModel):
    """White rate noise (angle random walk) around a constant bias.

    Parameters
    ----------
    bias : {"fit", "none"}
        Fit the mean as a constant bias state, or assume zero mean.
    average : int

    Attributes
    ----------
    sigma2_ : float
        Variance per sample at step ``dt_``, (rad/s)^2. Goes into ``StateSpace.R``.
    mean_ : float

    Physical: ``N = sqrt(sigma2 * dt)`` rad/sqrt(s) (= rad/s/sqrt(Hz)), the
    angle random walk coefficient (Allan deviation N / sqrt(tau)).
    """

    kind = "white-noise"
    min_samples = 3
    _learned_keys = ("sigma2",)

    def __init__(self, bias: str = "fit", average: int = 1) -> None:
        self.bias = bias
        self.average = average

    def _fit(self, y):
        z = self._fit_common(y)
        self.sigma2_ = float(np.dot(z, z) / (z.size - (1 if self._fits_bias() else 0)))
        self._finish_fit(z)

    def _set_learned(self, sigma2):
        self.sigma2_ = positive("sigma2", sigma2)

    def _learned(self):
        return {"sigma2": self.sigma2_}

    def _physical(self):
        return {
            "sigma_rad_s": math.sqrt(self.sigma2_),
            "N_rad_per_sqrt_s": math.sqrt(self.sigma2_ * self.dt_),
        }

    def _core_state_space(self):
        return _empty_ss(self.dt_, self.sigma2_)

    def _end_state(self, z):
        return np.zeros(0)


@register_model
class RandomWalk(_NoiseModel):
    """Random walk of the rate (rate random walk), x[k+1] = x[k] + w[k].

    Attributes
    ----------
    gamma2_ : float
        Increment variance per step, (rad/s)^2.

    Physical: ``K = sqrt(gamma2 / dt)`` rad/s/sqrt(s) (= rad/s^2/sqrt(Hz));
    continuous form dx = K dW (A = 0, Qc = K^2).
    """

    kind = "random-walk"
    has_level = True
    min_samples = 3
    _learned_keys = ("gamma2",)

    def __init__(self, average: int = 1) -> None:
        self.average = average

    def _fit(self, y):
        z = self._fit_common(y)
        d = np.diff(z)
        self.gamma2_ = float(np.dot(d, d) / d.size)
        if self.gamma2_ <= 0:
            raise ModelError("random walk: the series has no increments")
        self._finish_fit(z)

    def _set_learned(self, gamma2):
        self.gamma2_ = positive("gamma2", gamma2)

    def _learned(self):
        return {"gamma2": self.gamma2_}

    def _physical(self):
        return {"K_rad_s_per_sqrt_s": math.sqrt(self.gamma2_ / self.dt_)}

    def _core_state_space(self):
        K2 = self.gamma2_ / self.dt_
        return StateSpace(
            [[1.0]],
            [[self.gamma2_]],
            [1.0],
            [0.0],
            [[max(self.level_var_, 0.0)]],
            self.dt_,
            ["rw"],
            0.0,
            ([[0.0]], [[K2]]),
        )

    def _end_state(self, z):
        return np.array([z[-1]])


@register_model
class GaussMarkov(_NoiseModel):
    """First-order Gauss-Markov (AR(1)) rate process around a bias.

    x[k+1] = phi x[k] + w[k], w ~ N(0, sigma2); phi = exp(-dt / tau).

    Parameters
    ----------
    bias : {"fit", "none"}
    average : int

    Attributes
    ----------
    phi_, sigma2_ : float
        Per-sample AR(1) coefficient and innovation variance (rad/s)^2.

    Physical: ``tau = -dt / ln(phi)`` s, ``sigma_b = sqrt(sigma2 / (1 - phi^2))``
    rad/s (stationary standard deviation), driving noise density
    ``q = sigma_b sqrt(2 / tau)`` rad/s/sqrt(s); continuous form
    dx = -x/tau dt + q dW (A = -1/tau, Qc = 2 sigma_b^2 / tau), exact at any step.

    Fit: conditional least squares of the demeaned series on its lag (the
    Gaussian conditional MLE of an AR(1)).
    """

    kind = "gauss-markov"
    min_samples = 10
    _learned_keys = ("phi", "sigma2")

    def __init__(self, bias: str = "fit", average: int = 1) -> None:
        self.bias = bias
        self.average = average

    def _fit(self, y):
        z = self._fit_common(y)
        a, b = z[:-1], z[1:]
        phi = float(np.dot(a, b) / np.dot(a, a))
        if not 0.0 < phi < 1.0:
            hint = "use WhiteNoise" if phi <= 0 else "use RandomWalk (a unit root)"
            raise ModelError(
                f"Gauss-Markov fit: lag-1 coefficient {phi:.6g} is outside (0, 1); "
                f"the series is not a first-order Gauss-Markov process ({hint})"
            )
        e = b - phi * a
        self.phi_ = phi
        self.sigma2_ = float(np.dot(e, e) / e.size)
        self._finish_fit(z)

    def _set_learned(self, phi, sigma2):
        phi = float(phi)
        if not 0.0 < phi < 1.0:
            raise InputError(f"Gauss-Markov phi must be in (0, 1), got {phi!r}")
        self.phi_ = phi
        self.sigma2_ = positive("sigma2", sigma2)

    @classmethod
    def from_physical(
        cls, *, tau: float, sigma_b: float, dt: float, mean: float = 0.0, bias: str = "none"
    ) -> GaussMarkov:
        """Gauss-Markov with correlation time ``tau`` s and stationary sd ``sigma_b`` rad/s."""
        tau, sigma_b = positive("tau", tau), positive("sigma_b", sigma_b)
        phi = math.exp(-positive("dt", dt) / tau)
        return cls.from_params(
            dt=dt, mean=mean, bias=bias, phi=phi, sigma2=sigma_b**2 * (1 - phi * phi)
        )

    def _learned(self):
        return {"phi": self.phi_, "sigma2": self.sigma2_}

    @property
    def tau_(self) -> float:
        """Correlation time in seconds."""
        return -self.dt_ / math.log(self.phi_)

    @property
    def sigma_b_(self) -> float:
        """Stationary standard deviation in rad/s."""
        return math.sqrt(self.sigma2_ / (1.0 - self.phi_**2))

    def _physical(self):
        return {
            "tau_s": self.tau_,
            "sigma_b_rad_s": self.sigma_b_,
            "q_rad_s_per_sqrt_s": self.sigma_b_ * math.sqrt(2.0 / self.tau_),
        }

    def _core_state_space(self):
        var = self.sigma_b_**2
        return StateSpace(
            [[self.phi_]],
            [[self.sigma2_]],
            [1.0],
            [0.0],
            [[var]],
            self.dt_,
            ["gm"],
            0.0,
            ([[-1.0 / self.tau_]], [[2.0 * var / self.tau_]]),
        )

    def _end_state(self, z):
        return np.array([z[-1]])


@register_model
class RateRamp(_NoiseModel):
    """Deterministic rate ramp: b(t) = b0 + R t (the IEEE 952 rate ramp).

    State [level, rate] with F = [[1, dt], [0, 1]], Q = 0; continuous
    A = [[0, 1], [0, 0]], Qc = 0. Fitted by ordinary least squares.

    Attributes
    ----------
    slope_ : float
        Ramp R in rad/s^2.
    level_ : float
        Rate at the last fit sample, rad/s.
    """

    kind = "rate-ramp"
    has_level = True
    min_samples = 3
    _learned_keys = ("slope", "level")

    def __init__(self, average: int = 1) -> None:
        self.average = average

    def _fit(self, y):
        self._fit_common(y)
        t = np.arange(y.size) * self.dt_
        tc = t - t.mean()
        self.slope_ = float(np.dot(tc, y - y.mean()) / np.dot(tc, tc))
        self.level_ = float(y.mean() + self.slope_ * (t[-1] - t.mean()))
        resid = y - (self.level_ + self.slope_ * (t - t[-1]))
        self.resid_var_ = float(np.dot(resid, resid) / max(y.size - 2, 1))
        self._end_state_ = np.array([self.level_, self.slope_])

    def _set_learned(self, slope, level=0.0):
        self.slope_ = float(slope)
        self.level_ = float(level)
        if not (math.isfinite(self.slope_) and math.isfinite(self.level_)):
            raise InputError("rate ramp slope and level must be finite")

    def _learned(self):
        return {"slope": self.slope_, "level": self.level_}

    def _physical(self):
        return {"R_rad_s2": self.slope_}

    def _core_state_space(self):
        dt = self.dt_
        P0 = np.diag([max(self.level_var_, 0.0), 0.0])
        return StateSpace(
            [[1.0, dt], [0.0, 1.0]],
            np.zeros((2, 2)),
            [1.0, 0.0],
            [self.level_, self.slope_],
            P0,
            dt,
            ["level", "rate"],
            0.0,
            ([[0.0, 1.0], [0.0, 0.0]], np.zeros((2, 2))),
        )

    def _prior_state(self):
        return np.array([self.level_, self.slope_])

    def _end_state(self, z):
        # the slope is the model; the level is the fixed-slope least-squares line's end value
        t = np.arange(z.size) * self.dt_
        level = float(np.mean(z - self.slope_ * (t - t[-1])))
        return np.array([level, self.slope_])


@register_model
class QuantizationNoise(_NoiseModel):
    """Quantisation noise: the rate of a white angle error, b[k] = e[k] - e[k-1].

    ``q2`` is the variance per sample of e in (rad/s)^2 (angle error / dt), so
    that the angle quantisation coefficient is ``Q = sqrt(q2) * dt`` rad
    (Allan deviation sqrt(3) Q / tau; a uniform quantiser of step q rad has
    Q = q / sqrt(12)). State [e[k], e[k-1]], F = [[0, 0], [1, 0]],
    H = [1, -1]. It has no continuous-time form (white angle noise has
    unbounded rate spectrum), so ``continuous`` is None.

    Fit: ``q2 = -(lag-1 autocovariance)`` of the demeaned series.
    """

    kind = "quantization-noise"
    min_samples = 10
    _learned_keys = ("q2",)

    def __init__(self, bias: str = "fit", average: int = 1) -> None:
        self.bias = bias
        self.average = average

    def _fit(self, y):
        z = self._fit_common(y)
        c1 = float(np.dot(z[:-1], z[1:]) / z.size)
        if c1 >= 0:
            raise ModelError(
                "quantization noise fit: lag-1 autocovariance is not negative; "
                "the series is not differenced white noise"
            )
        self.q2_ = -c1
        self._finish_fit(z)

    def _set_learned(self, q2):
        self.q2_ = positive("q2", q2)

    def _learned(self):
        return {"q2": self.q2_}

    def _physical(self):
        return {"Q_rad": math.sqrt(self.q2_) * self.dt_}

    def _core_state_space(self):
        q = self.q2_
        return StateSpace(
            [[0.0, 0.0], [1.0, 0.0]],
            [[q, 0.0], [0.0, 0.0]],
            [1.0, -1.0],
            [0.0, 0.0],
            [[q, 0.0], [0.0, q]],
            self.dt_,
            ["e", "e_prev"],
            0.0,
            None,
        )


#: Component names accepted by NoiseSum / fit_gmwm, and their classes.
NOISE_COMPONENTS = {
    "white-noise": WhiteNoise,
    "random-walk": RandomWalk,
    "gauss-markov": GaussMarkov,
    "rate-ramp": RateRamp,
    "quantization-noise": QuantizationNoise,
}
_ALIASES = {
    "wn": "white-noise",
    "white": "white-noise",
    "rw": "random-walk",
    "gm": "gauss-markov",
    "ar1": "gauss-markov",
    "dr": "rate-ramp",
    "ramp": "rate-ramp",
    "drift": "rate-ramp",
    "qn": "quantization-noise",
    "quantization": "quantization-noise",
    "quantisation": "quantization-noise",
}


def normalise_components(components):
    """Canonical component names (aliases wn, rw, gm/ar1, ramp/dr, qn; ``"2*gm"`` repeats)."""
    if isinstance(components, str):
        components = [c for c in components.replace("+", ",").split(",") if c.strip()]
    out = []
    for c in components:
        c = str(c).strip().lower()
        count = 1
        if "*" in c:
            k, c = c.split("*", 1)
            try:
                count = int(k)
            except ValueError:
                raise InputError(f"bad component repeat {k!r} in {c!r}") from None
            c = c.strip()
        c = _ALIASES.get(c, c)
        if c not in NOISE_COMPONENTS:
            raise InputError(
                f"unknown noise component {c!r}; use "
                f"{', '.join(NOISE_COMPONENTS)} (or wn, rw, gm, ramp, qn)"
            )
        out.extend([c] * count)
    if not out:
        raise InputError("a noise sum needs at least one component")
    for single in ("white-noise", "random-walk", "rate-ramp", "quantization-noise"):
        if out.count(single) > 1:
            raise InputError(
                f"{single} appears {out.count(single)} times: two of them are not "
                "identifiable (their sum is one of the same kind)"
            )
    return out
