"""Issue 18 (memory): the corrected DataFlash copy is patched in place without holding the
log, the time grid gives what it gave before its arrays were made in place, and the plots'
envelopes hold every excursion of the series."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from driftkf._errors import LogError, OutputExistsError
from driftkf.correction import _plots
from driftkf.correction._timegrid import MIN_MISSING_BUDGET, _bound_gaps, place_on_grid
from driftkf.logio import decode_dataflash, rewrite_dataflash
from driftkf.logio._dataflash import write_patched_copy
from driftkf.logio._timestamps import repair_timestamps

SRC = os.path.join(os.path.dirname(__file__), "..", "src")


# ------------------------------------------------------------------------------ time grid


def _reference_slots(t, dt, max_gap_steps=100_000, missing_budget=None):
    """place_on_grid's slots, jitter and counts as main computed them before issue 18 (one
    temporary per expression; kept here as the reference of the in-place version)."""
    n = t.size
    n_back = int(np.count_nonzero(np.diff(t) < 0))
    t, n_repaired = repair_timestamps(t, dt)
    d = np.diff(t)
    n_dup = int(np.count_nonzero(d == 0))
    natural_steps = np.maximum(np.rint(d / dt), 1.0)
    n_clamped = int(np.count_nonzero(natural_steps > max_gap_steps + 1))
    steps = np.minimum(natural_steps, max_gap_steps + 1).astype(np.int64)
    budget = max(n, MIN_MISSING_BUDGET) if missing_budget is None else int(missing_budget)
    gap_steps, n_bounded = _bound_gaps(steps - 1, budget)
    steps = gap_steps + 1
    n_jumps = int(np.count_nonzero(steps < natural_steps))
    slots = np.zeros(n, dtype=np.int64)
    np.cumsum(steps, out=slots[1:])
    ideal = np.empty(n)
    ideal[0] = 0.0
    ideal[1:] = (t[1:] - t[0]) / dt
    natural = np.abs(ideal - slots) < 0.5
    jitter = float(np.max(np.abs(ideal - slots)[natural]) * dt) if natural.any() else 0.0
    counts = {
        "gaps": int(np.count_nonzero(gap_steps)),
        "missing_steps": int(gap_steps.sum()),
        "duplicates": n_dup,
        "backwards": n_back,
        "repaired": n_repaired,
        "clock_resets": int(np.count_nonzero(d < 0)),
        "jumps": n_jumps,
        "clamped_gaps": n_clamped,
        "max_jitter_s": jitter,
    }
    return slots, t, counts, n_bounded


def _messy_times(rng, n, dt):
    """Jitter, gaps, duplicates, a zeroed stamp, a spike and a clock reset."""
    t = np.arange(n) * dt + rng.uniform(-0.3, 0.3, n) * dt
    t[n // 5 :] += 37 * dt  # a gap
    t[n // 3 :] += 2_000 * dt  # a long one
    t[n // 2] = t[n // 2 - 1]  # a duplicate
    t[n // 2 + 10] = 0.0  # a zeroed stamp
    t[n // 2 + 20] += 50.0  # a spike forward and back
    t[(3 * n) // 4 :] -= t[(3 * n) // 4] - 1.0  # a clock reset: the times start again
    return t


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("max_gap_steps", [100_000, 500])
def test_time_grid_equals_the_previous_computation(seed, max_gap_steps):
    rng = np.random.default_rng(seed)
    dt = 0.0025
    t = _messy_times(rng, 20_000, dt)
    g = place_on_grid(t, dt, max_gap_steps=max_gap_steps, missing_budget=3_000)
    slots, fixed, counts, n_bounded = _reference_slots(t, dt, max_gap_steps, 3_000)
    assert counts["backwards"] > 0 and counts["repaired"] > 0 and counts["gaps"] > 0
    assert_array_equal(g.slots, slots)
    assert_array_equal(g.times, fixed)
    assert g.n_grid == slots[-1] + 1
    for key, value in counts.items():
        assert g.report[key] == value, key
    assert any("clock jumps" in w for w in g.warnings) == (n_bounded > 0)


def test_time_grid_of_clean_times_keeps_the_logged_array():
    t = np.arange(10_000) * 0.01
    g = place_on_grid(t)
    assert g.times is t  # nothing repaired: no copy of the times
    assert_array_equal(g.slots, np.arange(10_000))


# --------------------------------------------------------------------- corrected DataFlash


def _imu_log(path, seconds, rate=400.0):
    """A two-IMU DataFlash log written by driftkf's own writer (IMU, ATT)."""
    from driftkf.logio._writer import write_dataflash

    rng = np.random.default_rng(7)
    n = int(seconds * rate)
    t = np.arange(n) / rate
    imus = [
        {
            "t": t,
            "gyro": rng.normal(0.0, 0.02, (n, 3)) + 0.001 * (k + 1),
            "accel": rng.normal(0.0, 0.1, (n, 3)) + [0.0, 0.0, -9.81],
        }
        for k in range(2)
    ]
    write_dataflash(path, imus=imus)
    return path


