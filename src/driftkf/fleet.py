"""Correcting many logs: one task per log, serial, local processes or a Dask cluster.

:func:`run_fleet` corrects every log into its own sub-folder ``OUT/<name>/``
(see :func:`output_names`) and writes a fleet summary ``OUT/fleet.csv`` and
``OUT/fleet.json`` (one row per log and gyro channel). The same per-log
function, :func:`correct_one`, runs on every backend:

``serial``
    In this process, one log after the other (``workers=1``).
``processes``
    A :class:`concurrent.futures.ProcessPoolExecutor` of ``workers``
    processes on this machine (the default for several logs).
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
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import os
import re
import shutil
import sys
import time
import traceback
from dataclasses import dataclass, field

from ._errors import DriftKFError, InputError
from ._output import atomic_write_text, json_ready

__all__ = ["run_fleet", "correct_one", "correct_logs", "output_names", "task_key", "FleetReport",
           "FLEET_CSV", "FLEET_JSON", "FLEET_COLUMNS", "BACKENDS", "DASK_INSTALL_HINT"]

FLEET_CSV = "fleet.csv"
FLEET_JSON = "fleet.json"
BACKENDS = ("serial", "processes", "dask")

#: The completion marker: written last inside each log's (temporary) folder.
COMPLETE_MARKER = "summary.json"

DASK_INSTALL_HINT = ("--scheduler needs Dask distributed, which is not installed: "
                     "pip install 'driftkf[fleet]'")

#: Columns of ``fleet.csv`` (and keys of each row of ``fleet.json``).
FLEET_COLUMNS = ("log", "output", "status", "reason", "channel", "mode", "still_s",
                 "model", "model_params", "raw_bias", "residual_bias", "inter_imu_pair",
                 "inter_imu_before", "inter_imu_after", "seconds")

# tempfile.mkdtemp names end in 8 characters from this alphabet.
_TEMP_SUFFIX = r"[a-z0-9_]{8}"


# ------------------------------------------------------------------------------ names

def _short_hash(text, n=8):
    return hashlib.sha1(text.encode("utf-8")).hexdigest()[:n]


def output_names(paths):
    """One output sub-folder name per log, unique within the batch.

    The name is the log's base name without extension (``flight.bin`` ->
    ``flight``). When several logs share that name (ignoring case, since some
    filesystems do: ``a/flight.bin`` and ``b/flight.bin``, or ``x.BIN`` and
    ``x.tlog``) each of them gets ``<stem>-<8 hex digits of the SHA-1 of its
    absolute path>`` instead, which does not depend on the order of the logs.
    """
    stems = [os.path.splitext(os.path.basename(os.fspath(p)))[0] or "log" for p in paths]
    count = {}
    for s in stems:
        count[s.casefold()] = count.get(s.casefold(), 0) + 1
    names = []
    for p, s in zip(paths, stems):
        if count[s.casefold()] > 1:
            s = f"{s}-{_short_hash(os.path.abspath(os.fspath(p)))}"
        names.append(s)
    if len({n.casefold() for n in names}) != len(names):
        raise InputError("the same log is given twice: "
                         + ", ".join(sorted({n for n in names if names.count(n) > 1})))
    return names


def _options_token(options):
    """Stable text of the options for task keys (model sets by their content)."""
    def default(obj):
        to_dict = getattr(obj, "to_dict", None)
        if to_dict is not None:
            return to_dict()
        return repr(obj)
    return json.dumps(options, sort_keys=True, default=default)


def task_key(path, outdir, options):
    """Deterministic Dask key of one log's task.

    The same log, output folder and options give the same key, so a task
    submitted twice is computed once, and a re-run is the same task.
    """
    name = os.path.basename(outdir)
    digest = _short_hash(os.path.abspath(path) + "\0" + os.path.abspath(outdir) + "\0"
                         + _options_token(options), 16)
    return f"driftkf-correct-{name}-{digest}"


# ------------------------------------------------------------------- one log, one task

def remove_stale_temporaries(outdir):
    """Remove the temporary folders an interrupted task for ``outdir`` left behind.

    Returns the names removed. Only ``.tmp-<name>-XXXXXXXX`` and
    ``.old-<name>-XXXXXXXX`` (the names :func:`driftkf._output.atomic_dir`
    makes) beside ``outdir`` are touched.
    """
    parent, name = os.path.split(os.path.abspath(outdir))
    pattern = re.compile(r"^\.(tmp|old)-" + re.escape(name) + "-" + _TEMP_SUFFIX + "$")
    removed = []
    try:
        entries = os.listdir(parent)
    except FileNotFoundError:
        return removed
    for entry in entries:
        if pattern.match(entry):
            shutil.rmtree(os.path.join(parent, entry), ignore_errors=True)
            removed.append(entry)
    return removed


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


def correct_one(path, outdir, options):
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
    from .models._modelset import sha256_file
    from .correction import correct_log, write_correction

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
                return _finish(outcome, "skipped", start, summary=summary,
                               reason="complete output exists (use --force to redo it)")
        result = correct_log(path, progress=False, **opts)
        write_correction(result, outdir, force=force, plots=plots)
        with open(os.path.join(outdir, COMPLETE_MARKER), encoding="utf-8") as fh:
            summary = json.load(fh)
        return _finish(outcome, "ok", start, summary=summary)
    except (DriftKFError, OSError) as exc:
        return _finish(outcome, "failed", start, reason=_one_line(exc))
    except Exception as exc:  # a bug in driftkf: report it, keep the other logs going
        return _finish(outcome, "failed", start, reason="internal error " + _one_line(exc),
                       traceback=traceback.format_exc())


def _one_line(exc):
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def _finish(outcome, status, start, *, summary=None, reason="", **extra):
    outcome.update(status=status, ok=status != "failed", reason=reason,
                   seconds=time.perf_counter() - start, **extra)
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
        for comp, params in zip(gmwm["components"], gmwm.get("params", [])):
            pairs += [(f"{comp}.{k}", v) for k, v in params.items()]
    else:
        skip = {"dt", "fs_in", "n_fit", "level_var", "end_state"}
        for k, v in fitted.items():
            if k in skip:
                continue
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                pairs.append((k, v))
            elif isinstance(v, list) and 0 < len(v) <= 8 and all(
                    isinstance(x, (int, float)) for x in v):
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
    base.update(log=outcome["input"], output=name, status=outcome["status"],
                reason=outcome.get("reason", ""), seconds=round(outcome["seconds"], 6))
    summary = outcome.get("summary")
    if not summary:
        return [dict(base, channel="")]
    metrics = summary.get("in_sample") or summary.get("metrics", {})
    models = summary.get("models", {}).get("models", {})
    rows = []
    for ch, info in summary.get("channels", {}).items():
        model = models.get(ch) or models.get("*") or {}
        still = metrics.get("still", {}).get(ch, {})
        pair, before, after = _inter_imu(metrics.get("between_imus"), info.get("imu"),
                                         info.get("axis"))
        rows.append(dict(base, channel=ch, mode=summary.get("mode"),
                         still_s=_total_still(summary.get("still_segments")),
                         model=model.get("kind"), model_params=_model_params(model),
                         raw_bias=still.get("raw_mean"),
                         residual_bias=still.get("corrected_mean"),
                         inter_imu_pair=pair, inter_imu_before=before, inter_imu_after=after))
    return rows or [dict(base, channel="")]


def _csv_text(rows):
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=FLEET_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: (_num(v) if isinstance(v, float) else ("" if v is None else v))
                         for k, v in r.items()})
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
    """

    outdir: str
    backend: str
    outcomes: list
    names: list
    seconds: float = 0.0
    details: dict = field(default_factory=dict)

    @property
    def rows(self):
        return [r for o, n in zip(self.outcomes, self.names) for r in outcome_rows(o, n)]

    def counts(self):
        c = {"ok": 0, "skipped": 0, "failed": 0}
        for o in self.outcomes:
            c[o["status"]] += 1
        return c

    def to_dict(self):
        return json_ready({
            "format": "driftkf-fleet", "version": 1, "output": os.path.abspath(self.outdir),
            "backend": dict(self.details, name=self.backend), "seconds": self.seconds,
            "counts": self.counts(),
            "logs": [{"log": o["input"], "output": n, "status": o["status"],
                      "reason": o.get("reason", ""), "mode": o.get("mode"),
                      "seconds": o["seconds"]} for o, n in zip(self.outcomes, self.names)],
            "columns": list(FLEET_COLUMNS), "rows": self.rows,
        })

    def write(self):
        """Write ``fleet.csv`` and ``fleet.json`` into ``outdir`` (atomically, replacing)."""
        atomic_write_text(os.path.join(self.outdir, FLEET_CSV), _csv_text(self.rows),
                          force=True)
        atomic_write_text(os.path.join(self.outdir, FLEET_JSON),
                          json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n",
                          force=True)


