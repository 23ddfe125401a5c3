"""Text DataFlash log benchmark: driftkf.read_log against pymavlink's DFReader_text loop.

Builds a text log in benchmarks/_work/ (git-ignored): a shared binary log dumped as text with
pymavlink (every message ``NAME, v1, v2, ...``, repr precision), its FMT/UNIT/MULT/FMTU/PARM
lines once and every other line ``--copies`` times with TimeUS shifted so time keeps
increasing. Then times, in the same run and on the same file:

- driftkf: ``read_log(path)`` (parse + every channel, reference, parameter);
- pymavlink: ``DFReader_text(path, zero_time_base=True)`` and its ``recv_msg()`` loop over
  every message (what ``mavutil.mavlink_connection`` does for a .log), reading the IMU gyro
  fields of each IMU message.

CPU time (user + sys of every thread: pyarrow's CSV reader is multi-threaded) is the fair
comparison on a loaded machine; wall time is printed beside it, with the load average.

Run:  PYTHONPATH=src python benchmarks/bench_logio_text.py [--copies 40] [--src LOG]
"""

import argparse
import os
import pathlib
import time

HERE = pathlib.Path(__file__).resolve().parent
DEFAULT_SRC = (
    pathlib.Path(os.environ.get("DRIFTKF_REAL_DATA", HERE.parent.parent / "shared" / "data"))
    / "logs"
    / "bruno_2021-12-08_15-42-00.bin"
)
ONCE = {"FMT", "UNIT", "MULT", "FMTU", "PARM"}


def build(src, dst, copies):
    from pymavlink import DFReader

    r = DFReader.DFReader_binary(str(src), zero_time_base=True)
    head, body = [], []
    while True:
        m = r.recv_msg()
        if m is None:
            break
        cols = m.fmt.columns
        vals = [getattr(m, c) for c in cols]
        (head if m.get_type() in ONCE else body).append((m.get_type(), cols, vals))
    span = max(v[0] for _, c, v in body if c and c[0] == "TimeUS") + 1
    with open(dst, "w") as fh:
        for name, _, vals in head:
            fh.write(", ".join([name] + [str(v) for v in vals]) + "\n")
        for k in range(copies):
            for name, cols, vals in body:
                if cols and cols[0] == "TimeUS":
                    vals = [vals[0] + k * span] + vals[1:]
                fh.write(", ".join([name] + [str(v) for v in vals]) + "\n")
    return dst


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--copies", type=int, default=40)
    ap.add_argument("--src", default=str(DEFAULT_SRC))
    args = ap.parse_args()
    work = HERE / "_work"
    work.mkdir(exist_ok=True)
    path = work / f"text_x{args.copies}.log"
    if not path.exists():
        build(args.src, path, args.copies)
    size = path.stat().st_size / 1e6

    import driftkf

    driftkf.read_log(path)  # warm-up (imports, numba cache)
    best, best_cpu = float("inf"), float("inf")
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        log = driftkf.read_log(path)
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    n_ours = sum(log.message_counts().values())

    from pymavlink import DFReader

    t0, c0 = time.perf_counter(), time.process_time()
    r = DFReader.DFReader_text(str(path), zero_time_base=True)
    n_pm, gyro = 0, 0.0
    while True:
        m = r.recv_msg()
        if m is None:
            break
        n_pm += 1
        if m.get_type() == "IMU":
            gyro += m.GyrX + m.GyrY + m.GyrZ
    t_pm, cpu_pm = time.perf_counter() - t0, time.process_time() - c0
    print(f"text log {size:.1f} MB: driftkf {n_ours} messages, pymavlink {n_pm}")
    print(f"load average (1 min) {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"driftkf read_log (best of 3): {best:.2f} s wall, {best_cpu:.2f} s CPU")
    print(f"pymavlink DFReader_text recv_msg loop: {t_pm:.2f} s wall, {cpu_pm:.2f} s CPU")
    print(f"ratio pymavlink / driftkf: {t_pm / best:.1f}x wall, {cpu_pm / best_cpu:.1f}x CPU")


if __name__ == "__main__":
    main()
