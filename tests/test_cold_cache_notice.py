"""The one-line notice when numba's cache has no Kalman kernels yet (issue 18).

The notice comes just before the first kernel call: a command that stops on bad input first
prints its one-line error alone, whatever the state of the cache.
"""

import os
import subprocess
import sys

_PROBE = """
import argparse, sys
import numpy as np
from driftkf.cli import _notice_cold_cache
from driftkf.kalman import _kernels, batch_filter
_notice_cold_cache(argparse.Namespace(command=sys.argv[1], quiet=sys.argv[2] == "1"))
print("before the filter", file=sys.stderr, flush=True)
if sys.argv[3] == "1":
    batch_filter(np.zeros(5), F=[[1.0]], H=[[1.0]], Q=[[1e-6]], R=[[1.0]], x0=[0.0], P0=[[1.0]])
    batch_filter(np.zeros(5), F=[[1.0]], H=[[1.0]], Q=[[1e-6]], R=[[1.0]], x0=[0.0], P0=[[1.0]])
print(_kernels.filter_kernel._cache._cache_file._index_path)
"""

_SRC = os.path.join(os.path.dirname(__file__), "..", "src")


def _env(cache_dir):
    return dict(
        os.environ,
        NUMBA_CACHE_DIR=str(cache_dir),
        PYTHONPATH=_SRC + os.pathsep + os.environ.get("PYTHONPATH", ""),
    )


def _probe(cache_dir, command="correct", quiet=False, run_filter=False):
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, command, "1" if quiet else "0", "1" if run_filter else "0"],
        env=_env(cache_dir),
        capture_output=True,
        text=True,
        check=True,
    )
    return proc.stderr.splitlines(), proc.stdout.strip()


def test_notice_before_the_first_kernel_call_and_silence_once_cached(tmp_path):
    err, index = _probe(tmp_path, run_filter=True)
    # once, and only when a kernel is about to run
    assert err[0] == "before the filter"
    assert len(err) == 2 and "compiling numerical kernels" in err[1]
    assert index.startswith(str(tmp_path))
    assert os.path.exists(index)  # numba wrote the cache: the next run is silent
    err, _ = _probe(tmp_path, run_filter=True)
    assert err == ["before the filter"]


def test_no_notice_without_a_kernel_call_when_quiet_or_for_other_commands(tmp_path):
    assert _probe(tmp_path)[0] == ["before the filter"]
    assert _probe(tmp_path, quiet=True, run_filter=True)[0] == ["before the filter"]
    assert _probe(tmp_path, command="inspect", run_filter=True)[0] == ["before the filter"]


def test_bad_input_on_a_cold_cache_prints_its_error_alone(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "driftkf",
            "correct",
            str(tmp_path / "missing.bin"),
            "-o",
            str(tmp_path / "out"),
        ],
        env=_env(tmp_path / "cache"),
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "error" in proc.stderr
