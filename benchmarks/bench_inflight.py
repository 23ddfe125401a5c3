"""Benchmark of in-flight identification on the one-hour, 400 Hz, two-IMU DataFlash log.

    python benchmarks/bench_inflight.py [--log benchmarks/_work/big_1h_400hz.bin]
                                        [--slice-seconds 60] [--model gm]

1. driftkf: ``fit_inflight`` on every IMU of the log (maximum likelihood of the attitude-mode
   filter against ATT, every axis, standard errors included): wall time (target: under 30 s),
   the number of likelihood evaluations it made and the time of one.
2. reference: the same likelihood evaluated the way one would without driftkf: a filterpy
   ``KalmanFilter`` with the 400 Hz attitude-mode model (host angle + bias + Gauss-Markov),
   ``predict`` every gyro step and ``update`` at each ATT sample, on a slice of the log; its
   time per gyro step is extrapolated to the whole log (one evaluation), and to the number of
   evaluations the fit made. Both likelihoods are printed on the slice (they agree to 1e-8).

The log is written by ``benchmarks/make_big_log.py`` (run here if missing).
"""

import argparse
import os
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.join(HERE, "..", "src")
DEFAULT_LOG = os.path.join(HERE, "_work", "big_1h_400hz.bin")


def filterpy_loglik(data, params, kind, n_steps):
    """The attitude-mode likelihood by filterpy at the gyro step, over the first n_steps."""
    from filterpy.kalman import KalmanFilter

    from driftkf.correction import _inflight as I

    F, Q, x0, P0 = I._matrices(kind, params, data.dt, data.r_q)
    kf = KalmanFilter(dim_x=F.shape[0], dim_z=1)
    kf.F, kf.Q = F, Q
    kf.H = np.eye(1, F.shape[0])
    kf.R = np.array([[params["r_ref"]]])
    kf.x, kf.P = x0.reshape(-1, 1).copy(), P0.copy()
    slots = np.cumsum(data.ks[data.idx]) - 1  # gyro step of each reference sample
    zs = np.full(int(slots[-1]) + 1, np.nan)
    zs[slots] = data.z
    zs = zs[:n_steps]
    ll = 0.0
    for z in zs:
        kf.predict()
        if z == z:
            kf.update(np.array([[z]]))
            ll += kf.log_likelihood
    m = int(np.count_nonzero(slots < n_steps))
    return ll, m, zs.size


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--log", default=DEFAULT_LOG)
    p.add_argument("--slice-seconds", type=float, default=60.0)
    p.add_argument("--model", default="gm", choices=("gm", "noise"))
    args = p.parse_args(argv)
    if not os.path.exists(args.log):
        print(f"{args.log} missing: writing it with make_big_log.py", flush=True)
        subprocess.run(
            [sys.executable, os.path.join(HERE, "make_big_log.py"), "--out", args.log], check=True
        )
    sys.path.insert(0, SRC)
    from driftkf import read_log
    from driftkf.correction import _inflight as I

    t0 = time.perf_counter()
    log = read_log(args.log)
    t_read = time.perf_counter() - t0
    imus = [imu.name for imu in log.imus if imu.name.startswith("IMU")]
    # warm the numba kernels (compiled once and cached) outside the timed region
    I.fit_inflight(log, imus[0], t_end=log.imus[0].gyro[0].times[0] + 120.0, axes=("x",))

    calls = [0]
    real = I.inflight_loglik

    def counted(*a, **k):
        calls[0] += 1
        return real(*a, **k)

    I.inflight_loglik = counted
    t0 = time.perf_counter()
    fits = {name: I.fit_inflight(log, name, model=args.model) for name in imus}
    t_fit = time.perf_counter() - t0
    I.inflight_loglik = real

    # one evaluation, one axis, the whole log
    sensor = log.imus[0]
    att = I._attitude_of(log)[fits[imus[0]].reference]
    data = I._prepare(sensor, att, "ATT", None, None, True)[0]["x"]
    px = fits[imus[0]].params["x"]
    params = {
        "N2": px["white_sigma2"] * data.dt,
        "s2": px.get("gm_sigma_rad_s", 1e-3) ** 2,
        "tau": px.get("gm_tau_s", 100.0),
        "K2": px.get("rrw_rad_s_sqrt_s", 1e-6) ** 2,
        "r_ref": px["ref_sigma_rad"] ** 2,
    }
    kind = fits[imus[0]].model
    reps = 5
    t0 = time.perf_counter()
    for _ in range(reps):
        ll_full = real(kind, params, data)[0]
    t_eval = (time.perf_counter() - t0) / reps
    n_steps_full = int(np.sum(data.ks[data.idx]))

    # filterpy on a slice, and driftkf's likelihood on the same slice
    n_slice = int(args.slice_seconds / data.dt)
    t0 = time.perf_counter()
    ll_fp, m_slice, n_done = filterpy_loglik(data, params, kind, n_slice)
    t_fp = time.perf_counter() - t0
    sub = I._AxisData(
        z=data.z[:m_slice],
        ks=data.ks,
        idx=data.idx[:m_slice],
        dt=data.dt,
        r_q=data.r_q,
        floor=data.floor,
        floor_how=data.floor_how,
        var_hp=data.var_hp,
        duration=data.duration,
    )
    ll_dk = real(kind, params, sub)[0]
    fp_full = t_fp / n_done * n_steps_full
    n_axes = sum(len(f.models) for f in fits.values())

    print(
        f"log: {args.log} ({os.path.getsize(args.log) / 1e6:.1f} MB), read in {t_read:.1f} s; "
        f"{len(imus)} IMUs, {n_steps_full} gyro steps and {data.z.size} ATT samples per axis"
    )
    print(
        f"driftkf fit_inflight ({args.model}), {n_axes} axes: wall {t_fit:.1f} s, "
        f"{calls[0]} likelihood evaluations; one evaluation (one axis, whole log, at the "
        f"reference rate) {t_eval * 1e3:.1f} ms"
    )
    for name, f in fits.items():
        for ax, prm in f.params.items():
            se = f.stderr[ax]
            tau = prm.get("gm_tau_s")
            print(
                f"  {name}.{ax}: tau {tau if tau is None else round(tau, 1)} s "
                f"(se {se.get('gm_tau_s')}), sigma {prm.get('gm_sigma_rad_s', 0):.3g} rad/s, "
                f"arw {prm['arw_rad_s_sqrt_hz']:.3g}, flags {f.flags[ax]}"
            )
    print(
        f"reference filterpy at 400 Hz: {t_fp:.1f} s for {n_done} steps "
        f"({args.slice_seconds:g} s slice) = {t_fp / n_done * 1e6:.1f} us/step; one "
        f"evaluation of the whole log extrapolated: {fp_full:.0f} s"
    )
    print(
        f"  same slice: filterpy loglik {ll_fp:.10g}, driftkf {ll_dk:.10g} "
        f"(relative difference {abs(ll_fp - ll_dk) / abs(ll_fp):.1e})"
    )
    print(f"ratio per evaluation (filterpy / driftkf): {fp_full / t_eval:.0f}x")
    print(
        f"ratio for the whole identification ({calls[0]} evaluations, filterpy / driftkf "
        f"wall): {fp_full * calls[0] / t_fit:.0f}x"
    )
    print(f"load average (1, 5, 15 min) at the end: {os.getloadavg()}")
    print(f"target: identification < 30 s -> {'met' if t_fit < 30 else 'NOT met'}")
    del ll_full


if __name__ == "__main__":
    main()
