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
    "import_matplotlib",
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


# The fixed layout's margins, inches: room for the labels of this package's conventions
# (panel titles 9 pt, axis labels 8 pt, tick labels 7 pt, figure titles 11 pt).
_LEFT_IN = 0.9  # tick labels such as -0.000424 and the y label
_RIGHT_IN = 0.2
_RIGHT_AXIS_IN = 0.75  # a secondary y axis (deg/h) with its label
_BOTTOM_IN = 0.5  # tick labels and the x label
_ROW_GAP_IN = 0.75  # the x label of one row and the panel title of the next
_PANEL_TITLE_IN = 0.3
_TITLE_LINE_IN = 0.22
_PAD_IN = 0.1


def import_matplotlib() -> None:
    """Import what :func:`new_figure` needs (0.5-1 s): matplotlib is imported only when a
    figure is made, and a command that will make some can import it while it waits for
    something else (:func:`driftkf._background_compile.start`)."""
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401


def new_figure(
    nrows=1,
    ncols=1,
    *,
    width=9.0,
    row_height=3.0,
    sharex=False,
    title=None,
    layout="constrained",
    right_axis=False,
):
    """A Figure with an Agg canvas and a grid of axes.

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
    layout : {"constrained", "fixed"}
        ``"constrained"``: matplotlib's constrained layout keeps the titles, tick and axis
        labels apart whatever they hold, by measuring every text at each draw. ``"fixed"``:
        margins and gaps of a fixed size in inches, room for the labels of this package's
        conventions; it costs nothing at draw time, where the constrained layout is half of
        the time of saving a figure of many panels (the 18 of a two-IMU correction).
    right_axis : bool
        With ``layout="fixed"``: leave room right of every column for a secondary y axis.

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : ndarray of Axes, shape (nrows, ncols)
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if layout not in ("constrained", "fixed"):
        raise ValueError(f"layout must be 'constrained' or 'fixed', not {layout!r}")
    if layout == "constrained":
        fig = Figure(
            figsize=(width, row_height * nrows + (0.5 if title else 0.2)), layout="constrained"
        )
    else:
        title_lines = title.count("\n") + 1 if title else 0
        top = _PAD_IN + title_lines * _TITLE_LINE_IN + _PANEL_TITLE_IN
        height = row_height * nrows + top - _PANEL_TITLE_IN + _PAD_IN
        fig = Figure(figsize=(width, height))
        _fixed_grid(fig, nrows, ncols, top, _RIGHT_AXIS_IN if right_axis else _RIGHT_IN)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=sharex)
    if title and layout == "constrained":
        fig.suptitle(title, fontsize=11)  # placed by the layout
    elif title:
        fig.suptitle(title, fontsize=11, y=1 - _PAD_IN / fig.get_figheight(), va="top")
    return fig, axes


def _fixed_grid(fig, nrows, ncols, top, right):
    """Place the subplot grid with margins and gaps given in inches (``top``, ``right``;
    the rest are the module's constants): ``subplots_adjust`` wants fractions of the figure
    and, for the gaps, of the average panel."""
    width, height = fig.get_size_inches()
    col_gap = _LEFT_IN + right
    panel_w = (width - col_gap * ncols) / ncols
    panel_h = (height - top - _BOTTOM_IN - (nrows - 1) * _ROW_GAP_IN) / nrows
    if panel_w <= 0 or panel_h <= 0:
        raise ValueError(
            f"a {width:g} x {height:g} in figure has no room for {nrows}x{ncols} panels"
        )
    fig.subplots_adjust(
        left=_LEFT_IN / width,
        right=1 - right / width,
        bottom=_BOTTOM_IN / height,
        top=1 - top / height,
        wspace=col_gap / panel_w,
        hspace=_ROW_GAP_IN / panel_h,
    )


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
