"""Placing irregular log timestamps on the uniform step a discrete filter runs at.

A logged gyro channel is nominally uniform (25 Hz, 400 Hz...) but its
timestamps jitter, skip samples (gaps) and occasionally repeat or go
backwards. A discrete-time drift model runs at one step ``dt``. What this
module does, explicitly and reported, never silently:

- ``dt`` is the channel's nominal step: the median of the positive
  timestamp differences (or what the caller gives).
- Each sample goes to the grid slot ``round((t - t0) / dt)``: jitter below
  half a step is absorbed (its largest value is reported).
- Slots are forced strictly increasing in the order the samples were
  logged: a duplicate or backwards timestamp takes the next free slot, so
  every sample keeps its own filter step and none is dropped or averaged.
- A gap of ``m`` missing steps becomes ``m`` predict-only steps (no
  measurement), so the drift uncertainty grows over the gap as the model
  says. A gap longer than ``max_gap_steps`` is shortened to it (with a
  warning), which bounds the memory on logs with a clock jump.

No value is interpolated or resampled here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._errors import InputError

__all__ = ["TimeGrid", "place_on_grid", "nominal_step"]


@dataclass
class TimeGrid:
    """Where the samples of a channel sit on a uniform filter grid.

    Attributes
    ----------
    dt : float
        Grid step in seconds.
    t0 : float
        Time of slot 0 (the first sample's time), seconds.
    slots : ndarray of int64, shape (n,)
        Grid slot of each sample, strictly increasing.
    n_grid : int
        Number of grid steps (``slots[-1] + 1``).
    report : dict
        What was found and done: jitter, gaps, duplicates, backwards steps.
    """

    dt: float
    t0: float
    slots: np.ndarray
    n_grid: int
    report: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)

    def scatter(self, values, fill=np.nan):
        """Values per sample -> array per grid step (``fill`` where no sample)."""
        values = np.asarray(values, dtype=np.float64)
        out = np.full((self.n_grid,) + values.shape[1:], fill, dtype=np.float64)
        out[self.slots] = values
        return out

    def gather(self, grid_values):
        """Array per grid step -> values at the samples."""
        return np.asarray(grid_values)[self.slots]


def nominal_step(t):
    """Median of the positive differences of ``t`` (seconds); InputError if none."""
    t = np.asarray(t, dtype=np.float64)
    d = np.diff(t)
    d = d[d > 0]
    if d.size == 0:
        raise InputError("cannot find a sample step: fewer than two distinct timestamps")
    return float(np.median(d))


def place_on_grid(t, dt=None, *, max_gap_steps=100_000):
    """Put samples logged at times ``t`` on a uniform grid of step ``dt``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times in seconds, in logging order.
    dt : float, optional
        Grid step in seconds; default :func:`nominal_step` of ``t``.
    max_gap_steps : int
        Longest run of predict-only steps a gap becomes.

    Returns
    -------
    TimeGrid

    Raises
    ------
    InputError
        Empty or non-finite times, or a non-positive step.
    """
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or t.size == 0:
        raise InputError("no sample times to place on a grid")
    if not np.isfinite(t).all():
        raise InputError("sample times contain NaN or inf")
    if dt is None:
        dt = nominal_step(t) if t.size > 1 else 1.0
    dt = float(dt)
    if not dt > 0:
        raise InputError(f"grid step must be positive, got {dt}")
    n = t.size
    d = np.diff(t)
    n_dup = int(np.count_nonzero(d == 0))
    n_back = int(np.count_nonzero(d < 0))
    # Step count between consecutive samples: at least 1 (duplicates and
    # backwards times take the next slot), at most max_gap_steps + 1.
    steps = np.rint(d / dt).astype(np.int64)
    n_clamped = int(np.count_nonzero(steps > max_gap_steps + 1))
    steps = np.clip(steps, 1, max_gap_steps + 1)
    slots = np.zeros(n, dtype=np.int64)
    np.cumsum(steps, out=slots[1:])
    gap_steps = steps - 1
    n_gaps = int(np.count_nonzero(gap_steps))
    # Jitter: distance of each sample from its slot's time, only where the
    # slot is the natural one (not after duplicates/backwards/clamped gaps).
    ideal = np.empty(n)
    ideal[0] = 0.0
    ideal[1:] = (t[1:] - t[0]) / dt
    natural = np.abs(ideal - slots) < 0.5
    jitter = float(np.max(np.abs(ideal - slots)[natural]) * dt) if natural.any() else 0.0
    report = {
        "dt": dt,
        "samples": n,
        "grid_steps": int(slots[-1] + 1),
        "max_jitter_s": jitter,
        "gaps": n_gaps,
        "missing_steps": int(gap_steps.sum()),
        "duplicates": n_dup,
        "backwards": n_back,
        "clamped_gaps": n_clamped,
    }
    warnings = []
    if n_dup or n_back:
        warnings.append(f"{n_dup} duplicate and {n_back} backwards timestamps: those samples "
                        f"were given the next filter step, in logging order")
    if n_clamped:
        warnings.append(f"{n_clamped} gaps longer than {max_gap_steps} steps were shortened to "
                        f"{max_gap_steps} predict-only steps (drift uncertainty understated there)")
    return TimeGrid(dt, float(t[0]), slots, int(slots[-1] + 1), report, warnings)
