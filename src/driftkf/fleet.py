"""Correcting many logs: one task per log, serial, local processes or a Dask cluster.

:func:`run_fleet` corrects every log into its own sub-folder ``OUT/<name>/``
(see :func:`output_names`) and writes a fleet summary ``OUT/fleet.csv`` and
``OUT/fleet.json`` (one row per log and gyro channel). The same per-log
function, :func:`correct_one`, runs on every backend:

``serial``
    In this process, one log after the other (``workers=1``).
``processes``
    ``workers`` spawned processes on this machine (the default for several
    logs; :mod:`driftkf._procpool`), one log at a time each. A worker that
    dies costs only the log it was running, resubmitted once; workers die
    with the parent (never orphans).
``dask``
    A Dask distributed cluster (``scheduler="tcp://host:8786"``): one
    :meth:`distributed.Client.submit` per log, with a deterministic task key
    and ``retries``. Only the log path, its output folder and the options
    travel to the workers, never the data: the workers must see the same
    filesystem (same paths) as the client. Dask is an optional dependency
    (``pip install 'driftkf[fleet]'``).

Safe to re-run
--------------
Each log's folder is written into a temporary folder ``OUT/.tmp-<name>-*``
renamed to ``OUT/<name>`` when complete (:func:`driftkf._output.atomic_dir`);
``summary.json`` is the last file written in it, so a folder holding a
``summary.json`` for the same input (path and SHA-256) is complete and is
skipped unless ``force``. A task killed half-way leaves only a temporary
folder, which is never taken for a complete one and is removed by the next
task for that log. Re-running a task (a Dask retry after a lost worker, or a
second run) writes the same bytes to the same name, so nothing is lost or
duplicated.

A log that fails (unreadable, no still segment, ...) gets a ``failed`` row
with the one-line reason; it never stops the others.

Interrupted (Ctrl-C, or SIGTERM while :func:`run_fleet` runs in the main thread), a run
stops the work at once (local workers are terminated, pending Dask tasks cancelled),
writes ``fleet.csv`` and ``fleet.json`` for the logs that finished (``fleet.json`` says
``"interrupted": true`` and by what) and raises :class:`FleetInterrupted` (the command line
exits 130 on Ctrl-C, 143 on SIGTERM).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import os
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass, field

from tqdm import tqdm

from ._errors import DriftKFError, InputError
from ._output import (
    atomic_write_text,
    json_ready,
    refuse_input_overlap,
    remove_stale_temporaries,
    sha256_file,
)
from ._procpool import Interrupted, run_tasks
from .correction import correct_log, write_correction

__all__ = [
    "run_fleet",
    "correct_one",
    "correct_logs",
    "output_names",
    "task_key",
    "FleetReport",
    "FleetInterrupted",
    "check_scheduler_address",
    "FLEET_CSV",
    "FLEET_JSON",
    "FLEET_COLUMNS",
    "BACKENDS",
    "DASK_INSTALL_HINT",
]

FLEET_CSV: str = "fleet.csv"
FLEET_JSON: str = "fleet.json"
BACKENDS: tuple[str, ...] = ("serial", "processes", "dask")

#: The completion marker: written last inside each log's (temporary) folder.
COMPLETE_MARKER = "summary.json"

DASK_INSTALL_HINT = (
    "--scheduler needs Dask distributed, which is not installed: pip install 'driftkf[fleet]'"
)

#: Columns of ``fleet.csv`` (and keys of each row of ``fleet.json``).
FLEET_COLUMNS: tuple[str, ...] = (
    "log",
    "output",
    "status",
    "reason",
    "channel",
    "mode",
    "still_s",
    "model",
    "model_params",
    "raw_bias",
    "residual_bias",
    "inter_imu_pair",
    "inter_imu_before",
    "inter_imu_after",
    "seconds",
)

# ------------------------------------------------------------------------------ names


def _short_hash(text, n=8):
    return hashlib.sha1(text.encode("utf-8")).hexdigest()[:n]


def output_names(paths: Sequence[str | os.PathLike]) -> list[str]:
    """One output sub-folder name per log, unique within the batch.

    The name is the log's base name without extension (``flight.bin`` ->
    ``flight``). When several logs share that name (ignoring case, since some
    filesystems do: ``a/flight.bin`` and ``b/flight.bin``, or ``x.BIN`` and
    ``x.tlog``) each of them gets ``<stem>-<8 hex digits of the SHA-1 of its
    absolute path>`` instead, which does not depend on the order of the logs.
    """
    stems = [os.path.splitext(os.path.basename(os.fspath(p)))[0] or "log" for p in paths]
    count: dict[str, int] = {}
    for s in stems:
        count[s.casefold()] = count.get(s.casefold(), 0) + 1
    names = []
    for p, s in zip(paths, stems, strict=True):
        if count[s.casefold()] > 1:
            s = f"{s}-{_short_hash(os.path.abspath(os.fspath(p)))}"
        names.append(s)
    if len({n.casefold() for n in names}) != len(names):
        raise InputError(
            "the same log is given twice: "
            + ", ".join(sorted({n for n in names if names.count(n) > 1}))
        )
    return names


def _options_token(options):
    """Stable text of the options for task keys (model sets by their content)."""

    def default(obj):
        to_dict = getattr(obj, "to_dict", None)
        if to_dict is not None:
            return to_dict()
        return repr(obj)

    return json.dumps(options, sort_keys=True, default=default)


def task_key(path: str | os.PathLike, outdir: str | os.PathLike, options: dict) -> str:
    """Deterministic Dask key of one log's task.

    The same log, output folder and options give the same key, so a task
    submitted twice is computed once, and a re-run is the same task.
    """
    name = os.path.basename(outdir)
    digest = _short_hash(
        os.path.abspath(path) + "\0" + os.path.abspath(outdir) + "\0" + _options_token(options), 16
    )
    return f"driftkf-correct-{name}-{digest}"


# ------------------------------------------------------------------- one log, one task


def _read_complete_summary(outdir, path, digest):
    """The summary of a complete output of ``path`` in ``outdir``, else None.

    Complete means ``summary.json`` (written last) is there, parses, and names
    the same input with the same SHA-256.
    """
    marker = os.path.join(outdir, COMPLETE_MARKER)
    try:
        with open(marker, encoding="utf-8") as fh:
            summary = json.load(fh)
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict):
        return None
    if summary.get("input") != os.path.abspath(path) or summary.get("sha256") != digest:
        return None
    return summary


def correct_one(path: str | os.PathLike, outdir: str | os.PathLike, options: dict) -> dict:
    """Correct one log into ``outdir``: the task every backend runs.

    Parameters
    ----------
    path : str
        The log (read only).
    outdir : str
        Its output folder (``OUT/<name>``).
    options : dict
        ``force`` and ``plots`` (bool), and the keyword arguments of
        :func:`driftkf.correct_log` (``models``, ``fit``, ``average``,
        ``reference``, ``causal``).

    Returns
    -------
    dict
        JSON-ready outcome: ``input``, ``outdir``, ``status`` (``ok``,
        ``skipped`` or ``failed``), ``ok``, ``reason`` (one line, for
        ``failed``; also under ``error``), ``seconds``, ``summary`` (the
        log's ``summary.json`` content, for ``ok`` and ``skipped``). Never
        raises for a bad log.
    """
    start = time.perf_counter()
    opts = dict(options)
    force = bool(opts.pop("force", False))
    plots = bool(opts.pop("plots", True))
    outcome = {"input": os.fspath(path), "outdir": os.fspath(outdir)}
    try:
        remove_stale_temporaries(outdir)
        if not force and os.path.isdir(outdir):
            summary = _read_complete_summary(outdir, path, sha256_file(path))
            if summary is not None:
                return _finish(
                    outcome,
                    "skipped",
                    start,
                    summary=summary,
                    reason="complete output exists (use --force to redo it)",
                )
        result = correct_log(path, progress=False, **opts)
        write_correction(result, outdir, force=force, plots=plots)
        with open(os.path.join(outdir, COMPLETE_MARKER), encoding="utf-8") as fh:
            summary = json.load(fh)
        return _finish(outcome, "ok", start, summary=summary)
    except (DriftKFError, OSError) as exc:
        return _finish(outcome, "failed", start, reason=_one_line(exc))
    except Exception as exc:  # a bug in driftkf: report it, keep the other logs going
        return _finish(
            outcome,
            "failed",
            start,
            reason="internal error " + _one_line(exc),
            traceback=traceback.format_exc(),
        )


def _one_line(exc):
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def _finish(outcome, status, start, *, summary=None, reason="", **extra):
    outcome.update(
        status=status,
        ok=status != "failed",
        reason=reason,
        seconds=time.perf_counter() - start,
        **extra,
    )
    if status == "failed":
        outcome["error"] = reason
    if summary is not None:
        outcome["summary"] = summary
        outcome["mode"] = summary.get("mode")
    return outcome


# ------------------------------------------------------------------------- summary rows


def _total_still(segments):
    return float(sum(max(0.0, b - a) for a, b in segments or ()))


def _model_params(model):
    """``name=value`` pairs of a fitted model dict's parameters (GMWM terms, or scalars)."""
    fitted = model.get("fitted", {}) if isinstance(model, dict) else {}
    gmwm = fitted.get("gmwm")
    pairs = []
    if isinstance(gmwm, dict) and gmwm.get("components"):
        # a model file without "params" lists no parameters (not an error here)
        for comp, params in zip(gmwm["components"], gmwm.get("params", []), strict=False):
            pairs += [(f"{comp}.{k}", v) for k, v in params.items()]
    else:
        skip = {"dt", "fs_in", "n_fit", "level_var", "end_state"}
        for k, v in fitted.items():
            if k in skip:
                continue
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                pairs.append((k, v))
            elif (
                isinstance(v, list)
                and 0 < len(v) <= 8
                and all(isinstance(x, (int, float)) for x in v)
            ):
                pairs.append((k, "[" + " ".join(_num(x) for x in v) + "]"))
    return "; ".join(f"{k}={_num(v) if not isinstance(v, str) else v}" for k, v in pairs)


def _num(x):
    if x is None:
        return ""
    if isinstance(x, float):
        return repr(x) if math.isfinite(x) else ""
    return str(x)


def _inter_imu(between, imu, axis):
    for key, m in (between or {}).items():
        pair, _, ax = key.rpartition(".")
        if ax == axis and imu in pair.split("-"):
            return pair, m.get("raw_rms"), m.get("corrected_rms")
    return "", None, None


def outcome_rows(outcome, name):
    """Fleet summary rows of one log outcome (one per channel; one row if it failed)."""
    base = {c: None for c in FLEET_COLUMNS}
    base.update(
        log=outcome["input"],
        output=name,
        status=outcome["status"],
        reason=outcome.get("reason", ""),
        seconds=round(outcome["seconds"], 6),
    )
    summary = outcome.get("summary")
    if not summary:
        return [dict(base, channel="")]
    metrics = summary.get("in_sample") or summary.get("metrics", {})
    models = summary.get("models", {}).get("models", {})
    rows = []
    for ch, info in summary.get("channels", {}).items():
        model = models.get(ch) or models.get("*") or {}
        still = metrics.get("still", {}).get(ch, {})
        pair, before, after = _inter_imu(
            metrics.get("between_imus"), info.get("imu"), info.get("axis")
        )
        rows.append(
            dict(
                base,
                channel=ch,
                mode=summary.get("mode"),
                still_s=_total_still(summary.get("still_segments")),
                model=model.get("kind"),
                model_params=_model_params(model),
                raw_bias=still.get("raw_mean"),
                residual_bias=still.get("corrected_mean"),
                inter_imu_pair=pair,
                inter_imu_before=before,
                inter_imu_after=after,
            )
        )
    return rows or [dict(base, channel="")]


def _csv_text(rows):
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=FLEET_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow(
            {
                k: (_num(v) if isinstance(v, float) else ("" if v is None else v))
                for k, v in r.items()
            }
        )
    return buf.getvalue()


@dataclass
class FleetReport:
    """What :func:`run_fleet` did.

    Attributes
    ----------
    outdir : str
    backend : str
        ``serial``, ``processes`` or ``dask``.
    outcomes : list of dict
        One per log, in input order (see :func:`correct_one`).
    names : list of str
        Output sub-folder name of each log.
    seconds : float
        Wall time of the whole run.
    details : dict
        The backend's settings (``workers``, ``scheduler``...); local
        processes add ``resubmitted``, the logs resubmitted after their
        worker died.
    interrupted : bool
        The run was interrupted: ``outcomes`` hold only the logs that
        finished, and ``unfinished`` the others (as given).
    interrupted_by : str or None
        What interrupted it: ``"SIGTERM"``, or ``"KeyboardInterrupt"``
        (Ctrl-C); None when it was not.
    """

    outdir: str
    backend: str
    outcomes: list
    names: list
    seconds: float = 0.0
    details: dict = field(default_factory=dict)
    interrupted: bool = False
    unfinished: list = field(default_factory=list)
    interrupted_by: str | None = None

    @property
    def rows(self) -> list[dict]:
        return [
            r for o, n in zip(self.outcomes, self.names, strict=True) for r in outcome_rows(o, n)
        ]

    def counts(self) -> dict:
        c = {"ok": 0, "skipped": 0, "failed": 0}
        for o in self.outcomes:
            c[o["status"]] += 1
        return c

    def to_dict(self) -> dict:
        return json_ready(
            {
                "format": "driftkf-fleet",
                "version": 1,
                "output": os.path.abspath(self.outdir),
                "backend": dict(self.details, name=self.backend),
                "seconds": self.seconds,
                "counts": self.counts(),
                "interrupted": self.interrupted,
                "interrupted_by": self.interrupted_by,
                "unfinished": list(self.unfinished),
                "logs": [
                    {
                        "log": o["input"],
                        "output": n,
                        "status": o["status"],
                        "reason": o.get("reason", ""),
                        "mode": o.get("mode"),
                        "seconds": o["seconds"],
                        "attempts": o.get("attempts"),
                    }
                    for o, n in zip(self.outcomes, self.names, strict=True)
                ],
                "columns": list(FLEET_COLUMNS),
                "rows": self.rows,
            }
        )

    def write(self) -> None:
        """Write ``fleet.csv`` and ``fleet.json`` into ``outdir`` (atomically, replacing)."""
        atomic_write_text(os.path.join(self.outdir, FLEET_CSV), _csv_text(self.rows), force=True)
        atomic_write_text(
            os.path.join(self.outdir, FLEET_JSON),
            json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n",
            force=True,
        )


# ---------------------------------------------------------------------------- backends


def _lost(path, outdir, why):
    return _finish(
        {"input": path, "outdir": outdir},
        "failed",
        time.perf_counter(),
        reason=f"worker lost: {why}",
    )


class _Stopped(KeyboardInterrupt):
    """A backend was interrupted: ``outcomes`` (None where unfinished), ``running`` (indices
    of the logs whose half-written temporaries may be removed), ``details``."""

    def __init__(self, outcomes, running, details):
        super().__init__("interrupted")
        self.outcomes, self.running, self.details = outcomes, running, details


class FleetInterrupted(KeyboardInterrupt):
    """:func:`run_fleet` was interrupted (Ctrl-C or SIGTERM, ``report.interrupted_by``);
    ``report`` holds the logs that finished (also written to ``fleet.csv`` / ``fleet.json``)."""

    def __init__(self, report: FleetReport, written: bool = True) -> None:
        self.report = report
        done, todo = len(report.outcomes), len(report.unfinished)
        where = f", listed in {os.path.join(report.outdir, FLEET_CSV)}" if written else ""
        how = "terminated (SIGTERM)" if report.interrupted_by == "SIGTERM" else "interrupted"
        super().__init__(
            f"{how}: {done} of {done + todo} logs finished{where}; run "
            f"again for the {todo} others (complete outputs are skipped)"
        )

    def __str__(self) -> str:
        return self.args[0]


class _Terminated(KeyboardInterrupt):
    """SIGTERM during a run: it stops the run as Ctrl-C does (:func:`_sigterm_stops`)."""


@dataclass
class _SigtermWatch:
    """``armed``: a SIGTERM raises :class:`_Terminated`; ``received``: one did."""

    armed: bool = True
    received: bool = False


@contextlib.contextmanager
def _sigterm_stops():
    """While the block runs, SIGTERM raises :class:`_Terminated` in the main thread, so that
    a run stopped by a supervisor (``kill``, systemd, a batch scheduler) stops its workers
    and writes the summary of what finished, as on Ctrl-C, instead of dying without one.

    After the first SIGTERM, or once the watch is disarmed (the work is over and the summary
    being written), SIGTERM is ignored until the block ends: the stop and the summary are not
    cut half-way (SIGKILL still ends the process). Outside the main thread, where Python
    cannot take signals, nothing changes. The previous handler is restored at the end.
    """
    watch = _SigtermWatch()
    if threading.current_thread() is not threading.main_thread():
        yield watch
        return
    owner = os.getpid()

    def on_sigterm(signum, frame):
        if os.getpid() != owner:
            # a process forked during the run (the per-sensor pool of a big log) inherits
            # this handler: there SIGTERM is its parent's stop, and ends it as by default
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            os.kill(os.getpid(), signal.SIGTERM)
            return
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if watch.armed:
            watch.armed, watch.received = False, True
            raise _Terminated("SIGTERM")

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        yield watch
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run_serial(jobs, options, tick):
    out = [None] * len(jobs)
    for i, (path, outdir) in enumerate(jobs):
        try:
            out[i] = dict(correct_one(path, outdir, options), attempts=1)
        except KeyboardInterrupt:
            raise _Stopped(out, [i], {}) from None
        tick()
    return out, {}


#: Thread-pool variables of the BLAS/OpenMP libraries numpy and scipy load.
_BLAS_THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


@contextlib.contextmanager
def _single_threaded_blas():
    """Processes spawned inside get one BLAS thread each (unless the user set the variables).

    N worker processes each running a BLAS thread per core oversubscribe the
    machine: on 2 busy cores a log took 1.5 times longer with the default
    threads. Dask's nanny does the same for its workers. The parent's
    environment is restored on exit.
    """
    saved = {k: os.environ.get(k) for k in _BLAS_THREAD_VARS}
    for k, v in saved.items():
        if v is None:
            os.environ[k] = "1"
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)


