"""The event filter and smoother (driftkf.kalman._events) against the per-step recursion.

``filter_readout`` runs a time-invariant model on its events only (steps with a
measurement) and interpolates the readout of the steps in between; these tests compare its
filtered and smoothed drift mean and variance at every step with the full per-step
recursion (``batch_filter`` + ``rts_smoother``, ``_per_step_readout``) on the filter models
``driftkf correct`` builds (``correction._drift_filter``), in attitude and still mode, for a
Gauss-Markov drift, a several-state noise model and ARIMA/AR companion forms; with filterpy
directly on a short case; and end to end through ``driftkf correct``.
"""

import csv
import os
import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose

from driftkf import StateSpace
from driftkf import simulation as sim
from driftkf.correction._drift_filter import (
    attitude_filter_model,
    drift_at_log_step,
    still_filter_model,
)
from driftkf.kalman import _filter, filter_readout
from driftkf.kalman._events import (
    MAX_GAP,
    POWER_RTOL,
    event_plan,
    event_steps,
    gap_tables,
    power_table_error,
    step_counts,
)
from driftkf.logio import write_dataflash
from driftkf.models import GaussMarkov, arima_state_space
from driftkf.statespace import power_table, step_power

FS = 400.0
DT = 1.0 / FS
RTOL = 1e-9


# ------------------------------------------------------------------------------ models


def _gm():
    """Gauss-Markov drift: one state (two with the attitude host)."""
    return GaussMarkov.from_physical(tau=40.0, sigma_b=3e-4, dt=DT).state_space()


def _noise_sum():
    """Bias + random walk + two Gauss-Markov terms + white: a NoiseSum's structure."""
    phi1, phi2 = np.exp(-DT / 5.0), np.exp(-DT / 200.0)
    s1, s2, rw = 2e-4, 4e-4, 1e-9
    return StateSpace(
        F=np.diag([1.0, 1.0, phi1, phi2]),
        Q=np.diag([0.0, rw * DT, s1**2 * (1 - phi1**2), s2**2 * (1 - phi2**2)]),
        H=[1.0, 1.0, 1.0, 1.0],
        x0=[1e-4, 0.0, 0.0, 0.0],
        P0=np.diag([1e-6, 1e-8, s1**2, s2**2]),
        dt=DT,
        R=1e-7,
    )


def _arima():
    """ARIMA(2,1,1) companion form with a diffuse integrator; the variance scale is that of a
    400 Hz gyro series (what ARIMADrift passes: the variance of its fit series)."""
    return arima_state_space([0.5, 0.2], [-0.3], 1, 0.0, 1e-10, DT, variance_scale=1e-6)


def _ar3():
    """Stationary AR(3) companion form."""
    return arima_state_space([0.6, 0.2, 0.1], [], 0, 0.0, 1e-9, DT)


def _arma11_mean():
    """ARMA(1,1) with a fitted mean: the mean is a state known exactly (no variance, no
    noise), so every predicted covariance is singular (the per-step smoother's gain takes a
    generalised inverse; the event smoother inverts none)."""
    return arima_state_space([0.9], [0.4], 0, 2e-3, 1e-9, DT)


MODELS = {
    "gm": _gm,
    "noise_sum": _noise_sum,
    "arima211": _arima,
    "ar3": _ar3,
    "arma11_mean": _arma11_mean,
}

#: Models with a diffuse initial state (ARIMA's integrator, P0 = 1e6 x the series variance),
#: and the number of measurements that resolve it (the integrated rate needs two angle
#: references): before them the smoothed variance is a difference of numbers ~1e6 times
#: larger, and the per-step recursion itself agrees with filterpy only to ~2e-5 there.
DIFFUSE = {"arima211": 2}
DIFFUSE_RTOL = 1e-4


# ------------------------------------------------------------------------ measurements


