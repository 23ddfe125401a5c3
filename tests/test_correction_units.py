"""Unit tests of log correction: time grid, filter set-ups against filterpy, attitude
measurements against a scipy rotation integration, metrics, model files, modes."""

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from driftkf import StateSpace, StepError
from driftkf.correction._attitude_ref import body_increments, drift_measurements, euler_to_quat
from driftkf.correction._drift_filter import (
    attitude_filter_model,
    drift_at_log_step,
    still_filter_model,
)
from driftkf.correction._metrics import inter_imu_lowpass_rms, overlapping_adev
from driftkf.correction._timegrid import place_on_grid
from driftkf.kalman import filter_readout
from driftkf.statespace import HoldSchedule

# ------------------------------------------------------------------------------ time grid


def test_grid_absorbs_jitter_and_turns_gaps_into_predict_steps():
    dt = 0.04
    t = np.arange(10) * dt + np.array([0, 0.003, -0.004, 0, 0.001, 0, 0, 0, 0, 0])
    t = np.concatenate([t[:5], t[5:] + 3 * dt])  # 3 missing samples after index 4
    g = place_on_grid(t, dt)
    assert_allclose(g.slots, [0, 1, 2, 3, 4, 8, 9, 10, 11, 12])
    assert g.n_grid == 13
    assert g.report["missing_steps"] == 3 and g.report["gaps"] == 1
    assert g.report["max_jitter_s"] == pytest.approx(0.004, abs=1e-12)
    z = g.scatter(np.arange(10.0))
    assert np.isnan(z[5:8]).all() and z[8] == 5.0
    assert_allclose(g.gather(z), np.arange(10.0))


def test_grid_keeps_duplicates_and_backwards_samples_in_order():
    t = np.array([0.0, 0.1, 0.1, 0.05, 0.2, 0.3])
    g = place_on_grid(t, 0.1)
    assert np.all(np.diff(g.slots) >= 1)
    assert g.report["duplicates"] == 1 and g.report["backwards"] == 1
    assert g.warnings


def test_grid_clamps_clock_jumps():
    t = np.array([0.0, 0.01, 1e6, 1e6 + 0.01])
    g = place_on_grid(t, 0.01, max_gap_steps=50)
    assert g.n_grid == 1 + 1 + 51 + 1
    assert g.report["clamped_gaps"] == 1


# ------------------------------------------------------------------ filters vs filterpy


def _gm_plus_bias(dt=0.02, tau=30.0, sigma=2e-4, bias_sd=1e-3, wn=1e-6):
    phi = np.exp(-dt / tau)
    return StateSpace(
        F=np.diag([1.0, phi]),
        Q=np.diag([0.0, sigma**2 * (1 - phi**2)]),
        H=[1.0, 1.0],
        x0=[1e-4, 0.0],
        P0=np.diag([bias_sd**2, sigma**2]),
        dt=dt,
        R=wn,
    )


def _filterpy_run(model, c, zs, smooth):
    """filterpy's filter (and smoother) of a time-invariant LinearModel, read out by ``c``."""
    from filterpy.kalman import KalmanFilter

    n = model.x0.size
    H = model.H
    kf = KalmanFilter(dim_x=n, dim_z=H.shape[0])
    kf.F, kf.Q, kf.H = model.F[0], model.Q[0], H
    kf.R = model.R
    kf.x, kf.P = model.x0.reshape(n, 1).copy(), model.P0.copy()
    means, covs = [], []
    for z in zs:
        kf.predict()
        z = np.atleast_1d(z)
        obs = np.isfinite(z)
        if obs.all():
            kf.update(z.reshape(-1, 1))
        elif obs.any():  # update with the observed rows only
            kf.update(z[obs].reshape(-1, 1), R=kf.R[np.ix_(obs, obs)], H=H[obs])
        means.append(kf.x[:, 0].copy())
        covs.append(kf.P.copy())
    Xs, Ps = np.array(means), np.array(covs)
    if smooth:
        Xs, Ps, _, _ = kf.rts_smoother(Xs[:, :, None], Ps)
        Xs = Xs[:, :, 0]
    return Xs @ c, np.einsum("i,kij,j->k", c, Ps, c)