def _run_processes(jobs, options, workers, tick, task=None):
    """Local worker processes (:mod:`driftkf._procpool`): a worker that dies costs the log
    it was running, which is resubmitted once; the logs not started go on. ``task`` stands
    in for :func:`correct_one` (same arguments and outcome; the tests use it)."""
    task = task or correct_one
    details = {"workers": workers}

    def outcome(i, o):
        path, outdir = jobs[i]
        if o.done and o.error:  # correct_one does not raise: a bug, reported per log
            last = o.error.strip().splitlines()[-1] if o.error.strip() else "error"
            return _finish(
                {"input": path, "outdir": outdir},
                "failed",
                time.perf_counter(),
                reason="internal error " + last,
                traceback=o.error,
                attempts=o.attempts,
            )
        if o.done:
            return dict(o.value, attempts=o.attempts)
        if o.lost:
            return dict(_lost(path, outdir, o.lost), attempts=o.attempts)
        return None

    with _single_threaded_blas():
        try:
            results = run_tasks(
                task,
                [(p, d, options) for p, d in jobs],
                workers,
                resubmit=1,
                on_finish=lambda i, o: tick(),
            )
        except Interrupted as stop:
            out = [outcome(i, o) for i, o in enumerate(stop.outcomes)]
            details["resubmitted"] = sum(o.attempts > 1 for o in stop.outcomes)
            raise _Stopped(out, stop.running, details) from None
    details["resubmitted"] = sum(o.attempts > 1 for o in results)
    return [outcome(i, o) for i, o in enumerate(results)], details


