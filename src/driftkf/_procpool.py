"""Local worker processes for the fleet: a lost worker costs one task, and nothing outlives us.

:class:`concurrent.futures.ProcessPoolExecutor` breaks as a whole when one
worker dies: every pending task, started or not, fails with
``BrokenProcessPool``. :func:`run_tasks` instead gives each worker one task
at a time over its own pipe, so when a worker dies the parent knows the
one task it held; that task alone is resubmitted (``resubmit`` times) to a
fresh worker, and the others go on.

Workers never outlive the parent, by two means:

- on Linux, ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` (through :mod:`ctypes`):
  the kernel kills the worker the moment the parent dies, whatever the
  worker is doing. The signal is tied to the parent *thread* that started
  the worker; :func:`run_tasks` starts and stops all its workers in the
  calling thread, so that thread outlives them.
- everywhere, a *lifeline*: a pipe whose only writing end the parent holds.
  A daemon thread in the worker blocks reading it; when the parent dies,
  the operating system closes that end, the read ends, and the thread ends
  the worker (``os._exit``). That thread needs the interpreter lock, so a
  worker inside a long C call that holds it exits when the call returns.

An interrupt (``KeyboardInterrupt`` in the parent) terminates the workers
(SIGTERM, then SIGKILL after ``grace`` seconds) and raises
:class:`Interrupted` with what finished. Workers ignore SIGINT themselves (a
Ctrl-C in a terminal reaches the whole process group), from their start:
the parent decides.
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import wait

__all__ = ["run_tasks", "TaskOutcome", "Interrupted", "exit_with_parent"]

#: Exit code of a worker whose parent is gone (nobody reads it; it tells a ``ps`` reader).
_PARENT_GONE_EXIT = 3
#: Workers that die before they are ready, in a row, before the pool gives up.
_MAX_START_FAILURES = 3
_PR_SET_PDEATHSIG = 1


@dataclass
class TaskOutcome:
    """What became of one task.

    Attributes
    ----------
    done : bool
        The task returned (``value``) or raised (``error``) in a worker.
    value : object
        Its return value.
    error : str
        The formatted traceback when the task raised.
    attempts : int
        Workers the task was run on (more than 1: a worker died under it).
    lost : str
        Why the task has no result: the worker died under it ``resubmit + 1``
        times, or workers could not start (one line).
    deaths : list of str
        How each worker that died under it ended (``killed by SIGKILL``).
    """

    done: bool = False
    value: object = None
    error: str = ""
    attempts: int = 0
    lost: str = ""
    deaths: list = field(default_factory=list)

    @property
    def finished(self) -> bool:
        return self.done or bool(self.lost)


class Interrupted(KeyboardInterrupt):
    """The run was interrupted; the workers are stopped.

    Attributes
    ----------
    outcomes : list of TaskOutcome
        One per task (unfinished ones have ``finished`` false).
    running : list of int
        Tasks that were running when the workers were stopped.
    """

    def __init__(self, outcomes: list[TaskOutcome], running: list[int]) -> None:
        super().__init__("interrupted")
        self.outcomes = outcomes
        self.running = running


# ------------------------------------------------------------------- worker side


def _kill_me_with_parent():
    """Linux: ask the kernel for SIGKILL when the parent (thread) dies; elsewhere nothing."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)  # this process's symbols: libc's too
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no libc.prctl: the watch thread still works
            pass


def _parent_gone(parent_pid):
    return os.name == "posix" and os.getppid() != parent_pid


def _die_with_parent(lifeline, parent_pid):
    """Arrange for this worker to end when its parent does (see the module docstring)."""
    _kill_me_with_parent()
    if _parent_gone(parent_pid):
        os._exit(_PARENT_GONE_EXIT)  # the parent died before prctl took effect

    def watch():
        # EOFError, OSError: the writing end closed
        with contextlib.suppress(BaseException):
            lifeline.recv()  # the parent never writes: this returns when it is gone
        os._exit(_PARENT_GONE_EXIT)

    threading.Thread(target=watch, name="driftkf-parent-watch", daemon=True).start()


