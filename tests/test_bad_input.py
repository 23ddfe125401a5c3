"""Bad input across the subcommands: exit 2, one line, no traceback, nothing written
(issue 17, "Bad input"). Each case gave a traceback or was silently accepted before."""

import copy
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO
from driftkf import NoiseSum

S = ["--fs", "100", "--units", "rad/s"]
DEEP = 5000


@pytest.fixture(scope="module")
def fitted_sum():
    """A fitted white noise + Gauss-Markov sum, as driftkf fit writes it."""
    y = np.random.default_rng(5).normal(0.0, 1e-3, 4000)
    return NoiseSum(components="wn+gm").fit(y, fs=100.0).to_dict()


def _model(fitted_sum, change):
    d = copy.deepcopy(fitted_sum)
    change(d)
    return json.dumps(d)


def _set(d, key, value):
    d["fitted"][key] = value


def _scenario(line_from, line_to):
    text = (REPO / "scenarios" / "bench_still.toml").read_text()
    assert line_from in text
    return text.replace(line_from, line_to, 1)


def _scenario_runs(runs):
    """bench_still.toml with ``[estimation] runs = runs`` (set or replaced)."""
    text = (REPO / "scenarios" / "bench_still.toml").read_text()
    if re.search(r"^runs\s*=", text, flags=re.M):
        return re.sub(r"^runs\s*=.*$", f"runs = {runs}", text, count=1, flags=re.M)
    return _scenario("[estimation]", f"[estimation]\nruns = {runs}")


def _files(fitted_sum):
    """name -> bytes of every bad input file (None: written by the fixture)."""
    good = {"format": "driftkf-models", "version": 1, "models": {"IMU[0].GyrX": fitted_sum}}
    return {
        "latin1.csv": b"gyro\xe9\n1.0\n2.0\n3.0\n",
        "latin1.json": b'{"format": "driftkf-model", "kind": "\xe9"}',
        "latin1.toml": b'name = "\xe9t\xe9"\n',
        "empty.npy": b"",
        "empty.npz": b"",
        "deep.json": ("[" * DEEP + "]" * DEEP).encode(),
        "deep.toml": ("x = " + "[" * DEEP + "]" * DEEP + "\n").encode(),
        "deeptable.toml": ("x = " + "{a = " * DEEP + "1" + "}" * DEEP + "\n").encode(),
        "provenance.json": json.dumps(dict(good, provenance="x")).encode(),
        "no_terms.json": _model(
            fitted_sum,
            lambda d: (_set(d, "terms", []), _set(d, "components", []), _set(d, "end_state", [])),
        ).encode(),
        "dt0.json": _model(fitted_sum, lambda d: _set(d, "dt", 0)).encode(),
        "dt_negative.json": _model(fitted_sum, lambda d: _set(d, "dt", -0.01)).encode(),
        "end_state.json": _model(
            fitted_sum, lambda d: _set(d, "end_state", [1.0, 2.0, 3.0])
        ).encode(),
        "components.json": _model(
            fitted_sum, lambda d: _set(d, "components", ["random-walk", "gauss-markov"])
        ).encode(),
        "nested_sum.json": _model(
            fitted_sum, lambda d: _set(d, "terms", [copy.deepcopy(d)])
        ).encode(),
        "duration.toml": _scenario("duration = 7200.0", "duration = 1e9").encode(),
        "fs.toml": _scenario("fs = 10.0", "fs = 1e7").encode(),
        "runs.toml": _scenario_runs(100000000).encode(),
        "garbage.bin": b"this is not a log\n" * 50,
        "afile": b"a file, not a folder",
        "huge.npy": None,  # written with np.save below
        "good.npy": None,
    }


@pytest.fixture
def bad(tmp_path, fitted_sum):
    for name, data in _files(fitted_sum).items():
        if data is not None:
            (tmp_path / name).write_bytes(data)
    rng = np.random.default_rng(2)
    np.save(tmp_path / "huge.npy", rng.normal(size=4000) * 1e300)
    np.save(tmp_path / "good.npy", rng.normal(0.0, 1e-3, size=4000))
    return tmp_path


LOG = str(REPO / "logs" / "demo.bin")

