"""Figures without pyplot: one place that makes, annotates and saves matplotlib figures.

Every plot of driftkf is drawn by functions that take an ``ax`` and is put
on a :class:`matplotlib.figure.Figure` made here, with its own
:class:`~matplotlib.backends.backend_agg.FigureCanvasAgg`. No backend is
ever switched (``matplotlib.use``) and no pyplot state is touched, so
importing or calling driftkf leaves a user's interactive matplotlib session
as it was, and figures are freed with their last reference (no
``plt.close`` to forget).

Conventions the tests check: every axis has an x and a y label with its
unit in brackets (``"time [s]"``); a legend names only what is drawn; a panel
with nothing to draw says why (:func:`note_empty`).
"""

from __future__ import annotations

import io
import os

__all__ = [
    "new_figure",
    "save_png",
    "png_bytes",
    "note_empty",
    "legend_drawn",
    "decimate",
    "STILL_COLOR",
]

#: Colour of shaded still segments.
STILL_COLOR = "0.88"

# Plot at most this many points per line: a 1-hour 400 Hz log would
# otherwise make matplotlib draw 1.4 million points per axis.
_MAX_POINTS = 4_000


def new_figure(nrows=1, ncols=1, *, width=9.0, row_height=3.0, sharex=False, title=None):
    """A Figure with an Agg canvas and a grid of axes (constrained layout).

    The constrained layout keeps the figure title, panel titles, tick and
    axis labels apart whatever the number of rows.

    Parameters
    ----------
    nrows, ncols : int
    width : float
        Figure width in inches.
    row_height : float
        Height of one row of panels, inches.
    sharex : bool or str
        As for :meth:`matplotlib.figure.Figure.subplots`.
    title : str, optional
        Figure title (``suptitle``).

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : ndarray of Axes, shape (nrows, ncols)
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(
        figsize=(width, row_height * nrows + (0.5 if title else 0.2)), layout="constrained"
    )
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=sharex)
    if title:
        fig.suptitle(title, fontsize=11)
    return fig, axes


def png_bytes(fig, *, dpi=90):
    """The figure as PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def save_png(fig, path, *, dpi=90):
    """Write the figure as PNG to ``path`` (a file inside a folder being written atomically,
    or a temporary name from :func:`driftkf._output.atomic_path`)."""
    fig.savefig(os.fspath(path), format="png", dpi=dpi)


def note_empty(ax, text):
    """Say in the panel why it is empty (instead of a blank or hidden panel)."""
    ax.text(
        0.5,
        0.5,
        text,
        transform=ax.transAxes,
        ha="center",
        va="center",
        fontsize=8,
        color="0.3",
        wrap=True,
    )


def legend_drawn(ax, **kwargs):
    """A legend of the labelled artists drawn on ``ax`` (none when nothing is labelled).

    Labels are deduplicated (one entry for several shaded still segments).
    """
    handles, labels = ax.get_legend_handles_labels()
    seen = {}
    for h, lab in zip(handles, labels, strict=True):
        seen.setdefault(lab, h)
    if seen:
        ax.legend(list(seen.values()), list(seen), fontsize=7, **kwargs)


def decimate(t, *ys, max_points=_MAX_POINTS):
    """Every k-th sample so that at most about ``max_points`` are drawn."""
    step = max(1, len(t) // max_points)
    return (t[::step],) + tuple(y[::step] for y in ys)
