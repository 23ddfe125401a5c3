"""Placing irregular log timestamps on the uniform step a discrete filter runs at.

A logged gyro channel is nominally uniform (25 Hz, 400 Hz...) but its
timestamps jitter, skip samples (gaps) and occasionally repeat or go
backwards. A discrete-time drift model runs at one step ``dt``. What this
module does, explicitly and reported, never silently:

- ``dt`` is the channel's nominal step: the median of the positive
  timestamp differences (or what the caller gives).
- Each sample goes to the grid slot ``round((t - t0) / dt)``: jitter below
  half a step is absorbed (its largest value is reported).
- Corrupt timestamps are repaired first (:func:`repair_timestamps`): when
  the times go backwards anywhere, the samples outside the longest
  non-decreasing run of timestamps (in logging order) are the corrupt
  ones (a zeroed stamp, a spike forward and back); each gets the time
  interpolated linearly, by sample index, between its nearest kept
  neighbours. Counted as ``repaired``; the output keeps the logged times.
  A long out-of-order run is a clock reset (the times start again and run
  on regularly: a reboot, two logs in one file): kept, counted as
  ``clock_resets``.
- Slots are forced strictly increasing in the order the samples were
  logged: a duplicate timestamp, or the first sample after a clock reset,
  takes the next free slot, so every sample keeps its own filter step and
  none is dropped or averaged.
- A gap of ``m`` missing steps becomes ``m`` predict-only steps (no
  measurement), so the drift uncertainty grows over the gap as the model
  says. The predict-only steps of all gaps together are bounded by
  ``max(samples, MIN_MISSING_BUDGET)``: beyond that the longest gaps are
  clock jumps (``jumps``) and are shortened to a common length so the
  total fits (with a warning), so the grid never has more than about twice
  the steps of the samples; a single gap is never longer than
  ``max_gap_steps``.

No value is interpolated or resampled here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._checks import positive
from .._errors import InputError
from ..logio._timestamps import median_step, repair_timestamps

__all__ = ["TimeGrid", "place_on_grid", "nominal_step", "repair_timestamps"]

#: Smallest budget of predict-only steps for the gaps of a channel, whatever its
#: length, so a short log keeps a real pause (10,000 steps: 400 s at 25 Hz).
MIN_MISSING_BUDGET = 10_000


@dataclass
class TimeGrid:
    """Where the samples of a channel sit on a uniform filter grid.

    Attributes
    ----------
    dt : float
        Grid step in seconds.
    t0 : float
        Time of slot 0 (the first sample's repaired time), seconds.
    times : ndarray, shape (n,)
        The sample times after :func:`repair_timestamps` (the logged ones when
        nothing needed repair): what still-segment masks and integrals use.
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
    times: np.ndarray | None = None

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
    step = median_step(t)
    if np.isnan(step):
        raise InputError("cannot find a sample step: fewer than two distinct timestamps")
    return step


def _bound_gaps(gap_steps, budget):
    """Shorten the longest gaps so the predict-only steps total at most ``budget``.

    Returns the new gap lengths and the number of gaps shortened (clock jumps):
    every gap longer than the cap ``c`` becomes ``c``, the largest ``c`` that
    keeps ``sum(min(gap, c)) <= budget`` (water filling: short gaps are kept).
    """
    total = int(gap_steps.sum())
    if total <= budget:
        return gap_steps, 0
    g = np.sort(gap_steps[gap_steps > 0])
    # with cap c between g[j-1] and g[j]: sum = prefix(j) + c * (len - j)
    prefix = np.concatenate([[0], np.cumsum(g)])
    m = g.size
    cap = 0
    for j in range(m, -1, -1):
        rest = m - j
        if rest == 0:
            continue
        c = (budget - prefix[j]) // rest
        lo = g[j - 1] if j > 0 else 0
        if c >= lo:
            cap = int(min(c, g[j]))
            break
    out = np.minimum(gap_steps, cap)
    return out, int(np.count_nonzero(gap_steps > cap))


def place_on_grid(t, dt=None, *, max_gap_steps=100_000, missing_budget=None):
    """Put samples logged at times ``t`` on a uniform grid of step ``dt``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times in seconds, in logging order.
    dt : float, optional
        Grid step in seconds; default :func:`nominal_step` of ``t``.
    max_gap_steps : int
        Longest run of predict-only steps one gap becomes.
    missing_budget : int, optional
        Most predict-only steps of all gaps together; default
        ``max(n, MIN_MISSING_BUDGET)``.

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
    dt = positive("grid step", dt, unit="s")
    n = t.size
    # Arrays of n samples are made one or two at a time, in place where the values allow
    # (an hour at 400 Hz: 11.5 MB each; the filters call this per channel).
    d = np.diff(t)
    n_back = int(np.count_nonzero(d < 0))
    logged = t
    t, n_repaired = repair_timestamps(t, dt)
    if t is not logged:
        d = np.diff(t)
    n_dup = int(np.count_nonzero(d == 0))
    n_resets = int(np.count_nonzero(d < 0))
    # Step count between consecutive samples: at least 1 (duplicates and clock
    # resets take the next slot), at most max_gap_steps + 1.
    natural_steps = np.divide(d, dt, out=d)  # d is not needed any more
    np.rint(natural_steps, out=natural_steps)
    np.maximum(natural_steps, 1.0, out=natural_steps)
    n_clamped = int(np.count_nonzero(natural_steps > max_gap_steps + 1))
    steps = np.minimum(natural_steps, max_gap_steps + 1).astype(np.int64)
    budget = max(n, MIN_MISSING_BUDGET) if missing_budget is None else int(missing_budget)
    steps -= 1  # the predict-only steps of each gap
    gap_steps, n_bounded = _bound_gaps(steps, budget)
    steps = gap_steps + 1
    n_jumps = int(np.count_nonzero(steps < natural_steps))  # gaps shortened, either way
    del natural_steps
    slots = np.zeros(n, dtype=np.int64)
    np.cumsum(steps, out=slots[1:])
    del steps
    n_gaps = int(np.count_nonzero(gap_steps))
    # Jitter: distance of each sample from its slot's time, only where the
    # slot is the natural one (not after duplicates/clamped gaps).
    off = np.empty(n)  # the ideal (fractional) slot, then its distance from the slot
    off[0] = 0.0
    np.subtract(t[1:], t[0], out=off[1:])
    off[1:] /= dt
    off -= slots
    np.abs(off, out=off)
    natural = off < 0.5
    jitter = float(np.max(off[natural]) * dt) if natural.any() else 0.0
    del off, natural
    report = {
        "dt": dt,
        "samples": n,
        "grid_steps": int(slots[-1] + 1),
        "max_jitter_s": jitter,
        "gaps": n_gaps,
        "missing_steps": int(gap_steps.sum()),
        "duplicates": n_dup,
        "backwards": n_back,
        "repaired": n_repaired,
        "clock_resets": n_resets,
        "jumps": n_jumps,
        "clamped_gaps": n_clamped,
    }
    warnings = []
    if n_repaired:
        warnings.append(
            f"{n_back} backwards timestamps: {n_repaired} corrupt timestamps (out of "
            f"order with the rest of the log) repaired by interpolation between "
            f"their neighbours"
        )
    if n_dup:
        warnings.append(
            f"{n_dup} duplicate timestamps: those samples were given the next "
            f"filter step, in logging order"
        )
    if report["clock_resets"]:
        warnings.append(
            f"{report['clock_resets']} clock resets (the times start again and run "
            f"on regularly): the samples after each were given the next filter "
            f"steps, in logging order"
        )
    if n_clamped:
        warnings.append(
            f"{n_clamped} gaps longer than {max_gap_steps} steps were shortened to "
            f"{max_gap_steps} predict-only steps (drift uncertainty understated there)"
        )
    if n_bounded:
        warnings.append(
            f"{n_bounded} clock jumps (gaps adding up to more predict-only steps than "
            f"the {budget} the log's length allows) were shortened to "
            f"{int(gap_steps.max())} predict-only steps each (drift uncertainty "
            f"understated there)"
        )
    return TimeGrid(dt, float(t[0]), slots, int(slots[-1] + 1), report, warnings, t)
