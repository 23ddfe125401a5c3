"""Compile the correction's numba kernels in a background process on the first run.

Every kernel is cached on disk (``cache=True``), so only the first run after an install
compiles them: seconds of CPU, most of it for the event filter and smoother, which a command
needs only once it has read its log, found the still segments and chosen the models.
:func:`start` forks a process that compiles those kernels meanwhile, on the other core, into
numba's cache; :func:`wait`, called before the first of them runs
(:func:`driftkf.kalman._kernels.before_kernel_call`, also before forking workers that would
run them), first does what was left to the command's own process (the validation's kernels,
matplotlib's import: it is idle until the background process ends), then waits for it,
after which numba loads the background's kernels from the cache instead of compiling them.

The background process only compiles. A kernel it did not compile (it failed, or it was
compiled for other argument types) is compiled by the command itself, as without it: the
numbers are the same either way. ``DRIFTKF_BACKGROUND_COMPILE=0`` turns it off.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import warnings
from collections.abc import Callable, Sequence

from ._procpool import exit_with_parent

__all__ = ["ENV", "enabled", "start", "running", "wait", "stop"]

#: The environment variable that turns the background compilation off (``0``).
ENV = "DRIFTKF_BACKGROUND_COMPILE"

# (pid of the process that started it, the process, what is left to compile in that one):
# the compilation in flight, until :func:`wait`
_running: tuple[int, multiprocessing.process.BaseProcess, tuple] | None = None


def enabled() -> bool:
    """Whether :func:`start` may fork: POSIX with ``fork``, and not turned off by ``ENV``."""
    off = os.environ.get(ENV, "1").strip().lower() in {"0", "false", "no", "off"}
    return not off and "fork" in multiprocessing.get_all_start_methods()


def start(
    background: Sequence[Callable[[], None]], here: Sequence[Callable[[], None]] = ()
) -> bool:
    """Run each of ``background`` (functions that call kernels on tiny inputs) in a forked
    process, and each of ``here`` (kernels to compile, modules to import) in this one when
    it first waits for them: the command is idle then, and two processes compile in the
    time of the longer. True if the process was started (not while another one runs)."""
    global _running
    if _running is not None or not enabled():
        return False
    ctx = multiprocessing.get_context("fork")
    proc = ctx.Process(
        target=_compile, args=(tuple(background), os.getpid()), name="driftkf-compile", daemon=True
    )
    try:
        proc.start()
    except OSError:  # no process can be started here (limits, sandbox): compile in turn
        return False
    _running = (os.getpid(), proc, tuple(here))
    return True


def running() -> bool:
    """Whether this process started a background compilation not yet waited for."""
    return _running is not None and _running[0] == os.getpid()


def wait() -> None:
    """Wait for this process's background compilation to end (at once if there is none),
    after compiling the kernels :func:`start` left to this process.

    In a process forked from the one that started it, there is nothing to wait for: only
    the parent can join the compiling process, and a worker forked before the kernels were
    compiled compiles what it needs itself.
    """
    global _running
    if _running is None:
        return
    owner, proc, here = _running
    _running = None  # first: the compilers below call kernels, which call wait()
    if owner != os.getpid():
        return
    for prepare in here:
        with contextlib.suppress(Exception):  # done again where it is first needed
            prepare()
    proc.join()


def stop() -> None:
    """End this process's background compilation if it is still running (a command that
    stopped before its kernels, on bad input): nothing it started outlives it."""
    global _running
    current, _running = _running, None
    if current is None or current[0] != os.getpid():
        return  # none, or another process's (inherited by a fork): not ours to end
    proc = current[1]
    proc.terminate()  # numba writes a cache file under a temporary name: none is left half
    proc.join()


def _compile(compilers, parent_pid):
    """The background process: nothing on the user's terminal, no Ctrl-C of its own, no
    life after the command's."""
    exit_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C reaches the group: the parent decides
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    sys.stdout = sys.stderr = open(devnull, "w", closefd=False)  # noqa: SIM115  until the end
    warnings.simplefilter("ignore")
    for compile_kernels in compilers:
        with contextlib.suppress(Exception):  # the command compiles what is missing itself
            compile_kernels()
