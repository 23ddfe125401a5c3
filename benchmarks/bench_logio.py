"""Log reader benchmark: driftkf.read_log against a plain pymavlink recv_match loop.

Builds a DataFlash log of >= 100 MB in benchmarks/_work/ (git-ignored) by replicating the
messages of a shared log (its FMT/UNIT/MULT/FMTU once, every other message N times with TimeUS
shifted so time keeps increasing), then times, in the same run:

- driftkf: ``read_log(path)`` (decode + every channel, reference, parameter), in a fresh
  subprocess so its peak RSS is its own;
- pymavlink: ``mavutil.mavlink_connection(path, zero_time_base=True)`` then
  ``recv_match(type=[the types read_log uses])`` collecting the same fields, the loop a user
  would write to get the same data;
- pymavlink: the plain ``recv_match()`` loop over every message, on a prefix (it is slow).

The source log has GPS messages, so pymavlink's clock set-up finds one at once instead of
scanning the whole file (its slow path on logs without GPS).

It also times read_log on a tlog replicated to ~24 MB against pymavlink's recv_match loop, and
on pathological DataFlash input (a log followed by 0.9 MB of ``A3 95 80`` header starts: the
most resync work per byte) against the clean log, per MB: damaged input must not be slower
than clean input by more than a small factor (tests/test_logio_fuzz.py asserts no time).

Run:  PYTHONPATH=src python benchmarks/bench_logio.py [--size-mb 110] [--src LOG] [--tlog-mb 24]
"""

import argparse
import json
import os
import pathlib
import resource
import subprocess
import sys
import time

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
REPO = HERE.parent
LOGS = pathlib.Path(os.environ.get("DRIFTKF_REAL_DATA", REPO.parent / "shared" / "data")) / "logs"
DEFAULT_SRC = LOGS / "bruno_2021-12-08_15-42-00.bin"
USED_TYPES = [
    "IMU",
    "IMU2",
    "IMU3",
    "GYR",
    "ACC",
    "ISBH",
    "ISBD",
    "ATT",
    "AHR2",
    "XKF1",
    "NKF1",
    "EKF1",
    "PARM",
    "ARM",
    "EV",
]
FIELDS = {
    "IMU": ("TimeUS", "I", "GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ", "T"),
    "ATT": ("TimeUS", "Roll", "Pitch", "Yaw"),
    "AHR2": ("TimeUS", "Roll", "Pitch", "Yaw"),
    "XKF1": ("TimeUS", "C", "GX", "GY", "GZ"),
    "PARM": ("Name", "Value"),
    "EV": ("TimeUS", "Id"),
    "ARM": ("TimeUS", "ArmState"),
}


def build_log(src, dst, size_mb):
    sys.path.insert(0, str(REPO / "src"))
    from driftkf.logio._dataflash import decode_dataflash

    df = decode_dataflash(src)
    data = np.fromfile(src, np.uint8)
    head_types = {"FMT", "FMTU", "UNIT", "MULT"}
    head, body, tpos = [], [], []
    body_len = 0
    for off, name in sorted((int(o), n) for n in df.names for o in df.offsets(n)):
        f = df.formats[name]
        chunk = data[off : off + f.length]
        if name in head_types:
            head.append(chunk)
            continue
        if f.columns and f.columns[0] == "TimeUS":
            tpos.append(body_len + 3)
        body.append(chunk)
        body_len += f.length
    head = np.concatenate(head)
    body = np.concatenate(body)
    tpos = np.array(tpos)
    times = np.frombuffer(np.stack([body[tpos + k] for k in range(8)], axis=1).tobytes(), "<u8")
    span = int(times.max() - times.min()) + 1_000_000
    reps = int(np.ceil(size_mb * 1e6 / body.size))
    tmp = dst.with_suffix(".tmp")
    with open(tmp, "wb") as fh:
        fh.write(head.tobytes())
        for r in range(reps):
            shifted = (times + np.uint64(r * span)).astype("<u8").view(np.uint8).reshape(-1, 8)
            b = body.copy()
            for k in range(8):
                b[tpos + k] = shifted[:, k]
            fh.write(b.tobytes())
    os.replace(tmp, dst)
    return reps


