"""Fleet runs (driftkf.fleet): serial vs a real Dask LocalCluster, a killed worker, re-runs.

The Dask tests start a real ``distributed.LocalCluster`` (2 worker processes,
loopback only) and correct the real DataFlash logs of ``../shared/data/logs``
through it; every wait is bounded, and a module-wide faulthandler guard ends
the run with a traceback if something hangs anyway.
"""

import builtins
import csv
import faulthandler
import json
import os
import shutil
import signal
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from driftkf import fleet
from driftkf._errors import InputError

pytestmark = pytest.mark.real_data

#: Hard bound (s) on this whole module: a hang becomes a failure with a traceback.
MODULE_GUARD_S = 300
#: Bound (s) on one fleet run through the cluster.
RUN_TIMEOUT_S = 150


@pytest.fixture(scope="module", autouse=True)
def _hang_guard():
    faulthandler.dump_traceback_later(MODULE_GUARD_S, exit=True)
    yield
    faulthandler.cancel_dump_traceback_later()


def _bin_logs(real_data):
    logs = sorted(p for p in (real_data / "logs").iterdir() if p.suffix.lower() == ".bin")
    assert len(logs) >= 5, logs
    return logs


def _ok_logs(real_data):
    """Logs with a still segment (corrected); the others fail for want of one."""
    names = (
        "bruno_2021-12-08_15-42-00.bin",
        "bruno_00061-2021-11-21_18-03-38.bin",
        "ardusub_small.BIN",
    )
    return [real_data / "logs" / n for n in names]


def _files(outdir):
    return {p.name: p.read_bytes() for p in sorted(outdir.iterdir()) if p.is_file()}


def _without_seconds(rows):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


def _assert_same_outputs(report_a, report_b):
    assert report_a.names == report_b.names
    assert [o["status"] for o in report_a.outcomes] == [o["status"] for o in report_b.outcomes]
    assert [o.get("reason") for o in report_a.outcomes] == [
        o.get("reason") for o in report_b.outcomes
    ]
    for oa, ob in zip(report_a.outcomes, report_b.outcomes, strict=True):
        if oa["status"] != "ok":
            continue
        fa, fb = _files(_p(oa["outdir"])), _files(_p(ob["outdir"]))
        assert sorted(fa) == sorted(fb)
        for name in fa:
            if name == "summary.json":
                continue
            assert fa[name] == fb[name], f"{oa['input']}: {name} differs"
        # summary.json is the same except where it names the output folder (nowhere
        # today) -- compare it as data, exactly
        assert json.loads(fa["summary.json"]) == json.loads(fb["summary.json"])
    assert _without_seconds(report_a.rows) == _without_seconds(report_b.rows)


def _p(path):
    import pathlib

    return pathlib.Path(path)


def _leftovers(outdir):
    return [p.name for p in outdir.iterdir() if p.name.startswith((".tmp-", ".old-"))]


# ------------------------------------------------------------------------ names


def test_output_names_unique_when_stems_collide_and_independent_of_order(tmp_path):
    paths = [
        tmp_path / "a" / "flight.bin",
        tmp_path / "b" / "flight.bin",
        tmp_path / "c" / "sub.BIN",
        tmp_path / "c" / "sub.tlog",
        tmp_path / "solo.bin",
    ]
    names = fleet.output_names(paths)
    assert len(set(names)) == len(names)
    assert names[4] == "solo"
    for n, p in zip(names[:4], paths[:4], strict=True):
        assert n.startswith(p.stem + "-") and len(n) == len(p.stem) + 9
    rev = fleet.output_names(paths[::-1])
    assert rev[::-1] == names
    with pytest.raises(InputError, match="twice"):
        fleet.output_names([paths[0], paths[0]])


# -------------------------------------------------------------- serial reference run


