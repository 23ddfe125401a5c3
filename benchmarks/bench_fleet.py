"""Benchmark: many logs corrected serially, in 2 local processes and on a 2-worker Dask cluster.

The fleet: ``--copies`` symlinks (default 20) of each of the shared DataFlash
logs that have a still segment (``../shared/data/logs``: 5 logs, so 100 log
files by default), under ``benchmarks/_work/fleet_logs/`` (git-ignored). Each
backend corrects all of them into its own fresh folder (``--plots`` to also
draw the PNGs, off by default) through :func:`driftkf.fleet.run_fleet`:

- serial: ``workers=1``, in this process (the reference of the ratios);
- processes: ``workers=2`` (driftkf._procpool: spawned workers, one log each at a time);
- dask: a ``LocalCluster(n_workers=2, threads_per_worker=1, processes=True)``
  on the loopback; its start-up is timed separately and not in the ratio.

The three runs must produce the same ``corrected.csv`` bytes for every log
(checked). Printed: wall time, logs/s, the sum of the tasks' own times (it
grows with the workers when the cores are busy with other work), speed-up
against serial, and the peak resident memory of the serial process and of the
largest Dask worker. First, the time ``run_fleet`` takes to refuse scheduler
addresses that cannot work (it must not wait on them;
tests/test_fleet_robust.py checks only that no connection is tried).

Run:  PYTHONPATH=src /work/venv/bin/python benchmarks/bench_fleet.py [--copies 20] [--plots]
"""

import argparse
import os
import pathlib
import shutil
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
WORK = HERE / "_work"
DATA = pathlib.Path(os.environ.get("DRIFTKF_REAL_DATA", HERE.parent.parent / "shared" / "data"))
LOGS = (
    "bruno_2021-12-08_15-42-00.bin",
    "bruno_00061-2021-11-21_18-03-38.bin",
    "bruno_00000-2021-12-02_13-34-15.bin",
    "ardusub_small.BIN",
    "erle_pxf_copter_6-3-2014_1.BIN",
)


def make_fleet(copies):
    folder = WORK / "fleet_logs"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    paths = []
    for k in range(copies):
        for name in LOGS:
            src = DATA / "logs" / name
            dst = folder / f"v{k:03d}_{name}"
            os.symlink(src, dst)
            paths.append(dst)
    return paths


def peak_rss_mb():
    """Peak resident memory (MB) of the calling process (Linux ru_maxrss is in kB)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def timed(label, fn):
    t = time.perf_counter()
    report = fn()
    dt = time.perf_counter() - t
    c = report.counts()
    busy = sum(o["seconds"] for o in report.outcomes)
    # the sum of the tasks' own times: it grows with the number of workers when the
    # cores are not free (other work on the machine), which is what limits the speed-up
    print(
        f"{label:<30} {dt:7.2f} s  {len(report.outcomes) / dt:5.2f} logs/s  "
        f"sum of task times {busy:6.1f} s  (ok {c['ok']}, failed {c['failed']})",
        flush=True,
    )
    return dt, report


def same_csv(a, b):
    for oa, ob in zip(a.outcomes, b.outcomes, strict=True):
        if oa["status"] == "ok":
            pa = pathlib.Path(oa["outdir"], "corrected.csv")
            pb = pathlib.Path(ob["outdir"], "corrected.csv")
            if pa.read_bytes() != pb.read_bytes():
                return False
    return True


#: Scheduler addresses that cannot work (tests/test_fleet_robust.py checks that each is one
#: error line with no connection tried); the benchmark times their refusal.
BAD_SCHEDULERS = ("not a url", "tcp://127.0.0.1:99999", "nope://x:1")


def time_bad_schedulers(paths, out):
    """Seconds ``run_fleet`` takes to refuse each of :data:`BAD_SCHEDULERS` (the largest);
    a refusal must not wait on a scheduler that cannot be reached."""
    from driftkf import InputError
    from driftkf.fleet import import_distributed, run_fleet

    import_distributed()  # its import (a second or more) is not the refusal
    worst = 0.0
    for address in BAD_SCHEDULERS:
        t = time.perf_counter()
        try:
            run_fleet(paths[:2], out, scheduler=address, plots=False)
        except InputError:
            pass
        else:
            sys.exit(f"run_fleet accepted the scheduler address {address!r}")
        worst = max(worst, time.perf_counter() - t)
    return worst


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--copies", type=int, default=20)
    ap.add_argument("--plots", action="store_true")
    args = ap.parse_args()
    if not (DATA / "logs").is_dir():
        sys.exit(f"real data not found at {DATA} (set DRIFTKF_REAL_DATA)")
    from driftkf.fleet import run_fleet

    paths = make_fleet(args.copies)
    print(
        f"{len(paths)} log files ({args.copies} copies of {len(LOGS)} logs), "
        f"plots {'on' if args.plots else 'off'}, {os.cpu_count()} CPUs"
    )
    outs = {k: WORK / f"fleet_out_{k}" for k in ("serial", "processes", "dask")}
    for o in outs.values():
        shutil.rmtree(o, ignore_errors=True)
    # warm the numba cache and imports once, outside the timings
    run_fleet(paths[: len(LOGS)], WORK / "fleet_out_warm", workers=1, plots=args.plots, force=True)

    worst = time_bad_schedulers(paths, WORK / "fleet_out_refused")
    print(
        f"bad --scheduler address refused in {1e3 * worst:.1f} ms at most "
        f"({len(BAD_SCHEDULERS)} addresses, no connection tried)"
    )

    t_serial, r_serial = timed(
        "serial (workers=1)", lambda: run_fleet(paths, outs["serial"], workers=1, plots=args.plots)
    )
    rss_serial = peak_rss_mb()
    t_proc, r_proc = timed(
        "processes (--workers 2)",
        lambda: run_fleet(paths, outs["processes"], workers=2, plots=args.plots),
    )

    from dask.distributed import Client, LocalCluster

    t = time.perf_counter()
    cluster = LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        worker_dashboard_address="127.0.0.1:0",
    )
    t_start = time.perf_counter() - t
    try:
        t_dask, r_dask = timed(
            "dask LocalCluster (2 workers)",
            lambda: run_fleet(
                paths, outs["dask"], scheduler=cluster.scheduler_address, plots=args.plots
            ),
        )
        with Client(cluster.scheduler_address) as client:
            rss_dask = max(client.run(peak_rss_mb).values())
    finally:
        cluster.close()
    print(f"dask cluster start-up: {t_start:.2f} s (not in the ratios)")
    print(
        f"speed-up vs serial: processes x{t_serial / t_proc:.2f}, dask x{t_serial / t_dask:.2f}"
        f"; dask / processes time ratio {t_dask / t_proc:.2f}"
    )
    print(
        f"peak RSS: serial (this process) {rss_serial:.0f} MB, largest dask worker "
        f"{rss_dask:.0f} MB"
    )
    ok = same_csv(r_serial, r_proc) and same_csv(r_serial, r_dask)
    print(f"corrected.csv identical across backends: {ok}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
