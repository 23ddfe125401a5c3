"""Every scenario file, run over its seeds, and the estimators compared as statistics.

Each scenario file runs seeds 0-19 (``seed = 0``, ``runs = 20``; the seeds
come from the files, not from this module). Every criterion is a paired
comparison over those runs: the ratio of two estimators' pooled RMS errors
with a 95 % bootstrap interval that resamples whole runs
(:mod:`driftkf.scenarios._stats`); "A beats B" means its upper bound is below 1.
Nothing is compared with a fixed number from a previous run.
"""

import copy
import glob
import json
import math
import os

import numpy as np
import pytest
from numpy.testing import assert_allclose

from conftest import REPO
from driftkf import InputError, load_scenario, run_scenario
from driftkf.attitude import AttitudeEstimator, imu_blocks
from driftkf.scenarios import ESTIMATORS, FITTED, RealDataMissing, paired_ratio, parse_scenario
from driftkf.scenarios._exact import exact_block_model
from driftkf.scenarios._filters import imu_blocks_fast
from driftkf.scenarios._runner import _attitude_run
from driftkf.simulation import simulate
from driftkf.statespace import StateSpace

SCENARIOS = sorted(glob.glob(os.path.join(REPO, "scenarios", "*.toml")))
NAMES = [os.path.splitext(os.path.basename(p))[0] for p in SCENARIOS]
PATHS = dict(zip(NAMES, SCENARIOS, strict=True))

# Scenarios whose truth no linear model contains: saturation clips the gyro (every model, the
# oracle's included, is wrong there), and replayed real drift has no true model (no oracle).
NO_EXACT_BOUND = {"saturated_axis", "replay_adis"}


@pytest.fixture(scope="module")
def reports():
    """Each scenario run over its seeds once for the whole module (the expensive part)."""
    out = {}
    for name, path in PATHS.items():
        try:
            out[name] = run_scenario(path)
        except RealDataMissing as exc:
            out[name] = exc
    return out


def _report(reports, name):
    rep = reports[name]
    if isinstance(rep, RealDataMissing):
        pytest.skip(f"{name}: {rep}")
    return rep


def test_scenarios_cover_the_processes_and_run_seeds_0_to_19():
    assert len(SCENARIOS) >= 12
    kinds = set()
    for p in SCENARIOS:
        try:
            spec = load_scenario(p)
        except RealDataMissing:
            kinds.add("replay")
            continue
        kinds |= {c["kind"] for c in spec["drift"]}
        if spec["motion"]["kind"] == "flight":
            assert spec["outage"], f"{p}: a flight scenario needs an outage"
        # The criteria need >= 20 runs; the seeds are the file's, 0..19.
        assert spec["seed"] == 0 and spec["estimation"]["runs"] >= 20, p
    assert {
        "gauss_markov",
        "random_walk",
        "flicker",
        "power_law",
        "arima",
        "ramp",
        "temperature",
        "thermal",
        "steps",
        "replay",
    } <= kinds
    assert any(
        c.get("ma")
        for p in SCENARIOS
        if "replay" not in p
        for c in load_scenario(p)["drift"]
        if c["kind"] == "arima"
    )
    assert any(load_scenario(p)["sensor"]["fs"] >= 1000 for p in SCENARIOS if "replay" not in p)
    assert any(load_scenario(p)["sensor"]["dead_axes"] for p in SCENARIOS if "replay" not in p)


@pytest.mark.parametrize("name", NAMES)
def test_every_estimator_runs(reports, name):
    rep = _report(reports, name)
    assert rep.seeds == list(range(20)) or len(rep.seeds) >= 20
    for r in rep.results:
        assert r["ok"], f"{name}: {r['estimator']} failed: {r.get('error')}"
        assert r["att_rmse_deg"] >= 0 and r["drift_rmse_degh"] >= 0
        assert len(r["outage_end_err_deg"]) == len(rep.outages)


# ---- the required criteria (issue: scenario suite as statistics) ------------------------------