# (case id, argv with {d} for the folder of the bad files, words the message must hold)
CASES = [
    ("describe-latin1-csv", ["describe", "{d}/latin1.csv", *S], "UTF-8"),
    ("describe-empty-npy", ["describe", "{d}/empty.npy", *S], "empty.npy"),
    ("describe-empty-npz", ["describe", "{d}/empty.npz", *S], "empty.npz"),
    ("describe-1e300", ["describe", "{d}/huge.npy", *S], "beyond"),
    ("allan-1e300", ["allan", "{d}/huge.npy", *S], "beyond"),
    ("allan-latin1-csv", ["allan", "{d}/latin1.csv", *S], "UTF-8"),
    ("allan-empty-npy", ["allan", "{d}/empty.npy", *S, "--plot", "{d}/out.png"], "empty.npy"),
    ("fit-1e300-gm", ["fit", "{d}/huge.npy", *S, "--method", "gm", "-o", "{d}/out.json"], "beyond"),
    (
        "fit-1e300-gmwm",
        ["fit", "{d}/huge.npy", *S, "--method", "gmwm", "-o", "{d}/out.json"],
        "beyond",
    ),
    (
        "fit-latin1-csv",
        ["fit", "{d}/latin1.csv", *S, "--method", "arima", "-o", "{d}/out.json"],
        "UTF-8",
    ),
    (
        "fit-empty-npz",
        ["fit", "{d}/empty.npz", *S, "--method", "arima", "-o", "{d}/out.json"],
        "empty.npz",
    ),
    (
        "fit-level-100",
        [
            "fit",
            "{d}/good.npy",
            *S,
            "--method",
            "wavelet-ar",
            "--level",
            "100",
            "-o",
            "{d}/out.json",
        ],
        "window",
    ),
    (
        "fit-level-100-no-window",
        [
            "fit",
            "{d}/good.npy",
            *S,
            "--method",
            "wavelet-ar",
            "--level",
            "100",
            "--window",
            "4000",
            "-o",
            "{d}/out.json",
        ],
        "level-100",
    ),
    (
        "fit-parent-is-a-file",
        ["fit", "{d}/good.npy", *S, "--method", "gm", "-o", "{d}/afile/out.json"],
        "is a file",
    ),
    ("evaluate-1e300", ["evaluate", "{d}/huge.npy", *S, "--plot", "{d}/figs"], "beyond"),
    ("evaluate-empty-npy", ["evaluate", "{d}/empty.npy", *S], "empty.npy"),
    (
        "evaluate-parent-is-a-file",
        ["evaluate", "{d}/good.npy", *S, "--plot", "{d}/afile/figs"],
        "is a file",
    ),
    ("export-latin1-json", ["export", "{d}/latin1.json", "--format", "ardupilot"], "UTF-8"),
    ("export-deep-json", ["export", "{d}/deep.json", "--format", "kalibr"], "nested"),
    (
        "export-no-terms",
        ["export", "{d}/no_terms.json", "--format", "ardupilot", "-o", "{d}/out.parm"],
        "at least one term",
    ),
    ("export-dt-0", ["export", "{d}/dt0.json", "--format", "px4"], "dt must be positive"),
    (
        "export-dt-negative",
        ["export", "{d}/dt_negative.json", "--format", "px4"],
        "dt must be positive",
    ),
    ("export-end-state-length", ["export", "{d}/end_state.json", "--format", "json"], "end_state"),
    (
        "export-mismatched-components",
        ["export", "{d}/components.json", "--format", "json"],
        "do not match",
    ),
    ("export-nested-sum", ["export", "{d}/nested_sum.json", "--format", "json"], "terms must be"),
    (
        "export-parent-is-a-file",
        ["export", "{d}/good.npy", "--format", "json", "-o", "{d}/afile/x.json"],
        "is a file",
    ),
    ("scenario-latin1-toml", ["scenario", "run", "{d}/latin1.toml"], "UTF-8"),
    ("scenario-deep-toml", ["scenario", "run", "{d}/deep.toml"], "nested"),
    ("scenario-deep-table-toml", ["scenario", "run", "{d}/deeptable.toml"], "nested"),
    ("scenario-duration-1e9", ["scenario", "run", "{d}/duration.toml"], "limit is"),
    ("scenario-fs-1e7", ["scenario", "run", "{d}/fs.toml"], "limit is"),
    ("scenario-runs-1e8", ["scenario", "run", "{d}/runs.toml"], "limit is 1000"),
    (
        "scenario-runs-option-1e8",
        ["scenario", "run", str(REPO / "scenarios" / "bench_still.toml"), "--runs", "100000000"],
        "limit is 1000",
    ),
    ("inspect-garbage", ["inspect", "{d}/garbage.bin"], "garbage.bin"),
    (
        "export-channels-parent-is-a-file",
        ["export-channels", LOG, "-o", "{d}/afile/x.csv"],
        "is a file",
    ),
    (
        "export-channels-garbage",
        ["export-channels", "{d}/garbage.bin", "-o", "{d}/x.csv"],
        "garbage.bin",
    ),
    (
        "correct-provenance-not-object",
        ["correct", LOG, "--model", "{d}/provenance.json", "-o", "{d}/out"],
        "provenance",
    ),
    ("correct-deep-json", ["correct", LOG, "--model", "{d}/deep.json", "-o", "{d}/out"], "nested"),
    (
        "correct-latin1-model",
        ["correct", LOG, "--model", "{d}/latin1.json", "-o", "{d}/out"],
        "UTF-8",
    ),
    (
        "correct-model-no-terms",
        ["correct", LOG, "--model", "{d}/no_terms.json", "-o", "{d}/out"],
        "at least one term",
    ),
    ("correct-parent-is-a-file", ["correct", LOG, "-o", "{d}/afile/out"], "is a file"),
    ("correct-many-parent-is-a-file", ["correct", LOG, LOG, "-o", "{d}/afile/out"], "is a file"),
    ("correct-many-output-is-a-file", ["correct", LOG, LOG, "-o", "{d}/afile"], "is a file"),
    ("validate-garbage", ["validate", "{d}/garbage.bin"], "garbage.bin"),
    ("validate-bad-horizons", ["validate", LOG, "--horizons", "10,x"], "horizons"),
    ("validate-deep-model", ["validate", LOG, "--model", "{d}/deep.json"], "nested"),
    ("validate-plot-parent-is-a-file", ["validate", LOG, "--plot", "{d}/afile/figs"], "is a file"),
    ("report-garbage", ["report", "{d}/garbage.bin", "-o", "{d}/r.html"], "garbage.bin"),
    ("report-parent-is-a-file", ["report", LOG, "-o", "{d}/afile/r.html"], "is a file"),
    (
        "report-latin1-model",
        ["report", LOG, "--model", "{d}/latin1.json", "-o", "{d}/r.html"],
        "UTF-8",
    ),
]


