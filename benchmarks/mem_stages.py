"""Where the memory of ``driftkf correct`` goes: peak and resident memory per stage.

    python benchmarks/mem_stages.py LOG -o OUT [other driftkf correct arguments]

Runs ``driftkf correct`` in this process with its stages wrapped. At the entry and exit of each
stage it prints (stderr, MB) the peak resident set since the stage began (``VmHWM``, reset at
each top-level stage through ``/proc/self/clear_refs``), the resident set (``VmRSS``) and its
anonymous and file-backed parts; each forked per-IMU worker prints its own at the start and the
end of its task (its peak includes the pages inherited from the parent that it touches). The
whole-run peak is the largest "stage peak" printed. Linux only (``/proc``).
"""

import functools
import importlib
import os
import sys
import time

T0 = time.perf_counter()
#: (module, function) wrapped as top-level stages: each resets the peak at its entry
STAGES = [
    ("driftkf.correction._pipeline", name)
    for name in (
        "sha256_file",
        "load_log_input",
        "_choose_models",
        "thermal_terms",
        "_estimate_channels",
        "_validation_report",
        "round_to_stored",
        "in_sample_metrics",
    )
] + [
    ("driftkf.correction._outputs", name)
    for name in ("write_corrected_log", "write_csv", "write_plots")
]
#: wrapped inside the stages (peak not reset): where a stage's peak comes from
INNER = [
    ("driftkf.correction._log_input", "read_log"),
    ("driftkf.correction._log_input", "_still_segments"),
    ("driftkf.correction._pipeline", "headline_validation"),
]


def status():
    out = {}
    with open("/proc/self/status") as fh:
        for line in fh:
            key, _, value = line.partition(":")
            if key in ("VmHWM", "VmRSS", "RssAnon", "RssFile"):
                out[key] = int(value.split()[0]) / 1024
    return out


def report(tag):
    s = status()
    print(
        f"[{time.perf_counter() - T0:6.1f} s pid {os.getpid()}] {tag:42s} peak {s['VmHWM']:6.0f}"
        f"  resident {s['VmRSS']:6.0f} (anon {s['RssAnon']:5.0f}, file {s['RssFile']:5.0f})",
        file=sys.stderr,
        flush=True,
    )


def reset_peak():
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")  # VmHWM := VmRSS


def wrap(module, name, stage):
    mod = importlib.import_module(module)
    fn = getattr(mod, name)

    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        report(f"> {name}")
        if stage:
            reset_peak()
        try:
            return fn(*args, **kwargs)
        finally:
            report(f"< {name}" + (" (peak: this stage)" if stage else ""))

    setattr(mod, name, wrapped)


def main():
    for module, name in STAGES:
        wrap(module, name, True)
    for module, name in INNER:
        wrap(module, name, False)
    pipeline = importlib.import_module("driftkf.correction._pipeline")
    estimate = pipeline._estimate_imu

    def worker(job, k):
        report(f"  worker start, sensor {k}")
        try:
            return estimate(job, k)
        finally:
            report(f"  worker end, sensor {k} (peak: the worker)")

    pipeline._estimate_imu = worker
    from driftkf.cli import main as cli

    report("start")
    try:
        return cli(["correct", *sys.argv[1:]])
    finally:
        report("end")


if __name__ == "__main__":
    sys.exit(main())
