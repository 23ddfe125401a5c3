"""Seeded, vectorised simulation of gyro drift, a 3-axis IMU, motion and aiding.

Everything here is numpy: recursions (AR, ARIMA, Gauss-Markov) run through
:func:`scipy.signal.lfilter`, attitude is integrated by a parallel prefix
product of small rotations, and no loop runs per sample. Units are SI inside:
rates in rad/s, time in s, specific force in m/s^2, attitudes as scipy
``Rotation`` objects (body to navigation frame, NED, z down).

Drift processes (each returns an ``(n,)`` array in rad/s):

- :func:`gauss_markov`, :func:`gm_sum` -- first-order Gauss-Markov (AR(1)) terms;
- :func:`random_walk` -- rate random walk;
- :func:`flicker` -- bias instability as Gauss-Markov terms spread over decades;
- :func:`power_law` -- true power-law (1/f) noise from a spectral generator (not a
  Gauss-Markov sum: no finite-state model is exact for it);
- :func:`arima` -- ARIMA(p, d, q) at its own step, held between steps;
- :func:`replay_drift` -- a stretch of a real recorded slow drift;
- :func:`rate_ramp`, :func:`temperature_bias`, :func:`thermal_bias`, :func:`bias_steps` --
  deterministic parts.

Datasheet conversions: :func:`noise_density`, :func:`bias_instability`,
:func:`rate_random_walk` take a value and its unit and return SI.

The whole scene (:func:`simulate`) takes a plain dict (what
:mod:`driftkf.scenarios` reads from TOML) and returns a :class:`Simulation`.

References
----------
.. [1] IEEE Std 952-1997, IEEE Standard Specification Format Guide and Test
   Procedure for Single-Axis Interferometric Fiber Optic Gyros, Annex C
   (Allan variance of quantisation, angle random walk, bias instability,
   rate random walk and rate ramp).
.. [2] N. El-Sheimy, H. Hou, X. Niu, "Analysis and modeling of inertial
   sensors using Allan variance", IEEE Trans. Instrum. Meas. 57(1), 2008
   (Allan variance of a first-order Gauss-Markov process).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.signal
from scipy.spatial.transform import Rotation

from ._errors import InputError
from ._geometry import GRAVITY, euler_to_quat, quat_mul
from ._units import bias_instability, noise_density, rate_random_walk

#: A seed or generator: what numpy.random.default_rng takes.
Rng = np.random.Generator | int | None
#: (body rates (n, 3) rad/s, attitudes, navigation-frame specific force (n, 3) m/s^2)
Motion = tuple[np.ndarray, Rotation, np.ndarray]


__all__ = [
    "GRAVITY",
    "noise_density",
    "bias_instability",
    "rate_random_walk",
    "gauss_markov",
    "gm_sum",
    "random_walk",
    "flicker",
    "flicker_terms",
    "arima",
    "power_law",
    "power_law_psd",
    "replay_drift",
    "rate_ramp",
    "temperature_bias",
    "temperature_profile",
    "thermal_bias",
    "bias_steps",
    "gm_allan_variance",
    "integrate_rates",
    "rates_from_attitude",
    "motion_still",
    "motion_constant_rate",
    "motion_sinusoid",
    "motion_flight",
    "Simulation",
    "Scene",
    "simulate",
    "simulate_scene",
    "simulate_drift",
]

# ---- stochastic drift processes ------------------------------------------------------------


def _rng(rng):
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def _check_n_fs(n, fs):
    if int(n) != n or n < 1:
        raise InputError(f"number of samples must be a positive integer, got {n!r}")
    if not (np.isfinite(fs) and fs > 0):
        raise InputError(f"sample rate must be positive, got {fs!r}")
    return int(n), float(fs)


def gauss_markov(
    n: int, fs: float, sigma: float, tau: float, rng: Rng = None, *, stationary_start: bool = True
) -> np.ndarray:
    """First-order Gauss-Markov process (AR(1)) sampled at ``fs``.

    ``x[k+1] = phi x[k] + w[k]`` with ``phi = exp(-dt / tau)`` and
    ``Var w = sigma^2 (1 - phi^2)``, the exact discretisation of
    ``dx = -x / tau dt + sqrt(2 sigma^2 / tau) dW``.

    Parameters
    ----------
    n : int
    fs : float
        Hz.
    sigma : float
        Stationary standard deviation, rad/s.
    tau : float
        Correlation time, s.
    rng : numpy Generator or seed
    stationary_start : bool
        Draw ``x[0]`` from the stationary law (default) rather than 0.
    """
    n, fs = _check_n_fs(n, fs)
    if not tau > 0 or not sigma >= 0:
        raise InputError(f"Gauss-Markov needs tau > 0 and sigma >= 0, got tau={tau}, sigma={sigma}")
    rng = _rng(rng)
    phi = math.exp(-1.0 / (fs * tau))
    w = rng.standard_normal(n) * sigma * math.sqrt(1.0 - phi * phi)
    x0 = rng.standard_normal() * sigma if stationary_start else 0.0
    w[0] = x0
    # x[k] = phi x[k-1] + w[k], with x[0] = w[0] the chosen start.
    return scipy.signal.lfilter([1.0], [1.0, -phi], w)


def gm_sum(
    n: int, fs: float, sigmas: npt.ArrayLike, taus: npt.ArrayLike, rng: Rng = None
) -> np.ndarray:
    """Sum of independent Gauss-Markov terms (one per ``sigmas[i], taus[i]``)."""
    sigmas, taus = np.atleast_1d(sigmas), np.atleast_1d(taus)
    if sigmas.shape != taus.shape:
        raise InputError(f"{sigmas.size} sigmas for {taus.size} correlation times")
    rng = _rng(rng)
    out = np.zeros(int(n))
    for s, t in zip(sigmas, taus, strict=True):
        out += gauss_markov(n, fs, float(s), float(t), rng)
    return out


def random_walk(n: int, fs: float, K: float, rng: Rng = None, *, start: float = 0.0) -> np.ndarray:
    """Rate random walk: cumulative sum of increments of variance ``K^2 / fs``.

    ``K`` in rad/s/sqrt(s) (see :func:`rate_random_walk` for datasheet units).
    """
    n, fs = _check_n_fs(n, fs)
    rng = _rng(rng)
    inc = rng.standard_normal(n) * (float(K) / math.sqrt(fs))
    inc[0] = start
    return np.cumsum(inc)


def flicker_terms(
    B: float, tau_min: float, tau_max: float, terms_per_decade: int = 2
) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Markov terms whose Allan deviation is flat at ``0.664 B`` over [tau_min, tau_max].

    Correlation times are spaced evenly in log over the range; all terms have
    the same variance, scaled so that the mean Allan deviation over the
    range equals the flicker floor ``sqrt(2 ln 2 / pi) B`` of IEEE 952.

    Returns
    -------
    sigmas, taus : ndarray
    """
    if not (0 < tau_min < tau_max):
        raise InputError(f"flicker needs 0 < tau_min < tau_max, got {tau_min}, {tau_max}")
    decades = math.log10(tau_max / tau_min)
    k = max(2, int(round(decades * terms_per_decade)) + 1)
    # Allan deviation of a GM term peaks near 1.89 tau_c: the terms' peaks are placed to cover the
    # range.
    taus = np.logspace(math.log10(tau_min / 1.89), math.log10(tau_max / 1.89), k)
    tau_grid = np.logspace(math.log10(tau_min), math.log10(tau_max), 50)
    unit_avar = sum(gm_allan_variance(tau_grid, 1.0, t) for t in taus)
    target = 2.0 * math.log(2.0) / math.pi * float(B) ** 2
    scale = target / np.mean(unit_avar)
    return np.full(k, math.sqrt(scale)), taus