def _listing(root):
    return sorted(
        os.path.relpath(os.path.join(dp, n), root) for dp, ds, fs in os.walk(root) for n in ds + fs
    )


@pytest.mark.parametrize("argv,words", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(run_cli, bad, argv, words):
    before = _listing(bad)
    code, out, err = run_cli(*[a.format(d=bad) for a in argv])
    assert code == 2, (out, err)
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert words in err, err
    assert _listing(bad) == before  # no output, no temporary left behind


def test_table_covers_every_subcommand():
    from driftkf.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert {c[1][0] for c in CASES} == set(sub.choices)


def test_evaluate_origins_are_bounded_by_the_series(run_cli, bad):
    """--origins 1e9 used to allocate 7.45 GB; now at most one origin per forecastable step."""
    code, out, err = run_cli(
        "evaluate",
        bad / "good.npy",
        *S,
        "--method",
        "arima",
        "--order",
        "1,0,0",
        "--protocol",
        "causal",
        "--horizon",
        "5",
        "--origins",
        "1000000000",
        "--json",
    )
    assert code == 0, err
    rows = json.loads(out)["results"]
    n = 4000
    n_fit = n // 2
    possible = (n - 1 - 5) - (n_fit - 1) + 1
    assert rows and all(r["origins"] == possible for r in rows)


def _subprocess(*args, **kw):
    env = dict(os.environ, PYTHONPATH=str(REPO / "src"))
    return subprocess.Popen(
        [sys.executable, "-m", "driftkf", *map(str, args)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        **kw,
    )


def test_real_exit_code_of_a_bad_input(bad):
    proc = _subprocess("export", bad / "deep.json", "--format", "kalibr")
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 2, err
    assert len(err.decode().strip().splitlines()) == 1 and b"Traceback" not in err


def test_a_closed_pipe_ends_quietly():
    """``driftkf inspect --json LOG | head``: the reader is gone before the output."""
    proc = _subprocess("inspect", "--json", LOG)
    proc.stdout.close()  # as head does once it has its lines
    err = proc.stderr.read()
    proc.wait(timeout=120)
    assert err == b"", err.decode()
    assert proc.returncode == 141  # the shell's code for SIGPIPE: 128 + 13
