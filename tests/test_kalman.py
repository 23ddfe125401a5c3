"""driftkf.kalman against filterpy's KalmanFilter.batch_filter / rts_smoother."""

import copy

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from numpy.testing import assert_allclose

from driftkf import InputError, ModelError, StateSpace, augment
from driftkf.kalman import FilterResult, batch_filter, batch_smoother, rts_smoother

RTOL = 1e-9


def random_kf(n, m, n_u=0, seed=0, column=True):
    rng = np.random.default_rng(seed)
    kf = KalmanFilter(dim_x=n, dim_z=m, dim_u=n_u)
    F = rng.normal(size=(n, n))
    kf.F = F * (0.97 / np.max(np.abs(np.linalg.eigvals(F))))
    G = rng.normal(size=(n, n))
    kf.Q = 0.1 * G @ G.T + 0.01 * np.eye(n)
    kf.H = rng.normal(size=(m, n))
    G = rng.normal(size=(m, m))
    kf.R = G @ G.T + 0.5 * np.eye(m)
    kf.x = rng.normal(size=(n, 1)) if column else rng.normal(size=n)
    G = rng.normal(size=(n, n))
    kf.P = G @ G.T + np.eye(n)
    if n_u:
        kf.B = rng.normal(size=(n, n_u))
    return kf


def missing_pattern(n_steps, kind, seed=0):
    rng = np.random.default_rng(seed + 100)
    if kind == "none":
        return np.zeros(n_steps, bool)
    if kind == "random":
        return rng.random(n_steps) < 0.2
    mask = np.zeros(n_steps, bool)  # a gap after the filter has settled, then recovery
    mask[150:190] = True
    return mask


def filterpy_run(kf, Z, miss, us=None, update_first=False):
    kf = copy.deepcopy(kf)
    col = np.asarray(kf.x).ndim == 2
    zs = [None if miss[k] else (Z[k].reshape(-1, 1) if col else Z[k]) for k in range(len(Z))]
    ul = None if us is None else [u.reshape(-1, 1) if col else u for u in us]
    mu, cov, mp, cp = kf.batch_filter(zs, us=ul, update_first=update_first)
    flat = (lambda a: a[:, :, 0]) if col else (lambda a: a)
    return kf, flat(mu), cov, flat(mp), cp


def close(a, b):
    # relative to the size of the quantity (elements near zero are compared to its scale)
    scale = np.max(np.abs(b))
    assert_allclose(a, b, rtol=RTOL, atol=RTOL * scale)


CASES = [
    # n, m, n_u, missing, update_first, column x
    (1, 1, 0, "none", False, True),
    (3, 1, 1, "random", False, True),
    (4, 2, 0, "gap", False, False),
    (5, 3, 2, "random", True, True),
    (17, 1, 1, "gap", False, True),
    (6, 2, 1, "none", True, False),
]


@pytest.mark.parametrize("n, m, n_u, missing, update_first, column", CASES)
def test_batch_filter_equals_filterpy(n, m, n_u, missing, update_first, column):
    kf = random_kf(n, m, n_u, seed=n * 10 + m, column=column)
    n_steps = 400
    rng = np.random.default_rng(n)
    Z = rng.normal(size=(n_steps, m))
    us = rng.normal(size=(n_steps, n_u)) if n_u else None
    miss = missing_pattern(n_steps, missing, seed=n)
    Zn = Z.copy()
    Zn[miss] = np.nan
    res = batch_filter(Zn, kf, us=us, update_first=update_first)
    _, mu, cov, mp, cp = filterpy_run(kf, Z, miss, us, update_first)
    close(res.x, mu)
    close(res.P, cov)
    close(res.x_prior, mp)
    close(res.P_prior, cp)
    # a list with None entries is the same input
    zl = [None if miss[k] else Z[k] for k in range(n_steps)]
    res2 = batch_filter(zl, kf, us=us, update_first=update_first)
    assert_allclose(res2.x, res.x, rtol=0, atol=0)