# (1) The exact-filter oracle (true model, exact linear filter of the run's linear twin) is the
# best linear estimator of its data: no estimator may beat it, i.e. no paired ratio
# estimator / oracle-exact has its upper 95 % bound below 1. Not applicable where no linear
# model is true (NO_EXACT_BOUND).
@pytest.mark.parametrize("name", [n for n in NAMES if n not in NO_EXACT_BOUND])
def test_exact_oracle_is_not_beaten(reports, name):
    rep = _report(reports, name)
    beaten = []
    for r in rep.results:
        if r["estimator"] == "oracle-exact":
            continue
        c = rep.compare(r["estimator"], "oracle-exact", "att_rmse_deg")
        assert c["runs"] >= 20
        if c["ci_high"] < 1.0:
            beaten.append(
                f"{r['estimator']} {c['ratio']:.3f} [{c['ci_low']:.3f}, {c['ci_high']:.3f}]"
            )
    assert not beaten, f"{name}: the exact oracle is beaten by " + "; ".join(beaten)


# (2) Coloured drift with outages: the best fitted model (ARIMA, wavelet-AR or the GMWM noise
# model, the best chosen on these runs) beats the random-walk bias state inside the outages.
# Measured on seeds 0-19 (docs/scenarios.md, "Findings"); where it does not hold it stays here as
# a strict expected failure with the interval and the reason, so that a change that makes it
# hold (or the numbers move) is seen.
COLOURED = [
    pytest.param(
        "bench_still",
        marks=pytest.mark.xfail(
            strict=True,
            reason=(
                "best fitted model (GMWM wn+gm+rw) / rw inside outages 0.980 [0.854, 1.165]: not "
                "significant at 20 runs; two long outages per run (20 and 10 min) make the "
                "in-outage error vary a lot between runs, so even the exact oracle wins only "
                "0.792 [0.648, 0.977]; "
                "ARIMA (2.49 [1.18, 3.69]) and wavelet-AR (1.65 [1.29, 2.14]) fitted on the 1-h "
                "calibration are mean-reverting and lose to rw on the random-walk part of the drift"
            ),
        ),
    ),
    "flight_coloured",
    pytest.param(
        "highrate_1khz",
        marks=pytest.mark.xfail(
            strict=True,
            reason=(
                "best fitted model (GMWM wn+gm) / rw inside outages 0.923 [0.849, 1.018]: the "
                "exact oracle itself wins only 0.861 [0.787, 0.946] in the 35-40 s outages of this "
                "240-s flight, and the Gauss-Markov fit from a 600-s calibration (20 correlation "
                "times) keeps 1.067 [1.014, 1.130] x the oracle's error; ARIMA and wavelet-AR on "
                "0.2-s block "
                "means dominated by white noise are no better than rw (1.10, 1.09)"
            ),
        ),
    ),
]


@pytest.mark.parametrize("name", COLOURED)
def test_best_fitted_model_beats_random_walk_inside_outages(reports, name):
    rep = _report(reports, name)
    best = min(FITTED, key=lambda e: rep.result(e)["att_rmse_in_outage_deg"])
    c = rep.compare(best, "rw", "att_rmse_in_outage_deg")
    assert c["runs"] >= 20
    assert c["ci_high"] < 1.0, (
        f"{name}: best fitted model {best} / rw inside outages "
        f"{c['ratio']:.3f} [{c['ci_low']:.3f}, {c['ci_high']:.3f}]"
    )


# (3) Random-walk truth: the fitted random walk is within 5 % of the exact oracle (upper bound).
def test_fitted_random_walk_is_within_5_percent_of_the_oracle(reports):
    rep = _report(reports, "random_walk")
    c = rep.compare("rw", "oracle-exact", "att_rmse_deg")
    assert c["runs"] >= 20
    assert c["ci_high"] <= 1.05, (
        f"rw / oracle-exact {c['ratio']:.3f} [{c['ci_low']:.3f}, {c['ci_high']:.3f}]"
    )


