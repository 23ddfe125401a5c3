"""Write logs/demo.bin: a simulated two-IMU ArduPilot DataFlash log with known drift.

Fixed seed, so the file is the same on every run. Still on the ground for
120 s before take-off and 120 s after landing (fitting on still segments
works), a flight of turns and hovers in between; IMU instances 0 and 1 at
50 Hz, each with its own drift (Gauss-Markov + random walk) and noise; ATT at
10 Hz from the true attitude. The true drift of both IMUs at every IMU
sample is kept, at 10 Hz, in logs/demo_truth.npz (t, drift0, drift1 in rad/s).

    python logs/generate_demo_log.py [--force] [--out DIR]
"""

import argparse
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))

from driftkf import simulation as sim  # noqa: E402
from driftkf._output import atomic_path  # noqa: E402
from driftkf.logio import write_dataflash  # noqa: E402

SEED = 2024
FS = 50.0
STILL = 120.0


def scenario(imu):
    """Scenario dict (SI units) of one IMU; the two share the motion, not the drift."""
    return {
        "seed": SEED,
        "duration": 600.0,
        "sensor": {
            "fs": FS,
            "noise_density": sim.noise_density(0.3, "deg/sqrt(h)"),
            "accel_noise": 0.03,
        },
        "calibration": {"duration": STILL},
        "motion": {"kind": "flight", "start": 0.0, "turns": 6, "hover": 20.0, "yaw": 0.3},
        "drift": [
            {
                "kind": "gauss_markov",
                "sigma": sim.bias_instability(
                    [40.0, 30.0, 50.0] if imu == 0 else [50.0, 30.0, 40.0], "deg/h"
                ),
                "tau": 60.0 + 40.0 * imu,
            },
            {"kind": "random_walk", "K": sim.rate_random_walk(60.0, "deg/h/sqrt(h)")},
            {
                "kind": "constant",
                "value": sim.bias_instability(
                    [20.0, -15.0, 10.0] if imu == 0 else [-10.0, 25.0, -5.0], "deg/h"
                ),
            },
        ],
        "reference": {"kind": "heading", "sigma": np.radians(0.5)},
        "outage": [],
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=HERE)
    p.add_argument("--force", action="store_true")
    args = p.parse_args(argv)
    runs = []
    for imu in (0, 1):
        spec = scenario(imu)
        spec["seed"] = SEED + imu  # independent drift and noise per IMU
        runs.append(sim.simulate(spec))
    s0 = runs[0]
    # Log time starts at boot; the still segment after landing is part of the 600 s.
    t = s0.t + 5.0
    imus = [
        {"t": t, "gyro": r.gyro, "accel": r.accel, "temperature": 35.0 + 2.0 * k}
        for k, r in enumerate(runs)
    ]
    step = int(FS / 10)
    eul = np.degrees(s0.attitude_true[::step].as_euler("ZYX"))
    att = {"t": t[::step], "roll": eul[:, 2], "pitch": eul[:, 1], "yaw": eul[:, 0]}
    out_bin = os.path.join(args.out, "demo.bin")
    out_npz = os.path.join(args.out, "demo_truth.npz")
    size = write_dataflash(
        out_bin,
        imus,
        attitude=att,
        force=args.force,
        params={"INS_GYROFFS_X": 0.0, "INS_GYROFFS_Y": 0.0, "INS_GYROFFS_Z": 0.0},
    )
    segments = [(a + 5.0, b + 5.0, lab) for a, b, lab in s0.segments]
    still = [(a, b) for a, b, lab in segments if lab in ("still", "calibration")]
    with atomic_path(out_npz, force=args.force) as tmp, open(tmp, "wb") as fh:
        # The drift is slow: keep it at 10 Hz (every 5th IMU sample) to stay small.
        np.savez_compressed(
            fh,
            t=t[::5],
            drift0=runs[0].drift_true[::5].astype(np.float32),
            drift1=runs[1].drift_true[::5].astype(np.float32),
            fs=FS / 5,
            units="rad/s",
            still_segments=np.array(still),
            seed=SEED,
        )
    print(f"wrote {out_bin} ({size / 1e6:.2f} MB) and {out_npz}; still segments {still}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