def _attitude_case(ss, seed):
    """30 s at 400 Hz: reference at 10 Hz with timestamp jitter (+-3 steps), a 4 s reference
    dropout, a 3 s still segment (gyro row); an attitude-mode filter model."""
    rng = np.random.default_rng(seed)
    n = int(30 * FS)
    drift, _ = drift_at_log_step(ss, DT)
    model, index = attitude_filter_model(drift, DT, r_att=1e-6, q_angle=DT**2 * 1e-6, r_still=1e-6)
    zs = np.full((n, 2), np.nan)
    slots = np.arange(20, n - 5, 40) + rng.integers(-3, 4, size=np.arange(20, n - 5, 40).size)
    slots = slots[(slots < int(10 * FS)) | (slots > int(14 * FS))]  # dropout 10-14 s
    t = slots * DT
    zs[slots, 0] = -2e-4 * t + 1e-5 * np.sin(t) + rng.normal(0, 1e-3, slots.size)
    still = slice(int(20 * FS), int(23 * FS))
    zs[still, 1] = 2e-4 + rng.normal(0, 1e-3, int(3 * FS))
    return model, index.readout(0), zs


def _still_case(ss, seed):
    """40 s at 400 Hz: three 2 s still segments separated by 15 s of predict-only steps."""
    rng = np.random.default_rng(seed)
    n = int(40 * FS)
    drift, _ = drift_at_log_step(ss, DT)
    model, index = still_filter_model(drift, DT, 1e-7)
    zs = np.full(n, np.nan)
    for a in (0.0, 17.0, 34.0):
        i = int(a * FS)
        zs[i : i + int(2 * FS)] = 3e-4 + a * 1e-6 + rng.normal(0, 1e-3, int(2 * FS))
    return model, index.readout(0), zs


CASES = {"attitude": _attitude_case, "still": _still_case}


def _close(actual, desired):
    """rtol 1e-9 per element; the absolute floor is the rounding of the largest value
    (a mean crossing zero has no relative precision), far below 1e-9 of the signal."""
    assert_allclose(actual, desired, rtol=RTOL, atol=1e-13 * np.max(np.abs(desired)))


@pytest.mark.parametrize("smooth", [False, True], ids=["filter", "smoother"])
@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("name", list(MODELS))
def test_event_readout_equals_the_per_step_recursion(name, case, smooth):
    model, h, zs = CASES[case](MODELS[name](), seed=len(name))
    mean, var, smoothed = filter_readout(zs, model, h, smooth=smooth)
    ref_m, ref_v, ref_smoothed = _filter._per_step_readout(zs, model, h, smooth=smooth)
    assert smoothed == ref_smoothed == smooth
    assert np.isfinite(mean).all() and np.isfinite(var).all()
    _close(mean, ref_m)
    if name in DIFFUSE and smooth:
        measured = np.flatnonzero(np.isfinite(zs.reshape(zs.shape[0], -1)).any(axis=1))
        first = measured[DIFFUSE[name] - 1]
        assert_allclose(var[:first], ref_v[:first], rtol=DIFFUSE_RTOL)
        var, ref_v = var[first:], ref_v[first:]
    assert_allclose(var, ref_v, rtol=RTOL)  # variances are positive: relative only


def test_the_event_path_is_taken_and_the_periodic_model_is_not():
    """The test above compares two different computations: the event path only visits the
    measured steps (a handful here), a held (periodic) model takes the per-step path."""
    model, h, zs = _still_case(_gm(), seed=0)
    assert _filter._runs_on_events(model)
    assert event_steps(zs[:, None]).size < 0.2 * zs.size
    held, _ = drift_at_log_step(_ar3(), DT / 2)  # a model without continuous form, held
    pmodel, pindex = still_filter_model(held, DT / 2, 1e-7)
    assert pmodel.F.shape[0] == 2 and not _filter._runs_on_events(pmodel)
    m1, v1, _ = filter_readout(zs, pmodel, pindex.readout(0), smooth=True)
    m2, v2, _ = _filter._per_step_readout(zs, pmodel, pindex.readout(0), smooth=True)
    assert_allclose(m1, m2, rtol=0)
    assert_allclose(v1, v2, rtol=0)