def flicker(
    n: int,
    fs: float,
    B: float,
    tau_min: float,
    tau_max: float,
    rng: Rng = None,
    *,
    terms_per_decade: int = 2,
) -> np.ndarray:
    """Flicker-like bias instability B (rad/s) between ``tau_min`` and ``tau_max`` seconds."""
    sigmas, taus = flicker_terms(B, tau_min, tau_max, terms_per_decade)
    return gm_sum(n, fs, sigmas, taus, rng)


def power_law(n: int, fs: float, B: float, rng: Rng = None, *, alpha: float = 1.0) -> np.ndarray:
    """Power-law noise of two-sided spectral density ``B^2 / (2 pi) f^-alpha`` (rad/s).

    A spectral generator: white Gaussian noise shaped in the frequency domain
    on a record twice as long as asked (so that the first ``n`` samples do not
    wrap around), zero mean. With ``alpha = 1`` it is true flicker (1/f) noise,
    ``S(f) = B^2 / (2 pi f)`` of IEEE 952, whose Allan deviation is flat at
    ``sqrt(2 ln 2 / pi) B = 0.664 B`` for every tau between ``1/fs`` and the
    record length -- not a sum of Gauss-Markov terms, so no finite-state
    model is exact for it. (The one-sided density is twice the two-sided one
    of IEEE 952: ``B^2 / (pi f)``; see :func:`power_law_psd`.)

    Parameters
    ----------
    n : int
    fs : float
        Hz.
    B : float
        Bias instability (the flicker floor for ``alpha = 1``), rad/s.
    rng : numpy Generator or seed
    alpha : float
        Spectral exponent, 0 < alpha < 2.
    """
    n, fs = _check_n_fs(n, fs)
    if not 0 < alpha < 2 or not B >= 0:
        raise InputError(
            f"power-law noise needs 0 < alpha < 2 and B >= 0, got alpha={alpha}, B={B}"
        )
    rng = _rng(rng)
    M = 2 * n
    f = np.fft.rfftfreq(M, 1.0 / fs)
    S = np.zeros_like(f)
    S[1:] = power_law_psd(f[1:], B, alpha)
    # E|c_k|^2 = S(f_k) fs M / 2 makes the one-sided periodogram 2 |c_k|^2 / (fs M) equal S.
    c = np.sqrt(S * fs * M / 4.0) * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size))
    if M % 2 == 0:  # the Nyquist term of a real series is real
        c[-1] = c[-1].real * math.sqrt(2.0)
    return np.fft.irfft(c, M)[:n]


def power_law_psd(f: npt.ArrayLike, B: float, alpha: float = 1.0) -> np.ndarray:
    """One-sided spectral density ``B^2 / pi f^-alpha`` of :func:`power_law`, (rad/s)^2/Hz."""
    return float(B) ** 2 / math.pi * np.asarray(f, dtype=np.float64) ** (-float(alpha))


