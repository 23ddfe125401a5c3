"""The background compilation of the first run (:mod:`driftkf._background_compile`).

What it must guarantee, whatever the compilers do: the background ones run in another
process and the others in this one when it first waits; :func:`wait` returns once the
background process has ended; a failing compiler is not the command's failure; nothing of
the background process reaches the terminal; ``DRIFTKF_BACKGROUND_COMPILE=0`` turns it off.
The kernels it compiles are checked in tests/test_cold_start_kernels.py.
"""

import os
import sys

import pytest

from driftkf import _background_compile as bc

pytestmark = pytest.mark.skipif(not bc.enabled(), reason="needs the fork start method")


@pytest.fixture(autouse=True)
def _nothing_running():
    bc.wait()  # none left over from another test
    yield
    bc.wait()


def _write_pid(path):
    def compile_kernels():
        with open(path, "w") as fh:
            fh.write(str(os.getpid()))

    return compile_kernels


def test_background_runs_elsewhere_and_here_runs_here_at_the_wait(tmp_path):
    away, here = tmp_path / "away", tmp_path / "here"
    assert bc.start([_write_pid(away)], [_write_pid(here)])
    assert bc.running()
    assert not here.exists()  # not before the wait
    bc.wait()
    assert not bc.running()
    assert int(here.read_text()) == os.getpid()
    assert away.exists() and int(away.read_text()) != os.getpid()  # joined: it has ended


def test_one_at_a_time(tmp_path):
    assert bc.start([_write_pid(tmp_path / "a")])
    assert not bc.start([_write_pid(tmp_path / "b")])  # one is running
    bc.wait()
    assert not (tmp_path / "b").exists()
    assert bc.start([_write_pid(tmp_path / "c")])  # waited for: another may start
    bc.wait()
    assert (tmp_path / "c").exists()


def test_failing_compilers_are_not_the_commands_failure(tmp_path):
    def broken():
        raise RuntimeError("numba could not compile this")

    after = tmp_path / "after"
    assert bc.start([broken, _write_pid(after)], [broken])
    bc.wait()  # no exception
    assert after.exists()  # the next compiler still ran


def test_the_background_process_is_silent(capfd, tmp_path):
    def noisy():
        print("from the background", flush=True)
        print("a warning", file=sys.stderr, flush=True)

    done = tmp_path / "done"
    bc.start([noisy, _write_pid(done)])
    bc.wait()
    assert done.exists()
    out, err = capfd.readouterr()
    assert "from the background" not in out and "a warning" not in err


def test_turned_off_by_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv(bc.ENV, "0")
    assert not bc.enabled()
    assert not bc.start([_write_pid(tmp_path / "x")], [_write_pid(tmp_path / "y")])
    bc.wait()
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_a_forked_process_does_not_wait_for_its_parents(monkeypatch):
    # the state a worker forked from the command inherits: a process it cannot join
    class NotMine:
        def join(self):
            raise AssertionError("joined a process started by another one")

    ran = []
    monkeypatch.setattr(bc, "_running", (os.getpid() + 1, NotMine(), (lambda: ran.append(1),)))
    assert not bc.running()
    bc.wait()
    assert ran == [] and bc._running is None


def test_stop_ends_a_compilation_that_is_still_running(tmp_path):
    import time

    done = tmp_path / "done"

    def slow():
        time.sleep(30)
        done.write_text("too late")

    assert bc.start([slow])
    _, proc, _ = bc._running
    t0 = time.monotonic()
    bc.stop()
    assert time.monotonic() - t0 < 10
    assert not proc.is_alive() and not bc.running() and not done.exists()


def test_a_command_stopped_by_bad_input_leaves_no_compilation_running(tmp_path, monkeypatch):
    # the command line starts the background compilation on a cold cache, before it reads
    # its input; an input it refuses ends it
    from driftkf.cli import main
    from driftkf.kalman import _kernels

    started = []
    monkeypatch.setattr(_kernels, "cache_is_cold", lambda kernel: True)
    real_start = bc.start
    monkeypatch.setattr(bc, "start", lambda *a: started.append(real_start(*a)) or started[-1])
    missing = tmp_path / "missing.bin"
    assert main(["correct", str(missing), "-o", str(tmp_path / "out"), "--quiet"]) == 2
    assert started == [True]
    assert not bc.running() and bc._running is None


@pytest.mark.parametrize(
    ("options", "left_here"),
    [
        (["correct"], {"compile_kernels", "import_matplotlib"}),
        (["correct", "--no-plots"], {"compile_kernels"}),
        (["correct", "--no-plots", "--no-validate"], set()),
        (["validate"], {"compile_kernels"}),
        (["validate", "--plot", "PLOTS"], {"compile_kernels", "import_matplotlib"}),
    ],
)
def test_what_the_command_does_itself_while_it_waits(tmp_path, monkeypatch, options, left_here):
    # the validation's kernels unless it is turned off, matplotlib's import if plots are drawn
    from driftkf.cli import main
    from driftkf.kalman import _kernels

    calls = []
    monkeypatch.setattr(_kernels, "cache_is_cold", lambda kernel: True)
    monkeypatch.setattr(bc, "start", lambda background, here=(): calls.append(here) or False)
    command, *flags = (str(tmp_path / o) if o == "PLOTS" else o for o in options)
    out = ["-o", str(tmp_path / "out"), "--quiet"] if command == "correct" else []
    assert main([command, str(tmp_path / "missing.bin"), *out, *flags]) == 2
    assert len(calls) == 1
    assert {f.__name__ for f in calls[0]} == left_here
