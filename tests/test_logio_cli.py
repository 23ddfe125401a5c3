"""driftkf inspect / export-channels on real logs and on bad input."""

import csv
import json

import numpy as np
import pytest

from _logio_reference import reference

pytestmark = pytest.mark.real_data


@pytest.mark.parametrize(
    "name", ["bruno_2021-12-08_15-42-00.bin", "codelever_2013-10-13_16-58-51.tlog"]
)
def test_inspect_json_matches_pymavlink(real_data, run_cli, name):
    path = real_data / "logs" / name
    code, out, err = run_cli("inspect", path, "--json")
    assert code == 0, err
    doc = json.loads(out)
    ref = reference(path)["channels"]
    rows = {c["name"]: c for c in doc["channels"]}
    gyro_accel = {n for n in rows if not n.endswith(".T") and not n.endswith(".temperature")}
    assert gyro_accel == {n for n in ref if not n.endswith(".T")}
    for n in gyro_accel:
        row = rows[n]
        t_ref, v_ref = ref[n]
        assert row["count"] == len(v_ref)
        assert set(row) >= {"name", "count", "rate_hz", "t0", "t1", "units", "dead", "gaps"}
        assert row["t1"] - row["t0"] == pytest.approx(t_ref[-1] - t_ref[0], abs=1e-6)
        assert row["rate_hz"] == pytest.approx(1 / np.median(np.diff(t_ref)), rel=1e-6)
    assert all(isinstance(s, list) and len(s) == 2 and s[0] < s[1] for s in doc["still_segments"])
    assert doc["still_segments"], "both logs have still periods"


def test_inspect_table(real_data, run_cli):
    code, out, _ = run_cli("inspect", real_data / "logs" / "ardusub_small.tlog")
    assert code == 0
    assert "SCALED_IMU2.xgyro" in out and "dead" in out
    assert "AHRS.omegaIx" in out and "bad MAVLink packet" in out


def test_export_channels_csv(real_data, run_cli, tmp_path):
    path = real_data / "logs" / "erle_pxf_copter_6-3-2014_1.BIN"
    out = tmp_path / "ch.csv"
    code, _, err = run_cli("export-channels", path, "-o", out)
    assert code == 0, err
    with open(out) as fh:
        rows = list(csv.DictReader(fh))
    ref = reference(path)["channels"]
    got = {}
    for r in rows:
        got.setdefault(r["channel"], []).append(float(r["value"]))
    for n, (_, v_ref) in ref.items():
        np.testing.assert_array_equal(got[n], v_ref)  # repr round-trips exactly
    assert rows[0]["units"] == "rad/s"
    # never overwritten without --force
    code, _, err = run_cli("export-channels", path, "-o", out)
    assert code == 2 and "exists" in err
    code, _, _ = run_cli("export-channels", path, "-o", out, "--force")
    assert code == 0


@pytest.mark.parametrize("content", [b"", b"not a log at all\n" * 50])
def test_bad_input_is_one_line_and_exit_2(tmp_path, run_cli, content):
    path = tmp_path / "bad.bin"
    path.write_bytes(content)
    for cmd in (("inspect", path), ("export-channels", path, "-o", tmp_path / "o.csv")):
        code, out, err = run_cli(*cmd)
        assert code == 2
        assert len(err.strip().splitlines()) == 1 and "error" in err
    assert not (tmp_path / "o.csv").exists()
    code, _, err = run_cli("inspect", tmp_path / "missing.bin")
    assert code == 2 and len(err.strip().splitlines()) == 1
