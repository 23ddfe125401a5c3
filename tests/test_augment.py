"""driftkf.augment: hand-built matrices, host settings kept, EKF/UKF equal to the KF."""

import copy

import numpy as np
import pytest
from filterpy.kalman import (
    ExtendedKalmanFilter,
    JulierSigmaPoints,
    KalmanFilter,
    MerweScaledSigmaPoints,
    UnscentedKalmanFilter,
)
from numpy.testing import assert_allclose

from driftkf import AugmentIndex, InputError, StateSpace, StepError, augment
from driftkf.statespace import continuous_ar1

DT = 0.01


def gm_drift(phi=0.9, q=0.01, R=0.05, dt=DT, continuous=False):
    cont = continuous_ar1(phi, q, dt) if continuous else None
    return StateSpace([[phi]], [[q]], [1.0], [0.2], [[q / (1 - phi**2)]], dt, ["b"], R, cont)


def ar2_drift(dt=DT, R=0.02):
    F = np.array([[1.2, -0.3], [1.0, 0.0]])
    return StateSpace(
        F, np.diag([1e-4, 0.0]), [1.0, 0.0], [0.1, 0.05], np.diag([2.0, 3.0]), dt, ["a1", "a2"], R
    )


def rate_host():
    """1-state host: the true rate (random walk), measured by the gyro."""
    kf = KalmanFilter(dim_x=1, dim_z=1)
    kf.x = np.array([[0.5]])
    kf.F = np.array([[1.0]])
    kf.Q = np.array([[1e-3]])
    kf.H = np.array([[1.0]])
    kf.R = np.array([[0.4]])
    kf.P = np.array([[7.0]])
    return kf


def angle_host():
    """1-state host: an angle integrated from the gyro (input) and measured directly."""
    kf = KalmanFilter(dim_x=1, dim_z=1, dim_u=1)
    kf.x = np.array([[0.1]])
    kf.F = np.array([[1.0]])
    kf.B = np.array([[DT]])
    kf.Q = np.array([[1e-6]])
    kf.H = np.array([[1.0]])
    kf.R = np.array([[0.01]])
    kf.P = np.array([[0.5]])
    return kf


def test_measurement_coupling_equals_hand_built():
    kf, d = rate_host(), gm_drift()
    new, idx = augment(kf, d, measurement_rows=0, dt=DT)
    assert_allclose(new.F, [[1.0, 0.0], [0.0, 0.9]], rtol=0)
    assert_allclose(new.H, [[1.0, 1.0]], rtol=0)
    assert_allclose(new.R, [[0.4 + 0.05]], rtol=1e-15)
    assert_allclose(new.Q, [[1e-3, 0.0], [0.0, 0.01]], rtol=0)
    assert_allclose(new.P, [[7.0, 0.0], [0.0, 0.01 / 0.19]], rtol=1e-15)
    assert_allclose(new.x, [[0.5], [0.2]], rtol=0)
    assert new.x.shape == (2, 1) and new.dim_x == 2 and new.dim_z == 1
    assert isinstance(idx, AugmentIndex)
    assert idx.host == slice(0, 1) and idx.drifts == [slice(1, 2)]
    assert idx.names == ["host.0", "drift0.b"]
    assert_allclose(idx.readout(0), [0.0, 1.0], rtol=0)


def test_input_coupling_equals_hand_built():
    kf, d = angle_host(), ar2_drift()
    new, idx = augment(kf, d, input_states=0, dt=DT)
    F = np.array([[1.0, -DT, 0.0], [0.0, 1.2, -0.3], [0.0, 1.0, 0.0]])
    assert_allclose(new.F, F, rtol=0)
    assert_allclose(new.H, [[1.0, 0.0, 0.0]], rtol=0)
    assert_allclose(new.B, [[DT], [0.0], [0.0]], rtol=0)
    Q = np.diag([1e-6 + DT**2 * 0.02, 1e-4, 0.0])
    assert_allclose(new.Q, Q, rtol=1e-15)
    assert_allclose(new.R, [[0.01]], rtol=0)
    assert_allclose(new.P, np.diag([0.5, 2.0, 3.0]), rtol=0)
    assert_allclose(idx.readout(0), [0.0, 1.0, 0.0], rtol=0)