def test_step_power_equals_repeated_steps():
    ss = _arima()
    F, Q = np.asarray(ss.F), np.asarray(ss.Q)
    Fk, Qk = F.copy(), Q.copy()
    for k in range(1, 70):
        Fp, Qp = step_power(F, Q, k)
        assert_allclose(Fp, Fk, rtol=1e-12, atol=1e-14)
        assert_allclose(Qp, Qk, rtol=1e-12, atol=1e-14 * np.abs(Qk).max())
        Qk = F @ Qk @ F.T + Q
        Fk = F @ Fk
    events = np.array([0, 3, 5, 45, 49])
    plan = event_plan(F, Q, events)
    kidx, Fs = plan.kidx, plan.Fk
    np.testing.assert_array_equal(plan.events, events)  # powers exact: the events kept
    ks = np.diff(np.concatenate([[-1], events]))
    for e, k in enumerate(ks):  # each event's predict has its own step count
        assert_allclose(Fs[kidx[e]], np.linalg.matrix_power(F, k), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_no_gap_between_events_is_longer_than_max_gap(seed):
    rng = np.random.default_rng(seed)
    Z = np.full((5000, 2), np.nan)
    Z[rng.choice(5000, 12, replace=False), rng.integers(0, 2, 12)] = 1.0
    plain, cut = event_steps(Z), event_steps(Z, MAX_GAP)
    assert set(plain) <= set(cut)  # every measured step is still an event
    assert cut[0] == 0 and cut[-1] == Z.shape[0] - 1
    assert np.diff(cut).max() <= MAX_GAP
    assert np.isfinite(Z[np.setdiff1d(cut, plain)]).sum() == 0  # the added ones are empty


@pytest.mark.parametrize("name", list(MODELS))
def test_gap_tables_equal_matrix_powers(name):
    # g_i = (F^i)' h, q_i = h' Q_i h, c_{k,i} = F^{k-i} Q_i h from matrix_power and the
    # step-by-step sum Q_{i+1} = F Q_i F' + Q
    ss = MODELS[name]()
    F, Q = np.asarray(ss.F), np.asarray(ss.Q)
    h = np.asarray(ss.H, dtype=float).reshape(-1)
    counts, _ = step_counts(np.array([0, 1, 41, 80, 121, 161]))
    G, qv, ctab, coff = gap_tables(F, Q, h, counts, True)
    Qi = np.zeros_like(Q)
    for i in range(int(counts.max())):
        Fi = np.linalg.matrix_power(F, i)
        assert_allclose(G[i], Fi.T @ h, rtol=1e-12, atol=1e-15 * np.abs(h).max())
        assert_allclose(qv[i], h @ Qi @ h, rtol=1e-12, atol=1e-300)
        for u, k in enumerate(counts):
            if 0 < i < k:
                want = np.linalg.matrix_power(F, k - i) @ Qi @ h
                scale = 1e-13 * max(np.abs(want).max(), 1e-300)
                assert_allclose(ctab[coff[u] + i - 1], want, rtol=1e-10, atol=scale)
        Qi = F @ Qi @ F.T + Q


# ------------------------------------------------------------------------- filterpy


def _filterpy(model, h, zs, smooth):
    from filterpy.kalman import KalmanFilter

    n = model.n_states
    kf = KalmanFilter(dim_x=n, dim_z=model.H.shape[0])
    kf.F, kf.Q, kf.H, kf.R = model.F[0], model.Q[0], model.H, model.R
    kf.x, kf.P = model.x0.reshape(n, 1).copy(), model.P0.copy()
    xs, Ps = [], []
    for z in zs:
        kf.predict()
        obs = np.isfinite(z)
        if obs.all():
            kf.update(z.reshape(-1, 1))
        elif obs.any():
            kf.update(z[obs].reshape(-1, 1), R=model.R[np.ix_(obs, obs)], H=model.H[obs])
        xs.append(kf.x[:, 0].copy())
        Ps.append(kf.P.copy())
    Xs, Ps = np.array(xs), np.array(Ps)
    if smooth:
        Xs, Ps, _, _ = kf.rts_smoother(Xs[:, :, None], Ps)
        Xs = Xs[:, :, 0]
    return Xs @ h, np.einsum("i,kij,j->k", h, Ps, h)


@pytest.mark.parametrize("smooth", [False, True], ids=["filter", "smoother"])
def test_event_readout_equals_filterpy(smooth):
    """An independent reference: filterpy's KalmanFilter and rts_smoother on every step
    (attitude mode, 2 s: reference at 10 Hz with jitter, a still stretch)."""
    rng = np.random.default_rng(5)
    drift, _ = drift_at_log_step(_noise_sum(), DT)
    model, index = attitude_filter_model(drift, DT, r_att=1e-6, q_angle=1e-12, r_still=1e-6)
    n = 800
    zs = np.full((n, 2), np.nan)
    slots = np.arange(10, n, 40) + rng.integers(-2, 3, size=np.arange(10, n, 40).size)
    zs[slots, 0] = -1e-4 * slots * DT + rng.normal(0, 1e-3, slots.size)
    zs[300:420, 1] = 1e-4 + rng.normal(0, 1e-3, 120)
    mean, var, _ = filter_readout(zs, model, index.readout(0), smooth=smooth)
    ref_m, ref_v = _filterpy(model, index.readout(0), zs, smooth)
    _close(mean, ref_m)
    assert_allclose(var, ref_v, rtol=RTOL)


# ------------------------------------------------------------------------ end to end


def _sim_log(path, seed=0):
    """60 s still then 60 s of flight at 400 Hz, ATT at 10 Hz (attitude mode with a still
    segment: both measurement rows)."""
    spec = {
        "seed": seed,
        "duration": 60.0,
        "sensor": {
            "fs": FS,
            "noise_density": sim.noise_density(0.3, "deg/sqrt(h)"),
            "accel_noise": 0.03,
        },
        "calibration": {"duration": 60.0},
        "motion": {"kind": "flight", "start": 0.0, "turns": 2, "hover": 10.0, "yaw": 0.3},
        "drift": [{"kind": "gauss_markov", "sigma": 3e-4, "tau": 60.0}],
        "reference": {"kind": "heading", "sigma": np.radians(0.5)},
        "outage": [],
    }
    run = sim.simulate(spec)
    t = run.t + 5.0
    step = int(FS / 10)
    eul = np.degrees(run.attitude_true[::step].as_euler("ZYX"))
    att = {"t": t[::step], "roll": eul[:, 2], "pitch": eul[:, 1], "yaw": eul[:, 0]}
    write_dataflash(path, [{"t": t, "gyro": run.gyro, "accel": run.accel}], attitude=att)


def _drift_columns(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    head = rows[0]
    cols = [i for i, c in enumerate(head) if "drift" in c]
    assert cols, head
    return [head[i] for i in cols], np.array([[float(r[i]) for i in cols] for r in rows[1:]])


@pytest.mark.parametrize(
    "extra",
    [[], ["--reference", "none"], ["--causal"]],
    ids=["attitude", "still", "attitude-causal"],
)
def test_correct_equals_the_per_step_recursion(tmp_path, run_cli, monkeypatch, extra):
    """``driftkf correct`` writes the same drift columns with the event filter as with the
    per-step recursion forced (``_runs_on_events`` patched to False)."""
    log = tmp_path / "sim.bin"
    _sim_log(log)
    args = ["correct", log, "--no-plots", "--force", "--quiet", *extra]
    code, _, err = run_cli(*args, "-o", tmp_path / "events")
    assert code == 0, err
    monkeypatch.setattr(_filter, "_runs_on_events", lambda model: False)
    code, _, err = run_cli(*args, "-o", tmp_path / "steps")
    assert code == 0, err
    names, events = _drift_columns(tmp_path / "events" / "corrected.csv")
    names_ref, steps = _drift_columns(tmp_path / "steps" / "corrected.csv")
    assert names == names_ref
    assert np.ptp(steps, axis=0).min() > 0  # a drift estimate, not a constant
    assert_allclose(events, steps, rtol=RTOL, atol=1e-13 * np.abs(steps).max())


_NOTICE_PROBE = """
import sys
import numpy as np
from driftkf.kalman import _kernels, filter_readout, LinearModel
_kernels.announce_compilation(sys.stderr)
m = LinearModel(F=[[1.0]], Q=[[1e-6]], H=[[1.0]], R=[[1.0]], x0=[0.0], P0=[[1.0]])
filter_readout(np.array([0.0, np.nan, 1.0]), m, [1.0])
"""


def test_first_run_notice_on_the_event_path(tmp_path):
    """The correction's filter is the event filter: its first call with a cold numba cache
    prints the one-line first-run notice, a warm one does not."""
    src = os.path.join(os.path.dirname(__file__), "..", "src")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), PYTHONPATH=src)
    runs = [
        subprocess.run([sys.executable, "-c", _NOTICE_PROBE], env=env, capture_output=True)
        for _ in range(2)
    ]
    assert [r.returncode for r in runs] == [0, 0], runs[0].stderr
    assert b"compiling numerical kernels" in runs[0].stderr
    assert b"compiling" not in runs[1].stderr


