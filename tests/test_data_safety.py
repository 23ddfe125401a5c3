"""No command can destroy a user's data (issue 17, "Data loss").

Each case below destroyed a file before the fix (verified on the code before it:
the log and an unrelated file gone, a log replaced by JSON, a PNG or a CSV, a
folder deleted with the input in it). Now each is refused with one line and exit
code 2, the input's SHA-256 is unchanged and the files beside it are still there.
"""

import hashlib
import os
import shutil
import signal
import stat
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import REPO
from driftkf import OutputExistsError, UnsafeOutputError, WhiteNoise
from driftkf._output import (
    MANIFEST_NAME,
    atomic_dir,
    atomic_write_text,
    check_output,
    remove_stale_temporaries,
)


def _sha(path):
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


def _tree(root):
    """Every path under ``root`` with the SHA-256 of each file (None for folders)."""
    out = {}
    for dirpath, dirs, files in os.walk(root):
        for d in dirs:
            out[os.path.relpath(os.path.join(dirpath, d), root)] = None
        for f in files:
            p = os.path.join(dirpath, f)
            out[os.path.relpath(p, root)] = _sha(p)
    return out


def refused(code, err, *words):
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, err


@pytest.fixture(scope="session")
def small_log(tmp_path_factory):
    """A 60 s still one-IMU DataFlash log at 50 Hz (the whole log is a still segment)."""
    from driftkf.logio import write_dataflash

    rng = np.random.default_rng(17)
    n = 3000
    t = 1.0 + np.arange(n) / 50.0
    path = tmp_path_factory.mktemp("log") / "small.bin"
    write_dataflash(
        path,
        [
            {
                "t": t,
                "gyro": 0.002 + 0.001 * rng.standard_normal((n, 3)),
                "accel": [0.0, 0.0, -9.81] + 0.02 * rng.standard_normal((n, 3)),
            }
        ],
    )
    return path


@pytest.fixture
def series(tmp_path):
    p = tmp_path / "s.npz"
    np.savez(p, gyro=np.random.default_rng(3).normal(0.0, 1e-3, 4000), fs=100.0, units="rad/s")
    return p


@pytest.fixture
def model_file(tmp_path):
    p = tmp_path / "wn.json"
    WhiteNoise.from_params(dt=0.01, sigma2=1e-6).save(p)
    return p


# ------------------------------------------------------------------ the cases of the issue


def test_correct_into_the_folder_holding_its_input(run_cli, tmp_path, small_log):
    d = tmp_path / "d"
    d.mkdir()
    log = d / "flight.bin"
    shutil.copy(small_log, log)
    (d / "notes.txt").write_text("mine")
    before = _tree(tmp_path)
    code, _, err = run_cli("correct", log, "-o", d, "--force", "--quiet")
    refused(code, err, "contains the input")
    assert _tree(tmp_path) == before