def test_no_compensation_is_worst_where_drift_is_large(reports):
    """A harness check with a known answer: ignoring a 300 deg/h random walk loses to everyone."""
    rep = _report(reports, "random_walk")
    for r in rep.results:
        if r["estimator"] != "none":
            assert rep.compare(r["estimator"], "none")["ci_high"] < 1.0, r["estimator"]


def test_dead_axis_is_reported_and_not_modelled(reports):
    rep = _report(reports, "dead_axis")
    assert rep.live_axes == [0, 1]
    assert any("axis z is dead" in n for n in rep.notes)
    assert all(
        len(r["models"]) == 2 for r in rep.results if r["ok"] and r["estimator"] != "oracle-exact"
    )


# ---- the pieces, against independent references ------------------------------------------------


def test_paired_ratio_interval_covers_and_detects():
    """Runs with a known 10 % worse estimator: the interval holds 1.1 and excludes 1."""
    rng = np.random.default_rng(3)
    base = rng.gamma(20.0, 1.0, 40)  # per-run sums of squares, run-to-run spread
    b = [{"att": float(s), "n": 100} for s in base]
    a = [{"att": float(s * 1.21 * rng.uniform(0.97, 1.03)), "n": 100} for s in base]
    c = paired_ratio(a, b, "att_rmse_deg")
    assert c["ci_low"] < 1.1 < c["ci_high"] and c["ci_low"] > 1.0
    same = paired_ratio(b, b, "att_rmse_deg")
    assert same["ratio"] == same["ci_low"] == same["ci_high"] == 1.0


def test_compiled_attitude_filter_equals_filterpy_estimator():
    """The runner's compiled filter against AttitudeEstimator.run (filterpy), step by step."""
    spec = load_scenario(PATHS["flight_coloured"])
    sim = simulate(spec, seed=1)
    fs, N = sim.fs, spec["estimation"]["average"]
    T = N / fs
    nc = int(round(sim.calibration[1] * fs))
    blocks = imu_blocks(sim.gyro[nc:], sim.accel[nc:], fs, N, sim.accel_usable[nc:])
    fast = imu_blocks_fast(sim.gyro[nc:], sim.accel[nc:], fs, N, sim.accel_usable[nc:])
    for key in ("delta", "mean_partial", "accel_rel", "gyro_mean"):
        assert_allclose(getattr(fast, key), getattr(blocks, key), rtol=0, atol=1e-12)
    assert np.array_equal(fast.accel_ok, blocks.accel_ok)
    idx = blocks.end_index + nc
    drift = [
        StateSpace(F=[[0.995]], Q=[[1e-11]], H=[1.0], x0=[2e-5], P0=[[1e-9]], dt=T),
        StateSpace(
            F=[[1.0, 1.0], [0.0, 0.9]],
            Q=np.diag([1e-12, 1e-12]),
            H=[1.0, 0.0],
            x0=[0.0, 0.0],
            P0=np.eye(2) * 1e-9,
            dt=T,
        ),
        StateSpace(F=[[1.0]], Q=[[1e-12]], H=[1.0], x0=[-1e-5], P0=[[1e-9]], dt=T),
    ]
    host = AttitudeEstimator(
        T,
        gyro_noise_density=[1e-4, 2e-4, 1.5e-4],
        tilt_sigma=2e-3,
        reference_sigma=math.radians(0.5),
    )
    est = host.with_drift(drift)
    ref, valid = sim.reference[idx].as_matrix(), sim.reference_valid[idx]
    R0 = sim.reference[nc].as_matrix()
    R, X = _attitude_run(est, fast, R0, ref, valid)  # before run(): run() moves kf.x, kf.P
    res = est.run(blocks, R0, reference=ref, reference_valid=valid)
    assert_allclose(R, res.R, rtol=0, atol=1e-9)
    assert_allclose(X, res.x, rtol=1e-7, atol=1e-9 * np.max(np.abs(res.x)))


