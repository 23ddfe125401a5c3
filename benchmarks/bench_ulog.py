"""ULog benchmark: driftkf.read_log against pyulog itself, in the same run, on the same file.

Builds a long ULog in benchmarks/_work/ (git-ignored) from a shared PX4 log: every data set
repeated ``--copies`` times with its timestamps shifted so that time keeps increasing,
written with pyulog's own writer. Then times:

- pyulog, every topic: ``ULog(path)`` (what a pyulog user runs first);
- pyulog, driftkf's topics: ``ULog(path, message_name_filter_list=TOPICS)``;
- driftkf: ``read_log(path)`` (pyulog with driftkf's topics + structured arrays + every
  channel, reference, parameter and armed interval).

The acceptance figure is driftkf / pyulog-with-the-same-topics (at most 1.2): that is the
cost driftkf adds on top of the parser it uses.

Run:  PYTHONPATH=src python benchmarks/bench_ulog.py [--copies 20] [--repeat 3] [--src LOG]
"""

import argparse
import pathlib
import time

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
DEFAULT_SRC = HERE.parent.parent / "shared" / "data" / "ulog" / "px4_sample.ulg"


def build(src, dst, copies):
    from pyulog import ULog

    u = ULog(str(src))
    span = u.last_timestamp - u.start_timestamp + 1
    for d in u.data_list:
        n = len(d.data["timestamp"])
        if n == 0:
            continue
        shift = np.repeat(np.arange(copies, dtype=np.uint64) * np.uint64(span), n)
        for f in list(d.data):
            col = np.tile(d.data[f], copies)
            if f == "timestamp":
                col = col + shift
            d.data[f] = col
    u.write_ulog(str(dst))


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--copies", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--src", type=pathlib.Path, default=DEFAULT_SRC)
    args = ap.parse_args()
    from pyulog import ULog

    import driftkf
    from driftkf.logio._ulog import TOPICS

    work = HERE / "_work"
    work.mkdir(exist_ok=True)
    path = work / f"bench_{args.src.stem}_x{args.copies}.ulg"
    if not path.exists():
        build(args.src, path, args.copies)
    size = path.stat().st_size / 1e6
    t_all = best_of(lambda: ULog(str(path)), args.repeat)
    t_top = best_of(lambda: ULog(str(path), message_name_filter_list=list(TOPICS)), args.repeat)
    t_dk = best_of(lambda: driftkf.read_log(path), args.repeat)
    n = sum(len(imu.gyro[0]) for imu in driftkf.read_log(path).imus)
    print(f"{path.name}: {size:.1f} MB, {n} gyro samples; best of {args.repeat}")
    print(f"  pyulog, every topic         {t_all:7.3f} s")
    print(f"  pyulog, driftkf's topics    {t_top:7.3f} s")
    print(f"  driftkf read_log            {t_dk:7.3f} s")
    print(f"  driftkf / pyulog same topics: {t_dk / t_top:.2f}  (acceptance: <= 1.20)")
    print(f"  driftkf / pyulog every topic: {t_dk / t_all:.2f}")


if __name__ == "__main__":
    main()
