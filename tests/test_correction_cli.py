"""The ``driftkf correct`` and ``driftkf fit LOG`` commands, on the repository's demo log
(simulated, with its true drift in logs/demo_truth.npz) and on bad input."""

import hashlib
import json

import numpy as np
import pytest

from conftest import REPO

DEMO = REPO / "logs" / "demo.bin"
TRUTH = REPO / "logs" / "demo_truth.npz"

pytestmark = pytest.mark.skipif(not DEMO.exists(), reason="logs/demo.bin not generated")


def _sha(p):
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def demo_outputs(tmp_path_factory):
    """The demo log corrected in the auto mode (still) and with the ATT reference."""
    from driftkf.correction import correct_log, write_correction

    base = tmp_path_factory.mktemp("demo")
    out = {}
    for ref in ("auto", "ATT"):
        r = correct_log(DEMO, reference=ref)
        write_correction(r, base / ref, plots=(ref == "auto"))
        out[ref] = (r, base / ref)
    return out


def _truth_at(result):
    tr = np.load(TRUTH)
    out = {}
    for c in result.channels:
        k = int(c.imu[-2])
        out[c.name] = np.interp(c.times, tr["t"], tr[f"drift{k}"][:, "xyz".index(c.axis)])
    return out


@pytest.mark.parametrize("ref", ["auto", "ATT"])
def test_demo_drift_estimate_beats_no_correction_against_the_truth(demo_outputs, ref):
    """On still segments the estimate is within half the true drift's size, per axis. In
    flight: with the reference, closer to the truth than no correction on every axis;
    in still mode (the drift is only predicted between still periods from the model,
    and an axis whose drift wanders back toward zero in flight can be worse than no
    correction) on at least 4 of the 6 axes."""
    result, _ = demo_outputs[ref]
    truth = _truth_at(result)
    better_in_flight = 0
    for c in result.channels:
        still = np.zeros(c.times.shape, bool)
        for a, b in result.still_segments:
            still |= (c.times >= a) & (c.times <= b)
        err = c.drift - truth[c.name]
        rms_true = np.sqrt(np.mean(truth[c.name] ** 2))
        assert np.sqrt(np.mean(err[still] ** 2)) < 0.5 * rms_true, c.name
        better = np.sqrt(np.mean(err[~still] ** 2)) < np.sqrt(np.mean(truth[c.name][~still] ** 2))
        if ref == "ATT":
            assert better, c.name
        better_in_flight += better
    assert better_in_flight >= (6 if ref == "ATT" else 4)


def test_demo_attitude_mode_beats_still_mode_in_flight(demo_outputs):
    """With the reference the drift is tracked through the flight instead of predicted."""
    still_r, _ = demo_outputs["auto"]
    att_r, _ = demo_outputs["ATT"]
    assert still_r.mode == "still" and att_r.mode == "attitude"
    truth = _truth_at(att_r)
    better = 0
    for c in att_r.channels:
        moving = np.ones(c.times.shape, bool)
        for a, b in att_r.still_segments:
            moving &= ~((c.times >= a) & (c.times <= b))
        e_att = np.sqrt(np.mean((c.drift - truth[c.name])[moving] ** 2))
        e_still = np.sqrt(np.mean((still_r.channel(c.name).drift - truth[c.name])[moving] ** 2))
        better += e_att < e_still
    assert better >= 5  # of 6 axes


def test_demo_outputs_and_summary(demo_outputs):
    result, out = demo_outputs["auto"]
    names = {p.name for p in out.iterdir()}
    assert {
        "corrected.csv",
        "corrected.bin",
        "summary.json",
        "raw_vs_corrected.png",
        "drift.png",
        "allan.png",
    } <= names
    s = json.loads((out / "summary.json").read_text())
    assert s["sha256"] == _sha(DEMO)
    assert s["in_sample"]["between_imus"]
    for m in s["in_sample"]["between_imus"].values():
        assert m["corrected_rms"] < m["raw_rms"]
    for a in s["in_sample"]["allan"].values():
        assert len(a["tau_s"]) == len(a["raw"]) == len(a["corrected"]) > 3