@pytest.mark.parametrize("n, m, n_u, missing, update_first, column", [c for c in CASES if not c[4]])
def test_rts_smoother_equals_filterpy(n, m, n_u, missing, update_first, column):
    kf = random_kf(n, m, n_u, seed=n + m, column=column)
    n_steps = 300
    rng = np.random.default_rng(n + 1)
    Z = rng.normal(size=(n_steps, m))
    us = rng.normal(size=(n_steps, n_u)) if n_u else None
    miss = missing_pattern(n_steps, missing, seed=n)
    Zn = Z.copy()
    Zn[miss] = np.nan
    res = batch_filter(Zn, kf, us=us)
    kf_after, mu, cov, _, _ = filterpy_run(kf, Z, miss, us)
    xs_ref, Ps_ref, K_ref, Pp_ref = kf_after.rts_smoother(
        mu.reshape(mu.shape + (1,)) if column else mu, cov
    )
    sm = rts_smoother(res)
    close(sm.x, xs_ref[:, :, 0] if column else xs_ref)
    close(sm.P, Ps_ref)
    close(sm.K, K_ref)
    close(sm.P_pred, Pp_ref)
    # the (Xs, Ps) tuple form with the filter's matrices gives the same
    sm2 = rts_smoother((mu, cov), kf)
    close(sm2.x, sm.x)


def test_loglik_equals_sum_of_filterpy_log_likelihoods():
    kf = random_kf(4, 2, seed=7)
    rng = np.random.default_rng(7)
    Z = rng.normal(size=(200, 2))
    miss = missing_pattern(200, "random", seed=7)
    ref = copy.deepcopy(kf)
    total = 0.0
    for k in range(200):
        ref.predict()
        if miss[k]:
            ref.update(None)
        else:
            ref.update(Z[k].reshape(-1, 1))
            total += ref.log_likelihood
    Zn = Z.copy()
    Zn[miss] = np.nan
    assert_allclose(batch_filter(Zn, kf).loglik, total, rtol=1e-10)


def test_partial_nan_updates_with_observed_rows():
    kf = random_kf(4, 3, seed=9)
    rng = np.random.default_rng(9)
    Z = rng.normal(size=(120, 3))
    Z[::5, 1] = np.nan
    Z[::7, [0, 2]] = np.nan
    ref = copy.deepcopy(kf)
    xs = []
    for z in Z:
        ref.predict()
        obs = ~np.isnan(z)
        if obs.any():
            ref.update(z[obs].reshape(-1, 1), R=ref.R[np.ix_(obs, obs)], H=kf.H[obs])
        xs.append(ref.x[:, 0].copy())
    res = batch_filter(Z, kf)
    close(res.x, np.array(xs))
    close(res.P[-1], ref.P)


def test_explicit_matrices_equal_the_filter_form():
    kf = random_kf(3, 1, n_u=1, seed=2)
    rng = np.random.default_rng(2)
    Z, us = rng.normal(size=100), rng.normal(size=100)
    a = batch_filter(Z, kf, us=us)
    b = batch_filter(Z, F=kf.F, H=kf.H, Q=kf.Q, R=kf.R[0, 0], x0=kf.x[:, 0], P0=kf.P, B=kf.B, us=us)
    assert_allclose(b.x, a.x, rtol=0, atol=0)
    assert_allclose(b.P, a.P, rtol=0, atol=0)
    assert a.loglik == b.loglik


def test_fading_memory_alpha():
    kf = random_kf(3, 1, seed=3)
    kf.alpha = 1.01
    Z = np.random.default_rng(3).normal(size=150)
    _, mu, cov, _, _ = filterpy_run(kf, Z.reshape(-1, 1), np.zeros(150, bool))
    res = batch_filter(Z, kf)
    close(res.x, mu)
    close(res.P, cov)


def test_steady_state_changes_nothing_and_resumes_after_a_gap():
    kf = random_kf(5, 1, seed=11)
    n_steps = 3000
    Z = np.random.default_rng(11).normal(size=(n_steps, 1))
    miss = np.zeros(n_steps, bool)
    miss[1500:1510] = True  # long after convergence: P must grow and converge again
    miss[2500] = True
    Zn = Z.copy()
    Zn[miss] = np.nan
    fast = batch_filter(Zn, kf)
    slow = batch_filter(Zn, kf, steady_state=False)
    assert fast.n_steady > 2000 and slow.n_steady == 0
    assert_allclose(fast.x, slow.x, rtol=1e-12, atol=1e-13)
    assert_allclose(fast.P, slow.P, rtol=1e-12, atol=1e-15)
    _, mu, cov, _, _ = filterpy_run(kf, Z, miss)
    close(fast.x, mu)
    close(fast.P, cov)
    # during the gap the covariance grows, as filterpy's does
    assert np.trace(fast.P[1509]) > 1.5 * np.trace(fast.P[1499])