def run_driftkf(path):
    """Child process: time read_log, print JSON with seconds and peak RSS."""
    sys.path.insert(0, str(REPO / "src"))
    import driftkf

    driftkf.read_log(DEFAULT_SRC if DEFAULT_SRC.exists() else path)  # JIT warm-up (cached)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    runs = []
    for _ in range(3):
        t, c = time.perf_counter(), time.process_time()
        log = driftkf.read_log(path)
        runs.append((time.perf_counter() - t, time.process_time() - c))
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        if len(runs) == 1:
            first_rss = rss
        del log
    log = driftkf.read_log(path)
    n = sum(log.message_counts().values())
    samples = sum(len(c) for c in log.channels.values())
    print(
        json.dumps(
            {
                "first_wall": runs[0][0],
                "first_cpu": runs[0][1],
                "best_wall": min(r[0] for r in runs),
                "best_cpu": min(r[1] for r in runs),
                "messages": n,
                "samples": samples,
                "rss_before_mb": rss0 / 1024,
                "peak_rss_mb": first_rss / 1024,
            }
        )
    )


def time_pymavlink_types(path):
    from pymavlink import mavutil

    t, c = time.perf_counter(), time.process_time()
    conn = mavutil.mavlink_connection(str(path), zero_time_base=True)
    cols = {name: {f: [] for f in FIELDS.get(name, ())} for name in USED_TYPES}
    n = 0
    while True:
        m = conn.recv_match(type=USED_TYPES)
        if m is None:
            break
        n += 1
        for f, out in cols[m.get_type()].items():
            out.append(getattr(m, f))
    return time.perf_counter() - t, time.process_time() - c, n


def time_pymavlink_all(path, limit_bytes):
    """The plain loop over every message, on the first ``limit_bytes`` of the file."""
    from pymavlink import mavutil

    prefix = path.with_name("prefix.bin")
    with open(path, "rb") as src, open(prefix, "wb") as dst:
        dst.write(src.read(limit_bytes))
    t, c = time.perf_counter(), time.process_time()
    conn = mavutil.mavlink_connection(str(prefix), zero_time_base=True)
    n = 0
    while conn.recv_match() is not None:
        n += 1
    return time.perf_counter() - t, time.process_time() - c, n, prefix.stat().st_size


TLOG_SRC = LOGS / "bruno_20211123-010337.tlog"
TLOG_TYPES = [
    "RAW_IMU",
    "SCALED_IMU",
    "SCALED_IMU2",
    "SCALED_IMU3",
    "HIGHRES_IMU",
    "ATTITUDE",
    "AHRS",
    "HEARTBEAT",
    "PARAM_VALUE",
]


def bench_tlog(size_mb):
    """read_log on a replicated tlog against pymavlink's recv_match loop on the same file."""
    work = HERE / "_work"
    big = work / f"replicated_{int(size_mb)}MB.tlog"
    if not big.exists():
        data = TLOG_SRC.read_bytes()
        reps = int(np.ceil(size_mb * 1e6 / len(data)))
        with open(big.with_suffix(".tmp"), "wb") as fh:
            for _ in range(reps):
                fh.write(data)  # receive times restart at each copy: flagged, not a problem
        os.replace(big.with_suffix(".tmp"), big)
    sys.path.insert(0, str(REPO / "src"))
    from pymavlink import mavutil

    import driftkf

    driftkf.read_log(TLOG_SRC)
    t, c = time.perf_counter(), time.process_time()
    log = driftkf.read_log(big)
    ours = (time.perf_counter() - t, time.process_time() - c)
    n_ours = sum(log.message_counts().values())
    t, c = time.perf_counter(), time.process_time()
    conn = mavutil.mavlink_connection(str(big))
    n = 0
    while conn.recv_match(type=TLOG_TYPES) is not None:
        n += 1
    theirs = (time.perf_counter() - t, time.process_time() - c)
    size = big.stat().st_size / 1e6
    print(
        f"tlog {big.name} ({size:.1f} MB, {n_ours} packets): driftkf.read_log "
        f"{ours[0]:.3f} s wall / {ours[1]:.3f} s CPU; pymavlink recv_match(type=[{len(TLOG_TYPES)} "
        f"types]) {theirs[0]:.2f} s wall / {theirs[1]:.2f} s CPU ({n} messages) -> "
        f"{theirs[0] / ours[0]:.1f}x wall, {theirs[1] / ours[1]:.1f}x CPU"
    )


