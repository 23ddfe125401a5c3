"""Writing a log correction to a folder (many logs at once: :mod:`driftkf.fleet`).

OUTDIR holds (written into a temporary folder renamed at the end, so a
reader never sees half of it; an existing OUTDIR is refused unless
``force``):

``corrected.csv``
    One row per sample of each gyro sensor: ``imu, time_s`` and per axis
    ``<a>_raw, <a>_drift, <a>_drift_std, <a>_corrected`` (rad/s). ``drift``
    is exactly ``raw - corrected`` (both as stored in the corrected log).
    Values are the shortest decimals that read back to the same float64.
``corrected.parquet``
    The same columns and rows (``imu`` string, the rest float64), written
    from the same record batches as the CSV.
``corrected.bin`` / ``corrected.log`` / ``corrected.ulg`` / ``corrected.tlog``
    The log with its gyro fields replaced (see :mod:`driftkf.logio._corrected`): the
    values :func:`driftkf.correct_log` rounded to the stored type.
``summary.json``
    Input and its SHA-256, models, mode, observability, metrics, warnings.
``raw_vs_corrected.png``, ``drift.png``, ``allan.png``
    Plots (see :mod:`driftkf.correction._plots`).
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import sys
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

from .._output import atomic_dir, json_ready
from ._log_rewrite import write_corrected_log
from ._pipeline import CorrectionResult
from ._plots import write_plots

__all__ = ["write_correction", "CSV_NAME", "SUMMARY_NAME"]

CSV_NAME: str = "corrected.csv"
PARQUET_NAME: str = "corrected.parquet"
SUMMARY_NAME: str = "summary.json"


def _imu_tables(result):
    """(imu name, times, {axis: ChannelCorrection}) for each sensor, axes x, y, z."""
    by_imu = {}
    for c in result.channels:
        by_imu.setdefault(c.imu, {})[c.axis] = c
    out = []
    for imu, axes in by_imu.items():
        first = next(iter(axes.values()))
        out.append((imu, first.times, axes))
    return out


#: The Parquet columns written with a dictionary: the labels. Arrow's default tries one for
#: every column; on gyro floats (nearly all distinct) it is dropped at the dictionary page
#: limit after costing 2 s of CPU for an hour of two 400 Hz IMUs, 3.5 times the plain
#: encoding's, and 12 % more bytes.
DICTIONARY_COLUMNS = ["imu"]

_CHUNK_ROWS = 262_144  # rows per batch: about 27 MB of float64, one Parquet row group


def _header():
    header = ["imu", "time_s"]
    for ax in "xyz":
        header += [f"{ax}_raw", f"{ax}_drift", f"{ax}_drift_std", f"{ax}_corrected"]
    return header


def _schema(header):
    return pa.schema(
        [pa.field("imu", pa.string())] + [pa.field(name, pa.float64()) for name in header[1:]]
    )


# The columns are made from their buffers: ``pa.array`` imports pandas the first time it is
# called (to recognise pandas objects), 0.9 s of a two-second command.


def _float_column(values):
    """A float64 Arrow array over ``values`` (no copy when they are contiguous float64)."""
    v = np.ascontiguousarray(values, dtype=np.float64)
    return pa.Array.from_buffers(pa.float64(), v.size, [None, pa.py_buffer(v)])


def _label_column(label, n):
    """A string Arrow array of ``n`` times ``label``."""
    data = label.encode()
    offsets = np.arange(n + 1, dtype=np.int32) * len(data)
    return pa.Array.from_buffers(
        pa.string(), n, [None, pa.py_buffer(offsets), pa.py_buffer(data * n)]
    )


def _batches(result, schema):
    """Record batches of the table, one sensor and ``_CHUNK_ROWS`` rows at a time.

    The columns are zero-copy views of the channels' arrays (only a missing
    axis is a NaN block), so no (rows x columns) float64 copy of the whole
    table is ever made.
    """
    for imu, times, axes in _imu_tables(result):
        label = str(imu).replace(",", "_")
        # made once per sensor: ``corrected`` is a property that makes the whole channel
        corrected = {ax: c.corrected for ax, c in axes.items()}
        for start in range(0, times.shape[0], _CHUNK_ROWS):
            stop = min(start + _CHUNK_ROWS, times.shape[0])
            n = stop - start
            cols = [_label_column(label, n), _float_column(times[start:stop])]
            for ax in "xyz":
                c = axes.get(ax)
                parts = (
                    [np.full(n, np.nan)] * 4
                    if c is None
                    else [
                        c.raw[start:stop],
                        c.drift[start:stop],
                        c.drift_std[start:stop],
                        corrected[ax][start:stop],
                    ]
                )
                cols += [_float_column(v) for v in parts]
            yield pa.RecordBatch.from_arrays(cols, schema=schema)


def write_csv(
    path: str | os.PathLike, result: CorrectionResult, parquet_path: str | None = None
) -> None:
    """Write ``corrected.csv`` and, if ``parquet_path``, ``corrected.parquet`` in one pass.

    Both tables are written from the same record batches (Arrow's compiled
    writers, no Python loop per value). CSV values are the shortest decimal
    strings that read back to the same float64 (``0.1``, ``1.5e-05``,
    ``-0``, ``nan``, ``inf``): every value round-trips exactly.
    """
    # Formatting batches in two threads into memory buffers, written in order, was tried
    # (Dec 2026): as fast within 10 % on two cores, 4 s more system time (page faults of
    # the ~40 MB buffers) and 340 MB more resident memory. The streamed writer stays.
    header = _header()
    schema = _schema(header)
    options = pa_csv.WriteOptions(include_header=False, quoting_style="none")
    pq_writer = (
        pq.ParquetWriter(parquet_path, schema, use_dictionary=DICTIONARY_COLUMNS)
        if parquet_path is not None
        else None
    )
    try:
        with pa.OSFile(os.fspath(path), "wb") as sink:
            sink.write((",".join(header) + "\n").encode())
            with pa_csv.CSVWriter(sink, schema, write_options=options) as csv_writer:
                for batch in _batches(result, schema):
                    csv_writer.write_batch(batch)
                    if pq_writer is not None:
                        pq_writer.write_batch(batch)
    finally:
        if pq_writer is not None:
            pq_writer.close()


def _return_freed_memory() -> None:
    """Give the memory freed so far back to the system (glibc's ``malloc_trim``).

    glibc keeps freed heap blocks for reuse: after the estimate's stages an hour of 400 Hz
    IMUs leaves ~90 MB of freed arrays counted in the resident set. Handing them back before
    the outputs (whose writers and plots then allocate) keeps the run's peak that much lower.
    Linux with glibc only; elsewhere, or when the call is unavailable, nothing is done.
    """
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):  # musl and others: no malloc_trim
        ctypes.CDLL(None).malloc_trim(0)  # this process's symbols: libc's too


def write_correction(
    result: CorrectionResult,
    outdir: str | os.PathLike,
    *,
    force: bool = False,
    plots: bool = True,
    csv: bool = True,
    log_copy: bool = True,
) -> dict:
    """Write the outputs of :func:`driftkf.correct_log` into ``outdir``.

    Parameters
    ----------
    result : CorrectionResult
        Written as it is (never changed): its ``drift`` is already ``raw - corrected``
        with ``corrected`` as the corrected copy of the log stores it, and its metrics
        are those of these values.
    outdir : str or path-like
    force : bool
        Replace an existing ``outdir``.
    plots, csv, log_copy : bool
        Which outputs to write (all by default). ``csv`` covers both tables:
        ``corrected.csv`` and ``corrected.parquet``.

    Returns
    -------
    dict
        Output kind -> file name inside ``outdir``.

    Raises
    ------
    OutputExistsError
        ``outdir`` exists and ``force`` is false.
    UnsafeOutputError
        ``outdir`` is or contains the input log, or ``force`` would replace
        a folder driftkf did not write (see :func:`driftkf._output.check_output`).
    """
    written = {}
    _return_freed_memory()
    with atomic_dir(outdir, force=force, inputs=[result.input]) as tmp:
        if log_copy:
            name = write_corrected_log(result, tmp)
            if name:
                written["log"] = name
        # Arrow's writers run without the GIL: write the tables in a thread while the
        # plots are drawn (two cores: the two overlap), started once the plots' worker
        # processes are forked (a process holding a running thread is not forked)
        with ThreadPoolExecutor(max_workers=1) as pool:
            table: Future | None = None  # the writer's, once started

            def start_tables():
                nonlocal table
                if csv:
                    csv_path, parquet_path = (
                        os.path.join(tmp, CSV_NAME),
                        os.path.join(tmp, PARQUET_NAME),
                    )
                    table = pool.submit(write_csv, csv_path, result, parquet_path)

            if plots:  # write_plots calls start_tables once
                written.update(write_plots(result, tmp, on_start=start_tables))
            else:
                start_tables()
            if table is not None:
                table.result()
                written["csv"] = CSV_NAME
                written["parquet"] = PARQUET_NAME
        summary = result.summary()
        summary["outputs"] = dict(written, summary=SUMMARY_NAME)
        with open(os.path.join(tmp, SUMMARY_NAME), "w", encoding="utf-8") as fh:
            json.dump(json_ready(summary), fh, indent=2, allow_nan=False)
            fh.write("\n")
    return written