def test_store_modes_and_readout():
    kf = random_kf(4, 1, seed=5)
    Z = np.random.default_rng(5).normal(size=500)
    Z[100:120] = np.nan
    r = np.array([1.0, -2.0, 0.0, 0.5])
    full = batch_filter(Z, kf, store="full", readout=r)
    assert full.x.shape == (500, 4) and full.P.shape == (500, 4, 4)
    assert_allclose(full.readout_mean, full.x @ r, rtol=1e-12, atol=1e-14)
    assert_allclose(full.readout_var, np.einsum("i,kij,j->k", r, full.P, r), rtol=1e-12)
    states = batch_filter(Z, kf, store="states", readout=np.vstack([r, r[::-1]]))
    assert states.P is None and states.P_prior is None
    assert_allclose(states.x, full.x, rtol=0, atol=0)
    assert states.readout_mean.shape == (500, 2)
    ro = batch_filter(Z, kf, store="readout", readout=r)
    assert ro.x is None and ro.P is None
    assert_allclose(ro.readout_mean, full.readout_mean, rtol=0, atol=0)
    assert_allclose(ro.readout_var, full.readout_var, rtol=0, atol=0)
    assert_allclose(ro.x_last, full.x[-1], rtol=0, atol=0)
    assert_allclose(ro.P_last, full.P[-1], rtol=0, atol=0)
    sm_full = rts_smoother(full, readout=r)
    sm_ro = rts_smoother(full, store="readout", readout=r)
    assert sm_ro.x is None and sm_ro.P is None
    assert_allclose(sm_ro.readout_mean, sm_full.x @ r, rtol=1e-12, atol=1e-14)
    assert_allclose(sm_ro.readout_var, np.einsum("i,kij,j->k", r, sm_full.P, r), rtol=1e-12)


def test_batches_chain_through_x_last_P_last():
    kf = random_kf(3, 1, seed=6)
    Z = np.random.default_rng(6).normal(size=400)
    whole = batch_filter(Z, kf)
    first = batch_filter(Z[:250], kf)
    second = batch_filter(Z[250:], F=kf.F, H=kf.H, Q=kf.Q, R=kf.R, x0=first.x_last, P0=first.P_last)
    assert_allclose(second.x, whole.x[250:], rtol=1e-12, atol=1e-14)


def test_periodic_model_equals_filterpy_with_per_step_F():
    host = KalmanFilter(dim_x=1, dim_z=1, dim_u=1)
    host.B = np.array([[0.01]])
    host.Q = np.array([[1e-6]])
    host.R = np.array([[1e-4]])
    host.H = np.array([[1.0]])
    drift = StateSpace([[0.95]], [[1e-4]], [1.0], [0.0], [[1e-3]], dt=0.04)
    akf, idx = augment(host, drift, input_states=0, dt=0.01, step_method="hold")
    Fs, Qs = idx.periodic
    rng = np.random.default_rng(8)
    N = 2000
    Z, us = rng.normal(size=N) * 0.01, rng.normal(size=N)
    Z[1200:1203] = np.nan  # leave the periodic steady state and come back
    res = batch_filter(Z, akf, F=Fs, Q=Qs, us=us)
    assert res.n_steady > 500
    ref = copy.deepcopy(akf)
    mu, cov, _, _ = ref.batch_filter(
        [None if np.isnan(z) else z for z in Z],
        Fs=[Fs[i % 4] for i in range(N)],
        Qs=[Qs[i % 4] for i in range(N)],
        us=list(us.reshape(-1, 1, 1)),
    )
    close(res.x, mu[:, :, 0])
    close(res.P, cov)


