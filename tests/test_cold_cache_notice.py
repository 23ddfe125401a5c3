"""The one-line notice when numba's cache has no Kalman kernels yet (issue 18)."""

import os
import subprocess
import sys

_PROBE = """
import argparse, sys
from driftkf.cli import _notice_cold_cache
from driftkf.kalman import _kernels
_notice_cold_cache(argparse.Namespace(command=sys.argv[1], quiet=sys.argv[2] == "1"))
print(_kernels.filter_kernel._cache._cache_file._index_path)
"""


def _probe(cache_dir, command="correct", quiet=False):
    src = os.path.join(os.path.dirname(__file__), "..", "src")
    env = dict(
        os.environ,
        NUMBA_CACHE_DIR=str(cache_dir),
        PYTHONPATH=src + os.pathsep + os.environ.get("PYTHONPATH", ""),
    )
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, command, "1" if quiet else "0"],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return proc.stderr, proc.stdout.strip()


def test_notice_on_an_empty_cache_and_silence_once_the_kernel_is_cached(tmp_path):
    err, index = _probe(tmp_path)
    assert err.count("\n") == 1 and "compiling numerical kernels" in err
    assert index.startswith(str(tmp_path))
    os.makedirs(os.path.dirname(index), exist_ok=True)
    open(index, "wb").close()  # what numba writes after compiling the kernel
    err, _ = _probe(tmp_path)
    assert err == ""


def test_no_notice_when_quiet_or_for_commands_without_kernels(tmp_path):
    assert _probe(tmp_path, quiet=True)[0] == ""
    assert _probe(tmp_path, command="inspect")[0] == ""