@pytest.mark.parametrize("spelling", ["same", "dotdot", "absolute", "symlink"])
def test_correct_onto_its_input(run_cli, tmp_path, small_log, spelling, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    shutil.copy(small_log, tmp_path / "f.bin")
    inp, out = (
        "f.bin",
        {
            "same": "f.bin",
            "dotdot": "sub/../f.bin",
            "absolute": str(tmp_path / "f.bin"),
            "symlink": "link.bin",
        }[spelling],
    )
    if spelling == "symlink":
        os.symlink("f.bin", tmp_path / "link.bin")
    before = _tree(tmp_path)
    code, _, err = run_cli("correct", inp, "-o", out, "--force", "--quiet")
    refused(code, err, "is the input")
    assert _tree(tmp_path) == before  # no folder in its place, no .old-f.bin-*


def test_fit_onto_its_input(run_cli, tmp_path, small_log, series):
    shutil.copy(small_log, tmp_path / "in.bin")
    before = _tree(tmp_path)
    code, _, err = run_cli("fit", tmp_path / "in.bin", "-o", tmp_path / "in.bin", "--force")
    refused(code, err, "is the input")
    code, _, err = run_cli("fit", series, "--method", "gm", "-o", series, "--force")
    refused(code, err, "is the input")
    assert _tree(tmp_path) == before


def test_export_channels_onto_its_input(run_cli, tmp_path, small_log):
    shutil.copy(small_log, tmp_path / "e.bin")
    before = _tree(tmp_path)
    code, _, err = run_cli(
        "export-channels", tmp_path / "e.bin", "-o", tmp_path / "e.bin", "--force"
    )
    refused(code, err, "is the input")
    assert _tree(tmp_path) == before


def test_allan_plot_onto_its_input(run_cli, tmp_path, series):
    before = _tree(tmp_path)
    code, _, err = run_cli("allan", series, "--plot", series, "--force")
    refused(code, err, "is the input")
    assert _tree(tmp_path) == before


def test_export_onto_its_model(run_cli, tmp_path, model_file):
    before = _tree(tmp_path)
    code, _, err = run_cli(
        "export", model_file, "--format", "ardupilot", "-o", model_file, "--force"
    )
    refused(code, err, "is the input")
    assert _tree(tmp_path) == before


def test_evaluate_plot_folder_holding_its_input(run_cli, tmp_path, series):
    d = tmp_path / "d"
    d.mkdir()
    inp = d / "in.npz"
    shutil.move(series, inp)
    (d / "other.txt").write_text("mine")
    before = _tree(tmp_path)
    code, _, err = run_cli(
        "evaluate", inp, "--method", "arima", "--origins", "5", "--plot", d, "--force"
    )
    refused(code, err, "contains the input")
    assert _tree(tmp_path) == before


def test_correct_several_logs_into_their_folder(run_cli, tmp_path, small_log):
    d = tmp_path / "d"
    d.mkdir()
    for name in ("a.bin", "b.bin"):
        shutil.copy(small_log, d / name)
    before = _tree(tmp_path)
    code, _, err = run_cli(
        "correct", d / "a.bin", d / "b.bin", "-o", d, "--workers", "1", "--quiet"
    )
    refused(code, err, "contains the input")
    assert _tree(tmp_path) == before


def test_correct_output_is_its_model_file(run_cli, tmp_path, small_log, model_file):
    before = _tree(tmp_path)
    code, _, err = run_cli(
        "correct", small_log, "--model", model_file, "-o", model_file, "--force", "--quiet"
    )
    refused(code, err, "is the input")
    assert _tree(tmp_path) == before


# ------------------------------------------------------------- --force and driftkf's marker


def test_force_replaces_only_a_folder_driftkf_wrote(run_cli, tmp_path, small_log):
    out = tmp_path / "out"
    code, _, err = run_cli("correct", small_log, "-o", out, "--no-plots", "--quiet")
    assert code == 0, err
    assert (out / MANIFEST_NAME).is_file()
    # a file driftkf did not write
    (out / "mine.txt").write_text("notes")
    before = _tree(tmp_path)
    code, _, err = run_cli("correct", small_log, "-o", out, "--no-plots", "--quiet", "--force")
    refused(code, err, "mine.txt", "did not write")
    assert _tree(tmp_path) == before
    (out / "mine.txt").unlink()
    # a file driftkf wrote, changed since
    with open(out / "summary.json", "a") as fh:
        fh.write("\n")
    before = _tree(tmp_path)
    code, _, err = run_cli("correct", small_log, "-o", out, "--no-plots", "--quiet", "--force")
    refused(code, err, "summary.json", "changed")
    assert _tree(tmp_path) == before
    # unchanged: replaced (and a log input next to the outputs is irrelevant here)
    out2 = tmp_path / "out2"
    assert run_cli("correct", small_log, "-o", out2, "--no-plots", "--quiet")[0] == 0
    (out2 / "corrected.csv").unlink()  # removing a driftkf file loses nothing
    code, _, err = run_cli("correct", small_log, "-o", out2, "--no-plots", "--quiet", "--force")
    assert code == 0, err
    assert (out2 / "corrected.csv").is_file()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith((".tmp-", ".old-"))]


@pytest.mark.parametrize("what", ["user folder", "file", "no manifest"])
def test_force_refuses_what_driftkf_did_not_write(run_cli, tmp_path, small_log, what):
    out = tmp_path / "out"
    if what == "file":
        out.write_bytes(b"precious")
    else:
        out.mkdir()
        (out / "thesis.tex").write_text("precious")
        if what == "no manifest":  # named like driftkf's outputs, but no marker
            (out / "thesis.tex").rename(out / "summary.json")
    before = _tree(tmp_path)
    code, _, err = run_cli("correct", small_log, "-o", out, "--quiet", "--force")
    refused(code, err, "--force" if what == "file" else "did not write")
    assert _tree(tmp_path) == before


def test_outputs_are_checked_before_any_computation(run_cli, tmp_path, small_log, monkeypatch):
    """The existing output is refused before the log is even read (no progress bar)."""
    import driftkf.correction

    def boom(*a, **k):
        raise AssertionError("correct_log ran before the output check")

    monkeypatch.setattr(driftkf.correction, "correct_log", boom)
    out = tmp_path / "out"
    out.mkdir()
    code, _, err = run_cli("correct", small_log, "-o", out)
    refused(code, err, "exists")
    (out / "x").write_text("x")
    code, _, err = run_cli("correct", small_log, "-o", out, "--force")
    refused(code, err, "did not write")


def test_api_write_correction_refuses_the_folder_of_its_input(tmp_path, small_log):
    from driftkf import correct_log, write_correction

    d = tmp_path / "d"
    d.mkdir()
    log = d / "flight.bin"
    shutil.copy(small_log, log)
    result = correct_log(log)
    before = _tree(tmp_path)
    with pytest.raises(UnsafeOutputError, match="contains the input"):
        write_correction(result, d, force=True, plots=False)
    assert _tree(tmp_path) == before


