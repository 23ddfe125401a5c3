"""Write ``logs/demo_drift.npz``: a seeded synthetic drift series for the README's first command.

A 1 Hz drift of 6 hours built from known parts: a slow random walk (rate
random walk), an AR(2) coloured component and white noise, in rad/s. Run
``python logs/generate_demo_series.py`` to regenerate the same values.
"""

import io
import pathlib

import numpy as np

SEED = 20080101
FS_HZ = 1.0
N = 6 * 3600


def demo_drift(n=N, seed=SEED):
    rng = np.random.default_rng(seed)
    walk = np.cumsum(rng.normal(0.0, 2e-6, n))
    e = rng.normal(0.0, 2e-5, n)
    ar2 = np.zeros(n)
    for t in range(2, n):  # small n: a plain loop keeps the recursion obvious
        ar2[t] = 1.2 * ar2[t - 1] - 0.4 * ar2[t - 2] + e[t]
    white = rng.normal(0.0, 5e-5, n)
    return 1e-3 + walk + ar2 + white


def main():
    out = pathlib.Path(__file__).with_name("demo_drift.npz")
    buf = io.BytesIO()
    np.savez(buf, gyro=demo_drift(), fs=np.float64(FS_HZ), gyro_units=np.str_("rad/s"))
    out.write_bytes(buf.getvalue())
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
