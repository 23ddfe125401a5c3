"""driftkf evaluate / fit: outputs, JSON contract, plots, and every bad input as exit code 2."""

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from conftest import REPO
from driftkf import ARIMADrift, WaveletARDrift, load_model, load_series
from driftkf._output import MANIFEST_NAME

DEMO = REPO / "logs" / "demo_drift.npz"


def one_line_error(code, err):
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err


def test_evaluate_json_results(run_cli):
    code, out, err = run_cli(
        "evaluate", DEMO, "--json", "--horizon", "5", "--origins", "40", "--protocol", "both"
    )
    assert code == 0, err
    d = json.loads(out)
    rows = {(r["method"], r["protocol"]) for r in d["results"]}
    assert {
        ("arima", "causal"),
        ("arima", "whole-record"),
        ("wavelet-ar", "causal"),
        ("wavelet-ar", "whole-record"),
        ("persistence", "causal"),
        ("mean", "causal"),
        ("trailing-mean", "causal"),
        ("offset", "causal"),
        ("ar1", "causal"),
    } == rows
    for r in d["results"]:
        assert r["horizon"] == 5 and r["origins"] == 40 and r["rmse"] > 0
        assert r["ci_low"] <= r["rmse"] <= r["ci_high"]
        assert r["ratio_ci_low"] <= r["ratio_to_best_baseline"] <= r["ratio_ci_high"]
        assert (r["label"] == "whole-record (sees the test data)") == (
            r["protocol"] == "whole-record"
        )
    assert d["best_baseline"] in {"persistence", "mean", "trailing-mean", "offset", "ar1"}


def test_evaluate_default_protocol_is_causal(run_cli):
    code, out, err = run_cli(
        "evaluate", DEMO, "--json", "--horizon", "3", "--origins", "20", "--bootstrap", "200"
    )
    assert code == 0, err
    d = json.loads(out)
    assert {r["protocol"] for r in d["results"]} == {"causal"}
    assert d["bootstrap"]["n_boot"] == 200


def test_evaluate_text_table_matches_api(run_cli):
    code, out, err = run_cli(
        "evaluate",
        DEMO,
        "--method",
        "arima",
        "--protocol",
        "causal",
        "--origins",
        "30",
        "--average",
        "2",
    )
    assert code == 0, err
    from driftkf import evaluate

    ev = evaluate(
        load_series(DEMO, average=2), {"arima": ARIMADrift()}, n_origins=30, protocols=["causal"]
    )
    assert ev.table() in out


def test_evaluate_plot_writes_figures_and_refuses_existing(run_cli, tmp_path):
    out_dir = tmp_path / "figs"
    code, out, err = run_cli(
        "evaluate", DEMO, "--origins", "20", "--average", "10", "--plot", out_dir
    )
    assert code == 0, err
    names = sorted(p.name for p in out_dir.iterdir() if p.name != MANIFEST_NAME)
    assert (out_dir / MANIFEST_NAME).is_file()  # driftkf's marker: --force may replace it
    assert names == sorted(
        [
            "raw_series.png",
            "differenced_series.png",
            "forecast_vs_measured.png",
            "forecast_error.png",
            "wavelet_parts.png",
        ]
    )
    assert all((out_dir / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for n in names)
    code, out, err = run_cli("evaluate", DEMO, "--origins", "20", "--plot", out_dir)
    one_line_error(code, err)
    code, out, err = run_cli(
        "evaluate",
        DEMO,
        "--origins",
        "20",
        "--average",
        "10",
        "--method",
        "arima",
        "--plot",
        out_dir,
        "--force",
    )
    assert code == 0, err
    assert "wavelet_parts.png" not in {p.name for p in out_dir.iterdir()}


@pytest.mark.parametrize(
    "method,extra",
    [
        ("arima", ["--order", "3,1,0"]),
        ("arima", ["--order", "auto", "--criterion", "bic"]),
        ("wavelet-ar", ["--ar-order", "2", "--protocol", "whole-record"]),
    ],
)
def test_fit_writes_model_equal_to_api(run_cli, tmp_path, method, extra):
    path = tmp_path / "m.json"
    code, out, err = run_cli("fit", DEMO, "--method", method, *extra, "--average", "20", "-o", path)
    assert code == 0, err
    m = load_model(path)
    y = np.load(DEMO)["gyro"]
    if method == "arima":
        ref = ARIMADrift(order=m.order, criterion=m.criterion, average=20).fit(y, fs=1.0)
    else:
        ref = WaveletARDrift(ar_order=2, protocol="whole-record", average=20).fit(y, fs=1.0)
    assert m.dt_ == 20.0 and m.average == 20
    assert_allclose(m.forecast(6), ref.forecast(6), rtol=1e-6)
    assert m.summary().splitlines()[0] in out
    code, out, err = run_cli("fit", DEMO, "--method", method, *extra, "-o", path)
    one_line_error(code, err)  # exists, no --force
    code, out, err = run_cli("fit", DEMO, "--method", method, *extra, "-o", path, "--force")
    assert code == 0, err


@pytest.fixture
def bad_files(tmp_path):
    rng = np.random.default_rng(0)
    files = {}
    files["empty"] = tmp_path / "empty.npy"
    np.save(files["empty"], np.empty(0))
    files["short"] = tmp_path / "short.npy"
    np.save(files["short"], rng.normal(size=12))
    files["nan"] = tmp_path / "nan.npy"
    np.save(files["nan"], np.r_[rng.normal(size=500), np.nan])
    files["inf"] = tmp_path / "inf.npy"
    np.save(files["inf"], np.r_[rng.normal(size=500), np.inf])
    files["constant"] = tmp_path / "constant.npy"
    np.save(files["constant"], np.full(500, 0.01))
    files["two_cols"] = tmp_path / "two.npy"
    np.save(files["two_cols"], rng.normal(size=(500, 2)))
    files["npz"] = tmp_path / "a.npz"
    np.savez(files["npz"], gyro=rng.normal(size=500), fs=np.float64(1.0))
    files["unknown"] = tmp_path / "a.mat"
    files["unknown"].write_bytes(b"MATLAB 5.0")
    files["text_csv"] = tmp_path / "a.csv"
    files["text_csv"].write_text("rate\n0.1\nabc\n0.3\n")
    return files


@pytest.mark.parametrize("command", ["evaluate", "fit"])
@pytest.mark.parametrize(
    "case,args",
    [
        ("empty", []),
        ("short", ["--method", "arima", "--order", "6,1,0"]),
        ("nan", []),
        ("inf", []),
        ("constant", []),
        ("two_cols", []),
        ("two_cols", ["--column", "7"]),
        ("npz", ["--key", "nokey"]),
        ("unknown", []),
        ("text_csv", []),
        ("missing", []),
        ("npz", ["--method", "nosuch"]),
        ("npz", ["--method", "arima", "--order", "1,x,0"]),
    ],
)
def test_bad_input_is_one_line_exit_2(run_cli, bad_files, tmp_path, command, case, args):
    path = bad_files.get(case, tmp_path / "missing.npy")
    series_opts = ["--fs", "1"] if case != "npz" else []
    series_opts += ["--units", "rad/s"]
    cmd = [command, path, *series_opts, *args]
    if command == "fit":
        if "--method" not in args:
            cmd += ["--method", "arima"]
        cmd += ["-o", tmp_path / "out.json"]
    code, out, err = run_cli(*cmd)
    one_line_error(code, err)
    assert not (tmp_path / "out.json").exists()