def import_distributed():
    """``dask.distributed``, or InputError with the install command when it is missing."""
    try:
        import dask.distributed as distributed
    except ImportError:
        raise InputError(DASK_INSTALL_HINT) from None
    return distributed


#: Dask protocols whose address is ``host:port``.
_HOST_PORT_SCHEMES = ("tcp", "tls", "ws", "wss")


def check_scheduler_address(address: str) -> None:
    """Refuse a Dask scheduler address that cannot work, before waiting on it.

    Raises
    ------
    InputError
        Not ``protocol://host:port`` (``tcp://`` is assumed when no protocol is
        given, as Dask does), an unknown protocol, or a host that does not resolve.
    """
    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port
    from distributed.comm.registry import get_backend

    text = f"--scheduler {address!r} is not a Dask scheduler address (tcp://host:8786)"
    if not isinstance(address, str) or not address.strip():
        raise InputError(text)
    try:
        scheme, location = parse_address(address)
        get_backend(scheme)
        if scheme not in _HOST_PORT_SCHEMES:
            return
        host, port = parse_host_port(location)
    except (ValueError, TypeError) as exc:
        raise InputError(f"{text}: {_one_line(exc)}") from None
    if not 0 < int(port) < 65536 or any(c.isspace() for c in host):
        raise InputError(text)
    try:
        socket.getaddrinfo(host or None, int(port), type=socket.SOCK_STREAM)
    except OSError as exc:
        raise InputError(
            f"--scheduler {address!r}: cannot resolve host {host!r}: {exc.strerror or exc}"
        ) from None


