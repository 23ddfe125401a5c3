"""First-run benchmark: ``driftkf correct logs/demo.bin`` with an empty numba cache, then again.

    python benchmarks/bench_cold_start.py [--log logs/demo.bin] [--top 15] [--warm-runs 1]

1. cold: ``driftkf correct LOG -o OUT --force`` in a subprocess whose ``NUMBA_CACHE_DIR`` is a
   new empty directory (what the first run after an install sees: numba compiles every kernel
   on the path and writes its cache), as a user runs it (the event kernels compiled in a
   background process meanwhile, :mod:`driftkf._background_compile`);
2. cold again, with a new empty cache and ``DRIFTKF_BACKGROUND_COMPILE=0`` (every kernel
   compiled in turn in the command's process: where the compile time goes);
3. warm: the first command again with its cache directory (kernels loaded from it).

Each run's wall time and CPU time (user + system of the child and of its children,
``getrusage``) is printed, with the ratio of the cold wall time to the issue's 21.6 s (issue
18: the first run must take at most half of it, measured on a quiet two-core machine; compare
CPU times on a loaded one) and the load average. The child registers a listener on numba's
``numba:compile`` events (:mod:`numba.core.event`) and reports where the second cold run's
compile time went: the kernels called from Python (inclusive of the callees compiled for them)
and the largest exclusive costs, numba's own overloads (``np.zeros``, string formatting, ...)
included. It also checks that the first-run notice is printed on the cold runs only.
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
SRC = os.path.join(REPO, "src")
DEFAULT_LOG = os.path.join(REPO, "logs", "demo.bin")
#: The first ``correct`` of the demo log after an install when issue 18 was filed (s, wall).
ISSUE_COLD_S = 21.6
NOTICE = "driftkf: compiling numerical kernels"

# Run in the child: time every numba compilation, then run the command line.
_CHILD = r"""
import json, sys, time
from numba.core import event

stack, events = [], []


def _name(dispatcher):
    f = getattr(dispatcher, "py_func", None)
    return f"{f.__module__}.{f.__qualname__}" if f is not None else str(dispatcher)


class _Timer(event.Listener):
    def on_start(self, ev):
        stack.append([_name(ev.data["dispatcher"]), time.process_time(), 0.0])

    def on_end(self, ev):
        name, t0, children = stack.pop()
        total = time.process_time() - t0
        if stack:
            stack[-1][2] += total
        events.append({"name": name, "total": total, "self": total - children,
                       "top": not stack})


event.register("numba:compile", _Timer())
from driftkf.cli import main

try:
    rc = main(sys.argv[2:])
except SystemExit as exc:
    rc = exc.code
with open(sys.argv[1], "w") as f:
    json.dump(events, f)
sys.exit(rc)
"""


def run_correct(log, outdir, cache_dir, events_path, background=True):
    """One ``driftkf correct`` in a child process; (wall s, CPU s, stderr, compile events)."""
    env = dict(
        os.environ,
        NUMBA_CACHE_DIR=cache_dir,
        PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""),
        DRIFTKF_BACKGROUND_COMPILE="1" if background else "0",
    )
    cmd = [sys.executable, "-c", _CHILD, events_path, "correct", log, "-o", outdir, "--force"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        sys.exit(f"driftkf correct failed ({proc.returncode}): {proc.stderr.strip()[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    with open(events_path) as f:
        events = json.load(f)
    return wall, cpu, proc.stderr, events


def summarise(events, top):
    """Lines on the compile time: total, kernels called from Python, largest exclusive costs."""
    by_top, by_self, counts = {}, {}, {}
    for e in events:
        by_self[e["name"]] = by_self.get(e["name"], 0.0) + e["self"]
        counts[e["name"]] = counts.get(e["name"], 0) + 1
        if e["top"]:
            by_top[e["name"]] = by_top.get(e["name"], 0.0) + e["total"]
    lines = [
        f"compile CPU {sum(by_top.values()):.1f} s in {len(events)} compilations "
        f"({len(by_top)} kernels called from Python)",
        "kernels called from Python (inclusive of their callees):",
    ]
    for name, t in sorted(by_top.items(), key=lambda kv: -kv[1])[:top]:
        lines.append(f"  {t:6.2f} s  {name}")
    lines.append("largest exclusive costs (x N: compiled N times):")
    for name, t in sorted(by_self.items(), key=lambda kv: -kv[1])[:top]:
        times = f" x{counts[name]}" if counts[name] > 1 else ""
        lines.append(f"  {t:6.2f} s  {name}{times}")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", default=DEFAULT_LOG)
    ap.add_argument("--top", type=int, default=15, help="compile costs listed (default 15)")
    ap.add_argument("--warm-runs", type=int, default=1, help="warm runs, the best is kept")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="driftkf_cold_") as tmp:
        cache, cache_in_turn = os.path.join(tmp, "numba_cache"), os.path.join(tmp, "in_turn")
        os.mkdir(cache)
        os.mkdir(cache_in_turn)
        out = os.path.join(tmp, "out")
        events_path = os.path.join(tmp, "events.json")
        load0 = os.getloadavg()[0]
        cold_wall, cold_cpu, cold_err, _ = run_correct(args.log, out, cache, events_path)
        turn_wall, turn_cpu, turn_err, events = run_correct(
            args.log, out, cache_in_turn, events_path, background=False
        )
        warm = [run_correct(args.log, out, cache, events_path) for _ in range(args.warm_runs)]
        load1 = os.getloadavg()[0]
    warm_wall = min(w[0] for w in warm)
    warm_cpu = min(w[1] for w in warm)
    print(f"driftkf correct {os.path.relpath(args.log, REPO)} -o OUT --force")
    print(f"cold: wall {cold_wall:6.1f} s  CPU {cold_cpu:6.1f} s  notice: {NOTICE in cold_err}")
    print(
        f"cold, compiled in turn: wall {turn_wall:6.1f} s  CPU {turn_cpu:6.1f} s  "
        f"notice: {NOTICE in turn_err}"
    )
    print(
        f"warm: wall {warm_wall:6.1f} s  CPU {warm_cpu:6.1f} s  "
        f"notice: {any(NOTICE in w[2] for w in warm)}"
    )
    print(
        f"cold wall / issue's {ISSUE_COLD_S} s: {cold_wall / ISSUE_COLD_S:.2f} "
        f"(target <= 0.5 on a quiet machine); cold / warm CPU: {cold_cpu / warm_cpu:.2f}"
    )
    print(f"load average (1 min): {load0:.1f} at the start, {load1:.1f} at the end")
    print("where the compile time goes (the run compiled in turn):")
    for line in summarise(events, args.top):
        print(line)
    compiled_warm = sum(len(w[3]) for w in warm)
    if compiled_warm:
        print(f"warning: the warm runs compiled {compiled_warm} function(s): the cache missed")


if __name__ == "__main__":
    main()
