"""What the first ``driftkf correct`` compiles (issue 18: the first run after an install).

Every kernel is cached on disk, so the first run pays numba's compilation of every kernel on
its path. A kernel dragged onto the path (numba's ``np.median`` in a helper, a formatted
``raise`` in a kernel, a second specialisation of a kernel) costs seconds on every first run
without changing any output or any warm timing. These tests run the still-mode and the
attitude-mode correction of a tiny simulated two-IMU log in a child process with an empty
numba cache and record numba's ``numba:compile`` events (:mod:`numba.core.event`): every
driftkf function compiled must be in the explicit list below, each compiled once, and none of
numba's heavy overloads may be compiled at all. That run has the background compilation off
(it would hide the event kernels from the record); a second run with it on checks that the
command then compiles none of the kernels left to the background process, and each other
kernel once: the tiny inputs of ``compile_kernels`` have the types of the real ones. No time
is measured (``NUMBA_OPT=0`` makes LLVM quick in the first run: it compiles the same
functions).
``benchmarks/bench_cold_start.py`` measures.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from driftkf import simulation as sim
from driftkf._background_compile import ENV as BACKGROUND_ENV
from driftkf.logio import write_dataflash

#: The numba kernels the correction of a DataFlash log may compile, by module. Adding one
#: here is adding seconds of CPU to every first run: make sure it is needed for speed.
ALLOWED = {
    "driftkf.logio._dataflash": {
        "_walk_chunk",
        "_valid_fmt",
        "_fmt_clock",
        "_stamp",
        "_plausible_time",
        "_counting_sort",
        "_gather",
    },
    "driftkf.allan": {"_sum_sq_second_diff"},
    "driftkf.correction._validation": {"_walk", "_pair", "_impulse"},
    "driftkf.kalman._events": {
        "event_forward",
        "event_smoother",
        "_F_M",
        "_quad",
        "_dot",
        "_update_event",
        "_undo_update",
    },
    "driftkf.kalman._kernels": {
        "_F_P_Ft",
        "_F_x",
        "_fill2",
        "_update_cov_scalar",
    },
}

#: numba's own implementations that cost seconds to compile and are never needed on the main
#: path: string formatting (a ``raise`` with a formatted message, the shape-mismatch error of
#: an array assignment or of ``np.diff``), and sorting/selection (``np.median``,
#: ``np.sort``, ``np.percentile``: numpy does them outside the kernels), and LAPACK's bindings
#: (``np.linalg.eigh`` for a generalised inverse: numpy computes those when needed).
HEAVY = (
    "numba.cpython.unicode.",
    "numba.cpython.builtins.ol_str_generic",
    "numba.cpython.builtins.ol_repr_generic",
    "numba.np.arrayobj.ol_raise_with_shape_context",
    "numba.np.arraymath.np_median",
    "numba.np.arraymath.np_diff_impl",
    "numba.np.arraymath._partition_factory",
    "numba.np.arraymath.np_percentile",
    "numba.np.arrayobj.array_sort",
    "numba.np.arraymath.np_sort",
    "numba.np.linalg.",
)

# In the child: record every compilation while the command lines run, then dump them.
_CHILD = r"""
import json, sys
from numba.core import event

seen = []


class _Record(event.Listener):
    def on_start(self, ev):
        d = ev.data["dispatcher"]
        f = getattr(d, "py_func", None)
        seen.append([f.__module__, f.__qualname__] if f is not None else [str(d), ""])

    def on_end(self, ev):
        pass


event.register("numba:compile", _Record())
from driftkf.cli import main

for argv in json.loads(sys.argv[2]):
    rc = main(argv)
    if rc:
        sys.exit(f"driftkf {' '.join(argv)} exited with {rc}")
with open(sys.argv[1], "w") as f:
    json.dump(seen, f)
