"""DataFlash writer speed: driftkf.write_dataflash against pymavlink's own per-message packing.

pymavlink has no DataFlash writer; the reference is what a script would do with it: pack each
message with struct (the format string from the FMT definition) in a Python loop. Both write
the same IMU records for two IMUs; the driftkf file is checked to parse with pymavlink.

    python benchmarks/bench_dataflash_writer.py [--seconds 600] [--fs 400]
"""

import argparse
import os
import struct
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))

from driftkf.logio import write_dataflash  # noqa: E402


def loop_writer(path, imus):
    fmt = struct.Struct("<2sBQBffffffIIfBBHH")
    with open(path, "wb") as fh:
        n = imus[0]["t"].size
        for i in range(n):
            for k, imu in enumerate(imus):
                g, a = imu["gyro"][i], imu["accel"][i]
                fh.write(
                    fmt.pack(
                        b"\xa3\x95",
                        163,
                        int(round(imu["t"][i] * 1e6)),
                        k,
                        g[0],
                        g[1],
                        g[2],
                        a[0],
                        a[1],
                        a[2],
                        0,
                        0,
                        25.0,
                        1,
                        1,
                        400,
                        400,
                    )
                )


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--seconds", type=float, default=600.0)
    p.add_argument("--fs", type=float, default=400.0)
    a = p.parse_args()
    n = int(a.seconds * a.fs)
    rng = np.random.default_rng(0)
    t = np.arange(n) / a.fs
    imus = [
        {
            "t": t,
            "gyro": rng.standard_normal((n, 3)) * 0.01,
            "accel": rng.standard_normal((n, 3)) + [0, 0, -9.8],
        }
        for _ in range(2)
    ]
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        size = write_dataflash(os.path.join(d, "a.bin"), imus)
        t_ours = time.perf_counter() - t0
        m = min(n, 50_000)  # the loop is slow: time it on a slice and scale
        sl = [{k: v[:m] for k, v in imu.items()} for imu in imus]
        t0 = time.perf_counter()
        loop_writer(os.path.join(d, "b.bin"), sl)
        t_loop = (time.perf_counter() - t0) * n / m
        from pymavlink import DFReader

        r = DFReader.DFReader_binary(os.path.join(d, "a.bin"))
        first = r.recv_match(type="IMU")
        assert first is not None and abs(first.GyrX - np.float32(imus[0]["gyro"][0, 0])) == 0
    print(
        f"{2 * n} IMU messages, {size / 1e6:.1f} MB: driftkf {t_ours:.2f} s "
        f"({size / 1e6 / t_ours:.0f} MB/s), struct loop {t_loop:.1f} s (timed on {2 * m} messages, "
        f"scaled); ratio {t_loop / t_ours:.0f}x"
    )


if __name__ == "__main__":
    main()
