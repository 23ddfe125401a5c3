"""correct_log's filters are driftkf.augment's matrices: the same coupling code the docs show.

The correction builds its still-segment and attitude-reference filters with
``driftkf.augment.augment_matrices``; ``driftkf.augment`` puts the matrices of the same
function into a filterpy filter. These tests compare the correction's model with the
filterpy filter that ``augment`` returns for the same host and drift model, and check, on a
real run of ``correct_log``, that every filter it runs is one that function built.
"""

import os
from pathlib import Path

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from numpy.testing import assert_allclose, assert_array_equal

import driftkf.correction._drift_filter as drift_filter
import driftkf.correction._pipeline as pipeline
from driftkf import StateSpace, augment, correct_log
from driftkf.correction._drift_filter import (
    HOST_P0,
    attitude_filter_model,
    drift_at_log_step,
    still_filter_model,
)
from driftkf.statespace import HoldSchedule

DEMO = Path(__file__).resolve().parents[1] / "logs" / "demo.bin"


def _gm_plus_bias(dt):
    phi = np.exp(-dt / 30.0)
    return StateSpace(
        F=np.diag([1.0, phi]),
        Q=np.diag([0.0, 4e-8 * (1 - phi**2)]),
        H=[1.0, 1.0],
        x0=[1e-4, 0.0],
        P0=np.diag([1e-6, 4e-8]),
        dt=dt,
        R=1e-6,
    )


def _ar1(dt):
    """No continuous form: a log faster than the model holds it (HoldSchedule)."""
    return StateSpace(F=[[0.5]], Q=[[1e-8]], H=[1.0], x0=[0.0], P0=[[1e-8]], dt=dt, R=1e-7)


def _host_kf(host):
    """A filterpy KalmanFilter holding a host LinearModel's matrices."""
    kf = KalmanFilter(dim_x=host.n_states, dim_z=host.H.shape[0])
    kf.F, kf.Q, kf.H, kf.R = host.F[0], host.Q[0], host.H, host.R
    kf.x, kf.P = host.x0.copy(), host.P0.copy()
    return kf


def _assert_is_filterpy_augment(model, index, kf, dt, **coupling):
    new, idx = augment(kf, index.models, dt=dt, **coupling)
    F, Q = (new.F, new.Q) if idx.periodic is None else idx.periodic
    assert_allclose(model.F.reshape(-1, *new.F.shape), np.reshape(F, (-1, *new.F.shape)), rtol=0)
    assert_allclose(model.Q.reshape(-1, *new.Q.shape), np.reshape(Q, (-1, *new.Q.shape)), rtol=0)
    assert_allclose(model.H, new.H, rtol=0)
    assert_allclose(model.R, new.R, rtol=0)
    assert_allclose(model.x0, new.x, rtol=0)
    assert_allclose(model.P0, new.P, rtol=0)
    assert_allclose(index.readout(0), idx.readout(0), rtol=0)


@pytest.mark.parametrize(
    "ss, dt_log",
    [
        (_gm_plus_bias(0.02), 0.02),  # same step
        (_gm_plus_bias(0.02), 0.06),  # integer multiple
        (_ar1(0.04), 0.01),  # held: periodic F, Q
    ],
)
def test_attitude_filter_is_augment_of_the_angle_host(ss, dt_log):
    """Attitude mode = a filterpy host angle (F = 1, z = angle; a gyro row measuring
    nothing of the host) augmented with input_states=0 and measurement_rows=1."""
    drift, _ = drift_at_log_step(ss, dt_log)
    r_att, q_angle, r_still = 1e-6, 1e-10, 2e-6
    model, index = attitude_filter_model(drift, dt_log, r_att, q_angle, r_still)
    host = KalmanFilter(dim_x=1, dim_z=2)
    host.F, host.Q, host.H = np.eye(1), np.array([[q_angle]]), np.array([[1.0], [0.0]])
    host.R, host.x, host.P = np.diag([r_att, r_still]), np.zeros(1), np.array([[HOST_P0]])
    _assert_is_filterpy_augment(model, index, host, dt_log, measurement_rows=1, input_states=0)
    # and the coupling itself, written out (docs/state_space.md, input coupling)
    Fd = drift.F if not isinstance(drift, HoldSchedule) else drift.periodic()[0][-1]
    assert_allclose(model.F[-1][0, 1:], -dt_log * ss.H, rtol=0)
    assert_allclose(model.F[-1][1:, 1:], Fd, rtol=0)
    assert model.Q[0][0, 0] == q_angle + dt_log * dt_log * drift.R
    assert model.R[1, 1] == r_still + drift.R