def test_write_patched_copy_equals_rewrite_dataflash(tmp_path):
    src = _imu_log(tmp_path / "in.bin", 30)
    log = decode_dataflash(src)
    imu = log.messages("IMU")
    inst = imu["I"]
    new = {c: imu[c].astype(np.float64) - 0.01 * (1 + inst) for c in ("GyrX", "GyrZ")}
    whole = rewrite_dataflash(src, tmp_path / "whole.bin", {("IMU", c): v for c, v in new.items()})
    per_channel = [
        (("IMU", c), np.flatnonzero(inst == k), new[c][inst == k]) for c in new for k in (0, 1)
    ]
    write_patched_copy(log, tmp_path / "patched.bin", iter(per_channel))
    a = np.fromfile(whole, np.uint8)
    b = np.fromfile(tmp_path / "patched.bin", np.uint8)
    assert_array_equal(a, b)
    back = decode_dataflash(tmp_path / "patched.bin").messages("IMU")
    assert_array_equal(back["GyrX"], new["GyrX"].astype(np.float32))
    assert_array_equal(back["GyrY"], imu["GyrY"])


def test_rewrite_refuses_an_output_that_links_to_the_input(tmp_path):
    src = _imu_log(tmp_path / "in.bin", 2)
    before = src.read_bytes()
    gx = decode_dataflash(src).messages("IMU")["GyrX"].astype(np.float64) + 1.0
    link = tmp_path / "link.bin"
    link.symlink_to(src)
    hard = tmp_path / "hard.bin"
    os.link(src, hard)
    for out in (link, hard, tmp_path / "sub" / ".." / "in.bin"):
        with pytest.raises(LogError, match="must not be the input"):
            rewrite_dataflash(src, out, {("IMU", "GyrX"): gx}, force=True)
    assert src.read_bytes() == before and link.is_symlink()
    # a link to some other file is an existing output like any other (_output's rule)
    other = tmp_path / "other.bin"
    other.write_bytes(b"x")
    link2 = tmp_path / "link2.bin"
    link2.symlink_to(other)
    with pytest.raises(OutputExistsError):
        rewrite_dataflash(src, link2, {("IMU", "GyrX"): gx})
    rewrite_dataflash(src, link2, {("IMU", "GyrX"): gx}, force=True)
    assert (
        not link2.is_symlink() and other.read_bytes() == b"x"
    )  # the link replaced, not its target
    assert_array_equal(decode_dataflash(link2).messages("IMU")["GyrX"], gx.astype(np.float32))


def test_a_failed_patch_leaves_no_output(tmp_path):
    src = _imu_log(tmp_path / "in.bin", 2)
    log = decode_dataflash(src)
    n = log.counts["IMU"]

    def patches():
        yield ("IMU", "GyrX"), None, np.zeros(n)
        yield ("IMU", "Nope"), None, np.zeros(n)  # fails after the first patch was written

    with pytest.raises(LogError, match="Nope"):
        write_patched_copy(log, tmp_path / "out.bin", patches())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.bin"]


