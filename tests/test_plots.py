"""Figures for the reader: labelled axes with units, honest legends, notes in empty panels,
no backend switch (the Figure objects are inspected, not only the PNG files)."""

import dataclasses
import re

import matplotlib
import numpy as np
import pytest

from driftkf.correction import _plots
from driftkf.correction._pipeline import ChannelCorrection, CorrectionResult

UNIT = re.compile(r"[\[(][^\])]+[\])]")  # "time [s]", "Allan deviation (rad/s)"


def _channel(imu, axis, t, rng, *, observable=True, drift=2e-3):
    raw = np.sin(t) + drift + 1e-3 * rng.standard_normal(t.size)
    d = np.full(t.size, drift) if observable else np.zeros(t.size)
    s = np.full(t.size, 1e-4) if observable else np.full(t.size, np.nan)
    return ChannelCorrection(
        name=f"{imu}.Gyr{axis.upper()}",
        imu=imu,
        axis=axis,
        times=t,
        raw=raw,
        drift=d,
        drift_std=s,
        observable=observable,
    )


def _result(segments, *, allan=True, unobservable_z=False, missing_axis=False):
    rng = np.random.default_rng(3)
    t = np.arange(0, 200, 0.02)
    chans = [
        _channel("IMU[0]", ax, t, rng, observable=not (unobservable_z and ax == "z"))
        for ax in "xyz"
    ]
    chans += [_channel("IMU[1]", ax, t, rng) for ax in ("xy" if missing_axis else "xyz")]
    metrics = {"allan": {}}
    if allan:
        taus = [0.02, 0.04, 0.08]
        for c in chans[:-1]:  # the last channel has none: its panel must say why
            metrics["allan"][c.name] = {
                "tau_s": taus,
                "raw": [1e-3, 7e-4, 5e-4],
                "corrected": [1e-3, 7e-4, 4e-4],
            }
    warnings = [f"{chans[-1].name}: no Allan deviation metric: the segment is constant"]
    return CorrectionResult(
        "x/flight.bin",
        "0" * 64,
        "dataflash",
        "still",
        "test",
        None,
        chans,
        None,
        segments,
        {},
        metrics=metrics,
        warnings=warnings,
    )


FIGURES = [_plots.raw_vs_corrected_figure, _plots.drift_figure, _plots.allan_figure]


def _texts(ax):
    return [t.get_text() for t in ax.texts]


def _drawn_labels(ax):
    artists = list(ax.lines) + list(ax.collections) + list(ax.patches)
    return {a.get_label() for a in artists if not str(a.get_label()).startswith("_")}


@pytest.mark.parametrize("make", FIGURES)
@pytest.mark.parametrize("segments", [[], [(10.0, 60.0), (120.0, 180.0)]])
def test_every_axis_has_labels_with_units(make, segments):
    fig = make(_result(segments, unobservable_z=True, missing_axis=True))
    for ax in fig.axes:
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            assert UNIT.search(label), (ax.get_title(), label)
        for child in ax.child_axes:  # the deg/h axis of the drift panels
            assert UNIT.search(child.get_ylabel())


@pytest.mark.parametrize("make", FIGURES)
@pytest.mark.parametrize("segments", [[], [(10.0, 60.0)]])
def test_legends_name_only_what_is_drawn(make, segments):
    fig = make(_result(segments))
    n_legends = 0
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None:
            continue
        n_legends += 1
        names = [t.get_text() for t in legend.get_texts()]
        assert len(names) == len(set(names))
        assert set(names) == _drawn_labels(ax)  # all of what is drawn, and only that
    assert n_legends >= 1
    shaded = any("still segment" in _drawn_labels(ax) for ax in fig.axes)
    assert shaded == (bool(segments) and make is not _plots.allan_figure)
    title = fig.get_suptitle()
    assert "still segments shaded" not in title


def test_empty_panels_say_why():
    res = _result([(10.0, 60.0)], unobservable_z=True, missing_axis=True)
    fig = _plots.drift_figure(res)
    by_title = {ax.get_title(): ax for ax in fig.axes}
    assert any("not observable" in s for s in _texts(by_title["IMU[0].GyrZ: drift estimate"]))
    assert any("not logged" in s for s in _texts(by_title["IMU[1].z"]))
    res = _result([(10.0, 60.0)])
    fig = _plots.allan_figure(res)
    ax = {a.get_title(): a for a in fig.axes}["IMU[1].GyrZ"]
    assert not ax.lines and any("constant" in s for s in _texts(ax))


def test_zoom_shows_where_the_correction_is_visible():
    res = _result([])
    c = res.channels[0]
    # a quiet stretch where the drift stands out against the signal
    c.raw[(c.times >= 150) & (c.times < 170)] = 2e-3 + 1e-5 * np.arange(1000)
    t0, t1 = _plots.zoom_window(c)
    assert t0 >= 145 and t1 <= 175
    assert t1 - t0 == pytest.approx(_plots.ZOOM_SECONDS, abs=0.05)