def test_long_run_near_unit_roots_stays_symmetric_positive_definite():
    # AR(2) with a double root at 0.9999 read out through an integrated angle: the hard case
    r = 0.9999
    F_d = np.array([[2 * r, -r * r], [1.0, 0.0]])
    drift = StateSpace(F_d, np.diag([1e-10, 0.0]), [1.0, 0.0], [0.0, 0.0], np.eye(2) * 1e-4, 0.01)
    host = KalmanFilter(dim_x=1, dim_z=1, dim_u=1)
    host.B, host.Q, host.R, host.P = (
        np.array([[0.01]]),
        np.array([[1e-10]]),
        np.array([[1e-6]]),
        np.array([[1e-2]]),
    )
    akf, idx = augment(host, drift, input_states=0, dt=0.01)
    rng = np.random.default_rng(12)
    x0, P0 = akf.x[:, 0], akf.P
    for _ in range(5):  # 5 x 20,000 steps of the full recursion, checked at every step
        Z = rng.normal(size=20000) * 1e-3
        res = batch_filter(Z, F=akf.F, H=akf.H, Q=akf.Q, R=akf.R, x0=x0, P0=P0, steady_state=False)
        assert np.all(np.isfinite(res.P)) and np.all(np.isfinite(res.x))
        assert_allclose(res.P, np.transpose(res.P, (0, 2, 1)), rtol=0, atol=0)
        assert np.all(np.linalg.eigvalsh(res.P[::50]).min(axis=1) > 0)
        x0, P0 = res.x_last, res.P_last
    assert np.linalg.eigvalsh(P0).min() > 0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(store="all"), "store must be"),
        (dict(F=np.eye(2)), "F must be"),
        (dict(H=np.ones(5)), "H must be"),
        (dict(us=np.ones(10)), "no B"),
        (dict(steady_tol=-1.0), "steady_tol"),
    ],
)
def test_input_errors(kwargs, match):
    kf = random_kf(3, 1)
    with pytest.raises(InputError, match=match):
        batch_filter(np.zeros(10), kf, **kwargs)


def test_missing_matrices_and_bad_measurements():
    with pytest.raises(InputError, match="missing: Q, R"):
        batch_filter(np.zeros(3), F=np.eye(1), H=np.eye(1), x0=[0.0], P0=np.eye(1))
    with pytest.raises(InputError, match="measurement 1 has 3 values"):
        batch_filter([[0.0, 1.0], [1.0, 2.0, 3.0]], random_kf(2, 2))
    with pytest.raises(InputError, match="infinite"):
        batch_filter([0.0, np.inf], random_kf(2, 1))


def test_singular_innovation_is_a_model_error():
    with pytest.raises(ModelError, match="not positive definite at step 0"):
        batch_filter(
            np.ones(5),
            F=np.eye(1),
            H=np.zeros((1, 1)),
            Q=np.zeros((1, 1)),
            R=np.zeros((1, 1)),
            x0=[0.0],
            P0=np.eye(1),
        )


def test_smoother_needs_covariances():
    res = batch_filter(np.zeros(20), random_kf(2, 1), store="states")
    assert isinstance(res, FilterResult)
    with pytest.raises(InputError, match="store='full'"):
        rts_smoother(res)


@pytest.mark.parametrize("segment", [1, 7, 64, None, 10_000])
def test_batch_smoother_equals_rts_smoother_of_the_full_filter(segment):
    kf = random_kf(5, 1, n_u=1, seed=3)
    rng = np.random.default_rng(0)
    Z, us = rng.normal(size=800), rng.normal(size=800)
    Z[300:320] = np.nan
    r = np.arange(5.0)
    ref = rts_smoother(batch_filter(Z, kf, us=us), readout=r)
    got = batch_smoother(Z, kf, us=us, readout=r, store="states", segment=segment)
    close(got.x, ref.x)
    close(got.readout_mean, ref.readout_mean)
    close(got.readout_var, ref.readout_var)


