"""StateSpace input matrix B and augment with a known input: filterpy and the batch filter agree."""

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter
from numpy.testing import assert_allclose

from driftkf import StateSpace, StepError, ThermalDrift, augment
from driftkf.kalman import batch_filter
from driftkf.models import thermal_inputs, thermal_state_space
from driftkf.statespace import block_diag, continuous_ar1

DT = 0.04


def _thermal(rng):
    t = np.arange(0, 600, DT)
    T = 40 - 20 * np.exp(-t / 200)
    g = 2e-4 * (T - 35)[:, None] * [1, -1, 0.5] + 5e-4 * rng.standard_normal((t.size, 3))
    return ThermalDrift().fit(t, g, T), t, T


def _gm(phi=0.995, q=1e-8, R=1e-6):
    return StateSpace(
        [[phi]],
        [[q]],
        [1.0],
        [0.0],
        [[q / (1 - phi**2)]],
        DT,
        ["gm"],
        R,
        continuous_ar1(phi, q, DT),
    )


def test_thermal_plus_gm_state_space_in_filterpy_and_batch():
    rng = np.random.default_rng(0)
    th, _, T = _thermal(rng)
    ss = block_diag(thermal_state_space(th, 0, DT), _gm(), prefixes=["th.", "gm."])
    assert ss.B.shape == (2, 4) and ss.n_inputs == 4
    # u_k: the basis of the temperature at the end of step k (known when predicting)
    U = thermal_inputs(th, T)
    zs = th.predict(T)[:, 0] + 3e-3 * rng.standard_normal(T.size)
    kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=4)
    kf.F, kf.Q, kf.H, kf.R = ss.F, ss.Q, ss.H.reshape(1, 2), np.array([[ss.R + 9e-6]])
    kf.x, kf.P, kf.B = ss.x0.reshape(2, 1), ss.P0.copy(), ss.B
    xs = []
    for z, u in zip(zs, U, strict=True):
        kf.predict(u=u.reshape(4, 1))
        kf.update(z)
        xs.append(kf.x[:, 0].copy())
    res = batch_filter(
        zs,
        F=ss.F,
        H=ss.H.reshape(1, 2),
        Q=ss.Q,
        R=ss.R + 9e-6,
        x0=ss.x0,
        P0=ss.P0,
        B=ss.B,
        us=U,
        steady_state=False,
    )
    assert_allclose(res.x, np.array(xs), rtol=0, atol=1e-12)
    # the thermal state is the curve itself (known input, no noise)
    assert_allclose(res.x[:, 0], th.predict(T)[:, 0], rtol=0, atol=1e-15)


def _angle_host():
    """1 state (angle, rad) driven by the gyro: angle += dt * gyro (the host's own input)."""
    kf = KalmanFilter(dim_x=1, dim_z=1, dim_u=1)
    kf.x = np.array([[0.0]])
    kf.F = np.array([[1.0]])
    kf.B = np.array([[DT]])
    kf.Q = np.array([[1e-10]])
    kf.H = np.array([[1.0]])
    kf.R = np.array([[1e-4]])
    kf.P = np.array([[1e-2]])
    return kf


def test_augment_carries_the_input_into_filterpy_and_batch():
    rng = np.random.default_rng(1)
    th, _, T = _thermal(rng)
    drift = block_diag(thermal_state_space(th, 2, DT), _gm())
    host = _angle_host()
    new, idx = augment(host, drift, input_states=0, dt=DT)
    assert idx.dim_u == 5 and idx.inputs == [slice(1, 5)]
    B = np.zeros((3, 5))
    B[0, 0] = DT
    B[1:, 1:] = drift.B
    assert_allclose(new.B, B, rtol=0, atol=0)
    assert new.dim_u == 5
    n = 3000
    gyro = 0.01 * np.sin(np.arange(n) * DT) + th.predict(T[:n])[:, 2]
    U = np.column_stack([gyro, thermal_inputs(th, T[:n])])
    zs = np.cumsum(DT * 0.01 * np.sin(np.arange(n) * DT)) + 1e-2 * rng.standard_normal(n)
    kf = new
    xs = []
    x0, P0 = kf.x.copy(), kf.P.copy()
    for z, u in zip(zs, U, strict=True):
        kf.predict(u=u.reshape(5, 1))
        kf.update(z)
        xs.append(kf.x[:, 0].copy())
    res = batch_filter(
        zs, F=new.F, H=new.H, Q=new.Q, R=new.R, x0=x0, P0=P0, B=new.B, us=U, steady_state=False
    )
    assert_allclose(res.x, np.array(xs), rtol=0, atol=1e-12)
    # the thermal state tracks the known curve, so the angle is corrected by it
    assert_allclose(res.x[:, 1], th.predict(T[:n])[:, 2], rtol=0, atol=1e-15)


