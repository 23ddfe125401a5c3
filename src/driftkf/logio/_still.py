"""Still (stationary) segments: where a drift model may be fitted on a log.

A sliding window of ``window`` seconds (at least ``min_window_samples`` samples) is *quiet* when,
on every gyro axis, the standard deviation is at most ``gyro_std`` and the absolute mean at most
``gyro_mean`` (a constant turn has a small spread but a large mean), and, where accelerometers
are logged, every accelerometer axis's standard deviation is at most ``accel_std``. A sample is
still when a quiet window covers it; runs of still samples last at least ``min_duration``
seconds to count. Windows never span a gap, a duplicated or a backward timestamp; corrupt
timestamps (out of order with the rest of the stream: a zeroed stamp) are first repaired as
:func:`driftkf.logio._timestamps.repair_timestamps` says, and a non-finite (NaN/inf) sample is
missing: the window statistics bridge it from its neighbours, and it neither makes a window
loud nor cuts a still run. Where the log says when the vehicle was armed, armed time is
removed (disarmed periods are the candidates).

The defaults come from the shared real logs: still IMUs show gyro spreads of 0.3-1.5 mrad/s
(25-50 Hz DataFlash) and accelerometer spreads of 0.006-0.03 m/s^2, an armed copter idling on
the ground 3 mrad/s and 0.05 m/s^2, a moving vehicle 0.02-0.8 rad/s and 0.1-4 m/s^2. A 4 s window
holds 100 samples at 25 Hz; at the 1-2 Hz of telemetry logs the 5-sample minimum makes it 2.5-5 s.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from .._errors import InputError
from ._channels import GAP_FACTOR, ImuChannels
from ._timestamps import median_step, repair_timestamps

if TYPE_CHECKING:
    from ._channels import Channel
    from ._reader import LogData


__all__ = ["detect_still_segments", "STILL_DEFAULTS"]

#: Default thresholds (SI units: s, rad/s, m/s^2).
STILL_DEFAULTS = {
    "window": 4.0,
    "gyro_std": 0.005,
    "gyro_mean": 0.2,
    "accel_std": 0.05,
    "min_duration": 5.0,
    "min_window_samples": 5,
}


def _pieces(t, max_gap=0.0):
    """Index ranges [lo, hi) of t without duplicates, backward steps or gaps (longer than
    both GAP_FACTOR nominal periods and ``max_gap`` seconds)."""
    if t.size < 2:
        return [(0, t.size)] if t.size else []
    dt = np.diff(t)
    period = median_step(t)
    period = np.inf if np.isnan(period) else period  # no step known: no gap either
    breaks = np.flatnonzero((dt <= 0) | (dt > max(GAP_FACTOR * period, max_gap))) + 1
    edges = np.concatenate([[0], breaks, [t.size]])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def _bridge(x):
    """Rows of x with non-finite entries replaced by linear interpolation (by index) between
    the row's finite ones (0 for a row with none): a missing sample, not a loud one."""
    ok = np.isfinite(x)
    if ok.all():
        return x
    x = np.array(x, dtype=np.float64)
    idx = np.arange(x.shape[1])
    for r in range(x.shape[0]):
        good = ok[r]
        x[r, ~good] = np.interp(idx[~good], idx[good], x[r, good]) if good.any() else 0.0
    return x


def _window_stats(x, n):
    """Mean and std of every length-n window of each row of x (shape (k, m)), via cumsums."""
    x = x - x.mean(axis=1, keepdims=True)  # centred: keeps the variance formula accurate
    c1 = np.concatenate([np.zeros((x.shape[0], 1)), np.cumsum(x, axis=1)], axis=1)
    c2 = np.concatenate([np.zeros((x.shape[0], 1)), np.cumsum(x * x, axis=1)], axis=1)
    s1 = c1[:, n:] - c1[:, :-n]
    s2 = c2[:, n:] - c2[:, :-n]
    mean = s1 / n
    var = np.maximum(s2 / n - mean * mean, 0.0)
    return mean, np.sqrt(var)


def _quiet_samples(t, rows, window, min_samples, std_max, mean_max=None):
    """Boolean per sample: covered by a quiet window of this sensor."""
    still = np.zeros(t.size, bool)
    for lo, hi in _pieces(t, window):
        seg_t = t[lo:hi]
        if hi - lo < 2:
            continue
        rate = (hi - lo - 1) / (seg_t[-1] - seg_t[0]) if seg_t[-1] > seg_t[0] else 0.0
        n = max(min_samples, int(round(window * rate)))
        if hi - lo < n:
            continue
        x = rows[:, lo:hi]
        mean, std = _window_stats(x, n)
        quiet = np.all(std <= std_max, axis=0)
        if mean_max is not None:
            true_mean = mean + x.mean(axis=1, keepdims=True)
            quiet &= np.all(np.abs(true_mean) <= mean_max, axis=0)
        mark = np.zeros(hi - lo + 1, np.int64)
        starts = np.flatnonzero(quiet)
        np.add.at(mark, starts, 1)
        np.add.at(mark, starts + n, -1)
        still[lo:hi] = np.cumsum(mark[:-1]) > 0
    return still


