"""In-flight identification of the drift model: maximum likelihood of the attitude-mode filter.

A flight log without a still segment still tells the drift apart from the
motion when it carries an attitude reference (``ATT``, ``AHR2``, tlog
``ATTITUDE``): the gyro integrated between two reference samples differs
from the reference's own body rotation by the integral of the drift
(:mod:`driftkf.correction._attitude_ref`). The attitude-mode filter of log
correction (:func:`driftkf.correction._drift_filter.attitude_filter_model`: host
angle ``a = -(integral of the drift)`` + the drift model's states, the
reference as the measurement) has an exact Gaussian likelihood; this module
maximises it over the noise parameters of the drift model:

===========  =====================================================  ==============
parameter    meaning                                                bound (why)
===========  =====================================================  ==============
``N2``       white rate noise density^2 (rad^2/s; ``N`` is the      >= the physical floor
             angle random walk in rad/s/sqrt(Hz))                   (see below)
``s2``       Gauss-Markov stationary variance (rad/s)^2             (1e-16, 2.5e-3)
``tau``      Gauss-Markov correlation time (s)                      >= 1 s: a component
                                                                    faster than 1 s is not
                                                                    drift
``K2``       rate random walk^2 (rad^2/s^3), ``noise`` model only   (1e-22, 1e-6)
``r_ref``    variance of the reference attitude's noise (rad^2)     (1e-12, 1e-2)
===========  =====================================================  ==============

plus the constant bias (or the random-walk level), which is a state with a
broad prior (:data:`BIAS_P0`), not a parameter. The optimiser (scipy's
L-BFGS-B) works on the logarithms of the parameters, within the bounds.

**White-noise floor.** The per-sample white variance ``sigma2 = N2 / dt``
cannot go below ``max(q^2 / 12, 1e-3 var(high-passed gyro))`` (``q`` the
logged value's quantisation step, the high-passed gyro its first
differences over sqrt(2), which in flight also holds the vibration): a
white part that collapses lets the filter copy every sample into the drift.
When the optimum sits on the floor the fit says so (``flags``).

**Drift-free fits.** A fit whose Gauss-Markov variance sits on its lower
bound (and random walk, for ``noise``) has no term with a time constant of
1 s or more beyond the constant bias: it is flagged ``drift-free`` in
``flags`` and the warnings, never reported as a drift model that worked.

**Speed: the likelihood at the reference rate.** The gyro is logged at
25-400 Hz, the reference at about 10 Hz, and the reference is the only
measurement. Between two reference samples ``k`` gyro steps apart, the
400 Hz filter only predicts, so ``k`` predicts equal one exact step with
``F^k`` and ``Q_k = sum_{i<k} F^i Q F^i'`` (computed by doubling for every
distinct ``k``): the likelihood at the reference rate is the 400 Hz
likelihood exactly (tested against :func:`driftkf.kalman.batch_filter` on
the 400 Hz model), 40 times fewer steps.

**Uncertainty.** Standard errors from the observed information: the
numerical Hessian of the log-likelihood at the optimum in the
log-parameters (central differences), inverted, and transformed to each
reported parameter by the delta method. A parameter on a bound has no
standard error (``None``) and is held fixed in the Hessian.

**Dual-IMU check.** Two IMUs on one vehicle see the same rotation, so the
low-passed difference of their gyros is a reference-free observation of
the difference of their drifts. :func:`inter_imu_check` compares the Allan
variance of that difference (at 1-100 s) with what the two fitted models
predict for it (independent drifts: the sum of the two models' Allan
variances) and reports the ratio; a ratio far from 1 says the fitted drift
is too large or too small (or that the IMUs' drifts are correlated, e.g.
by temperature).

Minimums (:data:`MIN_GYRO_HZ`, :data:`MIN_SECONDS`, :data:`MIN_REFERENCE_SAMPLES`):
the gyro must be logged at 10 Hz or more (telemetry snapshots at 1-2.4 Hz
cannot be integrated), the reference must overlap the gyro for 60 s and
300 samples. Between :data:`MIN_OFFSET_SECONDS` (5 s, and
:data:`MIN_OFFSET_REFERENCE_SAMPLES` reference samples) and :data:`MIN_SECONDS`
only the constant bias + white noise (``offset`` model) is fitted in flight;
the comment at the constants derives the offset's standard error for an
overlap of T seconds and why 5 s.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.optimize import minimize

from .._errors import InputError, LogError, ModelError
from .._output import sha256_file
from ..logio._timestamps import median_step
from ..models import GaussMarkov, NoiseSum, RandomWalk, WhiteNoise
from ..models._gmwm import haar_wv_ar1, haar_wv_random_walk, haar_wv_white
from ..models._guards import DRIFT_MIN_TAU_S, WHITE_FLOOR_FRACTION, white_noise_floor
from ..models._modelset import ModelSet
from ..statespace import power_table
from ._attitude_ref import body_increments, euler_to_quat
from ._drift_filter import HOST_P0
from ._log_fit import fit_log, parse_segment
from ._log_input import _attitude_refs, union_segments
from ._metrics import overlapping_adev
from ._robust import bridge_nonfinite
from ._timegrid import place_on_grid

__all__ = [
    "InflightFit",
    "fit_inflight",
    "inflight_loglik",
    "inter_imu_check",
    "resolve_source",
    "SourceChoice",
    "declare_still",
    "SOURCES",
    "WHAT_WOULD_WORK",
    "rate_at_least",
    "usable_reference",
    "AUTO_REFERENCES",
    "MIN_GYRO_HZ",
    "MIN_SECONDS",
    "MIN_OFFSET_SECONDS",
    "MIN_OFFSET_REFERENCE_SAMPLES",
    "MIN_REFERENCE_SAMPLES",
    "BIAS_P0",
    "INFLIGHT_MODELS",
    "TAU_MIN_S",
]

#: Slowest gyro (Hz) whose integral between reference samples means something.
MIN_GYRO_HZ = 10.0
#: Relative tolerance on a rate: a 9.99 Hz log is a 10 Hz log with a jittery clock.
RATE_RTOL = 0.02
#: Shortest reference overlap (s) for the full in-flight fit (white + Gauss-Markov).
MIN_SECONDS = 60.0
#: Fewest reference samples in the overlap (full fit).
MIN_REFERENCE_SAMPLES = 300
# The offset-only fit needs far less than the models with a time constant (which must see the
# drift change: several tau, hence MIN_SECONDS). Its only drift parameter is the bias b, the
# slope of the gyro-minus-reference angle. Over an overlap of T s with reference samples at
# f_r Hz, reference noise sigma_r (rad) and gyro white noise N (rad/s/sqrt(Hz)), its standard
# error is about
#     se(b) = sqrt(N^2 / T + 12 sigma_r^2 / (f_r T^3))
# (the white noise integrates to an angle random walk, whose slope over T has variance N^2/T;
# the reference noise gives the least-squares slope of f_r T points, 12 sigma_r^2/(f_r T^3);
# the exact GLS value is within 10% of this on the shared logs' fitted values). The reference
# term falls as T^-3/2 and drops below the white term beyond T_x = (sigma_r/N) sqrt(12/f_r),
# at most 1.9 s in the shared flight logs (px4_sample_px4_events' z axis); beyond it the
# offset is as precise as the mean of a still segment of the same length (N/sqrt(T)), which
# detect_still_segments accepts from 5 s (its min_duration). At 5 s the reference noise adds
# at most 7% to se(b), and se(b) is 3.7e-5 rad/s (a PX4 log at 200 Hz) to 5e-3 rad/s (a
# vibrating copter's 25 Hz IMU): sqrt(2) more than at 10 s. Shorter is not allowed: the
# reference term takes over (x2.8 per halving), and an error of the reference that changes
# slowly over the window (the heading of an EKF converging after start-up) is taken for bias
# as (change)/T, e.g. 0.01 rad over 5 s is 2e-3 rad/s. docs/correction.md has the table.
#: Shortest overlap (s) for the offset-only in-flight fit (white noise + constant bias).
MIN_OFFSET_SECONDS = 5.0
#: Fewest reference samples for the offset-only fit: the white and reference variances are
#: estimated beside the bias (the relative error of a variance from n samples is sqrt(2/n):
#: 32% at 20); a reference at 10 Hz has 50 in 5 s, one at 1 Hz needs 20 s.
MIN_OFFSET_REFERENCE_SAMPLES = 20
#: Prior variance (rad/s)^2 of the constant bias (or random-walk level): broad, about 1 deg/s.
BIAS_P0 = 0.02**2
#: No Gauss-Markov term faster than this (s): the one rule for "not drift" (models._guards).
TAU_MIN_S = DRIFT_MIN_TAU_S

MIN_SAMPLES_OFFSET_TEXT = "16 samples or more"

#: Models the in-flight likelihood fits; ``offset`` is the fallback on short logs.
INFLIGHT_MODELS = ("gm", "noise", "offset")

# log-parameter bounds that are not data dependent
_S2_BOUNDS = (1e-16, 2.5e-3)
_K2_BOUNDS = (1e-22, 1e-6)
_REF_BOUNDS = (1e-12, 1e-2)
_TAU_MAX_FACTOR = 20.0  # tau <= 20 x the fitted duration (beyond: a constant over this log)


def rate_at_least(rate_hz, need_hz, rtol=RATE_RTOL):
    """True when ``rate_hz`` is ``need_hz`` or more, to a relative ``rtol`` (clock jitter)."""
    return bool(math.isfinite(rate_hz) and rate_hz >= need_hz * (1.0 - rtol))


# ------------------------------------------------------------------------------ result


@dataclass
class InflightFit:
    """What :func:`fit_inflight` found for one IMU.

    Attributes
    ----------
    imu : str
    reference : str
        The attitude reference used (``ATT``, ``AHR2``, ``ATTITUDE``, ``vehicle_attitude``).
    models : dict
        Axis (``x``, ``y``, ``z``) -> fitted drift model (:class:`driftkf.NoiseSum` at the
        gyro's step ``dt_``), usable by the correction filters. An axis without a heading
        reference (``z`` with a constant yaw) has no model.
    params : dict
        Axis -> {parameter: value}: ``white_sigma2`` ((rad/s)^2 per sample), ``arw_rad_s_sqrt_hz``,
        ``gm_tau_s``, ``gm_sigma_rad_s``, ``rrw_rad_s_sqrt_s`` (``noise``), ``ref_sigma_rad``,
        ``bias_rad_s`` (filtered at the end of the data).
    stderr : dict
        Axis -> {parameter: standard error or None (parameter on a bound)}.
    loglik : dict
        Axis -> maximised log-likelihood.
    flags : dict
        Axis -> list of str: ``white-floor`` (white variance pinned at the floor),
        ``white-unidentified`` (the likelihood is flat in it: not an estimate),
        ``tau-min`` + ``offset-fallback`` (a component faster than 1 s: not drift, the axis
        gets the offset model),
        ``drift-free`` (no drift term left), ``tau-max`` (tau on its upper bound),
        ``tau-unidentified`` (the standard error of log tau is 1 or more: the likelihood is
        nearly flat in tau, whose value is not a measurement).
    white_floor : dict
        Axis -> the white-noise floor (rad/s)^2 per sample and how it was set.
    method : str
        ``inflight-mle`` + the model fitted, e.g. ``inflight-mle gm``.
    model : str
        The model fitted (``gm``, ``noise`` or ``offset``).
    axis_model : dict
        Axis -> the model that axis ended with: ``offset`` where the Gauss-Markov tau sat on
        its 1 s bound (flags ``tau-min``, ``offset-fallback``: not drift).
    requested : str
        The model asked for.
    warnings : list of str
    n_samples : int
        Gyro samples used (per axis).
    n_reference : int
        Reference samples used.
    duration_s : float
        Span of the reference samples used (s).
    dt : float
        Gyro step (s): the models' step.
    window : tuple
        (t_start, t_end) actually used (s, log time axis).
    """

    imu: str
    reference: str
    models: dict
    params: dict
    stderr: dict
    loglik: dict
    flags: dict
    white_floor: dict
    method: str
    model: str
    requested: str
    warnings: list = field(default_factory=list)
    n_samples: int = 0
    n_reference: int = 0
    duration_s: float = 0.0
    dt: float = math.nan
    window: tuple = (math.nan, math.nan)
    axis_model: dict = field(default_factory=dict)

    def to_dict(self):
        """JSON-ready summary (no model objects: those go to the model file)."""
        return {
            "imu": self.imu,
            "reference": self.reference,
            "method": self.method,
            "model": self.model,
            "requested": self.requested,
            "axis_model": self.axis_model,
            "window_s": [float(self.window[0]), float(self.window[1])],
            "n_samples": int(self.n_samples),
            "n_reference": int(self.n_reference),
            "duration_s": float(self.duration_s),
            "step_s": float(self.dt),
            "params": self.params,
            "stderr": self.stderr,
            "loglik": self.loglik,
            "flags": self.flags,
            "white_floor": self.white_floor,
            "warnings": list(self.warnings),
        }


# ---------------------------------------------------------------------- the numba kernel


#: Relative change of the posterior covariance below which the filter is in steady state.
_STEADY_TOL = 1e-13


@njit(cache=True, nogil=True)
def _ref_rate_filter(Fk, Qk, x0, P0, idx, z, r):
    """Log-likelihood of scalar measurements ``z`` of state 0, ``k = ks[idx[j]]`` steps apart
    (``Fk[u], Qk[u]``: ``(F^k, Q_k)`` of ``ks[u]``, :func:`~driftkf.statespace.power_table`).

    Once the posterior covariance repeats (to ``_STEADY_TOL``) between two
    steps with the same ``k``, the gain is frozen until ``k`` changes (as
    :func:`driftkf.kalman.batch_filter` does), so a regular reference costs
    one ``F x`` and one ``K y`` per sample.

    Returns (loglik, x_last, P_last, status): status -1 on success, else the
    step where the innovation variance was not positive.
    """
    n = x0.shape[0]
    x = x0.copy()
    xn = np.empty(n)
    P = P0.copy()
    FP = np.empty((n, n))
    P_prev = np.full((n, n), np.nan)
    K = np.empty(n)
    ll = 0.0
    log2pi = math.log(2.0 * math.pi)
    steady = False
    steady_u = -1
    S = 1.0
    c_S = 0.0
    prev_u = -1
    for j in range(z.size):
        u = idx[j]
        F = Fk[u]
        for a in range(n):
            s = 0.0
            for b in range(n):
                s += F[a, b] * x[b]
            xn[a] = s
        for a in range(n):
            x[a] = xn[a]
        zj = z[j]
        if steady and u == steady_u and not math.isnan(zj):
            y = zj - x[0]
            for a in range(n):
                x[a] += K[a] * y
            ll += c_S - 0.5 * y * y / S
            continue
        steady = False
        # P = F P F' + Q (F is mostly zeros: host row, diagonal drift block)
        for a in range(n):
            for b in range(n):
                s = 0.0
                for c in range(n):
                    f = F[a, c]
                    if f != 0.0:
                        s += f * P[c, b]
                FP[a, b] = s
        Qu = Qk[u]
        for a in range(n):
            for b in range(a, n):
                s = Qu[a, b]
                for c in range(n):
                    f = F[b, c]
                    if f != 0.0:
                        s += FP[a, c] * f
                P[a, b] = s
                P[b, a] = s
        if math.isnan(zj):
            prev_u = -1
            continue
        S = P[0, 0] + r
        if not S > 0.0:
            return ll, x, P, j
        y = zj - x[0]
        for a in range(n):
            K[a] = P[a, 0] / S
        for a in range(n):
            x[a] += K[a] * y
        # scalar update P - K S K', kept symmetric
        for a in range(n):
            for b in range(a, n):
                v = P[a, b] - K[a] * K[b] * S
                P[a, b] = v
                P[b, a] = v
        c_S = -0.5 * (log2pi + math.log(S))
        ll += c_S - 0.5 * y * y / S
        if u == prev_u:
            same = True
            for a in range(n):
                for b in range(a, n):
                    d = P[a, b] - P_prev[a, b]
                    if d * d > _STEADY_TOL * _STEADY_TOL * abs(P[a, a] * P[b, b]):
                        same = False
                        break
                if not same:
                    break
            if same:
                steady = True
                steady_u = u
        for a in range(n):
            for b in range(n):
                P_prev[a, b] = P[a, b]
        prev_u = u
    return ll, x, P, -1


# ------------------------------------------------------------------------- the model

_PARAMS = {
    "gm": ("N2", "s2", "tau", "r_ref"),
    "noise": ("N2", "s2", "tau", "K2", "r_ref"),
    "offset": ("N2", "r_ref"),
}


def _matrices(kind, p, dt, r_q):
    """400 Hz-step matrices (F1, Q1, x0, P0) of the attitude filter for parameters ``p``.

    States: host angle, then bias (``gm``, ``offset``) or random-walk level
    (``noise``), then the Gauss-Markov state (``gm``, ``noise``). The same
    model as :func:`driftkf.correction._drift_filter.attitude_filter_model` (that is,
    :func:`driftkf.augment.augment_matrices`) builds from the exported drift model
    (tested); written out here because the optimiser rebuilds it at every evaluation
    of the likelihood, where a general augmentation would cost more than the filter.
    """
    n = 2 if kind == "offset" else 3
    F = np.eye(n)
    F[0, 1:] = -dt
    Q = np.zeros((n, n))
    Q[0, 0] = dt * p["N2"] + dt * dt * r_q
    P0 = np.zeros((n, n))
    P0[0, 0] = HOST_P0
    P0[1, 1] = BIAS_P0
    if n == 3:
        phi = math.exp(-dt / p["tau"])
        F[2, 2] = phi
        Q[2, 2] = p["s2"] * (1.0 - phi * phi)
        P0[2, 2] = p["s2"]
    if kind == "noise":
        Q[1, 1] = p["K2"] * dt
    return F, Q, np.zeros(n), P0


@dataclass
class _AxisData:
    z: np.ndarray  # (m,) measurements at the reference samples (rad)
    ks: np.ndarray  # distinct step counts between measurements
    idx: np.ndarray  # (m,) index into ks per measurement
    dt: float  # gyro grid step (s)
    r_q: float  # quantisation variance (rad/s)^2 of the logged gyro
    floor: float  # white variance floor per sample (rad/s)^2
    floor_how: str
    var_hp: float  # variance of the high-passed gyro per sample (rad/s)^2
    duration: float


def inflight_loglik(kind, params, data):
    """Log-likelihood of the attitude-mode filter at the reference rate.

    Parameters
    ----------
    kind : {"gm", "noise", "offset"}
    params : dict
        ``N2`` (rad^2/s), ``s2`` ((rad/s)^2), ``tau`` (s), ``K2`` (rad^2/s^3), ``r_ref`` (rad^2).
    data : _AxisData

    Returns
    -------
    loglik : float
    x_last, P_last : ndarray
        Filtered state (host angle, bias or level, Gauss-Markov) after the last reference sample.
    """
    F1, Q1, x0, P0 = _matrices(kind, params, data.dt, data.r_q)
    Fk, Qk = power_table(F1, Q1, data.ks)
    ll, x, P, status = _ref_rate_filter(Fk, Qk, x0, P0, data.idx, data.z, float(params["r_ref"]))
    if status >= 0:
        return -math.inf, x, P
    return ll, x, P


# ------------------------------------------------------------------------- the data

#: References ``auto`` tries, in this order.
AUTO_REFERENCES = ("ATT", "AHR2", "ATTITUDE", "vehicle_attitude")


def usable_reference(attitude, reference="auto", *, names=AUTO_REFERENCES):
    """The attitude reference to use: (name, data) or (None, reason).

    ``attitude`` maps ``ATT``/``AHR2``/``ATTITUDE``/``vehicle_attitude`` to
    ``{"t", "roll", "pitch", "yaw"}`` (rad); ``auto`` tries ``names`` in order.
    A reference whose roll and pitch never change (a dead channel: all zeros) is not one.
    """
    names = tuple(names) if reference == "auto" else (reference,)
    dead = []
    for name in names:
        att = attitude.get(name)
        if att is None:
            continue
        if np.ptp(att["roll"]) > 0 or np.ptp(att["pitch"]) > 0:
            return name, att
        dead.append(name)
    if dead:
        return None, f"{', '.join(dead)} logged but dead (roll and pitch never change)"
    have = ", ".join(sorted(attitude)) or "none"
    want = " / ".join(names)
    return None, f"no {want} attitude reference (found: {have})"


def _attitude_of(log):
    """``{name: {t, roll, pitch, yaw}}`` from a LogInput or a LogData."""
    att = getattr(log, "attitude", None)
    if isinstance(att, dict):
        return att
    return _attitude_refs(log.references)


def _find_imu(log, imu):
    for s in log.imus:
        if s.name == imu:
            return s
    names = ", ".join(s.name for s in log.imus)
    raise InputError(f"no IMU {imu!r} in {log.path}; IMUs: {names}")


def _heading(yaw):
    yaw = np.asarray(yaw)
    return bool(yaw.size > 1 and np.ptp(yaw) > 0 and np.any(yaw != 0))


def _white_floor(values, quantisation):
    """(floor, how it was set, variance of the high-passed gyro, quantisation variance).

    :func:`driftkf.models._guards.white_noise_floor` of the high-passed gyro's variance: in
    flight the gyro's own variance is the motion's, its first differences over sqrt(2) are
    the white part plus the vibration.
    """
    d = np.diff(np.asarray(values, dtype=np.float64))
    var_hp = float(np.var(d) / 2.0) if d.size >= 2 else 0.0
    q2 = (quantisation * quantisation / 12.0) if quantisation else 0.0
    floor = white_noise_floor(var_hp, quantisation)
    if q2 >= WHITE_FLOOR_FRACTION * var_hp:
        return floor, f"quantisation step^2/12 ({quantisation:.3g} rad/s)", var_hp, q2
    return floor, f"{WHITE_FLOOR_FRACTION:g} x variance of the high-passed gyro", var_hp, q2


def _prepare(imu, att, ref_name, t_start, t_end, heading):
    """Per axis :class:`_AxisData` (None for an unobservable axis), plus counts."""
    times = np.asarray(imu.gyro[0].times, dtype=np.float64)
    lo = -math.inf if t_start is None else float(t_start)
    hi = math.inf if t_end is None else float(t_end)
    if not hi > lo:
        raise InputError(f"t_end ({hi:g} s) must be after t_start ({lo:g} s)")
    sel = (times >= lo) & (times < hi)
    if np.count_nonzero(sel) < 2:
        raise ModelError(f"{imu.name}: fewer than two gyro samples in {lo:g}-{hi:g} s")
    grid = place_on_grid(times[sel])
    times = grid.times  # corrupt stamps repaired, as the correction's filters see them
    # a non-finite sample is missing: bridged in time, as the attitude mode does
    gyro = bridge_nonfinite(
        times, np.stack([np.asarray(c.values, dtype=np.float64)[sel] for c in imu.gyro], axis=1)
    )
    t_ref = np.asarray(att["t"], dtype=np.float64)
    inside = (t_ref >= times[0]) & (t_ref <= times[-1])
    t_ref = t_ref[inside]
    yaw = att["yaw"][inside] if heading else np.zeros(int(np.count_nonzero(inside)))
    q_ref = euler_to_quat(att["roll"][inside], att["pitch"][inside], yaw)
    if t_ref.size < 2:
        raise ModelError(f"{imu.name}: {ref_name} does not overlap the gyro samples")
    # the same measurement as the attitude mode (drift_measurements), at the reference samples
    dtg = np.diff(times)
    G = np.zeros_like(gyro)
    np.cumsum(0.5 * (gyro[1:] + gyro[:-1]) * dtg[:, None], axis=0, out=G[1:])
    G_ref = np.stack([np.interp(t_ref, times, G[:, i]) for i in range(3)], axis=1)
    cum = np.zeros((t_ref.size, 3))
    np.cumsum(body_increments(q_ref), axis=0, out=cum[1:])
    z = cum - (G_ref - G_ref[0])
    # grid slot of each reference sample, as the attitude mode places it
    slot = grid.slots[np.clip(np.searchsorted(times, t_ref), 0, times.size - 1)]
    steps = np.diff(np.concatenate([[-1], slot]))
    keep = steps > 0  # two reference samples in one slot: keep the first
    z, steps = z[keep], steps[keep]
    ks, idx = np.unique(steps, return_inverse=True)
    duration = float(t_ref[-1] - t_ref[0])
    out = {}
    for i, ch in enumerate(imu.gyro):
        floor, how, var_hp, r_q = _white_floor(gyro[:, i], ch.quantisation)
        out[ch.axis] = _AxisData(
            z=np.ascontiguousarray(z[:, i]),
            ks=ks.astype(np.int64),
            idx=idx.astype(np.int64),
            dt=grid.dt,
            r_q=r_q,
            floor=floor,
            floor_how=how,
            var_hp=var_hp,
            duration=duration,
        )
    return out, times.size, int(z.shape[0]), duration, grid.dt, (float(times[0]), float(times[-1]))


# ---------------------------------------------------------------------- optimisation


def _bounds(kind, data):
    N2_lo = max(data.floor, 1e-30) * data.dt
    N2_hi = max(10.0 * data.var_hp * data.dt, 100.0 * N2_lo)
    b = {
        "N2": (N2_lo, N2_hi),
        "s2": _S2_BOUNDS,
        "K2": _K2_BOUNDS,
        "r_ref": _REF_BOUNDS,
        "tau": (TAU_MIN_S, max(_TAU_MAX_FACTOR * data.duration, 10.0 * TAU_MIN_S)),
    }
    return [b[name] for name in _PARAMS[kind]]


def _starts(kind, data, bounds):
    """A few starting points (log-parameters), the best of which the optimiser refines."""
    names = _PARAMS[kind]
    dz = np.diff(data.z)
    dstep = float(np.median(data.ks)) * data.dt
    # robust spread of the reference increments: reference noise and white noise together
    mad = float(np.median(np.abs(dz - np.median(dz)))) * 1.4826 if dz.size > 2 else 1e-3
    r0 = max(mad * mad / 4.0, 1e-10)
    N20 = max(mad * mad / 2.0 / max(dstep, 1e-9), 1e-30)
    # the drift seen as a slope of z over 10 s windows: its spread ~ the drift's sd
    w = max(int(round(10.0 / max(dstep, 1e-9))), 2)
    m = data.z.size // w
    if m >= 3:
        slopes = -(data.z[w - 1 : m * w : w] - data.z[0 : m * w : w]) / ((w - 1) * dstep)
        s20 = max(float(np.var(slopes)), 1e-12)
    else:
        s20 = 1e-6
    starts = []
    for tau0 in (20.0, 200.0, 1000.0):
        for nscale in (1.0, 0.1):
            p = {"N2": N20 * nscale, "s2": s20, "tau": tau0, "K2": 1e-12, "r_ref": r0}
            starts.append(
                np.array(
                    [
                        np.clip(math.log(p[nm]), math.log(lo), math.log(hi))
                        for nm, (lo, hi) in zip(names, bounds, strict=True)
                    ]
                )
            )
        if kind == "offset":
            break
    return starts


def _optimise(kind, data):
    names = _PARAMS[kind]
    bounds = _bounds(kind, data)
    lb = np.log([b[0] for b in bounds])
    ub = np.log([b[1] for b in bounds])
    scale = max(1.0, float(data.z.size))

    def nll(u):
        p = dict(zip(names, np.exp(u), strict=True))
        ll = inflight_loglik(kind, p, data)[0]
        return -ll / scale if math.isfinite(ll) else 1e30

    starts = _starts(kind, data, bounds)
    vals = [nll(s) for s in starts]
    u0 = starts[int(np.argmin(vals))]
    opts = {"maxiter": 300, "ftol": 1e-10, "gtol": 1e-6, "eps": 1e-6}
    res = minimize(nll, u0, method="L-BFGS-B", bounds=list(zip(lb, ub, strict=True)), options=opts)
    u = np.clip(res.x, lb, ub)
    at_lo = u - lb < 1e-3
    at_hi = ub - u < 1e-3
    return names, u, lb, ub, at_lo, at_hi, -nll(u) * scale


def _hessian(f, u, free, h=1e-2):
    """Central-difference Hessian of ``f`` at ``u`` over the ``free`` coordinates."""
    k = np.flatnonzero(free)
    H = np.zeros((k.size, k.size))
    f0 = f(u)
    for a, i in enumerate(k):
        e_i = np.zeros_like(u)
        e_i[i] = h
        H[a, a] = (f(u + e_i) - 2 * f0 + f(u - e_i)) / (h * h)
        for b in range(a):
            j = k[b]
            e_j = np.zeros_like(u)
            e_j[j] = h
            H[a, b] = H[b, a] = (
                f(u + e_i + e_j) - f(u + e_i - e_j) - f(u - e_i + e_j) + f(u - e_i - e_j)
            ) / (4 * h * h)
    return k, H


def _log_param_cov(kind, data, names, u, free):
    """Covariance of the free log-parameters from the observed information (None: singular)."""

    def ll(v):
        return inflight_loglik(kind, dict(zip(names, np.exp(v), strict=True)), data)[0]

    k, H = _hessian(ll, u, free)
    cov = np.full((len(names), len(names)), np.nan)
    if k.size == 0:
        return cov
    info = -H
    try:
        w = np.linalg.eigvalsh(info)
        if not np.all(np.isfinite(w)) or w.min() <= 0:
            return cov
        c = np.linalg.inv(info)
    except np.linalg.LinAlgError:
        return cov
    cov[np.ix_(k, k)] = c
    return cov


def _report(kind, names, u, cov, x_last, dt):
    """Physical parameters and their standard errors (delta method from log-parameters)."""
    p = dict(zip(names, np.exp(u), strict=True))
    se_log = {
        nm: math.sqrt(cov[i, i]) if np.isfinite(cov[i, i]) and cov[i, i] >= 0 else None
        for i, nm in enumerate(names)
    }

    def se_of(nm, power):
        # value = p[nm]**power -> se = |power| * value * se(log p[nm])
        s = se_log.get(nm)
        return None if s is None else float(abs(power) * p[nm] ** power * s)

    params = {
        "white_sigma2": p["N2"] / dt,
        "arw_rad_s_sqrt_hz": math.sqrt(p["N2"]),
        "ref_sigma_rad": math.sqrt(p["r_ref"]),
        "bias_rad_s": float(x_last[1]),
    }
    stderr = {
        "white_sigma2": se_of("N2", 1.0) and se_of("N2", 1.0) / dt,
        "arw_rad_s_sqrt_hz": se_of("N2", 0.5),
        "ref_sigma_rad": se_of("r_ref", 0.5),
    }
    if kind in ("gm", "noise"):
        params.update({"gm_tau_s": p["tau"], "gm_sigma_rad_s": math.sqrt(p["s2"])})
        stderr.update({"gm_tau_s": se_of("tau", 1.0), "gm_sigma_rad_s": se_of("s2", 0.5)})
    if kind == "noise":
        params["rrw_rad_s_sqrt_s"] = math.sqrt(p["K2"])
        stderr["rrw_rad_s_sqrt_s"] = se_of("K2", 0.5)
    return {k: float(v) for k, v in params.items()}, stderr


def _build_model(kind, p, dt, x_last):
    """The fitted drift model (a NoiseSum at the gyro step), its state at the end of the data."""
    terms = [WhiteNoise.from_params(dt=dt, bias="none", sigma2=p["N2"] / dt)]
    if kind == "noise":
        rw = RandomWalk.from_params(dt=dt, gamma2=p["K2"] * dt)
        rw.level_var_ = BIAS_P0
        terms.append(rw)
    if kind in ("gm", "noise"):
        phi = math.exp(-dt / p["tau"])
        terms.append(
            GaussMarkov.from_params(dt=dt, bias="none", phi=phi, sigma2=p["s2"] * (1.0 - phi * phi))
        )
    bias = "none" if kind == "noise" else "fit"
    model = NoiseSum.from_terms(terms, mean=float(x_last[1]) if bias == "fit" else 0.0, bias=bias)
    model.level_var_ = BIAS_P0
    # end state: the drift states after the last reference sample (bias is the mean)
    model._end_state_ = np.asarray(x_last[2:] if bias == "fit" else x_last[1:], dtype=np.float64)
    return model


def _fit_axis(kind, data):
    names, u, lb, ub, at_lo, at_hi, ll = _optimise(kind, data)
    p = dict(zip(names, np.exp(u), strict=True))
    _, x_last, _ = inflight_loglik(kind, p, data)
    cov = _log_param_cov(kind, data, names, u, ~(at_lo | at_hi))
    params, stderr = _report(kind, names, u, cov, x_last, data.dt)
    flags = []
    pos = {nm: i for i, nm in enumerate(names)}
    if at_lo[pos["N2"]]:
        flags.append("white-floor")
    elif not _identified(cov, pos["N2"]):
        flags.append("white-unidentified")
    drift_terms = [nm for nm in ("s2", "K2") if nm in pos]
    if drift_terms and all(at_lo[pos[nm]] for nm in drift_terms):
        flags.append("drift-free")
    if "tau" in pos and at_hi[pos["tau"]]:
        flags.append("tau-max")
    if "tau" in pos and at_lo[pos["tau"]]:
        flags.append("tau-min")
    on_bound = at_lo | at_hi  # tau-min, tau-max
    if (
        "tau" in pos
        and not on_bound[pos["tau"]]
        and "drift-free" not in flags  # no drift term: no time constant to identify
        and not _identified(cov, pos["tau"])
    ):
        flags.append("tau-unidentified")
    return _build_model(kind, p, data.dt, x_last), params, stderr, float(ll), flags


def _identified(cov, i):
    """Whether the likelihood pins log-parameter ``i`` to better than a factor e (the
    standard error of its log below 1)."""
    return bool(np.isfinite(cov[i, i]) and cov[i, i] < 1.0)


_FLAG_TEXT = {
    "white-floor": "white-noise variance pinned at its physical floor ({floor}): the likelihood "
    "wanted less, which would let the filter copy every sample into the drift",
    "white-unidentified": "the likelihood is flat in the white-noise variance (the reference "
    "cannot see it): its value is a starting guess above the floor, not "
    "an estimate",
    "drift-free": "drift-free fit: no drift term (time constant of 1 s or more) beyond the "
    "constant bias; the correction removes a constant offset only",
    "tau-max": "Gauss-Markov tau on its upper bound ({tau:.0f} s, 20 x the data): over this "
    "log the drift is indistinguishable from a constant or a random walk",
    "tau-unidentified": "Gauss-Markov tau not identified ({tau:.3g} s, standard error "
    "{tau_se}): the likelihood is nearly flat in it over this log, so the value is where "
    "the optimiser stopped, not a measured time constant",
    "tau-min": "Gauss-Markov tau on its lower bound (1 s): the likelihood wanted a faster "
    "component, which is not drift (the reference's own error or a timing offset)",
    "offset-fallback": "fitted with the offset model (constant bias + white noise) instead: "
    "beyond the constant bias, what the reference sees changes faster "
    "than drift",
}


def _se_text(se):
    return "none: the information matrix is singular there" if se is None else f"{se:.3g} s"


def _fit_axis_guarded(kind, data):
    """_fit_axis, and the offset model instead where the Gauss-Markov tau sits on its 1 s bound.

    A likelihood that wants a component faster than 1 s has found the reference's own error
    or a timing offset, not drift (the project's rule): modelling it as drift would copy the
    reference's error into the corrected gyro. Returns (..., kind actually fitted).
    """
    out = _fit_axis(kind, data)
    if kind == "offset" or "tau-min" not in out[4]:
        return out + (kind,)
    m, params, stderr, ll, flags = _fit_axis("offset", data)
    return m, params, stderr, ll, ["tau-min", "offset-fallback"] + flags, "offset"


def _map_axes(kind, datas):
    """_fit_axis_guarded over the axes, in threads (the likelihood kernel releases the GIL)."""
    workers = min(len(datas), os.cpu_count() or 1)
    if workers <= 1:
        return [_fit_axis_guarded(kind, d) for d in datas]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(lambda d: _fit_axis_guarded(kind, d), datas))


def fit_inflight(
    log, imu, *, model="gm", t_start=None, t_end=None, reference="auto", progress=False, axes=None
):
    """Fit the drift model of one IMU from the flight itself (no still segment needed).

    Parameters
    ----------
    log : LogData or LogInput
        What :func:`driftkf.read_log` returns (or the correction's
        :class:`~driftkf.correction._log_input.LogInput`).
    imu : str
        The IMU's name (``log.imus[i].name``).
    model : {"gm", "noise", "offset", "arima", "wavelet-ar"}
        ``gm``: white noise + Gauss-Markov + constant bias; ``noise``: white
        noise + rate random walk + Gauss-Markov; ``offset``: white noise +
        constant bias. ``arima`` and ``wavelet-ar`` have no form this
        likelihood can fit: ``gm`` is fitted instead, with a warning.
    t_start, t_end : float, optional
        Use the data in ``[t_start, t_end)`` only (seconds, the log's time axis).
    reference : {"auto", "ATT", "AHR2", "ATTITUDE", "vehicle_attitude"}
    progress : bool
        Print one line per axis (the fit takes about a second per axis).
    axes : sequence of str, optional
        Fit only these axes (default all the reference makes observable).

    Returns
    -------
    InflightFit

    Raises
    ------
    LogError
        No usable attitude reference, or a gyro too slow to integrate.
    ModelError
        Too little data in the window (the message says how much is needed).
    InputError
        Unknown IMU, model or reference; a bad window.
    """
    if model not in INFLIGHT_MODELS + ("arima", "wavelet-ar"):
        raise InputError(
            f"unknown in-flight model {model!r}; use one of "
            f"{', '.join(INFLIGHT_MODELS)} (arima, wavelet-ar fall back to gm)"
        )
    sensor = _find_imu(log, imu)
    warnings = []
    kind = model
    if model in ("arima", "wavelet-ar"):
        kind = "gm"
        warnings.append(
            f"{imu}: {model} cannot be fitted in flight (its likelihood needs the "
            f"drift observed directly, the attitude reference only sees its "
            f"integral): fitted gm (white noise + Gauss-Markov) in flight instead"
        )
    rate = min(c.rate_hz for c in sensor.gyro)
    if not rate_at_least(rate, MIN_GYRO_HZ):
        raise LogError(
            f"{log.path}: {imu}'s gyro is logged at {rate:.3g} Hz; in-flight "
            f"identification integrates it between attitude samples and needs "
            f"{MIN_GYRO_HZ:g} Hz or more (telemetry snapshots cannot be integrated)"
        )
    ref_name, att = usable_reference(_attitude_of(log), reference)
    if ref_name is None:
        raise LogError(f"{log.path}: in-flight identification needs an attitude reference: {att}")
    heading = _heading(att["yaw"])
    data, n_samples, n_ref, duration, dt, window = _prepare(
        sensor, att, ref_name, t_start, t_end, heading
    )
    if duration < MIN_OFFSET_SECONDS or n_ref < MIN_OFFSET_REFERENCE_SAMPLES:
        raise ModelError(
            f"{imu}: {ref_name} overlaps the gyro for {duration:.1f} s ({n_ref} samples) "
            f"only; in-flight identification needs {MIN_SECONDS:g} s "
            f"({MIN_OFFSET_SECONDS:g} s and {MIN_OFFSET_REFERENCE_SAMPLES} samples for a "
            f"constant offset)"
        )
    if kind != "offset" and (duration < MIN_SECONDS or n_ref < MIN_REFERENCE_SAMPLES):
        warnings.append(
            f"{imu}: {duration:.1f} s / {n_ref} samples of {ref_name} (the "
            f"{kind} fit in flight needs {MIN_SECONDS:g} s and "
            f"{MIN_REFERENCE_SAMPLES} samples): fitted a constant offset + white "
            f"noise instead"
        )
        kind = "offset"
    fit = InflightFit(
        imu=imu,
        reference=ref_name,
        models={},
        params={},
        stderr={},
        loglik={},
        flags={},
        white_floor={},
        method=f"inflight-mle {kind}",
        model=kind,
        requested=model,
        warnings=warnings,
        n_samples=n_samples,
        n_reference=n_ref,
        duration_s=duration,
        dt=dt,
        window=window,
    )
    todo = []
    for ch in sensor.gyro:
        if axes is not None and ch.axis not in axes:
            continue
        if ch.axis == "z" and not heading:
            warnings.append(
                f"{ch.name}: {ref_name}.yaw is constant or zero (no heading "
                f"reference): the z drift cannot be identified in flight"
            )
            continue
        todo.append(ch)
    for ch, (m, params, stderr, ll, flags, used) in zip(
        todo, _map_axes(kind, [data[c.axis] for c in todo]), strict=True
    ):
        ax, d = ch.axis, data[ch.axis]
        fit.models[ax], fit.params[ax], fit.stderr[ax] = m, params, stderr
        fit.axis_model[ax] = used
        fit.loglik[ax], fit.flags[ax] = ll, flags
        fit.white_floor[ax] = {"sigma2": float(d.floor), "set_by": d.floor_how}
        for f in flags:
            warnings.append(
                f"{ch.name}: "
                + _FLAG_TEXT[f].format(
                    floor=f"{d.floor:.3g} (rad/s)^2, {d.floor_how}",
                    tau=params.get("gm_tau_s", math.nan),
                    tau_se=_se_text(stderr.get("gm_tau_s")),
                )
            )
        if progress:
            print(f"  {ch.name}: in-flight {kind} loglik {ll:.6g}", flush=True)
    return fit


# ------------------------------------------------------------------ dual-IMU check


def _model_avar(model, taus):
    """Allan variance (rad/s)^2 of a fitted NoiseSum at ``taus`` (s): twice its Haar WV."""
    # AVAR at m samples is twice the Haar WV at scale 2m
    scale = 2.0 * np.maximum(np.round(np.asarray(taus, dtype=np.float64) / model.dt_), 1.0)
    total = np.zeros_like(scale)
    for t in model.terms_:
        if t.kind == "white-noise":
            total += 2.0 * haar_wv_white(t.sigma2_, scale)
        elif t.kind == "gauss-markov":
            total += 2.0 * haar_wv_ar1(t.phi_, t.sigma2_, scale)
        elif t.kind == "random-walk":
            total += 2.0 * haar_wv_random_walk(t.gamma2_, scale)
    return total


def inter_imu_check(log, fits, *, taus=(1.0, 3.0, 10.0, 30.0, 100.0)):
    """Reference-free check of two in-flight fits on the difference of the two IMUs.

    Parameters
    ----------
    log : LogData or LogInput
    fits : dict of str -> InflightFit
        Two (or more) IMUs' fits; the first two with a model on an axis are compared.
    taus : sequence of float
        Averaging times (s) of the Allan variance (those shorter than 4 gyro
        steps or longer than a tenth of the overlap are left out).

    Returns
    -------
    dict
        ``"IMU_A-IMU_B.x": {"tau_s": [...], "observed_avar": [...], "predicted_avar": [...],
        "ratio": [...]}`` per axis where both IMUs have a model; empty with one IMU.
    """
    names = [n for n in fits if fits[n].models]
    out = {}
    if len(names) < 2:
        return out
    a_name, b_name = names[0], names[1]
    A, B = _find_imu(log, a_name), _find_imu(log, b_name)
    for ca in A.gyro:
        ax = ca.axis
        cb = next((c for c in B.gyro if c.axis == ax), None)
        ma, mb = fits[a_name].models.get(ax), fits[b_name].models.get(ax)
        if cb is None or ma is None or mb is None:
            continue
        lo = max(fits[a_name].window[0], fits[b_name].window[0])
        hi = min(fits[a_name].window[1], fits[b_name].window[1])
        sel = (ca.times >= lo) & (ca.times <= hi)
        if np.count_nonzero(sel) < 64:
            continue
        t = ca.times[sel]
        diff = ca.values[sel] - np.interp(t, cb.times, cb.values)
        fs = 1.0 / median_step(t)  # nan (no step): no tau passes below
        span = float(t[-1] - t[0])
        tt = np.array([x for x in taus if 4.0 / fs <= x <= span / 10.0], dtype=np.float64)
        tt = np.unique(np.round(tt * fs)) / fs  # whole numbers of sample periods
        if tt.size == 0:
            continue
        try:
            tt_used, ad = overlapping_adev(diff, fs, tt)
        except InputError:
            continue
        obs = np.asarray(ad, dtype=np.float64) ** 2
        pred = _model_avar(ma, np.asarray(tt_used)) + _model_avar(mb, np.asarray(tt_used))
        out[f"{a_name}-{b_name}.{ax}"] = {
            "tau_s": [float(x) for x in tt_used],
            "observed_avar": obs.tolist(),
            "predicted_avar": pred.tolist(),
            "ratio": (obs / pred).tolist(),
        }
    return out


# ------------------------------------------------------------- where the models come from

#: ``--source``: where the drift model's parameters come from.
SOURCES = ("auto", "still", "segment", "inflight")

#: What the error says would work when nothing in the log does.
WHAT_WOULD_WORK = (
    "what would work: --model FILE (models fitted on another log of this vehicle: driftkf fit "
    "LOG, or a pooled fleet model: driftkf fit --pool), --segment T0:T1 on an interval where "
    f"the vehicle was still ({MIN_SAMPLES_OFFSET_TEXT}), or a log with an attitude reference "
    f"(ATT, AHR2, ATTITUDE, ULog vehicle_attitude) and a gyro logged at {MIN_GYRO_HZ:g} Hz or "
    f"more over {MIN_OFFSET_SECONDS:g} s or more (in-flight identification; {MIN_SECONDS:g} s "
    f"for gm)"
)

#: In-flight model for each ``--fit`` (``auto`` fits gm and noise and keeps the better AIC).
_INFLIGHT_FOR_FIT = {
    "gm": "gm",
    "noise": "noise",
    "offset": "offset",
    "arima": "arima",
    "wavelet-ar": "wavelet-ar",
}


@dataclass
class SourceChoice:
    """The models of a correction and where they came from (``summary.json`` ``source``)."""

    models: ModelSet
    info: dict
    r_ref: dict = field(default_factory=dict)  # imu -> {axis: reference variance rad^2}
    unobservable: set = field(default_factory=set)  # channels with no model and no way to one


def _fit_still(log, fit, average, segment, warnings):
    """fit_log on a still segment; a segment too short for ``fit`` gets the offset model."""
    try:
        return fit_log(log, method=fit, segment=segment, average=average, warnings=warnings), None
    except ModelError as exc:
        if fit == "offset" or not (log.still_segments or segment is not None):
            raise
        first = exc
    try:
        ms = fit_log(log, method="offset", segment=segment, average=average, warnings=warnings)
    except ModelError:
        raise first from None
    return ms, (f"{first}; fitted the offset model (constant bias + white noise) on it instead")


def _aic(fit):
    k = len(_PARAMS[fit.model])
    return sum(-2.0 * ll + 2.0 * k for ll in fit.loglik.values())


def _fit_inflight_all(log, fit, reference, warnings):
    """In-flight fits of every IMU: {imu: InflightFit}; ``auto`` keeps gm or noise by AIC."""
    fits = {}
    for imu in log.imus:
        if fit == "auto":
            cands = [fit_inflight(log, imu.name, model="gm", reference=reference)]
            if cands[0].model == "gm":  # else too short for gm, and so for noise: one offset
                cands.append(fit_inflight(log, imu.name, model="noise", reference=reference))
            best = min(cands, key=_aic)
            if len(cands) > 1:
                best.warnings.append(
                    f"{imu.name}: --fit auto in flight: {best.model} by AIC ("
                    + ", ".join(f"{c.model} {_aic(c):.6g}" for c in cands)
                    + ")"
                )
            fits[imu.name] = best
        else:
            fits[imu.name] = fit_inflight(
                log, imu.name, model=_INFLIGHT_FOR_FIT[fit], reference=reference
            )
        warnings.extend(fits[imu.name].warnings)
    return fits


def _inflight_choice(log, fits, fit, average, warnings):
    models, r_ref, steps, unobservable = {}, {}, {}, set()
    for imu in log.imus:
        f = fits[imu.name]
        r_ref[imu.name] = {ax: p["ref_sigma_rad"] ** 2 for ax, p in f.params.items()}
        for ch in imu.gyro:
            if ch.axis in f.models:
                models[ch.name] = f.models[ch.axis]
                steps[ch.name] = f.dt
    missing = [ch.name for imu in log.imus for ch in imu.gyro if ch.name not in models]
    if missing and log.still_segments:
        # no heading reference: the z axis is fitted on the still segments where there are some
        try:
            ms, note = _fit_still(
                log,
                "gm" if fit in ("auto", "arima", "wavelet-ar") else fit,
                average,
                "auto",
                warnings,
            )
            for name in missing:
                models[name] = ms.models[name]
                steps[name] = ms.provenance["step"][name]
            warnings.append(
                f"{', '.join(missing)}: no heading reference: fitted on the still "
                f"segments instead" + (f" ({note})" if note else "")
            )
            missing = []
        except ModelError as exc:
            warnings.append(
                f"{', '.join(missing)}: no heading reference and no usable still "
                f"segment ({exc}): not corrected"
            )
    unobservable.update(missing)
    check = inter_imu_check(log, fits)
    for key, c in check.items():
        r = np.asarray(c["ratio"])
        if r.size and not (1.0 / 3.0 <= float(np.median(r)) <= 3.0):
            warnings.append(
                f"{key}: the difference of the two IMUs has {float(np.median(r)):.2g}"
                f" x the Allan variance the two in-flight models predict (median over "
                f"{r.size} averaging times): the fitted drift is "
                f"{'too small' if np.median(r) > 1 else 'too large'}, or the IMUs' "
                f"drifts are correlated"
            )
    first = next(iter(fits.values()))
    provenance = {
        "log": os.path.abspath(log.path),
        "sha256": sha256_file(log.path),
        "source": "inflight",
        "method": first.method,
        "reference": first.reference,
        "window": [float(first.window[0]), float(first.window[1])],
        "step": steps,
        "flags": {f"{imu}.{ax}": fl for imu, f in fits.items() for ax, fl in f.flags.items() if fl},
    }
    info = {"inflight": {imu: f.to_dict() for imu, f in fits.items()}, "inter_imu_check": check}
    return SourceChoice(ModelSet(models, provenance), info, r_ref, unobservable)


def _inflight_reason(source, fit, fits):
    """Why the models come from the flight, and which ones were fitted where a sensor got
    another than the one asked for (a flight too short for ``gm`` gets the offset: the
    reason says so, not that ``gm`` was identified)."""
    why = (
        "asked (--source inflight)"
        if source == "inflight"
        else f"no still segment long enough for {fit}"
    )
    notes = []
    for f in fits.values():
        if f.model == f.requested:
            continue
        if f.model != "offset":
            notes.append(f"{f.imu}: {f.model} instead of {f.requested}")
        elif f.duration_s < MIN_SECONDS:
            notes.append(
                f"{f.imu}: the offset only, {f.duration_s:.1f} s of flight "
                f"({f.requested} needs {MIN_SECONDS:g} s)"
            )
        else:
            notes.append(
                f"{f.imu}: the offset only, {f.n_reference} reference samples "
                f"({f.requested} needs {MIN_REFERENCE_SAMPLES})"
            )
    return "; ".join([f"{why}: identified in flight", *notes])


def declare_still(log, segment):
    """Add a still interval the user gave (``--segment``) to the log's still segments.

    The user says the vehicle was still there, so it is a still segment for the filter too
    (its gyro samples measure the drift), not only the data a model is fitted on.
    """
    seg = parse_segment(segment)
    if seg is not None:
        log.still_segments = union_segments(list(log.still_segments) + [seg])
    return seg


def _nothing_works(log, tried):
    # a ModelError, as fit_log's "no still segment": no model could be fitted from this log
    return ModelError(
        f"{log.path}: the drift cannot be estimated: "
        + "; ".join(f"{what}: {why}" for what, why in tried)
        + f". {WHAT_WOULD_WORK}"
    )


def resolve_source(
    log, *, fit="gm", average=1, source="auto", segment=None, reference="auto", warnings=None
):
    """Fit the drift models of a correction from the source asked for (see ``--source``).

    Parameters
    ----------
    log : LogInput
    fit : {"auto", "gm", "noise", "offset", "arima", "wavelet-ar"}
    average : int
        Block averaging of the still-segment fits.
    source : {"auto", "still", "segment", "inflight"}
        ``still``: the longest still segment; ``segment``: the interval ``segment``;
        ``inflight``: :func:`fit_inflight` on every IMU; ``auto``: ``segment`` when one is
        given, else still segments when long enough for ``fit``, else in flight, else the
        offset model on a still segment too short for ``fit``.
    segment : (t0, t1) or "T0:T1", optional
    reference : str
        Attitude reference for the in-flight fit.
    warnings : list, optional
        Appended with what was noticed.

    Returns
    -------
    SourceChoice

    Raises
    ------
    ModelError
        Nothing in the log gives a model; the message lists what was tried and what would work.
    InputError
        Unknown source, ``segment`` without a segment, a segment with another source.
    """
    warnings = [] if warnings is None else warnings
    if source not in SOURCES:
        raise InputError(f"unknown source {source!r}; use one of {', '.join(SOURCES)}")
    seg = parse_segment(segment)
    if seg is not None and source not in ("auto", "segment"):
        raise InputError(f"--segment goes with --source segment (or auto), not {source}")
    if source == "segment" and seg is None:
        raise InputError("--source segment needs --segment T0:T1 (seconds)")
    if seg is not None:
        ms, note = _fit_still(log, fit, average, seg, warnings)
        if note:
            warnings.append(note)
        return SourceChoice(
            ms,
            {
                "source": "segment",
                "reason": f"segment {seg[0]:g}-{seg[1]:g} s given" + (f"; {note}" if note else ""),
            },
        )
    tried = []
    if source in ("still", "auto"):
        try:
            ms = fit_log(log, method=fit, average=average, warnings=warnings)
            return SourceChoice(
                ms,
                {
                    "source": "still",
                    "reason": f"the longest still segment is long enough for {fit}",
                },
            )
        except ModelError as exc:
            if source == "still":
                ms, note = _fit_still(log, fit, average, "auto", warnings)
                warnings.append(note)
                return SourceChoice(ms, {"source": "still", "reason": note})
            tried.append(("still segments", str(exc)))
    try:
        fits = _fit_inflight_all(log, fit, reference, warnings)
        choice = _inflight_choice(log, fits, fit, average, warnings)
        choice.info.update({"source": "inflight", "reason": _inflight_reason(source, fit, fits)})
        if tried:
            choice.info["tried"] = [{"source": w, "why": y} for w, y in tried]
        return choice
    except (LogError, ModelError) as exc:
        tried.append(("in flight", str(exc)))
    if source == "auto" and log.still_segments:
        try:
            ms, note = _fit_still(log, "offset", average, "auto", warnings)
            warnings.append(
                "fitted the offset model (constant bias + white noise) on the "
                "longest still segment: it was too short for "
                + fit
                + " and in-flight identification was not possible"
            )
            return SourceChoice(
                ms,
                {
                    "source": "still",
                    "reason": "offset model: the only fit possible",
                    "tried": [{"source": w, "why": y} for w, y in tried],
                },
            )
        except ModelError as exc:
            tried.append(("offset on the still segment", str(exc)))
    raise _nothing_works(log, tried)