def test_add_white_false_keeps_host_noise():
    new, _ = augment(angle_host(), ar2_drift(), input_states=0, dt=DT, add_white=False)
    assert_allclose(new.Q[0, 0], 1e-6, rtol=0)
    new, _ = augment(rate_host(), gm_drift(), measurement_rows=0, dt=DT, add_white=False)
    assert_allclose(new.R, [[0.4]], rtol=0)


def test_host_settings_are_kept_and_host_untouched():
    kf = angle_host()
    kf.alpha = 1.02
    kf.inv = np.linalg.pinv
    kf.my_setting = {"sensor": "imu0"}
    before = copy.deepcopy(kf.__dict__)
    new, _ = augment(kf, gm_drift(), input_states=0, dt=DT)
    assert new.alpha == pytest.approx(1.02) and new.inv is np.linalg.pinv
    assert new.my_setting == {"sensor": "imu0"}
    for key in ("x", "P", "F", "Q", "H", "R", "B"):
        assert_allclose(getattr(kf, key), before[key], rtol=0)
    kf.x = np.array([0.1])  # a 1-D host state stays 1-D
    new, _ = augment(kf, gm_drift(), input_states=0, dt=DT)
    assert new.x.shape == (2,)


def test_three_axes_one_drift_each():
    kf = KalmanFilter(dim_x=3, dim_z=3, dim_u=3)
    kf.B = np.eye(3) * DT
    drifts = [gm_drift(0.9), ar2_drift(), gm_drift(0.5, R=0.0)]
    new, idx = augment(kf, drifts, input_states=[0, 1, 2], measurement_rows=[None, 1, None], dt=DT)
    assert new.dim_x == 3 + 1 + 2 + 1
    assert idx.drifts == [slice(3, 4), slice(4, 6), slice(6, 7)]
    assert new.F[0, 3] == -DT and new.F[1, 4] == -DT and new.F[2, 6] == -DT
    assert new.F[1, 5] == 0.0 and new.H[1, 4] == 1.0 and new.H[0, 3:].sum() == 0.0
    assert_allclose(idx.readouts() @ np.arange(7.0), [3.0, 4.0, 6.0])


def test_drift_at_a_slower_integer_step_is_converted_exactly():
    d = gm_drift(dt=DT)
    new, idx = augment(rate_host(), d, measurement_rows=0, dt=3 * DT)
    assert_allclose(new.F[1, 1], 0.9**3, rtol=1e-14)
    assert_allclose(new.Q[1, 1], 0.01 * (1 + 0.81 + 0.81**2), rtol=1e-14)
    assert idx.dt == 3 * DT


def test_faster_filter_needs_continuous_form_or_hold():
    with pytest.raises(StepError, match="use method='hold'"):
        augment(rate_host(), gm_drift(dt=4 * DT), measurement_rows=0, dt=DT)
    new, _ = augment(rate_host(), gm_drift(dt=4 * DT, continuous=True), measurement_rows=0, dt=DT)
    assert_allclose(new.F[1, 1], 0.9**0.25, rtol=1e-12)
    new, idx = augment(
        rate_host(), gm_drift(dt=4 * DT), measurement_rows=0, dt=DT, step_method="hold"
    )
    Fs, Qs = idx.periodic
    assert Fs.shape == (4, 2, 2)
    assert_allclose(Fs[:, 1, 1], [1.0, 1.0, 1.0, 0.9], rtol=0)
    assert_allclose(Qs[:, 1, 1], [0.0, 0.0, 0.0, 0.01], rtol=0)
    assert_allclose(new.F, Fs[0], rtol=0)


@pytest.mark.parametrize(
    "kwargs, err, match",
    [
        (dict(dt=DT), InputError, "coupled to nothing"),
        (dict(measurement_rows=1, dt=DT), InputError, "out of range"),
        (dict(measurement_rows=[0, 0], dt=DT), InputError, "one entry per drift"),
        (dict(measurement_rows=0), StepError, "pass dt="),
        (dict(measurement_rows=0, dt=0.015), StepError, "cannot convert"),
        # the one step check (issue 14): InputError, a StepError before
        (dict(measurement_rows=0, dt=0.0), InputError, "dt must be positive and finite"),
        (dict(measurement_rows=0, dt=float("inf")), InputError, "dt must be positive"),
    ],
)
def test_augment_errors(kwargs, err, match):
    with pytest.raises(err, match=match):
        augment(rate_host(), gm_drift(), **kwargs)