def test_batch_smoother_with_a_periodic_model():
    host = KalmanFilter(dim_x=1, dim_z=1, dim_u=1)
    host.B, host.Q, host.R = np.array([[0.01]]), np.array([[1e-6]]), np.array([[1e-4]])
    host.H = np.array([[1.0]])
    drift = StateSpace([[0.95]], [[1e-4]], [1.0], [0.0], [[1e-3]], dt=0.04)
    akf, idx = augment(host, drift, input_states=0, dt=0.01, step_method="hold")
    Fs, Qs = idx.periodic
    rng = np.random.default_rng(9)
    Z, us = rng.normal(size=300) * 0.01, rng.normal(size=300)
    ref = rts_smoother(batch_filter(Z, akf, F=Fs, Q=Qs, us=us), readout=idx.readout(0))
    # filterpy's smoother with the per-step matrices agrees with ours
    kf = copy.deepcopy(akf)
    mu, cov, _, _ = kf.batch_filter(
        list(Z),
        Fs=[Fs[i % 4] for i in range(300)],
        Qs=[Qs[i % 4] for i in range(300)],
        us=list(us.reshape(-1, 1, 1)),
    )
    xs_ref, _, _, _ = kf.rts_smoother(
        mu, cov, Fs=[Fs[i % 4] for i in range(300)], Qs=[Qs[i % 4] for i in range(300)]
    )
    close(ref.x, xs_ref[:, :, 0])
    got = batch_smoother(Z, akf, F=Fs, Q=Qs, us=us, readout=idx.readout(0), segment=7)
    assert got.x is None
    close(got.readout_mean, ref.readout_mean)
    close(got.readout_var, ref.readout_var)


def test_empty_batch_returns_the_start():
    kf = random_kf(3, 2, seed=1)
    res = batch_filter(np.zeros((0, 2)), kf)
    assert res.n_steps == 0 and res.x.shape == (0, 3) and res.loglik == 0.0
    assert_allclose(res.x_last, kf.x[:, 0], rtol=0)
    assert_allclose(res.P_last, kf.P, rtol=0)
    assert rts_smoother(res).x.shape == (0, 3)


# ---------------------------------------------------------------- singular predicted covariances
# ARIMA companions (driftkf.models._arma_ss) carry a known constant-mean state (variance 0,
# no noise), integrator states and a rank-1 Q: F P F' + Q is singular and a Cholesky-based
# smoother gain does not exist. Two independent references: the posterior of the whole state
# trajectory computed as one joint Gaussian (no smoother recursion, no inverse of F P F' + Q),
# and a test-local numpy RTS smoother with np.linalg.pinv.


def joint_gaussian_posterior(F, Q, H, R, x0, P0, Z):
    """Mean and covariance of x_1..x_T given the observed z (NaN = missing), dense."""
    n, T = F.shape[0], Z.shape[0]
    mu = np.empty((T, n))
    Sig = np.zeros((T * n, T * n))
    x, P = x0.copy(), P0.copy()
    Fpow = [np.eye(n)]
    for _ in range(T):
        Fpow.append(F @ Fpow[-1])
    diag = []
    for k in range(T):
        x, P = F @ x, F @ P @ F.T + Q
        mu[k] = x
        diag.append(P)
    for k in range(T):
        for i in range(k + 1):
            block = Fpow[k - i] @ diag[i]  # Cov(x_k, x_i) = F^(k-i) Cov(x_i, x_i)
            Sig[k * n : (k + 1) * n, i * n : (i + 1) * n] = block
            Sig[i * n : (i + 1) * n, k * n : (k + 1) * n] = block.T
    obs = [(k, c) for k in range(T) for c in range(Z.shape[1]) if not np.isnan(Z[k, c])]
    Hbig = np.zeros((len(obs), T * n))
    Rbig = np.zeros((len(obs), len(obs)))
    zvec = np.empty(len(obs))
    for r, (k, c) in enumerate(obs):
        Hbig[r, k * n : (k + 1) * n] = H[c]
        zvec[r] = Z[k, c]
        for r2, (k2, c2) in enumerate(obs):
            if k2 == k:
                Rbig[r, r2] = R[c, c2]
    S = Hbig @ Sig @ Hbig.T + Rbig
    G = np.linalg.solve(S, Hbig @ Sig).T
    mpost = mu.reshape(-1) + G @ (zvec - Hbig @ mu.reshape(-1))
    Ppost = Sig - G @ Hbig @ Sig
    blocks = np.array([Ppost[k * n : (k + 1) * n, k * n : (k + 1) * n] for k in range(T)])
    return mpost.reshape(T, n), blocks


def numpy_rts_pinv(F, Q, Xs, Ps):
    xs, Pss = Xs.copy(), Ps.copy()
    for k in range(len(Xs) - 2, -1, -1):
        Pp = F @ Ps[k] @ F.T + Q
        K = Ps[k] @ F.T @ np.linalg.pinv(Pp, rcond=1e-12, hermitian=True)
        xs[k] = Xs[k] + K @ (xs[k + 1] - F @ Xs[k])
        Pss[k] = Ps[k] + K @ (Pss[k + 1] - Pp) @ K.T
    return xs, Pss


