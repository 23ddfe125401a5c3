"""Channels: one logged quantity (a gyro axis, an accelerometer axis, a temperature...) over time.

A :class:`Channel` keeps the samples exactly as logged (times on the log's own clock, values
converted to SI units: rad/s, m/s^2, degC, rad), plus what could be learnt about their timing:
nominal rate, gaps, duplicated and backward timestamps. Nothing is resampled or interpolated
unless :meth:`Channel.resampled` is called.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .._errors import InputError
from ..series import Series
from ._timestamps import median_step

if TYPE_CHECKING:
    from ..series import Series


__all__ = ["Channel", "ImuChannels", "resample", "timing_flags", "quantisation_step", "GAP_FACTOR"]

#: An interval longer than GAP_FACTOR times the nominal period is a gap.
GAP_FACTOR = 2.5


def timing_flags(times: npt.ArrayLike, *, gap_factor: float = GAP_FACTOR) -> dict[str, Any]:
    """Nominal rate and timing defects of a timestamp array (seconds).

    Returns
    -------
    dict
        ``rate_hz`` (1 / median positive interval, nan when undefined), ``gaps`` (list of
        (t_before, t_after) where the interval exceeds ``gap_factor`` nominal periods),
        ``duplicates`` (intervals equal to zero), ``backwards`` (negative intervals).
    """
    t = np.asarray(times, np.float64)
    if t.size < 2:
        return {"rate_hz": float("nan"), "gaps": [], "duplicates": 0, "backwards": 0}
    dt = np.diff(t)
    pos = dt[dt > 0]
    period = median_step(t)
    rate = 1.0 / period if pos.size else float("nan")
    gaps = []
    if pos.size:
        idx = np.flatnonzero(dt > gap_factor * period)
        gaps = list(zip(t[idx].tolist(), t[idx + 1].tolist(), strict=True))
    return {
        "rate_hz": rate,
        "gaps": gaps,
        "duplicates": int(np.count_nonzero(dt == 0)),
        "backwards": int(np.count_nonzero(dt < 0)),
    }


def quantisation_step(values, *, max_levels_fraction=0.5, rtol=1e-6, sample=4096):
    """The step values are quantised to, when evident; else None.

    Evident means: the distinct values are few (at most ``max_levels_fraction`` of the samples)
    and all are integer multiples of the smallest difference between distinct values. Judged
    on the first ``sample`` finite values (a sort of every sample of a long log costs more
    than it tells).
    """
    v = np.asarray(values, np.float64)[: 2 * sample]
    v = v[np.isfinite(v)][:sample]
    if v.size < 10:
        return None
    u = np.unique(v)
    if u.size < 2 or u.size > max_levels_fraction * v.size:
        return None
    q = float(np.min(np.diff(u)))
    if q <= 0:
        return None
    k = u / q
    if np.max(np.abs(k - np.rint(k))) > max(rtol * np.max(np.abs(k)), 1e-3):
        return None
    return q


@dataclass
class Channel:
    """One logged quantity.

    Attributes
    ----------
    name : str
        ``MESSAGE[instance].Field`` (``IMU[0].GyrX``), ``MESSAGE.Field`` for messages without
        instance (``IMU2.GyrX``, ``RAW_IMU.xgyro``).
    times : ndarray, shape (n,)
        Seconds on the log's clock minus the log's time origin (``LogData.time_origin``), as
        logged: never sorted, deduplicated or resampled.
    values : ndarray, shape (n,)
        float64 in ``units``.
    units : str
        'rad/s' (gyro, bias), 'm/s^2' (accel), 'degC', 'rad' (attitude).
    kind : str
        'gyro', 'accel', 'temperature', 'attitude', 'gyro_bias'.
    axis : str or None
        'x', 'y', 'z' (or 'roll', 'pitch', 'yaw' for attitude).
    rate_hz : float
        Nominal rate: 1 / median positive interval (nan with fewer than two samples).
    quantisation : float or None
        The value step in ``units`` when evident (int16 mrad/s telemetry: 0.001 rad/s).
    source : tuple
        (message name, field) the values come from.
    rows : ndarray of int, shape (n,)
        Row of each sample in ``LogData.messages(source[0])`` (DataFlash), so a corrected
        copy of the values can be written back with :func:`driftkf.rewrite_dataflash`;
        for tlogs the index among that message type's packets.
    scale : float
        values = logged value * scale (e.g. 0.001 for mrad/s telemetry).
    dead : bool
        All samples zero or all equal (a missing or disabled sensor).
    gaps : list of (float, float)
        (t_before, t_after) for intervals longer than 2.5 nominal periods.
    duplicates, backwards : int
        Number of zero and negative time steps.
    """

    name: str
    times: np.ndarray
    values: np.ndarray
    units: str
    kind: str
    axis: str | None = None
    source: tuple = ("", "")
    rows: np.ndarray | None = None
    scale: float = 1.0
    quantisation: float | None = None
    rate_hz: float = float("nan")
    dead: bool = False
    gaps: list = field(default_factory=list)
    duplicates: int = 0
    backwards: int = 0

    @classmethod
    def build(
        cls,
        name: str,
        times: npt.ArrayLike,
        values: npt.ArrayLike,
        units: str,
        kind: str,
        *,
        axis: str | None = None,
        source: tuple[Any, ...] = ("", ""),
        rows: np.ndarray | None = None,
        scale: float = 1.0,
        quantisation: float | None = None,
        flags: dict[str, Any] | None = None,
    ) -> Channel:
        """Channel with its timing flags and dead flag computed from the samples.

        ``flags``: the result of ``timing_flags(times)`` when already known (axes of one
        sensor share their times).
        """
        times = np.asarray(times, np.float64)
        values = np.asarray(values, np.float64)
        if flags is None:
            flags = timing_flags(times)
        finite = values[np.isfinite(values)]
        dead = bool(finite.size == 0 or np.all(finite == finite[0]))
        if quantisation is None:
            quantisation = quantisation_step(values)
        return cls(
            name=name,
            times=times,
            values=values,
            units=units,
            kind=kind,
            axis=axis,
            source=tuple(source),
            rows=rows,
            scale=float(scale),
            quantisation=quantisation,
            rate_hz=flags["rate_hz"],
            dead=dead,
            gaps=list(flags["gaps"]),
            duplicates=flags["duplicates"],
            backwards=flags["backwards"],
        )

    def __len__(self):
        return int(self.values.shape[0])

    @property
    def count(self) -> int:
        return len(self)

    @property
    def t0(self) -> float:
        return float(self.times[0]) if len(self) else float("nan")

    @property
    def t1(self) -> float:
        return float(self.times[-1]) if len(self) else float("nan")

    @property
    def duration(self) -> float:
        return self.t1 - self.t0 if len(self) else 0.0

    @property
    def flags(self) -> dict[str, Any]:
        """The defects as a dict (for reports)."""
        return {
            "dead": self.dead,
            "gaps": len(self.gaps),
            "duplicates": self.duplicates,
            "backwards": self.backwards,
        }

    def between(self, t0: float, t1: float) -> Channel:
        """The samples with ``t0 <= time <= t1`` (a new Channel, flags recomputed)."""
        keep = (self.times >= t0) & (self.times <= t1)
        return Channel.build(
            self.name,
            self.times[keep],
            self.values[keep],
            self.units,
            self.kind,
            axis=self.axis,
            source=self.source,
            rows=None if self.rows is None else self.rows[keep],
            scale=self.scale,
            quantisation=self.quantisation,
        )

    def resampled(
        self, fs: float, *, t0: float | None = None, t1: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Linear interpolation onto a uniform grid at ``fs`` Hz (explicit, never implicit).

        See :func:`resample`.
        """
        return resample(self, fs, t0=t0, t1=t1)

    def to_series(
        self, fs: float, *, t0: float | None = None, t1: float | None = None, source: str = ""
    ) -> Series:
        """A :class:`driftkf.Series` for the models: this rate channel resampled at ``fs``.

        The resampling is :func:`resample` (explicit: ``fs`` is required). Pick a still
        segment first (``between``), and ``fs`` near ``rate_hz`` to avoid inventing samples.

        Raises
        ------
        InputError
            The channel is not an angular rate (gyro or gyro bias), or :func:`resample`'s.
        """
        if self.units != "rad/s":
            raise InputError(f"{self.name} is in {self.units}, not an angular rate")
        _, values = resample(self, fs, t0=t0, t1=t1)
        meta = {"channel": self.name, "resampled_from_hz": self.rate_hz, "gaps": len(self.gaps)}
        return Series(values, float(fs), source or self.name, 1, meta)

    def __repr__(self):
        return (
            f"Channel({self.name!r}, n={len(self)}, rate={self.rate_hz:.4g} Hz, "
            f"units={self.units!r}, dead={self.dead}, gaps={len(self.gaps)})"
        )


