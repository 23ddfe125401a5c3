"""Thermal curves of a one-hour, 400 Hz, two-IMU log with a warm-up: driftkf against a
tempcal_IMU.py-style pymavlink loop.

    python benchmarks/make_big_log.py --temperature warmup \
        --out benchmarks/_work/big_1h_400hz_warmup.bin
    python benchmarks/bench_thermal.py [LOG] [--slice N]

driftkf: ``fit_thermal_log(LOG, method="tempcal", segments="all")`` (read the log,
2 s moving average, order-3 fit per axis and IMU), and the default held-out
selection on the still segments. Reference: the loop of ArduPilot's
Tools/scripts/tempcal_IMU.py re-implemented (pymavlink ``recv_match`` per
message, ``np.append`` of ten arrays per IMU message, then the same filter and
``numpy.polyfit``). The loop is quadratic in the number of messages (each
``np.append`` copies its array), so it is timed on the first ``--slice``
IMU messages and extrapolated *linearly* to the whole log: that underestimates
the reference, and the printed ratio is a lower bound. The coefficients of
both on the slice are compared too.
"""

import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))

from driftkf.logio import read_log  # noqa: E402
from driftkf.models import ThermalDrift  # noqa: E402
from driftkf.thermal_log import fit_thermal_log, imu_arrays  # noqa: E402

DEFAULT = os.path.join(HERE, "_work", "big_1h_400hz_warmup.bin")


def _running_mean(v, w):
    """tempcal_IMU.py's moving_average: the 'valid' part of a w-sample running mean."""
    s = np.cumsum(v)
    s[w:] = s[w:] - s[:-w]
    return s[w - 1 :] / w


def tempcal_loop(path, max_messages):
    """tempcal_IMU.py's data collection (IMU messages only), stopped after ``max_messages``."""
    from pymavlink import mavutil

    o0 = time.perf_counter()
    mlog = mavutil.mavlink_connection(path)  # pymavlink indexes the whole file here
    open_s = time.perf_counter() - o0
    l0 = time.perf_counter()
    axes = ("T", "X", "Y", "Z", "time")
    acc, gyr = {}, {}
    count = 0
    while count < max_messages:
        msg = mlog.recv_match(type=["PARM", "IMU"])
        if msg is None:
            break
        if msg.get_type() != "IMU":
            continue
        imu = msg.I
        for store in (acc, gyr):
            if imu not in store:
                store[imu] = {a: np.zeros(0, dtype=float) for a in axes}
        tt = msg.TimeUS * 1.0e-6
        for store, v in (
            (acc, (msg.AccX, msg.AccY, msg.AccZ)),
            (gyr, (msg.GyrX, msg.GyrY, msg.GyrZ)),
        ):
            d = store[imu]
            d["T"] = np.append(d["T"], msg.T)
            d["X"] = np.append(d["X"], v[0])
            d["Y"] = np.append(d["Y"], v[1])
            d["Z"] = np.append(d["Z"], v[2])
            d["time"] = np.append(d["time"], tt)
        count += 1
    loop_s = time.perf_counter() - l0
    out = {}
    for imu, d in gyr.items():
        w = int(len(d["time"]) / (d["time"][-1] - d["time"][0])) * 2
        s = {k: _running_mean(v, w) for k, v in d.items()}
        out[imu] = np.array([np.polyfit(s["T"] - 35.0, s[a], 3) for a in "XYZ"])
    return out, count, open_s, loop_s


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("log", nargs="?", default=DEFAULT)
    p.add_argument("--slice", type=int, default=10000, help="IMU messages the reference loop reads")
    args = p.parse_args(argv)
    if not os.path.exists(args.log):
        print(
            f"{args.log} not found: run python benchmarks/make_big_log.py --temperature warmup "
            f"--out {args.log}"
        )
        return 1
    t0 = time.perf_counter()
    log = read_log(args.log)
    t1 = time.perf_counter()
    models, _ = fit_thermal_log(log, method="tempcal", segments="all")
    t2 = time.perf_counter()
    sel, prov = fit_thermal_log(log, segments="still")
    t3 = time.perf_counter()
    n_msgs = sum(imu_arrays(log, k)[0].size for k in models)
    driftkf_s = t2 - t0
    print(f"{os.path.basename(args.log)}: {n_msgs} IMU messages, {len(models)} IMUs")
    print(
        f"driftkf tempcal fit: read {t1 - t0:.2f} s + fit {t2 - t1:.2f} s = {driftkf_s:.2f} s; "
        f"held-out selection on {len(prov['segments'])} still segments {t3 - t2:.2f} s "
        f"(orders {[m.order_.tolist() for m in sel.values()]})"
    )

    ref, count, open_s, loop_s = tempcal_loop(args.log, args.slice)
    per_msg = loop_s / count
    extrapolated = open_s + per_msg * n_msgs
    print(
        f"tempcal_IMU.py-style loop: open (pymavlink indexes the file) {open_s:.2f} s, then "
        f"{count} messages in {loop_s:.2f} s ({per_msg * 1e6:.1f} us/message); linear "
        f"extrapolation to {n_msgs} messages: {open_s:.1f} + {per_msg * n_msgs:.0f} = "
        f"{extrapolated:.0f} s (a lower bound: np.append makes the loop quadratic)"
    )
    print(f"ratio (extrapolated reference / driftkf): {extrapolated / driftkf_s:.0f}x")

    # the same fit on the same slice: coefficients agree
    per_imu = {}
    for k in ref:
        t, g, T = imu_arrays(log, k)
        per_imu[k] = (t, g, T)
    diffs = []
    order = np.argsort(np.concatenate([per_imu[k][0] for k in ref]), kind="stable")
    owner = np.concatenate([np.full(per_imu[k][0].size, k) for k in ref])[order][:count]
    for k in ref:
        n_k = int(np.sum(owner == k))
        t, g, T = (a[:n_k] for a in per_imu[k])
        m = ThermalDrift(method="tempcal").fit(t, g, T)
        diffs.append(np.abs(m.coef_ - ref[k][:, ::-1]).max())
    print(
        f"coefficients on the slice, driftkf vs loop: max |difference| {max(diffs):.2e} "
        f"rad/s/degC^k"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
