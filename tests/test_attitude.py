"""The attitude estimator plug-in: the documented example runs, and the filter behaves."""

import re

import numpy as np
import pytest
from numpy.testing import assert_allclose

from conftest import REPO
from driftkf import InputError, StateSpace
from driftkf import simulation as S
from driftkf.attitude import AttitudeEstimator, imu_blocks, rotation_error


def test_docs_example_runs_and_drift_states_help(capsys):
    text = (REPO / "docs" / "attitude_plugin.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) == 2
    ns = {}
    for code in blocks:
        exec(compile(code, "attitude_plugin.md", "exec"), ns)
    out = capsys.readouterr().out
    assert "attitude RMSE" in out
    # With drift states the attitude is better than without (same data, same host filter).
    assert np.sqrt(np.mean(ns["err_drift"] ** 2)) < np.sqrt(np.mean(ns["err_plain"] ** 2))


def _still_sim(drift_sigma=0.0):
    spec = {
        "seed": 3,
        "duration": 200.0,
        "sensor": {"fs": 20.0, "noise_density": 1e-4},
        "drift": [{"kind": "constant", "value": drift_sigma}],
        "motion": {"kind": "still", "roll": 0.1, "pitch": -0.05, "yaw": 0.5},
        "reference": {"kind": "attitude", "sigma": 0.002},
    }
    return S.simulate(spec)


def test_imu_blocks_delta_matches_true_rotation():
    om, R, _ = S.motion_sinusoid(2001, 100.0, [0.3, 0.2, 0.5], [0.5, 0.3, 0.1])
    b = imu_blocks(om, np.zeros((2001, 3)), 100.0, 20)
    Rm = R.as_matrix()
    for k in (0, 50, 99):
        s = 20 * k
        assert_allclose(b.delta[k], Rm[s].T @ Rm[s + 20], atol=1e-12)
    assert b.end_index[-1] == 2000


def test_constant_bias_is_estimated_with_a_reference():
    """Still, full attitude reference: a random-walk bias state converges to the true bias."""
    bias = 2e-3
    sim = _still_sim(bias)
    N = 10
    T = N / sim.fs
    blocks = imu_blocks(sim.gyro, sim.accel, sim.fs, N, sim.accel_usable)
    idx = blocks.end_index
    host = AttitudeEstimator(T, gyro_noise_density=1e-4, tilt_sigma=1e-3, reference_sigma=0.002)
    rw = StateSpace(F=[[1.0]], Q=[[1e-12]], H=[1.0], x0=[0.0], P0=[[1e-4]], dt=T)
    est = host.with_drift([rw, rw, rw])
    res = est.run(
        blocks,
        sim.reference[0].as_matrix(),
        reference=sim.reference[idx].as_matrix(),
        reference_valid=sim.reference_valid[idx],
    )
    assert_allclose(res.drift[-1], bias, atol=1e-4)
    # Consistency: the reported drift std covers the error.
    assert np.all(np.abs(res.drift[-1] - bias) < 4 * res.drift_std[-1])
    err = rotation_error(res.R, sim.attitude_true[idx].as_matrix())
    assert err[-100:].max() < 0.01


def test_step_mismatch_and_model_count_are_errors():
    sim = _still_sim()
    blocks = imu_blocks(sim.gyro, sim.accel, sim.fs, 10)
    host = AttitudeEstimator(1.0, gyro_noise_density=1e-4, tilt_sigma=1e-3, reference_sigma=0.01)
    with pytest.raises(InputError, match="step"):
        host.run(blocks, np.eye(3))
    with pytest.raises(InputError, match="2 drift models for 3 axes"):
        host.with_drift([None, None])
