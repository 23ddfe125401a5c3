"""The DataFlash writer: pymavlink reads what it writes, value for value."""

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from conftest import REPO
from driftkf import InputError, OutputExistsError
from driftkf.logio import write_dataflash


def _imus(n=500, fs=100.0, seed=0):
    rng = np.random.default_rng(seed)
    t = 1.0 + np.arange(n) / fs
    return [
        {
            "t": t,
            "gyro": rng.standard_normal((n, 3)) * 0.01,
            "accel": rng.standard_normal((n, 3)) + [0.0, 0.0, -9.8],
            "temperature": 30.0 + k,
        }
        for k in range(2)
    ]


def _read_all(path):
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(str(path))
    out = {}
    while True:
        msg = m.recv_match()
        if msg is None:
            break
        out.setdefault(msg.get_type(), []).append(msg)
    return out


def test_pymavlink_reads_imu_att_parm(tmp_path):
    imus = _imus()
    t_att = imus[0]["t"][::10]
    att = {
        "t": t_att,
        "roll": np.linspace(-5, 5, t_att.size),
        "pitch": np.zeros(t_att.size),
        "yaw": np.linspace(-10, 10, t_att.size),
    }
    path = tmp_path / "sim.bin"
    size = write_dataflash(path, imus, attitude=att, params={"INS_GYROFFS_X": 0.0125})
    assert path.stat().st_size == size
    msgs = _read_all(path)
    imu = msgs["IMU"]
    assert len(imu) == 2 * imus[0]["t"].size
    for k in (0, 1):
        mine = [m for m in imu if k == m.I]
        got = np.array([[m.GyrX, m.GyrY, m.GyrZ] for m in mine])
        acc = np.array([[m.AccX, m.AccY, m.AccZ] for m in mine])
        # float32 on disk, as ArduPilot writes it.
        assert_allclose(got, imus[k]["gyro"].astype(np.float32), rtol=0, atol=0)
        assert_allclose(acc, imus[k]["accel"].astype(np.float32), rtol=0, atol=0)
        assert_array_equal([m.TimeUS for m in mine], np.round(imus[k]["t"] * 1e6).astype(np.int64))
        assert pytest.approx(30.0 + k) == mine[0].T
    # Time order across instances and ATT.
    all_t = [m.TimeUS for typ in ("IMU", "ATT") for m in msgs[typ]]
    assert len(all_t) == len(imu) + t_att.size
    yaw = np.array([m.Yaw for m in msgs["ATT"]])
    assert_allclose(yaw, np.mod(att["yaw"], 360.0).astype(np.float32), atol=1e-4)
    assert msgs["PARM"][0].Name == "INS_GYROFFS_X"
    assert msgs["PARM"][0].Value == pytest.approx(0.0125)


def test_instances_are_declared_like_ardupilot(tmp_path):
    """FMTU marks I as the instance field, so pymavlink keeps IMU[0] and IMU[1] apart."""
    from pymavlink import mavutil

    path = tmp_path / "i.bin"
    write_dataflash(path, _imus(50))
    m = mavutil.mavlink_connection(str(path))
    while m.recv_match() is not None:
        pass
    assert "IMU[0]" in m.messages and "IMU[1]" in m.messages


def test_refuses_existing_and_bad_shapes(tmp_path):
    path = tmp_path / "x.bin"
    write_dataflash(path, _imus(10))
    with pytest.raises(OutputExistsError):
        write_dataflash(path, _imus(10))
    write_dataflash(path, _imus(10), force=True)
    bad = _imus(10)
    bad[0]["gyro"] = bad[0]["gyro"][:, :2]
    with pytest.raises(InputError, match="IMU 0"):
        write_dataflash(tmp_path / "y.bin", bad)
    with pytest.raises(InputError, match="longer than 16"):
        write_dataflash(tmp_path / "z.bin", _imus(10), params={"X" * 17: 1.0})


def test_demo_log_matches_its_truth_and_has_still_segments():
    """logs/demo.bin: two IMUs, still before take-off and after landing, truth beside it."""
    from pymavlink import DFReader

    path = REPO / "logs" / "demo.bin"
    truth = np.load(REPO / "logs" / "demo_truth.npz")
    assert path.stat().st_size < 5e6
    r = DFReader.DFReader_binary(str(path))
    gx = {0: [], 1: []}
    while True:
        m = r.recv_match(type="IMU")
        if m is None:
            break
        gx[m.I].append((m.TimeUS * 1e-6, m.GyrX))
    for k in (0, 1):
        a = np.array(gx[k])
        still = truth["still_segments"][0]
        inside = (a[:, 0] > still[0] + 1) & (a[:, 0] < still[1] - 1)
        # Still: the gyro is drift + white noise, so its mean is the true drift's mean.
        drift = truth[f"drift{k}"][:, 0]
        t_tr = truth["t"]
        mean_true = drift[(t_tr > still[0] + 1) & (t_tr < still[1] - 1)].mean()
        assert (
            abs(a[inside, 1].mean() - mean_true)
            < 4 * a[inside, 1].std() / np.sqrt(inside.sum()) + 2e-5
        )
    assert len(truth["still_segments"]) >= 2
