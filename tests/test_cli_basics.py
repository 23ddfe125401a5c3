"""The command line's contract: one-line errors with exit code 2, and the describe command."""

import json

import numpy as np

from conftest import REPO


def test_describe_demo_series(run_cli):
    code, out, err = run_cli("describe", REPO / "logs" / "demo_drift.npz", "--json")
    assert code == 0, err
    info = json.loads(out)
    d = np.load(REPO / "logs" / "demo_drift.npz")
    assert info["samples"] == d["gyro"].size and info["fs_hz"] == float(d["fs"])
    assert np.isclose(info["mean"], d["gyro"].mean(), rtol=1e-12)


def test_bad_input_is_one_line_and_exit_2(run_cli, tmp_path):
    p = tmp_path / "nan.npy"
    np.save(p, np.array([1.0, np.nan, 3.0]))
    for args in (["describe", p, "--fs", "1", "--units", "rad/s"],
                 ["describe", tmp_path / "missing.npy", "--fs", "1"],
                 ["describe", p, "--fs", "abc"],
                 ["nosuchcommand"]):
        code, out, err = run_cli(*args)
        assert code == 2, (args, out, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