# ---------------------------------------------------------------------------- backends

def _lost(path, outdir, exc):
    return _finish({"input": path, "outdir": outdir}, "failed", time.perf_counter(),
                   reason=f"worker lost: {_one_line(exc)}")


def _run_serial(jobs, options, tick):
    out = []
    for path, outdir in jobs:
        out.append(correct_one(path, outdir, options))
        tick()
    return out, {}


#: Thread-pool variables of the BLAS/OpenMP libraries numpy and scipy load.
_BLAS_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                     "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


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


def _run_processes(jobs, options, workers, tick):
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    out = [None] * len(jobs)
    # spawn: no fork of a process that may hold threads (numba, tqdm)
    ctx = multiprocessing.get_context("spawn")
    with _single_threaded_blas(), ProcessPoolExecutor(max_workers=workers,
                                                      mp_context=ctx) as pool:
        futures = {pool.submit(correct_one, p, d, options): i for i, (p, d) in enumerate(jobs)}
        for fut in as_completed(futures):
            i = futures[fut]
            try:
                out[i] = fut.result()
            except Exception as exc:  # the worker process died (BrokenProcessPool)
                out[i] = _lost(*jobs[i], exc)
            tick()
    return out, {"workers": workers}


def import_distributed():
    """``dask.distributed``, or InputError with the install command when it is missing."""
    try:
        import dask.distributed as distributed
    except ImportError:
        raise InputError(DASK_INSTALL_HINT) from None
    return distributed