def test_augment_rejects_non_filters_and_non_models():
    with pytest.raises(InputError, match="filterpy KalmanFilter"):
        augment(object(), gm_drift(), measurement_rows=0, dt=DT)
    with pytest.raises(InputError, match="DriftModel or a StateSpace"):
        augment(rate_host(), "ar16", measurement_rows=0, dt=DT)


# ------------------------------------------------------------- EKF and UKF versus KF


def linear_problem(n_steps=60, seed=4):
    rng = np.random.default_rng(seed)
    return rng.normal(size=n_steps) * 0.1, rng.normal(size=n_steps) * 0.5


def run_kf(kf, zs, us):
    xs, Ps = [], []
    for z, u in zip(zs, us, strict=True):
        kf.predict(u=np.array([[u]]))
        kf.update(np.array([[z]]))
        xs.append(np.asarray(kf.x).reshape(-1).copy())
        Ps.append(kf.P.copy())
    return np.array(xs), np.array(Ps)


def test_ekf_augmentation_equals_kf_augmentation():
    zs, us = linear_problem()
    host = angle_host()
    akf, _ = augment(host, ar2_drift(), input_states=0, dt=DT)
    x_ref, P_ref = run_kf(akf, zs, us)

    ekf = ExtendedKalmanFilter(dim_x=1, dim_z=1, dim_u=1)
    for key in ("x", "P", "F", "Q", "R", "B"):
        setattr(ekf, key, copy.deepcopy(getattr(host, key)))
    aekf, _ = augment(ekf, ar2_drift(), input_states=0, dt=DT)

    def HJacobian(x):  # host-sized, as the user wrote it
        assert np.asarray(x).shape[0] == 1
        return np.array([[1.0]])

    def Hx(x):
        return np.array([[x[0, 0]]])

    xs, Ps = [], []
    for z, u in zip(zs, us, strict=True):
        aekf.F = np.array([[1.0]])  # host-sized Jacobian: only the host block changes
        aekf.predict(u=np.array([[u]]))
        aekf.update(np.array([[z]]), HJacobian, Hx)
        xs.append(aekf.x.reshape(-1).copy())
        Ps.append(aekf.P.copy())
    assert_allclose(np.array(xs), x_ref, rtol=1e-12, atol=1e-15)
    assert_allclose(np.array(Ps), P_ref, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("points", ["merwe", "julier"])
def test_ukf_augmentation_equals_kf_augmentation(points):
    zs, us = linear_problem()
    host = angle_host()
    drift = ar2_drift()
    akf, _ = augment(host, drift, input_states=0, measurement_rows=0, dt=DT)
    x_ref, P_ref = run_kf(akf, zs, us)

    def fx(x, dt, u=0.0):  # host-sized
        return np.array([x[0] + dt * u])

    def hx(x):
        return np.array([x[0]])

    pts = (
        MerweScaledSigmaPoints(1, alpha=0.5, beta=2.0, kappa=2.0)
        if points == "merwe"
        else JulierSigmaPoints(1, kappa=2.0)
    )
    ukf = UnscentedKalmanFilter(dim_x=1, dim_z=1, dt=DT, hx=hx, fx=fx, points=pts)
    ukf.x = host.x.reshape(-1).copy()
    ukf.P, ukf.Q, ukf.R = host.P.copy(), host.Q.copy(), host.R.copy()
    aukf, idx = augment(ukf, drift, input_states=0, measurement_rows=0)
    assert aukf.points_fn.n == 3 and aukf._num_sigmas == aukf.points_fn.num_sigmas()
    xs, Ps = [], []
    for z, u in zip(zs, us, strict=True):
        aukf.predict(u=u)
        aukf.update(np.array([z]))
        xs.append(aukf.x.copy())
        Ps.append(aukf.P.copy())
    assert_allclose(np.array(xs), x_ref, rtol=1e-8, atol=1e-12)
    assert_allclose(np.array(Ps), P_ref, rtol=1e-8, atol=1e-12)
    with pytest.raises(StepError, match="built for dt"):
        aukf.predict(dt=2 * DT, u=0.0)


def test_fitted_drift_models_plug_in_with_their_step():
    import driftkf
    from driftkf.statespace import discretize

    rng = np.random.default_rng(0)
    y = np.cumsum(rng.normal(size=20000)) * 1e-5 + rng.normal(size=20000) * 1e-3
    gm = driftkf.GaussMarkov(average=100).fit(y, 100.0)  # a model of 1 s means
    ss = gm.state_space()
    assert ss.dt == pytest.approx(1.0) and ss.continuous is not None
    new, idx = augment(angle_host(), gm, input_states=0, dt=DT)  # exact through (A, Qc)
    F_ref, Q_ref = discretize(ss.continuous[0], ss.continuous[1], DT)
    blk = idx.drifts[0]
    assert_allclose(new.F[blk, blk], F_ref, rtol=1e-13, atol=1e-15)
    assert_allclose(new.Q[blk, blk], Q_ref, rtol=1e-13, atol=1e-30)
    assert_allclose(new.F[0, blk], -DT * ss.H, rtol=0)

    ar = driftkf.ARIMADrift(order=(2, 0, 0), average=100).fit(y, 100.0)
    assert ar.state_space().continuous is None
    with pytest.raises(StepError, match="use method='hold'"):
        augment(angle_host(), ar, input_states=0, dt=DT)
    held, hidx = augment(angle_host(), ar, input_states=0, dt=DT, step_method="hold")
    assert hidx.periodic[0].shape[0] == 100
    blk = hidx.drifts[0]
    assert_allclose(hidx.periodic[0][99][blk, blk], ar.state_space().F, rtol=0)
    assert_allclose(hidx.periodic[0][0][blk, blk], np.eye(blk.stop - blk.start), rtol=0)


def test_predict_with_a_flat_input_keeps_the_state_a_column():
    """filterpy's shape trap: x (n, 1) + B @ u with u of shape (1,) broadcasts x to (n, n).
    The augmented filters shape u like x; the result equals filterpy's with a column u."""
    from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter

    from driftkf.augment import augment
    from driftkf.statespace import StateSpace

    gm = StateSpace([[0.99]], [[1e-6]], [1.0], [0.0], [[1e-4]], dt=0.01, names=["b"])
    for cls in (KalmanFilter, ExtendedKalmanFilter):
        host = cls(dim_x=1, dim_z=1, dim_u=1)
        host.x = np.array([[0.1]])
        host.F, host.B = np.eye(1), 0.01 * np.eye(1)
        if cls is KalmanFilter:
            host.H = np.eye(1)
        host.Q, host.R, host.P = 1e-8 * np.eye(1), 1e-4 * np.eye(1), 0.1 * np.eye(1)
        a, _ = augment(host, [gm], input_states=[0], dt=0.01)
        b, _ = augment(host, [gm], input_states=[0], dt=0.01)
        g = 0.37
        if cls is KalmanFilter:
            a.predict(u=np.array([g]))
            b.predict(u=np.array([[g]]))
        else:
            a.predict_x(u=np.array([g]))
            b.predict_x(u=np.array([[g]]))
        assert a.x.shape == (2, 1)
        assert_allclose(a.x, b.x, rtol=0, atol=0)
        # the unguarded filterpy behaviour this protects against
        raw = cls.predict if cls is KalmanFilter else cls.predict_x
        c, _ = augment(host, [gm], input_states=[0], dt=0.01)
        raw(c, u=np.array([g]))
        assert c.x.shape == (2, 2)
        with pytest.raises(InputError):
            (a.predict if cls is KalmanFilter else a.predict_x)(u=np.array([g, g]))


def test_augment_matrices_refuses_a_periodic_host_and_a_hold_at_another_step():
    from driftkf.augment import augment_matrices
    from driftkf.kalman import LinearModel

    host = LinearModel(F=np.ones((2, 1, 1)), Q=np.zeros((2, 1, 1)), H=[[1.0]], R=[[1.0]],
                       x0=[0.0], P0=[[1.0]])  # fmt: skip
    with pytest.raises(InputError, match="time-invariant"):
        augment_matrices(host, gm_drift(), dt=DT, measurement_rows=0)
    ar = StateSpace([[0.5]], [[1.0]], [1.0], [0.0], [[1.0]], dt=4 * DT)
    held = ar.to_step(DT, method="hold")
    host = LinearModel(F=[[1.0]], Q=[[0.0]], H=[[1.0]], R=[[1.0]], x0=[0.0], P0=[[1.0]])
    model, idx = augment_matrices(host, held, dt=DT, input_states=0)
    assert model.F.shape == (4, 2, 2) and idx.periodic is not None
    with pytest.raises(StepError, match="held"):
        augment_matrices(host, held, dt=2 * DT, input_states=0)
