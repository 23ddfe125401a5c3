"""A fleet that survives: real worker processes killed, the parent interrupted or killed.

Every test here runs real processes (``python -m driftkf correct ... --workers 2`` as a
subprocess, or the local worker pool) and kills real processes with real signals. The
logs are simulated still DataFlash logs written by :func:`driftkf.logio.write_dataflash`
(no shared data needed). A kill lands mid-run by construction: the test waits for the
first finished output, when both workers are busy with the next logs, and kills the
worker that is using the CPU. Every wait is bounded. The last test kills the parent of a
forked ``ProcessPoolExecutor`` like the per-sensor one of the correction of big logs.
"""

import csv
import ctypes
import glob
import hashlib
import json
import multiprocessing
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import REPO
from driftkf import _procpool, fleet
from driftkf._errors import InputError, UnsafeOutputError
from driftkf.logio import write_dataflash

psutil = pytest.importorskip("psutil")

#: Logs in a run, and seconds of still data per log (a few seconds of work each: long enough
#: that, on a quiet machine too, both workers are still busy when the first output appears)
N_LOGS = 6
LOG_SECONDS = 1200.0
#: Bound (s) on one CLI run.
RUN_TIMEOUT_S = 300
#: The acceptance bound: no child process left this long after the parent ended.
ORPHAN_S = 5.0
#: fleet.correct_one's reason for a log whose output is complete already.
SKIPPED_REASON = "complete output exists (use --force to redo it)"

pytestmark = pytest.mark.skipif(os.name != "posix", reason="POSIX signals")