def bench_pathological(src):
    """read_log MB/s on a log followed by 300,000 header starts vs on the log itself."""
    sys.path.insert(0, str(REPO / "src"))
    import driftkf

    work = HERE / "_work"
    bad = work / "headers_everywhere.bin"
    data = src.read_bytes()
    bad.write_bytes(data + bytes([0xA3, 0x95, 0x80]) * 300_000)
    rates = {}
    for label, path in (("clean", src), ("headers everywhere", bad)):
        driftkf.read_log(path)
        best = min(_timed(driftkf.read_log, path) for _ in range(5))
        rates[label] = path.stat().st_size / 1e6 / best
        print(
            f"read_log {label} ({path.stat().st_size / 1e6:.1f} MB): best of 5 {best:.3f} s "
            f"({rates[label]:.0f} MB/s)"
        )
    print(f"pathological / clean throughput: {rates['headers everywhere'] / rates['clean']:.2f}")


def _timed(fn, *args):
    t = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size-mb", type=float, default=110.0)
    ap.add_argument("--src", type=pathlib.Path, default=DEFAULT_SRC)
    ap.add_argument(
        "--prefix-mb",
        type=float,
        default=20.0,
        help="prefix on which the all-message pymavlink loop is timed",
    )
    ap.add_argument(
        "--tlog-mb",
        type=float,
        default=24.0,
        help="size of the replicated tlog (0: skip the tlog comparison)",
    )
    ap.add_argument("--child", type=pathlib.Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        run_driftkf(args.child)
        return
    work = HERE / "_work"
    work.mkdir(exist_ok=True)
    big = work / f"replicated_{int(args.size_mb)}MB.bin"
    if not big.exists():
        reps = build_log(args.src, big, args.size_mb)
        print(f"built {big} ({reps} replicas of {args.src.name})")
    size = big.stat().st_size
    print(f"log: {big.name}, {size / 1e6:.1f} MB")

    out = subprocess.run(
        [sys.executable, __file__, "--child", str(big)],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ},
    )
    d = json.loads(out.stdout.strip().splitlines()[-1])
    print(
        f"driftkf.read_log: first run {d['first_wall']:.3f} s wall / {d['first_cpu']:.3f} s CPU, "
        f"best of 3 {d['best_wall']:.3f} s wall / {d['best_cpu']:.3f} s CPU "
        f"({size / 1e6 / d['best_wall']:.0f} MB/s; {d['messages']} messages, "
        f"{d['samples']} channel samples)"
    )
    print(
        f"driftkf peak RSS {d['peak_rss_mb']:.0f} MB ({d['rss_before_mb']:.0f} MB after "
        f"imports and warm-up, so {d['peak_rss_mb'] - d['rss_before_mb']:.0f} MB for reading; "
        f"the memory-mapped file counts in it)"
    )

    tp, cp, n_used = time_pymavlink_types(big)
    print(
        f"pymavlink recv_match(type=read_log's {len(USED_TYPES)} types), whole file: "
        f"{tp:.2f} s wall / {cp:.2f} s CPU ({n_used} messages, {n_used / tp / 1e3:.0f} k msg/s)"
    )
    ta, ca, n_all, psize = time_pymavlink_all(big, int(args.prefix_mb * 1e6))
    scale = size / psize
    print(
        f"pymavlink recv_match() every message, {psize / 1e6:.0f} MB prefix: {ta:.2f} s wall / "
        f"{ca:.2f} s CPU ({n_all / ta / 1e3:.0f} k msg/s, {psize / 1e6 / ta:.1f} MB/s) -> "
        f"{ta * scale:.1f} s wall for the whole file at that rate"
    )
    print(
        f"ratio, same data (pymavlink type loop / driftkf first run): "
        f"{tp / d['first_wall']:.1f}x wall, {cp / d['first_cpu']:.1f}x CPU"
    )
    print(
        f"ratio, same data (pymavlink type loop / driftkf best of 3):  "
        f"{tp / d['best_wall']:.1f}x wall, {cp / d['best_cpu']:.1f}x CPU"
    )
    print(
        f"ratio, plain all-message loop (extrapolated) / driftkf best:  "
        f"{ta * scale / d['best_wall']:.1f}x wall, {ca * scale / d['best_cpu']:.1f}x CPU"
    )
    if args.tlog_mb > 0:
        bench_tlog(args.tlog_mb)
    bench_pathological(args.src)


if __name__ == "__main__":
    main()
