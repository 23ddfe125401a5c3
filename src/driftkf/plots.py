"""Paper-like figures of a drift evaluation (PNG files, drawn with :mod:`driftkf._figures`:
no pyplot, no backend switch).

Figures: the raw series, its differences, forecasts against the measured drift
from one origin, the forecast error by step, and the wavelet parts.
"""

from __future__ import annotations

import os

import numpy as np

from ._figures import new_figure, save_png
from .evaluation import protocol_label

__all__ = ["plot_evaluation", "FIGURES"]

#: File names written by :func:`plot_evaluation`.
FIGURES = (
    "raw_series.png",
    "differenced_series.png",
    "forecast_vs_measured.png",
    "forecast_error.png",
    "wavelet_parts.png",
)


def _save(fig, directory, name):
    save_png(fig, os.path.join(directory, name), dpi=110)


def _one_axes(height):
    fig, axes = new_figure(1, 1, width=9, row_height=height)
    return fig, axes[0, 0]


def _series_figure(t, values, title, ylabel):
    fig, ax = _one_axes(3.2)
    ax.plot(t, values, lw=0.6)
    ax.set(title=title, xlabel="time [s]", ylabel=ylabel)
    ax.grid(alpha=0.3)
    return fig


def plot_evaluation(evaluation, y, directory, *, title="", wavelet_model=None):
    """Write the figures of :data:`FIGURES` into ``directory`` (which must exist).

    Parameters
    ----------
    evaluation : Evaluation
    y : ndarray, shape (n,)
        The evaluated series, rad/s at step ``evaluation.dt``.
    directory : str
    title : str
        Prefix of every figure title (e.g. the input file and column).
    wavelet_model : WaveletARDrift, optional
        Its decomposition of the fit part is drawn; skipped (no file) without one.

    Returns
    -------
    list of str
        Paths written.
    """
    dt = evaluation.dt
    t = np.arange(y.size) * dt
    prefix = f"{title}: " if title else ""
    written = []

    fig = _series_figure(t, y, f"{prefix}gyro drift (step {dt:g} s)", "rate [rad/s]")
    ax = fig.axes[0]
    ax.axvline(evaluation.n_fit * dt, color="k", ls="--", lw=0.8, label="end of fit part")
    ax.legend(loc="best", fontsize=8)
    _save(fig, directory, FIGURES[0])
    fig = _series_figure(t[1:], np.diff(y), f"{prefix}first differences", "rate change [rad/s]")
    _save(fig, directory, FIGURES[1])

    # forecasts from the last origin, as the paper's 10-step forecast figure
    o = int(evaluation.origins[-1])
    h = evaluation.horizon
    back = min(o + 1, 5 * h)
    fig, ax = _one_axes(4)
    idx = np.arange(o + 1 - back, o + 1 + h)
    ax.plot(idx * dt, y[idx], "k.-", lw=0.8, label="measured")
    steps = (o + 1 + np.arange(h)) * dt
    for (name, protocol), f in evaluation.forecasts.items():
        ax.plot(steps, f[-1], marker="o", ms=3, lw=1, label=f"{name} ({protocol_label(protocol)})")
    ax.axvline(o * dt, color="grey", ls=":", lw=0.8)
    ax.set(
        title=f"{prefix}{h}-step forecasts from t = {o * dt:g} s",
        xlabel="time [s]",
        ylabel="rate [rad/s]",
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    _save(fig, directory, FIGURES[2])

    fig, ax = _one_axes(4)
    k = np.arange(1, h + 1)
    for r in evaluation.results:
        ax.plot(
            k * dt,
            r["rmse_by_step"],
            marker="o",
            ms=3,
            label=f"{r['method']} ({protocol_label(r['protocol'])}): {r['rmse']:.3g}",
        )
    ax.set(
        title=f"{prefix}forecast error RMSE by lead time over {evaluation.origins.size} origins",
        xlabel="lead time [s]",
        ylabel="RMSE [rad/s]",
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    _save(fig, directory, FIGURES[3])
    written += [os.path.join(directory, f) for f in FIGURES[:4]]

    if wavelet_model is not None:
        fit = y[: evaluation.n_fit]
        parts = wavelet_model.decompose(fit)
        names = wavelet_model.part_names_
        fig, axes = new_figure(len(parts) + 1, 1, width=9, row_height=1.6, sharex=True)
        axes = axes[:, 0]
        tf = t[: fit.size]
        axes[0].plot(tf, fit, lw=0.6, color="k")
        axes[0].set_ylabel("x [rad/s]")
        for ax, name, part in zip(axes[1:], names, parts, strict=True):
            ax.plot(tf, part, lw=0.6)
            ax.set_ylabel(f"{name} [rad/s]")
        axes[0].set_title(
            f"{prefix}{wavelet_model.wavelet} decomposition, {wavelet_model.level} "
            "levels, of the fit part (x = d1 + ... + a)"
        )
        for ax in axes:  # every panel says its time unit (shared axis: one tick labels row)
            ax.set_xlabel("time [s]")
        _save(fig, directory, FIGURES[4])
        written.append(os.path.join(directory, FIGURES[4]))
    return written