def _connect(scheduler, timeout):
    """A Dask client on ``scheduler`` (checked already), or InputError (unreachable)."""
    distributed = import_distributed()
    try:
        return distributed.Client(scheduler, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(
            f"cannot connect to the Dask scheduler at {scheduler}: {_one_line(exc)}"
        ) from None


def _run_dask(jobs, options, client, scheduler, retries, tick):
    distributed = import_distributed()
    out = [None] * len(jobs)
    futures = {}
    try:
        threads = client.nthreads()
        details = {
            "scheduler": scheduler,
            "retries": retries,
            "workers": len(threads),
            "threads_per_worker": sorted(set(threads.values())),
        }
        # pure=False: a correction writes files, it is not a value Dask may cache
        # or deduplicate by content; the explicit key makes re-submissions the same task.
        futures = {
            client.submit(
                correct_one, p, d, options, key=task_key(p, d, options), pure=False, retries=retries
            ): i
            for i, (p, d) in enumerate(jobs)
        }
        for fut in distributed.as_completed(list(futures), loop=client.loop):
            i = futures[fut]
            try:
                out[i] = fut.result()
            except Exception as exc:  # KilledWorker after too many lost workers, cancelled
                out[i] = _lost(*jobs[i], _one_line(exc))
            tick()
    except KeyboardInterrupt:
        # Pending tasks are cancelled; a task already running on a worker finishes there
        # (Dask cannot stop it), so its temporary folder is left to it.
        with contextlib.suppress(Exception):
            client.cancel(list(futures), force=True)
        raise _Stopped(out, [], details) from None
    finally:
        client.close()
    return out, details


def _check_output_folder(outdir):
    """OUT/ is a folder or can be made one: refuse before anything is created."""
    path = os.path.abspath(outdir)
    if os.path.lexists(path) and not os.path.isdir(path):
        raise InputError(f"{outdir} is a file, not a folder; several logs need an output folder")
    parent = path
    while not os.path.lexists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent):
        raise InputError(
            f"cannot create the output folder {outdir}: {parent} is a file, not a folder"
        )
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(
            f"cannot create or write the output folder {outdir}: {parent} is not writable"
        )