def arima(
    n_steps: int,
    ar: Sequence[float] = (),
    d: int = 0,
    ma: Sequence[float] = (),
    sigma: float = 1.0,
    rng: Rng = None,
    *,
    intercept: float = 0.0,
    burn: int = 500,
) -> np.ndarray:
    """ARIMA(p, d, q) series: ``phi(B) (1 - B)^d x_t = c + theta(B) a_t``, ``a_t ~ N(0, sigma^2)``.

    Parameters
    ----------
    n_steps : int
        Length at the process's own step.
    ar, ma : sequence of float
        ``phi_1..phi_p`` and ``theta_1..theta_q`` with the signs of
        ``x_t = phi_1 x_{t-1} + ... + a_t + theta_1 a_{t-1} + ...``
        (statsmodels' ``ArmaProcess`` takes ``[1, -phi...]`` and ``[1, theta...]``).
    d : int
        Order of integration (0, 1 or 2).
    intercept : float
        ``c``, the mean of the differences times ``phi(1)``.
    burn : int
        Steps of the stationary part discarded so it starts in steady state.
    """
    if int(d) != d or not 0 <= d <= 2:
        raise InputError(f"ARIMA d must be 0, 1 or 2, got {d!r}")
    rng = _rng(rng)
    ar_poly = np.r_[1.0, -np.asarray(ar, dtype=np.float64)]
    ma_poly = np.r_[1.0, np.asarray(ma, dtype=np.float64)]
    if np.any(np.abs(np.roots(ar_poly[::-1])) <= 1.0) if ar_poly.size > 1 else False:
        raise InputError("ARIMA AR part is not stationary (put unit roots in d)")
    a = rng.standard_normal(int(n_steps) + burn) * float(sigma) + float(intercept)
    w = scipy.signal.lfilter(ma_poly, ar_poly, a)[burn:]
    for _ in range(int(d)):
        w = np.cumsum(w)
    return w


# ---- deterministic drift parts -----------------------------------------------------------


def rate_ramp(t: npt.ArrayLike, R: float) -> np.ndarray:
    """Rate ramp ``R t`` (R in rad/s^2)."""
    return float(R) * np.asarray(t, dtype=np.float64)


def temperature_profile(
    t: npt.ArrayLike, *, start: float = 20.0, end: float = 40.0, tau: float = 600.0
) -> np.ndarray:
    """Warm-up temperature in deg C: ``end + (start - end) exp(-t / tau)``."""
    t = np.asarray(t, dtype=np.float64)
    return end + (start - end) * np.exp(-t / float(tau))


def temperature_bias(
    temperature: npt.ArrayLike, sensitivity: float, reference: float | None = None
) -> np.ndarray:
    """Bias ``sensitivity * (T - reference)`` (sensitivity in rad/s/degC; reference: T at start)."""
    temperature = np.asarray(temperature, dtype=np.float64)
    ref = temperature[0] if reference is None else float(reference)
    return float(sensitivity) * (temperature - ref)


def thermal_bias(
    temperature: npt.ArrayLike, coefficients: Sequence[float], reference: float | None = None
) -> np.ndarray:
    """Bias ``sum_i c_i (T - reference)^i``, i = 1..len(coefficients) (c_i in rad/s/degC^i).

    A thermal curve (polynomial in the temperature change), the usual form of
    a gyro's temperature calibration; ``reference`` defaults to T at the start.
    """
    temperature = np.asarray(temperature, dtype=np.float64)
    dT = temperature - (temperature[0] if reference is None else float(reference))
    out = np.zeros_like(dT)
    for i, c in enumerate(coefficients, start=1):
        out += float(c) * dT**i
    return out


def bias_steps(t: npt.ArrayLike, times: npt.ArrayLike, sizes: npt.ArrayLike) -> np.ndarray:
    """Bias that jumps by ``sizes[i]`` rad/s at ``times[i]`` seconds."""
    t = np.asarray(t, dtype=np.float64)
    out = np.zeros_like(t)
    for ti, si in zip(np.atleast_1d(times), np.atleast_1d(sizes), strict=True):
        out[t >= ti] += float(si)
    return out


# ---- Allan variance of a Gauss-Markov process (closed form, for checks) ------------------


def gm_allan_variance(tau: npt.ArrayLike, sigma: float, tau_c: float) -> np.ndarray:
    """Allan variance of a Gauss-Markov process of std ``sigma`` and correlation time ``tau_c``.

    ``sigma^2 tau_c^2 / tau^2 * (2 tau / tau_c - 3 + 4 e^{-tau/tau_c} - e^{-2 tau/tau_c})`` [2]_.
    """
    tau = np.asarray(tau, dtype=np.float64)
    r = tau / tau_c
    return sigma**2 / r**2 * (2.0 * r - 3.0 + 4.0 * np.exp(-r) - np.exp(-2.0 * r))


# ---- attitude ---------------------------------------------------------------------------------