def arima_like(kind, root=0.9):
    """(F, Q, H, x0, P0) of an ARIMA companion with a known mean state."""
    from driftkf.models._arma_ss import arima_state_space

    if kind == "arma11+mean":
        ss = arima_state_space([root], [0.4], 0, 2e-3, 1e-6, 0.04)
    elif kind == "arima111+mean":
        ss = arima_state_space([root], [0.4], 1, 1e-5, 1e-6, 0.04, variance_scale=1e-6)
    else:  # an AR(3) with a root at 0.9999 (the acceptance's near-unit root) and a mean
        roots = np.array([root, 0.5, -0.3])
        ar = -np.real(np.poly(roots))[1:]
        ss = arima_state_space(ar, [], 0, 1e-3, 1e-8, 0.04, nonstationary="diffuse")
    return ss.F, ss.Q, ss.H.reshape(1, -1), ss.x0, ss.P0


@pytest.mark.parametrize(
    "kind, root", [("arma11+mean", 0.9), ("arima111+mean", 0.7), ("ar3+mean", 0.9999)]
)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_smoother_with_singular_predicted_covariance_equals_joint_gaussian(kind, root, seed):
    F, Q, H, x0, P0 = arima_like(kind, root)
    rng = np.random.default_rng(seed)
    T = 70
    Z = (1e-3 * rng.normal(size=(T, 1))).cumsum(axis=0) * 0.1 + 2e-3
    Z[rng.random(T) < 0.15] = np.nan  # scattered missing samples
    Z[30:42] = np.nan  # and a predict-only gap
    R = np.array([[1e-7]])
    assert np.linalg.matrix_rank(F @ P0 @ F.T + Q) < F.shape[0]  # the case in question
    filt = batch_filter(Z, F=F, H=H, Q=Q, R=R, x0=x0, P0=P0)
    sm = rts_smoother(filt)
    assert sm.n_singular > 0
    m_ref, P_ref = joint_gaussian_posterior(F, Q, H, R, x0, P0, Z)
    scale_x = np.max(np.abs(m_ref))
    assert_allclose(sm.x, m_ref, rtol=1e-7, atol=1e-7 * scale_x)
    # covariances element by element relative to the states' own standard deviations
    sd = np.sqrt(np.maximum(np.einsum("kii->ki", P_ref), 0.0))
    tol = 1e-6 * sd[:, :, None] * sd[:, None, :] + 1e-300
    assert np.all(np.abs(sm.P - P_ref) <= tol + 1e-6 * np.abs(P_ref))
    # the test-local pinv RTS over the same filtered states
    x_np, P_np = numpy_rts_pinv(F, Q, filt.x, filt.P)
    assert_allclose(sm.x, x_np, rtol=1e-8, atol=1e-8 * scale_x)
    assert_allclose(sm.P, P_np, rtol=1e-7, atol=1e-7 * np.max(np.abs(P_np)))
    # the checkpointed smoother takes the same path
    r = H[0]
    bs = batch_smoother(Z, F=F, H=H, Q=Q, R=R, x0=x0, P0=P0, readout=r, store="states", segment=16)
    assert_allclose(bs.x, sm.x, rtol=1e-8, atol=1e-8 * scale_x)
    assert bs.n_singular > 0


@pytest.mark.parametrize("n, m, n_u, missing, update_first, column", [c for c in CASES if not c[4]])
def test_nonsingular_smoother_takes_the_cholesky_path(n, m, n_u, missing, update_first, column):
    kf = random_kf(n, m, n_u, seed=n * 10 + m, column=column)
    Z = np.random.default_rng(n).normal(size=(200, m))
    us = np.random.default_rng(n + 1).normal(size=(200, n_u)) if n_u else None
    assert rts_smoother(batch_filter(Z, kf, us=us)).n_singular == 0


def test_indefinite_predicted_covariance_is_a_model_error():
    F, Q = np.eye(2), np.zeros((2, 2))
    Xs = np.zeros((3, 2))
    Ps = np.array([[[1.0, 0.0], [0.0, -1.0]]] * 3)  # not a covariance
    with pytest.raises(ModelError, match="indefinite at step 1"):
        rts_smoother((Xs, Ps), F=F, Q=Q)
