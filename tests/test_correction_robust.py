"""Log correction on valid input that used to fail, and on damaged logs (issue 17).

- ``--fit arima`` / ``--fit wavelet-ar``, smoothed and causal, on every real log whose still
  segment is long enough (the RTS smoother on ARIMA companions, whose predicted covariance is
  singular; the model step against the log step under timestamp jitter), else a one-line error
  naming the samples needed and available; and on simulated logs with a 0.9999-root AR drift.
- Corrupt timestamps (zeroed stamps, a clock jump) are repaired or bounded: the filter grid of
  the damaged log is the size of the clean log's, and summary.json counts them.
- NaN/inf gyro samples are missing measurements: counted, never NaN drift, the corrected value
  of such a sample is the logged one.
- Garbage with fake headers (phantom 1-5 sample IMU streams) is reported and skipped.

Simulated logs are written with the project's own DataFlash writer from driftkf.simulation
(as logs/generate_demo_log.py does); damage is applied to the bytes afterwards, found by a
test-local walk over the messages by their FMT lengths.
"""

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from driftkf import simulation as sim
from driftkf._errors import DriftKFError
from driftkf.correction import correct_log, write_correction
from driftkf.correction._log_fit import MIN_SAMPLES
from driftkf.correction._timegrid import MIN_MISSING_BUDGET, place_on_grid
from driftkf.logio import read_log, write_dataflash
from driftkf.logio._timestamps import repair_timestamps

FS = 25.0
GM_DRIFT = [{"kind": "gauss_markov", "sigma": 3e-4, "tau": 60.0}]


# ----------------------------------------------------------------------------- helpers


def message_offsets(data, name):
    """Byte offsets of every ``name`` message of a DataFlash log, walking by FMT lengths."""
    lengths, names, out, i = {128: 89}, {128: "FMT"}, [], 0
    while i + 3 <= len(data):
        assert data[i] == 0xA3 and data[i + 1] == 0x95, f"lost sync at byte {i}"
        typ = data[i + 2]
        if typ == 128:
            lengths[data[i + 3]] = data[i + 4]
            names[data[i + 3]] = data[i + 5 : i + 9].rstrip(b"\0").decode()
        if names[typ] == name:
            out.append(i)
        i += lengths[typ]
    return out


