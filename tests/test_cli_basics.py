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
    for args in (
        ["describe", p, "--fs", "1", "--units", "rad/s"],
        ["describe", tmp_path / "missing.npy", "--fs", "1"],
        ["describe", p, "--fs", "abc"],
        ["nosuchcommand"],
    ):
        code, out, err = run_cli(*args)
        assert code == 2, (args, out, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err


def _inspect_json(run_cli, path):
    code, out, err = run_cli("inspect", path, "--json")
    assert code == 0, err
    return json.loads(out)


def test_inspect_json_armed_is_always_a_list(run_cli, real_data):
    import driftkf

    demo = _inspect_json(run_cli, REPO / "logs" / "demo.bin")  # the demo log records no arming
    assert demo["armed"] == [] and demo["armed_logged"] is False
    for name in (
        "beastayyg_sample.bin",
        "bruno_00061-2021-11-21_18-03-38.bin",
        "bruno_2021-12-08-14-59-44.tlog",
    ):
        path = real_data / "logs" / name
        got = _inspect_json(run_cli, path)
        armed = driftkf.read_log(path).armed
        assert isinstance(got["armed"], list)
        assert got["armed_logged"] is (armed is not None)
        assert got["armed"] == [[a, b] for a, b in (armed or [])]


def test_fit_help_names_log_inputs_and_old_channel_names(run_cli):
    code, out, _ = run_cli("fit", "--help")
    assert code == 0
    text = " ".join(out.split())
    assert ".tlog" in text and ".bin" in text
    assert "IMU.GyrX" in text and "IMU[0].GyrX" in text
