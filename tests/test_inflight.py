"""In-flight identification of the drift model (driftkf.correction._inflight) and the
``--source`` choice of ``driftkf correct``.

The simulated logs here are written as real 400 Hz DataFlash files (gyro) with a 10 Hz ``ATT``
reference, from a motion whose attitude is known in closed form: a roll oscillation,
``roll = A sin(w t)`` with pitch = yaw-rate = 0, so the x gyro measures ``A w cos(w t)`` exactly
and the y, z gyros measure no motion. Drift: one Gauss-Markov process per axis (exact AR(1)
recursion at 400 Hz) plus white noise.
"""

import json
import math

import numpy as np
import pytest
import scipy.signal

from driftkf.correction import _inflight as I
from driftkf.statespace import power_table

FS = 400.0
ARW = 1.75e-4  # rad/s/sqrt(Hz) (0.01 deg/s/sqrt(Hz))
REF_SIGMA = 0.002  # rad, white, per reference sample


def _gm(n, dt, tau, sigma, rng):
    phi = math.exp(-dt / tau)
    e = rng.standard_normal(n) * sigma * math.sqrt(1 - phi * phi)
    e[0] = rng.standard_normal() * sigma
    return scipy.signal.lfilter([1.0], [1.0, -phi], e)


def write_sim_log(
    path,
    *,
    seed,
    tau,
    sigma,
    duration,
    white=ARW,
    drift=True,
    yaw=True,
    ref_rate=10.0,
    gyro_rate=FS,
    n_imus=1,
    ref_sigma=REF_SIGMA,
    ref_phi=0.0,
):
    """A DataFlash log (gyro_rate Hz IMU, ref_rate Hz ATT); returns the true drift per IMU."""
    from driftkf.logio import write_dataflash

    rng = np.random.default_rng(seed)
    dt = 1.0 / gyro_rate
    n = int(round(duration * gyro_rate))
    t = np.arange(n) * dt + 1.0
    A, w = 0.3, 2 * math.pi * 0.05
    imus, drifts = [], []
    for _ in range(n_imus):
        d = np.stack([_gm(n, dt, tau, sigma, rng) if drift else np.zeros(n) for _ in range(3)], 1)
        gyro = d + rng.standard_normal((n, 3)) * white * math.sqrt(gyro_rate)
        gyro[:, 0] += A * w * np.cos(w * (t - 1.0))
        imus.append({"t": t, "gyro": gyro, "accel": np.tile([0.0, 0.0, -9.8], (n, 1))})
        drifts.append(d)
    step = int(round(gyro_rate / ref_rate))
    tr = t[::step]
    # reference error: white, or AR(1) per reference sample (ref_phi: a lagging estimator)
    err = scipy.signal.lfilter([1.0], [1.0, -ref_phi], rng.standard_normal(tr.size)) * ref_sigma
    roll = A * np.sin(w * (tr - 1.0)) + err
    pitch = rng.standard_normal(tr.size) * ref_sigma
    yaw_ = (
        (20.0 + np.degrees(rng.standard_normal(tr.size) * ref_sigma)) if yaw else np.zeros(tr.size)
    )
    write_dataflash(
        path,
        imus,
        attitude={"t": tr, "roll": np.degrees(roll), "pitch": np.degrees(pitch), "yaw": yaw_},
    )
    return drifts


def _read(path):
    from driftkf import read_log

    return read_log(str(path))


# ------------------------------------------------------------------ the likelihood is exact