def _euler_zyx(yaw, pitch, roll):
    """Rotations from ZYX Euler angles (rad), vectorised: ``qz(yaw) qy(pitch) qx(roll)``.

    Equals ``Rotation.from_euler("ZYX", [yaw, pitch, roll])`` and is several times faster
    on long arrays (scipy's general routine handles any axis sequence).
    """
    return Rotation.from_quat(euler_to_quat(roll, pitch, yaw), scalar_first=True)


def _compose(A, B):
    """``A * B`` for equal-length Rotation stacks, via the quaternion product (fast)."""
    return Rotation.from_quat(
        quat_mul(A.as_quat(scalar_first=True), B.as_quat(scalar_first=True)), scalar_first=True
    )


def integrate_rates(omega: np.ndarray, fs: float, R0: Rotation | None = None) -> Rotation:
    """Attitudes from body rates: ``R[k+1] = R[k] Exp(omega[k] / fs)``.

    A parallel prefix product (Hillis-Steele scan, log2(n) vectorised passes)
    of the small rotations, so it is exact to rounding for piecewise-constant
    rates and has no per-sample Python loop.

    Parameters
    ----------
    omega : ndarray, shape (n, 3)
        Body rates in rad/s.
    fs : float
    R0 : Rotation, optional
        Attitude at sample 0 (identity by default).

    Returns
    -------
    Rotation of length n
        ``R[0] = R0`` and ``R[k]`` after ``k`` steps.
    """
    omega = np.asarray(omega, dtype=np.float64)
    n = omega.shape[0]
    q = np.empty((n, 4))
    q[0] = (R0 if R0 is not None else Rotation.identity()).as_quat(scalar_first=True)
    if n > 1:
        q[1:] = Rotation.from_rotvec(omega[:-1] / fs).as_quat(scalar_first=True)
    shift = 1
    while shift < n:
        q[shift:] = quat_mul(q[:-shift].copy(), q[shift:])
        shift *= 2
        if shift & (shift - 1) == 0 and shift >= 64:
            q /= np.linalg.norm(q, axis=1, keepdims=True)
    return Rotation.from_quat(q, scalar_first=True)


def rates_from_attitude(R: Rotation, fs: float) -> np.ndarray:
    """Body rates that carry ``R[k]`` into ``R[k+1]`` in one step (last one repeated)."""
    rel = _compose(R[:-1].inv(), R[1:]).as_rotvec() * fs
    return np.vstack([rel, rel[-1:]]) if len(rel) else np.zeros((1, 3))


def _body_specific_force(R, accel_nav=None):
    """Specific force in body frame: ``R^T (a_n - g_n)`` with ``g_n = (0, 0, g)`` (NED)."""
    f_n = np.zeros((len(R), 3))
    f_n[:, 2] = -GRAVITY
    if accel_nav is not None:
        f_n += accel_nav
    return R.inv().apply(f_n)


def motion_still(
    n: int, fs: float, *, roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0
) -> Motion:
    """Still: zero rate, constant attitude (Euler ZYX angles in rad)."""
    R0 = Rotation.from_euler("ZYX", [yaw, pitch, roll])
    R = Rotation.from_quat(np.tile(R0.as_quat(), (int(n), 1)))
    return np.zeros((int(n), 3)), R, np.zeros((int(n), 3))


def motion_constant_rate(
    n: int, fs: float, rate: npt.ArrayLike, *, R0: Rotation | None = None
) -> Motion:
    """Constant body rate ``rate`` (3-vector, rad/s), e.g. a turntable."""
    omega = np.tile(np.asarray(rate, dtype=np.float64).reshape(1, 3), (int(n), 1))
    return omega, integrate_rates(omega, fs, R0), np.zeros((int(n), 3))


def motion_sinusoid(
    n: int,
    fs: float,
    amplitude: npt.ArrayLike,
    frequency: npt.ArrayLike,
    phase: npt.ArrayLike = (0.0, 0.0, 0.0),
    *,
    R0: Rotation | None = None,
) -> Motion:
    """Body rates ``amplitude_i sin(2 pi f_i t + phase_i)`` (rad/s, Hz, rad) per axis."""
    t = np.arange(int(n)) / fs
    a, f, p = (np.asarray(v, dtype=np.float64).reshape(1, 3) for v in (amplitude, frequency, phase))
    omega = a * np.sin(2.0 * np.pi * f * t[:, None] + p)
    return omega, integrate_rates(omega, fs, R0), np.zeros((int(n), 3))


def _smooth_steps(t, knots, values):
    """Piecewise-constant ``values`` between ``knots`` joined by cosine blends.

    Each blend is centred on its knot and lasts 20 % of the shorter neighbouring segment.
    Only the samples inside a blend are touched; the levels after it are one cumulative sum.
    """
    n = t.size
    out = np.full(n, float(values[0]))
    inc = np.zeros(n + 1)
    for i in range(1, len(values)):
        d = float(values[i] - values[i - 1])
        if d == 0.0:
            continue
        nxt = knots[i + 1] if i + 1 < len(knots) else t[-1] + 1.0
        w = max(1e-6, 0.2 * min(knots[i] - knots[i - 1], nxt - knots[i]))
        lo = int(np.searchsorted(t, knots[i] - w / 2))
        hi = int(np.searchsorted(t, knots[i] + w / 2))
        seg = (t[lo:hi] - (knots[i] - w / 2)) / w
        out[lo:hi] += d * (0.5 - 0.5 * np.cos(np.pi * seg))
        inc[hi] += d
    return out + np.cumsum(inc)[:n]