def resample(
    channel: Channel, fs: float, *, t0: float | None = None, t1: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Interpolate a channel linearly onto the grid ``t0 + k / fs`` within [t0, t1].

    Samples with duplicated or backward timestamps are dropped first (the first of equal
    times is kept, and only samples later than every earlier one). Gaps are interpolated
    across: check ``channel.gaps`` (or cut with :meth:`Channel.between`) before modelling.

    Parameters
    ----------
    channel : Channel
    fs : float
        Output rate in Hz (> 0).
    t0, t1 : float, optional
        Grid limits in the channel's seconds; default the first and last sample.

    Returns
    -------
    times, values : ndarray, shape (m,)

    Raises
    ------
    InputError
        ``fs`` is not positive or fewer than two usable samples remain.
    """
    if not (np.isfinite(fs) and fs > 0):
        raise InputError(f"resample: fs must be > 0 Hz, got {fs!r}")
    t = channel.times
    keep = np.ones(t.shape, bool)
    if t.size:
        keep[1:] = t[1:] > np.maximum.accumulate(t)[:-1]
    t, v = t[keep], channel.values[keep]
    if t.size < 2:
        raise InputError(f"resample: {channel.name} has fewer than two increasing samples")
    lo = t[0] if t0 is None else float(t0)
    hi = t[-1] if t1 is None else float(t1)
    n = int(np.floor((hi - lo) * fs + 1e-9)) + 1
    if n < 1:
        raise InputError("resample: empty time range")
    grid = lo + np.arange(n) / fs
    return grid, np.interp(grid, t, v)


@dataclass
class ImuChannels:
    """The channels of one inertial sensor instance.

    Attributes
    ----------
    name : str
        ``IMU[0]``, ``IMU2``, ``RAW_IMU``, ``SCALED_IMU2``, ``GYR[1]``, ``ISBD[0]``...
    gyro : list of Channel
        x, y, z in rad/s (always three).
    accel : list of Channel
        x, y, z in m/s^2 (empty when not logged with the gyro).
    temperature : Channel or None
        degC, where logged.
    """

    name: str
    gyro: list
    accel: list = field(default_factory=list)
    temperature: Channel | None = None

    @property
    def channels(self) -> list[Channel]:
        out = list(self.gyro) + list(self.accel)
        if self.temperature is not None:
            out.append(self.temperature)
        return out

    @property
    def dead(self) -> bool:
        """All three gyro axes dead."""
        return all(c.dead for c in self.gyro)

    def __repr__(self):
        n = len(self.gyro[0]) if self.gyro else 0
        return f"ImuChannels({self.name!r}, n={n}, accel={bool(self.accel)}, dead={self.dead})"