_RLIMIT_SCRIPT = textwrap.dedent(
    """
    import resource, sys
    import numpy as np
    from driftkf.logio import decode_dataflash, rewrite_dataflash
    from driftkf.logio._dataflash import write_patched_copy

    src, dst, mode = sys.argv[1], sys.argv[2], sys.argv[3]
    log = decode_dataflash(src)
    imu = log.messages("IMU")
    rows = [np.flatnonzero(imu["I"] == k) for k in (0, 1)]
    values = [imu["GyrX"][r].astype(np.float64) + 0.5 for r in rows]
    del imu
    log._cache.clear()
    # from here on: the address space may grow by less than the log's size
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    used = int(open("/proc/self/statm").read().split()[0]) * resource.getpagesize()
    resource.setrlimit(resource.RLIMIT_AS, (used + int(sys.argv[4]), hard))
    if mode == "patched":
        write_patched_copy(log, dst, [(("IMU", "GyrX"), r, v) for r, v in zip(rows, values)])
    else:  # what rewrite_dataflash did before: the whole log and its copy in memory
        out = np.array(log._data, copy=True)
        open(dst, "wb").write(out.tobytes())
    print("written")
    """
)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_AS and /proc: Linux")
def test_the_patched_copy_never_holds_the_log_in_memory(tmp_path):
    """Under an address-space limit below the log's size, the patched copy is written; a
    copy held in memory (the old way) is refused by the same limit: the test can fail."""
    src = _imu_log(tmp_path / "in.bin", 1000)  # ~44 MB
    size = os.path.getsize(src)
    limit = size // 2
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    runs = {}
    for mode in ("patched", "in_memory"):
        dst = tmp_path / f"{mode}.bin"
        runs[mode] = subprocess.run(
            [sys.executable, "-c", _RLIMIT_SCRIPT, str(src), str(dst), mode, str(limit)],
            env=env,
            capture_output=True,
            text=True,
        )
    assert runs["patched"].returncode == 0, runs["patched"].stderr
    assert runs["in_memory"].returncode != 0 and "MemoryError" in runs["in_memory"].stderr
    log = decode_dataflash(tmp_path / "patched.bin")
    ref = decode_dataflash(src)
    assert_array_equal(
        log.messages("IMU")["GyrX"], (ref.messages("IMU")["GyrX"] + 0.5).astype(np.float32)
    )


# ----------------------------------------------------------------------------- envelopes


def test_envelope_holds_every_excursion_of_the_series():
    rng = np.random.default_rng(5)
    n = 1_000_003  # not a multiple of the bin length: the last bin is short
    t = np.arange(n) * 0.0025
    y = rng.normal(0.0, 1.0, n)
    y[123_457] = 40.0  # a spike a stride decimation would drop
    y[999_999] = -50.0
    y[500_000:500_010] = np.nan
    k = _plots.bin_length(n)
    assert k > 1 and -(-n // k) <= _plots.PLOT_BINS
    x, lo, hi = _plots._envelope(t, k, lambda a, b: (y[a:b],))
    assert x.size == lo[0].size == hi[0].size == -(-n // k)
    assert hi[0].max() == 40.0 and lo[0].min() == -50.0
    for j in rng.integers(0, x.size, 50):  # each bin: the min and max of its own samples
        seg = y[j * k : (j + 1) * k]
        assert lo[0][j] == np.nanmin(seg) and hi[0][j] == np.nanmax(seg)
    assert_array_equal(x, t[::k])
    assert _plots.bin_length(_plots.PLOT_BINS) == 1  # short series: every sample drawn


def _one_channel_result(n):
    from driftkf.correction._pipeline import ChannelCorrection, CorrectionResult

    t = np.arange(n) * 0.0025
    c = ChannelCorrection("IMU[0].GyrX", "IMU[0]", "x", t, np.sin(t), 0 * t + 1e-3, 0 * t + 1e-4)
    return CorrectionResult("f.bin", "0" * 64, "dataflash", "still", "", None, [c], None, [], {})


def test_figure_title_says_how_long_series_are_drawn():
    n = 50_000
    k = _plots.bin_length(n)
    assert k > 1
    for make in (_plots.raw_vs_corrected_figure, _plots.drift_figure):
        assert f"min/max envelope of {k}-sample bins" in make(_one_channel_result(n)).get_suptitle()
        assert "envelope" not in make(_one_channel_result(1_000)).get_suptitle()


def test_a_log_shorter_than_the_moving_mean_is_drawn():
    """0.25 s at 400 Hz: the 1 s moving mean of the zoom is cut to the samples there are
    (np.convolve's "same" mode gave 400 values for 100 samples: matplotlib refused them)."""
    fig = _plots.raw_vs_corrected_figure(_one_channel_result(100))
    zoom = fig.axes[2]
    assert all(np.size(line.get_xdata()) == np.size(line.get_ydata()) for line in zoom.lines)
