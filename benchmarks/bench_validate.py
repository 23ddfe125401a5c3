"""Benchmark of ``driftkf validate`` on the one-hour, 400 Hz, two-IMU DataFlash log.

    python benchmarks/bench_validate.py [--log benchmarks/_work/big_1h_400hz.bin]
                                        [--origins 100] [--horizons 10,30,60]

1. driftkf: ``driftkf validate LOG --horizons 10,30,60 --origins 100 --json`` in a subprocess
   (read, fit every method on the data before the first origin, one causal pass per axis and
   method with the state kept at each origin, dead reckoning from every origin, inter-IMU and
   still metrics, bootstrap intervals); wall time, CPU time and peak memory of the child.
2. reference: what one writes without the one-pass design: for each origin, run
   ``driftkf.kalman.batch_filter`` (the project's fast filter) over the log up to the origin
   and take its last state (``driftkf.correction._rerun_reference``: the oracle that
   tests/test_validation.py checks the one-pass states against). Timed on one axis of the
   ``gm`` model for a few origins, extrapolated to every origin, axis and filter method of
   the run; the ratio is printed.

Target (issue 11): under 60 s.
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.join(HERE, "..", "src")
DEFAULT_LOG = os.path.join(HERE, "_work", "big_1h_400hz.bin")
sys.path.insert(0, SRC)


def run_driftkf(log, origins, horizons):
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cmd = [
        sys.executable,
        "-m",
        "driftkf",
        "validate",
        log,
        "--horizons",
        horizons,
        "--origins",
        str(origins),
        "--json",
    ]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        sys.exit(f"driftkf validate failed ({proc.returncode}): {proc.stderr.strip()}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, after.ru_maxrss / 1024.0, json.loads(proc.stdout), cmd


def run_reference(log, origins_s, n_timed=3):
    """Seconds per origin of re-running batch_filter from the log's start to the origin."""
    from driftkf.correction._drift_filter import attitude_axis_filter
    from driftkf.correction._log_input import load_log_input
    from driftkf.correction._rerun_reference import origin_slots, states_rerun_to_each_origin
    from driftkf.correction._validation import _Protocol

    li = load_log_input(log)
    proto = _Protocol(li, "ATT", [10.0], 10, None, None)
    imu = proto.imus[0]
    t_ref, z, r_att = proto.measurements(imu)
    models, _ = proto.fit_models(imu, "gm")
    ch = imu.channels[0]
    m, index, _, zs = attitude_axis_filter(
        imu.grid, imu.times, t_ref, z[:, 0], float(r_att[0]), ch, models["x"], proto.segments
    )
    picks = np.asarray(origins_s)[np.linspace(0, len(origins_s) - 1, n_timed).astype(int)]
    slots = origin_slots(imu.grid, imu.times, picks)
    # steady_state=True: the reference at its fastest (the gain frozen once it has converged)
    states_rerun_to_each_origin(m, index, zs[:1000], [999], steady_state=True)  # compile
    t0 = time.perf_counter()
    states_rerun_to_each_origin(m, index, zs, slots, steady_state=True)
    return (time.perf_counter() - t0) / n_timed


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--log", default=DEFAULT_LOG)
    p.add_argument("--origins", type=int, default=100)
    p.add_argument("--horizons", default="10,30,60")
    args = p.parse_args(argv)
    if not os.path.exists(args.log):
        subprocess.run(
            [sys.executable, os.path.join(HERE, "make_big_log.py"), "--out", args.log], check=True
        )
    wall, cpu, rss, doc, cmd = run_driftkf(args.log, args.origins, args.horizons)
    entry = doc["logs"][0]
    methods = sorted({r["method"] for r in entry["results"] if r["value"] is not None})
    filter_methods = [m for m in methods if m in ("rw", "gm", "noise", "arima", "wavelet-ar")]
    n_imus = len({r.get("imu") for r in entry["results"] if r["metric"] == "attitude_deg"})
    print(f"driftkf: {' '.join(os.path.basename(c) for c in cmd[2:])}")
    print(f"  {len(entry['origins_s'])} origins, methods scored: {', '.join(methods)}")
    print(f"  wall {wall:.1f} s, CPU {cpu:.1f} s, peak RSS {rss:.0f} MB (target: 60 s)")
    per_origin = run_reference(args.log, entry["origins_s"])
    passes = len(entry["origins_s"]) * 3 * n_imus * len(filter_methods)
    ref = per_origin * passes
    print(
        f"reference: batch_filter re-run from the start for each origin: {per_origin:.2f} s "
        f"per origin and axis (gm), x {passes} (origins x axes x filter methods) = "
        f"{ref:.0f} s for the filters alone; driftkf's whole run is {ref / wall:.0f}x faster"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
