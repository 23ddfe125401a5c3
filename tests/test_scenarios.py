"""Every scenario file, run end to end, and the estimators compared within each run.

Pass criteria compare estimators of the same run (same simulated data, same
attitude filter), never fixed numbers. Metrics are RMS over every filter
step of every Monte-Carlo run of the scenario (``estimation.runs``).
"""

import glob
import json
import os

import pytest

from driftkf import InputError, load_scenario, run_scenario
from driftkf.scenarios import ESTIMATORS, parse_scenario

from conftest import REPO

SCENARIOS = sorted(glob.glob(os.path.join(REPO, "scenarios", "*.toml")))
NAMES = [os.path.splitext(os.path.basename(p))[0] for p in SCENARIOS]


def _noise_models_available():
    from driftkf import models
    return hasattr(models, "NoiseSum")


@pytest.fixture(scope="module")
def reports():
    """Each scenario run once for the whole module (the expensive part)."""
    return {name: run_scenario(path) for name, path in zip(NAMES, SCENARIOS)}


def test_there_are_at_least_eight_scenarios_covering_the_processes():
    assert len(SCENARIOS) >= 8
    kinds = set()
    for p in SCENARIOS:
        spec = load_scenario(p)
        kinds |= {c["kind"] for c in spec["drift"]}
        if spec["motion"]["kind"] == "flight":
            assert spec["outage"], f"{p}: a flight scenario needs an outage"
    assert {"gauss_markov", "random_walk", "flicker", "arima", "temperature", "steps"} <= kinds
    assert any(load_scenario(p)["sensor"]["fs"] >= 1000 for p in SCENARIOS)
    assert any(load_scenario(p)["sensor"]["dead_axes"] for p in SCENARIOS)


@pytest.mark.parametrize("name", NAMES)
def test_every_estimator_runs(reports, name):
    rep = reports[name]
    for r in rep.results:
        if r["estimator"] == "noise" and not _noise_models_available():
            continue
        assert r["ok"], f"{name}: {r['estimator']} failed: {r.get('error')}"
        assert r["att_rmse_deg"] >= 0 and r["drift_rmse_degh"] >= 0
        assert len(r["outage_end_err_deg"]) == len(rep.outages)


# The oracle is the Kalman filter built on the true drift process: its expected error is the
# smallest possible. On one finite set of runs another estimator can be luckier; 10 % of the
# oracle's pooled attitude RMSE covers that (the largest gap seen over seeds was ~5 %).
# saturated_axis is excluded: saturation is not part of any drift model, the oracle's included,
# so nothing is optimal there and the test would check nothing about the harness.
ORACLE_MARGIN = 0.10


@pytest.mark.parametrize("name", [n for n in NAMES if n != "saturated_axis"])
def test_oracle_is_never_beaten_by_more_than_noise(reports, name):
    rep = reports[name]
    oracle = rep.result("oracle")["att_rmse_deg"]
    for r in rep.results:
        if r["ok"] and r["estimator"] != "oracle":
            assert oracle <= (1 + ORACLE_MARGIN) * r["att_rmse_deg"], (
                f"{name}: {r['estimator']} {r['att_rmse_deg']:.4f} deg beats the oracle {oracle:.4f}")


# Coloured drift (Gauss-Markov sums, flicker): fitted models should beat the random-walk bias
# state the autopilots use, on attitude error inside the outages (where only the drift
# prediction holds the attitude). Required everywhere: the noise model (a GMWM Gauss-Markov
# sum). Required where the paper's models are fitted on block means of 0.5 s or more: the better
# of ARIMA / wavelet-AR. Not required at 1 kHz with 0.2 s steps (highrate_1khz), where the block
# means are dominated by white noise and both fit little more than it (see docs/scenarios.md).
COLOURED = {"flight_coloured": True, "bench_still": True, "highrate_1khz": False}


@pytest.mark.parametrize("name", sorted(COLOURED))
def test_fitted_models_beat_random_walk_bias_on_coloured_drift(reports, name):
    rep = reports[name]
    rw = rep.result("rw")["att_rmse_in_outage_deg"]
    if COLOURED[name]:
        paper = min(rep.result(e)["att_rmse_in_outage_deg"] for e in ("arima", "wavelet-ar"))
        assert paper < rw, f"{name}: best of ARIMA/wavelet-AR {paper:.4f} vs random walk {rw:.4f}"
    if not _noise_models_available():
        pytest.skip("driftkf.models.NoiseSum (noise models) not in this build")
    noise = rep.result("noise")["att_rmse_in_outage_deg"]
    assert noise < rw, f"{name}: noise model {noise:.4f} vs random walk {rw:.4f}"


