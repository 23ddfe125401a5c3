"""Out-of-sample validation of gyro drift correction on real logs: a simulated aiding outage.

The protocol (``driftkf validate``, docs/validation.md):

- **Origins** ``o`` are spread over the log: the first one after at least
  :data:`MIN_FIT_S` seconds (and :data:`FIT_FRACTION` of the log) of data,
  each with the attitude reference present at ``o`` and at ``o + h`` and no
  gyro gap longer than :data:`MAX_GAP_S` in between.
- **Fit data**: every model parameter is fitted on data before the first
  origin only (a still segment there when it is long enough for the method,
  else the flight itself through in-flight identification), or comes from
  ``models`` (``--model``).
- **State at each origin**: ONE causal pass of the attitude-mode filter
  (the gyro integrated against the reference; still samples measure the
  drift directly) over the whole log; the filtered state at each origin's
  gyro step uses only the samples up to it. After ``o`` the reference is
  withheld and the drift is forecast ``h`` seconds ahead from that state
  (``H F^k x``).
- **Metrics** per origin and horizon: the attitude dead-reckoning error
  (``gyro - forecast`` integrated from the reference attitude at ``o``
  (nearest reference sample) to ``o + h``, one exponential-map step per IMU
  sample, compared with the reference nearest ``o + h``): rotation angle,
  tilt and heading (degrees); with two IMUs the RMS below 0.1 Hz of the
  difference of the two corrected IMUs over ``(o, o + h]`` (rad/s); where a
  still segment falls in ``(o, o + h]`` the norm of the corrected mean there
  (rad/s). A method's ``value`` is the RMS over the ``n`` origins scored;
  95% intervals by a moving-block bootstrap over origins.

Methods: ``raw`` (no correction), ``offset`` (one constant per axis from the
fit data), ``ekf`` (the autopilot's own gyro-bias estimate at ``o``, frozen),
``rw`` (white noise + random-walk bias, the state EKF2/EKF3 carry), ``gm``,
``noise`` (GMWM-selected noise sum), ``arima``, ``wavelet-ar``, ``model``
(the given model file), and ``auto`` (the method with the smallest
dead-reckoning error in an inner validation on the data before the first
origin).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np
import scipy.signal
from numba import njit

from .. import models
from .._bootstrap import block_bootstrap_indices
from .._errors import DriftKFError, InputError, ModelError
from .._geometry import euler_to_quat, heading_difference, rotation_angle, tilt_angle
from ..kalman import _kernels
from ..kalman._events import event_forward, event_plan, kernel_array, sparse_csr
from ..models import NoiseSum, RandomWalk, WhiteNoise
from ..models._modelset import ModelSet, load_models
from ..statespace import HoldSchedule
from ._attitude_ref import drift_measurements, estimate_reference_noise
from ._drift_filter import ATTITUDE_MIN_GYRO_HZ, _still_mask, attitude_axis_model, reference_slots
from ._inflight import fit_inflight, usable_reference
from ._log_fit import MIN_SAMPLES
from ._log_fit import _make_model as fit_model
from ._log_input import LogInput, imu_for_core, load_log_input
from ._robust import bridge_nonfinite
from ._thermal_term import ThermalTerms, imu_terms
from ._timegrid import place_on_grid

__all__ = [
    "validate_log",
    "ValidationResult",
    "VALIDATION_METHODS",
    "VALIDATION_METRICS",
    "DEFAULT_HORIZONS",
    "DEFAULT_ORIGINS",
    "MIN_FIT_S",
    "paired_difference",
    "block_bootstrap_rms",
]

VALIDATION_METHODS = ("raw", "offset", "ekf", "rw", "gm", "noise", "arima", "wavelet-ar", "auto")
BASELINES = ("raw", "offset", "ekf")
MODEL_METHODS = ("rw", "gm", "noise", "arima", "wavelet-ar", "model")
#: ``thermal+<m>``: ``m`` on ``gyro - c(T)``, the thermal curve fitted on the data before the
#: first origin (``driftkf correct --temperature auto``'s choice there); not in the default list.
THERMAL_BASES = ("offset", "rw", "gm", "noise", "arima", "wavelet-ar", "model")
THERMAL_PREFIX = "thermal+"
VALIDATION_METRICS = ("attitude_deg", "tilt_deg", "heading_deg", "inter_imu_rms", "still_mean")
DEFAULT_HORIZONS = (10.0, 30.0, 60.0)
DEFAULT_ORIGINS = 30

#: Seconds of data the first origin needs before it (the fit data).
MIN_FIT_S = 60.0
#: The first origin is also at least this fraction of the log's span after its start, so
#: the models see more than one minute of a long log.
FIT_FRACTION = 1.0 / 3.0
#: Longest gyro gap (s) allowed inside an origin's window.
MAX_GAP_S = 0.5
#: The reference sample nearest ``o`` (and ``o + h``) must be this close (s).
REFERENCE_TOLERANCE_S = 0.25
#: Still samples (s) needed in ``(o, o + h]`` for the still-mean metric, and in the fit data
#: for the offset to be the still mean.
MIN_STILL_S = 1.0
OFFSET_MIN_STILL_S = 10.0
#: Bootstrap resamples and the seed (fixed: the same log gives the same intervals).
BOOTSTRAP_RESAMPLES = 1000
BOOTSTRAP_SEED = 20241
#: Low-pass cut-off (Hz) of the inter-IMU metric.
INTER_IMU_CUTOFF_HZ = 0.1
#: Inner validation of ``auto``: horizon (s, at most), number of origins, first origin at this
#: fraction of the fit data.
AUTO_HORIZON_S = 30.0
AUTO_ORIGINS = 20
AUTO_FIRST_FRACTION = 0.4

#: ``rw`` without a still segment or in-flight fit: EKF3's defaults (EK3_GYRO_P_NSE 0.015 rad/s
#: white rate noise, EK3_GBIAS_P_NSE 1e-3 rad/s^2 taken as the rate random walk, initial bias
#: uncertainty 2.5 deg/s).
EKF3_GYRO_NOISE = 0.015
EKF3_GBIAS_RW = 1e-3
EKF3_BIAS_SIGMA0 = math.radians(2.5)


# ------------------------------------------------------------------------------ kernels


def _forecast_arrays(G, X):
    """Forecasts ``FC[o, k - 1, a] = G[a, k - 1] . X[a, o]`` (n_o, K, 3) for every origin
    and step ahead (K = 1 for a constant forecast)."""
    n_o, K = X.shape[1], G.shape[1]
    FC = np.empty((n_o, K, 3))
    for a in range(3):
        FC[:, :, a] = X[a] @ G[a].T
    return FC


def _call(kernel, *args):
    """``kernel(*args)`` with every array argument C-contiguous, once the background
    compilation is over (:func:`driftkf.kalman._kernels.before_kernel_call`): numba compiles
    one specialisation per array layout, and :func:`compile_kernels` compiles the
    C-contiguous one."""
    _kernels.before_kernel_call(kernel)
    return kernel(*(np.ascontiguousarray(a) if isinstance(a, np.ndarray) else a for a in args))


def compile_kernels() -> None:
    """Run the dead reckoning, the inter-IMU sums and the impulse rows on tiny inputs of the
    types the validation gives them: numba compiles (or loads) them
    (:mod:`driftkf._background_compile`)."""
    n, n_o, n_h, K = 6, 2, 2, 3
    t = np.arange(n, dtype=np.float64)
    gyro = np.zeros((n, 3))
    slots = np.arange(n, dtype=np.int64)
    starts = np.ones(n_o, dtype=np.int64)
    ends = np.full((n_o, n_h), n - 1, dtype=np.int64)
    q0 = np.tile([1.0, 0.0, 0.0, 0.0], (n_o, 1))
    FC = np.zeros((n_o, K, 3))
    _call(_walk, t, gyro, slots, np.ones(n, dtype=bool), starts, starts, ends, q0, FC)
    _call(_pair, gyro, slots, starts, FC, slots, slots, starts, FC, starts, ends)
    _call(_impulse, np.eye(2), np.ones(2), K)


@njit(cache=True)
def _walk(t, gyro, slots, still, starts, start_slot, ends, q0, FC):
    """Dead reckoning from each origin: attitude at each horizon's last sample, still sums.

    Sample ``i`` of a window rotates the attitude by ``Exp((gyro_i - b_i) (t_i - t_{i-1}))``
    (body frame, right-multiplied; quaternions (w, x, y, z)), ``b_i`` the forecast
    ``FC[o, k - 1]`` for the sample ``k`` grid steps after the origin's.
    """
    n_o, n_h = ends.shape
    K = FC.shape[1]
    q_end = np.zeros((n_o, n_h, 4))
    still_n = np.zeros((n_o, n_h))
    still_sum = np.zeros((n_o, n_h, 3))
    for o in range(n_o):
        w, x, y, z = q0[o, 0], q0[o, 1], q0[o, 2], q0[o, 3]
        cnt = 0.0
        sx = 0.0
        sy = 0.0
        sz = 0.0
        i = starts[o]
        for h in range(n_h):
            stop = ends[o, h]
            while i <= stop:
                k = min(max(slots[i] - start_slot[o] - 1, 0), K - 1)
                r0 = gyro[i, 0] - FC[o, k, 0]
                r1 = gyro[i, 1] - FC[o, k, 1]
                r2 = gyro[i, 2] - FC[o, k, 2]
                if still[i]:
                    cnt += 1.0
                    sx += r0
                    sy += r1
                    sz += r2
                dt = t[i] - t[i - 1]
                vx, vy, vz = r0 * dt, r1 * dt, r2 * dt
                th = math.sqrt(vx * vx + vy * vy + vz * vz)
                if th > 1e-12:
                    c = math.cos(0.5 * th)
                    s = math.sin(0.5 * th) / th
                else:
                    c = 1.0 - th * th / 8.0
                    s = 0.5 - th * th / 48.0
                bw, bx, by, bz = c, s * vx, s * vy, s * vz
                w, x, y, z = (
                    w * bw - x * bx - y * by - z * bz,
                    w * bx + x * bw + y * bz - z * by,
                    w * by - x * bz + y * bw + z * bx,
                    w * bz + x * by - y * bx + z * bw,
                )
                i += 1
            nrm = math.sqrt(w * w + x * x + y * y + z * z)
            q_end[o, h, 0] = w / nrm
            q_end[o, h, 1] = x / nrm
            q_end[o, h, 2] = y / nrm
            q_end[o, h, 3] = z / nrm
            still_n[o, h] = cnt
            still_sum[o, h, 0] = sx
            still_sum[o, h, 1] = sy
            still_sum[o, h, 2] = sz
    return q_end, still_n, still_sum


@njit(cache=True)
def _pair(d_lp, slots_a, start_a, FCa, b_index, slots_b, start_b, FCb, starts, ends):
    """Sum over ``(o, o + h]`` of |low-passed raw difference - forecast difference|^2, count."""
    n_o, n_h = ends.shape
    Ka, Kb = FCa.shape[1], FCb.shape[1]
    ss = np.zeros((n_o, n_h))
    cnt = np.zeros((n_o, n_h))
    for o in range(n_o):
        acc = 0.0
        c = 0.0
        i = starts[o]
        for h in range(n_h):
            while i <= ends[o, h]:
                ka = min(max(slots_a[i] - start_a[o] - 1, 0), Ka - 1)
                kb = min(max(slots_b[b_index[i]] - start_b[o] - 1, 0), Kb - 1)
                for a in range(3):
                    e = d_lp[i, a] - (FCa[o, ka, a] - FCb[o, kb, a])
                    acc += e * e
                c += 1.0
                i += 1
            ss[o, h] = acc
            cnt[o, h] = c
    return ss, cnt


# ------------------------------------------------------------------------- statistics


def _block_length(times, horizon):
    """Origins whose windows overlap are dependent: blocks span about one horizon."""
    if times.size < 2:
        return 1
    # the spacing of the origins, not a log's sample step (logio's median_step): the
    # origins are distinct, so every difference of the sorted times is a spacing
    spacing = float(np.median(np.diff(np.sort(times))))
    L = int(math.ceil(horizon / spacing)) if spacing > 0 else 1
    return max(1, min(L, times.size // 2 if times.size >= 4 else 1))


def block_bootstrap_rms(errors, times, horizon, *, seed=BOOTSTRAP_SEED):
    """RMS of per-origin ``errors`` (NaN = not scored) and its 95% block-bootstrap interval.

    Returns
    -------
    value, ci_low, ci_high : float or None
    n : int
    """
    e = np.asarray(errors, dtype=np.float64)
    ok = np.isfinite(e)
    n = int(ok.sum())
    if n == 0:
        return None, None, None, 0
    e, t = e[ok], np.asarray(times, dtype=np.float64)[ok]
    value = float(np.sqrt(np.mean(e * e)))
    if n < 2:
        return value, None, None, n
    idx = block_bootstrap_indices(
        n, _block_length(t, horizon), BOOTSTRAP_RESAMPLES, np.random.default_rng(seed)
    )
    boot = np.sqrt(np.mean(e[idx] ** 2, axis=1))
    return value, float(np.percentile(boot, 2.5)), float(np.percentile(boot, 97.5)), n


def paired_difference(err_a, err_b, times, horizon, *, seed=BOOTSTRAP_SEED):
    """RMS(a) - RMS(b) over the origins both scored, with a paired 95% bootstrap interval.

    The same resampled origins enter both RMS values, so what the two methods share
    (a hard stretch of flight) cancels.

    Returns
    -------
    dict
        ``{"difference", "ci_low", "ci_high", "n"}`` (None values when fewer than two
        common origins).
    """
    a, b = np.asarray(err_a, dtype=np.float64), np.asarray(err_b, dtype=np.float64)
    ok = np.isfinite(a) & np.isfinite(b)
    n = int(ok.sum())
    if n < 2:
        return {"difference": None, "ci_low": None, "ci_high": None, "n": n}
    a, b, t = a[ok], b[ok], np.asarray(times, dtype=np.float64)[ok]
    diff = float(np.sqrt(np.mean(a * a)) - np.sqrt(np.mean(b * b)))
    idx = block_bootstrap_indices(
        n, _block_length(t, horizon), BOOTSTRAP_RESAMPLES, np.random.default_rng(seed)
    )
    boot = np.sqrt(np.mean(a[idx] ** 2, axis=1)) - np.sqrt(np.mean(b[idx] ** 2, axis=1))
    return {
        "difference": diff,
        "ci_low": float(np.percentile(boot, 2.5)),
        "ci_high": float(np.percentile(boot, 97.5)),
        "n": n,
    }


# ---------------------------------------------------------------------------- results


@dataclass
class ValidationResult:
    """What :func:`validate_log` measured on one log.

    Attributes
    ----------
    path : str
    origins_s : ndarray
        Origin times (s since the log's first timestamp).
    horizons_s : list of float
    rows : list of dict
        One per (method, horizon, metric[, imu]): ``method, horizon_s, metric, value,
        ci_low, ci_high, n`` (+ ``imu``; ``reason`` where ``value`` is None; ``chosen``
        on ``auto`` rows).
    errors : dict
        ``(method, horizon_s, metric, imu) -> per-origin errors`` (NaN where not scored),
        for paired comparisons.
    chosen : dict
        IMU -> the method ``auto`` chose, with the inner-validation figures.
    fits : dict
        IMU -> method -> where its parameters came from.
    notes : list of str
    """

    path: str
    origins_s: np.ndarray
    horizons_s: list
    rows: list = field(default_factory=list)
    errors: dict = field(default_factory=dict)
    chosen: dict = field(default_factory=dict)
    fits: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    multi_imu: bool = False
    offsets: dict = field(default_factory=dict)

    def to_dict(self):
        """The ``driftkf validate --json`` entry of this log."""
        return {
            "path": os.path.abspath(self.path),
            "origins_s": [float(o) for o in self.origins_s],
            "results": [dict(r) for r in self.rows],
        }

    def row(self, method, horizon, metric, imu=None):
        for r in self.rows:
            if (
                r["method"] == method
                and r["horizon_s"] == float(horizon)
                and r["metric"] == metric
                and (imu is None or r.get("imu") == imu)
            ):
                return r
        raise KeyError((method, horizon, metric, imu))

    def paired(self, a, b, horizon, metric, imu):
        """:func:`paired_difference` of methods ``a`` and ``b`` at the same origins."""
        ea = self.errors.get((a, float(horizon), metric, imu))
        eb = self.errors.get((b, float(horizon), metric, imu))
        if ea is None or eb is None:
            return {"difference": None, "ci_low": None, "ci_high": None, "n": 0}
        return paired_difference(ea, eb, self.origins_s, horizon)

    def table(self):
        """Plain-text table: one line per metric, horizon and IMU, one column per method."""
        methods = list(dict.fromkeys(r["method"] for r in self.rows))
        keys = list(dict.fromkeys((r["metric"], r["horizon_s"], r.get("imu")) for r in self.rows))
        by = {(r["method"], r["metric"], r["horizon_s"], r.get("imu")): r for r in self.rows}
        # 12 characters a column; wider for long names (thermal+wavelet-ar)
        width = {m: max(12, len(m) + 1) for m in methods}
        head = f"{'metric':<14}{'h(s)':>6} {'imu':<14}" + "".join(
            f"{m:>{width[m]}}" for m in methods
        )
        lines = [f"{self.path}: {len(self.origins_s)} origins", head]
        for metric, h, imu in keys:
            cells = []
            for m in methods:
                r = by.get((m, metric, h, imu))
                v = None if r is None else r["value"]
                w = width[m]
                cells.append(f"{'-':>{w}}" if v is None else f"{v:>{w}.4g}")
            if all(c.strip() == "-" for c in cells):
                continue
            lines.append(f"{metric:<14}{h:>6g} {imu or '':<14}" + "".join(cells))
        reasons = {}
        for r in self.rows:
            if r.get("reason"):
                reasons.setdefault(r["reason"], {})[r["method"]] = None
        lines += [f"  not scored ({', '.join(ms)}): {why}" for why, ms in reasons.items()]
        lines += [
            f"  auto on {imu}: {c['chosen']} ({c['reason']})" for imu, c in self.chosen.items()
        ]
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


# ----------------------------------------------------------------------- the protocol


class _Skip(DriftKFError):
    """A method or a log that the protocol cannot score; the message is the reason."""


def _reference_name(log, reference):
    name, why = usable_reference(log.attitude, "auto" if reference in (None, "auto") else reference)
    if name is None:
        raise _Skip(f"{why}: the dead-reckoning test needs an attitude reference")
    return name


def _yaw_is_heading(yaw):
    yaw = np.asarray(yaw)
    return bool(yaw.size > 1 and np.ptp(yaw) > 0 and np.any(yaw != 0))


def _nearest(t_sorted, x):
    """Index of the sample of ``t_sorted`` nearest each ``x`` (ties: the earlier one)."""
    j = np.clip(np.searchsorted(t_sorted, x), 1, t_sorted.size - 1)
    left = t_sorted[j - 1]
    right = t_sorted[j]
    return np.where(np.abs(x - left) <= np.abs(right - x), j - 1, j)


def _max_gap(times, a, b):
    """Largest gap between consecutive samples covering [a, b] (inf when not covered)."""
    i0 = int(np.searchsorted(times, a, side="right")) - 1
    i1 = int(np.searchsorted(times, b, side="left"))
    if i0 < 0 or i1 >= times.size:
        return math.inf
    return float(np.max(np.diff(times[i0 : i1 + 1])))


def _window_ok(o, h, t_ref, imu_times):
    near = t_ref[_nearest(t_ref, np.array([o, o + h]))]
    if np.any(np.abs(near - np.array([o, o + h])) > REFERENCE_TOLERANCE_S):
        return False
    return all(_max_gap(t, o, o + h) <= MAX_GAP_S for t in imu_times)


def _spread(valid, n):
    """``n`` candidates spread evenly over the valid ones (all when fewer)."""
    if valid.size <= n:
        return valid
    return valid[np.unique(np.round(np.linspace(0, valid.size - 1, n)).astype(int))]


def choose_origins(t_ref, imu_times, horizons, n_origins, t_start, t_first, t_last):
    """Origins in [t_first, t_last - h] where the windows hold, for the largest horizon
    that has at least two; the horizons longer than that are reported infeasible.

    Returns
    -------
    origins : ndarray
    feasible : list of bool, one per horizon
    """
    feasible = [False] * len(horizons)
    origins = np.zeros(0)
    for hi in sorted(range(len(horizons)), key=lambda k: -horizons[k]):
        h = horizons[hi]
        if t_last - h <= t_first:
            continue
        cand = np.linspace(t_first, t_last - h, max(4 * n_origins, 200))
        ok = np.array([_window_ok(o, h, t_ref, imu_times) for o in cand])
        if ok.sum() >= 2:
            origins = _spread(cand[ok], n_origins)
            for k, hk in enumerate(horizons):
                feasible[k] = hk <= h
            break
    return origins, feasible


@dataclass
class _Imu:
    """One sensor's data as the protocol uses it."""

    name: str
    channels: list
    times: np.ndarray
    gyro: np.ndarray
    grid: object
    still: np.ndarray
    q0_index: np.ndarray | None = None


def _after_data(times, t_start, seconds):
    """The time by which ``seconds`` of gyro data (gaps above MAX_GAP_S not counted) have
    been logged after ``t_start``."""
    d = np.diff(times)
    d = np.where((d > 0) & (d <= MAX_GAP_S) & (times[1:] > t_start), d, 0.0)
    k = int(np.searchsorted(np.cumsum(d), seconds))
    return float(times[min(k + 1, times.size - 1)]) if k < d.size else math.inf


def _ekf_core(log, imu_name):
    """The live EKF gyro-bias estimate of sensor ``imu_name`` (``log.bias`` entry), or _Skip."""
    names = [i.name for i in log.imus]
    core = next((c for c in log.bias if imu_for_core(names, c) == imu_name), None)
    if core is None:
        raise _Skip("no EKF gyro-bias message (XKF1/NKF1/EKF1 GX/GY/GZ) for this IMU")
    bias = log.bias[core]
    vals = np.asarray(bias["values"], dtype=np.float64)
    if not np.any(vals != 0) or np.all(np.ptp(vals, axis=0) == 0):
        raise _Skip(f"{bias['source']} gyro bias is constant or all zero (dead channel)")
    return bias


def ekf_bias_series(log, imu_name, times):
    """The EKF's gyro bias held from each of its samples to the next, at ``times`` (n, 3)
    (the first sample before it is logged): what an on-board correction by it applies."""
    bias = _ekf_core(log, imu_name)
    k = np.searchsorted(np.asarray(bias["t"], dtype=np.float64), times, side="right") - 1
    return np.asarray(bias["values"], dtype=np.float64)[np.maximum(k, 0)]


def _still_pieces(segments, a, b):
    return [(max(s, a), min(e, b)) for s, e in segments if min(e, b) > max(s, a)]


def _in_pieces(times, pieces):
    """Mask of the samples in any closed interval ``[a, b]`` of ``pieces``.

    Sorted times (the usual case) take two binary searches per piece instead of two
    comparisons of every sample: validation asks this once per origin.
    """
    sel = np.zeros(times.size, bool)
    if not pieces:
        return sel
    if times.size and np.all(times[1:] >= times[:-1]):
        for a, b in pieces:
            sel[np.searchsorted(times, a, "left") : np.searchsorted(times, b, "right")] = True
        return sel
    for a, b in pieces:
        sel |= (times >= a) & (times <= b)
    return sel


def _make_model(method, average=1):
    if method == "rw":
        return models.NoiseSum(components="wn+rw", average=average)
    if method == "noise":
        # the same sum as in-flight identification fits: white + random walk + Gauss-Markov
        return models.NoiseSum(components="wn+rw+gm", average=average)
    return fit_model(method, average)


def _min_samples(method):
    return MIN_SAMPLES.get(method, MIN_SAMPLES["gm"])


def _ekf3_default_rw(dt):
    terms = [
        WhiteNoise.from_params(dt=dt, bias="none", sigma2=EKF3_GYRO_NOISE**2),
        RandomWalk.from_params(dt=dt, gamma2=EKF3_GBIAS_RW**2 * dt),
    ]
    terms[1].level_var_ = EKF3_BIAS_SIGMA0**2
    return NoiseSum.from_terms(terms)


class _Protocol:
    """State shared by the methods of one log."""

    def __init__(self, log, ref, horizons, n_origins, models, fit_window):
        self.log = log
        self.ref = ref
        att = log.attitude[ref]
        self.t_ref = np.asarray(att["t"], dtype=np.float64)
        self.heading = _yaw_is_heading(att["yaw"])
        self.q_ref = euler_to_quat(att["roll"], att["pitch"], att["yaw"])
        self.q_ref_filter = (
            self.q_ref
            if self.heading
            else euler_to_quat(att["roll"], att["pitch"], np.zeros_like(att["yaw"]))
        )
        self.horizons = [float(h) for h in horizons]
        self.n_origins = int(n_origins)
        self.models = models
        self._thermal = None
        self.thermal_setting = "auto"
        self.segments = list(log.still_segments)
        self.imus = []
        for imu in log.imus:
            grid = place_on_grid(np.asarray(imu.gyro[0].times, dtype=np.float64))
            times = grid.times  # corrupt stamps repaired, as the filters see them
            # non-finite samples bridged as the attitude mode of correct does
            gyro = bridge_nonfinite(  # copies: the (n, 3) stack need not be float64 twice
                times, np.stack([c.values for c in imu.gyro], axis=1).astype(np.float64, copy=False)
            )
            self.imus.append(
                _Imu(imu.name, list(imu.gyro), times, gyro, grid, _still_mask(times, self.segments))
            )
        t_start = max(max(i.times[0] for i in self.imus), self.t_ref[0])
        t_end = min(min(i.times[-1] for i in self.imus), self.t_ref[-1])
        self.t_start = t_start
        if fit_window is not None:
            t_first = float(fit_window)
        else:
            t_first = max(
                t_start + FIT_FRACTION * (t_end - t_start),
                # + 1 s: in-flight identification counts the span of the
                # reference samples, one reference interval less than the data
                _after_data(self.imus[0].times, t_start, MIN_FIT_S + 1.0),
            )
        self.t_first = t_first
        self.origins, self.feasible = choose_origins(
            self.t_ref,
            [i.times for i in self.imus],
            self.horizons,
            n_origins,
            t_start,
            t_first,
            t_end,
        )
        self.t_fit_end = float(self.origins[0]) if self.origins.size else t_first
        span = self.t_fit_end - t_start
        self.h_auto = min(AUTO_HORIZON_S, span / 4.0)
        inner, _ = choose_origins(
            self.t_ref,
            [i.times for i in self.imus],
            [self.h_auto],
            AUTO_ORIGINS,
            t_start,
            t_start + AUTO_FIRST_FRACTION * span,
            self.t_fit_end,
        )
        self.inner = inner
        self._measurements = {}
        self.offsets = {}

    # -- thermal variant ---------------------------------------------------------------
    def thermal(self):
        """``(protocol, terms)``: this protocol on ``gyro - c(T)`` (``thermal+<m>``), with
        each channel's curve fitted on the drift observations before the first origin and
        kept where its held-out evidence there keeps it; same origins."""
        if self._thermal is None:
            forced = self.thermal_setting == "on"
            terms = ThermalTerms(self.thermal_setting)
            for imu in self.log.imus:
                try:
                    imu_terms(
                        terms,
                        self.log,
                        imu,
                        "attitude",
                        self.ref,
                        forced=forced,
                        t_end=self.t_fit_end,
                    )
                except InputError as exc:  # forced without a usable temperature
                    raise _Skip(str(exc)) from None
            proto = _Protocol(
                terms.log_without(self.log),
                self.ref,
                self.horizons,
                self.n_origins,
                self.models,
                self.t_first,
            )
            if not (
                np.array_equal(proto.origins, self.origins)
                and np.array_equal(proto.inner, self.inner)
            ):
                raise _Skip("the thermal variant's origins differ (internal error)")
            self._thermal = (proto, terms)
        return self._thermal

    # -- windows ---------------------------------------------------------------------
    def windows(self, imu, origins, horizons):
        """(starts, start_slot, ends (n_o, n_h), q0 (n_o, 4), q1 (n_o, n_h, 4))."""
        t = imu.times
        last = np.searchsorted(t, origins, side="right") - 1
        starts = last + 1
        start_slot = imu.grid.slots[np.maximum(last, 0)]
        ends = np.stack(
            [np.searchsorted(t, origins + h, side="right") - 1 for h in horizons], axis=1
        )
        q0 = self.q_ref[_nearest(self.t_ref, origins)]
        q1 = np.stack([self.q_ref[_nearest(self.t_ref, origins + h)] for h in horizons], axis=1)
        return starts, start_slot, ends, q0, q1

    # -- measurements ------------------------------------------------------------------
    def measurements(self, imu):
        if imu.name not in self._measurements:
            t_ref, z = drift_measurements(
                imu.times, imu.gyro, self.t_ref, self.q_ref_filter, self.segments
            )
            fit = t_ref <= self.t_fit_end
            r_att = estimate_reference_noise(z[fit] if fit.sum() >= 3 else z)
            self._measurements[imu.name] = (t_ref, z, r_att)
        return self._measurements[imu.name]

    def axis_observable(self, axis):
        return axis != "z" or self.heading or bool(self.segments)

    # -- fits --------------------------------------------------------------------------
    def fit_models(self, imu, method):
        """Per axis the drift model of ``method``, fitted on data before the first origin."""
        if method == "model":
            out = {}
            for ch in imu.channels:
                m = self.models.for_channel(ch.name)
                if m is None:
                    raise _Skip(f"the model file has no model for {ch.name}")
                out[ch.axis] = m
            return out, "the given model file"
        pieces = _still_pieces(self.segments, self.t_start, self.t_fit_end)
        need = _min_samples(method)
        best = max(pieces, key=lambda p: p[1] - p[0]) if pieces else None
        if best is not None:
            sel = (imu.times >= best[0]) & (imu.times <= best[1])
            if sel.sum() >= need:
                fs = 1.0 / imu.grid.dt
                out = {}
                for ch in imu.channels:
                    try:
                        out[ch.axis] = _make_model(method).fit(ch.values[sel], fs)
                    except (ModelError, InputError) as exc:
                        raise _Skip(
                            f"{method} fit on the still segment {best[0]:.1f}-"
                            f"{best[1]:.1f} s failed: {exc}"
                        ) from None
                return out, f"still segment {best[0]:.1f}-{best[1]:.1f} s before the first origin"
        if method in ("arima", "wavelet-ar"):
            raise _Skip(
                f"{method} is fitted on a still segment only (the in-flight likelihood "
                f"cannot fit it) and the data before the first origin has none long "
                f"enough ({need} samples)"
            )
        if method == "rw":
            # the in-flight likelihood has no random-walk-only model: EKF3's own noises
            m = _ekf3_default_rw(imu.grid.dt)
            return (
                {ax: m for ax in "xyz"},
                "EKF3 default noises (no still segment before the first origin)",
            )
        try:
            fit = fit_inflight(
                self.log,
                imu.name,
                model=method,
                t_start=self.t_start,
                t_end=self.t_fit_end,
                reference=self.ref,
            )
        except DriftKFError as exc:
            raise _Skip(
                f"in-flight identification of {method} on the data before the first "
                f"origin failed: {exc}"
            ) from None
        if fit.model != method:
            raise _Skip(
                f"in-flight identification on the data before the first origin fitted "
                f"{fit.model} instead of {method}: " + "; ".join(fit.warnings[:1])
            )
        how = (
            f"in-flight identification ({fit.method}) on {self.t_start:.1f}-{self.t_fit_end:.1f} s"
        )
        flags = sorted({f for fl in fit.flags.values() for f in fl})
        if flags:
            how += " [" + ", ".join(flags) + "]"
        return dict(fit.models), how

    # -- forecasters ---------------------------------------------------------------------
    def constant(self, values):
        """(G, X) of a constant forecast ``values`` (n_o, 3)."""
        values = np.asarray(values, dtype=np.float64)
        G = np.ones((3, 1, 1))
        X = np.ascontiguousarray(values.T[:, :, None])
        return G, X

    def offset(self, imu, t_end=None):
        """One constant per axis from the data in [log start, ``t_end``] (default: the fit
        data, before the first origin), and how it was found."""
        fit_data = t_end is None
        t_end = self.t_fit_end if fit_data else float(t_end)
        sel = _in_pieces(imu.times, _still_pieces(self.segments, self.t_start, t_end))
        before = "before the first origin" if fit_data else "before the origin"
        if sel.sum() * imu.grid.dt >= OFFSET_MIN_STILL_S:
            c, how = imu.gyro[sel].mean(axis=0), f"mean of the still samples {before}"
        else:
            t_ref, z, _ = self.measurements(imu)
            fit = (t_ref >= self.t_start) & (t_ref <= t_end)
            if fit.sum() < 3:
                raise _Skip(f"too few reference samples {before} for an offset")
            # z = -(integral of the drift): a constant drift is minus its slope.
            slope = np.polyfit(t_ref[fit] - t_ref[fit][0], z[fit], 1)[0]
            c = -np.asarray(slope, dtype=np.float64)
            if not self.heading:
                c[2] = imu.gyro[sel, 2].mean() if sel.any() else 0.0
            how = f"mean drift against the reference {before}"
        if fit_data:
            self.offsets[imu.name] = c
        return c, how

    def ekf(self, imu, origins):
        """The autopilot's bias at each origin (last sample at or before it), or _Skip."""
        bias = _ekf_core(self.log, imu.name)
        vals = np.asarray(bias["values"], dtype=np.float64)
        t = np.asarray(bias["t"], dtype=np.float64)
        k = np.searchsorted(t, origins, side="right") - 1
        out = np.where((k >= 0)[:, None], vals[np.maximum(k, 0)], np.nan)
        return out, f"{bias['source']} GX/GY/GZ at the origin, frozen"

    def filtered(self, imu, method, models, origins):
        """(G, X) from ONE causal attitude-mode pass: drift-block state at every origin."""
        t_ref, z, r_att = self.measurements(imu)
        last = np.searchsorted(imu.times, origins, side="right") - 1
        slots = imu.grid.slots[np.maximum(last, 0)]
        reach = (
            np.searchsorted(imu.times, origins + max(self.horizons + [self.h_auto]), side="right")
            - 1
        )
        K = int(max(2, np.max(imu.grid.slots[np.minimum(reach, imu.times.size - 1)] - slots)))
        ref_slots = reference_slots(imu.grid, imu.times, t_ref)
        still_slots = imu.grid.slots[imu.still]
        Gs, Xs = [], []
        for i, ch in enumerate(imu.channels):
            if not self.axis_observable(ch.axis) or ch.axis not in models:
                # no heading reference and no still segment: z is not corrected (as correct)
                Gs.append(np.zeros((K, 1)))
                Xs.append(np.zeros((origins.size, 1)))
                continue
            m, index, _ = attitude_axis_model(
                imu.grid, ch, models[ch.axis], imu.still, float(r_att[i])
            )
            drift = index.models[0]  # the drift model at the log step
            if isinstance(drift, HoldSchedule):
                raise _Skip(
                    f"{method}: the model step ({drift.model.dt:g} s) is held at the log "
                    f"step; validate needs a model at the log step or a continuous form"
                )
            # no heading: the yaw rows measure nothing, only the still rows the z drift
            z_ref = z[:, i] if (ch.axis != "z" or self.heading) else None
            x = _causal_states(m, ref_slots, z_ref, still_slots, ch.values[imu.still], slots)
            Gs.append(_call(_impulse, drift.F, drift.H, K))
            Xs.append(x[:, 1:])
        width = max(g.shape[1] for g in Gs)
        G = np.zeros((3, K, width))
        X = np.zeros((3, origins.size, width))
        for a in range(3):
            G[a, :, : Gs[a].shape[1]] = Gs[a]
            X[a, :, : Xs[a].shape[1]] = Xs[a]
        return G, X


@njit(cache=True)
def _impulse(F, H, K):
    """Rows ``H F^k``, k = 1..K: the k-step forecast of the drift is ``row_k @ x``."""
    n = H.size
    g = np.empty((K, n))
    r = H.copy()
    for k in range(K):
        for j in range(n):
            s = 0.0
            for i in range(n):
                s += r[i] * F[i, j]
            g[k, j] = s
        r = g[k].copy()
    return g


def _causal_states(m, ref_slots, z_ref, still_slots, still_values, origin_slots):
    """Filtered states of the attitude-mode model ``m`` (a time-invariant
    :class:`~driftkf.kalman.LinearModel`) at ``origin_slots``: one causal pass of the event
    filter (:func:`driftkf.kalman._events.event_forward`, the same filter as
    :func:`driftkf.kalman.batch_filter` on every grid step) over the measured steps and the
    origins."""
    mark = np.zeros(
        int(max(still_slots.max(initial=0), origin_slots.max(initial=0), ref_slots.max(initial=0)))
        + 1,
        bool,
    )
    mark[still_slots] = True
    mark[origin_slots] = True
    if z_ref is not None:
        mark[ref_slots] = True
    F1, Q1 = np.ascontiguousarray(m.F[0]), np.ascontiguousarray(m.Q[0])
    n = F1.shape[0]
    events, _, kidx, Fk, Qk = event_plan(F1, Q1, np.flatnonzero(mark))
    Z = np.full((events.size, 2), np.nan)
    if z_ref is not None:
        Z[np.searchsorted(events, ref_slots), 0] = z_ref
    Z[np.searchsorted(events, still_slots), 1] = still_values
    uniq = np.unique(origin_slots)
    rec = np.full(events.size, -1, dtype=np.int64)
    rec[np.searchsorted(events, uniq)] = np.arange(uniq.size)
    states = np.zeros((uniq.size, n))
    rowptr, cols, vals = sparse_csr(Fk)
    no_readout = np.empty(0)
    _kernels.before_kernel_call(event_forward)
    status = event_forward(
        rowptr,
        cols,
        vals,
        Qk,
        kidx,
        Z,
        kernel_array(m.H),
        kernel_array(np.diag(m.R)),
        kernel_array(m.x0),
        kernel_array(m.P0),
        rec,
        states,
        np.empty((0, n, n)),
        np.empty((0, 2, n)),  # no covariances kept: no smoother gains either
        np.empty((0, 2, 2)),
        events,
        np.empty((0, n)),  # no readout: no gap tables
        no_readout,
        no_readout,
        no_readout,
    )
    if status >= 0:
        raise ModelError(f"the innovation variance is not positive at grid step {events[status]}")
    # back to the caller's order of origins
    pos = np.searchsorted(uniq, origin_slots)
    return states[pos]


def _to_deg(x):
    return np.degrees(x)


def _score(proto, imu, G, X, origins, horizons):
    """Per-origin errors (n_o, n_h) of one method on one IMU: attitude, tilt, heading,
    still mean."""
    starts, start_slot, ends, q0, q1 = proto.windows(imu, origins, horizons)
    q_end, still_n, still_sum = _call(
        _walk,
        imu.times,
        imu.gyro,
        imu.grid.slots,
        imu.still,
        starts,
        start_slot,
        ends,
        q0,
        _forecast_arrays(G, X),
    )
    n_o, n_h = ends.shape
    qe = q_end.reshape(-1, 4)
    qr = q1.reshape(-1, 4)
    att = _to_deg(rotation_angle(qe, qr)).reshape(n_o, n_h)
    tilt = _to_deg(tilt_angle(qe, qr)).reshape(n_o, n_h)
    head = _to_deg(heading_difference(qe, qr)).reshape(n_o, n_h)
    if not proto.heading:
        att = np.full_like(att, np.nan)
        head = np.full_like(head, np.nan)
    need = MIN_STILL_S / imu.grid.dt
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.linalg.norm(still_sum / still_n[:, :, None], axis=2)
    still = np.where(still_n >= need, mean, np.nan)
    return {"attitude_deg": att, "tilt_deg": tilt, "heading_deg": head, "still_mean": still}


def _pair_errors(proto, a, b, fa, fb, origins, horizons):
    """Per-origin inter-IMU RMS (n_o, n_h) of the low-passed difference of corrected IMUs."""
    t = a.times
    lo, hi = max(t[0], b.times[0]), min(t[-1], b.times[-1])
    fs = 1.0 / a.grid.dt
    if not fs / 2 > INTER_IMU_CUTOFF_HZ:
        return None
    sel = (t >= lo) & (t <= hi)
    sos = scipy.signal.butter(4, INTER_IMU_CUTOFF_HZ, btype="low", fs=fs, output="sos")
    if sel.sum() <= 3 * (2 * len(sos) + 1):
        return None
    # a.gyro - b.gyro at a's times, one interpolated axis at a time (no (n, 3) stack of them)
    diff = a.gyro[sel]
    for k in range(3):
        diff[:, k] -= np.interp(t[sel], b.times, b.gyro[:, k])
    low = scipy.signal.sosfiltfilt(sos, diff, axis=0)
    del diff
    d_lp = np.full_like(a.gyro, np.nan)
    d_lp[sel] = low
    del low
    b_index = np.clip(_nearest(b.times, t), 0, b.times.size - 1)
    sa, ssa, ends, _, _ = proto.windows(a, origins, horizons)
    _, ssb, _, _, _ = proto.windows(b, origins, horizons)
    ss, cnt = _call(
        _pair,
        d_lp,
        a.grid.slots,
        ssa,
        _forecast_arrays(*fa),
        b_index,
        b.grid.slots,
        ssb,
        _forecast_arrays(*fb),
        sa,
        ends,
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.sqrt(ss / (3.0 * cnt))
    return np.where(cnt > 0, out, np.nan)


def _subset(fc, idx):
    G, X = fc
    return G, np.ascontiguousarray(X[:, idx, :])


def validate_log(
    log,
    *,
    horizons=DEFAULT_HORIZONS,
    n_origins=DEFAULT_ORIGINS,
    methods=None,
    models=None,
    reference="auto",
    first_origin=None,
    thermal="auto",
):
    """Run the validation protocol (module docstring) on one log.

    Parameters
    ----------
    log : str, path-like or LogInput
    horizons : sequence of float
        Forecast horizons (s).
    n_origins : int
        Number of origins (at most; fewer where the log does not allow them).
    methods : sequence of str, optional
        From :data:`VALIDATION_METHODS` (and ``model`` with ``models``); default all
        (``model`` added when ``models`` is given).
    models : ModelSet, str or path-like, optional
        Drift models for the ``model`` method (``--model``).
    reference : {"auto", "ATT", "AHR2", "ATTITUDE"}
    first_origin : float, optional
        Time (s) of the first origin instead of the default rule.
    thermal : {"auto", "on"}
        The thermal term of ``thermal+<m>``: kept per axis where its held-out evidence on
        the fit data keeps it (``auto``, default), or forced (``on``: at least order 1).

    Returns
    -------
    ValidationResult
        Methods and horizons the log does not allow are rows with ``value`` None and a
        ``reason``; the call itself only raises on bad arguments or an unreadable log.
    """
    horizons = [float(h) for h in horizons]
    if not horizons or any(not (math.isfinite(h) and h > 0) for h in horizons):
        raise InputError(f"horizons must be positive seconds, got {horizons!r}")
    horizons = sorted(set(horizons))
    if thermal not in ("auto", "on"):
        raise InputError(f"thermal must be 'auto' or 'on', got {thermal!r}")
    if isinstance(n_origins, bool) or int(n_origins) != n_origins or n_origins < 2:
        raise InputError(f"the number of origins must be an integer >= 2, got {n_origins!r}")
    if models is not None and not isinstance(models, ModelSet):
        models = load_models(models)
    if methods is None:
        methods = list(VALIDATION_METHODS) + (["model"] if models is not None else [])
    methods = list(dict.fromkeys(methods))
    known = set(VALIDATION_METHODS) | ({"model"} if models is not None else set())
    known |= {THERMAL_PREFIX + b for b in THERMAL_BASES if b != "model" or models is not None}
    unknown = [m for m in methods if m not in known]
    if unknown:
        extra = " (model needs --model)" if "model" in unknown else ""
        raise InputError(
            f"unknown validation method {', '.join(unknown)}{extra}; use {', '.join(sorted(known))}"
        )
    if not isinstance(log, LogInput):
        log = load_log_input(os.fspath(log))
    multi = len(log.imus) > 1
    result = ValidationResult(log.path, np.zeros(0), horizons, multi_imu=multi)
    try:
        ref = _reference_name(log, reference)
        rate = min(c.rate_hz for imu in log.imus for c in imu.gyro)
        if not rate >= ATTITUDE_MIN_GYRO_HZ * (1 - 1e-3):
            raise _Skip(
                f"the gyro is logged at {rate:.3g} Hz: below "
                f"{ATTITUDE_MIN_GYRO_HZ:g} Hz its samples are snapshots and "
                f"integrating them is meaningless"
            )
        proto = _Protocol(log, ref, horizons, int(n_origins), models, first_origin)
        proto.thermal_setting = thermal
        if proto.origins.size < 2:
            span = proto.t_ref[-1] - proto.t_start
            raise _Skip(
                f"log too short: validation needs at least {MIN_FIT_S:g} s of data "
                f"before the first origin and the reference through o + h for two "
                f"origins (the log has {span:.0f} s with a reference; shortest horizon "
                f"{min(horizons):g} s)"
            )
    except _Skip as exc:
        _all_null(result, log, methods, horizons, str(exc))
        return result
    result.origins_s = proto.origins
    _run(proto, result, methods)
    result.offsets = proto.offsets
    return result


def _metric_list(multi):
    return [m for m in VALIDATION_METRICS if multi or m != "inter_imu_rms"]


def _all_null(result, log, methods, horizons, reason):
    multi = len(log.imus) > 1
    imus = [i.name for i in log.imus]
    for method in methods:
        for h in horizons:
            for metric in _metric_list(multi):
                targets = (
                    ([f"{imus[0]}-{imus[1]}"] if metric == "inter_imu_rms" else imus)
                    if multi
                    else [None]
                )
                for imu in targets:
                    _add_row(result, method, h, metric, imu, None, reason)


def _add_row(result, method, h, metric, imu, errors, reason=None, chosen=None):
    row = {"method": method, "horizon_s": float(h), "metric": metric}
    if result.multi_imu:
        row["imu"] = imu
    if errors is None:
        row.update(value=None, ci_low=None, ci_high=None, n=0, reason=reason)
    else:
        value, lo, hi, n = block_bootstrap_rms(errors, result.origins_s, h)
        row.update(value=value, ci_low=lo, ci_high=hi, n=n)
        if value is None:
            row["reason"] = reason or _why_empty(metric)
        result.errors[(method, float(h), metric, imu)] = np.asarray(errors, dtype=np.float64)
    if chosen is not None:
        row["chosen"] = chosen
    result.rows.append(row)


def _why_empty(metric):
    return {
        "still_mean": "no still segment inside (o, o + h] at any origin",
        "heading_deg": "the reference's yaw is constant or zero: no heading reference",
        "attitude_deg": "the reference's yaw is constant or zero: no heading reference",
    }.get(metric, "no origin could be scored")


def _variant(proto, imu, method):
    """``(protocol, imu, base method)`` that score ``method``: ``thermal+<m>`` is ``m`` on the
    thermal protocol's copy of ``imu`` (gyro - c(T)); any other method is itself."""
    if not method.startswith(THERMAL_PREFIX):
        return proto, imu, method
    p, _ = proto.thermal()
    k = [i.name for i in proto.imus].index(imu.name)
    return p, p.imus[k], method[len(THERMAL_PREFIX) :]


def _thermal_how(proto, imu):
    """Where the thermal term of ``imu`` came from, per axis (for ``fits``)."""
    _, terms = proto.thermal()
    parts = []
    for ch in imu.channels:
        th = terms.channels.get(ch.name, {})
        if th.get("used"):
            lo, hi = th["t_min_degC"], th["t_max_degC"]
            parts.append(f"{ch.axis} order {th['order']} ({lo:.1f}..{hi:.1f} degC)")
        else:
            parts.append(f"{ch.axis} none ({th.get('reason', 'no curve')})")
    return f"thermal curve fitted before the first origin: {'; '.join(parts)}; then "


def _forecaster(proto, imu, method, origins, n_outer, fit_from=None):
    """(G, X) of ``method`` for ``imu`` at ``origins``, and where its parameters came from.

    ``origins[n_outer:]`` are the inner origins of ``auto``'s choice, inside the fit data:
    there the offset is the one from the data before each of them, so that the constant is
    not fitted on the windows it is scored on (the models' parameters are, which is said).

    ``fit_from``: ``(protocol, imu)`` the drift model is fitted on instead (``thermal+<m>``
    fits ``m`` on the logged gyro, as ``correct --temperature`` does: the stochastic part
    must also cover the curve's error where the temperature leaves the fitted range).
    """
    if method == "raw":
        return proto.constant(np.zeros((origins.size, 3))), "the logged gyro"
    if method == "offset":
        c, how = proto.offset(imu)
        values = np.tile(c, (origins.size, 1))
        for j in range(n_outer, origins.size):
            try:
                values[j] = proto.offset(imu, origins[j])[0]
            except _Skip:
                values[j] = np.nan
        alive = np.isfinite(values[:, 0])
        return proto.constant(np.nan_to_num(values)), how, alive
    if method == "ekf":
        vals, how = proto.ekf(imu, origins)
        return proto.constant(np.nan_to_num(vals)), how, np.isfinite(vals[:, 0])
    models, how = (fit_from[0] if fit_from else proto).fit_models(
        fit_from[1] if fit_from else imu, method
    )
    try:
        return proto.filtered(imu, method, models, origins), how
    except ModelError as exc:
        raise _Skip(f"{method}: the causal filter failed: {exc}") from None


def _run(proto, result, methods):
    horizons = proto.horizons
    n_out = proto.origins.size
    all_origins = np.concatenate([proto.origins, proto.inner])
    outer = np.arange(n_out)
    inner = np.arange(n_out, all_origins.size)
    candidates = [m for m in methods if m != "auto"]
    if "auto" in methods:
        candidates = list(
            dict.fromkeys(
                candidates
                + [m for m in VALIDATION_METHODS if m != "auto"]
                + (["model"] if proto.models is not None else [])
            )
        )
    feasible_h = [h for h, ok in zip(horizons, proto.feasible, strict=True) if ok]
    short = [h for h, ok in zip(horizons, proto.feasible, strict=True) if not ok]
    fc, errs, skip = {}, {}, {}
    for imu in proto.imus:
        result.fits[imu.name] = {}
        for method in candidates:
            try:
                p, v_imu, base = _variant(proto, imu, method)
                fit_from = None if p is proto else (proto, imu)
                out = _forecaster(p, v_imu, base, all_origins, n_out, fit_from)
            except _Skip as exc:
                skip[(imu.name, method)] = str(exc)
                continue
            alive = out[2] if len(out) > 2 else np.ones(all_origins.size, bool)
            fc[(imu.name, method)] = (out[0], alive)
            how = out[1] if p is proto else _thermal_how(proto, imu) + out[1]
            result.fits[imu.name][method] = how
            e = _score(p, v_imu, *_subset(out[0], outer), proto.origins, feasible_h)
            for k in e:
                e[k][~alive[outer]] = np.nan
            errs[(imu.name, method)] = e
        if "auto" in methods:
            result.chosen[imu.name] = _auto_choice(
                proto, imu, candidates, fc, inner, all_origins, skip
            )
    pair = (proto.imus[0], proto.imus[1]) if len(proto.imus) > 1 else None
    pair_name = f"{pair[0].name}-{pair[1].name}" if pair else None
    for method in methods:
        for imu in proto.imus:
            src = result.chosen[imu.name]["chosen"] if method == "auto" else method
            reason = skip.get((imu.name, src)) if src else result.chosen[imu.name]["reason"]
            e = errs.get((imu.name, src)) if src else None
            chosen = src if method == "auto" else None
            for hi, h in enumerate(feasible_h):
                for metric in ("attitude_deg", "tilt_deg", "heading_deg", "still_mean"):
                    _add_row(
                        result,
                        method,
                        h,
                        metric,
                        imu.name if result.multi_imu else None,
                        None if e is None else e[metric][:, hi],
                        reason,
                        chosen,
                    )
        if pair is not None:
            srcs = [result.chosen[i.name]["chosen"] if method == "auto" else method for i in pair]
            fa, fb = (fc.get((pair[0].name, srcs[0])), fc.get((pair[1].name, srcs[1])))
            reason = (
                "; ".join(
                    dict.fromkeys(
                        skip[(i.name, s)]
                        for i, s in zip(pair, srcs, strict=True)
                        if (i.name, s) in skip
                    )
                )
                or "no auto choice"
            )
            pe = None
            if fa is not None and fb is not None:
                pe = _pair_errors(
                    proto,
                    _variant(proto, pair[0], srcs[0])[1],
                    _variant(proto, pair[1], srcs[1])[1],
                    _subset(fa[0], outer),
                    _subset(fb[0], outer),
                    proto.origins,
                    feasible_h,
                )
                if pe is not None:
                    pe[~(fa[1][outer] & fb[1][outer])] = np.nan
                else:
                    reason = "gyro too slow for a 0.1 Hz low-pass over the IMUs' overlap"
            for hi, h in enumerate(feasible_h):
                _add_row(
                    result,
                    method,
                    h,
                    "inter_imu_rms",
                    pair_name,
                    None if pe is None else pe[:, hi],
                    reason,
                    "+".join(dict.fromkeys(srcs)) if method == "auto" else None,
                )
        for h in short:
            why = (
                f"log too short for a {h:g} s horizon: the reference and the gyro must "
                f"cover (o, o + h] at two origins or more after {MIN_FIT_S:g} s of fit data"
            )
            for metric in _metric_list(result.multi_imu):
                targets = (
                    ([pair_name] if metric == "inter_imu_rms" else [i.name for i in proto.imus])
                    if result.multi_imu
                    else [None]
                )
                for imu in targets:
                    _add_row(result, method, h, metric, imu, None, why)
    result.rows.sort(
        key=lambda r: (
            r["horizon_s"],
            VALIDATION_METRICS.index(r["metric"]),
            r.get("imu") or "",
            _method_order(r["method"]),
        )
    )
    if not proto.heading:
        result.notes.append(
            f"{proto.ref}.yaw is constant or zero: no heading reference, so "
            f"only the tilt is scored and z is corrected on still segments only"
        )


def _method_order(m):
    order = list(VALIDATION_METHODS) + ["model"]
    order += [THERMAL_PREFIX + b for b in THERMAL_BASES]
    return order.index(m) if m in order else len(order)


def _auto_choice(proto, imu, candidates, fc, inner, all_origins, skip):
    """The choice of ``auto``: the inner validation's best drift model, unless its best
    baseline is better beyond the paired 95% interval (then that baseline).

    The baselines are special cases of a drift filter (no drift, a constant, the EKF's own
    estimate held); the richer causal model is kept unless the data before the first origin
    say it loses. On a handful of inner origins a plain "smallest RMS" rule follows noise.
    """
    metric = "attitude_deg" if proto.heading else "tilt_deg"
    if inner.size < 3:
        # nothing to choose on: the autopilot's own estimate, else one offset, else nothing
        fallback = next((m for m in ("ekf", "offset", "raw") if (imu.name, m) in fc), None)
        return {
            "chosen": fallback,
            "reason": f"too few inner origins before the first origin "
            f"({inner.size}) to choose: {fallback} by default",
            "candidates": {},
        }
    figures, errors = {}, {}
    for method in candidates:
        if (imu.name, method) not in fc:
            continue
        f, alive = fc[(imu.name, method)]
        p, v_imu, _ = _variant(proto, imu, method)
        e = _score(p, v_imu, *_subset(f, inner), all_origins[inner], [proto.h_auto])[metric]
        e = e[:, 0]
        e[~alive[inner]] = np.nan
        if np.isfinite(e).sum() >= 3:
            figures[method] = float(np.sqrt(np.nanmean(e * e)))
            errors[method] = e
    if not figures:
        return {
            "chosen": None,
            "reason": "no candidate could be scored before the first origin",
            "candidates": {},
        }
    models = [m for m in figures if m not in BASELINES]
    bases = [m for m in figures if m in BASELINES]
    ranked = ", ".join(f"{m} {v:.3g}" for m, v in sorted(figures.items(), key=lambda kv: kv[1]))
    head = f"{metric} at {proto.h_auto:.3g} s over {inner.size} origins before the first origin"
    best_model = min(models, key=figures.get) if models else None
    best_base = min(bases, key=figures.get) if bases else None
    paired = None
    if best_model is None:
        chosen, why = best_base, f"no drift model could be scored; best baseline by {head}"
    elif best_base is None:
        chosen, why = best_model, f"smallest {head}"
    else:
        paired = paired_difference(
            errors[best_base], errors[best_model], all_origins[inner], proto.h_auto
        )
        if paired["ci_high"] is not None and paired["ci_high"] < 0:
            chosen = best_base
            why = (
                f"the best baseline {best_base} beats the best model {best_model} beyond the "
                f"paired 95% interval ({paired['ci_low']:+.3g} to {paired['ci_high']:+.3g} "
                f"deg) in {head}"
            )
        else:
            chosen = best_model
            why = (
                f"the best model {best_model} is not beaten beyond the paired 95% interval "
                f"by the best baseline {best_base} in {head}"
            )
    return {
        "chosen": chosen,
        "candidates": figures,
        "metric": metric,
        "horizon_s": proto.h_auto,
        "n_origins": int(inner.size),
        "paired": paired,
        "reason": f"{why}: {ranked}",
    }


# ------------------------------------------------------------ the headline of correct

#: Horizons (s) of the validation ``driftkf correct`` runs (summary.json ``metrics``).
CORRECT_HORIZONS = (10.0, 30.0)
#: Fewer common origins than this: a paired interval is reported but no claim is made.
MIN_CLAIM_ORIGINS = 10


def _verdict(p):
    if p["difference"] is None:
        return "not comparable"
    if p["n"] < MIN_CLAIM_ORIGINS:
        return f"no claim: {p['n']} origins (< {MIN_CLAIM_ORIGINS})"
    if p["ci_high"] < 0:
        return "better"
    if p["ci_low"] > 0:
        return "worse"
    return "no significant difference"


def compare_with_baselines(vres, method, *, baselines=BASELINES):
    """Paired comparisons of ``method`` with each baseline and with the best one.

    Per IMU and horizon, on the dead-reckoning metric (``attitude_deg``, or ``tilt_deg``
    without a heading reference): RMS(method) - RMS(baseline) with its paired 95% interval;
    ``verdict`` is ``better``/``worse`` only when the interval excludes zero over at least
    :data:`MIN_CLAIM_ORIGINS` origins.
    """
    out = []
    imus = list(dict.fromkeys(r.get("imu") for r in vres.rows if r["metric"] != "inter_imu_rms"))
    for imu in imus:
        for h in vres.horizons_s:
            metric = next(
                (
                    m
                    for m in ("attitude_deg", "tilt_deg")
                    if _value(vres, method, h, m, imu) is not None
                ),
                None,
            )
            if metric is None:
                continue
            scored = {b: _value(vres, b, h, metric, imu) for b in baselines}
            scored = {b: v for b, v in scored.items() if v is not None}
            best = min(scored, key=scored.get) if scored else None
            for b in scored:
                p = vres.paired(method, b, h, metric, imu)
                out.append(
                    {
                        "imu": imu,
                        "horizon_s": h,
                        "metric": metric,
                        "method": method,
                        "baseline": b,
                        "best_baseline": b == best,
                        **p,
                        "verdict": _verdict(p),
                    }
                )
    return out


def _value(vres, method, h, metric, imu):
    try:
        return vres.row(method, h, metric, imu)["value"]
    except KeyError:
        return None


def drift_sentence(channels, comparisons, method, vres):
    """One plain sentence per IMU: how much the gyro drifts, and whether the correction helps."""
    by_imu = {}
    for c in channels:
        if c.observable:
            by_imu.setdefault(c.imu, []).append(np.asarray(c.drift, dtype=np.float64))
    parts = []
    for imu, drifts in by_imu.items():
        n = min(d.size for d in drifts)
        mag = float(np.sqrt(np.mean(np.sum([d[:n] ** 2 for d in drifts], axis=0))))
        deg_s = math.degrees(mag)
        text = (
            f"{imu}: the gyro drifts by about {deg_s:.3g} deg/s ({deg_s * 3600:.3g} deg/h, "
            f"RMS of the drift estimate)"
        )
        key = imu if vres is not None and vres.multi_imu else None
        rows = [c for c in comparisons if c["imu"] == key and c["best_baseline"]]
        if rows:
            c = max(rows, key=lambda r: r["horizon_s"])
            own = _value(vres, method, c["horizon_s"], c["metric"], key)
            base = _value(vres, c["baseline"], c["horizon_s"], c["metric"], key)
            raw = _value(vres, "raw", c["horizon_s"], c["metric"], key)
            helps = {
                "better": "the correction helps",
                "worse": "the correction does NOT help",
                "no significant difference": "the correction makes no significant difference",
            }.get(c["verdict"], f"no claim ({c['verdict']})")
            text += (
                f"; after {c['horizon_s']:g} s without aiding, {method} dead-reckons to "
                f"{own:.3g} deg ({c['metric'][:-4]}) against {raw:.3g} deg raw and "
                f"{base:.3g} deg for the best baseline ({c['baseline']}): {helps}"
            )
            if c["difference"] is not None:
                text += (
                    f" (paired 95% interval of the difference {c['ci_low']:+.3g} to "
                    f"{c['ci_high']:+.3g} deg over {c['n']} origins)"
                )
        else:
            text += "; not validated out of sample"
        parts.append(text + ".")
    return " ".join(parts)


def headline_validation(
    log, method, *, models=None, horizons=CORRECT_HORIZONS, n_origins=DEFAULT_ORIGINS
):
    """The validation ``driftkf correct`` reports: ``method`` against raw, offset and ekf.

    Returns
    -------
    vres : ValidationResult or None
    reason : str or None
        Why there is no validation (every row null), else None.
    """
    methods = [method] + [b for b in BASELINES if b != method]
    vres = validate_log(
        log,
        horizons=horizons,
        n_origins=n_origins,
        methods=methods,
        models=models if method == "model" else None,
    )
    if all(r["value"] is None for r in vres.rows):
        reasons = list(dict.fromkeys(r["reason"] for r in vres.rows if r.get("reason")))
        return vres, "; ".join(reasons[:2]) or "no origin could be scored"
    return vres, None


def validation_summary(vres, method, comparisons):
    """JSON-ready ``summary.json`` ``metrics.validation``."""
    return {
        "method": method,
        "horizons_s": list(vres.horizons_s),
        "origins_s": [float(o) for o in vres.origins_s],
        "fitted_on": "data before the first origin only (models refitted there; "
        "the correction itself uses the models in 'models')",
        "fits": vres.fits,
        "auto": vres.chosen or None,
        "results": [dict(r) for r in vres.rows],
        "comparisons": comparisons,
        "notes": list(vres.notes),
    }


def heldout_comparison(log, method, setting="auto", models=None):
    """Paired out-of-sample comparison of ``thermal+<method>`` with ``method``.

    Returns
    -------
    dict
        ``method``, ``against``, ``fits`` (per IMU: where the curve and the model came from)
        and ``comparisons`` (per IMU and horizon: RMS difference with its paired 95%
        interval and a verdict, :func:`~driftkf.correction._validation.compare_with_baselines`),
        or ``reason`` when the log allows no such validation.
    """
    if method not in THERMAL_BASES:
        return {"reason": f"the validation has no thermal variant of {method}"}
    name = THERMAL_PREFIX + method
    vres = validate_log(
        log,
        horizons=CORRECT_HORIZONS,
        methods=[method, name],
        models=models if method == "model" else None,
        thermal=setting,
    )
    if all(r["value"] is None for r in vres.rows if r["method"] == name):
        why = next((r["reason"] for r in vres.rows if r.get("reason")), "no origin scored")
        return {"method": name, "against": method, "reason": why}
    return {
        "method": name,
        "against": method,
        "fitted_on": "data before the first origin only",
        "fits": {imu: f.get(name) for imu, f in vres.fits.items()},
        "comparisons": compare_with_baselines(vres, name, baselines=(method,)),
    }