def test_power_is_the_k_step_transition():
    rng = np.random.default_rng(1)
    F = np.eye(3) + 0.01 * rng.standard_normal((3, 3))
    B = rng.standard_normal((3, 3))
    Q = B @ B.T
    ks = (1, 2, 7, 40, 41, 1000)
    table = power_table(F, Q, np.array(ks))  # all counts at once, as the likelihood does
    for u, k in enumerate(ks):
        Fk, Qk = table[0][u], table[1][u]
        ref_Q = np.zeros((3, 3))
        Fi = np.eye(3)
        for _ in range(k):
            ref_Q += Fi @ Q @ Fi.T
            Fi = F @ Fi
        np.testing.assert_allclose(Fk, np.linalg.matrix_power(F, k), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(Qk, ref_Q, rtol=1e-9, atol=1e-12)


def _400hz_loglik(log, imu, axis, params, kind, t_end, use_filterpy=False):
    """The same likelihood at the gyro rate: the correction's own attitude filter, built from
    the exported model by drift_at_log_step + attitude_filter_model (augment_matrices), run by
    batch_filter (or filterpy)."""
    from driftkf.correction._attitude_ref import drift_measurements, euler_to_quat
    from driftkf.correction._drift_filter import attitude_filter_model, drift_at_log_step
    from driftkf.correction._timegrid import place_on_grid
    from driftkf.kalman import batch_filter

    sensor = next(s for s in log.imus if s.name == imu)
    att = I._attitude_of(log)["ATT"]
    data = I._prepare(sensor, att, "ATT", None, t_end, True)[0][axis]
    model = I._build_model(kind, params, data.dt, np.zeros(2 if kind == "offset" else 3))
    model.mean_ = 0.0
    model._end_state_ = np.zeros(model._end_state_.size)
    sel = sensor.gyro[0].times < t_end
    times = sensor.gyro[0].times[sel]
    gyro = np.stack([c.values[sel] for c in sensor.gyro], 1)
    q = euler_to_quat(att["roll"], att["pitch"], att["yaw"])
    t_ref, z = drift_measurements(times, gyro, att["t"], q)
    grid = place_on_grid(times)
    drift, _ = drift_at_log_step(model.state_space(), grid.dt)
    i = "xyz".index(axis)
    zs = np.full(grid.n_grid, np.nan)
    zs[grid.slots[np.clip(np.searchsorted(times, t_ref), 0, times.size - 1)]] = z[:, i]
    m, index = attitude_filter_model(drift, grid.dt, params["r_ref"], grid.dt**2 * data.r_q, 1.0)
    H, R = m.H[:1], m.R[:1, :1]
    if use_filterpy:
        from filterpy.kalman import KalmanFilter

        kf = KalmanFilter(dim_x=m.x0.size, dim_z=1)
        kf.F, kf.Q, kf.H, kf.R = m.F[0], m.Q[0], H, R
        kf.x, kf.P = m.x0.reshape(-1, 1).copy(), m.P0.copy()
        ll = 0.0
        for zk in zs:
            kf.predict()
            if np.isfinite(zk):
                kf.update(np.array([[zk]]))
                ll += kf.log_likelihood
        return I.inflight_loglik(kind, params, data)[0], ll
    res = batch_filter(
        zs,
        F=m.F,
        Q=m.Q,
        H=H,
        R=R,
        x0=m.x0,
        P0=m.P0,
        store="readout",
        readout=index.readout(0),
    )
    return I.inflight_loglik(kind, params, data)[0], res.loglik


@pytest.fixture(scope="module")
def short_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("inflight") / "short.bin"
    write_sim_log(path, seed=3, tau=50.0, sigma=1e-3, duration=120.0)
    return path


@pytest.mark.parametrize("kind", ["gm", "noise", "offset"])
def test_reference_rate_loglik_equals_the_400hz_filter(short_log, kind):
    log = _read(short_log)
    params = {"N2": 4e-8, "s2": 1e-6, "tau": 40.0, "K2": 1e-12, "r_ref": 4e-6}
    fast, slow = _400hz_loglik(log, "IMU[0]", "x", params, kind, 100.0)
    np.testing.assert_allclose(fast, slow, rtol=1e-10)


def test_reference_rate_loglik_equals_filterpy(short_log):
    log = _read(short_log)
    params = {"N2": 4e-8, "s2": 1e-6, "tau": 40.0, "r_ref": 4e-6}
    fast, ref = _400hz_loglik(log, "IMU[0]", "y", params, "gm", 15.0, use_filterpy=True)
    np.testing.assert_allclose(fast, ref, rtol=1e-8)


def test_irregular_reference_steps(tmp_path):
    """A jittered reference (25 Hz gyro, ATT every 2 or 3 samples): one F^k per distinct k."""
    from driftkf.logio import write_dataflash

    rng = np.random.default_rng(0)
    n = 25 * 120
    t = np.arange(n) / 25.0 + 1.0
    gyro = rng.standard_normal((n, 3)) * 1e-3
    idx = np.cumsum(rng.integers(2, 4, size=n // 2))
    idx = idx[idx < n]
    write_dataflash(
        tmp_path / "j.bin",
        [{"t": t, "gyro": gyro, "accel": np.tile([0, 0, -9.8], (n, 1))}],
        attitude={
            "t": t[idx],
            "roll": rng.standard_normal(idx.size) * 0.1,
            "pitch": rng.standard_normal(idx.size) * 0.1,
            "yaw": 10 + rng.standard_normal(idx.size) * 0.1,
        },
    )
    log = _read(tmp_path / "j.bin")
    data = I._prepare(log.imus[0], I._attitude_of(log)["ATT"], "ATT", None, 110.0, True)[0]
    assert set(data["x"].ks.tolist()) >= {2, 3}
    params = {"N2": 4e-8, "s2": 1e-6, "tau": 40.0, "r_ref": 4e-6}
    fast, slow = _400hz_loglik(log, "IMU[0]", "x", params, "gm", 110.0)
    np.testing.assert_allclose(fast, slow, rtol=1e-10)


# ------------------------------------------------------------------ recovery over seeds


def _recovery(tmp_path_factory, tau):
    base = tmp_path_factory.mktemp(f"seeds{int(tau)}")
    sigma = 1e-3
    out = []
    for seed in range(10):
        path = base / f"s{seed}.bin"
        write_sim_log(path, seed=seed, tau=tau, sigma=sigma, duration=1800.0)
        fit = I.fit_inflight(_read(path), "IMU[0]", axes=("x",))
        p, se = fit.params["x"], fit.stderr["x"]
        out.append(
            (
                p["gm_tau_s"] / tau,
                p["gm_sigma_rad_s"] / sigma,
                se["gm_tau_s"] / p["gm_tau_s"] if se["gm_tau_s"] else math.inf,
                se["gm_sigma_rad_s"] / p["gm_sigma_rad_s"] if se["gm_sigma_rad_s"] else math.inf,
            )
        )
        path.unlink()
    return np.array(out)


@pytest.fixture(scope="module")
def recovery(tmp_path_factory):
    return {tau: _recovery(tmp_path_factory, tau) for tau in (100.0, 300.0)}


@pytest.mark.parametrize("tau", [100.0, 300.0])
def test_inflight_recovery_over_seeds(recovery, tau):
    """30 min at 400 Hz, no still segment, seeds 0-9.

    What a 30-minute log allows: the Cramer-Rao bound on tau (the observed information the
    fit reports) is about 35% relative at tau = 100 s and 60% at 300 s, so "within 30%" in
    8 of 10 seeds is out of reach for tau from one axis; asserted instead: sigma within 30%
    in 8 of 10 seeds at tau = 100 s, and at both taus the true tau and sigma inside the fit's
    own 95% interval (log scale, +- 1.96 reported standard errors) in 8 of 10 seeds, and a tau
    off by more than a factor 3 only where the fit itself reports it unknown (relative
    standard error above 1).
    """
    r = recovery[tau]
    tau_ratio, sig_ratio, tau_rse, sig_rse = r.T
    inside_tau = np.abs(np.log(tau_ratio)) < 1.96 * tau_rse
    inside_sig = np.abs(np.log(sig_ratio)) < 1.96 * sig_rse
    print(
        f"tau {tau:g}: tau ratios {np.round(tau_ratio, 2)}, sigma ratios "
        f"{np.round(sig_ratio, 2)}, rel se tau {np.round(tau_rse, 2)}"
    )
    assert np.count_nonzero(inside_tau) >= 8
    assert np.count_nonzero(inside_sig) >= 8
    far = (tau_ratio < 1 / 3) | (tau_ratio > 3)
    assert np.all(tau_rse[far] > 1.0)
    if tau == 100.0:
        assert np.count_nonzero(np.abs(sig_ratio - 1) < 0.3) >= 8


# ------------------------------------------------------------------ no degenerate fits


def test_white_floor_pins_and_is_reported(short_log):
    """A floor above the gyro's true white noise: the likelihood wants less, the fit is pinned
    at the floor and flagged (the bound is the floor exactly)."""
    import dataclasses

    log = _read(short_log)
    data = I._prepare(log.imus[0], I._attitude_of(log)["ATT"], "ATT", None, None, True)[0]["x"]
    true_sigma2 = ARW**2 * FS
    high = dataclasses.replace(data, floor=100.0 * true_sigma2)
    model, params, stderr, ll, flags = I._fit_axis("gm", high)
    assert "white-floor" in flags
    assert params["white_sigma2"] == pytest.approx(high.floor, rel=1e-6)
    assert stderr["white_sigma2"] is None  # on a bound: no standard error
    white = next(t for t in model.terms_ if t.kind == "white-noise")
    assert white.sigma2_ == pytest.approx(high.floor, rel=1e-6)


def test_no_white_noise_is_never_a_zero_white_part(tmp_path):
    """No white noise in the gyro at all: the white part stays at or above the floor and the fit
    says it is pinned or unidentified, never a collapsed variance reported as an estimate."""
    path = tmp_path / "nowhite.bin"
    write_sim_log(path, seed=1, tau=50.0, sigma=1e-3, duration=300.0, white=0.0)
    fit = I.fit_inflight(_read(path), "IMU[0]", axes=("y",))
    assert fit.params["y"]["white_sigma2"] >= fit.white_floor["y"]["sigma2"] * (1 - 1e-9)
    assert fit.white_floor["y"]["sigma2"] > 0
    assert {"white-floor", "white-unidentified"} & set(fit.flags["y"])
    assert any("white-noise variance" in w for w in fit.warnings)


def test_drift_free_fit_is_flagged(tmp_path):
    path = tmp_path / "nodrift.bin"
    write_sim_log(path, seed=2, tau=50.0, sigma=1e-3, duration=300.0, drift=False)
    fit = I.fit_inflight(_read(path), "IMU[0]", axes=("y",))
    assert "drift-free" in fit.flags["y"] or fit.params["y"]["gm_sigma_rad_s"] < 1e-4
    if "drift-free" in fit.flags["y"]:
        assert any("drift-free fit" in w for w in fit.warnings)


def test_tau_never_below_one_second(short_log):
    fit = I.fit_inflight(_read(short_log), "IMU[0]")
    for ax, p in fit.params.items():
        assert p["gm_tau_s"] >= I.TAU_MIN_S * (1 - 1e-9)
        m = fit.models[ax]
        gm = next(t for t in m.terms_ if t.kind == "gauss-markov")
        assert gm.tau_ == pytest.approx(p["gm_tau_s"], rel=1e-9)
        assert m.dt_ == pytest.approx(1 / FS, rel=1e-6)


# ------------------------------------------------------------------ fallbacks and minimums


def test_arima_falls_back_to_gm_in_flight(short_log):
    fit = I.fit_inflight(_read(short_log), "IMU[0]", model="arima", axes=("x",))
    assert fit.model == "gm" and fit.requested == "arima"
    assert any("arima cannot be fitted in flight" in w for w in fit.warnings)


def test_short_log_gets_the_offset_model(tmp_path):
    path = tmp_path / "40s.bin"
    write_sim_log(path, seed=0, tau=50.0, sigma=1e-3, duration=40.0)
    fit = I.fit_inflight(_read(path), "IMU[0]", axes=("x",))
    assert fit.model == "offset"
    assert [t.kind for t in fit.models["x"].terms_] == ["white-noise"]
    path2 = tmp_path / "4s.bin"
    write_sim_log(path2, seed=0, tau=50.0, sigma=1e-3, duration=4.0)
    with pytest.raises(I.ModelError, match=r"needs 60 s \(5 s and 20 samples for a constant"):
        I.fit_inflight(_read(path2), "IMU[0]")


def test_offset_minimum_counts_reference_samples(tmp_path):
    """8 s with a 2 Hz reference: long enough in seconds, 17 reference samples (< 20)."""
    path = tmp_path / "sparse.bin"
    write_sim_log(path, seed=0, tau=50.0, sigma=1e-3, duration=8.0, ref_rate=2.0)
    log = _read(path)
    n_ref = len(log.references["ATT.Roll"])
    assert n_ref < I.MIN_OFFSET_REFERENCE_SAMPLES
    with pytest.raises(I.ModelError, match=f"\\({n_ref} samples\\)"):
        I.fit_inflight(log, "IMU[0]")


def test_offset_from_a_short_flight_has_the_documented_standard_error(tmp_path):
    """Flights of 6 s (just above MIN_OFFSET_SECONDS) with a constant bias per axis: the
    in-flight offset's errors over 16 flights have the spread the documented formula
    se = sqrt(N^2/T + 12 sigma_r^2/(f_r T^3)) gives (chi-square bounds at 16 x 2 axes), and
    the bias is recovered far better than it is large."""
    T, f_r = 6.0, 10.0
    se = math.sqrt(ARW**2 / T + 12.0 * REF_SIGMA**2 / (f_r * T**3))
    errs = []
    for seed in range(16):
        path = tmp_path / f"f{seed}.bin"
        # tau 1e9 s: a Gauss-Markov drift that is a constant (its N(0, sigma) start) over 6 s
        drift = write_sim_log(path, seed=seed, tau=1e9, sigma=3e-3, duration=T, ref_rate=f_r)[0]
        fit = I.fit_inflight(_read(path), "IMU[0]", model="offset", axes=("x", "y"))
        assert fit.model == "offset" and fit.duration_s >= I.MIN_OFFSET_SECONDS
        for k, ax in enumerate("xy"):
            errs.append(fit.params[ax]["bias_rad_s"] - float(drift[:, k].mean()))
    errs = np.asarray(errs)
    ratio = float(np.sqrt(np.mean(errs**2))) / se
    # 32 errors: RMS/se within the chi-square 99.9% bounds (0.61, 1.45), a little widened
    # for the approximation (within 10% of the exact GLS value)
    print(f"RMS error / documented se: {ratio:.3f} (se {se:.3g} rad/s)")
    assert 0.55 < ratio < 1.6, (ratio, se, errs)


def test_gyro_rate_minimum_with_a_tolerance(tmp_path):
    assert I.rate_at_least(9.99, 10.0)
    assert not I.rate_at_least(5.0, 10.0)
    path = tmp_path / "5hz.bin"
    write_sim_log(path, seed=0, tau=50.0, sigma=1e-3, duration=200.0, gyro_rate=5.0, ref_rate=5.0)
    with pytest.raises(I.LogError, match="needs 10 Hz or more"):
        I.fit_inflight(_read(path), "IMU[0]")


def test_dead_reference_is_not_used():
    att = {
        "ATT": {
            "t": np.arange(10.0),
            "roll": np.zeros(10),
            "pitch": np.zeros(10),
            "yaw": np.zeros(10),
        }
    }
    name, why = I.usable_reference(att)
    assert name is None and "dead" in why


def test_no_heading_leaves_z_without_a_model(tmp_path):
    path = tmp_path / "noyaw.bin"
    write_sim_log(path, seed=0, tau=50.0, sigma=1e-3, duration=120.0, yaw=False)
    fit = I.fit_inflight(_read(path), "IMU[0]")
    assert set(fit.models) == {"x", "y"}
    assert any("no heading" in w for w in fit.warnings)


def test_window_limits_the_data(short_log):
    fit = I.fit_inflight(_read(short_log), "IMU[0]", t_start=10.0, t_end=80.0, axes=("x",))
    assert fit.window[0] >= 10.0 and fit.window[1] < 80.0
    assert fit.duration_s == pytest.approx(70.0, abs=0.2)


# ------------------------------------------------------------------ the dual-IMU check


def test_inter_imu_check_agrees_on_a_simulated_pair(tmp_path):
    """Two IMUs with independent drifts: the Allan variance of their difference is what the
    two fitted models predict (ratio within a factor 2 at every averaging time)."""
    path = tmp_path / "pair.bin"
    write_sim_log(path, seed=4, tau=50.0, sigma=1e-3, duration=600.0, n_imus=2)
    log = _read(path)
    fits = {imu.name: I.fit_inflight(log, imu.name, axes=("y",)) for imu in log.imus}
    check = I.inter_imu_check(log, fits)
    ((key, c),) = check.items()
    assert key.endswith(".y")
    assert np.all((np.array(c["ratio"]) > 0.5) & (np.array(c["ratio"]) < 2.0)), c


# ------------------------------------------------------------------ correct, end to end


def test_correct_without_still_segment_identifies_in_flight(short_log, tmp_path, run_cli):
    code, out, err = run_cli("correct", str(short_log), "-o", str(tmp_path / "o"), "--no-plots")
    assert code == 0, err
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["source"]["source"] == "inflight"
    assert s["mode"] == "attitude"
    assert set(s["source"]["inflight"]["IMU[0]"]["params"]) == {"x", "y", "z"}
    assert "in_sample" in s and "still" in s["in_sample"]
    assert s["models"]["provenance"]["source"] == "inflight"
    assert "models: inflight" in out


def test_correct_source_errors(short_log, tmp_path, run_cli):
    code, _, err = run_cli(
        "correct", str(short_log), "-o", str(tmp_path / "a"), "--source", "segment"
    )
    assert code == 2 and "--segment T0:T1" in err
    code, _, err = run_cli(
        "correct", str(short_log), "-o", str(tmp_path / "b"), "--source", "still"
    )
    assert code == 2 and "no still segment" in err


def test_correct_slow_gyro_without_still_lists_what_would_work(tmp_path, run_cli):
    path = tmp_path / "slow.bin"
    write_sim_log(path, seed=0, tau=50.0, sigma=1e-3, duration=200.0, gyro_rate=2.0, ref_rate=2.0)
    code, _, err = run_cli("correct", str(path), "-o", str(tmp_path / "o"))
    assert code == 2
    assert "what would work: --model FILE" in err and "--segment T0:T1" in err
    assert err.count("\n") == 1


REAL_FLIGHTS = [
    "joeydouglas_2014-10-18_20-44-05.bin",
    "beastayyg_log_0036_mechanical_failure.bin",
    "beastayyg_sample.bin",
]


def _qualifying_real_logs(folder):
    """Every DataFlash log with a live attitude reference, a gyro of 10 Hz or more and the
    documented minimum length of in-flight identification (MIN_OFFSET_SECONDS):
    (qualifying, too short)."""
    from driftkf.correction._log_input import load_log_input

    out, short = [], []
    for p in sorted(folder.iterdir()):
        if p.suffix.lower() not in (".bin", ".log"):
            continue
        try:
            log = load_log_input(str(p))
        except Exception:  # not correctable at all (no gyro): not one of these
            continue
        rate = min(c.rate_hz for imu in log.imus for c in imu.gyro)
        if I.usable_reference(log.attitude)[0] and I.rate_at_least(rate, I.MIN_GYRO_HZ):
            t0, t1 = log.time_span
            (out if t1 - t0 >= I.MIN_OFFSET_SECONDS else short).append(p.name)
    return out, short


def test_real_flight_logs_are_corrected_without_still_segment(real_data, tmp_path, run_cli):
    logs = real_data / "logs"
    qualifying, short = _qualifying_real_logs(logs)
    print("qualifying:", qualifying, "below the minimum length:", short)
    assert set(REAL_FLIGHTS) <= set(qualifying)
    for name in short:  # below the minimum: a one-line error saying what would work
        code, _, err = run_cli(
            "correct",
            str(logs / name),
            "-o",
            str(tmp_path / name),
            "--quiet",
            "--source",
            "inflight",
        )
        assert code == 2 and "needs 60 s" in err and err.count("\n") == 1, (name, err)
    for name in qualifying:
        out = tmp_path / name
        code, _, err = run_cli(
            "correct",
            str(logs / name),
            "-o",
            str(out),
            "--no-plots",
            "--quiet",
            "--source",
            "inflight",
        )
        assert code == 0, (name, err)
        s = json.loads((out / "summary.json").read_text())
        assert s["source"]["source"] == "inflight", name
        for f in s["source"]["inflight"].values():
            for ax, p in f["params"].items():
                assert p["white_sigma2"] >= f["white_floor"][ax]["sigma2"] * (1 - 1e-6)
                assert p["gm_tau_s"] >= 1.0 - 1e-9 if "gm_tau_s" in p else True
    for name in REAL_FLIGHTS:  # auto finds no still segment there and goes in flight
        out = tmp_path / ("auto_" + name)
        code, _, err = run_cli("correct", str(logs / name), "-o", str(out), "--no-plots", "--quiet")
        assert code == 0, (name, err)
        s = json.loads((out / "summary.json").read_text())
        assert s["still_segments"] == [] and s["source"]["source"] == "inflight"


def test_inspect_prints_disjoint_still_segments(real_data, run_cli):
    """The tlog whose IMUs' detectors found 0.7-35.1, 1.0-35.1 and 1.1-35.1: one interval."""
    code, out, _ = run_cli(
        "inspect", str(real_data / "logs" / "bruno_20211202-132613.tlog"), "--json"
    )
    assert code == 0
    segs = json.loads(out)["still_segments"]
    assert segs
    for (_, b0), (a1, _) in zip(segs, segs[1:], strict=False):  # consecutive pairs
        assert b0 < a1
    code, out, _ = run_cli("inspect", str(real_data / "logs" / "bruno_20211202-132613.tlog"))
    line = next(x for x in out.splitlines() if x.startswith("still segments"))
    assert line.count("-") == len(segs) and "-0.0" not in line


def test_implausible_share_never_reads_zero_percent():
    from driftkf.correction._pipeline import _share

    mask = np.zeros(1820, bool)
    mask[:9] = True
    assert _share(mask) == "9 of 1820 (0.49%)"
    assert _share(np.ones(4, bool)) == "4 of 4 (100%)"


def test_dead_autopilot_bias_is_not_scored(short_log):
    from driftkf.correction import correct_log
    from driftkf.correction._pipeline import compute_metrics

    r = correct_log(short_log)
    r.log.bias = {
        0: {"t": np.array([1.0, 50.0, 100.0]), "values": np.zeros((3, 3)), "source": "EKF1"}
    }
    m = compute_metrics(r)
    assert m["autopilot_bias"] == {}
    assert any("EKF1.GX: constant (dead)" in w for w in r.warnings)


def test_rate_just_below_ten_hz_is_attitude_mode():
    """A 9.99 Hz gyro is a 10 Hz gyro: the attitude mode is not refused "(needs 10 Hz)"."""
    from types import SimpleNamespace

    from driftkf.correction._pipeline import _choose_mode

    ch = SimpleNamespace(rate_hz=9.99, t0=0.0, t1=100.0)
    att = {
        "ATT": {
            "t": np.arange(0, 100, 0.1),
            "roll": np.sin(np.arange(1000.0)),
            "pitch": np.zeros(1000),
            "yaw": np.zeros(1000),
        }
    }
    log = SimpleNamespace(
        path="x",
        imus=[SimpleNamespace(gyro=[ch, ch, ch])],
        attitude=att,
        still_segments=[],
        time_span=(0.0, 100.0),
    )
    mode, ref, _ = _choose_mode(log, "auto", [])
    assert (mode, ref) == ("attitude", "ATT")


@pytest.mark.parametrize("name", ["ardusub_small.BIN", "bruno_00061-2021-11-21_18-03-38.bin"])
def test_inflight_bias_matches_the_still_mean_on_real_logs(real_data, name):
    """Logs that are mostly still: where the reference says no rotation, the in-flight bias
    (reference only) must equal the gyro's own mean on the still segment, computed here with
    numpy. A check of signs, units and time alignment on real data (not of forecast skill)."""
    from driftkf.correction._log_input import load_log_input

    log = load_log_input(str(real_data / "logs" / name))
    seg = max(log.still_segments, key=lambda s: s[1] - s[0])
    imu = log.imus[0]
    fit = I.fit_inflight(log, imu.name, axes=("x", "y"))
    for ch in imu.gyro[:2]:
        sel = (ch.times >= seg[0]) & (ch.times <= seg[1])
        assert fit.params[ch.axis]["bias_rad_s"] == pytest.approx(
            np.mean(ch.values[sel]), abs=3e-4
        ), ch.name


def test_a_component_faster_than_a_second_is_not_drift(tmp_path):
    """No gyro drift, a lagging reference (AR(1) error, phi 0.9 per 10 Hz sample: tau about
    1 s): the likelihood wants a Gauss-Markov tau on its 1 s bound; that axis gets the offset
    model instead, flagged, and the bias stays near the true zero."""
    path = tmp_path / "lag.bin"
    write_sim_log(path, seed=0, tau=50.0, sigma=1e-3, duration=300.0, drift=False, ref_phi=0.9)
    fit = I.fit_inflight(_read(path), "IMU[0]", axes=("x",))
    assert fit.flags["x"][:2] == ["tau-min", "offset-fallback"]
    assert fit.axis_model["x"] == "offset"
    assert [t.kind for t in fit.models["x"].terms_] == ["white-noise"]
    assert abs(fit.params["x"]["bias_rad_s"]) < 2e-4
    assert any("offset model" in w for w in fit.warnings)


def test_segment_given_is_a_still_segment_for_the_filter_too(tmp_path, run_cli):
    """A 2 Hz gyro (telemetry-like: no in-flight identification) with no detected still
    segment: --segment makes the interval a still segment, fitted on and measured on."""
    path = tmp_path / "slow.bin"
    write_sim_log(path, seed=0, tau=50.0, sigma=1e-3, duration=400.0, gyro_rate=2.0, ref_rate=2.0)
    code, _, err = run_cli(
        "correct",
        str(path),
        "-o",
        str(tmp_path / "o"),
        "--segment",
        "10:300",
        "--no-plots",
        "--quiet",
    )
    assert code == 0, err
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["source"]["source"] == "segment" and s["mode"] == "still"
    assert [10.0, 300.0] in s["still_segments"]


def test_the_source_reason_names_the_model_fitted_in_flight():
    from types import SimpleNamespace as NS

    gm = NS(imu="IMU", model="gm", requested="gm", duration_s=300.0, n_reference=3000)
    short = NS(imu="IMU2", model="offset", requested="gm", duration_s=6.5, n_reference=65)
    sparse = NS(imu="IMU3", model="offset", requested="noise", duration_s=90.0, n_reference=40)
    assert I._inflight_reason("auto", "gm", {"IMU": gm}) == (
        "no still segment long enough for gm: identified in flight"
    )
    reason = I._inflight_reason("inflight", "gm", {"IMU": gm, "IMU2": short, "IMU3": sparse})
    assert reason.startswith("asked (--source inflight): identified in flight; ")
    assert f"IMU2: the offset only, 6.5 s of flight (gm needs {I.MIN_SECONDS:g} s)" in reason
    assert (
        f"IMU3: the offset only, 40 reference samples (noise needs {I.MIN_REFERENCE_SAMPLES})"
        in (reason)
    )
    assert "IMU:" not in reason  # the sensor that got what was asked is not listed


def test_a_tau_the_log_cannot_pin_is_flagged(tmp_path):
    # the flag follows the reported standard error: absent where tau is known to better than
    # a factor e, raised on a log shorter than tau (tau inside its bounds: no tau-max)
    cases = {"pinned": (60.0, 900.0), "flat": (1000.0, 300.0)}  # tau, duration (s)
    for name, (tau, duration) in cases.items():
        path = tmp_path / f"{name}.bin"
        write_sim_log(path, seed=4, tau=tau, sigma=1e-3, duration=duration)
        fit = I.fit_inflight(_read(path), "IMU[0]", axes=("y",))
        flags, p, se = fit.flags["y"], fit.params["y"], fit.stderr["y"]
        rel = se["gm_tau_s"] / p["gm_tau_s"] if se["gm_tau_s"] is not None else math.inf
        if name == "pinned":
            assert "tau-unidentified" not in flags and rel < 1.0
        else:
            assert flags == ["tau-unidentified"] and rel > 1.0
            assert any("tau not identified" in w for w in fit.warnings)