def test_still_filter_is_augment_of_a_measurement_row():
    """Still mode = the drift measured by one host row (measurement coupling): with a
    filterpy host of one idle state, the drift block of augment's filter is the model."""
    dt = 0.02
    drift, _ = drift_at_log_step(_gm_plus_bias(dt), dt)
    model, index = still_filter_model(drift, dt, 1e-8)
    host = KalmanFilter(dim_x=1, dim_z=1)  # filterpy needs a state: an idle one, unmeasured
    host.F, host.Q, host.H, host.R = np.eye(1), np.zeros((1, 1)), np.zeros((1, 1)), [[1e-8]]
    new, idx = augment(host, drift, measurement_rows=0, dt=dt)
    d = idx.drifts[0]
    assert_allclose(model.F[0], new.F[d, d], rtol=0)
    assert_allclose(model.Q[0], new.Q[d, d], rtol=0)
    assert_allclose(model.H, new.H[:, d], rtol=0)
    assert_allclose(model.R, new.R, rtol=0)
    assert_allclose(model.P0, new.P[d, d], rtol=0)
    assert_allclose(index.readout(0), idx.readout(0)[d], rtol=0)
    assert model.R[0, 0] == 1e-8 + drift.R


@pytest.mark.parametrize("reference", ["none", "ATT"])
def test_correct_log_runs_the_filters_augment_matrices_built(monkeypatch, reference):
    """Every filter correct_log runs on demo.bin is a model returned by augment_matrices,
    and equals filterpy's augment of the same host and drift."""
    if not DEMO.exists():
        pytest.skip("logs/demo.bin not generated")
    built, ran = [], []
    real_augment = drift_filter.augment_matrices
    real_filter = pipeline.filter_readout

    def spy_augment(host, drift, **kw):
        model, index = real_augment(host, drift, **kw)
        built.append((model, index, host, kw))
        return model, index

    def spy_filter(zs, model, readout, **kw):
        ran.append((model, np.asarray(readout)))
        return real_filter(zs, model, readout, **kw)

    monkeypatch.setattr(drift_filter, "augment_matrices", spy_augment)
    monkeypatch.setattr(pipeline, "filter_readout", spy_filter)
    monkeypatch.setattr(os, "cpu_count", lambda: 1)  # one process: the spies see every call
    result = correct_log(DEMO, reference=reference, validate=False)
    assert ran and len(ran) == sum(c.observable for c in result.channels)
    by_id = {id(m): (m, index, host, kw) for m, index, host, kw in built}
    for model, readout in ran:
        assert id(model) in by_id, "a filter that augment_matrices did not build"
        _, index, host, kw = by_id[id(model)]
        assert_array_equal(readout, index.readout(0))
        if host.n_states:  # attitude mode: the filterpy host is the angle itself
            coupling = {k: kw[k] for k in ("measurement_rows", "input_states")}
            _assert_is_filterpy_augment(model, index, _host_kf(host), index.dt, **coupling)
    modes = {"attitude" if by_id[id(m)][2].n_states else "still" for m, _ in ran}
    if reference == "none":
        assert modes == {"still"}
    else:
        assert "attitude" in modes
