"""Benchmark: driftkf.kalman.batch_filter against filterpy's predict/update loop.

The filter: a 1-state host (an angle integrated from the gyro, measured
directly) augmented with the paper's AR(16) drift through the input coupling,
17 states, scalar measurement, 1,000,000 steps at dt = 0.01 s. filterpy takes
~30 us per step, so it is timed on the first ``--ref-steps`` steps (default
20,000) and its per-step time is what the ratio uses; the two are also checked
to agree on that slice.

The robustness run: the same filter with the AR(16) roots scaled so that the
largest is 0.9999, 10^7 steps of the full covariance recursion (steady state
off), once with 1% of the measurements missing and once with none; P must
stay finite, symmetric and positive definite (checked every 10^6 steps, the
drift variance at every step), and the steady-state run must give the same
answer.

Run:  PYTHONPATH=src /work/venv/bin/python benchmarks/bench_kalman.py
      (--steps, --ref-steps, --long-steps to change the sizes; --skip-long)
"""

import argparse
import copy
import time

import numpy as np
from filterpy.kalman import KalmanFilter

from driftkf import StateSpace, augment
from driftkf.kalman import batch_filter, batch_smoother, rts_smoother
from driftkf.models._paper import PAPER_AR16  # eq. (4); its intercept is dropped (zero mean)

DT = 0.01


def ar_state_space(coefs, sigma_a, dt):
    p = len(coefs)
    F = np.zeros((p, p))
    F[0] = coefs
    F[1:, :-1] = np.eye(p - 1)
    Q = np.zeros((p, p))
    Q[0, 0] = sigma_a**2
    H = np.zeros(p)
    H[0] = 1.0
    return StateSpace(F, Q, H, np.zeros(p), np.eye(p) * 1e-4, dt, [f"lag{i}" for i in range(p)])


def roots_scaled_to(coefs, largest):
    """AR coefficients whose characteristic roots are ``roots`` scaled to max |root| = largest."""
    roots = np.roots(np.concatenate([[1.0], -coefs]))
    roots *= largest / np.max(np.abs(roots))
    return -np.real(np.poly(roots))[1:]


def host_filter():
    kf = KalmanFilter(dim_x=1, dim_z=1, dim_u=1)
    kf.x = np.zeros((1, 1))
    kf.F = np.eye(1)
    kf.B = np.array([[DT]])  # angle += dt * gyro
    kf.Q = np.array([[1e-8]])
    kf.H = np.eye(1)
    kf.R = np.array([[1e-4]])  # direct angle measurement, 0.01 rad
    kf.P = np.eye(1) * 1e-2
    return kf


def data(n_steps, seed=0):
    rng = np.random.default_rng(seed)
    gyro = rng.normal(size=n_steps) * 1e-2
    angle = np.cumsum(gyro) * DT
    return angle + rng.normal(size=n_steps) * 1e-2, gyro