def test_cli_correct_refuses_existing_outdir_and_force_replaces(run_cli, tmp_path):
    out = tmp_path / "out"
    before = _sha(DEMO)
    code, stdout, err = run_cli("correct", DEMO, "-o", out, "--no-plots")
    assert code == 0, err
    assert (out / "corrected.bin").exists()
    assert "still mode" in stdout and "residual mean" in stdout  # the report
    assert "correct demo.bin" in err  # the progress bar
    code, _, err = run_cli("correct", DEMO, "-o", out, "--quiet", "--no-plots")
    assert code == 2 and "exists" in err and "--force" in err
    code, stdout, err = run_cli("correct", DEMO, "-o", out, "--quiet", "--no-plots", "--force")
    assert code == 0, err
    assert stdout == "" and err == ""  # --quiet silences both
    assert _sha(DEMO) == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp")]


def test_cli_many_logs_one_bad_reports_it_and_keeps_the_others(run_cli, tmp_path):
    bad = tmp_path / "broken.bin"
    bad.write_bytes(b"this is not a log at all\n" * 100)
    out = tmp_path / "many"
    code, stdout, err = run_cli(
        "correct", DEMO, bad, "-o", out, "--workers", "2", "--no-plots", "--quiet"
    )
    assert code == 1
    assert "broken.bin" in err
    assert (out / "demo" / "corrected.csv").exists()
    assert not (out / "broken").exists()


def test_cli_fit_log_then_correct_with_the_model_file(run_cli, tmp_path):
    model = tmp_path / "m.json"
    code, stdout, err = run_cli("fit", DEMO, "--method", "gm", "--channel", "IMU[0]", "-o", model)
    assert code == 0, err
    d = json.loads(model.read_text())
    assert d["format"] == "driftkf-models"
    assert sorted(d["models"]) == ["IMU[0].GyrX", "IMU[0].GyrY", "IMU[0].GyrZ"]
    assert d["provenance"]["sha256"] == _sha(DEMO)
    # IMU[1] has no model in the file: a clear error, no output
    code, _, err = run_cli("correct", DEMO, "--model", model, "-o", tmp_path / "o", "--quiet")
    assert code == 2 and "no model for IMU[1]" in err
    assert not (tmp_path / "o").exists()


def test_cli_fit_log_segment_too_short_says_how_much_is_needed(run_cli, tmp_path):
    code, _, err = run_cli(
        "fit", DEMO, "--method", "arima", "--segment", "10:11", "-o", tmp_path / "m.json"
    )
    assert code == 2
    assert "needs at least" in err and " s of still data" in err


def test_cli_correct_explicit_missing_reference_is_an_error(run_cli, tmp_path):
    code, _, err = run_cli(
        "correct", DEMO, "--reference", "ATTITUDE", "-o", tmp_path / "o", "--quiet"
    )
    assert code == 2 and "ATTITUDE" in err


def test_sensors_in_parallel_processes_give_the_same_result(monkeypatch, demo_outputs):
    """Forked per-sensor estimation (used on big logs) equals the in-turn run exactly."""
    import driftkf.correction._pipeline as corr

    serial, _ = demo_outputs["auto"]
    monkeypatch.setattr(corr, "PARALLEL_MIN_SAMPLES", 0)
    monkeypatch.setattr(corr.os, "cpu_count", lambda: 2)
    par = corr.correct_log(DEMO, models=serial.models)
    monkeypatch.setattr(corr, "PARALLEL_MIN_SAMPLES", 10**12)
    ser = corr.correct_log(DEMO, models=serial.models)
    assert [c.name for c in par.channels] == [c.name for c in ser.channels]
    for a, b in zip(par.channels, ser.channels, strict=True):
        np.testing.assert_array_equal(a.drift, b.drift)
        np.testing.assert_array_equal(a.drift_std, b.drift_std)
