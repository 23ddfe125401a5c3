"""Write the issue-5 benchmark log: one hour, 400 Hz, two IMUs (about 155 MB) to benchmarks/_work/.

    python benchmarks/make_big_log.py [--force] [--out benchmarks/_work/big_1h_400hz.bin]
                                      [--temperature constant|warmup]

Seeded (same file every time), simulated with driftkf.simulation: 10 min
still, then turns and hovers, then still; each IMU with its own drift. The
true drift is written beside it at 10 Hz (``*_truth.npz``). The directory
is git-ignored: never commit the log. Prints the time taken by simulation and
by the writer.

``--temperature warmup`` (for benchmarks/bench_thermal.py; write it to another
``--out``) logs a warm-up temperature (driftkf.simulation.temperature_profile,
10 -> 45 degC, tau 900 s) and adds the known thermal curve of
driftkf.simulation_thermal to each gyro; the default (a constant 40 degC, no
thermal drift) is the log the other benchmarks use, unchanged.
"""

import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))

from driftkf import simulation as sim  # noqa: E402
from driftkf.logio import write_dataflash  # noqa: E402
from driftkf.simulation_thermal import true_curve  # noqa: E402

FS = 400.0
SEED = 5


def spec(imu):
    return {
        "seed": SEED + imu,
        "duration": 3000.0,
        "sensor": {
            "fs": FS,
            "noise_density": sim.noise_density(0.01, "deg/s/sqrt(Hz)"),
            "accel_noise": 0.05,
        },
        "calibration": {"duration": 600.0},
        "motion": {"kind": "flight", "start": 0.0, "turns": 70, "hover": 20.0},
        "drift": [
            {
                "kind": "gauss_markov",
                "sigma": sim.bias_instability(40.0 + 10 * imu, "deg/h"),
                "tau": 100.0,
            },
            {"kind": "random_walk", "K": sim.rate_random_walk(50.0, "deg/h/sqrt(h)")},
        ],
        "reference": {"kind": "heading", "sigma": 0.01},
        "outage": [],
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=os.path.join(HERE, "_work", "big_1h_400hz.bin"))
    p.add_argument("--force", action="store_true")
    p.add_argument("--temperature", choices=("constant", "warmup"), default="constant")
    args = p.parse_args(argv)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    t0 = time.perf_counter()
    imus, drifts, att = [], [], None
    for k in (0, 1):
        r = sim.simulate(spec(k))
        t = r.t + 2.0
        # float32 is what the log stores; keeping only that bounds the memory.
        gyro, temperature = r.gyro, 40.0
        if args.temperature == "warmup":
            temperature = sim.temperature_profile(r.t, start=10.0 + k, end=45.0 - k, tau=900.0)
            gyro = gyro + true_curve(k, temperature)
        imus.append(
            {
                "t": t,
                "gyro": gyro.astype(np.float32),
                "accel": r.accel.astype(np.float32),
                "temperature": temperature,
            }
        )
        drifts.append(r.drift_true[::40].copy())
        if att is None:
            eul = np.degrees(r.attitude_true[::40].as_euler("ZYX"))
            att = {"t": t[::40], "roll": eul[:, 2], "pitch": eul[:, 1], "yaw": eul[:, 0]}
        del r
    t1 = time.perf_counter()
    size = write_dataflash(args.out, imus, attitude=att, force=args.force)
    t2 = time.perf_counter()
    truth = os.path.splitext(args.out)[0] + "_truth.npz"
    np.savez_compressed(truth, t=att["t"], drift0=drifts[0], drift1=drifts[1], units="rad/s")
    print(
        f"{args.out}: {size / 1e6:.1f} MB, {t.size} samples x 2 IMUs; "
        f"simulation {t1 - t0:.1f} s, writer {t2 - t1:.1f} s ({size / 1e6 / (t2 - t1):.0f} MB/s)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