@pytest.fixture(scope="module")
def serial_run(real_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    report = fleet.run_fleet(_bin_logs(real_data), out, workers=1, plots=False)
    return out, report


def test_serial_fleet_summary_matches_each_logs_summary(serial_run, real_data):
    out, report = serial_run
    assert report.backend == "serial"
    counts = report.counts()
    assert counts["ok"] >= 3 and counts["failed"] >= 1
    with open(out / fleet.FLEET_CSV, newline="") as fh:
        csv_rows = list(csv.DictReader(fh))
    table = json.loads((out / fleet.FLEET_JSON).read_text())
    assert table["format"] == "driftkf-fleet" and table["counts"] == counts
    assert len(csv_rows) == len(table["rows"])
    for o, name in zip(report.outcomes, report.names, strict=True):
        mine = [r for r in table["rows"] if r["output"] == name]
        mine_csv = [r for r in csv_rows if r["output"] == name]
        assert len(mine) == len(mine_csv) >= 1
        if o["status"] == "failed":
            assert len(mine) == 1 and mine[0]["reason"] and "\n" not in mine[0]["reason"]
            assert not (out / name).exists()
            continue
        s = json.loads((out / name / "summary.json").read_text())
        assert [r["channel"] for r in mine] == list(s["channels"])
        still_total = sum(b - a for a, b in s["still_segments"])
        for r, rc in zip(mine, mine_csv, strict=True):
            ch = r["channel"]
            assert r["status"] == rc["status"] == "ok"
            assert r["still_s"] == pytest.approx(still_total, rel=1e-12)
            assert r["model"] == s["models"]["models"][ch]["kind"]
            assert r["model_params"]
            st = s["in_sample"]["still"].get(ch)
            if st:
                assert r["residual_bias"] == st["corrected_mean"]
                assert float(rc["residual_bias"]) == st["corrected_mean"]  # repr round trip
                assert r["raw_bias"] == st["raw_mean"]
            if r["inter_imu_pair"]:
                key = f"{r['inter_imu_pair']}.{s['channels'][ch]['axis']}"
                m = s["in_sample"]["between_imus"][key]
                assert (r["inter_imu_before"], r["inter_imu_after"]) == (
                    m["raw_rms"],
                    m["corrected_rms"],
                )
            assert r["seconds"] > 0


# --------------------------------------------------------------------- idempotence


def test_rerun_skips_complete_force_redoes_and_temp_dirs_are_not_complete(real_data, tmp_path):
    logs = _ok_logs(real_data)[:2]
    out = tmp_path / "out"
    first = fleet.run_fleet(logs, out, workers=1, plots=False)
    assert [o["status"] for o in first.outcomes] == ["ok", "ok"]
    snapshot = {n: _files(out / n) for n in first.names}
    name = first.names[0]
    csv_path = out / name / "corrected.csv"
    inode = csv_path.stat().st_ino
    again = fleet.run_fleet(logs, out, workers=1, plots=False)
    assert [o["status"] for o in again.outcomes] == ["skipped", "skipped"]
    assert csv_path.stat().st_ino == inode  # untouched
    # the skipped rows still carry the metrics of the complete output
    assert _without_seconds(
        [dict(r, status="ok", reason="") for r in again.rows]
    ) == _without_seconds(first.rows)
    forced = fleet.run_fleet(logs, out, workers=1, plots=False, force=True)
    assert [o["status"] for o in forced.outcomes] == ["ok", "ok"]
    assert csv_path.stat().st_ino != inode
    assert {n: _files(out / n) for n in first.names} == snapshot

    # an interrupted task: its temporary folder (even holding a summary.json) is not the
    # output, the log is redone and the leftover removed
    complete = out / name
    fake_tmp = out / f".tmp-{name}-abcd_123"
    shutil.copytree(complete, fake_tmp)
    (fake_tmp / "corrected.csv").write_text("partial")
    shutil.rmtree(complete)
    redo = fleet.run_fleet(logs, out, workers=1, plots=False)
    assert [o["status"] for o in redo.outcomes] == ["ok", "skipped"]
    assert not fake_tmp.exists() and _leftovers(out) == []
    assert _files(complete) == snapshot[name]

    # a folder without its completion marker is not complete: refused without --force
    (complete / "summary.json").unlink()
    partial = fleet.run_fleet(logs, out, workers=1, plots=False)
    assert partial.outcomes[0]["status"] == "failed"
    assert "exists" in partial.outcomes[0]["reason"]
    assert partial.outcomes[1]["status"] == "skipped"


def test_cli_many_logs_rerun_reports_skipped(run_cli, real_data, tmp_path):
    logs = _ok_logs(real_data)[:2]
    out = tmp_path / "o"
    code, stdout, err = run_cli(
        "correct", *logs, "-o", out, "--workers", "1", "--no-plots", "--quiet"
    )
    assert code == 0, err
    code, stdout, err = run_cli("correct", *logs, "-o", out, "--workers", "1", "--no-plots")
    assert code == 0, err
    assert stdout.count("skipped (complete)") == 2
    assert "0 corrected, 2 skipped, 0 failed" in stdout
    assert (out / "fleet.csv").exists()


# ------------------------------------------------------------------- without Dask


def test_scheduler_without_dask_says_how_to_install(run_cli, monkeypatch, real_data, tmp_path):
    real_import = builtins.__import__

    def no_dask(name, *args, **kwargs):
        if name == "dask" or name.startswith("dask."):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    for mod in [m for m in sys.modules if m == "dask" or m.startswith(("dask.", "distributed"))]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setattr(builtins, "__import__", no_dask)
    logs = _ok_logs(real_data)[:2]
    out = tmp_path / "o"
    code, stdout, err = run_cli("correct", *logs, "-o", out, "--scheduler", "tcp://127.0.0.1:8786")
    assert code == 2
    assert err.count("\n") == 1 and "pip install 'driftkf[fleet]'" in err
    assert not out.exists()


def test_scheduler_and_workers_together_is_an_error(run_cli, real_data, tmp_path):
    logs = _ok_logs(real_data)[:2]
    code, _, err = run_cli(
        "correct",
        *logs,
        "-o",
        tmp_path / "o",
        "--workers",
        "2",
        "--scheduler",
        "tcp://127.0.0.1:8786",
    )
    assert code == 2 and "not both" in err


def test_unreachable_scheduler_is_one_clear_error(real_data, tmp_path):
    pytest.importorskip("dask.distributed")
    with pytest.raises(InputError, match="cannot connect to the Dask scheduler"):
        fleet.run_fleet(
            _ok_logs(real_data)[:1],
            tmp_path / "o",
            scheduler="tcp://127.0.0.1:9",
            connect_timeout=2,
        )


# ---------------------------------------------------------------- real LocalCluster


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("dask.distributed")
    import cloudpickle

    # the stall hook below runs on the workers: send this module's functions by value
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    # loopback only, HTTP endpoints included (on free ports: CI may run other clusters)
    cl = distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        worker_dashboard_address="127.0.0.1:0",
    )
    try:
        yield cl
    finally:
        cl.close(timeout=30)
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