def motion_flight(
    n: int,
    fs: float,
    *,
    start: float = 0.0,
    takeoff: float = 10.0,
    climb: float = 8.0,
    turns: int = 4,
    turn_duration: float = 20.0,
    bank: float = 0.35,
    hover: float = 15.0,
    yaw0: float = 0.3,
    pitch_cruise: float = 0.08,
) -> tuple[np.ndarray, Rotation, np.ndarray, list[tuple[float, float, str]]]:
    """Flight-like profile: still, take-off and climb, banked turns, hover, landing, still.

    The attitude is built as smooth Euler angles (ZYX), the body rates are
    derived from it exactly (:func:`rates_from_attitude`), and the
    navigation-frame acceleration of a coordinated turn (specific force along
    body z) is returned so the accelerometer sees no tilt while banked --
    this is why accelerometer tilt is unusable during manoeuvres.

    Parameters
    ----------
    n, fs : int, float
    start : float
        Time (s) at which the motion starts (still before).
    takeoff, climb, turn_duration, hover : float
        Durations in seconds (climb, each turn, hover between turns and before landing).
    turns : int
        Number of 180-degree banked turns (alternating direction).
    bank, pitch_cruise, yaw0 : float
        Bank angle, forward pitch while turning, initial heading (rad).

    Returns
    -------
    omega : ndarray (n, 3)
    R : Rotation (n,)
    accel_nav : ndarray (n, 3)
        Non-gravitational acceleration in the navigation frame, m/s^2.
    segments : list of (t0, t1, label)
    """
    t = np.arange(int(n)) / fs
    turn_rate = math.pi / turn_duration
    # (duration, roll, pitch, yaw rate, label) after the still start.
    plan = [
        (takeoff, 0.0, 0.0, 0.0, "takeoff"),
        (climb, 0.0, 0.03, 0.0, "climb"),
        (hover, 0.0, 0.0, 0.0, "hover"),
    ]
    for i in range(int(turns)):
        sgn = 1.0 if i % 2 == 0 else -1.0
        plan += [
            (turn_duration, sgn * bank, -pitch_cruise, sgn * turn_rate, "turn"),
            (hover, 0.0, 0.0, 0.0, "hover"),
        ]
    plan += [(takeoff, 0.0, 0.02, 0.0, "landing")]
    k = np.r_[0.0, start + np.cumsum([0.0] + [p[0] for p in plan])]
    roll = [0.0] + [p[1] for p in plan] + [0.0]
    pitch = [0.0] + [p[2] for p in plan] + [0.0]
    yawrate = [0.0] + [p[3] for p in plan] + [0.0]
    labels = ["still"] + [p[4] for p in plan] + ["still"]
    roll_t = _smooth_steps(t, k, roll)
    pitch_t = _smooth_steps(t, k, pitch)
    yawrate_t = _smooth_steps(t, k, yawrate)
    # Small vibration-like wobble while airborne, so rates are never exactly zero in flight.
    airborne = (t > start) & (t < k[-1])
    wob = 0.004 * np.sin(2 * np.pi * 0.7 * t) * airborne
    yaw_t = yaw0 + np.cumsum(yawrate_t) / fs
    R = _euler_zyx(yaw_t, pitch_t + wob, roll_t - wob)
    omega = rates_from_attitude(R, fs)
    # Coordinated turn: specific force along body z of the commanded (wobble-free) attitude, so
    # f_n = lambda R e_z with vertical part -g; level hover (and its small wobble) has none.
    R_cmd = _euler_zyx(yaw_t, pitch_t, roll_t)
    ez_n = R_cmd.apply(np.tile([0.0, 0.0, 1.0], (int(n), 1)))
    lam = -GRAVITY / ez_n[:, 2]
    accel_nav = lam[:, None] * ez_n - np.array([0.0, 0.0, -GRAVITY])
    # Take-off and landing: vertical acceleration pulses.
    for t0, a in ((start, -1.5), (k[-2], 1.0)):
        pulse = np.exp(-0.5 * ((t - t0 - 2.0) / 1.0) ** 2)
        accel_nav[:, 2] += a * pulse
    ends = list(k[1:]) + [float(t[-1]) + 1.0 / fs]
    segments = [
        (float(k[i]), float(ends[i]), labels[i]) for i in range(len(labels)) if ends[i] > k[i]
    ]
    return omega, R, accel_nav, segments


# ---- the whole scene -------------------------------------------------------------------------