def run_fleet(
    paths: Sequence[str | os.PathLike],
    outdir: str | os.PathLike,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    force: bool = False,
    plots: bool = True,
    progress: bool = False,
    retries: int = 2,
    connect_timeout: float = 30,
    write_summary: bool = True,
    **correct_kwargs,
) -> FleetReport:
    """Correct many logs, one sub-folder of ``outdir`` each, and summarise them.

    Parameters
    ----------
    paths : sequence of str or path-like
        The logs (never modified).
    outdir : str or path-like
        Created if needed. Each log goes to ``outdir/<name>``
        (:func:`output_names`); ``fleet.csv`` and ``fleet.json`` are
        (re)written at the end.
    workers : int, optional
        Local processes; 1 runs in this process (serial). Default
        ``min(len(paths), os.cpu_count())``. Not with ``scheduler``.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``): run the tasks on
        that cluster. Needs ``pip install 'driftkf[fleet]'``.
    force : bool
        Redo logs whose output is complete (default: skip them).
    plots : bool
        Write the PNG plots of each log.
    progress : bool
        A progress bar over logs on stderr.
    retries : int
        Dask: times a task that raised is resubmitted. A task whose worker
        died is rescheduled by the scheduler itself (up to its
        ``distributed.scheduler.allowed-failures``, 3 by default).
    connect_timeout : float
        Seconds to wait for the Dask scheduler.
    write_summary : bool
        Write ``fleet.csv`` / ``fleet.json``.
    **correct_kwargs
        Passed to :func:`driftkf.correct_log` on the workers (``models``,
        ``fit``, ``average``, ``reference``, ``causal``).

    Returns
    -------
    FleetReport

    Raises
    ------
    InputError
        Bad arguments (a log given twice, an output folder that cannot be
        one), Dask missing, or the scheduler address bad or unreachable: all
        checked before ``outdir`` is created. A bad log never raises: it
        gets a ``failed`` row.
    UnsafeOutputError
        A log lies inside ``outdir`` (where the run writes, and replaces
        folders with ``force``), checked before ``outdir`` is created.
    FleetInterrupted
        On Ctrl-C (a ``KeyboardInterrupt``), or SIGTERM when called from
        the main thread, once the work is stopped and the summary of the
        logs that finished is written; its ``report`` is that summary.
    """
    paths = [os.fspath(p) for p in paths]
    if not paths:
        raise InputError("no log to correct")
    if scheduler is not None and workers is not None:
        raise InputError("give --workers (local processes) or --scheduler (Dask), not both")
    if workers is not None and int(workers) < 1:
        raise InputError("--workers must be at least 1")
    if scheduler is not None:
        import_distributed()  # fail before touching anything
        check_scheduler_address(scheduler)
    # Everything that can be refused is refused before OUT/ is created.
    outdir = os.fspath(outdir)
    names = output_names(paths)
    _check_output_folder(outdir)
    jobs = [
        (os.path.abspath(p), os.path.abspath(os.path.join(outdir, n)))
        for p, n in zip(paths, names, strict=True)
    ]
    # a log inside OUT/ could be replaced (--force) or overwritten: refused, as the CLI does
    refuse_input_overlap(outdir, paths)
    options = dict(correct_kwargs, force=bool(force), plots=bool(plots))
    client = _connect(scheduler, connect_timeout) if scheduler is not None else None
    try:
        os.makedirs(outdir, exist_ok=True)
    except OSError as exc:
        if client is not None:
            client.close()
        raise InputError(f"cannot create the output folder {outdir}: {_one_line(exc)}") from None
    bar = None
    if progress:
        bar = tqdm(total=len(jobs), desc="logs", unit="log", file=sys.stderr)
    tick = bar.update if bar is not None else (lambda n=1: None)
    start = time.perf_counter()
    with _sigterm_stops() as sigterm:
        try:
            stopped, backend, outcomes, details = _run_backend(
                jobs, options, client, scheduler, workers, retries, tick, sigterm
            )
        finally:
            sigterm.armed = False  # the work is over: the summary is not cut
            if bar is not None:
                bar.close()
        for o, p in zip(outcomes, paths, strict=True):
            if o is not None:
                o["input"] = p  # as given, not the absolute path the task saw
        done = [k for k, o in enumerate(outcomes) if o is not None]
        report = FleetReport(
            outdir,
            backend,
            [outcomes[k] for k in done],
            [names[k] for k in done],
            time.perf_counter() - start,
            details,
            interrupted=stopped is not None,
            unfinished=[p for p, o in zip(paths, outcomes, strict=True) if o is None],
            interrupted_by=None
            if stopped is None
            else ("SIGTERM" if sigterm.received else "KeyboardInterrupt"),
        )
        if write_summary:
            report.write()
    if stopped is not None:
        raise FleetInterrupted(report, written=write_summary) from None
    return report


