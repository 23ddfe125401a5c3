"""``driftkf validate``: the aiding-outage protocol checked against an independent computation.

The independent computation reads the log with pymavlink, integrates the gyro with its own
quaternion code (scipy's Rotation: one exponential-map step ``Exp(w_i (t_i - t_{i-1}))`` per
IMU sample ``o < t_i <= o + h``, right-multiplied), starts from the reference sample nearest
``o`` and compares with the one nearest ``o + h`` -- the rule docs/validation.md states.
"""

import json
import math
import pathlib

import numpy as np
import pytest
from numpy.testing import assert_allclose

from driftkf.correction._validation import block_bootstrap_rms, paired_difference, validate_log

REPO = pathlib.Path(__file__).resolve().parent.parent
JOEY = "joeydouglas_2014-10-18_20-44-05.bin"
BEAST = "beastayyg_log_0036_mechanical_failure.bin"


# ------------------------------------------------------------------ independent reference


def _pymavlink_read(path, types):
    """{type: {field: ndarray}} with ``t`` in boot seconds, read by pymavlink only."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path))
    out = {t: {} for t in types}
    first = []
    while True:
        m = conn.recv_match()
        if m is None:
            break
        d = m.to_dict()
        if len(first) < 16 and ("TimeUS" in d or "TimeMS" in d):
            first.append(d["TimeUS"] * 1e-6 if "TimeUS" in d else d["TimeMS"] * 1e-3)
        name = m.get_type()
        if name not in types:
            continue
        d["t"] = d["TimeUS"] * 1e-6 if "TimeUS" in d else d["TimeMS"] * 1e-3
        for k, v in d.items():
            if isinstance(v, (int, float)):
                out[name].setdefault(k, []).append(float(v))
    data = {t: {k: np.asarray(v) for k, v in f.items()} for t, f in out.items()}
    return data, min(first)


def _rotations(att):
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler(
        "ZYX", np.radians(np.stack([att["Yaw"], att["Pitch"], att["Roll"]], axis=1))
    )


def _independent_errors(t_imu, gyro, t_att, R_att, origins, horizon, bias):
    """Per-origin (rotation, tilt, heading) errors in degrees; ``bias(o)`` -> (3,) rad/s."""
    from scipy.spatial.transform import Rotation

    out = []
    for o in origins:
        i0 = int(np.argmin(np.abs(t_att - o)))
        i1 = int(np.argmin(np.abs(t_att - (o + horizon))))
        R = R_att[i0]
        b = bias(o)
        for i in np.nonzero((t_imu > o) & (t_imu <= o + horizon))[0]:
            R = R * Rotation.from_rotvec((gyro[i] - b) * (t_imu[i] - t_imu[i - 1]))
        ref = R_att[i1]
        rot = np.degrees((R.inv() * ref).magnitude())
        za, zb = R.apply([0.0, 0.0, 1.0]), ref.apply([0.0, 0.0, 1.0])
        tilt = np.degrees(math.atan2(np.linalg.norm(np.cross(za, zb)), float(np.dot(za, zb))))
        dyaw = R.as_euler("ZYX")[0] - ref.as_euler("ZYX")[0]
        head = np.degrees(abs((dyaw + math.pi) % (2 * math.pi) - math.pi))
        out.append((rot, tilt, head))
    return np.array(out)


def _check_against_reference(res, data, t0, imu_type, method, horizons, bias, imu_name):
    imu = data[imu_type]
    t_imu = imu["t"] - t0
    gyro = np.stack([imu["GyrX"], imu["GyrY"], imu["GyrZ"]], axis=1)
    att = data["ATT"]
    t_att = att["t"] - t0
    R_att = _rotations(att)
    origins = np.asarray(res.origins_s)
    assert origins.size >= 5
    for h in horizons:
        ref = _independent_errors(t_imu, gyro, t_att, R_att, origins, h, bias)
        for k, metric in enumerate(("attitude_deg", "tilt_deg", "heading_deg")):
            ours = res.errors[(method, float(h), metric, imu_name)]
            ok = np.isfinite(ours)
            assert ok.sum() >= 5
            assert_allclose(ours[ok], ref[ok, k], rtol=1e-6, atol=1e-6)
            row = res.row(method, h, metric, imu_name)
            assert_allclose(row["value"], np.sqrt(np.mean(ref[ok, k] ** 2)), rtol=1e-6)
            assert row["n"] == ok.sum()


def test_raw_baseline_matches_pymavlink_on_joeydouglas(real_data):
    path = real_data / "logs" / JOEY
    res = validate_log(path, horizons=[10, 30], n_origins=8, methods=["raw"])
    data, t0 = _pymavlink_read(path, ["IMU", "IMU2", "ATT"])
    from driftkf.logio import read_log

    assert_allclose(t0, read_log(path).time_origin, atol=1e-9)  # same time axis
    for imu_type in ("IMU", "IMU2"):
        _check_against_reference(
            res, data, t0, imu_type, "raw", [10, 30], lambda o: np.zeros(3), imu_type
        )


def test_ekf_baseline_matches_pymavlink_on_beastayyg(real_data):
    path = real_data / "logs" / BEAST
    res = validate_log(path, horizons=[10, 30], n_origins=8, methods=["ekf", "raw"])
    data, t0 = _pymavlink_read(path, ["IMU", "ATT", "NKF1"])
    nkf = data["NKF1"]
    t_nkf = nkf["t"] - t0
    # EKF2's NKF1 GX/GY/GZ are deg/s; the last estimate at or before the origin, frozen
    gb = np.radians(np.stack([nkf["GX"], nkf["GY"], nkf["GZ"]], axis=1))

    def bias(o):
        return gb[np.nonzero(t_nkf <= o)[0][-1]]

    _check_against_reference(res, data, t0, "IMU", "ekf", [10, 30], bias, "IMU")
    # the EKF's estimate is alive on this log: it must differ from raw
    assert (
        res.row("ekf", 30, "tilt_deg", "IMU")["value"]
        != res.row("raw", 30, "tilt_deg", "IMU")["value"]
    )
    # IMU2 has no EKF core in this log: not scored, with the reason
    r = res.row("ekf", 10, "attitude_deg", "IMU2")
    assert r["value"] is None and "EKF" in r["reason"]


def _simulated_log(path, *, seed, duration, fs, drift, still=False, ekf_bias=None):
    """A DataFlash log: one IMU at ``fs`` Hz, ATT at 10 Hz from the simulated reference."""
    from driftkf import simulation as sim
    from driftkf.logio import write_dataflash

    spec = {
        "seed": seed,
        "duration": duration,
        "sensor": {
            "fs": fs,
            "noise_density": sim.noise_density(0.01, "deg/s/sqrt(Hz)"),
            "accel_noise": 0.05,
        },
        "calibration": {"duration": 120.0 if still else 0.0},
        "motion": {"kind": "flight", "start": 0.0, "turns": int(duration // 60), "hover": 10.0},
        "drift": drift,
        "reference": {"kind": "heading", "sigma": 0.002},
        "outage": [],
    }
    r = sim.simulate(spec)
    t = r.t + 1.0
    step = int(round(fs / 10))
    eul = np.degrees(r.reference[::step].as_euler("ZYX"))
    att = {"t": t[::step], "roll": eul[:, 2], "pitch": eul[:, 1], "yaw": eul[:, 0]}
    write_dataflash(path, [{"t": t, "gyro": r.gyro, "accel": r.accel}], attitude=att)
    return r


def test_raw_baseline_matches_pymavlink_on_a_simulated_log(tmp_path):
    from driftkf import simulation as sim

    path = tmp_path / "sim.bin"
    _simulated_log(
        path,
        seed=3,
        duration=240.0,
        fs=100.0,
        drift=[
            {"kind": "gauss_markov", "sigma": sim.bias_instability(200.0, "deg/h"), "tau": 100.0}
        ],
    )
    res = validate_log(path, horizons=[10, 30], n_origins=6, methods=["raw", "offset"])
    data, t0 = _pymavlink_read(path, ["IMU", "ATT"])
    _check_against_reference(res, data, t0, "IMU", "raw", [10, 30], lambda o: np.zeros(3), None)


# ----------------------------------------------------------------------- protocol rules


def test_origins_follow_the_documented_rules(real_data):
    res = validate_log(real_data / "logs" / JOEY, horizons=[10, 60], n_origins=12, methods=["raw"])
    o = np.asarray(res.origins_s)
    assert o.size == 12 and np.all(np.diff(o) > 0)
    assert o[0] >= 60.0  # at least 60 s of data before the first
    assert o[-1] + 60.0 <= 301.0  # the reference through o + h
    d = res.to_dict()
    assert set(d) == {"path", "origins_s", "results"}
    for r in d["results"]:
        assert set(r) >= {"method", "horizon_s", "metric", "value", "ci_low", "ci_high", "n", "imu"}
        if r["value"] is not None and r["n"] >= 2:
            assert r["ci_low"] <= r["value"] <= r["ci_high"]


def test_parameters_come_from_data_before_the_first_origin_only(tmp_path):
    """Changing the gyro after the first origin cannot change the fitted offset."""
    path = tmp_path / "a.bin"
    _simulated_log(
        path, seed=1, duration=240.0, fs=50.0, drift=[{"kind": "constant", "value": 0.002}]
    )
    from driftkf.correction._log_input import load_log_input

    log = load_log_input(path)
    res_a = validate_log(log, horizons=[10], n_origins=5, methods=["offset"])
    first = res_a.origins_s[0]
    for imu in log.imus:
        for ch in imu.gyro:
            ch.values = np.where(ch.times > first + 1.0, ch.values + 0.01, ch.values)
    res_b = validate_log(log, horizons=[10], n_origins=5, methods=["offset"])
    assert_allclose(res_a.offsets["IMU[0]"], res_b.offsets["IMU[0]"], rtol=0, atol=0)
    assert_allclose(res_a.offsets["IMU[0]"], 0.002, atol=3e-4)  # the constant drift


def test_below_the_minimums_every_method_is_null_with_a_reason(real_data, tmp_path):
    # telemetry gyro at 2.4 Hz: integrating it is meaningless
    res = validate_log(
        real_data / "logs" / "bruno_20211202-132613.tlog", horizons=[10, 30], n_origins=5
    )
    assert res.rows and all(r["value"] is None for r in res.rows)
    assert all("Hz" in r["reason"] for r in res.rows)
    methods = {r["method"] for r in res.rows}
    assert methods == {"raw", "offset", "ekf", "rw", "gm", "noise", "arima", "wavelet-ar", "auto"}
    # too short: 50 s of flight
    path = tmp_path / "short.bin"
    _simulated_log(path, seed=0, duration=50.0, fs=50.0, drift=[])
    res = validate_log(path, horizons=[10], n_origins=5, methods=["raw", "gm"])
    assert all(r["value"] is None and "too short" in r["reason"] for r in res.rows)


def test_cli_json_and_exit_codes(real_data, run_cli, tmp_path):
    code, out, err = run_cli(
        "validate",
        real_data / "logs" / JOEY,
        "--horizons",
        "10,30",
        "--origins",
        "6",
        "--methods",
        "raw,offset",
        "--json",
        "--plot",
        tmp_path / "plots",
    )
    assert code == 0, err
    doc = json.loads(out)
    assert list(doc) == ["logs"] and len(doc["logs"]) == 1
    rows = doc["logs"][0]["results"]
    assert {r["method"] for r in rows} == {"raw", "offset"}
    assert {r["metric"] for r in rows} == {
        "attitude_deg",
        "tilt_deg",
        "heading_deg",
        "inter_imu_rms",
        "still_mean",
    }
    assert (tmp_path / "plots" / "joeydouglas_2014-10-18_20-44-05_validation.png").stat().st_size
    code, out, err = run_cli("validate", real_data / "logs" / JOEY, "--methods", "bogus")
    assert code == 2 and "unknown validation method" in err and err[-1] == "\n"
    code, out, err = run_cli("validate", real_data / "logs" / JOEY, "--horizons", "-5")
    assert code == 2 and err.count("\n") == 1


# -------------------------------------------------------------------------- statistics


def test_block_bootstrap_and_paired_interval():
    rng = np.random.default_rng(0)
    t = np.arange(40.0) * 10.0
    a = 1.0 + 0.1 * rng.standard_normal(40)
    b = a + 0.5  # b worse than a at every origin
    value, lo, hi, n = block_bootstrap_rms(a, t, 30.0)
    assert n == 40 and lo < value < hi
    assert_allclose(value, np.sqrt(np.mean(a**2)), rtol=1e-12)
    p = paired_difference(a, b, t, 30.0)
    assert p["ci_high"] < 0 and p["n"] == 40  # a better than b, beyond the interval
    p = paired_difference(a, a + 0.01 * rng.standard_normal(40), t, 30.0)
    assert p["ci_low"] < 0 < p["ci_high"]  # no difference
    a[3] = np.nan
    assert block_bootstrap_rms(a, t, 30.0)[3] == 39


# ----------------------------------------------- the true model ranks first (simulation)

RANK_METHODS = ["raw", "offset", "rw", "gm"]


def _rank_case(tmp_path, seed, tau):
    """400 Hz gyro, 10 Hz reference, 30 min, no still segment, Gauss-Markov drift."""
    from driftkf import simulation as sim

    path = tmp_path / f"gm_{seed}_{tau:g}.bin"
    _simulated_log(
        path,
        seed=seed,
        duration=1800.0,
        fs=400.0,
        drift=[{"kind": "gauss_markov", "sigma": sim.bias_instability(300.0, "deg/h"), "tau": tau}],
    )
    res = validate_log(path, horizons=[30], n_origins=30, methods=RANK_METHODS)
    path.unlink()
    value = {m: res.row(m, 30, "attitude_deg")["value"] for m in RANK_METHODS}
    paired = {m: res.paired(m, "gm", 30, "attitude_deg", None) for m in RANK_METHODS if m != "gm"}
    return value, paired


@pytest.mark.parametrize("tau", [100.0, 300.0])
def test_true_model_ranks_first_at_30_s(tmp_path, tau):
    """gm (the truth's form, fitted in flight before the first origin) beats raw and offset
    beyond the paired interval, no model that does not nest it (raw, offset, rw) beats it
    beyond the interval, and it has the smallest error of those in 8 seeds of 10 or more.
    (``noise``, gm + a random walk, nests the truth and is left out: on these logs it matched
    gm to within 1.3% in every seed, and its in-flight fit doubles the test's time.)"""
    first = 0
    for seed in range(10):
        value, paired = _rank_case(tmp_path, seed, tau)
        print(
            f"tau {tau:g} seed {seed}: "
            + ", ".join(f"{m} {v:.3f}" for m, v in value.items())
            + " | m - gm: "
            + ", ".join(f"{m} [{p['ci_low']:+.3f}, {p['ci_high']:+.3f}]" for m, p in paired.items())
        )
        for base in ("raw", "offset"):
            assert paired[base]["ci_low"] > 0, (seed, base, paired[base])
        for m in ("raw", "offset", "rw"):
            assert paired[m]["ci_high"] >= 0, (seed, m, paired[m])
        first += value["gm"] <= min(value[m] for m in ("raw", "offset", "rw"))
    assert first >= 8


def test_one_causal_pass_equals_the_batch_filter_at_every_origin():
    """The event filter (predicts merged between measurements) gives the state of
    driftkf.kalman.batch_filter run over every grid step up to each origin."""
    from driftkf.correction._drift_filter import attitude_axis_filter, reference_slots
    from driftkf.correction._log_input import load_log_input
    from driftkf.correction._validation import _causal_states, _Protocol
    from driftkf.kalman import batch_filter

    demo = REPO / "logs" / "demo.bin"
    if not demo.exists():
        pytest.skip("logs/demo.bin not generated")
    log = load_log_input(demo)
    proto = _Protocol(log, "ATT", [10.0, 30.0], 6, None, None)
    imu = proto.imus[0]
    t_ref, z, r_att = proto.measurements(imu)
    models, _ = proto.fit_models(imu, "gm")
    slots = imu.grid.slots[np.searchsorted(imu.times, proto.origins, side="right") - 1]
    for i, ch in enumerate(imu.channels):
        m, index, _, zs = attitude_axis_filter(
            imu.grid,
            imu.times,
            t_ref,
            z[:, i],
            float(r_att[i]),
            ch,
            models[ch.axis],
            proto.segments,
        )
        x = _causal_states(
            m,
            reference_slots(imu.grid, imu.times, t_ref),
            z[:, i],
            imu.grid.slots[imu.still],
            ch.values[imu.still],
            slots,
        )
        ref = np.array(
            [
                batch_filter(
                    zs[: s + 1],
                    F=m.F,
                    H=m.H,
                    Q=m.Q,
                    R=m.R,
                    x0=m.x0,
                    P0=m.P0,
                    store="readout",
                    readout=index.readout(0),
                    steady_state=False,
                ).x_last
                for s in slots
            ]
        )
        assert_allclose(x, ref, rtol=1e-9, atol=1e-12)


# --------------------------------------------------- summary.json: out of sample only


@pytest.fixture(scope="module")
def demo_corrected(tmp_path_factory):
    demo = REPO / "logs" / "demo.bin"
    if not demo.exists():
        pytest.skip("logs/demo.bin not generated")
    from driftkf.cli import main

    out = {}
    for name, extra in (("gm", []), ("auto", ["--fit", "auto"]), ("off", ["--no-validate"])):
        d = tmp_path_factory.mktemp(name) / "out"
        assert main(["correct", str(demo), "-o", str(d), "--no-plots", "--quiet", *extra]) == 0
        out[name] = json.loads((d / "summary.json").read_text())
    return out


def test_correct_headline_metrics_are_a_validation(demo_corrected):
    s = demo_corrected["gm"]
    v = s["metrics"]["validation"]
    assert v["method"] == "gm" and v["horizons_s"] == [10.0, 30.0]
    assert {r["method"] for r in v["results"]} == {"gm", "raw", "offset", "ekf"}
    first = v["origins_s"][0]
    assert first >= 60.0
    # gm was refitted on data before the first origin (the demo's first still segment)
    for fits in v["fits"].values():
        seg = fits["gm"].split("still segment ")[1].split(" s")[0]
        assert float(seg.split("-")[1]) <= first
    # in-sample figures are labelled so
    assert set(s["metrics"]) == {"validation", "validation_reason"}
    assert {"still", "allan", "between_imus", "autopilot_bias"} <= set(s["in_sample"])
    # one paired comparison per IMU, horizon and scored baseline (ekf: none in this log)
    comps = v["comparisons"]
    assert {(c["imu"], c["horizon_s"], c["baseline"]) for c in comps} == {
        (imu, h, b) for imu in ("IMU[0]", "IMU[1]") for h in (10.0, 30.0) for b in ("raw", "offset")
    }
    for c in comps:
        assert c["n"] >= 10 and c["verdict"] in ("better", "worse", "no significant difference")
        assert c["ci_low"] <= c["difference"] <= c["ci_high"]
    assert "deg/s" in s["drift_sentence"] and "deg/h" in s["drift_sentence"]


def test_correct_no_validate_says_so(demo_corrected):
    s = demo_corrected["off"]
    assert s["metrics"]["validation"] is None
    assert "--no-validate" in s["metrics"]["validation_reason"]


def test_fit_auto_is_never_worse_than_the_best_baseline(demo_corrected):
    s = demo_corrected["auto"]
    v = s["metrics"]["validation"]
    assert v["method"] == "auto"
    sel = s["models"]["provenance"]["selection"]
    assert sel["by"] == "validation before the first origin"
    for imu in ("IMU[0]", "IMU[1]"):
        assert sel[imu]["chosen"] in sel[imu]["candidates"]
        assert v["auto"][imu]["chosen"] == sel[imu]["chosen"]
    best = [c for c in v["comparisons"] if c["best_baseline"]]
    assert len(best) == 4
    for c in best:
        assert c["n"] >= 10
        assert c["verdict"] != "worse", c


def test_correct_reports_no_validation_with_the_reason(real_data, tmp_path, run_cli):
    """A telemetry log (2.4 Hz gyro) is corrected on its still segment; validation is null."""
    code, out, err = run_cli(
        "correct",
        real_data / "logs" / "bruno_20211202-132613.tlog",
        "-o",
        tmp_path / "o",
        "--no-plots",
    )
    assert code == 0, err
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["metrics"]["validation"] is None
    assert "Hz" in s["metrics"]["validation_reason"]
    assert "out-of-sample validation: none" in out
    assert "not validated out of sample" in s["drift_sentence"]


# ------------------------------------------------------------------- every real log


def test_every_real_log_reports_every_method_or_a_reason(real_data):
    from driftkf.correction._validation import VALIDATION_METHODS, VALIDATION_METRICS

    logs = sorted(
        p for p in (real_data / "logs").iterdir() if p.suffix.lower() in (".bin", ".tlog")
    )
    assert len(logs) >= 10
    scored_logs = 0
    for path in logs:
        res = validate_log(path, horizons=[10, 30], n_origins=6)
        keys = {(r["method"], r["horizon_s"], r["metric"]) for r in res.rows}
        metrics = [m for m in VALIDATION_METRICS if res.multi_imu or m != "inter_imu_rms"]
        assert keys == {
            (m, h, k) for m in VALIDATION_METHODS for h in (10.0, 30.0) for k in metrics
        }, path.name
        for r in res.rows:
            assert (r["value"] is None) == bool(r.get("reason")), (path.name, r)
        if any(r["method"] == "raw" and r["value"] is not None for r in res.rows):
            scored_logs += 1
    # the three flight logs and nothing shorter than the documented minimum
    assert scored_logs == 3


def test_correct_without_still_segment_validates(real_data, tmp_path, run_cli):
    code, out, err = run_cli(
        "correct", real_data / "logs" / JOEY, "-o", tmp_path / "o", "--no-plots"
    )
    assert code == 0, err
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["still_segments"] == []
    v = s["metrics"]["validation"]
    assert v is not None and {r["method"] for r in v["results"]} == {"gm", "raw", "offset", "ekf"}
    assert any(c["best_baseline"] for c in v["comparisons"])
    assert "deg/h" in s["drift_sentence"] and s["drift_sentence"] in out.replace("\n  ", " ")


def test_docs_worked_example_runs_verbatim(run_cli):
    """docs/validation.md: the command of the worked example, and the lines it shows."""
    doc = (REPO / "docs" / "validation.md").read_text()
    example = doc.split("## Worked example")[1]
    cmd = example.split("```sh\n")[1].split("\n```")[0].strip()
    shown = example.split("```text\n")[1].split("\n```")[0].splitlines()
    assert cmd.startswith("driftkf validate logs/demo.bin")
    if not (REPO / "logs" / "demo.bin").exists():
        pytest.skip("logs/demo.bin not generated")
    import os

    cwd = os.getcwd()
    os.chdir(REPO)
    try:
        code, out, err = run_cli(*cmd.split()[1:])
    finally:
        os.chdir(cwd)
    assert code == 0, err
    lines = out.splitlines()
    for line in shown:
        if line == "...":
            continue
        words = line.split()
        match = [o for o in lines if o.split()[: len(words) - 5] == words[: len(words) - 5]]
        assert match, line
        got = match[0].split()
        assert len(got) == len(words), (line, match[0])
        for a, b in zip(words, got, strict=True):
            try:
                assert_allclose(float(b), float(a), rtol=2e-3)
            except ValueError:
                assert a == b, (line, match[0])


@pytest.mark.parametrize("name", [JOEY, BEAST])
def test_auto_is_not_worse_than_the_best_baseline_on_flight_logs(real_data, name):
    """Real flight logs without a still segment: auto, chosen on the data before the first
    origin, is never worse than the best of raw, offset, ekf beyond the paired interval."""
    from driftkf.correction._validation import compare_with_baselines

    res = validate_log(
        real_data / "logs" / name,
        horizons=[10, 30],
        n_origins=30,
        methods=["auto", "raw", "offset", "ekf"],
    )
    best = [c for c in compare_with_baselines(res, "auto") if c["best_baseline"]]
    assert len(best) == 4  # 2 IMUs x 2 horizons
    for c in best:
        assert c["n"] >= 10
        assert c["verdict"] != "worse", (c, res.chosen)


@pytest.mark.parametrize("shuffle", [False, True])
def test_still_piece_mask_equals_the_comparison_mask(shuffle):
    """The binary-search mask of validation's offset equals comparing every sample, on sorted
    times with repeated stamps and piece edges on samples, and on unsorted times."""
    from driftkf.correction._validation import _in_pieces

    rng = np.random.default_rng(3)
    t = np.sort(np.round(rng.uniform(0.0, 100.0, 5000), 1))  # rounding repeats stamps
    if shuffle:
        t = rng.permutation(t)
    pieces = [(2.0, 7.5), (7.5, 9.0), (t[10], t[10]), (50.05, 60.0), (99.0, 120.0)]
    expected = np.zeros(t.size, bool)
    for a, b in pieces:
        expected |= (t >= a) & (t <= b)
    np.testing.assert_array_equal(_in_pieces(t, pieces), expected)
    assert not _in_pieces(t, []).any()