def _mbf_smoothed_readout(zs, model, h):
    """An independent smoother: the modified Bryson-Frazier recursion, per step, with scalar
    updates. It inverts no predicted covariance (only the scalar innovation variances), so a
    singular one needs no generalised inverse: x_s = x_p - P_p lam, P_s = P_p - P_p Lam P_p,
    with lam and Lam carried backwards through each update and predict.

    References: G. J. Bierman, Factorization Methods for Discrete Sequential Estimation
    (1977), ch. X; Bierman, "Fixed interval smoothing with discrete measurements",
    Int. J. Control 18(1), 1973.
    """
    F, Q, H, R = (np.asarray(a, dtype=np.float64) for a in (model.F, model.Q, model.H, model.R))
    if F.ndim == 3:  # a time-invariant model in the periodic form: one phase
        (F,), (Q,) = F, Q
    zs = zs.reshape(zs.shape[0], -1)
    n = F.shape[0]
    x, P = np.asarray(model.x0, dtype=np.float64), np.asarray(model.P0, dtype=np.float64)
    predicted, updates = [], []
    for z in zs:
        x, P = F @ x, F @ P @ F.T + Q
        predicted.append((x, P))
        rows = []
        for j in np.flatnonzero(np.isfinite(z)):
            S = H[j] @ P @ H[j] + R[j, j]
            K = P @ H[j] / S
            nu = z[j] - H[j] @ x
            rows.append((H[j], S, K, nu))
            A = np.eye(n) - np.outer(K, H[j])
            x, P = x + K * nu, A @ P @ A.T + np.outer(K, K) * R[j, j]
        updates.append(rows)
    lam, Lam = np.zeros(n), np.zeros((n, n))
    mean, var = np.empty(len(zs)), np.empty(len(zs))
    for k in range(len(zs) - 1, -1, -1):
        for Hj, S, K, nu in reversed(updates[k]):
            A = np.eye(n) - np.outer(K, Hj)
            lam, Lam = A.T @ lam - Hj * (nu / S), A.T @ Lam @ A + np.outer(Hj, Hj) / S
        xp, Pp = predicted[k]
        mean[k] = h @ (xp - Pp @ lam)
        var[k] = h @ (Pp - Pp @ Lam @ Pp) @ h
        lam, Lam = F.T @ lam, F.T @ Lam @ F
    return mean, var


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("name", ["arma11_mean", "ar3"])
def test_event_smoother_equals_a_smoother_that_inverts_no_covariance(name, case):
    # arma11_mean: every predicted covariance singular (an RTS gain would need a generalised
    # inverse); ar3: a companion form whose process noise has rank one
    model, h, zs = CASES[case](MODELS[name](), seed=7)
    mean, var, smoothed = filter_readout(zs, model, h, smooth=True)
    assert smoothed
    ref_mean, ref_var = _mbf_smoothed_readout(zs, model, h)
    _close(mean, ref_mean)
    assert_allclose(var, ref_var, rtol=RTOL)


