"""The drift filter of ``driftkf correct`` on its events against the per-step recursion.

    PYTHONPATH=src python benchmarks/bench_events.py [--minutes 60] [--model gm|noise|ar3]
                                                     [--still-minutes 10]

One gyro axis of an hour at 400 Hz in attitude mode, as ``correct`` builds it
(``correction._drift_filter.attitude_filter_model``): the reference at 10 Hz with +-3 steps of
timestamp jitter, a 10 min still segment at each end (the gyro row on every sample there;
``--still-minutes 0``: none, so nearly every step is inside a gap between two references).
``kalman.filter_readout`` (the event path) against ``kalman._filter._per_step_readout`` (the
full per-step recursion it replaced), filter and smoother: CPU time (process time, best of
``--repeat``), and the largest difference of the drift (relative to its largest value: it
crosses zero) and of its variance (relative).
"""

import argparse
import functools
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))

from driftkf.correction._drift_filter import attitude_filter_model, drift_at_log_step  # noqa: E402
from driftkf.kalman import _filter  # noqa: E402
from test_kalman_events import MODELS  # noqa: E402  (the test's models: one definition)

FS = 400.0
DT = 1.0 / FS


def attitude_axis(ss, minutes, still_minutes=10.0, seed=0):
    rng = np.random.default_rng(seed)
    n = int(minutes * 60 * FS)
    drift, _ = drift_at_log_step(ss, DT)
    model, index = attitude_filter_model(drift, DT, r_att=1e-6, q_angle=DT**2 * 1e-6, r_still=1e-6)
    zs = np.full((n, 2), np.nan)
    slots = np.arange(20, n - 5, 40)
    slots = slots + rng.integers(-3, 4, size=slots.size)
    zs[slots, 0] = -2e-4 * slots * DT + rng.normal(0, 1e-3, slots.size)
    still = int(min(still_minutes * 60, minutes * 60 / 6) * FS)
    if still:
        zs[:still, 1] = 2e-4 + rng.normal(0, 1e-3, still)
        zs[n - still :, 1] = 2e-4 + rng.normal(0, 1e-3, still)
    return model, index.readout(0), zs


def cpu(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t0)
    return best, out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--minutes", type=float, default=60.0)
    p.add_argument("--model", default="gm", choices=sorted(MODELS))
    p.add_argument("--repeat", type=int, default=2)
    p.add_argument("--still-minutes", type=float, default=10.0)
    args = p.parse_args()
    model, h, zs = attitude_axis(MODELS[args.model](), args.minutes, args.still_minutes)
    events = int(np.isfinite(zs).any(axis=1).sum())
    print(
        f"{args.model}: {model.n_states} states, {zs.shape[0]} steps, {events} with a "
        f"measurement; load average {os.getloadavg()}"
    )
    small = slice(0, 4000)  # compile both paths first
    for smooth in (False, True):
        _filter.filter_readout(zs[small], model, h, smooth=smooth)
        _filter._per_step_readout(zs[small], model, h, smooth=smooth)
    for smooth in (False, True):
        ev = functools.partial(_filter.filter_readout, zs, model, h, smooth=smooth)
        steps = functools.partial(_filter._per_step_readout, zs, model, h, smooth=smooth)
        t_ev, (m1, v1, s1) = cpu(ev, args.repeat)
        t_st, (m2, v2, s2) = cpu(steps, args.repeat)
        what = "smoother" if smooth else "filter"
        line = f"  {what:8s}: events {t_ev:6.2f} s CPU, per step {t_st:6.2f} s CPU"
        line += f" ({t_st / t_ev:4.1f}x)"
        if s1 != s2:  # the per-step smoother did not fit in SMOOTHER_MEMORY_LIMIT
            print(f"{line}; the per-step path fell back to the filter: not compared")
            continue
        dm = np.max(np.abs(m1 - m2)) / np.max(np.abs(m2))  # the mean crosses zero
        dv = np.max(np.abs(v1 - v2) / v2)
        print(f"{line}; max |diff| / max |mean| {dm:.1e}, max rel. diff. variance {dv:.1e}")


if __name__ == "__main__":
    main()