def filterpy_loop(kf, zs, us, readout):
    kf = copy.deepcopy(kf)
    out = np.empty(len(zs))
    t0 = time.perf_counter()
    for k in range(len(zs)):
        kf.predict(u=np.array([[us[k]]]))
        kf.update(np.array([[zs[k]]]))
        out[k] = readout @ kf.x[:, 0]
    return time.perf_counter() - t0, out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--ref-steps", type=int, default=20_000)
    ap.add_argument("--long-steps", type=int, default=10_000_000)
    ap.add_argument("--skip-long", action="store_true")
    args = ap.parse_args()

    akf, idx = augment(host_filter(), ar_state_space(PAPER_AR16, 1e-4, DT), input_states=0, dt=DT)
    r = idx.readout(0)
    zs, us = data(args.steps)
    batch_filter(zs[:1000], akf, us=us[:1000], store="readout", readout=r)  # load the numba cache

    t0 = time.perf_counter()
    res = batch_filter(zs, akf, us=us, store="readout", readout=r)
    t_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    res_states = batch_filter(zs, akf, us=us, store="states")
    t_states = time.perf_counter() - t0
    t0 = time.perf_counter()
    n_ns = min(args.steps, 100_000)
    batch_filter(zs[:n_ns], akf, us=us[:n_ns], store="readout", readout=r, steady_state=False)
    t_nosteady = (time.perf_counter() - t0) / n_ns

    t_ref, ref_drift = filterpy_loop(akf, zs[: args.ref_steps], us[: args.ref_steps], r)
    per_ref = t_ref / args.ref_steps
    per_ours = t_ours / args.steps
    diff = np.max(np.abs(res.readout_mean[: args.ref_steps] - ref_drift)) / np.max(
        np.abs(ref_drift)
    )
    print(
        f"filter: host 1 state + AR(16) drift = {akf.dim_x} states, scalar z, {args.steps:,} steps"
    )
    print(
        f"driftkf batch_filter store='readout': {t_ours:.3f} s = {per_ours * 1e6:.3f} us/step "
        f"(steady state from step {args.steps - res.n_steady:,})"
    )
    print(
        f"driftkf batch_filter store='states' : {t_states:.3f} s = "
        f"{t_states / args.steps * 1e6:.3f} us/step"
    )
    print(
        f"driftkf without steady state        : {t_nosteady * 1e6:.3f} us/step "
        f"(timed on {n_ns:,} steps)"
    )
    print(
        f"filterpy predict/update loop        : {per_ref * 1e6:.2f} us/step "
        f"(timed on the first {args.ref_steps:,} steps)"
    )
    print(
        f"ratio filterpy/driftkf              : {per_ref / per_ours:.0f}x "
        f"(floor 100x); without steady state {per_ref / t_nosteady:.0f}x"
    )
    print(f"max relative difference of the drift estimate on the slice: {diff:.2e}")
    del res_states

    # smoothing: driftkf's checkpointed smoother over all steps vs filterpy's
    # batch_filter + rts_smoother on a slice (which stores every covariance)
    t0 = time.perf_counter()
    sm = batch_smoother(zs, akf, us=us, store="readout", readout=r)
    t_sm = (time.perf_counter() - t0) / args.steps
    n_s = min(args.ref_steps, 5000)
    kf = copy.deepcopy(akf)
    t0 = time.perf_counter()
    mu, cov, _, _ = kf.batch_filter(list(zs[:n_s]), us=list(us[:n_s].reshape(-1, 1, 1)))
    xs_ref, _, _, _ = kf.rts_smoother(mu, cov)
    t_sm_ref = (time.perf_counter() - t0) / n_s
    sm_slice = batch_smoother(zs[:n_s], akf, us=us[:n_s], store="readout", readout=r)
    d_sm = np.max(np.abs(sm_slice.readout_mean - xs_ref[:, :, 0] @ r)) / np.max(
        np.abs(xs_ref[:, :, 0] @ r)
    )
    print(
        f"driftkf batch_smoother store='readout': {t_sm * 1e6:.3f} us/step over "
        f"{args.steps:,} steps (checkpoints every {int(np.ceil(np.sqrt(args.steps)))} steps)"
    )
    print(
        f"filterpy batch_filter + rts_smoother  : {t_sm_ref * 1e6:.2f} us/step "
        f"(timed on {n_s:,} steps); ratio {t_sm_ref / t_sm:.0f}x; "
        f"max relative difference {d_sm:.2e}"
    )
    del sm
    singular_smoother(min(args.ref_steps, 5000))

    if args.skip_long:
        return
    coefs = roots_scaled_to(PAPER_AR16, 0.9999)
    akf, idx = augment(host_filter(), ar_state_space(coefs, 1e-4, DT), input_states=0, dt=DT)
    r = idx.readout(0)
    n = args.long_steps
    chunk = min(n, 1_000_000)
    zs0, us = data(n, seed=1)
    for label, frac in (("1% of z missing", 0.01), ("no z missing", 0.0)):
        zs = zs0.copy()
        zs[np.random.default_rng(2).random(n) < frac] = np.nan
        # the full recursion (steady state off), in chunks so P can be checked after each
        t0 = time.perf_counter()
        x, P = akf.x[:, 0], akf.P
        means, variances, min_eig, symmetric = [], [], np.inf, True
        for a in range(0, n, chunk):
            res = batch_filter(
                zs[a : a + chunk],
                F=akf.F,
                H=akf.H,
                Q=akf.Q,
                R=akf.R,
                B=akf.B,
                x0=x,
                P0=P,
                us=us[a : a + chunk],
                store="readout",
                readout=r,
                steady_state=False,
            )
            x, P = res.x_last, res.P_last
            means.append(res.readout_mean)
            variances.append(res.readout_var)
            min_eig = min(min_eig, np.linalg.eigvalsh(P).min())
            symmetric &= bool(np.array_equal(P, P.T))
        t_full = time.perf_counter() - t0
        mean, var = np.concatenate(means), np.concatenate(variances)
        t0 = time.perf_counter()
        fast = batch_filter(zs, akf, us=us, store="readout", readout=r)
        t_fast = time.perf_counter() - t0
        finite = bool(np.all(np.isfinite(mean)) and np.all(np.isfinite(var)))
        dm = np.max(np.abs(fast.readout_mean - mean)) / np.max(np.abs(mean))
        dv = np.max(np.abs(fast.readout_var - var) / var)
        print(f"\nrobustness: max |AR root| = 0.9999, {n:,} steps, {label}, {akf.dim_x} states")
        print(
            f"full recursion: {t_full:.1f} s ({t_full / n * 1e6:.2f} us/step); steady state on: "
            f"{t_fast:.1f} s ({fast.n_steady:,} steady steps)"
        )
        print(
            f"finite: {finite}; drift variance > 0 at every step: {bool(np.all(var > 0))}; "
            f"P symmetric and min eigenvalue after every {chunk:,} steps: {symmetric}, "
            f"{min_eig:.3e}"
        )
        print(
            f"steady state vs full recursion: drift mean max rel diff {dm:.2e}, "
            f"variance max rel diff {dv:.2e}"
        )


