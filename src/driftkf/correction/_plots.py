"""PNG plots of a log correction (matplotlib, Agg backend; no display needed).

- ``raw_vs_corrected.png``: per sensor and axis, the raw and corrected gyro,
  still segments shaded;
- ``drift.png``: the drift estimate with its 2-sigma band;
- ``allan.png``: Allan deviation on the longest still segment, before and
  after correction.
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["write_plots", "write_validation_plot"]

# Plot at most this many points per line: a 1-hour 400 Hz log would
# otherwise make matplotlib draw 1.4 million points per axis.
_MAX_POINTS = 4_000


def _decimate(t, *ys):
    step = max(1, t.size // _MAX_POINTS)
    return (t[::step],) + tuple(y[::step] for y in ys)


def _by_imu(result):
    out = {}
    for c in result.channels:
        out.setdefault(c.imu, []).append(c)
    return out


def _grid(n_rows):
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(n_rows, 3, figsize=(13, 2.6 * n_rows + 0.6), squeeze=False,
                             sharex="row")
    return plt, fig, axes


def _shade(ax, segments):
    for a, b in segments:
        ax.axvspan(a, b, color="0.9", zorder=0)


def write_plots(result, outdir):
    """Write the three plots into ``outdir``; returns {kind: file name}."""
    imus = _by_imu(result)
    out = {}
    plt, fig, axes = _grid(len(imus))
    for r, (imu, chans) in enumerate(imus.items()):
        for c in chans:
            ax = axes[r, "xyz".index(c.axis)]
            t, raw, cor = _decimate(c.times, c.raw, c.corrected)
            _shade(ax, result.still_segments)
            ax.plot(t, raw, lw=0.6, label="raw")
            ax.plot(t, cor, lw=0.6, label="corrected")
            ax.set_title(c.name + ("" if c.observable else " (not observable)"), fontsize=9)
            ax.set_xlabel("time (s)")
            ax.set_ylabel("rad/s")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{os.path.basename(result.input)}: raw vs corrected gyro ({result.mode} mode)")
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.08, top=0.9, wspace=0.3, hspace=0.55)
    fig.savefig(os.path.join(outdir, "raw_vs_corrected.png"), dpi=90)
    plt.close(fig)
    out["plot_raw_vs_corrected"] = "raw_vs_corrected.png"

    plt, fig, axes = _grid(len(imus))
    for r, (imu, chans) in enumerate(imus.items()):
        for c in chans:
            ax = axes[r, "xyz".index(c.axis)]
            t, d, s = _decimate(c.times, c.drift, c.drift_std)
            _shade(ax, result.still_segments)
            ax.fill_between(t, d - 2 * s, d + 2 * s, alpha=0.3, lw=0, label="2 sigma")
            ax.plot(t, d, lw=0.8, label="drift estimate")
            ax.set_title(c.name, fontsize=9)
            ax.set_xlabel("time (s)")
            ax.set_ylabel("rad/s")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("drift estimate with 2-sigma band (still segments shaded)")
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.08, top=0.9, wspace=0.3, hspace=0.55)
    fig.savefig(os.path.join(outdir, "drift.png"), dpi=90)
    plt.close(fig)
    out["plot_drift"] = "drift.png"

    allan = result.metrics.get("allan", {})
    if allan:
        plt, fig, axes = _grid(len(imus))
        for r, (imu, chans) in enumerate(imus.items()):
            for c in chans:
                a = allan.get(c.name)
                ax = axes[r, "xyz".index(c.axis)]
                if a is None:
                    ax.set_visible(False)
                    continue
                tau = np.asarray(a["tau_s"])
                ax.loglog(tau, a["raw"], "o-", ms=3, label="raw")
                ax.loglog(tau, a["corrected"], "s-", ms=3, label="corrected")
                ax.set_title(c.name, fontsize=9)
                ax.set_xlabel("tau (s)")
                ax.set_ylabel("Allan dev (rad/s)")
        axes[0, 0].legend(fontsize=8)
        fig.suptitle("Allan deviation on the longest still segment")
        fig.subplots_adjust(left=0.07, right=0.98, bottom=0.08, top=0.9, wspace=0.3, hspace=0.55)
        fig.savefig(os.path.join(outdir, "allan.png"), dpi=90)
        plt.close(fig)
        out["plot_allan"] = "allan.png"
    return out


def write_validation_plot(result, path, *, force=False):
    """Error vs horizon per method (``driftkf validate --plot``): one panel per metric and IMU,
    the RMS over origins with its 95% interval. Written atomically; returns ``path``."""
    from .._output import atomic_path
    rows = [r for r in result.rows if r["value"] is not None]
    panels = list(dict.fromkeys((r["metric"], r.get("imu")) for r in rows))
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    n = max(1, len(panels))
    cols = min(3, n)
    nrows = (n + cols - 1) // cols
    fig, axes = plt.subplots(nrows, cols, figsize=(4.4 * cols, 3.0 * nrows + 0.6),
                             squeeze=False)
    for ax in axes.ravel()[len(panels):]:
        ax.set_visible(False)
    for ax, (metric, imu) in zip(axes.ravel(), panels):
        sel = [r for r in rows if r["metric"] == metric and r.get("imu") == imu]
        for method in dict.fromkeys(r["method"] for r in sel):
            pts = sorted((r["horizon_s"], r["value"], r["ci_low"], r["ci_high"])
                         for r in sel if r["method"] == method)
            h = np.array([p[0] for p in pts])
            v = np.array([p[1] for p in pts])
            lo = np.array([p[2] if p[2] is not None else p[1] for p in pts])
            hi = np.array([p[3] if p[3] is not None else p[1] for p in pts])
            ax.errorbar(h, v, yerr=[v - lo, hi - v], marker="o", ms=3, lw=1, capsize=2,
                        label=method)
        ax.set_title(metric + (f" {imu}" if imu else ""), fontsize=9)
        ax.set_xlabel("horizon (s)")
        ax.set_ylabel("rad/s" if metric in ("inter_imu_rms", "still_mean") else "deg")
    if panels:
        axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{os.path.basename(result.path)}: error vs horizon, RMS over "
                 f"{len(result.origins_s)} origins (95% intervals)")
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.1, top=0.88, wspace=0.35, hspace=0.6)
    with atomic_path(path, force=force) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)
    return path
