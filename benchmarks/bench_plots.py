"""The plots of ``driftkf correct``: drawn in forked workers against drawn in turn, alternated.

    python benchmarks/bench_plots.py [--log logs/demo.bin] [--repeats 5]

Runs ``correct_log`` once on LOG, imports matplotlib, then writes the three PNGs of
:func:`driftkf.correction._plots.write_plots` ``--repeats`` times each way, alternated
(workers, in turn, workers, ...), into fresh temporary folders, and prints the wall time of
each way (median and range) with the ratio, the load average, and whether the PNG bytes of
the two ways are equal.
"""

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from driftkf._figures import import_matplotlib
from driftkf.correction import _plots, correct_log

ROOT = Path(__file__).resolve().parent.parent


def _write(result, folder, in_turn):
    saved = _plots._plot_workers
    if in_turn:
        _plots._plot_workers = lambda n: 0
    try:
        t = time.perf_counter()
        written = _plots.write_plots(result, folder)
        return time.perf_counter() - t, written
    finally:
        _plots._plot_workers = saved


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", default=str(ROOT / "logs" / "demo.bin"))
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    result = correct_log(args.log, progress=False)
    import_matplotlib()
    workers = _plots._plot_workers(len(_plots._plot_makers(result)))
    print(f"{args.log}: {len(result.channels)} channels; plot workers: {workers}")
    times = {"workers": [], "in turn": []}
    same = True
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for way in times:
                folder = Path(tmp) / f"{way}-{r}"
                folder.mkdir()
                seconds, written = _write(result, folder, way == "in turn")
                times[way].append(seconds)
            for name in written.values():
                a = (Path(tmp) / f"workers-{r}" / name).read_bytes()
                same &= a == (Path(tmp) / f"in turn-{r}" / name).read_bytes()
    for way, ts in times.items():
        print(f"{way:>8}: median {statistics.median(ts):.2f} s (range {min(ts):.2f}-{max(ts):.2f})")
    ratio = statistics.median(times["in turn"]) / statistics.median(times["workers"])
    print(f"ratio in turn / workers: {ratio:.2f}x; PNG bytes equal: {same}")
    print(f"load average (1 min): {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