def test_augment_ekf_takes_the_input():
    rng = np.random.default_rng(2)
    th, _, _ = _thermal(rng)
    ekf = ExtendedKalmanFilter(dim_x=1, dim_z=1)
    ekf.x = np.array([[0.0]])
    ekf.F = np.array([[1.0]])
    ekf.Q = np.array([[1e-8]])
    ekf.R = np.array([[1e-4]])
    ekf.P = np.array([[1.0]])
    new, idx = augment(ekf, thermal_state_space(th, 0, DT), input_states=0, dt=DT)
    assert idx.dim_u == 4 and new.B.shape == (2, 4)
    u = thermal_inputs(th, [30.0])[0].reshape(4, 1)
    new.predict(u=u)
    assert_allclose(new.x[1, 0], th.predict([30.0])[0, 0], rtol=0, atol=1e-15)


def test_to_step_with_input_is_k_held_steps():
    F = np.array([[0.9, 0.1], [0.0, 0.5]])
    ss = StateSpace(
        F, np.eye(2) * 1e-3, [1.0, 0.0], [0.3, -0.2], np.eye(2), DT, B=[[1.0, 2.0], [0.5, -1.0]]
    )
    k = 7
    big = ss.to_step(k * DT)
    u = np.array([0.3, -0.4])
    x = ss.x0.copy()
    for _ in range(k):
        x = ss.F @ x + ss.B @ u
    assert_allclose(big.F @ ss.x0 + big.B @ u, x, rtol=1e-13, atol=1e-15)
    back = StateSpace.from_dict(ss.to_dict())
    assert_allclose(back.B, ss.B, rtol=0, atol=0)
    with pytest.raises(StepError):
        ss.to_step(DT / 2, method="hold")
    with pytest.raises(StepError):
        ss.to_step(DT * 1.5)


def test_block_diag_stacks_inputs():
    a = StateSpace([[0.5]], [[1.0]], [1.0], [0.0], [[1.0]], DT, B=[[1.0, 2.0]])
    b = StateSpace([[0.7]], [[1.0]], [1.0], [0.0], [[1.0]], DT)
    c = StateSpace([[0.1]], [[1.0]], [1.0], [0.0], [[1.0]], DT, B=[[3.0]])
    s = block_diag(a, b, c)
    assert_allclose(s.B, [[1.0, 2.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 3.0]], rtol=0, atol=0)
    assert block_diag(b, b).B is None


def test_coefficient_states_learn_the_curve_as_bayesian_regression():
    """Random-constant coefficients updated with the time-varying row of the temperature: the
    filterpy posterior equals the closed-form Bayesian linear regression (an independent
    reference), and the filter learns the curve causally as the log warms up."""
    from driftkf.models import thermal_coefficient_states, thermal_rows

    rng = np.random.default_rng(5)
    n = 4000
    T = 40 - 25 * np.exp(-np.arange(n) * DT / 40)
    a_true = np.array([2e-3, 3e-4, 6e-6, 1e-7])
    rows = thermal_rows(T)
    r = 1e-6
    z = rows @ a_true + np.sqrt(r) * rng.standard_normal(n)
    ss = thermal_coefficient_states(DT, prior_std=[1e-2, 1e-3, 1e-4, 1e-5])
    kf = KalmanFilter(dim_x=4, dim_z=1)
    kf.F, kf.Q, kf.x, kf.P, kf.R = ss.F, ss.Q, ss.x0.reshape(4, 1), ss.P0.copy(), np.array([[r]])
    for k in range(n):
        kf.predict()
        kf.update(z[k], H=rows[k : k + 1])
    P0i = np.linalg.inv(ss.P0)
    post_P = np.linalg.inv(P0i + rows.T @ rows / r)
    post_x = post_P @ (P0i @ ss.x0 + rows.T @ z / r)
    assert_allclose(kf.x[:, 0], post_x, rtol=1e-6, atol=1e-12)
    assert_allclose(kf.P, post_P, rtol=1e-6, atol=1e-20)
    TT = np.linspace(T.min(), T.max(), 50)
    learned = thermal_rows(TT) @ kf.x[:, 0]
    rel = np.abs(learned - thermal_rows(TT) @ a_true).max() / np.ptp(thermal_rows(TT) @ a_true)
    print("learned curve error / swing", rel)
    assert rel < 0.05
    walking = thermal_coefficient_states(DT, prior_std=1e-3, walk_std=1e-6)
    assert np.all(np.diag(walking.Q) > 0) and walking.to_step(10 * DT).Q[0, 0] > walking.Q[0, 0]


def test_ukf_refuses_a_drift_with_an_input():
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    from driftkf import InputError

    rng = np.random.default_rng(6)
    th, _, _ = _thermal(rng)
    ukf = UnscentedKalmanFilter(
        dim_x=1,
        dim_z=1,
        dt=DT,
        hx=lambda x: x[:1],
        fx=lambda x, dt: x,
        points=MerweScaledSigmaPoints(1, 0.1, 2.0, 0.0),
    )
    with pytest.raises(InputError, match="known input"):
        augment(ukf, thermal_state_space(th, 0, DT), measurement_rows=0)
