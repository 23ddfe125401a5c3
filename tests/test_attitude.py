"""The attitude estimator plug-in: the documented example runs, and the filter behaves."""

import dataclasses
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


def _reference_case():
    """(run, m): ``run(**kwargs)`` filters the same still recording with a fresh estimator
    (``run`` leaves its final state in the estimator's filter), ``kwargs`` given
    ``reference`` as ``ref`` or a function of it."""
    sim = _still_sim(2e-3)
    N = 10
    blocks = imu_blocks(sim.gyro, sim.accel, sim.fs, N, sim.accel_usable)
    R0, ref = sim.reference[0].as_matrix(), sim.reference[blocks.end_index].as_matrix()
    rw = StateSpace(F=[[1.0]], Q=[[1e-12]], H=[1.0], x0=[0.0], P0=[[1e-4]], dt=N / sim.fs)

    def run(**kwargs):
        host = AttitudeEstimator(
            N / sim.fs, gyro_noise_density=1e-4, tilt_sigma=1e-3, reference_sigma=0.002
        )
        return host.with_drift([rw, rw, rw]).run(blocks, R0, **kwargs)

    return run, ref


def _same_result(a, b):
    for name in ("R", "x", "drift", "drift_std", "psi_std"):
        assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=0, err_msg=name)


def test_reference_without_valid_is_used_where_it_is_finite():
    """No reference_valid: the steps whose matrix is finite are used, whole; the others are
    not, exactly as with a mask that says so (the NaN never reaches the filter)."""
    run, ref = _reference_case()
    m = ref.shape[0]
    gaps = np.zeros(m, bool)
    gaps[20:60] = True  # a reference outage
    gaps[75] = True
    with_nan = ref.copy()
    with_nan[20:60] = np.nan
    with_nan[75, 1, 2] = np.inf  # one bad entry voids the step
    res = run(reference=with_nan)
    _same_result(res, run(reference=ref, reference_valid=np.repeat(~gaps[:, None], 3, 1)))
    assert np.all(np.isfinite(res.R)) and np.all(np.isfinite(res.x))
    # the outage shows: the reference is not used there (the attitude error grows)
    assert not np.allclose(res.R, run(reference=ref).R)
    # a fully finite reference without the mask is the all-True mask
    _same_result(run(reference=ref), run(reference=ref, reference_valid=np.ones((m, 3), bool)))


def test_reference_of_the_wrong_shape_is_an_input_error():
    run, ref = _reference_case()
    m = ref.shape[0]
    ok = np.ones((m, 3), bool)
    cases = [
        ({"reference": ref[:-1]}, rf"reference has shape \({m - 1}, 3, 3\).*\({m}, 3, 3\)"),
        ({"reference": ref[:, :2]}, r"reference has shape"),
        ({"reference": ref, "reference_valid": ok[:, 0]}, rf"reference_valid .*\({m}, 3\)"),
        ({"reference": ref, "reference_valid": ok[1:]}, r"reference_valid has shape"),
    ]
    for kwargs, match in cases:
        with pytest.raises(InputError, match=match):
            run(**kwargs)


def _slice_blocks(blocks, start, stop):
    """The filter steps ``start:stop`` of ``blocks``, as a recording cut in two gives them."""
    return dataclasses.replace(
        blocks,
        **{
            f.name: getattr(blocks, f.name)[start:stop]
            for f in dataclasses.fields(blocks)
            if f.name != "dt"
        },
    )


def test_a_recording_filtered_in_two_runs_equals_one_run():
    # run() leaves the final state in the estimator's filter, so that the next chunk of a
    # recording continues from it: the model itself (the coupling of the drift states to
    # the attitude, rotated at every step) must come out as it went in
    spec = {
        "seed": 5,
        "duration": 60.0,
        "sensor": {"fs": 50.0, "noise_density": 1e-4},
        "drift": [{"kind": "constant", "value": 1e-3}],
        "motion": {"kind": "sinusoid", "amplitude": [0.4, 0.3, 0.6], "frequency": [0.2, 0.1, 0.05]},
        "reference": {"kind": "attitude", "sigma": 0.002},
    }
    sim = S.simulate(spec)
    N = 5
    blocks = imu_blocks(sim.gyro, sim.accel, sim.fs, N, sim.accel_usable)
    ref = sim.reference[blocks.end_index].as_matrix()
    R0 = sim.reference[0].as_matrix()
    T = N / sim.fs
    gm = StateSpace(F=[[np.exp(-T / 100.0)]], Q=[[1e-10]], H=[1.0], x0=[0.0], P0=[[1e-6]], dt=T)

    def estimator():
        host = AttitudeEstimator(
            N / sim.fs, gyro_noise_density=1e-4, tilt_sigma=1e-3, reference_sigma=0.002
        )
        return host.with_drift([gm, gm, gm])

    whole = estimator().run(blocks, R0, reference=ref)
    est = estimator()
    F_before = est.kf.F.copy()
    cut = blocks.delta.shape[0] // 2
    first = est.run(_slice_blocks(blocks, 0, cut), R0, reference=ref[:cut])
    assert_allclose(est.kf.F, F_before, rtol=0, atol=0)
    second = est.run(_slice_blocks(blocks, cut, None), first.R[-1], reference=ref[cut:])
    for name in ("R", "x", "drift", "drift_std", "psi_std"):
        joined = np.concatenate([getattr(first, name), getattr(second, name)])
        assert_allclose(joined, getattr(whole, name), rtol=1e-12, atol=1e-15, err_msg=name)