def test_check_output_rules(tmp_path):
    f = tmp_path / "f.bin"
    f.write_bytes(b"log")
    os.link(f, tmp_path / "hard.bin")
    with pytest.raises(UnsafeOutputError, match="is the input"):
        check_output(tmp_path / "hard.bin", inputs=[f], force=True)  # same file, other name
    with pytest.raises(UnsafeOutputError, match="contains the input"):
        check_output(tmp_path, inputs=[f], force=True, folder=True)
    with pytest.raises(OutputExistsError):
        check_output(f, force=False)
    assert check_output(tmp_path / "new" / "x.json", inputs=[f]) == str(tmp_path / "new" / "x.json")
    from driftkf import InputError

    with pytest.raises(InputError, match="is a file"):
        check_output(f / "x.json")
    d = tmp_path / "d"
    with atomic_dir(d) as tmp:
        os.mkdir(os.path.join(tmp, "sub"))
        open(os.path.join(tmp, "sub", "a"), "w").close()
    assert check_output(d, force=True, folder=True) == str(d)  # driftkf's own
    os.mkdir(d / "extra")
    with pytest.raises(UnsafeOutputError, match="folder extra"):
        check_output(d, force=True, folder=True)
    with pytest.raises(UnsafeOutputError, match="folder"):  # a folder by a file
        atomic_write_text(d, "x", force=True)
    os.rmdir(d / "extra")
    for damaged in ('{"format": "driftkf-output", "files": {}, "folders": [{}]}', "[", "{}"):
        (d / MANIFEST_NAME).write_text(damaged)
        with pytest.raises(UnsafeOutputError, match="damaged driftkf manifest"):
            check_output(d, force=True, folder=True)
    assert _sha(f) == hashlib.sha256(b"log").hexdigest()


def test_force_never_replaces_a_device_or_a_pipe(tmp_path):
    # renaming the finished file over /dev/stdout (a link to a device) replaced the link for
    # every later process of the machine; a named pipe would be replaced the same way
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    link = tmp_path / "stdout"
    os.symlink("/dev/null", link)
    for special in (fifo, link, "/dev/null"):
        with pytest.raises(UnsafeOutputError, match="not a regular file"):
            check_output(special, force=True)
    with pytest.raises(UnsafeOutputError, match="not a regular file"):
        atomic_write_text(link, "x", force=True)
    assert os.path.islink(link) and os.readlink(link) == "/dev/null"
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    dangling = tmp_path / "dangling"
    os.symlink(tmp_path / "nowhere", dangling)
    assert check_output(dangling, force=True) == str(dangling)  # only the link is at stake


# ------------------------------------------------------------- leftovers of a killed writer


def test_stale_temporaries_are_removed_but_not_live_ones_or_others(run_cli, tmp_path, small_log):
    import fcntl

    names = [
        ".tmp-out-abcd1234",
        ".old-out-zz99_x00",
        ".tmp-out-live0000",
        ".tmp-other-abcd1234",
        "tmp-out-abcd1234",
        ".tmp-out-short",
    ]
    os.mkdir(tmp_path / names[0])
    (tmp_path / names[0] / "corrected.csv").write_bytes(b"x" * 1000)
    for n in names[1:]:
        (tmp_path / n).write_bytes(b"x")
    live = os.open(tmp_path / ".tmp-out-live0000", os.O_RDONLY)
    fcntl.flock(live, fcntl.LOCK_EX)  # a writer that is still running
    try:
        code, _, err = run_cli(
            "correct", small_log, "-o", tmp_path / "out", "--no-plots", "--quiet"
        )
        assert code == 0, err
        left = sorted(p.name for p in tmp_path.iterdir())
    finally:
        os.close(live)
    assert left == sorted(["out", *names[2:]])
    assert remove_stale_temporaries(tmp_path / "out") == [".tmp-out-live0000"]  # now free


def test_a_run_killed_while_writing_leaves_nothing_after_the_next_run(tmp_path, small_log):
    """SIGKILL of a real ``driftkf correct`` while it writes; the next run cleans up."""
    env = dict(os.environ, PYTHONPATH=str(REPO / "src"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "driftkf", "correct", str(small_log), "-o", str(out), "--quiet"]

    def leftovers():
        return [p.name for p in tmp_path.iterdir() if p.name.startswith(".tmp-out-")]

    for _ in range(3):  # the write window is seconds; retry if the kill came too late
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 300
        while proc.poll() is None and time.monotonic() < deadline:
            if leftovers():
                proc.send_signal(signal.SIGKILL)
                break
            time.sleep(0.01)
        proc.wait()
        if proc.returncode == -signal.SIGKILL and not out.exists() and leftovers():
            break
        shutil.rmtree(out, ignore_errors=True)
    assert proc.returncode == -signal.SIGKILL and not out.exists(), "never killed it mid-write"
    assert leftovers()  # what the killed run left
    done = subprocess.run(cmd + ["--no-plots"], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