def sim_log(path, *, seed=0, drift=GM_DRIFT, still=200.0, flight=120.0, n_imus=1, nan=0):
    """A simulated log: ``still`` s on the ground, then a flight; ATT at 5 Hz. ``nan`` gyro
    samples of IMU 0 are set non-finite (half NaN on x, half +inf on y). Returns
    (simulations, indices of the non-finite samples)."""
    runs = []
    for k in range(n_imus):
        spec = {
            "seed": seed + k,
            "duration": flight,
            "sensor": {
                "fs": FS,
                "noise_density": sim.noise_density(0.3, "deg/sqrt(h)"),
                "accel_noise": 0.03,
            },
            "calibration": {"duration": still},
            "motion": {"kind": "flight", "start": 0.0, "turns": 2, "hover": 10.0, "yaw": 0.3},
            "drift": drift,
            "reference": {"kind": "heading", "sigma": np.radians(0.5)},
            "outage": [],
        }
        runs.append(sim.simulate(spec))
    t = runs[0].t + 5.0
    bad = np.sort(np.random.default_rng(seed + 7).choice(t.size, nan, replace=False))
    imus = []
    for k, r in enumerate(runs):
        g = r.gyro.copy()
        if k == 0 and nan:
            g[bad[: nan // 2], 0] = np.nan
            g[bad[nan // 2 :], 1] = np.inf
        imus.append({"t": t, "gyro": g, "accel": r.accel})
    step = int(FS / 5)
    eul = np.degrees(runs[0].attitude_true[::step].as_euler("ZYX"))
    att = {"t": t[::step], "roll": eul[:, 2], "pitch": eul[:, 1], "yaw": eul[:, 0]}
    write_dataflash(path, imus, attitude=att, force=True)
    return runs, bad


def damage_timestamps(src, dst, how, count=300, seed=11):
    """Copy of ``src`` with IMU TimeUS fields damaged: ``zero`` sets ``count`` random ones to
    0; ``jump`` adds 10^6 s to every IMU stamp from the middle on (a clock jump)."""
    data = bytearray(src.read_bytes())
    offs = message_offsets(bytes(data), "IMU")
    if how == "zero":
        for i in np.random.default_rng(seed).choice(len(offs), count, replace=False):
            data[offs[i] + 3 : offs[i] + 11] = bytes(8)  # TimeUS: uint64 after the header
    else:
        for o in offs[len(offs) // 2 :]:
            us = int.from_bytes(data[o + 3 : o + 11], "little") + 10**12
            data[o + 3 : o + 11] = us.to_bytes(8, "little")
    dst.write_bytes(bytes(data))
    return dst


def summary_of(result, outdir):
    write_correction(result, outdir, plots=False)
    return json.loads((outdir / "summary.json").read_text())


def still_rms_ratio(result, runs):
    """Per channel: RMS(drift - true drift) / RMS(true drift) on the still samples."""
    out = {}
    for c in result.channels:
        truth = runs[int(c.imu[-2]) if "[" in c.imu else 0].drift_true[:, "xyz".index(c.axis)]
        still = np.zeros(c.times.shape, bool)
        for a, b in result.still_segments:
            still |= (c.times >= a) & (c.times <= b)
        out[c.name] = np.sqrt(np.mean((c.drift - truth)[still] ** 2)) / np.sqrt(
            np.mean(truth[still] ** 2)
        )
    return out


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """A clean simulated log, its simulations and its still-mode correction."""
    path = tmp_path_factory.mktemp("clean") / "clean.bin"
    runs, _ = sim_log(path)
    return path, runs, correct_log(path)


# ------------------------------------------------- ARIMA / wavelet-AR on the real logs


def _longest_still_samples(path):
    """Samples of the first gyro channel in the longest still segment (None: no segment),
    counted independently of the fit code."""
    from driftkf.correction._log_input import load_log_input

    log = load_log_input(path)
    if not log.still_segments:
        return None
    a, b = max(log.still_segments, key=lambda s: s[1] - s[0])
    ch = log.imus[0].gyro[0]
    return int(np.count_nonzero((ch.times >= a) & (ch.times <= b) & np.isfinite(ch.values)))


def _real_logs(real_data):
    out = []
    for p in sorted((real_data / "logs").iterdir()):
        try:
            read_log(p)
        except DriftKFError:
            continue
        out.append(p)
    return out


@pytest.mark.real_data
@pytest.mark.parametrize("method", ["arima", "wavelet-ar"])
def test_fit_methods_run_on_every_real_log_long_enough(real_data, method):
    """Success (smoothed and causal, finite drift everywhere) wherever the longest still
    segment has the samples the method needs; a ModelError naming both numbers elsewhere."""
    need = MIN_SAMPLES[method]
    succeeded = []
    for p in _real_logs(real_data):
        try:
            have = _longest_still_samples(p)
        except DriftKFError:
            have = None
        for causal in (False, True):
            if have is not None and have >= need:
                r = correct_log(p, fit=method, causal=causal)
                for c in r.channels:
                    assert np.isfinite(c.drift).all(), (p.name, c.name)
                    if c.observable:
                        assert np.isfinite(c.drift_std).all(), (p.name, c.name)
                    assert c.step["estimate"] == ("filter" if causal else "smoother")
                succeeded.append((p.name, causal))
            else:
                # still segments only (--source still): below the method's minimum the offset
                # model is fitted instead, saying both numbers; with no segment long enough
                # even for that (or none), a one-line error naming them
                try:
                    r = correct_log(p, fit=method, causal=causal, source="still")
                except DriftKFError as exc:
                    msg = str(exc)
                    assert "\n" not in msg
                    if have is not None:
                        assert f"has {have} samples" in msg and "needs at least" in msg, msg
                    else:
                        assert "no still segment" in msg, msg
                else:
                    note = next(w for w in r.warnings if "offset model" in w)
                    assert f"has {have} samples" in note and f"needs at least {need}" in note
                    assert r.source["source"] == "still"
    # the logs this is about: 10 Hz+ bins and tlogs with enough still data
    assert len(succeeded) >= (16 if method == "arima" else 6), succeeded


@pytest.mark.real_data
def test_correct_cli_fit_arima_on_a_real_log(real_data, run_cli, tmp_path):
    log = real_data / "logs" / "bruno_2021-12-08_15-42-00.bin"  # the step-jitter log
    code, _, err = run_cli(
        "correct", log, "--fit", "arima", "-o", tmp_path / "o", "--quiet", "--no-plots"
    )
    assert code == 0, err
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    steps = {c["step"]["estimate"] for c in summary["channels"].values()}
    assert steps == {"smoother"}
    code, _, err = run_cli(
        "correct",
        log,
        "--fit",
        "wavelet-ar",
        "-o",
        tmp_path / "w",
        "--quiet",
        "--no-plots",
        "--causal",
    )
    assert code == 0, err


@pytest.mark.real_data
def test_wavelet_ar_on_a_short_segment_says_what_was_used_instead(real_data, run_cli, tmp_path):
    """A still segment too short for wavelet-ar: correct uses what remains possible and
    says so, naming the samples: in flight by default (wavelet-ar cannot be fitted there:
    gm), the offset model on the segment with --source still."""
    import json

    log = real_data / "logs" / "ardusub_small.BIN"
    have = _longest_still_samples(log)
    assert have < MIN_SAMPLES["wavelet-ar"]
    code, out, err = run_cli(
        "correct", log, "--fit", "wavelet-ar", "-o", tmp_path / "o", "--quiet", "--no-plots"
    )
    assert code == 0, err
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["source"]["source"] == "inflight"
    why = s["source"]["tried"][0]["why"]
    assert f"has {have} samples" in why and "needs at least 640" in why
    assert any("wavelet-ar cannot be fitted in flight" in w for w in s["warnings"])
    code, out, err = run_cli(
        "correct",
        log,
        "--fit",
        "wavelet-ar",
        "--source",
        "still",
        "-o",
        tmp_path / "s",
        "--quiet",
        "--no-plots",
    )
    assert code == 0, err
    s = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert s["source"]["source"] == "still"
    assert (
        f"has {have} samples" in s["source"]["reason"] and "offset model" in s["source"]["reason"]
    )


# ---------------------------------------------------------- a 0.9999-root AR drift


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_near_unit_root_arima_log_is_corrected_smoothed_and_causal(tmp_path, seed):
    drift = [
        {"kind": "arima", "ar": [0.9999], "d": 0, "sigma": [2e-5, 3e-5, 1.5e-5], "step": 1.0 / FS}
    ]
    path = tmp_path / "ar.bin"
    runs, _ = sim_log(path, seed=seed, drift=drift)
    for method in ("arima", "wavelet-ar"):
        ratios = {}
        for causal in (False, True):
            r = correct_log(path, fit=method, causal=causal, reference="none")
            assert all(
                np.isfinite(c.drift).all() and np.isfinite(c.drift_std).all() for c in r.channels
            )
            ratios[causal] = still_rms_ratio(r, runs)
            # on still segments the estimate follows the true drift (error < 60 % of its size)
            assert max(ratios[causal].values()) < 0.6, (method, causal, ratios[causal])
        # the smoother uses the samples after each one too: never worse than the filter
        for name in ratios[False]:
            assert ratios[False][name] <= ratios[True][name] * 1.01, (method, name, ratios)


def test_model_from_one_log_runs_on_a_jittered_log(tmp_path):
    """A model fitted at one step runs on a log whose median step differs by 0.03 %
    (timestamp jitter, within the 1 % tolerance), and the plan says so; 5 % is refused."""
    from driftkf._errors import StepError
    from driftkf.correction._drift_filter import (
        STEP_RTOL,
        attitude_filter_model,
        drift_at_log_step,
    )
    from driftkf.models import ARIMADrift

    rng = np.random.default_rng(0)
    y = np.cumsum(rng.normal(size=3000)) * 1e-5 + rng.normal(size=3000) * 1e-4
    ss = ARIMADrift().fit(y, FS).state_space()
    dt_log = ss.dt * 1.0003
    drift, how = drift_at_log_step(ss, dt_log)
    model, index = attitude_filter_model(drift, dt_log, 1e-6, 1e-10, 1e-6)
    assert "tolerance" in how and index.dt == dt_log
    assert_allclose(drift.F, ss.F, rtol=0)
    assert_allclose(model.F[0][1:, 1:], ss.F, rtol=0)
    held, how = drift_at_log_step(ss, ss.dt / 2 * 1.002)  # 2 log steps per model step
    model, _ = attitude_filter_model(held, ss.dt / 2 * 1.002, 1e-6, 1e-10, 1e-6)
    assert model.F.shape[0] == 2 and "hold" in how
    assert STEP_RTOL < 0.05
    with pytest.raises(StepError, match="cannot be reconciled"):
        drift_at_log_step(ss, ss.dt * 1.05)


# ----------------------------------------------------------------- corrupt timestamps


def test_repair_timestamps_unit():
    t = np.arange(100) * 0.04
    bad = t.copy()
    bad[[0, 10, 11, 50, 99]] = [7.0, 0.0, 0.0, 1e6, -3.0]
    fixed, n = repair_timestamps(bad, 0.04)
    assert n == 5
    assert_allclose(fixed, t, atol=1e-12)
    assert repair_timestamps(t, 0.04)[1] == 0  # clean: untouched
    dup = np.repeat(t, 2)  # duplicates are not corrupt
    assert repair_timestamps(dup, 0.04)[1] == 0
    # a clock reset (a reboot: the times start again and run on) is kept; a zeroed stamp
    # inside the second run is still repaired
    reset = np.concatenate([t, t[:60] + 0.3])
    assert repair_timestamps(reset, 0.04)[1] == 0
    reset_bad = reset.copy()
    reset_bad[130] = 0.0
    fixed, n = repair_timestamps(reset_bad, 0.04)
    assert n == 1
    assert_allclose(fixed, reset, atol=1e-12)


def test_gap_budget_water_filling_against_brute_force():
    from driftkf.correction._timegrid import _bound_gaps

    rng = np.random.default_rng(5)
    for _ in range(200):
        gaps = rng.integers(0, 50, size=rng.integers(1, 12)) * (rng.random(1) < 0.9)
        gaps[rng.random(gaps.size) < 0.2] *= 100
        budget = int(rng.integers(0, 400))
        got, n_short = _bound_gaps(gaps, budget)
        if gaps.sum() <= budget:
            assert np.array_equal(got, gaps) and n_short == 0
            continue
        caps = [c for c in range(int(gaps.max()) + 1) if np.minimum(gaps, c).sum() <= budget]
        cap = max(caps)
        assert np.array_equal(got, np.minimum(gaps, cap)), (gaps, budget, got)
        assert n_short == int(np.count_nonzero(gaps > cap))


@pytest.mark.parametrize("reference", ["auto", "ATT"])
def test_zeroed_timestamps_cost_what_the_clean_log_costs(clean, tmp_path, reference):
    path, runs, _ = clean
    ref = correct_log(path, reference=reference)
    damaged = damage_timestamps(path, tmp_path / "zero.bin", "zero", count=300)
    r = correct_log(damaged, reference=reference)
    assert r.mode == ref.mode and r.still_segments == ref.still_segments
    summary = summary_of(r, tmp_path / "out")
    for c, c0 in zip(r.channels, ref.channels, strict=True):
        ts = summary["channels"][c.name]["timestamps"]
        assert ts["repaired"] == 300 and ts["backwards"] > 0 and ts["jumps"] == 0
        # the cost: grid steps (the filter's work and memory), not wall-clock time
        assert ts["grid_steps"] <= 1.01 * c0.grid["grid_steps"]
        # and the answer: the same drift as the clean log's, to a small part of its size
        diff = np.sqrt(np.mean((c.drift - c0.drift) ** 2))
        assert diff < 0.1 * np.sqrt(np.mean(c0.drift**2)), c.name
    assert any("corrupt timestamps" in w for w in summary["warnings"])


@pytest.mark.real_data
def test_zeroed_timestamps_on_a_real_log(real_data, tmp_path):
    """bruno_2021-12-08_15-42-00.bin (two IMU instances, TimeUS) with 100 IMU stamps zeroed:
    every one repaired, the grid the clean log's size, the same still segments and drift."""
    src = real_data / "logs" / "bruno_2021-12-08_15-42-00.bin"
    ref = correct_log(src)
    r = correct_log(damage_timestamps(src, tmp_path / "zero.bin", "zero", count=100))
    assert [(round(a, 1), round(b, 1)) for a, b in r.still_segments] == [
        (round(a, 1), round(b, 1)) for a, b in ref.still_segments
    ]
    per_imu = {c.imu: c.grid["repaired"] for c in r.channels}
    assert sum(per_imu.values()) == 100
    for c, c0 in zip(r.channels, ref.channels, strict=True):
        assert c.grid["grid_steps"] <= 1.01 * c0.grid["grid_steps"]
        diff = np.sqrt(np.mean((c.drift - c0.drift) ** 2))
        assert diff < 0.1 * np.sqrt(np.mean(c0.drift**2)), c.name


def test_a_clock_jump_is_bounded_and_counted(clean, tmp_path):
    path, _, ref = clean
    damaged = damage_timestamps(path, tmp_path / "jump.bin", "jump")
    r = correct_log(damaged, reference="none")
    n = ref.channels[0].raw.size
    for c in r.channels:
        assert c.grid["jumps"] == 1 and c.grid["repaired"] == 0
        # at most the samples plus the budget (a 10^6 s gap would be 2.5e7 steps)
        assert c.grid["grid_steps"] <= n + max(n, MIN_MISSING_BUDGET)
        assert np.isfinite(c.drift).all()
    assert any("clock jumps" in w for w in r.warnings)


def test_time_grid_bound_holds_for_any_gaps():
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = int(rng.integers(2, 5000))
        t = np.cumsum(rng.exponential(0.04, n) * (1 + 1e5 * (rng.random(n) < 0.01)))
        g = place_on_grid(t)
        assert g.n_grid <= n + max(n, MIN_MISSING_BUDGET)
        assert np.all(np.diff(g.slots) >= 1)


def test_time_grid_under_random_timestamp_damage():
    """Zeroed stamps, spikes far ahead, stamps from another clock, clock resets and jumps mixed
    at random: the grid stays strictly increasing, bounded by samples + budget, and every
    repaired time is finite."""
    rng = np.random.default_rng(8)
    for _ in range(40):
        n = int(rng.integers(50, 20_000))
        t = np.arange(n) * 0.04 + rng.normal(0, 1e-4, n) + 3.0
        k = int(rng.integers(1, max(2, n // 20)))
        idx = rng.choice(n, k, replace=False)
        kind = rng.integers(0, 4, k)
        t[idx[kind == 0]] = 0.0
        t[idx[kind == 1]] += rng.uniform(1e3, 1e9, np.count_nonzero(kind == 1))
        t[idx[kind == 2]] = rng.uniform(-1e6, 1e6, np.count_nonzero(kind == 2))
        for i in idx[kind == 3][:3]:
            t[i:] += rng.choice([-1.0, 1.0]) * rng.uniform(10, 1e6)  # reset or jump
        g = place_on_grid(t)
        assert np.all(np.diff(g.slots) >= 1) and np.isfinite(g.times).all()
        assert g.n_grid <= n + max(n, MIN_MISSING_BUDGET)
        assert g.report["repaired"] <= n


# ------------------------------------------------------------------ non-finite samples


@pytest.mark.parametrize("reference", ["auto", "ATT"])
def test_nonfinite_gyro_samples_are_missing_measurements(clean, tmp_path, reference):
    path, runs, _ = clean
    ref = correct_log(path, reference=reference)
    nan_path = tmp_path / "nan.bin"
    _, bad = sim_log(nan_path, nan=50)
    r = correct_log(nan_path, reference=reference)
    assert r.mode == ref.mode
    summary = summary_of(r, tmp_path / "out")
    counts = {name: ch["nonfinite_samples"] for name, ch in summary["channels"].items()}
    assert counts == {"IMU[0].GyrX": 25, "IMU[0].GyrY": 25, "IMU[0].GyrZ": 0}
    for c, c0 in zip(r.channels, ref.channels, strict=True):
        assert np.isfinite(c.drift).all() and np.isfinite(c.drift_std).all(), c.name
        nonfinite = ~np.isfinite(c.raw)
        # the corrected value of a non-finite sample is the logged one; every other is finite
        assert np.array_equal(np.isnan(c.corrected), np.isnan(c.raw))
        assert np.array_equal(np.isinf(c.corrected), np.isinf(c.raw))
        assert np.isfinite(c.corrected[~nonfinite]).all()
        diff = np.sqrt(np.mean((c.drift - c0.drift) ** 2))
        assert diff < 0.1 * np.sqrt(np.mean(c0.drift**2)), c.name
    for name in ("still", "allan"):
        assert set(summary["in_sample"][name]) == {c.name for c in r.channels}, name
    assert np.isfinite(summary["in_sample"]["still"]["IMU[0].GyrX"]["corrected_mean"])
    # the corrected copy keeps the damaged samples as they were logged
    back = read_log(tmp_path / "out" / "corrected.bin")
    gx = back.imus[0].gyro[0].values
    assert np.isnan(gx[bad[:25]]).all()


# -------------------------------------------------------------- phantom sensor streams


def _with_fake_headers(src, dst, n_fake, seed=3):
    """Garbage containing fake IMU records of instances 1 and 2 spliced into the log."""
    data = src.read_bytes()
    offs = message_offsets(data, "IMU")
    size = offs[1] - offs[0]
    rng = np.random.default_rng(seed)
    junk = rng.bytes(40)
    for inst, k in n_fake:
        for j in range(k):
            rec = bytearray(data[offs[3000 + j] : offs[3000 + j] + size])
            rec[11] = inst  # the instance byte I follows TimeUS
            rec[12:36] = rng.bytes(24)  # garbage gyro and accelerometer floats
            junk += bytes(rec) + rng.bytes(int(rng.integers(1, 20)))
    cut = offs[3000]
    dst.write_bytes(data[:cut] + junk + data[cut:])
    return dst


@pytest.mark.parametrize("fakes", [((1, 1), (2, 1)), ((1, 2), (2, 3)), ((1, 5),)])
@pytest.mark.parametrize("fit", ["gm", "arima"])
def test_phantom_streams_are_reported_and_skipped(clean, tmp_path, fakes, fit):
    path, _, _ = clean
    damaged = _with_fake_headers(path, tmp_path / "fake.bin", fakes)
    phantoms = {imu.name for imu in read_log(damaged).imus} - {"IMU[0]"}
    assert phantoms  # the garbage did make phantom sensors
    r = correct_log(damaged, fit=fit)
    assert {c.imu for c in r.channels} == {"IMU[0]"}
    summary = summary_of(r, tmp_path / "out")
    assert set(summary["skipped_sensors"]) == phantoms
    assert all("too short to correct" in why for why in summary["skipped_sensors"].values())
    ref = correct_log(path, fit=fit)
    for c, c0 in zip(r.channels, ref.channels, strict=True):
        assert np.isfinite(c.drift).all()
        # the real sensor's drift is the clean log's (compared at the clean log's times)
        order = np.argsort(c.times, kind="stable")
        at = np.interp(c0.times, c.times[order], c.drift[order])
        assert np.sqrt(np.mean((at - c0.drift) ** 2)) < 0.1 * np.sqrt(np.mean(c0.drift**2))


def test_a_sensor_too_short_for_the_fit_is_skipped_when_another_fits(tmp_path):
    """Two sensors, the second logged for its first 100 samples only (more than the 1 %
    phantom fraction, fewer than the 128 an ARIMA fit needs): the second is skipped and
    reported, the first corrected; alone, the short sensor is an error that says why."""
    path = tmp_path / "one.bin"
    sim_log(path)
    full = read_log(path).imus[0]
    t = full.gyro[0].times + 5.0
    g = np.stack([c.values for c in full.gyro], 1)
    a = np.stack([c.values for c in full.accel], 1)
    short = {"t": t[:100], "gyro": g[:100], "accel": a[:100]}
    two = tmp_path / "two_sensors.bin"
    write_dataflash(two, [{"t": t, "gyro": g, "accel": a}, short], force=True)
    r = correct_log(two, fit="arima")
    assert {c.imu for c in r.channels} == {"IMU[0]"}
    why = r.log.skipped_imus["IMU[1]"]
    assert "100 samples" in why and "needs 128" in why
    assert summary_of(r, tmp_path / "out")["skipped_sensors"] == {"IMU[1]": why}
    one = tmp_path / "short.bin"
    write_dataflash(one, [short], force=True)
    with pytest.raises(DriftKFError, match="no still segment"):
        correct_log(one, fit="arima")