def singular_smoother(n_steps):
    """The RTS smoother where F P F' + Q is singular (an ARMA(12,1) companion with a 0.9999
    root and a known-mean state: the case of `correct --fit arima`), against a numpy RTS
    loop on the same filtered states whose gain inverts the correlation-scaled Pp through
    np.linalg.eigh, keeping the eigenvalues above 1e-12 of the largest. (np.linalg.pinv is not
    a usable reference here: with hermitian=True it keeps the rounding's negative eigenvalues
    of a PSD matrix.) On this model, after 300 steps, driftkf is 6e-7 and this reference 1e-4
    off the joint-Gaussian posterior of the trajectory (relative, states), which is what
    tests/test_kalman.py checks driftkf against."""
    from driftkf.models._arma_ss import arima_state_space

    rng = np.random.default_rng(0)
    roots = np.r_[0.9999, rng.uniform(-0.6, 0.6, 11)]
    ss = arima_state_space(
        -np.real(np.poly(roots))[1:], [0.3], 0, 1e-3, 1e-8, DT, nonstationary="diffuse"
    )
    z = np.cumsum(rng.normal(size=n_steps)) * 1e-5
    z[(np.arange(n_steps) // 500) % 3 != 0] = np.nan  # still a third of the time
    filt = batch_filter(z, F=ss.F, H=ss.H.reshape(1, -1), Q=ss.Q, R=[[1e-7]], x0=ss.x0, P0=ss.P0)
    rts_smoother(filt)  # load the numba cache
    t0 = time.perf_counter()
    sm = rts_smoother(filt)
    t_ours = (time.perf_counter() - t0) / n_steps
    t0 = time.perf_counter()
    xs = filt.x.copy()
    for k in range(n_steps - 2, -1, -1):
        Pp = ss.F @ filt.P[k] @ ss.F.T + ss.Q
        d = np.sqrt(np.maximum(np.diag(Pp), 0.0))
        s = np.where(d > 0, 1.0 / np.where(d > 0, d, 1.0), 0.0)
        w, V = np.linalg.eigh(s[:, None] * Pp * s[None, :])
        inv = np.where(w > 1e-12 * w.max(), 1.0 / np.where(w > 0, w, 1.0), 0.0)
        K = ((s[:, None] * (V * inv) @ V.T * s[None, :]) @ ss.F @ filt.P[k]).T
        xs[k] = filt.x[k] + K @ (xs[k + 1] - ss.F @ filt.x[k])
    t_ref = (time.perf_counter() - t0) / n_steps
    h = ss.H
    d = np.max(np.abs(sm.x @ h - xs @ h)) / np.max(np.abs(xs @ h))
    d_states = np.max(np.abs(sm.x - xs)) / np.max(np.abs(xs))
    d_sigma = np.max(np.abs(sm.x @ h - xs @ h) / np.sqrt(np.einsum("i,kij,j->k", h, sm.P, h)))
    print(
        f"rts_smoother, singular F P F' + Q ({ss.F.shape[0]} states, {sm.n_singular:,} of "
        f"{n_steps:,} steps singular): {t_ours * 1e6:.2f} us/step; numpy RTS "
        f"{t_ref * 1e6:.1f} us/step; ratio {t_ref / t_ours:.0f}x; max relative difference "
        f"of the drift {d:.2e} ({d_sigma:.1e} of its smoothed standard deviation), of the "
        f"states {d_states:.2e} (directions of Pp near the cut-off amplify rounding, in both)"
    )


if __name__ == "__main__":
    main()