def exit_with_parent(parent_pid: int, poll: float = 0.5) -> None:
    """Initializer of a forked pool's workers (POSIX): end when ``parent_pid`` is gone.

    For :class:`concurrent.futures.ProcessPoolExecutor` workers, which
    otherwise outlive a killed parent (blocked on a queue whose other end they
    hold too). ``prctl(PR_SET_PDEATHSIG)`` on Linux, and a thread that checks
    every ``poll`` seconds whether the process was re-parented.
    """
    _kill_me_with_parent()
    if _parent_gone(parent_pid):
        os._exit(_PARENT_GONE_EXIT)

    def watch():
        while not _parent_gone(parent_pid):
            time.sleep(poll)
        os._exit(_PARENT_GONE_EXIT)

    threading.Thread(target=watch, name="driftkf-parent-watch", daemon=True).start()


def _worker_main(task, conn, lifeline, parent_pid):
    """Run tasks received on ``conn`` one at a time until told to stop (None) or orphaned."""
    _die_with_parent(lifeline, parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # as started; the parent decides
    conn.send(("ready", os.getpid()))
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        index, args = msg
        try:
            reply = ("done", index, task(*args))
        except Exception:
            reply = ("error", index, traceback.format_exc())
        try:
            conn.send(reply)  # pickled whole before a byte is written
        except OSError:  # the parent is gone
            return
        except Exception as exc:  # an unpicklable result
            conn.send(("error", index, f"result not sent back: {type(exc).__name__}: {exc}"))


# ------------------------------------------------------------------- parent side


class _Worker:
    __slots__ = ("proc", "conn", "lifeline", "task", "ready")

    def __init__(self, proc, conn, lifeline):
        self.proc, self.conn, self.lifeline = proc, conn, lifeline
        self.task = None
        self.ready = False


def _start_worker(ctx, task, pool):
    """Start one worker and add it to ``pool``."""
    conn, child_conn = ctx.Pipe(duplex=True)
    life_r, life_w = ctx.Pipe(duplex=False)
    proc = ctx.Process(
        target=_worker_main,
        args=(task, child_conn, life_r, os.getpid()),
        name="driftkf-worker",
        daemon=True,
    )
    # SIGINT ignored while the child is started: an ignored signal stays ignored across
    # exec, and Python keeps it so, so a Ctrl-C during the worker's interpreter start-up
    # (a second or more, before _worker_main runs) does not print a KeyboardInterrupt
    # traceback from it. The parent ignores a Ctrl-C only during the fork and exec
    # themselves (milliseconds). Only the main thread may set handlers.
    swap = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGINT, signal.SIG_IGN) if swap else None
    try:
        proc.start()
        pool.append(_Worker(proc, conn, life_w))  # in the pool before a Ctrl-C can come
    finally:
        if swap:
            signal.signal(signal.SIGINT, signal.SIG_DFL if old is None else old)
    child_conn.close()
    life_r.close()


def describe_exit(code):
    """``killed by SIGKILL`` / ``exit code 1`` for a process exit code."""
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def _stop(pool, *, graceful, grace):
    """End every worker: ask (graceful) or terminate, wait ``grace`` s, then kill."""
    for w in pool:
        if graceful:
            with contextlib.suppress(OSError):
                w.conn.send(None)
        else:
            w.proc.terminate()
    for w in pool:
        w.proc.join(grace)
        if w.proc.is_alive():
            w.proc.kill()
            w.proc.join(grace)
        for c in (w.conn, w.lifeline):
            c.close()
    pool.clear()


