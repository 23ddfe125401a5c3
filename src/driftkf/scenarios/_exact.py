"""The exact-filter oracle: the true drift model in an exact linear filter (private).

The attitude filter is an extended Kalman filter: even with the true drift
model in it (the ``oracle`` estimator) it is approximate, so it is not a
bound the other estimators cannot pass. ``oracle-exact`` is one:

*Drift at the filter step, exactly.* The gyro error a filter step sees is
the block mean of ``N`` samples of drift + white noise. For drift terms
defined per sample (Gauss-Markov, random walk, the Gauss-Markov terms of
``flicker``), the block means are not those terms at step ``T`` (a block
mean of an AR(1) is an ARMA(1,1)); the exact model carries each term's
state at the end of the block and the block mean ``m`` of their sum::

    s_k = F^N s_{k-1} + sum_l F^(N-l) w_l
    m_k = (1/N) h sum_i F^i s_{k-1} + (1/N) sum_l h (sum_(i>=l) F^(i-l)) w_l

(``l, i = 1..N`` the samples of block ``k``), with the joint covariance of
the two noise sums computed exactly. An ARIMA component held over its own
step ``T`` is exact at step ``T`` as it is. Deterministic parts (ramp,
temperature, thermal curve, steps, constant) are given exactly.

*The linear twin.* Along the true trajectory, the dead-reckoning attitude
error is linear in the gyro errors: ``psi_k = psi_{k-1} - T Rbar_k e_k``
(``Rbar_k`` the true mean attitude over the step, ``e_k`` the block mean of
gyro - true rate, taken from the simulated run itself), and the aiding
measures it linearly: tilt ``[psi_y, -psi_x] + v`` with ``v`` the run's own
accelerometer noise rotated to the navigation frame over the step, and the
reference ``psi + nu`` with the run's own reference noise. On these data,
with this model, the Kalman filter is the best linear estimator of the
attitude error and the drift (the model's second moments are exact; no
Gaussianity is needed for that), so its expected errors bound those of every
estimator built from a drift model and a linear filter. The twin drops only
what the linearisation drops (second order in the attitude error) and the
residual non-gravity acceleration below the accelerometer threshold.

Where no finite state space is exact (true power-law noise) the oracle uses
Gauss-Markov terms fitted to the true spectrum and says so (``approximate``);
replayed real drift has no true model, and no oracle.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
import scipy.optimize

from .._errors import ModelError
from ..models import arima_state_space
from ..simulation import flicker_terms, power_law_psd

__all__ = ["ExactModel", "exact_block_model", "power_law_gm_terms"]


class ExactModel:
    """Block-level state space of one axis's stochastic drift.

    Attributes
    ----------
    A, Q : ndarray (k, k)
        Transition and process noise from block to block.
    h : ndarray (k,)
        Read-out of the block mean of the drift.
    x0, P0 : ndarray
        Prior of the state before the first block.
    notes : list of str
        Where the model is not exact.
    """

    def __init__(self, A, Q, h, x0, P0, notes):
        self.A, self.Q, self.h, self.x0, self.P0, self.notes = A, Q, h, x0, P0, notes

    @property
    def n_states(self):
        return self.h.size


def power_law_gm_terms(B, alpha, f_lo, f_hi, per_decade=2):
    """GM terms (sigmas, taus) whose summed spectrum fits ``power_law_psd`` on [f_lo, f_hi].

    Non-negative least squares on the relative spectrum at log-spaced
    frequencies; correlation times ``1 / (2 pi f_i)`` at ``per_decade`` per decade.
    """
    decades = math.log10(f_hi / f_lo)
    k = max(2, int(math.ceil(decades * per_decade)) + 1)
    fc = np.logspace(math.log10(f_lo), math.log10(f_hi), k)
    taus = 1.0 / (2.0 * math.pi * fc)
    f = np.logspace(math.log10(f_lo), math.log10(f_hi), 20 * k)
    target = power_law_psd(f, B, alpha)
    # One-sided spectrum of a GM term of unit variance: 4 tau / (1 + (2 pi f tau)^2).
    G = 4.0 * taus[None, :] / (1.0 + (2.0 * math.pi * f[:, None] * taus[None, :]) ** 2)
    var, _ = scipy.optimize.nnls(G / target[:, None], np.ones(f.size))
    keep = var > 0
    return np.sqrt(var[keep]), taus[keep]


def _sample_terms(components, axis, fs, duration, T):
    """Sample-level diagonal terms (phi, q, prior variance) and ARIMA parts of one axis."""
    phis, qs, v0s, arima, notes = [], [], [], [], []

    def gm(sig, tau):
        phi = math.exp(-1.0 / (fs * tau))
        phis.append(phi)
        qs.append(sig * sig * (1.0 - phi * phi))
        v0s.append(sig * sig)

    for c in components:
        kind = c["kind"]
        if kind == "gauss_markov":
            if c["sigma"][axis] > 0:
                gm(float(c["sigma"][axis]), float(c["tau"][axis]))
        elif kind == "random_walk":
            K = float(c["K"][axis])
            if K > 0:
                phis.append(1.0)
                qs.append(K * K / fs)
                v0s.append(0.0)
        elif kind == "flicker":
            if c["B"][axis] > 0:
                for sg, tau in zip(
                    *flicker_terms(float(c["B"][axis]), c["tau_min"], c["tau_max"]), strict=True
                ):
                    gm(float(sg), float(tau))
        elif kind == "power_law":
            if c["B"][axis] > 0:
                sg, taus = power_law_gm_terms(
                    float(c["B"][axis]),
                    float(c.get("alpha", 1.0)),
                    1.0 / (2.0 * duration),
                    min(fs / 2.0, 4.0 / T),
                )
                for a, b in zip(sg, taus, strict=True):
                    gm(float(a), float(b))
                notes.append(
                    f"power-law drift approximated by {len(sg)} Gauss-Markov terms "
                    f"fitted to its spectrum (no finite state space is exact)"
                )
        elif kind == "arima":
            arima.append(c)
        elif kind == "replay":
            raise ModelError("replayed real drift has no true model: no oracle")
    return np.array(phis), np.array(qs), np.array(v0s), arima, notes


def _block_terms(phi, q, v0, N):
    """Exact block-level (A, Q, h, x0, P0) of diagonal sample-level terms: state [s_1..s_J, m]."""
    J = phi.size
    ell = np.arange(1, N + 1)
    unit = phi == 1.0  # random-walk terms (exactly 1: the sums are then counts)
    d = np.where(unit, 1.0, 1.0 - phi)
    # g_s[j, l] = phi_j^(N-l); g_m[j, l] = (1/N) sum_{i=l..N} phi_j^(i-l)
    pw = phi[:, None] ** (N - ell)[None, :]
    gm = np.where(
        unit[:, None],
        (N - ell + 1)[None, :] / N,
        (1.0 - phi[:, None] ** (N - ell + 1)[None, :]) / (N * d[:, None]),
    )
    A = np.zeros((J + 1, J + 1))
    A[np.arange(J), np.arange(J)] = phi**N
    # (1/N) sum_{i=1..N} phi^i
    A[J, :J] = np.where(unit, 1.0, phi * (1.0 - phi**N) / (N * d))
    Q = np.zeros((J + 1, J + 1))
    Q[np.arange(J), np.arange(J)] = q * np.sum(pw * pw, axis=1)
    Q[:J, J] = Q[J, :J] = q * np.sum(pw * gm, axis=1)
    Q[J, J] = float(np.sum(q * np.sum(gm * gm, axis=1)))
    h = np.zeros(J + 1)
    h[J] = 1.0
    return A, Q, h, np.zeros(J + 1), np.diag(np.r_[v0, 0.0])


def exact_block_model(components, axis, fs, N, T, duration):
    """The :class:`ExactModel` of ``axis``'s stochastic drift at step ``T = N / fs`` (or None).

    Raises
    ------
    ModelError
        A component without a true model (replayed real drift).
    """
    phi, q, v0, arima, notes = _sample_terms(components, axis, fs, duration, T)
    parts = []
    if phi.size:
        parts.append(_block_terms(phi, q, v0, N))
    for c in arima:
        if abs(c["step"] - T) > 1e-9 * T:
            raise ModelError(
                f"the exact oracle needs the ARIMA drift at the filter step: "
                f"arima.step = {c['step']} s, estimation.step = {T} s"
            )
        sig = float(c["sigma"][axis])
        mean = (
            float(c.get("intercept", 0.0)) / (1.0 - sum(c["ar"]))
            if c["ar"]
            else float(c.get("intercept", 0.0))
        )
        ss = arima_state_space(
            c["ar"], c["ma"], int(c["d"]), mean, sig * sig, T, variance_scale=max(sig * sig, 1e-30)
        )
        parts.append((ss.F, ss.Q, ss.H.reshape(-1), ss.x0, ss.P0))
    if not parts:
        return None
    A = scipy.linalg.block_diag(*(p[0] for p in parts))
    Q = scipy.linalg.block_diag(*(p[1] for p in parts))
    P0 = scipy.linalg.block_diag(*(p[4] for p in parts))
    h = np.concatenate([p[2] for p in parts])
    x0 = np.concatenate([p[3] for p in parts])
    return ExactModel(A, Q, h, x0, P0, notes)