@pytest.mark.parametrize("smooth", [False, True])
def test_still_filter_equals_filterpy(smooth):
    rng = np.random.default_rng(1)
    drift, _ = drift_at_log_step(_gm_plus_bias(), 0.02)
    model, index = still_filter_model(drift, 0.02, 1e-8)
    zs = 3e-4 + rng.normal(0, 1e-3, 600)
    zs[200:350] = np.nan  # moving: predict only
    mean, var, smoothed = filter_readout(zs, model, index.readout(0), smooth=smooth)
    assert smoothed == smooth
    ref_m, ref_v = _filterpy_run(model, index.readout(0), zs, smooth)
    assert_allclose(mean, ref_m, rtol=1e-9, atol=1e-15)
    assert_allclose(var, ref_v, rtol=1e-9, atol=1e-20)


@pytest.mark.parametrize("smooth", [False, True])
def test_attitude_filter_with_partial_measurements_equals_filterpy(smooth):
    rng = np.random.default_rng(2)
    drift, _ = drift_at_log_step(_gm_plus_bias(), 0.02)
    model, index = attitude_filter_model(drift, 0.02, r_att=1e-6, q_angle=1e-10, r_still=1e-6)
    n = 500
    zs = np.full((n, 2), np.nan)
    zs[::5, 0] = -2e-4 * np.arange(0, n, 5) * 0.02 + rng.normal(0, 1e-3, n // 5)
    zs[:100, 1] = 2e-4 + rng.normal(0, 1e-3, 100)
    mean, var, _ = filter_readout(zs, model, index.readout(0), smooth=smooth)
    ref_m, ref_v = _filterpy_run(model, index.readout(0), zs, smooth)
    assert_allclose(mean, ref_m, rtol=1e-9, atol=1e-15)
    assert_allclose(var, ref_v, rtol=1e-9, atol=1e-20)


def test_attitude_model_is_the_input_coupling_block():
    drift, _ = drift_at_log_step(_gm_plus_bias(dt=0.01), 0.01)
    m, _ = attitude_filter_model(drift, 0.01, 1e-6, 1e-10, 1e-6)
    assert_allclose(m.F[0][0], [1.0, -0.01, -0.01])
    assert_allclose(m.F[0][1:, 1:], drift.F)
    assert_allclose(m.H, [[1, 0, 0], [0, 1, 1]])


# ----------------------------------------------------------------------- step handling


def test_step_plan_same_continuous_multiple_hold_and_refusal():
    gm = _gm_plus_bias(dt=0.04)
    gm.continuous = (np.diag([0.0, -1 / 30.0]), np.diag([0.0, 2 * (2e-4) ** 2 / 30.0]))
    assert drift_at_log_step(gm, 0.04)[1].startswith("none")
    fast, how = drift_at_log_step(gm, 0.02)  # continuous form: exact at any step
    assert "continuous" in how
    assert_allclose(fast.F[1, 1], np.exp(-0.02 / 30.0), rtol=1e-12)
    slow, how = drift_at_log_step(gm, 0.12)  # integer multiple
    assert "integer multiple" in how
    assert_allclose(slow.F, np.linalg.matrix_power(gm.F, 3), rtol=1e-12)
    ar = StateSpace(F=[[0.5]], Q=[[1.0]], H=[1.0], x0=[0.0], P0=[[1.0]], dt=0.04)
    held, how = drift_at_log_step(ar, 0.01)  # 4 log steps per model step: hold
    assert how.startswith("hold") and isinstance(held, HoldSchedule)
    assert held.periodic()[0].shape == (4, 1, 1)
    with pytest.raises(StepError):
        drift_at_log_step(ar, 0.03)  # neither: refused, never assumed equal


# ------------------------------------------------------------------ attitude measurements


def test_drift_measurements_recover_a_constant_body_drift_under_rotation():
    from scipy.spatial.transform import Rotation

    dt, n = 0.005, 12000
    t = np.arange(n) * dt
    w = np.stack([0.5 * np.sin(0.7 * t), 0.3 * np.cos(0.4 * t), 0.8 * np.sin(0.2 * t) + 0.2], 1)
    r = Rotation.identity()
    q = np.empty((n, 4))
    for k in range(n):
        q[k] = r.as_quat(scalar_first=True)
        r = r * Rotation.from_rotvec(w[k] * dt)
    b = np.array([0.01, -0.02, 0.005])
    eul = Rotation.from_quat(q[::10], scalar_first=True).as_euler("ZYX")
    q_ref = euler_to_quat(eul[:, 2], eul[:, 1], eul[:, 0])
    tr, z = drift_measurements(t, w + b, t[::10], q_ref)
    # z = -(integral of the drift) up to second-order (coning/quadrature) terms
    assert_allclose(z, -b * tr[:, None], atol=2e-3 * tr[-1] * 0.1 + 1e-4)
    slope = np.polyfit(tr, z, 1)[0]
    assert_allclose(-slope, b, rtol=0.02)


def test_body_increments_small_rotation_limit():
    q = euler_to_quat(np.array([0.0, 1e-9]), np.zeros(2), np.zeros(2))
    assert_allclose(body_increments(q), [[1e-9, 0, 0]], atol=1e-20)


# ------------------------------------------------------------------------------ metrics


def test_allan_metric_equals_a_direct_overlapping_computation():
    """The before/after Allan metric (driftkf.allan underneath) against the IEEE 952
    formula written out here."""
    rng = np.random.default_rng(3)
    fs = 100.0
    y = rng.normal(0, 1e-3, 4000) + np.cumsum(rng.normal(0, 1e-6, 4000))
    taus, adev = overlapping_adev(y, fs)
    theta = np.concatenate([[0.0], np.cumsum(y)]) / fs
    for tau, a in zip(taus, adev, strict=True):
        m = int(round(tau * fs))
        d = theta[2 * m :] - 2 * theta[m:-m] + theta[: -2 * m]
        assert_allclose(a, np.sqrt(np.sum(d * d) / (2 * tau * tau * d.size)), rtol=1e-9)
    again_taus, _ = overlapping_adev(y[::-1], fs, taus)
    assert_allclose(again_taus, taus)


def test_inter_imu_rms_sees_a_drift_difference_not_the_shared_motion():
    t = np.arange(0, 600, 0.02)
    motion = np.sin(2 * np.pi * 1.5 * t)
    a = motion + 1e-3
    b = motion - 1e-3
    r = inter_imu_lowpass_rms(t, a, a - 1e-3, t, b, b + 1e-3)
    # the 1.5 Hz motion (amplitude 1, 500x the drift difference) is gone below
    # 0.1 Hz: what is left is the 2e-3 offset (filter edge effects: 10%)
    assert r["raw_rms"] == pytest.approx(2e-3, rel=0.1)
    assert r["corrected_rms"] < 0.1 * r["raw_rms"]


# -------------------------------------------------------------------------- model files


def test_modelset_round_trip_and_single_model_file(tmp_path):
    from driftkf.correction import ModelSet, load_models
    from driftkf.models import NoiseSum

    rng = np.random.default_rng(4)
    m = NoiseSum(components="wn+gm").fit(rng.normal(1e-3, 1e-3, 2000), 50.0)
    ms = ModelSet({"IMU[0].GyrX": m}, {"log": "x.bin", "sha256": "00", "segments": [[0, 1]]})
    ms.save(tmp_path / "m.json")
    back = load_models(tmp_path / "m.json")
    assert back.for_channel("IMU[0].GyrX").to_dict() == m.to_dict()
    assert back.for_channel("IMU[1].GyrX") is None
    assert json.loads((tmp_path / "m.json").read_text())["format"] == "driftkf-models"
    m.save(tmp_path / "one.json")
    single = load_models(tmp_path / "one.json")
    assert single.for_channel("anything").to_dict() == m.to_dict()
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    from driftkf import InputError

    with pytest.raises(InputError):
        load_models(tmp_path / "bad.json")