@dataclass
class Simulation:
    """A simulated recording with its ground truth.

    Attributes
    ----------
    fs : float
        IMU sample rate, Hz.
    t : ndarray (n,)
        Time, s.
    gyro, accel : ndarray (n, 3)
        Measured rate (rad/s) and specific force (m/s^2), body frame.
    rate_true : ndarray (n, 3)
    drift_true : ndarray (n, 3)
        Total drift (all components, excluding white noise and quantisation), rad/s.
    drift_parts : dict name -> ndarray (n, 3)
    attitude_true : Rotation (n,)
    accel_usable : ndarray (n,) bool
        False where the vehicle accelerates (manoeuvres): tilt from the accelerometer is wrong.
    reference : Rotation (n,)
        Attitude reference with its own noise (sampled at every IMU sample;
        ``reference_valid`` says when it is present): ``Exp(reference_noise) R_true``,
        computed on first use; :meth:`reference_at` gives a few samples cheaply.
    reference_noise : ndarray (n, 3)
        Its noise, a rotation vector in the navigation frame, rad.
    reference_valid : ndarray (n, 3) bool
        Per navigation axis (roll-like x, pitch-like y, heading z) availability.
    outages : list of dict
        ``{"start", "end", "what"}`` in seconds.
    calibration : (t0, t1)
        The still segment to fit models on.
    temperature : ndarray (n,) or None
    white_sigma : ndarray (3,)
        Std of the white gyro noise per sample, rad/s.
    spec : dict
        The scenario dict it was made from.
    """

    fs: float
    t: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    rate_true: np.ndarray
    drift_true: np.ndarray
    attitude_true: Rotation
    accel_usable: np.ndarray
    reference_noise: np.ndarray
    reference_valid: np.ndarray
    outages: list
    calibration: tuple
    white_sigma: np.ndarray
    drift_parts: dict = field(default_factory=dict)
    temperature: np.ndarray | None = None
    segments: list = field(default_factory=list)
    spec: dict = field(default_factory=dict)
    _reference: Rotation | None = field(default=None, repr=False)

    @property
    def n(self) -> int:
        return self.t.size

    @property
    def reference(self) -> Rotation:
        """Attitude reference ``Exp(nu) R_true`` at every sample (computed on first use)."""
        if self._reference is None:
            self._reference = _compose(
                Rotation.from_rotvec(self.reference_noise), self.attitude_true
            )
        return self._reference

    def reference_at(self, index: npt.ArrayLike) -> Rotation:
        """The reference at sample indices ``index`` only (what a filter step reads)."""
        index = np.asarray(index)
        return _compose(
            Rotation.from_rotvec(self.reference_noise[index]), self.attitude_true[index]
        )

    def outage_mask(self, t: npt.ArrayLike | None = None, what: str | None = None) -> np.ndarray:
        """Boolean mask of ``t`` (default: sample times) inside any outage (of kind ``what``)."""
        t = self.t if t is None else np.asarray(t)
        m = np.zeros(t.shape, bool)
        for o in self.outages:
            if what is None or o["what"] == what:
                m |= (t >= o["start"]) & (t < o["end"])
        return m


def _per_axis(value, name):
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        return np.full(3, float(arr))
    if arr.shape != (3,):
        raise InputError(f"{name} must be a number or a list of 3 (one per axis), got {value!r}")
    return arr