def _run_backend(jobs, options, client, scheduler, workers, retries, tick, sigterm):
    """(the _Stopped interrupt or None, backend name, outcomes, details) of one run; the
    SIGTERM ``sigterm`` watch is disarmed as soon as the work is stopped."""
    backend = "dask" if client is not None else "serial"
    try:
        if client is not None:
            outcomes, details = _run_dask(jobs, options, client, scheduler, int(retries), tick)
        else:
            if workers is None:
                workers = min(len(jobs), os.cpu_count() or 1)
            workers = min(int(workers), len(jobs))
            backend = "serial" if workers <= 1 else "processes"
            if backend == "serial":
                outcomes, details = _run_serial(jobs, options, tick)
            else:
                outcomes, details = _run_processes(jobs, options, workers, tick)
    except _Stopped as stop:
        sigterm.armed = False
        if backend != "dask":  # the workers are gone: their half-written folders go too
            for i in stop.running:
                remove_stale_temporaries(jobs[i][1])
        return stop, backend, stop.outcomes, stop.details
    return None, backend, outcomes, details


def correct_logs(
    paths: Sequence[str | os.PathLike],
    outdir: str | os.PathLike,
    *,
    workers: int | None = None,
    force: bool = False,
    plots: bool = True,
    progress: bool = False,
    **kwargs,
) -> list[dict]:
    """Correct several logs in parallel processes; the outcomes, one per log in input order.

    Same as :func:`run_fleet` (fleet summary included) but returns the list
    of outcomes (``ok``, ``status``, ``outdir``, ``mode`` or ``error``).
    """
    return run_fleet(
        paths, outdir, workers=workers, force=force, plots=plots, progress=progress, **kwargs
    ).outcomes
