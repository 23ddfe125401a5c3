"""End-to-end benchmark of ``driftkf correct`` on a one-hour, 400 Hz, two-IMU DataFlash log.

    python benchmarks/bench_correct.py [--log benchmarks/_work/big_1h_400hz.bin]
                                       [--slice-seconds 60]

1. driftkf: ``driftkf correct LOG -o OUT --force --quiet`` in a subprocess
   (read, fit on the still segments, filter + smooth every gyro channel,
   corrected .bin, corrected.csv, summary.json, plots); wall time, CPU time
   and peak memory (max RSS of the child).
2. reference: the plain pipeline one would write without driftkf, on a slice
   of the log: pymavlink ``recv_match`` over the messages, one filterpy
   ``KalmanFilter`` per gyro axis (same 2-state bias + Gauss-Markov model,
   predict/update per sample), csv.writer for the table. Its time per IMU
   sample is extrapolated to the whole log and the ratio printed.

The log is written by ``benchmarks/make_big_log.py`` (run here if missing).
Targets: issue 5, under 20 s and under 2 GB on this machine; issue 18, at least 200 times
the reference in the same run and at most 1 GB. The reference is pure Python and slows
more than driftkf when the machine is loaded: compare ratios measured at similar loads.
"""

import argparse
import csv
import io
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.join(HERE, "..", "src")
DEFAULT_LOG = os.path.join(HERE, "_work", "big_1h_400hz.bin")


def run_driftkf(log, outdir, extra=()):
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = [
        sys.executable,
        "-m",
        "driftkf",
        "correct",
        log,
        "-o",
        outdir,
        "--force",
        "--quiet",
        *extra,
    ]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        sys.exit(f"driftkf correct failed ({proc.returncode}): {proc.stderr.strip()}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, after.ru_maxrss / 1024.0, cmd


def run_reference(log, slice_seconds):
    """pymavlink + filterpy + csv on the first ``slice_seconds`` of IMU data."""
    from filterpy.kalman import KalmanFilter
    from pymavlink import mavutil

    dt = 1 / 400.0
    phi = np.exp(-dt / 100.0)

    def make_kf():
        kf = KalmanFilter(dim_x=2, dim_z=1)
        kf.F = np.diag([1.0, phi])
        kf.Q = np.diag([0.0, (1e-4) ** 2 * (1 - phi**2)])
        kf.H = np.array([[1.0, 1.0]])
        kf.R = np.array([[(1e-3) ** 2]])
        kf.P = np.diag([1e-6, 1e-8])
        return kf

    filters = {}
    buf = io.StringIO()
    writer = csv.writer(buf)
    t0 = time.perf_counter()
    conn = mavutil.mavlink_connection(log, zero_time_base=True)
    n_samples = 0
    t_first = None
    while True:
        m = conn.recv_match(type="IMU")
        if m is None:
            break
        t = m.TimeUS * 1e-6
        t_first = t if t_first is None else t_first
        if t - t_first > slice_seconds:
            break
        row = [m.I, t]
        for ax, f in (("x", m.GyrX), ("y", m.GyrY), ("z", m.GyrZ)):
            kf = filters.setdefault((m.I, ax), make_kf())
            kf.predict()
            kf.update(f)
            d = float(kf.x[0, 0] + kf.x[1, 0])
            row += [f, d, float(np.sqrt(kf.P.sum())), f - d]
        writer.writerow(row)
        n_samples += 1
    return time.perf_counter() - t0, n_samples


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--log", default=DEFAULT_LOG)
    p.add_argument("--slice-seconds", type=float, default=60.0)
    args = p.parse_args(argv)
    if not os.path.exists(args.log):
        print(f"{args.log} missing: writing it with make_big_log.py", flush=True)
        subprocess.run(
            [sys.executable, os.path.join(HERE, "make_big_log.py"), "--out", args.log], check=True
        )
    size = os.path.getsize(args.log) / 1e6
    sys.path.insert(0, SRC)
    from driftkf.logio import read_log

    total = sum(len(imu.gyro[0]) for imu in read_log(args.log).imus if imu.name.startswith("IMU"))
    with tempfile.TemporaryDirectory() as tmp:
        wall, cpu, rss, cmd = run_driftkf(args.log, os.path.join(tmp, "out"))
        outputs = sorted(os.listdir(os.path.join(tmp, "out")))
        c_wall, c_cpu, c_rss, _ = run_driftkf(
            args.log, os.path.join(tmp, "causal"), ["--causal", "--no-plots"]
        )
    t_ref, n_ref = run_reference(args.log, args.slice_seconds)
    per_sample = t_ref / max(n_ref, 1)
    ref_full = per_sample * total
    print(f"log: {args.log} ({size:.1f} MB, {total} IMU samples over all instances)")
    print(f"driftkf correct: wall {wall:.1f} s, CPU {cpu:.1f} s, peak memory {rss:.0f} MB")
    print(f"  outputs: {', '.join(outputs)}")
    print(f"  command: {' '.join(os.path.relpath(c) if os.path.exists(c) else c for c in cmd[1:])}")
    print(
        f"driftkf correct --causal --no-plots: wall {c_wall:.1f} s, CPU {c_cpu:.1f} s, "
        f"peak memory {c_rss:.0f} MB"
    )
    print(f"load average (1, 5, 15 min) at the end: {os.getloadavg()}")
    print(
        f"reference pymavlink + filterpy + csv: {t_ref:.1f} s for {n_ref} IMU samples "
        f"({args.slice_seconds:g} s slice) = {per_sample * 1e6:.1f} us/sample; "
        f"extrapolated to the whole log: {ref_full:.0f} s"
    )
    ratio = ref_full / wall
    print(f"ratio (reference / driftkf, wall): {ratio:.1f}x")

    def verdict(ok):
        return "met" if ok else "NOT met"

    print(
        f"targets: issue 5: < 20 s -> {verdict(wall < 20)}, < 2048 MB -> {verdict(rss < 2048)}; "
        f"issue 18: ratio >= 200x -> {verdict(ratio >= 200)}, <= 1024 MB -> "
        f"{verdict(rss <= 1024)}"
    )


if __name__ == "__main__":
    main()
