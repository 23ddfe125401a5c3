"""PNG plots of a log correction (drawn with :mod:`driftkf._figures`: no pyplot, no backend
switch, no display needed).

- ``raw_vs_corrected.png``: one row per gyro channel: the raw and corrected
  gyro at full scale, the correction itself (the drift estimate with its
  +-2 sigma band, rad/s and deg/h) and a zoom where the correction is
  visible (:func:`zoom_window`: the 20 s where the drift is largest against
  the signal's spread), with 1 s moving means over the samples;
- ``drift.png``: the drift estimate with its +-2 sigma band, one panel per
  sensor and axis;
- ``allan.png``: Allan deviation on the longest still segment, before and
  after correction (a panel without one says why).

Still segments are shaded, and named in a legend, only where there are any.
Each ``draw_*`` function draws one panel on a given ``ax``.

Long series are drawn from their envelope, not from every sample nor from every k-th one
(which would hide spikes between the samples kept): a line of more than
:data:`PLOT_BINS` samples is cut into that many bins of ``k`` consecutive samples and drawn
through the smallest and the largest value of each bin (the +-2 sigma band from the
smallest lower and the largest upper edge), so every excursion of the full series shows.
The figure title says so (``min/max envelope of k-sample bins``). The envelope is computed a
block of bins at a time: no full-length copy of a channel (``corrected``, ``d - 2 s``) is
made.
"""

from __future__ import annotations

import contextlib
import functools
import multiprocessing
import os

import numpy as np

from .._figures import STILL_COLOR, decimate, legend_drawn, new_figure, note_empty, save_png
from .._output import atomic_path
from .._procpool import run_tasks
from .._units import RATE_UNITS
from ..logio._timestamps import median_step

__all__ = [
    "write_plots",
    "write_validation_plot",
    "draw_signal",
    "draw_drift",
    "draw_zoom",
    "draw_allan",
    "draw_validation",
    "zoom_window",
    "PLOT_FILES",
]

#: Output kind -> file name of the plots :func:`write_plots` writes.
PLOT_FILES = {
    "plot_raw_vs_corrected": "raw_vs_corrected.png",
    "plot_drift": "drift.png",
    "plot_allan": "allan.png",
}

TIME_LABEL = "time [s]"
RATE_LABEL = "gyro [rad/s]"
DRIFT_LABEL = "drift [rad/s]"

#: Length (s) of the zoom window, at most; and of the moving mean drawn in it.
ZOOM_SECONDS = 20.0
MEAN_SECONDS = 1.0

#: A line of more samples than this is drawn as the min/max envelope of this many bins
#: (two points per bin: 4,000 points, more than the pixels of a panel).
PLOT_BINS = 2_000

# bins reduced per block: a block's temporaries are ~64 bins of samples, not a channel
_BLOCK_BINS = 64