def _write_still_log(path, seconds, seed, fs=50.0):
    """Two IMUs at rest: white noise on a random-walk bias, gravity on the accelerometers."""
    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    t = 1.0 + np.arange(n) / fs
    imus = []
    for k in range(2):
        bias = np.cumsum(rng.standard_normal((n, 3)), axis=0) * 2e-6 + 1e-3 * (k + 1)
        imus.append(
            {
                "t": t,
                "gyro": bias + rng.standard_normal((n, 3)) * 2e-3,
                "accel": rng.standard_normal((n, 3)) * 0.03 + [0.0, 0.0, -9.81],
                "temperature": 30.0 + k,
            }
        )
    write_dataflash(path, imus)


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    paths = [d / f"flight{i}.bin" for i in range(N_LOGS)]
    for i, p in enumerate(paths):
        _write_still_log(p, LOG_SECONDS, seed=i)
    # numba's on-disk cache filled here, once: the workers then load the kernels instead of
    # each compiling them (minutes on a fresh checkout and a busy machine)
    warm = fleet.correct_one(str(paths[0]), str(d / "warm"), {"plots": False})
    assert warm["status"] == "ok", warm
    return paths


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _start_cli(logs, out, *extra):
    """The CLI in a session of its own, as a shell starts a job: its process group is what
    a terminal's Ctrl-C signals."""
    env = dict(
        os.environ, PYTHONPATH=str(REPO / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")
    )
    cmd = [
        sys.executable,
        "-m",
        "driftkf",
        "correct",
        *map(str, logs),
        "-o",
        str(out),
        "--workers",
        "2",
        "--no-plots",
        "--quiet",
        *extra,
    ]
    return subprocess.Popen(
        cmd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _complete(out):
    """Output folders holding their completion marker."""
    return sorted(
        os.path.basename(os.path.dirname(p)) for p in glob.glob(str(out / "*" / "summary.json"))
    )


def _wait_first_output(proc, out, count=1):
    """Wait (bounded) until ``count`` logs' outputs are complete."""
    deadline = time.monotonic() + RUN_TIMEOUT_S
    while len(_complete(out)) < count:
        if proc.poll() is not None:
            raise AssertionError(f"the run ended first: {proc.communicate()}")
        if time.monotonic() > deadline:
            proc.kill()
            raise AssertionError("no log finished in time")
        time.sleep(0.05)


def _workers(proc):
    """The worker processes of the CLI run (its children, less multiprocessing's tracker)."""
    kids = psutil.Process(proc.pid).children(recursive=True)
    return kids, [k for k in kids if "resource_tracker" not in " ".join(k.cmdline())]


def _alive(procs):
    out = []
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                out.append(p)
        except psutil.NoSuchProcess:
            pass
    return out


def _assert_gone_within(procs, seconds):
    deadline = time.monotonic() + seconds
    while _alive(procs) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = [(p.pid, " ".join(p.cmdline())[-80:]) for p in _alive(procs)]
    for p in _alive(procs):  # do not leave them to the next test
        p.kill()
    assert not left, f"child processes still running {seconds} s after the parent: {left}"


def _cpu(p):
    t = p.cpu_times()
    return t.user + t.system


def _busiest(workers, window=0.5):
    before = {w.pid: _cpu(w) for w in workers}
    time.sleep(window)
    return max(workers, key=lambda w: _cpu(w) - before[w.pid])


# ---------------------------------------------------------------- a worker killed


def test_worker_killed_mid_log_costs_no_log_and_its_log_is_redone(logs, tmp_path):
    hashes = {p: _sha(p) for p in logs}
    out = tmp_path / "out"
    proc = _start_cli(logs, out)
    try:
        _wait_first_output(proc, out)
        kids, workers = _workers(proc)
        assert len(workers) == 2, kids
        victim = _busiest(workers)
        victim.send_signal(signal.SIGKILL)
        victim.wait(10)
        _, stderr = proc.communicate(timeout=RUN_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    table = json.loads((out / fleet.FLEET_JSON).read_text())
    by_log = {e["output"]: e for e in table["logs"]}
    assert len(by_log) == N_LOGS and not table["interrupted"] and table["unfinished"] == []
    redone = [n for n, e in by_log.items() if e["attempts"] == 2]
    # the kill landed on a log being corrected: that one log was resubmitted, once
    assert len(redone) == 1, by_log
    assert table["backend"]["resubmitted"] == 1
    for name, e in by_log.items():
        assert e["attempts"] in (1, 2) and e["reason"] in ("", SKIPPED_REASON), e
        # the log whose output was renamed into place just before the kill finds it
        # complete on its second run
        assert e["status"] == "ok" or (name in redone and e["status"] == "skipped"), e
    assert _complete(out) == sorted(by_log)
    assert [p.name for p in out.iterdir() if p.name.startswith((".tmp-", ".old-"))] == []
    # the redone log's output is what a correction of that log alone gives
    name = redone[0]
    src = next(p for p in logs if p.stem == name)
    ref = fleet.correct_one(str(src), str(tmp_path / "ref"), {"plots": False})
    assert ref["status"] == "ok"
    for f in ("corrected.csv", "corrected.bin"):
        assert (out / name / f).read_bytes() == (tmp_path / "ref" / f).read_bytes(), f
    assert json.loads((out / name / "summary.json").read_text()) == ref["summary"]
    assert {p: _sha(p) for p in logs} == hashes
    _assert_gone_within(kids, ORPHAN_S)


def _doomed_task(path, outdir, options):
    """Worker task for the test below: the log named doomed kills its worker, every time."""
    if os.path.basename(path).startswith("doomed"):
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(0.2)
    os.makedirs(outdir)
    with open(os.path.join(outdir, "done"), "w") as fh:
        fh.write(str(os.getpid()))
    return {
        "input": path,
        "outdir": outdir,
        "status": "ok",
        "ok": True,
        "reason": "",
        "seconds": 0.2,
        "pdeathsig": _pdeathsig(),
    }


def _pdeathsig():
    """The signal the kernel sends this process when its parent dies (Linux), else None."""
    if not sys.platform.startswith("linux"):
        return None
    sig = ctypes.c_int(-1)
    ctypes.CDLL(None).prctl(2, ctypes.byref(sig), 0, 0, 0)  # PR_GET_PDEATHSIG
    return sig.value


def test_a_log_that_kills_its_worker_twice_is_lost_alone_and_the_queue_goes_on(tmp_path):
    names = ["a", "doomed", "b", "c", "d", "e"]
    jobs = [(str(tmp_path / f"{n}.bin"), str(tmp_path / "out" / n)) for n in names]
    ticks = []
    outcomes, details = fleet._run_processes(
        jobs, {}, 2, lambda: ticks.append(1), task=_doomed_task
    )
    assert len(ticks) == len(names)
    assert details == {"workers": 2, "resubmitted": 1}
    lost = outcomes[1]
    assert lost["status"] == "failed" and lost["attempts"] == 2
    assert lost["reason"].startswith("worker lost: the worker process died under it 2 times")
    assert "killed by SIGKILL" in lost["reason"] and "\n" not in lost["reason"]
    for o, n in zip(outcomes, names, strict=True):
        if n == "doomed":
            continue
        # every other log ran once, including those queued behind the doomed one
        assert (o["status"], o["attempts"]) == ("ok", 1), o
        assert (tmp_path / "out" / n / "done").exists()
        if sys.platform.startswith("linux"):  # the kernel's half of "die with the parent"
            assert o["pdeathsig"] == signal.SIGKILL
    assert not (tmp_path / "out" / "doomed").exists()


def test_a_worker_ends_when_its_lifeline_closes_even_mid_task():
    """The portable half of "die with the parent", alone: the parent lives on (so the
    kernel's death signal never fires) and only closes its end of the lifeline."""
    pool = []
    _procpool._start_worker(multiprocessing.get_context("spawn"), time.sleep, pool)
    w = pool[0]
    try:
        assert w.conn.poll(120) and w.conn.recv()[0] == "ready"
        w.conn.send((0, (120,)))  # a task of 2 minutes
        time.sleep(0.5)
        assert w.proc.is_alive()
        w.lifeline.close()
        w.proc.join(ORPHAN_S)
        assert w.proc.exitcode == _procpool._PARENT_GONE_EXIT
    finally:
        if w.proc.is_alive():
            w.proc.kill()
        w.conn.close()


# ---------------------------------------------------------------- the parent stopped


def test_sigint_stops_promptly_writes_what_finished_and_leaves_no_child(logs, tmp_path):
    out = tmp_path / "out"
    proc = _start_cli(logs, out)
    try:
        # three complete outputs: the parent has received a result (see the SIGTERM test)
        _wait_first_output(proc, out, count=3)
        kids, workers = _workers(proc)
        assert len(workers) == 2, kids
        # Ctrl-C in a terminal: SIGINT to the parent and its workers alike (the workers
        # ignore it, the parent stops them; a worker's traceback would show on stderr)
        os.killpg(proc.pid, signal.SIGINT)
        t0 = time.monotonic()
        _, stderr = proc.communicate(timeout=30)
        stop_s = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert stderr.count("\n") == 1 and "interrupted" in stderr and "fleet.csv" in stderr, stderr
    assert stop_s < ORPHAN_S, stop_s  # it did not go on with the queue
    _assert_gone_within(kids, ORPHAN_S)
    with open(out / fleet.FLEET_CSV, newline="") as fh:
        rows = list(csv.DictReader(fh))
    table = json.loads((out / fleet.FLEET_JSON).read_text())
    listed = sorted({r["output"] for r in rows})
    assert table["interrupted"] is True
    assert 1 <= len(listed) < N_LOGS
    assert len(table["unfinished"]) == N_LOGS - len(listed)
    assert all(r["status"] == "ok" for r in rows)
    # every log listed is complete; a log whose output landed as the interrupt came may
    # be complete without a row (the next run skips it), nothing else is there
    complete = _complete(out)
    assert set(listed) <= set(complete) and len(complete) <= len(listed) + 2
    assert [p.name for p in out.iterdir() if p.name.startswith((".tmp-", ".old-"))] == []
    assert not list(out.glob(".tmp-fleet*"))


def test_sigterm_writes_what_finished_exits_143_and_leaves_no_child(logs, tmp_path):
    """``kill PID`` (a supervisor's stop): the run stops as on Ctrl-C, with the summary of
    what finished written and marked interrupted by SIGTERM."""
    out = tmp_path / "out"
    proc = _start_cli(logs, out)
    try:
        # Three complete outputs mean the parent has received at least one result: it gives
        # a third log to a worker only once that worker has reported the one before.
        _wait_first_output(proc, out, count=3)
        kids, workers = _workers(proc)
        assert len(workers) == 2, kids
        proc.send_signal(signal.SIGTERM)  # the parent alone, as `kill PID` sends it
        _, stderr = proc.communicate(timeout=RUN_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, stderr
    assert stderr.count("\n") == 1 and "Traceback" not in stderr, stderr
    assert "terminated (SIGTERM)" in stderr and "fleet.csv" in stderr, stderr
    _assert_gone_within(kids, ORPHAN_S)
    with open(out / fleet.FLEET_CSV, newline="") as fh:
        rows = list(csv.DictReader(fh))
    table = json.loads((out / fleet.FLEET_JSON).read_text())
    assert table["interrupted"] is True and table["interrupted_by"] == "SIGTERM"
    listed = sorted({r["output"] for r in rows})
    assert 1 <= len(listed) < N_LOGS, listed
    assert sorted(e["output"] for e in table["logs"]) == listed
    assert sorted(table["unfinished"]) == sorted(str(p) for p in logs if p.stem not in listed)
    assert all(r["status"] == "ok" for r in rows)
    assert set(listed) <= set(_complete(out))
    assert [p.name for p in out.iterdir() if p.name.startswith((".tmp-", ".old-"))] == []
    assert not list(out.glob(".tmp-fleet*"))


def test_sigterm_handler_is_the_callers_again_after_a_run(logs, tmp_path):
    """run_fleet turns SIGTERM into a stop only while it runs; then the handler is back."""
    before = signal.getsignal(signal.SIGTERM)
    report = fleet.run_fleet(logs[:1], tmp_path / "out", workers=1, plots=False)
    assert report.interrupted_by is None and not report.interrupted
    assert json.loads((tmp_path / "out" / fleet.FLEET_JSON).read_text())["interrupted_by"] is None
    assert signal.getsignal(signal.SIGTERM) is before


def test_sigterm_during_a_run_is_an_interrupt_once_then_ignored():
    """The watch run_fleet runs under: the first SIGTERM is an interrupt, a second one
    (while the run stops and writes its summary) is ignored, the old handler comes back."""
    before = signal.getsignal(signal.SIGTERM)
    with fleet._sigterm_stops() as watch:
        with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
            signal.raise_signal(signal.SIGTERM)
        assert watch.received and not watch.armed
        signal.raise_signal(signal.SIGTERM)  # ignored: this process goes on
    assert signal.getsignal(signal.SIGTERM) is before


def _ready_then_sleep(ready):
    ready.set()
    time.sleep(120)


def test_a_process_forked_during_a_run_still_ends_on_sigterm():
    """The per-sensor pool of a big log forks inside the run: its workers inherit the
    handler, and must still end on the SIGTERM their pool stops them with (not raise)."""
    ctx = multiprocessing.get_context("fork")
    ready = ctx.Event()
    with fleet._sigterm_stops():
        child = ctx.Process(target=_ready_then_sleep, args=(ready,))
        child.start()
        try:
            # a signal that reaches a child before Python's after-fork set-up is dropped:
            # the stop is sent once the child runs its task, as a pool's stop is
            assert ready.wait(RUN_TIMEOUT_S)
            child.terminate()
            child.join(RUN_TIMEOUT_S)
        finally:
            if child.is_alive():
                child.kill()
    assert child.exitcode == -signal.SIGTERM


def test_sigkill_of_the_parent_leaves_no_child(logs, tmp_path):
    out = tmp_path / "out"
    proc = _start_cli(logs, out)
    try:
        _wait_first_output(proc, out)
        kids, workers = _workers(proc)
        assert len(workers) == 2, kids
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    _assert_gone_within(kids, ORPHAN_S)


# ---------------------------------------------------------------- bad input, nothing made


def _tree(path):
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


def test_bad_output_folders_and_addresses_are_one_line_errors_before_anything_is_made(
    run_cli, logs, tmp_path, monkeypatch
):
    # no wait on a scheduler that cannot be: a bad address is refused before any connection
    # is tried (how long the refusal takes is benchmarks/bench_fleet.py's)
    connects = []

    def connect(scheduler, timeout):
        connects.append(scheduler)
        raise AssertionError(f"a connection to {scheduler!r} was tried")

    monkeypatch.setattr(fleet, "_connect", connect)
    two = logs[:2]
    hashes = {p: _sha(p) for p in two}
    afile = tmp_path / "afile.txt"
    afile.write_text("not a folder")
    before = _tree(tmp_path)
    cases = [
        (["-o", afile / "out"], "is a file, not a folder"),
        (["-o", afile / "a" / "b"], "is a file, not a folder"),
        (["-o", afile], "is a file"),
        (["-o", tmp_path / "o1", "--scheduler", "not a url"], "not a Dask scheduler address"),
        (
            ["-o", tmp_path / "o2", "--scheduler", "tcp://127.0.0.1:99999"],
            "not a Dask scheduler address",
        ),
        (["-o", tmp_path / "o3", "--scheduler", "nope://x:1"], "not a Dask scheduler address"),
    ]
    for args, what in cases:
        code, _, err = run_cli("correct", *two, *args, "--no-plots", "--quiet")
        assert code == 2, (args, err)
        assert err.count("\n") == 1 and what in err and "Traceback" not in err, (args, err)
        assert connects == [], args
    code, _, err = run_cli("correct", two[0], two[0], "-o", tmp_path / "o4", "--quiet")
    assert code == 2 and "twice" in err and err.count("\n") == 1
    assert _tree(tmp_path) == before  # no output folder left behind, the file untouched
    assert afile.read_text() == "not a folder"
    assert {p: _sha(p) for p in two} == hashes


def test_unreachable_scheduler_leaves_no_output_folder(logs, tmp_path):
    pytest.importorskip("dask.distributed")
    with pytest.raises(InputError, match="cannot connect to the Dask scheduler"):
        fleet.run_fleet(logs[:2], tmp_path / "o", scheduler="tcp://127.0.0.1:9", connect_timeout=2)
    assert not (tmp_path / "o").exists()


def test_a_log_inside_an_output_folder_of_the_run_is_refused(run_cli, logs, tmp_path):
    out = tmp_path / "out"
    (out / "flight0").mkdir(parents=True)
    inside = out / "flight0" / "flight0.bin"
    inside.write_bytes(logs[0].read_bytes())
    digest = _sha(inside)
    # --force would replace OUT/flight0, the input with it; the summary would overwrite a
    # log named fleet.csv: the API refuses a log inside OUT/ as the command line does
    for given in ([inside, logs[1]], [out / "fleet.csv", logs[1]]):
        with pytest.raises(UnsafeOutputError, match="contains the input"):
            fleet.run_fleet(given, out, workers=1, force=True, plots=False)
    code, _, err = run_cli("correct", inside, logs[1], "-o", out, "--force", "--quiet")
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert _sha(inside) == digest and _tree(out) == ["flight0", "flight0/flight0.bin"]


_FORKED_POOL = """
import os, sys, time
from concurrent.futures import ProcessPoolExecutor
import multiprocessing
from driftkf._procpool import exit_with_parent
with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("fork"),
                         initializer=exit_with_parent, initargs=(os.getpid(),)) as pool:
    futures = [pool.submit(time.sleep, 300) for _ in range(2)]
    print("started", flush=True)
    time.sleep(300)
"""


def test_forked_pool_workers_of_a_killed_parent_exit(tmp_path):
    """The per-sensor pool of a big log (correction/_pipeline.py) forks its workers; with
    exit_with_parent they end with a SIGKILLed parent instead of running on."""
    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("no fork start method")
    env = dict(
        os.environ, PYTHONPATH=str(REPO / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", _FORKED_POOL],
        env=env,
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        assert proc.stdout.readline().strip() == "started"
        deadline = time.monotonic() + 30
        while len(psutil.Process(proc.pid).children()) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        kids = psutil.Process(proc.pid).children(recursive=True)
        assert len(kids) >= 2
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    _assert_gone_within(kids, ORPHAN_S)