def _ar12_roots_at(radius, seed=12):
    """AR(12) with every root at ``radius``: a companion matrix that is strongly non-normal
    (F^40 has entries 100 times F's at radius 0.95), in the attitude case."""
    angles = np.random.default_rng(seed).uniform(0.05, 3.0, 6)
    roots = radius * np.exp(1j * np.concatenate([angles, -angles]))
    ar = -np.real(np.poly(roots))[1:]
    return _attitude_case(arima_state_space(list(ar), [], 0, 5e-4, 1.8e-7, DT), seed=3)


def _all_counts_error(F, Q):
    counts = np.arange(1, MAX_GAP + 1)
    Fk, Qk = power_table(F, Q, counts)
    return power_table_error(F, Q, counts, Fk, Qk)


@pytest.mark.parametrize("radius", [0.5, 0.6])
def test_event_smoother_equals_bryson_frazier_on_a_non_normal_model(radius):
    # the event smoother undoes the filter's updates (no inverse), so it stays as accurate
    # as its filter where the per-step RTS smoother's generalised inverses of ill-conditioned
    # predicted covariances lose digits (5e-7 of the drift here); the RTS form the event
    # smoother had before (P_p^-1 (P_s - P_p) P_p^-1 formed) gave NaN variances at 0.5
    model, h, zs = _ar12_roots_at(radius)
    assert _all_counts_error(model.F[0], model.Q[0]) < POWER_RTOL  # the event path runs
    ref_mean, ref_var = _mbf_smoothed_readout(zs, model, h)
    mean, var, smoothed = filter_readout(zs, model, h, smooth=True)
    assert smoothed
    assert_allclose(mean, ref_mean, rtol=0, atol=1e-9 * np.abs(ref_mean).max())
    assert_allclose(var, ref_var, rtol=0, atol=1e-9 * ref_var.max())