"""

_SRC = os.path.join(os.path.dirname(__file__), "..", "src")
FS = 25.0


def _tiny_log(path):
    """A simulated two-IMU log: 150 s still on the ground, a 90 s flight, ATT at 5 Hz."""
    spec = {
        "seed": 3,
        "duration": 90.0,
        "sensor": {"fs": FS, "noise_density": sim.noise_density(0.3, "deg/sqrt(h)")},
        "calibration": {"duration": 150.0},
        "motion": {"kind": "flight", "start": 0.0, "turns": 2, "hover": 10.0, "yaw": 0.3},
        "drift": [{"kind": "gauss_markov", "sigma": 3e-4, "tau": 60.0}],
        "reference": {"kind": "heading", "sigma": np.radians(0.5)},
        "outage": [],
    }
    run = sim.simulate(spec)
    t = run.t + 5.0
    step = int(FS / 5)
    eul = np.degrees(run.attitude_true[::step].as_euler("ZYX"))
    att = {"t": t[::step], "roll": eul[:, 2], "pitch": eul[:, 1], "yaw": eul[:, 0]}
    second = run.gyro + np.random.default_rng(4).normal(0.0, 1e-3, run.gyro.shape)
    imus = [{"t": t, "gyro": g, "accel": run.accel} for g in (run.gyro, second)]
    write_dataflash(path, imus, attitude=att)


def _compile_record(tmp, background):
    """(module, name) of every compilation the still- and attitude-mode corrections of the
    tiny log make in the command's own process, from an empty cache."""
    log = tmp / "tiny.bin"
    _tiny_log(log)
    runs = [
        ["correct", str(log), "-o", str(tmp / mode), "--quiet", "--reference", ref]
        for mode, ref in (("still", "none"), ("attitude", "ATT"))
    ]
    env = dict(
        os.environ,
        NUMBA_CACHE_DIR=str(tmp / "numba_cache"),
        PYTHONPATH=_SRC + os.pathsep + os.environ.get("PYTHONPATH", ""),
    )
    env[BACKGROUND_ENV] = "1" if background else "0"
    if not background:
        # LLVM quick, the same functions compiled; but the kernels it compiles keep pointers
        # that numba refuses to cache ("dynamic globals"): a cache is what the background
        # process is for
        env["NUMBA_OPT"] = "0"
    out = tmp / "compiled.json"
    subprocess.run(
        [sys.executable, "-c", _CHILD, str(out), json.dumps(runs)],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    return [tuple(x) for x in json.loads(out.read_text())]


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    """The compilations of the corrections, background compilation off."""
    return _compile_record(tmp_path_factory.mktemp("cold"), background=False)


@pytest.fixture(scope="module")
def compiled_with_background(tmp_path_factory):
    """The compilations of the corrections in the command's process, background on."""
    return _compile_record(tmp_path_factory.mktemp("cold_bg"), background=True)


def test_only_the_listed_driftkf_kernels_are_compiled(compiled):
    ours = {(m, n) for m, n in compiled if m.startswith("driftkf")}
    unlisted = sorted(f"{m}.{n}" for m, n in ours if n not in ALLOWED.get(m, ()))
    assert not unlisted, f"kernels compiled on the first run that are not in ALLOWED: {unlisted}"
    # the list is not a blank cheque: the path does compile the kernels it names in the reader
    # and the filter (a test that saw no compilation at all would pass the check above)
    assert ("driftkf.logio._dataflash", "_walk_chunk") in ours
    assert ("driftkf.kalman._events", "event_forward") in ours


def test_each_driftkf_kernel_is_compiled_once(compiled):
    ours = [f"{m}.{n}" for m, n in compiled if m.startswith("driftkf")]
    twice = sorted({k for k in ours if ours.count(k) > 1})
    assert not twice, f"kernels compiled for more than one signature: {twice}"


def test_no_heavy_numba_overload_is_compiled(compiled):
    heavy = sorted({f"{m}.{n}" for m, n in compiled if f"{m}.{n}".startswith(HEAVY)})
    assert not heavy, f"heavy numba implementations compiled on the first run: {heavy}"


def test_the_background_process_compiles_the_event_kernels(compiled, compiled_with_background):
    ours = {(m, n) for m, n in compiled_with_background if m.startswith("driftkf")}
    # compile_kernels gave the event filter and smoother the argument types of the real run:
    # the command loaded them from the cache instead of compiling them
    events = sorted(n for m, n in ours if m == "driftkf.kalman._events")
    assert not events, f"event kernels compiled by the command despite the background: {events}"
    # the control: without the background the same run compiles them
    assert ("driftkf.kalman._events", "event_smoother") in set(compiled)


def test_the_kernels_compiled_here_are_compiled_once(compiled_with_background):
    # the validation's kernels are compiled by the command while it waits for the background
    # process (compile_kernels): a second specialisation means its tiny inputs had other
    # types than the real ones (the two-IMU log reaches the inter-IMU kernel too)
    ours = [f"{m}.{n}" for m, n in compiled_with_background if m.startswith("driftkf")]
    twice = sorted({k for k in ours if ours.count(k) > 1})
    assert not twice, f"kernels compiled for more than one signature: {twice}"
    for name in ("_walk", "_pair", "_impulse"):
        assert f"driftkf.correction._validation.{name}" in ours