def run_tasks(
    task: Callable,
    jobs: Sequence[tuple],
    workers: int,
    *,
    resubmit: int = 1,
    on_finish: Callable[[int, TaskOutcome], None] | None = None,
    on_start: Callable[[], None] | None = None,
    grace: float = 2.0,
    start_method: str = "spawn",
) -> list[TaskOutcome]:
    """Run ``task(*args)`` for every ``args`` in ``jobs`` on ``workers`` processes.

    Parameters
    ----------
    task : callable
        Importable by name in a fresh interpreter (a module-level function), unless
        ``start_method`` is ``"fork"``: then any callable (the workers inherit it).
    jobs : sequence of tuple
        Arguments of each task (picklable).
    workers : int
        Processes (at most one per task).
    resubmit : int
        Times a task whose worker died under it is given to another worker;
        after that it is ``lost``.
    on_finish : callable, optional
        ``on_finish(index, outcome)`` in the parent as each task finishes.
    on_start : callable, optional
        ``on_start()`` in the parent once the first workers are started, before any result
        is waited for: a thread the caller starts there runs alongside the tasks without
        being in a forked worker (workers are forked again only to replace one that died
        before it was ready).
    grace : float
        Seconds a worker gets to end before it is killed.
    start_method : {"spawn", "fork"}
        How workers start. ``spawn`` (the fleet: no fork of a process holding threads);
        ``fork`` for tasks on data already in this process (one log's sensors), POSIX only.

    Returns
    -------
    list of TaskOutcome
        In the order of ``jobs``.

    Raises
    ------
    Interrupted
        On ``KeyboardInterrupt``, once the workers are stopped.
    """
    ctx = multiprocessing.get_context(start_method)
    outcomes = [TaskOutcome() for _ in jobs]
    pending = collections.deque(range(len(jobs)))
    pool: list[_Worker] = []
    start_failures = 0
    on_finish = on_finish or (lambda i, o: None)
    started = False  # on_start called

    def finish(i):
        on_finish(i, outcomes[i])

    def give(w):
        i = pending.popleft()
        try:
            w.conn.send((i, jobs[i]))
        except OSError:  # the worker is dead already: the task did not start
            pending.appendleft(i)
            w.proc.kill()
            return
        w.task = i
        outcomes[i].attempts += 1

    def receive(w):
        """Read every message the worker sent; False when its pipe is closed."""
        try:
            while w.conn.poll():
                msg = w.conn.recv()
                if msg[0] == "ready":
                    w.ready = True
                    continue
                _, i, payload = msg
                o = outcomes[i]
                o.done = True
                if msg[0] == "done":
                    o.value = payload
                else:
                    o.error = payload
                w.task = None
                finish(i)
        except (EOFError, OSError):
            return False
        return True

    def buried(w):
        """The worker died: its task, if any, goes back once or is lost."""
        nonlocal start_failures
        w.proc.join(grace)
        how = describe_exit(w.proc.exitcode)
        for c in (w.conn, w.lifeline):
            c.close()
        pool.remove(w)
        if w.ready:
            start_failures = 0
        else:
            start_failures += 1
        i, w.task = w.task, None
        if i is None:
            return
        o = outcomes[i]
        if not w.ready:  # it never read the task: the task did not run
            o.attempts -= 1
            pending.appendleft(i)
            return
        o.deaths.append(how)
        if o.attempts <= resubmit:
            pending.appendleft(i)
        else:
            o.lost = (
                f"the worker process died under it {o.attempts} times "
                f"({', '.join(o.deaths)}); it was resubmitted {resubmit} time"
                f"{'s' if resubmit != 1 else ''}, not again"
            )
            finish(i)

    def busy():
        return any(w.task is not None for w in pool)

    def reap():
        for w in list(pool):
            if not w.proc.is_alive():
                receive(w)  # a result sent just before it died still counts
                buried(w)

    try:
        while pending or busy():
            reap()
            if start_failures >= _MAX_START_FAILURES:
                why = f"worker processes end as they start ({start_failures} in a row)"
                for i in pending:
                    outcomes[i].lost = why
                    finish(i)
                pending.clear()  # and wait for the tasks still running, if any
            while len(pool) < min(workers, sum(w.task is not None for w in pool) + len(pending)):
                _start_worker(ctx, task, pool)
            for w in pool:
                if w.task is None and pending and w.proc.is_alive():
                    give(w)
            if on_start is not None and not started:
                started = True
                on_start()
            if not busy():
                continue
            ready = set(wait([w.conn for w in pool] + [w.proc.sentinel for w in pool]))
            for w in pool:
                if w.conn in ready and not receive(w) and w.proc.is_alive():
                    w.proc.kill()  # its pipe broke: it cannot report any more
                    w.proc.join(grace)
            reap()
    except KeyboardInterrupt:
        for w in pool:
            # a message cut by the interrupt: that task is unfinished
            with contextlib.suppress(Exception):
                receive(w)  # results already sent are kept
        running = [w.task for w in pool if w.task is not None]
        _stop(pool, graceful=False, grace=grace)
        raise Interrupted(outcomes, running) from None
    finally:
        _stop(pool, graceful=True, grace=grace)
    return outcomes