def _run_dask(jobs, options, scheduler, retries, tick, timeout):
    distributed = import_distributed()
    try:
        client = distributed.Client(scheduler, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise InputError(f"cannot connect to the Dask scheduler at {scheduler}: "
                         f"{_one_line(exc)}") from None
    out = [None] * len(jobs)
    try:
        threads = client.nthreads()
        # pure=False: a correction writes files, it is not a value Dask may cache
        # or deduplicate by content; the explicit key makes re-submissions the same task.
        futures = {client.submit(correct_one, p, d, options, key=task_key(p, d, options),
                                 pure=False, retries=retries): i
                   for i, (p, d) in enumerate(jobs)}
        for fut in distributed.as_completed(list(futures), loop=client.loop):
            i = futures[fut]
            try:
                out[i] = fut.result()
            except Exception as exc:  # KilledWorker after too many lost workers, cancelled
                out[i] = _lost(*jobs[i], exc)
            tick()
    finally:
        client.close()
    details = {"scheduler": scheduler, "retries": retries, "workers": len(threads),
               "threads_per_worker": sorted(set(threads.values()))}
    return out, details


def run_fleet(paths, outdir, *, workers=None, scheduler=None, force=False, plots=True,
              progress=False, retries=2, connect_timeout=30, write_summary=True,
              **correct_kwargs):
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
        Bad arguments, Dask missing, or the scheduler unreachable. A bad log
        never raises: it gets a ``failed`` row.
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
    outdir = os.fspath(outdir)
    os.makedirs(outdir, exist_ok=True)
    names = output_names(paths)
    jobs = [(os.path.abspath(p), os.path.abspath(os.path.join(outdir, n)))
            for p, n in zip(paths, names)]
    options = dict(correct_kwargs, force=bool(force), plots=bool(plots))
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(jobs), desc="logs", unit="log", file=sys.stderr)
    tick = bar.update if bar is not None else (lambda n=1: None)
    start = time.perf_counter()
    try:
        if scheduler is not None:
            backend = "dask"
            outcomes, details = _run_dask(jobs, options, scheduler, int(retries), tick,
                                          connect_timeout)
        else:
            if workers is None:
                workers = min(len(jobs), os.cpu_count() or 1)
            workers = min(int(workers), len(jobs))
            if workers <= 1:
                backend = "serial"
                outcomes, details = _run_serial(jobs, options, tick)
            else:
                backend = "processes"
                outcomes, details = _run_processes(jobs, options, workers, tick)
    finally:
        if bar is not None:
            bar.close()
    for o, p in zip(outcomes, paths):
        o["input"] = p  # as given, not the absolute path the task saw
    report = FleetReport(outdir, backend, outcomes, names, time.perf_counter() - start,
                         details)
    if write_summary:
        report.write()
    return report


def correct_logs(paths, outdir, *, workers=None, force=False, plots=True, progress=False,
                 **kwargs):
    """Correct several logs in parallel processes; the outcomes, one per log in input order.

    Same as :func:`run_fleet` (fleet summary included) but returns the list
    of outcomes (``ok``, ``status``, ``outdir``, ``mode`` or ``error``).
    """
    return run_fleet(paths, outdir, workers=workers, force=force, plots=plots,
                     progress=progress, **kwargs).outcomes
