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
from driftkf.kalman import batch_filter, batch_smoother

# The paper's AR(16), eq. (4) (METHOD.md); the constant is dropped (zero-mean drift).
PAPER_AR16 = np.array([0.2997, 0.14496, 0.13799, -0.10757, -0.042046, 0.020433, -0.023312,
                       0.016167, 0.10329, 0.077241, 0.062641, 0.027448, -0.081581, 0.15623,
                       0.069783, 0.13863])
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
    """AR coefficients whose characteristic roots are the given ones scaled to max |root| = largest."""
    roots = np.roots(np.concatenate([[1.0], -coefs]))
    roots *= largest / np.max(np.abs(roots))
    return -np.real(np.poly(roots))[1:]


def host_filter():
    kf = KalmanFilter(dim_x=1, dim_z=1, dim_u=1)
    kf.x = np.zeros((1, 1))
    kf.F = np.eye(1)
    kf.B = np.array([[DT]])          # angle += dt * gyro
    kf.Q = np.array([[1e-8]])
    kf.H = np.eye(1)
    kf.R = np.array([[1e-4]])        # direct angle measurement, 0.01 rad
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

    t_ref, ref_drift = filterpy_loop(akf, zs[:args.ref_steps], us[:args.ref_steps], r)
    per_ref = t_ref / args.ref_steps
    per_ours = t_ours / args.steps
    diff = np.max(np.abs(res.readout_mean[:args.ref_steps] - ref_drift)) / np.max(np.abs(ref_drift))
    print(f"filter: host 1 state + AR(16) drift = {akf.dim_x} states, scalar z, {args.steps:,} steps")
    print(f"driftkf batch_filter store='readout': {t_ours:.3f} s = {per_ours * 1e6:.3f} us/step "
          f"(steady state from step {args.steps - res.n_steady:,})")
    print(f"driftkf batch_filter store='states' : {t_states:.3f} s = "
          f"{t_states / args.steps * 1e6:.3f} us/step")
    print(f"driftkf without steady state        : {t_nosteady * 1e6:.3f} us/step "
          f"(timed on {n_ns:,} steps)")
    print(f"filterpy predict/update loop        : {per_ref * 1e6:.2f} us/step "
          f"(timed on the first {args.ref_steps:,} steps)")
    print(f"ratio filterpy/driftkf              : {per_ref / per_ours:.0f}x "
          f"(floor 100x); without steady state {per_ref / t_nosteady:.0f}x")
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
    d_sm = (np.max(np.abs(sm_slice.readout_mean - xs_ref[:, :, 0] @ r))
            / np.max(np.abs(xs_ref[:, :, 0] @ r)))
    print(f"driftkf batch_smoother store='readout': {t_sm * 1e6:.3f} us/step over "
          f"{args.steps:,} steps (checkpoints every {int(np.ceil(np.sqrt(args.steps)))} steps)")
    print(f"filterpy batch_filter + rts_smoother  : {t_sm_ref * 1e6:.2f} us/step "
          f"(timed on {n_s:,} steps); ratio {t_sm_ref / t_sm:.0f}x; "
          f"max relative difference {d_sm:.2e}")
    del sm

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
            res = batch_filter(zs[a:a + chunk], F=akf.F, H=akf.H, Q=akf.Q, R=akf.R, B=akf.B,
                               x0=x, P0=P, us=us[a:a + chunk], store="readout", readout=r,
                               steady_state=False)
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
        print(f"full recursion: {t_full:.1f} s ({t_full / n * 1e6:.2f} us/step); steady state on: "
              f"{t_fast:.1f} s ({fast.n_steady:,} steady steps)")
        print(f"finite: {finite}; drift variance > 0 at every step: {bool(np.all(var > 0))}; "
              f"P symmetric and min eigenvalue after every {chunk:,} steps: {symmetric}, "
              f"{min_eig:.3e}")
        print(f"steady state vs full recursion: drift mean max rel diff {dm:.2e}, "
              f"variance max rel diff {dv:.2e}")


if __name__ == "__main__":
    main()