def _runs(t, flag, min_duration):
    if not np.any(flag):
        return []
    f = np.concatenate([[False], flag, [False]]).astype(np.int8)
    d = np.diff(f)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return [
        (float(t[a]), float(t[b]))
        for a, b in zip(starts, ends, strict=True)
        if t[b] - t[a] >= min_duration
    ]


def _subtract(segments, armed, min_duration):
    """segments minus the armed intervals (both lists of (t0, t1))."""
    out = []
    for a, b in segments:
        pieces = [(a, b)]
        for u, v in armed or []:
            nxt = []
            for p, q in pieces:
                if v <= p or u >= q:
                    nxt.append((p, q))
                    continue
                if u > p:
                    nxt.append((p, u))
                if v < q:
                    nxt.append((v, q))
            pieces = nxt
        out += [(p, q) for p, q in pieces if q - p >= min_duration]
    return out


def _pick_imu(log):
    for imu in log.imus:
        if not imu.dead:
            return imu
    raise InputError(f"{log.path}: every gyro channel is dead; no still segment can be found")


def detect_still_segments(
    source: LogData | ImuChannels | Sequence[Channel],
    *,
    accel: Sequence[Channel] | None = None,
    armed: Sequence[tuple[float, float]] | None = None,
    use_armed: bool = True,
    window: float = 4.0,
    gyro_std: float = 0.005,
    gyro_mean: float = 0.2,
    accel_std: float = 0.05,
    min_duration: float = 5.0,
    min_window_samples: int = 5,
) -> list[tuple[float, float]]:
    """Intervals during which the sensor was still.

    Parameters
    ----------
    source : LogData, ImuChannels or sequence of 3 gyro Channels
        A LogData uses its first IMU whose gyro is not dead, and its armed intervals.
    accel : sequence of 3 Channels, optional
        Accelerometer axes (m/s^2) when ``source`` is a list of gyro channels.
    armed : list of (float, float), optional
        Armed intervals to exclude (default: the LogData's, when ``source`` is one).
    use_armed : bool
        Exclude armed time (default True).
    window : float
        Sliding window length in seconds (default 4).
    gyro_std, gyro_mean : float
        Largest per-axis standard deviation and absolute mean in a quiet window, rad/s
        (defaults 0.005 and 0.2: the mean bound only rejects steady turns, since
        uncalibrated MEMS biases reach 0.1 rad/s).
    accel_std : float
        Largest per-axis accelerometer standard deviation, m/s^2 (default 0.05).
    min_duration : float
        Shortest segment kept, seconds (default 5).
    min_window_samples : int
        Fewest samples in a window, whatever its duration (default 5).

    Returns
    -------
    list of (float, float)
        (t0, t1) in the channels' seconds, in time order.

    Raises
    ------
    InputError
        Bad thresholds, gyro axes of different lengths, or (LogData) every gyro dead.
    """
    for name, v in (
        ("window", window),
        ("gyro_std", gyro_std),
        ("gyro_mean", gyro_mean),
        ("accel_std", accel_std),
        ("min_duration", min_duration),
    ):
        if not (np.isfinite(v) and v >= 0):
            raise InputError(f"detect_still_segments: {name} must be >= 0, got {v!r}")
    if int(min_window_samples) < 2:
        raise InputError("detect_still_segments: min_window_samples must be >= 2")
    if hasattr(source, "imus"):
        if armed is None:
            armed = source.armed  # type: ignore[union-attr]  # a LogData (it has imus)
        source = _pick_imu(source)
    if isinstance(source, ImuChannels):
        gyro, accel = source.gyro, (source.accel if accel is None else accel)
    else:
        gyro = list(source)
    if len(gyro) != 3 or len({len(c) for c in gyro}) != 1:
        raise InputError("detect_still_segments: need three gyro axes of equal length")
    t_logged = gyro[0].times
    if t_logged.size < min_window_samples:
        return []
    t = repair_timestamps(t_logged)[0]
    g = np.vstack([c.values for c in gyro])
    still = _quiet_samples(t, _bridge(g), window, int(min_window_samples), gyro_std, gyro_mean)
    if accel:
        ta = accel[0].times
        a = _bridge(np.vstack([c.values for c in accel]))
        if ta.shape == t.shape and np.array_equal(ta, t_logged):
            astill = _quiet_samples(t, a, window, int(min_window_samples), accel_std)
        else:
            ta = repair_timestamps(ta)[0]
            aq = _quiet_samples(ta, a, window, int(min_window_samples), accel_std)
            idx = np.clip(np.searchsorted(ta, t, side="right") - 1, 0, max(ta.size - 1, 0))
            astill = aq[idx] if ta.size else np.zeros(t.size, bool)
        still &= astill
    segments = []
    for lo, hi in _pieces(t, window):
        segments += [s for s in _runs(t[lo:hi], still[lo:hi], min_duration)]
    if use_armed and armed:
        segments = _subtract(segments, armed, min_duration)
    return sorted(segments)