def _drift_component(comp, n, fs, t, rng, temperature):
    """One drift component for 3 axes: returns (n, 3) rad/s."""
    kind = comp["kind"]
    out = np.zeros((n, 3))
    if kind == "gauss_markov":
        sig = _per_axis(comp["sigma"], "gauss_markov.sigma")
        tau = _per_axis(comp["tau"], "gauss_markov.tau")
        for i in range(3):
            if sig[i] > 0:
                out[:, i] = gauss_markov(n, fs, sig[i], tau[i], rng)
    elif kind == "random_walk":
        K = _per_axis(comp["K"], "random_walk.K")
        for i in range(3):
            out[:, i] = random_walk(n, fs, K[i], rng)
    elif kind == "flicker":
        B = _per_axis(comp["B"], "flicker.B")
        for i in range(3):
            if B[i] > 0:
                out[:, i] = flicker(n, fs, B[i], comp["tau_min"], comp["tau_max"], rng)
    elif kind == "arima":
        step = float(comp["step"])
        per = int(round(step * fs))
        if per < 1 or abs(per - step * fs) > 1e-9 * per:
            raise InputError(f"arima.step = {step} s must be a whole number of samples at {fs} Hz")
        m = -(-n // per)
        sig = _per_axis(comp["sigma"], "arima.sigma")
        for i in range(3):
            x = arima(
                m,
                comp.get("ar", ()),
                comp.get("d", 0),
                comp.get("ma", ()),
                sig[i],
                rng,
                intercept=float(comp.get("intercept", 0.0)),
            )
            out[:, i] = np.repeat(x, per)[:n]
    elif kind == "ramp":
        R = _per_axis(comp["R"], "ramp.R")
        out[:] = rate_ramp(t, 1.0)[:, None] * R[None, :]
    elif kind == "temperature":
        s = _per_axis(comp["sensitivity"], "temperature.sensitivity")
        out[:] = temperature_bias(temperature, 1.0)[:, None] * s[None, :]
    elif kind == "steps":
        for st in comp["steps"]:
            size = _per_axis(st["size"], "steps.size")
            out += (t >= st["time"])[:, None] * size[None, :]
    elif kind == "constant":
        out[:] = _per_axis(comp["value"], "constant.value")[None, :]
    elif kind == "power_law":
        B = _per_axis(comp["B"], "power_law.B")
        for i in range(3):
            if B[i] > 0:
                out[:, i] = power_law(n, fs, B[i], rng, alpha=float(comp.get("alpha", 1.0)))
    elif kind == "thermal":
        coefs = [_per_axis(c, "thermal.coefficients") for c in comp["coefficients"]]
        for i in range(3):
            out[:, i] = thermal_bias(temperature, [c[i] for c in coefs], comp.get("reference"))
    elif kind == "replay":
        out[:] = replay_drift(comp["series"], comp["series_step"], n, fs, rng)
    else:
        raise InputError(f"unknown drift kind {kind!r}")
    return out


def replay_drift(series: np.ndarray, step: float, n: int, fs: float, rng: Rng = None) -> np.ndarray:
    """A stretch of a real slow drift ``series`` (m, 3) at ``step`` s, at ``fs`` for ``n`` samples.

    The stretch starts at a random block (drawn from ``rng``, so every seed
    replays another part of the record) and is interpolated linearly between
    the block centres.
    """
    rng = _rng(rng)
    series = np.asarray(series, dtype=np.float64)
    need = int(math.ceil(n / fs / step)) + 2
    if series.shape[0] < need:
        raise InputError(
            f"the replayed drift has {series.shape[0]} blocks of {step} s; "
            f"the scenario needs {need}"
        )
    start = int(rng.integers(0, series.shape[0] - need + 1))
    seg = series[start : start + need]
    centres = (np.arange(need) - 0.5) * step
    t = np.arange(int(n)) / fs
    return np.stack([np.interp(t, centres, seg[:, i]) for i in range(3)], axis=1)


def simulate_drift(
    components: Sequence[dict[str, Any]],
    n: int,
    fs: float,
    rng: Rng = None,
    *,
    temperature: np.ndarray | None = None,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Total drift (n, 3) and the parts, for a list of component dicts (SI units).

    Component dicts are those of the scenario schema after unit conversion
    (see ``docs/scenarios.md``): ``{"kind": "gauss_markov", "sigma", "tau"}``,
    ``random_walk`` (``K``), ``flicker`` (``B, tau_min, tau_max``), ``arima``
    (``ar, d, ma, sigma, step``), ``ramp`` (``R``), ``temperature``
    (``sensitivity``), ``steps`` (``steps = [{time, size}]``), ``constant`` (``value``).
    """
    rng = _rng(rng)
    t = np.arange(int(n)) / fs
    parts = {}
    total = np.zeros((int(n), 3))
    for i, comp in enumerate(components):
        if comp["kind"] in ("temperature", "thermal") and temperature is None:
            raise InputError("a temperature drift needs a [temperature] profile")
        x = _drift_component(comp, int(n), fs, t, rng, temperature)
        parts[f"{comp.get('name', i)}:{comp['kind']}"] = x
        total += x
    return total, parts


def _motion(spec, n, fs):
    kind = spec.get("kind", "still")
    R0 = Rotation.from_euler(
        "ZYX", [spec.get("yaw", 0.0), spec.get("pitch", 0.0), spec.get("roll", 0.0)]
    )
    if kind == "still":
        om, R, a = motion_still(
            n,
            fs,
            roll=spec.get("roll", 0.0),
            pitch=spec.get("pitch", 0.0),
            yaw=spec.get("yaw", 0.0),
        )
        return om, R, a, [(0.0, n / fs, "still")]
    if kind == "constant_rate":
        om, R, a = motion_constant_rate(n, fs, _per_axis(spec["rate"], "motion.rate"), R0=R0)
        return om, R, a, [(0.0, n / fs, "constant_rate")]
    if kind == "sinusoid":
        om, R, a = motion_sinusoid(
            n,
            fs,
            _per_axis(spec["amplitude"], "motion.amplitude"),
            _per_axis(spec["frequency"], "motion.frequency"),
            _per_axis(spec.get("phase", 0.0), "motion.phase"),
            R0=R0,
        )
        return om, R, a, [(0.0, n / fs, "sinusoid")]
    if kind == "flight":
        kw = {
            k: spec[k]
            for k in ("takeoff", "climb", "turns", "turn_duration", "bank", "hover", "pitch_cruise")
            if k in spec
        }
        return motion_flight(n, fs, start=spec.get("start", 0.0), yaw0=spec.get("yaw", 0.3), **kw)
    raise InputError(f"unknown motion kind {kind!r}")


@dataclass
class Scene:
    """The deterministic part of a scenario (the same for every seed), computed once.

    Motion, true attitude, specific force, temperature profile, the aiding
    availability and the outages; :func:`simulate` adds the random parts of one
    run to it. Build it with :func:`simulate_scene`.
    """

    fs: float
    t: np.ndarray
    calibration: float
    omega: np.ndarray
    attitude: Rotation
    accel_nav: np.ndarray
    specific_force: np.ndarray
    accel_usable: np.ndarray
    reference_valid: np.ndarray
    outages: list
    segments: list
    temperature: np.ndarray | None
    components: list


def simulate_scene(spec: dict[str, Any]) -> Scene:
    """The seed-independent part of :func:`simulate` for scenario dict ``spec``.

    Pass it to ``simulate(spec, seed=s, scene=scene)`` to simulate many runs of
    one scenario without recomputing the motion (the costly part at high rates).
    """
    sensor = spec["sensor"]
    fs = float(sensor["fs"])
    calib = float(spec.get("calibration", {}).get("duration", 0.0))
    duration = calib + float(spec["duration"])
    n = int(round(duration * fs))
    t = np.arange(n) / fs

    mspec = dict(spec.get("motion", {"kind": "still"}))
    if mspec.get("kind") == "flight":
        mspec["start"] = calib + float(mspec.get("start", 0.0))
        omega, R, accel_nav, segments = _motion(mspec, n, fs)
    else:
        nc = int(round(calib * fs))
        om_c, R_c, a_c, _ = _motion({**mspec, "kind": "still"}, max(nc, 1), fs)
        om_m, R_m, a_m, seg_m = _motion(mspec, n - nc, fs)
        omega = np.vstack([om_c[:nc], om_m])
        R = Rotation.concatenate([R_c[:nc], R_m]) if nc else R_m
        accel_nav = np.vstack([a_c[:nc], a_m])
        segments = ([(0.0, calib, "calibration")] if nc else []) + [
            (a + calib, b + calib, s) for a, b, s in seg_m
        ]

    temperature = None
    if "temperature" in spec:
        tp = spec["temperature"]
        temperature = temperature_profile(
            t, start=tp.get("start", 20.0), end=tp.get("end", 40.0), tau=tp.get("tau", 600.0)
        )
    # Times in a scenario (bias steps, outages) count from the end of the calibration segment.
    comps = []
    for c in spec.get("drift", []):
        if c["kind"] == "steps":
            c = {**c, "steps": [{**st, "time": float(st["time"]) + calib} for st in c["steps"]]}
        comps.append(c)

    f_b = _body_specific_force(R, accel_nav)
    threshold = float(sensor.get("accel_threshold", 0.02))
    accel_usable = np.linalg.norm(accel_nav, axis=1) < threshold
    ref = spec.get("reference", {})
    valid = np.ones((n, 3), bool)
    if ref.get("kind", "heading") == "heading":
        valid[:, :2] = False
    if ref.get("kind") == "none":
        valid[:] = False
    outages = [dict(o) for o in spec.get("outage", [])]
    for o in outages:
        o["start"] = float(o["start"]) + calib
        o["end"] = float(o["end"]) + calib
        inside = (t >= o["start"]) & (t < o["end"])
        what = o.get("what", "reference")
        o["what"] = what
        if what in ("reference", "all"):
            valid[inside] = False
        if what == "heading":
            valid[inside, 2] = False
        if what in ("accel", "all"):
            accel_usable[inside] = False
    return Scene(
        fs=fs,
        t=t,
        calibration=calib,
        omega=omega,
        attitude=R,
        accel_nav=accel_nav,
        specific_force=f_b,
        accel_usable=accel_usable,
        reference_valid=valid,
        outages=outages,
        segments=segments,
        temperature=temperature,
        components=comps,
    )


def simulate(
    spec: dict[str, Any], *, seed: int | None = None, scene: Scene | None = None
) -> Simulation:
    """Simulate a scenario dict (SI units; see :func:`driftkf.scenarios.load_scenario`).

    The timeline is the calibration segment (still, at the motion's initial
    attitude) followed by the motion, in one continuous recording: drift
    runs through both, as on a vehicle that sits on the ground before it flies.

    Parameters
    ----------
    spec : dict
    seed : int, optional
        Default ``spec["seed"]``.
    scene : Scene, optional
        :func:`simulate_scene` of the same ``spec`` (computed here when absent).

    Returns
    -------
    Simulation
    """
    seed = spec.get("seed", 0) if seed is None else seed
    rng = np.random.default_rng(seed)
    sc = simulate_scene(spec) if scene is None else scene
    sensor = spec["sensor"]
    fs, t = sc.fs, sc.t
    n = t.size
    drift, parts = simulate_drift(sc.components, n, fs, rng, temperature=sc.temperature)

    white_sigma = _per_axis(sensor.get("noise_density", 0.0), "sensor.noise_density") * math.sqrt(
        fs
    )
    gyro = sc.omega + drift + rng.standard_normal((n, 3)) * white_sigma[None, :]
    q = _per_axis(sensor.get("quantisation", 0.0), "sensor.quantisation")
    for i in range(3):
        if q[i] > 0:
            gyro[:, i] = np.round(gyro[:, i] / q[i]) * q[i]
    sat = _per_axis(sensor.get("saturation", np.inf), "sensor.saturation")
    gyro = np.clip(gyro, -sat[None, :], sat[None, :])
    for axis in sensor.get("dead_axes", []):
        gyro[:, int(axis)] = 0.0

    accel_sigma = _per_axis(sensor.get("accel_noise", 0.02), "sensor.accel_noise")
    accel = sc.specific_force + rng.standard_normal((n, 3)) * accel_sigma[None, :]

    ref = spec.get("reference", {})
    ref_sigma = _per_axis(ref.get("sigma", 0.01), "reference.sigma")
    nu = rng.standard_normal((n, 3)) * ref_sigma[None, :]
    return Simulation(
        fs=fs,
        t=t,
        gyro=gyro,
        accel=accel,
        rate_true=sc.omega,
        drift_true=drift,
        attitude_true=sc.attitude,
        accel_usable=sc.accel_usable.copy(),
        reference_noise=nu,
        reference_valid=sc.reference_valid.copy(),
        outages=[dict(o) for o in sc.outages],
        calibration=(0.0, sc.calibration),
        white_sigma=white_sigma,
        drift_parts=parts,
        temperature=sc.temperature,
        segments=list(sc.segments),
        spec=spec,
    )