def test_write_plots_without_a_backend_switch(tmp_path, monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("matplotlib.use called")

    monkeypatch.setattr(matplotlib, "use", refuse)
    written = _plots.write_plots(_result([(10.0, 60.0)]), tmp_path)
    assert sorted(written.values()) == sorted(_plots.PLOT_FILES.values())
    for name in written.values():
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
    # no Allan metric at all: no allan.png, the other two still
    (tmp_path / "b").mkdir()
    written = _plots.write_plots(_result([], allan=False), tmp_path / "b")
    assert "plot_allan" not in written


def test_evaluation_figures_have_units(tmp_path, monkeypatch):
    import driftkf
    from driftkf import plots

    figures = []
    monkeypatch.setattr(plots, "save_png", lambda fig, path, dpi=90: figures.append(fig))
    monkeypatch.setattr(matplotlib, "use", lambda *a, **k: pytest.fail("backend switched"))
    y = np.cumsum(np.random.default_rng(1).standard_normal(600)) * 1e-5
    ev = driftkf.evaluate(y, driftkf.ARIMADrift(order=(1, 1, 0)), horizon=5, fs=1.0, n_origins=5)
    plots.plot_evaluation(ev, y, str(tmp_path))
    assert len(figures) >= 4
    for fig in figures:
        for ax in fig.axes:
            assert UNIT.search(ax.get_xlabel()) and UNIT.search(ax.get_ylabel())


@pytest.mark.parametrize("dead", [False, True])
def test_plot_allan_labels_and_dead_axis_note(tmp_path, monkeypatch, dead):
    from driftkf import allan as allan_mod

    figures = []
    real_save = allan_mod.save_png
    monkeypatch.setattr(
        allan_mod, "save_png", lambda fig, path, dpi=90: (figures.append(fig), real_save(fig, path))
    )
    monkeypatch.setattr(matplotlib, "use", lambda *a, **k: pytest.fail("backend switched"))
    av = allan_mod.allan_variance(np.random.default_rng(0).standard_normal(4000) * 1e-3, 100.0)
    if dead:  # allan_variance refuses a constant record; a result with nothing to draw
        av = dataclasses.replace(av, avar=np.zeros_like(av.avar))
    allan_mod.plot_allan(
        av, tmp_path / "a.png", coefficients=None if dead else allan_mod.noise_coefficients(av)
    )
    (ax,) = figures[0].axes
    assert UNIT.search(ax.get_xlabel()) and UNIT.search(ax.get_ylabel())
    if dead:
        assert not ax.lines and any("constant" in s for s in _texts(ax))
    else:
        names = [t.get_text() for t in ax.get_legend().get_texts()]
        assert set(names) == _drawn_labels(ax)
    assert (tmp_path / "a.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("make", FIGURES)
@pytest.mark.parametrize("drift,std", [(2e-3, 1e-4), (-4.2418e-4, 3e-6)])
def test_fixed_layout_keeps_panels_apart_and_inside(make, drift, std):
    # the fixed layout reserves margins in inches: with long tick labels (-0.000424 and the
    # deg/h axis) a panel's drawn texts (title, labels, tick labels: its tight box) may not
    # run into another panel's or off the figure
    result = _result([(10.0, 60.0)])
    result.channels[:] = [
        dataclasses.replace(
            c, drift=np.full(c.times.size, drift), drift_std=np.full(c.times.size, std)
        )
        for c in result.channels
    ]
    fig = make(result)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    boxes = [ax.get_tightbbox(renderer) for ax in fig.axes if ax.get_visible()]
    title = fig._suptitle.get_window_extent(renderer)
    for i, box in enumerate(boxes):
        assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1
        assert fig.bbox.y0 <= box.y0 and box.y1 <= fig.bbox.y1
        assert not box.overlaps(title)
        for other in boxes[i + 1 :]:
            assert not box.overlaps(other), (box, other)


def _in_process(monkeypatch):
    monkeypatch.setattr(_plots, "_plot_workers", lambda n: 0)


@pytest.mark.skipif(_plots._plot_workers(3) == 0, reason="one core or no fork: no plot workers")
def test_plots_drawn_in_workers_are_the_plots_drawn_here(tmp_path, monkeypatch):
    result = _result([(10.0, 60.0)])
    calls = []
    (tmp_path / "w").mkdir()
    workers = _plots.write_plots(result, tmp_path / "w", on_start=lambda: calls.append(1))
    _in_process(monkeypatch)
    (tmp_path / "h").mkdir()
    here = _plots.write_plots(result, tmp_path / "h", on_start=lambda: calls.append(2))
    assert calls == [1, 2]  # once each, in workers or not
    assert workers == here
    for name in here.values():
        assert (tmp_path / "w" / name).read_bytes() == (tmp_path / "h" / name).read_bytes()


def test_a_plot_whose_worker_fails_is_drawn_here_and_raises_as_itself(tmp_path, monkeypatch):
    def broken(result):
        raise ValueError("no figure today")

    # in a forked worker (two cores) the error is a traceback string: drawn again here, the
    # ValueError itself reaches the caller; with one core it is drawn here at once
    monkeypatch.setattr(_plots, "drift_figure", broken)
    calls = []
    with pytest.raises(ValueError, match="no figure today"):
        _plots.write_plots(_result([]), tmp_path, on_start=lambda: calls.append(1))
    assert calls == [1]