@pytest.mark.parametrize("phi_tau, N", [(30.0, 50), (400.0, 20), (None, 10)])
def test_exact_block_model_gives_the_block_mean_covariances(phi_tau, N):
    """Block means of a sample-level Gauss-Markov / random walk: the model's covariances
    against the closed form (sums over the sample autocovariance)."""
    fs, sigma = 100.0, 2e-4
    if phi_tau is None:  # random walk: compare one-block increments of the mean
        K = 1e-4
        comp = {"kind": "random_walk", "K": np.full(3, K)}
    else:
        comp = {"kind": "gauss_markov", "sigma": np.full(3, sigma), "tau": np.full(3, phi_tau)}
    mod = exact_block_model([comp], 0, fs, N, N / fs, 1000.0)
    h, A, Q = mod.h, mod.A, mod.Q
    if phi_tau is not None:
        phi = math.exp(-1.0 / (fs * phi_tau))
        S = np.array(mod.P0)  # iterate to the stationary covariance
        for _ in range(20000):
            S = A @ S @ A.T + Q
        k = np.arange(1, N)
        var_mean = sigma**2 / N**2 * (N + 2 * np.sum((N - k) * phi**k))
        assert_allclose(h @ S @ h, var_mean, rtol=1e-9)
        # Lag-one covariance of block means: sum over sample pairs one block apart.
        i = np.arange(N)
        lags = (N + i[None, :] - i[:, None]).ravel()
        cov1 = sigma**2 * np.mean(phi**lags)
        assert_allclose(h @ A @ S @ h, cov1, rtol=1e-9)
    else:
        # m_k - m_{k-1} of a random walk: variance K^2/fs (N^2 + 2 sum ...) / N^2 in closed form.
        q = K**2 / fs
        j = np.arange(1, N + 1)
        # m_k - m_{k-1} = sum over the 2N increments of weights (j/N for the first block's, ...)
        w = np.r_[j / N, (N - j) / N]
        var_diff = q * np.sum(w**2)
        S = np.zeros_like(A)  # state known at 0; two steps give m_0 and m_1
        S1 = A @ S @ A.T + Q
        C = A @ S1  # Cov(Z_1, Z_0) = A S1
        S2 = A @ S1 @ A.T + Q
        d = h @ S2 @ h + h @ S1 @ h - 2 * h @ C @ h
        assert_allclose(d, var_diff, rtol=1e-9)


# ---- CLI ----------------------------------------------------------------------------------------


def test_cli_scenario_run_json(run_cli):
    path = os.path.join(REPO, "scenarios", "dead_axis.toml")
    code, out, err = run_cli(
        "scenario",
        "run",
        path,
        "--json",
        "--runs",
        "2",
        "--seed",
        "5",
        "--estimators",
        "none,rw,oracle-exact",
    )
    assert code == 0, err
    d = json.loads(out)
    sc = d["scenarios"][0]
    assert sc["seeds"] == [5, 6]
    rows = sc["results"]
    assert [r["estimator"] for r in rows] == ["none", "rw", "oracle-exact"]
    assert {
        "att_rmse_deg",
        "att_rmse_in_outage_deg",
        "att_rmse_outside_deg",
        "drift_rmse_degh",
        "forecast_rmse_degh",
        "outage_end_err_deg",
        "vs_oracle_exact",
        "vs_rw_in_outage",
    } <= set(rows[1])
    assert {"ratio", "ci_low", "ci_high", "runs"} <= set(rows[1]["vs_oracle_exact"])