def bin_length(n: int) -> int:
    """Samples per envelope bin for a line of ``n`` samples (1: every sample is drawn)."""
    return max(1, -(-n // PLOT_BINS)) if n > PLOT_BINS else 1


def _envelope(t, k, values_of):
    """(x, lower, upper) per bin of ``k`` consecutive samples: ``x`` the bin's first time,
    ``lower``/``upper`` the NaN-ignoring min/max of each series ``values_of(a, b)`` gives
    for the samples ``a:b`` (called a block of bins at a time; it returns a tuple of
    arrays). A bin with no finite value gives NaN (a gap in the line)."""
    n = t.size
    lows, highs = [], []
    for a in range(0, n, k * _BLOCK_BINS):
        b = min(n, a + k * _BLOCK_BINS)
        m = -(-(b - a) // k)
        lo, hi = [], []
        for v in values_of(a, b):
            block = np.full(m * k, np.nan)  # the last bin padded with NaN
            block[: b - a] = v
            block = block.reshape(m, k)
            lo.append(np.fmin.reduce(block, axis=1))  # fmin/fmax: NaN ignored, no warning
            hi.append(np.fmax.reduce(block, axis=1))
        lows.append(lo)
        highs.append(hi)
    x = t[::k]
    lower = [np.concatenate(parts) for parts in zip(*lows, strict=True)]
    upper = [np.concatenate(parts) for parts in zip(*highs, strict=True)]
    return x, lower, upper


def _as_line(x, lower, upper):
    """Points of a line through each bin's min and max (both at the bin's time)."""
    return np.repeat(x, 2), np.column_stack([lower, upper]).ravel()


def _envelope_note(channels):
    """The title's line saying how long series are drawn ('' when every sample is)."""
    k = max((bin_length(c.times.size) for c in channels), default=1)
    if k == 1:
        return ""
    n = max(c.times.size for c in channels)
    return f"\nlines: min/max envelope of {k}-sample bins ({PLOT_BINS} bins of {n:,} samples)"


def _by_imu(result):
    out = {}
    for c in result.channels:
        out.setdefault(c.imu, []).append(c)
    return out


def _shade(ax, segments, t0, t1):
    """Shade the still segments that overlap [t0, t1], as one collection labelled once (and
    only if any): a log has hundreds of still segments, and one patch each (``axvspan``)
    made the shading a tenth of the time of drawing a figure."""
    from matplotlib.collections import PolyCollection

    spans = [(max(a, t0), min(b, t1)) for a, b in segments if b >= t0 and a <= t1]
    if not spans:
        return
    # x in data units, y from the bottom (0) to the top (1) of the axes, as axvspan
    rects = [[(a, 0.0), (a, 1.0), (b, 1.0), (b, 0.0)] for a, b in spans]
    ax.add_collection(
        PolyCollection(
            rects,
            facecolors=STILL_COLOR,
            edgecolors="none",
            zorder=0,
            label="still segment",
            transform=ax.get_xaxis_transform(),
        ),
        autolim=False,
    )


def _deg_h_axis(ax):
    """Right-hand axis in deg/h, the unit gyro datasheets quote drift in."""
    per = RATE_UNITS["deg/h"]
    sec = ax.secondary_yaxis("right", functions=(lambda v: v / per, lambda v: v * per))
    sec.set_ylabel("[deg/h]", fontsize=8)
    sec.tick_params(labelsize=7)


def _style(ax, title, xlabel, ylabel):
    # y given: matplotlib then does not move the title above top-side tick labels (there
    # are none here), a search through every axis' tight box at each draw (a quarter of
    # the time of drawing a figure of 18 panels)
    ax.set_title(title, fontsize=9, y=1.0)
    ax.set_xlabel(xlabel, fontsize=8)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.tick_params(labelsize=7)
    # at most 5 intervals per axis: legible in these small panels, and every tick (its
    # lines, label and grid line) is a third of the time of drawing a figure of 18 panels
    ax.locator_params(nbins=5)
    ax.grid(alpha=0.3)


def draw_signal(ax, channel, segments):
    """Raw and corrected gyro at full scale; the largest difference written in the panel."""
    raw, drift = channel.raw, channel.drift
    t = channel.times
    k = bin_length(t.size)
    # corrected = raw - drift, made a block at a time (no full-length copy)
    x, lo, hi = _envelope(t, k, lambda a, b: (raw[a:b], raw[a:b] - drift[a:b]))
    _shade(ax, segments, t[0], t[-1])
    if k == 1:
        ax.plot(t, lo[0], lw=0.8, color="C0", label="raw")
        ax.plot(t, lo[1], lw=0.5, ls="--", color="C1", label="corrected")
    else:
        ax.plot(*_as_line(x, lo[0], hi[0]), lw=0.8, color="C0", label="raw")
        ax.plot(*_as_line(x, lo[1], hi[1]), lw=0.5, ls="--", color="C1", label="corrected")
    largest = _largest_difference(raw, drift)
    if largest is not None:
        ax.text(
            0.01,
            0.97,
            f"max |raw - corrected| = {largest:.2g} rad/s",
            transform=ax.transAxes,
            va="top",
            fontsize=7,
            bbox=dict(facecolor="white", alpha=0.7, lw=0),
        )
    _style(
        ax,
        f"{channel.name}" + ("" if channel.observable else " (not observable)"),
        TIME_LABEL,
        RATE_LABEL,
    )


def _largest_difference(raw, drift, block=1 << 16):
    """max |raw - corrected| over the finite values (None when none is), a block at a time."""
    best = None
    for a in range(0, raw.size, block):
        r = raw[a : a + block]
        d = np.abs(r - (r - drift[a : a + block]))  # as ``channel.corrected`` gives it
        d = d[np.isfinite(d)]
        if d.size:
            m = float(d.max())
            best = m if best is None else max(best, m)
    return best


def draw_drift(ax, channel, segments, *, deg_h=True):
    """The correction: the drift estimate with its +-2 sigma band."""
    _style(ax, f"{channel.name}: drift estimate", TIME_LABEL, DRIFT_LABEL)
    if not channel.observable:
        note_empty(ax, "not observable in this mode:\nnot corrected (drift 0)")
        return
    d, s, t = channel.drift, channel.drift_std, channel.times
    k = bin_length(t.size)
    x, lo, hi = _envelope(t, k, lambda a, b: (d[a:b], d[a:b] - 2 * s[a:b], d[a:b] + 2 * s[a:b]))
    _shade(ax, segments, t[0], t[-1])
    # the band: from each bin's lowest lower edge to its highest upper edge
    ax.fill_between(x, lo[1], hi[2], alpha=0.3, lw=0, color="C2", label="+-2 sigma")
    if k == 1:
        ax.plot(t, d, lw=0.9, color="C2", label="drift estimate")
    else:
        ax.plot(*_as_line(x, lo[0], hi[0]), lw=0.9, color="C2", label="drift estimate")
    if deg_h:
        _deg_h_axis(ax)


def zoom_window(channel, seconds=ZOOM_SECONDS):
    """(t0, t1) of the zoom: the ``seconds``-long window (windows overlap by half) where the
    correction is largest against the signal's own spread, ``|mean drift| / std(raw)``: a
    still or quiet stretch, where the offset between raw and corrected shows."""
    t = np.asarray(channel.times, dtype=np.float64)
    n = t.size
    if n < 4:
        return float(t[0]), float(t[-1])
    dt = median_step(t)  # nan when no step: `dt > 0` is then False
    k = int(min(n, max(4, round(seconds / dt)))) if dt > 0 else n
    ok = np.isfinite(channel.raw) & np.isfinite(channel.drift)
    raw = np.where(ok, channel.raw, 0.0)
    starts = np.arange(0, n - k + 1, max(1, k // 2))

    def window_sums(v):
        # one running sum at a time: only its values at the windows' ends are kept
        c = np.concatenate([[0.0], np.cumsum(v)])
        return c[starts + k] - c[starts]

    cnt = window_sums(ok.astype(float))
    s1 = window_sums(raw)
    s2 = window_sums(raw * raw)
    del raw
    sd = window_sums(np.where(ok, channel.drift, 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        std = np.sqrt(np.maximum(s2 / cnt - (s1 / cnt) ** 2, 0.0))
        score = np.abs(sd / cnt) / (std + 1e-12)
    # a window across a logging gap is no zoom
    span = t[np.minimum(starts + k - 1, n - 1)] - t[starts]
    score = np.where((cnt >= max(2, k // 2)) & (span <= 1.5 * seconds), score, -np.inf)
    if not np.isfinite(score).any():
        score = -span
    i = int(starts[int(np.argmax(score))])
    return float(t[i]), float(t[min(n - 1, i + k - 1)])


def _moving_mean(t, y, seconds):
    """Mean of ``y`` over ``seconds`` around each sample (finite samples only)."""
    if t.size < 2:
        return y
    dt = median_step(t)  # nan when no step: `dt > 0` is then False
    k = max(1, int(round(seconds / dt))) if dt > 0 else 1
    k = min(k, t.size)  # a kernel longer than the series: np.convolve("same") would lengthen it
    ok = np.isfinite(y)
    kernel = np.ones(k)
    num = np.convolve(np.where(ok, y, 0.0), kernel, mode="same")
    den = np.convolve(ok.astype(float), kernel, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        return num / den


def draw_zoom(ax, channel, segments):
    """Raw and corrected samples over :func:`zoom_window`, with their moving means."""
    t0, t1 = zoom_window(channel)
    sel = (channel.times >= t0) & (channel.times <= t1)
    _style(ax, f"zoom {t0:.0f}-{t1:.0f} s", TIME_LABEL, RATE_LABEL)
    if sel.sum() < 2:
        note_empty(ax, "fewer than 2 samples in the zoom window")
        return
    ts, raw_sel = channel.times[sel], channel.raw[sel]
    cor_sel = raw_sel - channel.drift[sel]  # ``channel.corrected`` of the window only
    t, raw, cor = decimate(ts, raw_sel, cor_sel)
    _shade(ax, segments, t0, t1)
    ax.plot(t, raw, lw=0.4, color="C0", alpha=0.35, label="raw")
    ax.plot(t, cor, lw=0.4, color="C1", alpha=0.35, label="corrected")
    ax.plot(
        ts,
        _moving_mean(ts, raw_sel, MEAN_SECONDS),
        lw=1.4,
        color="C0",
        label=f"raw, {MEAN_SECONDS:g} s mean",
    )
    ax.plot(
        ts,
        _moving_mean(ts, cor_sel, MEAN_SECONDS),
        lw=1.4,
        color="C1",
        label=f"corrected, {MEAN_SECONDS:g} s mean",
    )
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlim(t0, t1)


def draw_allan(ax, channel_name, allan, why_missing):
    """Allan deviation before and after, or a note saying why there is none."""
    _style(ax, channel_name, "cluster time tau [s]", "Allan deviation [rad/s]")
    if allan is None:
        note_empty(ax, why_missing)
        return
    tau = np.asarray(allan["tau_s"])
    ax.loglog(tau, allan["raw"], "o-", ms=3, label="raw")
    ax.loglog(tau, allan["corrected"], "s-", ms=3, label="corrected")
    ax.grid(True, which="major", alpha=0.3)
    from matplotlib.ticker import LogLocator, NullFormatter

    for axis in (ax.xaxis, ax.yaxis):
        # minor ticks at 2 and 5 of each decade, unlabelled: the default 8 per decade
        # were two thirds of the time of drawing the figure
        axis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
        axis.set_minor_formatter(NullFormatter())


def _allan_missing(result, name):
    if not result.still_segments:
        return "no still segment:\nno Allan deviation"
    for w in result.warnings:
        if w.startswith(f"{name}: no Allan deviation"):
            return "no Allan deviation:\n" + w.split(": ", 2)[-1]
    return "too few samples on the longest\nstill segment for an Allan deviation"


def _grid_figure(result, title, *, right_axis):
    imus = _by_imu(result)
    fig, axes = new_figure(
        len(imus), 3, width=13, row_height=3.0, title=title, layout="fixed", right_axis=right_axis
    )
    cells = []
    for r, chans in enumerate(imus.values()):
        used = set()
        for c in chans:
            col = "xyz".index(c.axis)
            used.add(col)
            cells.append((axes[r, col], c))
        for col in set(range(3)) - used:  # a sensor without this axis
            ax = axes[r, col]
            _style(ax, f"{chans[0].imu}.{'xyz'[col]}", TIME_LABEL, RATE_LABEL)
            note_empty(ax, "axis not logged")
    return fig, axes, cells


def raw_vs_corrected_figure(result):
    """The figure of ``raw_vs_corrected.png``."""
    chans = result.channels
    fig, axes = new_figure(
        len(chans),
        3,
        width=14,
        row_height=2.4,
        layout="fixed",
        right_axis=True,  # the drift column's deg/h axis
        title=f"{os.path.basename(result.input)}: raw and corrected gyro ({result.mode} mode)"
        + _envelope_note(chans),
    )
    for r, c in enumerate(chans):
        draw_signal(axes[r, 0], c, result.still_segments)
        draw_drift(axes[r, 1], c, result.still_segments)
        draw_zoom(axes[r, 2], c, result.still_segments)
    for ax in axes[0]:
        legend_drawn(ax, loc="lower right")
    return fig


def drift_figure(result):
    """The figure of ``drift.png``."""
    fig, axes, cells = _grid_figure(
        result,
        f"{os.path.basename(result.input)}: drift estimate with its +-2 sigma band"
        + _envelope_note(result.channels),
        right_axis=True,
    )
    for ax, c in cells:
        draw_drift(ax, c, result.still_segments)
    for ax in axes[0]:
        legend_drawn(ax, loc="lower right")
    return fig


def allan_figure(result):
    """The figure of ``allan.png``."""
    allan = result.metrics.get("allan", {})
    fig, axes, cells = _grid_figure(
        result,
        f"{os.path.basename(result.input)}: Allan deviation on the longest still segment",
        right_axis=False,
    )
    for ax, c in cells:
        draw_allan(ax, c.name, allan.get(c.name), _allan_missing(result, c.name))
    for ax in axes.ravel():
        if ax.get_legend_handles_labels()[0]:
            legend_drawn(ax, loc="lower left")
            break
    return fig


def _plot_makers(result):
    """{output kind: function drawing its figure} of the plots :func:`write_plots` writes."""
    figures = {"plot_raw_vs_corrected": raw_vs_corrected_figure, "plot_drift": drift_figure}
    if result.metrics.get("allan"):
        figures["plot_allan"] = allan_figure
    return figures


def _draw_plot(result, outdir, kind):
    """Draw the plot ``kind`` of ``result`` into ``outdir``; returns its file name."""
    save_png(_plot_makers(result)[kind](result), os.path.join(outdir, PLOT_FILES[kind]))
    return PLOT_FILES[kind]


def _plot_workers(n_plots):
    """Forked processes to draw ``n_plots`` figures in (0: draw them in this process)."""
    workers = min(n_plots, os.cpu_count() or 1)
    if (
        workers < 2
        or "fork" not in multiprocessing.get_all_start_methods()
        or multiprocessing.parent_process() is not None  # a worker already: no nesting
    ):
        return 0
    return workers


def _draw_in_workers(result, outdir, kinds, workers, on_start):
    """{kind: file name} of the plots drawn in forked workers; a plot whose worker failed
    or was lost is missing (the caller draws it again in this process, where an error is
    raised as itself)."""
    outcomes = run_tasks(
        functools.partial(_draw_plot, result, outdir),
        [(kind,) for kind in kinds],
        workers,
        resubmit=0,
        on_start=on_start,
        start_method="fork",
    )
    return {
        kind: o.value for kind, o in zip(kinds, outcomes, strict=True) if o.done and not o.error
    }


def write_plots(result, outdir, *, on_start=None):
    """Write the three plots into ``outdir``; returns {kind: file name}.

    ``allan.png`` is written when at least one channel has an Allan
    deviation metric (every panel without one says why).

    Matplotlib draws in one thread (most of a figure's time is Python), so with two cores
    or more the figures are drawn in forked worker processes, two at once
    (:func:`driftkf._procpool.run_tasks`: the workers end with this process). ``on_start()``,
    when given, is called once: as soon as the workers are started, or at once when the
    figures are drawn here. A thread the caller starts from it (the tables' writer) is
    then not in a forked process.
    """
    kinds = list(_plot_makers(result))
    workers = _plot_workers(len(kinds))
    started = on_start is None

    def start():
        nonlocal started
        if not started:
            started = True
            on_start()

    out = {}
    if workers:
        with contextlib.suppress(OSError):  # no processes here (sandbox, limits): in turn
            out = _draw_in_workers(result, outdir, kinds, workers, start)
    start()
    for kind in kinds:
        if kind not in out:
            out[kind] = _draw_plot(result, outdir, kind)
    return {kind: out[kind] for kind in kinds}


def draw_validation(ax, rows, metric, imu):
    """Error vs horizon per method for one metric and IMU: RMS over origins, 95% interval."""
    sel = [r for r in rows if r["metric"] == metric and r.get("imu") == imu]
    for method in dict.fromkeys(r["method"] for r in sel):
        pts = sorted(
            (r["horizon_s"], r["value"], r["ci_low"], r["ci_high"])
            for r in sel
            if r["method"] == method
        )
        h = np.array([p[0] for p in pts])
        v = np.array([p[1] for p in pts])
        lo = np.array([p[2] if p[2] is not None else p[1] for p in pts])
        hi = np.array([p[3] if p[3] is not None else p[1] for p in pts])
        ax.errorbar(h, v, yerr=[v - lo, hi - v], marker="o", ms=3, lw=1, capsize=2, label=method)
    unit = "rad/s" if metric in ("inter_imu_rms", "still_mean") else "deg"
    _style(ax, metric + (f" {imu}" if imu else ""), "horizon [s]", f"error [{unit}]")


def write_validation_plot(result, path, *, force=False):
    """Error vs horizon per method (``driftkf validate --plot``): one panel per metric and IMU,
    the RMS over origins with its 95% interval. Written atomically; returns ``path``."""
    rows = [r for r in result.rows if r["value"] is not None]
    panels = list(dict.fromkeys((r["metric"], r.get("imu")) for r in rows))
    n = max(1, len(panels))
    cols = min(3, n)
    nrows = (n + cols - 1) // cols
    fig, axes = new_figure(
        nrows,
        cols,
        width=4.4 * cols,
        row_height=3.0,
        title=f"{os.path.basename(result.path)}: error vs horizon, RMS over "
        f"{len(result.origins_s)} origins (95% intervals)",
    )
    for ax in axes.ravel()[len(panels) :]:
        ax.set_visible(False)
    # the grid can have more axes than panels (the spare ones are hidden above)
    for ax, (metric, imu) in zip(axes.ravel(), panels, strict=False):
        draw_validation(ax, rows, metric, imu)
    if panels:
        legend_drawn(axes[0, 0])
    else:
        ax = axes[0, 0]
        ax.set_visible(True)
        _style(ax, "validation", "horizon [s]", "error [deg]")
        note_empty(ax, "no origin could be scored: nothing to plot")
    with atomic_path(path, force=force) as tmp:
        save_png(fig, tmp)
    return path