# Pure random walk: the fitted random-walk models (process noise from the calibration segment)
# should be within 10 % of the oracle. Their only handicap is the estimated q from a 30-minute
# calibration; the filter's error is flat near the optimal q, so 10 % is generous but not empty
# (the badly tuned autopilot default and the mean-reverting ARIMA are outside it).
RW_MARGIN = 0.10


def test_fitted_random_walk_is_close_to_the_oracle(reports):
    rep = reports["random_walk"]
    oracle = rep.result("oracle")["att_rmse_deg"]
    assert rep.result("rw")["att_rmse_deg"] <= (1 + RW_MARGIN) * oracle
    if _noise_models_available():
        assert rep.result("noise")["att_rmse_deg"] <= (1 + RW_MARGIN) * oracle


def test_no_compensation_is_worst_where_drift_is_large(reports):
    """A harness check with a known answer: ignoring a 300 deg/h random walk is the worst choice."""
    rep = reports["random_walk"]
    none = rep.result("none")["att_rmse_deg"]
    assert all(none > r["att_rmse_deg"] for r in rep.results if r["ok"] and r["estimator"] != "none")


def test_dead_axis_is_reported_and_not_modelled(reports):
    rep = reports["dead_axis"]
    assert rep.live_axes == [0, 1]
    assert any("axis z is dead" in n for n in rep.notes)
    assert all(len(r["models"]) == 2 for r in rep.results if r["ok"])


def test_cli_scenario_run_json(run_cli):
    path = os.path.join(REPO, "scenarios", "dead_axis.toml")
    code, out, err = run_cli("scenario", "run", path, "--json", "--estimators", "none,rw,oracle")
    assert code == 0, err
    d = json.loads(out)
    rows = d["scenarios"][0]["results"]
    assert [r["estimator"] for r in rows] == ["none", "rw", "oracle"]
    assert {"att_rmse_deg", "att_rmse_in_outage_deg", "att_rmse_outside_deg", "drift_rmse_degh",
            "forecast_rmse_degh", "outage_end_err_deg"} <= set(rows[1])


def test_cli_bad_scenario_is_one_line_exit_2(run_cli, tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('duration = 10\n[sensor]\nfs = -1\n[[drift]]\nkind = "constant"\nvalue = 0\n')
    code, out, err = run_cli("scenario", "run", p)
    assert code == 2
    assert "sensor.fs" in err and len(err.strip().splitlines()) == 1


# ---- parsing -----------------------------------------------------------------------------------

GOOD = {
    "duration": 100.0,
    "calibration": {"duration": 100.0},
    "sensor": {"fs": 10.0},
    "drift": [{"kind": "gauss_markov", "sigma": 10.0, "tau": 50.0, "unit": "deg/h"}],
}


def _with(path, value):
    import copy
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


@pytest.mark.parametrize("path, value, field", [
    ("sensor.fs", -1.0, "sensor.fs"),
    ("sensor.fs", "fast", "sensor.fs"),
    ("sensor", _DELETE, "sensor"),
    ("duration", _DELETE, "duration"),
    ("drift.0.kind", "pink", "drift[0].kind"),
    ("drift.0.tau", [1.0, 2.0], "drift[0].tau"),
    ("drift.0.unit", "furlong/fortnight", "drift[0].unit"),
    ("drift.0.sigmaa", 1.0, "drift[0].sigmaa"),
    ("sensor.noise_density_unit", "deg/h", "sensor.noise_density_unit"),
    ("estimation", {"step": 0.25}, "estimation.step"),
    ("estimation", {"estimators": ["kalman"]}, "estimation.estimators"),
    ("motion", {"kind": "flight"}, "outage"),
    ("outage", [{"start": 50.0, "end": 40.0}], "outage[0].end"),
    ("typo", 1, "typo"),
])
def test_bad_field_is_named(path, value, field):
    with pytest.raises(InputError) as exc:
        parse_scenario(_with(path, value), source="bad.toml")
    assert f"bad.toml: {field}" in str(exc.value)


def test_load_scenario_bad_toml_and_missing_file(tmp_path):
    p = tmp_path / "x.toml"
    p.write_text("duration = = 3\n")
    with pytest.raises(InputError, match="x.toml: not valid TOML"):
        load_scenario(p)
    with pytest.raises(FileNotFoundError):
        load_scenario(tmp_path / "missing.toml")