def test_cli_bad_scenario_is_one_line_exit_2(run_cli, tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('duration = 10\n[sensor]\nfs = -1\n[[drift]]\nkind = "constant"\nvalue = 0\n')
    code, out, err = run_cli("scenario", "run", p)
    assert code == 2
    assert "sensor.fs" in err and len(err.strip().splitlines()) == 1
    code, out, err = run_cli(
        "scenario", "run", os.path.join(REPO, "scenarios", "dead_axis.toml"), "--runs", "0"
    )
    assert code == 2 and "--runs" in err


# ---- parsing -----------------------------------------------------------------------------------

GOOD = {
    "duration": 100.0,
    "calibration": {"duration": 100.0},
    "sensor": {"fs": 10.0},
    "drift": [{"kind": "gauss_markov", "sigma": 10.0, "tau": 50.0, "unit": "deg/h"}],
}


def _with(path, value):
    d = copy.deepcopy(GOOD)
    node = d
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[int(k)] if isinstance(node, list) else node.setdefault(k, {})
    if value is _DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return d


_DELETE = object()


def test_good_scenario_parses_to_si():
    spec = parse_scenario(GOOD, source="good.toml")
    assert spec["drift"][0]["sigma"][0] == pytest.approx(10.0 * 4.84813681109536e-6)
    assert spec["estimation"]["average"] == 10
    assert spec["estimation"]["estimators"] == list(ESTIMATORS)


def test_new_drift_kinds_parse_to_si():
    d = copy.deepcopy(GOOD)
    d["temperature"] = {"start": 20.0, "end": 40.0, "tau": 100.0}
    d["drift"] = [
        {"kind": "power_law", "B": 3.0, "unit": "deg/h"},
        {"kind": "thermal", "coefficients": [[1.0, 2.0, 3.0], 0.5], "unit": "deg/h"},
    ]
    spec = parse_scenario(d, source="good.toml")
    assert spec["drift"][0]["B"][0] == pytest.approx(3.0 * 4.84813681109536e-6)
    assert spec["drift"][0]["alpha"] == 1.0
    assert_allclose(
        spec["drift"][1]["coefficients"][0], np.array([1.0, 2.0, 3.0]) * 4.84813681109536e-6
    )
    assert_allclose(spec["drift"][1]["coefficients"][1], 0.5 * 4.84813681109536e-6)


@pytest.mark.parametrize(
    "path, value, field",
    [
        ("sensor.fs", -1.0, "sensor.fs"),
        ("sensor.fs", "fast", "sensor.fs"),
        ("sensor", _DELETE, "sensor"),
        ("duration", _DELETE, "duration"),
        ("drift.0.kind", "pink", "drift[0].kind"),
        ("drift.0.tau", [1.0, 2.0], "drift[0].tau"),
        ("drift.0.unit", "furlong/fortnight", "drift[0].unit"),
        ("drift.0.sigmaa", 1.0, "drift[0].sigmaa"),
        ("drift", [{"kind": "power_law", "B": 1.0, "alpha": 2.5}], "drift[0].alpha"),
        ("drift", [{"kind": "thermal", "coefficients": []}], "drift[0].coefficients"),
        ("drift", [{"kind": "replay", "file": "static/x.npz", "axes": [0, 1]}], "drift[0].axes"),
        ("sensor.noise_density_unit", "deg/h", "sensor.noise_density_unit"),
        ("estimation", {"step": 0.25}, "estimation.step"),
        ("estimation", {"estimators": ["kalman"]}, "estimation.estimators"),
        ("motion", {"kind": "flight"}, "outage"),
        ("outage", [{"start": 50.0, "end": 40.0}], "outage[0].end"),
        ("typo", 1, "typo"),
    ],
)
def test_bad_field_is_named(path, value, field):
    with pytest.raises(InputError) as exc:
        parse_scenario(_with(path, value), source="bad.toml")
    assert f"bad.toml: {field}" in str(exc.value)


def test_replay_of_a_missing_record_says_where_it_looked(tmp_path, monkeypatch):
    monkeypatch.setenv("DRIFTKF_REAL_DATA", str(tmp_path))
    d = _with("drift", [{"kind": "replay", "file": "static/none.npz"}])
    with pytest.raises(RealDataMissing, match="DRIFTKF_REAL_DATA"):
        parse_scenario(d, source="r.toml")


def test_load_scenario_bad_toml_and_missing_file(tmp_path):
    p = tmp_path / "x.toml"
    p.write_text("duration = = 3\n")
    with pytest.raises(InputError, match="x.toml: not valid TOML"):
        load_scenario(p)
    with pytest.raises(FileNotFoundError):
        load_scenario(tmp_path / "missing.toml")
