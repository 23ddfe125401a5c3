"""The one rule for "is this drift?", and the guards every noise-model fit goes through.

A fit can be *physically empty* while its optimiser reports success: a
Gauss-Markov term at tau = 5 ms is the sensor's internal filter, not drift; a
white-noise variance of 2.2e-308 makes a filter trust every sample; a model
with no term that wanders over seconds or longer tracks no drift at all. This
module holds the definitions, so that every place that fits, selects, reports
or exports a noise model applies the same ones:

- :data:`DRIFT_MIN_TAU_S`: a component is drift only if its time constant is
  at least 1 s (random walks and rate ramps have an infinite one). Faster
  Gauss-Markov terms are folded into white noise (:func:`fold_fast_terms`).
- :func:`white_noise_floor`: the white-noise variance per sample may not be
  below ``WHITE_FLOOR_FRACTION`` (1e-3) of the series' variance, nor below
  the variance of a uniform quantiser's error ``q^2 / 12`` when the
  quantisation step ``q`` is known. Below it, it is pinned at the floor.
- :func:`wv_adequacy`: a fit whose model wavelet variance lies outside the
  empirical 95% interval at more than ``INADEQUATE_SCALE_FRACTION`` (a
  quarter) of the scales is flagged as inadequate.
- :func:`is_drift_free`: no drift term at all; flagged wherever it is fitted
  or selected, and refused by the exports (a zero bias noise).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ._noise import WhiteNoise

if TYPE_CHECKING:
    from ..allan import WaveletVariance
    from ._base import DriftModel


__all__ = [
    "DRIFT_MIN_TAU_S",
    "WHITE_FLOOR_FRACTION",
    "INADEQUATE_SCALE_FRACTION",
    "DROPPED_VARIANCE",
    "term_time_constant",
    "is_drift_term",
    "is_drift_free",
    "white_noise_floor",
    "wv_adequacy",
    "fold_fast_terms",
    "drift_free_warning",
]

#: A component with a time constant below this many seconds is not drift.
DRIFT_MIN_TAU_S = 1.0
#: The white-noise variance may not go below this fraction of the series' variance.
WHITE_FLOOR_FRACTION = 1e-3
#: A fit outside the 95% interval of the wavelet variance at more scales than this is inadequate.
INADEQUATE_SCALE_FRACTION = 0.25
#: Variances at or below this are a term that GMWM dropped (set to zero).
DROPPED_VARIANCE = 1e-300

_VARIANCE_ATTR = {
    "white-noise": "sigma2_",
    "random-walk": "gamma2_",
    "gauss-markov": "sigma2_",
    "quantization-noise": "q2_",
}


def _terms(model):
    return list(model.terms_) if getattr(model, "kind", None) == "noise-sum" else [model]


def _is_dropped(term):
    attr = _VARIANCE_ATTR.get(term.kind)
    return attr is not None and getattr(term, attr) <= DROPPED_VARIANCE


def term_time_constant(term):
    """Time constant of one fitted noise term in seconds: Gauss-Markov tau, ``inf`` for a
    random walk or a rate ramp (they never return), 0 for white and quantisation noise."""
    if term.kind == "gauss-markov":
        return float(term.tau_)
    if term.kind in ("random-walk", "rate-ramp"):
        return math.inf
    return 0.0


def is_drift_term(term: DriftModel) -> bool:
    """A term that is drift by the one rule: time constant >= :data:`DRIFT_MIN_TAU_S` and not
    dropped (a zero variance, or a ramp of slope 0)."""
    if term.kind == "rate-ramp":
        return term.slope_ != 0.0  # type: ignore[attr-defined]  # a RateRamp
    return term_time_constant(term) >= DRIFT_MIN_TAU_S and not _is_dropped(term)


def is_drift_free(model: DriftModel) -> bool:
    """True when a fitted noise model (a term or a :class:`NoiseSum`) has no drift term."""
    return not any(is_drift_term(t) for t in _terms(model))


def drift_free_warning(model):
    """The sentence said wherever a drift-free model is fitted, selected or exported."""

    def describe(t):
        text = f"{t.kind} (tau {t.tau_:.3g} s)" if t.kind == "gauss-markov" else t.kind
        return text + " (variance 0: dropped)" if _is_dropped(t) else text

    kinds = ", ".join(describe(t) for t in _terms(model))
    return (
        f"no drift term: no component has a time constant of {DRIFT_MIN_TAU_S:g} s or more "
        f"with a non-zero variance ({kinds}); the model is white noise around a constant bias "
        "and a filter using it will not track drift"
    )


def white_noise_floor(series_variance: float, quant_step: float | None = None) -> float:
    """Smallest white-noise variance per sample a fit may report, (rad/s)^2.

    ``WHITE_FLOOR_FRACTION * series_variance``, and at least ``quant_step^2 / 12``
    (a uniform quantiser's error) when the rate quantisation step is known.
    """
    floor = WHITE_FLOOR_FRACTION * float(series_variance)
    if quant_step is not None and quant_step > 0:
        floor = max(floor, float(quant_step) ** 2 / 12.0)
    return floor


def wv_adequacy(wv: WaveletVariance, model_wv: np.ndarray) -> dict[str, Any]:
    """Where a fit's wavelet variance leaves the empirical 95% interval.

    Parameters
    ----------
    wv : WaveletVariance
        Empirical wavelet variance (with its 95% interval, ``alpha = 0.05``).
    model_wv : array_like
        The fitted model's wavelet variance at ``wv.scales``.

    Returns
    -------
    dict
        ``outside`` (count), ``n_scales``, ``outside_scales_s`` (list),
        ``max_fraction`` (the quarter) and ``adequate`` (bool).
    """
    theo = np.asarray(model_wv, dtype=np.float64)
    out = (theo < wv.ci_low) | (theo > wv.ci_high)
    n = int(theo.size)
    return {
        "outside": int(out.sum()),
        "n_scales": n,
        "outside_scales_s": [float(s) for s in np.asarray(wv.scales)[out]],
        "max_fraction": INADEQUATE_SCALE_FRACTION,
        "adequate": bool(out.sum() <= INADEQUATE_SCALE_FRACTION * n),
    }


def fold_fast_terms(terms):
    """Fold Gauss-Markov terms faster than :data:`DRIFT_MIN_TAU_S` into the white noise.

    A Gauss-Markov term with tau well below the scales that matter for drift
    is, at those scales, white noise of its long-run variance per sample
    ``sigma2 / (1 - phi)^2`` (the sum of its autocovariances; its Allan
    variance at tau >> its correlation time is the same). That variance is
    added to the white-noise term (created if absent).

    Returns
    -------
    (terms, folded) : list, list of float
        The new terms (the white noise first where it was created) and the
        time constants (s) of the folded terms.
    """
    keep, folded, extra = [], [], 0.0
    for t in terms:
        if t.kind == "gauss-markov" and t.tau_ < DRIFT_MIN_TAU_S:
            folded.append(float(t.tau_))
            if not _is_dropped(t):
                extra += t.sigma2_ / (1.0 - t.phi_) ** 2
        else:
            keep.append(t)
    if not folded:
        return list(terms), []
    white = next((t for t in keep if t.kind == "white-noise"), None)
    dt = terms[0].dt_
    base = 0.0 if white is None or _is_dropped(white) else white.sigma2_
    new_white = WhiteNoise.from_params(
        dt=dt, bias="none", sigma2=max(base + extra, np.finfo(float).tiny)
    )
    if white is None:
        return [new_white] + keep, folded
    return [new_white if t is white else t for t in keep], folded