def test_powers_that_lose_digits_make_every_step_an_event():
    # at radius 0.95 the doubled powers differ from step-by-step products by 1e-4, and the
    # event filter was off by 0.6 % of the drift: every step becomes an event (one-step
    # predicts), the per-step recursion's filter, and the smoother inverts nothing there too.
    # The model is so ill-conditioned that per-step filters differ by their rounding: this
    # one, the per-step recursion and filterpy agree to 5e-9 - 9e-9 of the drift, and the
    # smoother with the Bryson-Frazier reference to 1.1e-8 (the per-step RTS: 4.5e-7)
    model, h, zs = _ar12_roots_at(0.95)
    F, Q = model.F[0], model.Q[0]
    assert _all_counts_error(F, Q) > 1e3 * POWER_RTOL
    plan = event_plan(F, Q, event_steps(zs, MAX_GAP))
    np.testing.assert_array_equal(plan.events, np.arange(len(zs)))
    tol = 1e-7
    mean, var, _ = filter_readout(zs, model, h)
    for ref_mean, ref_var in (
        _filter._per_step_readout(zs, model, h)[:2],
        _filterpy(model, h, zs, False),
    ):
        assert_allclose(mean, ref_mean, rtol=0, atol=tol * np.abs(ref_mean).max())
        assert_allclose(var, ref_var, rtol=0, atol=tol * ref_var.max())
    ref_mean, ref_var = _mbf_smoothed_readout(zs, model, h)
    mean, var, smoothed = filter_readout(zs, model, h, smooth=True)
    assert smoothed
    assert_allclose(mean, ref_mean, rtol=0, atol=tol * np.abs(ref_mean).max())
    assert_allclose(var, ref_var, rtol=0, atol=tol * ref_var.max())


@pytest.mark.parametrize("radius, every_step", [(0.5, False), (0.95, True)])
def test_event_plan_checks_gaps_longer_than_max_gap(radius, every_step):
    # validation's events are not cut at MAX_GAP: the counts up to MAX_GAP are checked
    model, _, _ = _ar12_roots_at(radius)
    events = np.array([0, 3, 3 + 5 * MAX_GAP, 4 + 9 * MAX_GAP])
    plan = event_plan(model.F[0], model.Q[0], events)
    want = np.arange(events[-1] + 1) if every_step else events
    np.testing.assert_array_equal(plan.events, want)
    assert plan.Fk.shape[0] == plan.counts.size and plan.kidx.size == want.size


@pytest.mark.parametrize("name", list(MODELS))
def test_power_table_error_is_rounding_on_near_normal_models(name):
    model, _, _ = _attitude_case(MODELS[name](), seed=1)
    assert _all_counts_error(model.F[0], model.Q[0]) < 1e-13


@pytest.mark.parametrize("radius", [0.8, 0.95])
@pytest.mark.parametrize("decades", [(-6, 3), (3, -6), (-2, 2)])
def test_power_table_error_does_not_depend_on_the_states_units(radius, decades):
    # a diagonal change of units (rad next to rad/s next to a bias in 1e-6 rad/s) scales
    # F's entries by up to 1e9; measured on the balanced matrix, the error moves with the
    # rounding of the other floats (up to 20x here), not with the units (16000x without)
    model, _, _ = _ar12_roots_at(radius)
    F, Q = model.F[0], model.Q[0]
    d = np.logspace(*decades, F.shape[0])
    scaled = _all_counts_error(F * (d[None, :] / d[:, None]), Q / np.outer(d, d))
    assert 0.01 < scaled / _all_counts_error(F, Q) < 100.0