def _run_bounded(fn, *args, **kwargs):
    with ThreadPoolExecutor(1) as ex:
        return ex.submit(fn, *args, **kwargs).result(timeout=RUN_TIMEOUT_S)


def test_local_cluster_results_equal_the_serial_run(cluster, serial_run, real_data, tmp_path):
    out = tmp_path / "dask"
    report = _run_bounded(
        fleet.run_fleet, _bin_logs(real_data), out, scheduler=cluster.scheduler_address, plots=False
    )
    assert report.backend == "dask"
    assert report.details["workers"] == 2
    _assert_same_outputs(serial_run[1], report)
    assert _leftovers(out) == []


def _install_stall(signal_dir):
    """On a worker: the first write of a corrected.csv stalls after writing it."""
    import driftkf.correction._outputs as co

    real = co.write_csv

    def stalled(path, result, *tables):
        real(path, result, *tables)
        try:
            fd = os.open(os.path.join(signal_dir, "claim"), os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return
        os.write(fd, f"{os.getpid()}\n{path}\n".encode())
        os.close(fd)
        time.sleep(RUN_TIMEOUT_S)

    co._real_write_csv = real
    co.write_csv = stalled


def _uninstall_stall():
    import driftkf.correction._outputs as co

    co.write_csv = getattr(co, "_real_write_csv", co.write_csv)


def _wait_for_claim(claim, deadline):
    while time.monotonic() < deadline:
        if claim.exists():
            lines = claim.read_text().splitlines()
            if len(lines) == 2:
                return int(lines[0]), _p(lines[1])
        time.sleep(0.05)
    raise AssertionError("no task reached the stall point in time")


def test_worker_killed_mid_task_is_retried_nothing_lost_or_duplicated(
    cluster, serial_run, real_data, tmp_path
):
    from dask.distributed import Client

    signals = tmp_path / "signals"
    signals.mkdir()
    out = tmp_path / "dask-kill"
    with Client(cluster.scheduler_address, timeout=30) as client:
        before = set(client.run(os.getpid).values())
        client.run(_install_stall, str(signals))
        try:
            with ThreadPoolExecutor(1) as ex:
                fut = ex.submit(
                    fleet.run_fleet,
                    _bin_logs(real_data),
                    out,
                    scheduler=cluster.scheduler_address,
                    plots=False,
                )
                pid, partial_csv = _wait_for_claim(
                    signals / "claim", time.monotonic() + RUN_TIMEOUT_S
                )
                assert pid in before
                # the task is in the middle of its output: a temporary folder with a
                # corrected.csv and no completion marker yet
                tmpdir = partial_csv.parent
                assert tmpdir.name.startswith(".tmp-") and partial_csv.exists()
                assert not (tmpdir / "summary.json").exists()
                os.kill(pid, signal.SIGKILL)
                report = fut.result(timeout=RUN_TIMEOUT_S)
        finally:
            client.run(_uninstall_stall)
        after = set(client.run(os.getpid).values())
    assert pid not in after  # the worker really died (and its nanny started a new one)
    assert all(
        o["status"] != "failed" or "no still segment" in o["reason"] for o in report.outcomes
    )
    _assert_same_outputs(serial_run[1], report)
    assert not tmpdir.exists() and _leftovers(out) == []
    # exactly one folder per corrected log, nothing else
    expected = {
        n for o, n in zip(report.outcomes, report.names, strict=True) if o["status"] == "ok"
    }
    assert {p.name for p in out.iterdir() if p.is_dir()} == expected


def test_local_processes_equal_serial_and_get_one_blas_thread(
    serial_run, real_data, tmp_path, monkeypatch
):
    for k in fleet._BLAS_THREAD_VARS:
        monkeypatch.delenv(k, raising=False)
    out = tmp_path / "procs"
    report = _run_bounded(fleet.run_fleet, _bin_logs(real_data), out, workers=2, plots=False)
    assert report.backend == "processes" and report.details == {"workers": 2, "resubmitted": 0}
    _assert_same_outputs(serial_run[1], report)
    assert not any(k in os.environ for k in fleet._BLAS_THREAD_VARS)  # restored
    with fleet._single_threaded_blas():
        import subprocess

        code = "import os; print(os.environ['OMP_NUM_THREADS'])"
        got = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout.strip()
    assert got == "1"


def test_cli_scheduler_runs_on_the_cluster_and_shared_stems_get_distinct_folders(
    run_cli, cluster, real_data, tmp_path
):
    src = _ok_logs(real_data)[0]
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    os.symlink(src, tmp_path / "a" / "flight.bin")
    os.symlink(src, tmp_path / "b" / "flight.bin")
    out = tmp_path / "o"
    code, stdout, err = run_cli(
        "correct",
        tmp_path / "a" / "flight.bin",
        tmp_path / "b" / "flight.bin",
        "-o",
        out,
        "--no-plots",
        "--scheduler",
        cluster.scheduler_address,
    )
    assert code == 0, err
    names = fleet.output_names([tmp_path / "a" / "flight.bin", tmp_path / "b" / "flight.bin"])
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == sorted(names)
    a, b = (_files(out / n) for n in names)
    assert a["corrected.csv"] == b["corrected.csv"]  # same content, two logs, two folders
    table = json.loads((out / "fleet.json").read_text())
    assert table["backend"]["name"] == "dask" and table["counts"]["ok"] == 2
    assert "2 corrected, 0 skipped, 0 failed of 2 logs (dask" in stdout
