"""Writing a log correction to a folder (many logs at once: :mod:`driftkf.fleet`).

OUTDIR holds (written into a temporary folder renamed at the end, so a
reader never sees half of it; an existing OUTDIR is refused unless
``force``):

``corrected.csv``
    One row per sample of each gyro sensor: ``imu, time_s`` and per axis
    ``<a>_raw, <a>_drift, <a>_drift_std, <a>_corrected`` (rad/s). ``drift``
    is exactly ``raw - corrected`` (both as stored in the corrected log).
    ``corrected.parquet`` too where pyarrow is installed: the same columns
    and rows (``imu`` string, the rest float64).
``corrected.bin`` / ``corrected.tlog``
    The log with its gyro fields replaced (see :mod:`driftkf.correction._log_rewrite`).
``summary.json``
    Input and its SHA-256, models, mode, observability, metrics, warnings.
``raw_vs_corrected.png``, ``drift.png``, ``allan.png``
    Plots (see :mod:`driftkf.correction._plots`).
"""

from __future__ import annotations

import collections
import json
import os

import numpy as np

from .._output import atomic_dir, json_ready

__all__ = ["write_correction", "CSV_NAME", "SUMMARY_NAME"]

CSV_NAME = "corrected.csv"
PARQUET_NAME = "corrected.parquet"
SUMMARY_NAME = "summary.json"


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


def _csv_columns(result):
    header = ["imu", "time_s"]
    for ax in "xyz":
        header += [f"{ax}_raw", f"{ax}_drift", f"{ax}_drift_std", f"{ax}_corrected"]
    blocks = []
    for imu, times, axes in _imu_tables(result):
        cols = [times]
        for ax in "xyz":
            c = axes.get(ax)
            if c is None:
                cols += [np.full(times.shape, np.nan)] * 4
            else:
                cols += [c.raw, c.drift, c.drift_std, c.corrected]
        blocks.append((imu, np.stack(cols, axis=1)))
    return header, blocks


def write_csv(path, result):
    """Write ``corrected.csv`` (values with 17 significant digits: exact round trip)."""
    from concurrent.futures import ThreadPoolExecutor
    from ._csv import format_rows
    header, blocks = _csv_columns(result)
    chunks = [(imu, table[start:start + 100_000]) for imu, table in blocks
              for start in range(0, table.shape[0], 100_000)]
    # The formatter releases the GIL: format chunks on two threads, write them in order,
    # with at most four formatted chunks (about 100 MB) waiting at any time.
    with open(path, "wb") as fh, ThreadPoolExecutor(max_workers=2) as pool:
        fh.write((",".join(header) + "\n").encode())
        pending = collections.deque()
        for chunk in chunks:
            pending.append(pool.submit(format_rows, *chunk))
            if len(pending) >= 4:
                fh.write(pending.popleft().result())
        while pending:
            fh.write(pending.popleft().result())


def write_parquet(path, result):
    """Write ``corrected.parquet`` when pyarrow is installed; return False otherwise.

    The same columns, rows and order as ``corrected.csv``: ``imu`` (string),
    then float64 ``time_s`` and per axis ``<a>_raw, <a>_drift, <a>_drift_std,
    <a>_corrected`` (NaN for an axis the sensor does not log).
    """
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    header, blocks = _csv_columns(result)
    # one row per sample: the imu label as a dictionary (no Python string per row)
    codes = np.repeat(np.arange(len(blocks), dtype=np.int32), [t.shape[0] for _, t in blocks])
    imu = pa.DictionaryArray.from_arrays(pa.array(codes),
                                         pa.array([name for name, _ in blocks], pa.string()))
    columns = [imu.cast(pa.string())]
    for i in range(len(header) - 1):
        col = np.concatenate([t[:, i] for _, t in blocks] + [np.empty(0)])
        columns.append(pa.array(col, pa.float64()))
    pq.write_table(pa.Table.from_arrays(columns, names=header), path)
    return True


def write_correction(result, outdir, *, force=False, plots=True, csv=True, log_copy=True):
    """Write the outputs of :func:`driftkf.correct_log` into ``outdir``.

    Parameters
    ----------
    result : CorrectionResult
        Modified in place: ``drift`` becomes exactly ``raw - corrected`` as
        stored in the corrected log, and the metrics are recomputed.
    outdir : str or path-like
    force : bool
        Replace an existing ``outdir``.
    plots, csv, log_copy : bool
        Which outputs to write (all by default). ``csv`` covers both tables:
        ``corrected.csv`` and, where pyarrow is installed, ``corrected.parquet``.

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
    from ._log_rewrite import write_corrected_log
    from ._pipeline import compute_metrics

    written = {}
    with atomic_dir(outdir, force=force, inputs=[result.input]) as tmp:
        if log_copy:
            name, note = write_corrected_log(result, tmp)
            if name:
                written["log"] = name
            if note:
                result.warnings.append(note)
            result.metrics = compute_metrics(result)
        # The CSV formatter runs without the GIL: write the table in a thread
        # while the plots are drawn (two cores: the two overlap).
        from concurrent.futures import ThreadPoolExecutor
        with ThreadPoolExecutor(max_workers=1) as pool:
            table = pool.submit(write_csv, os.path.join(tmp, CSV_NAME), result) if csv else None
            if plots:
                from ._plots import write_plots
                written.update(write_plots(result, tmp))
            if table is not None:
                table.result()
                written["csv"] = CSV_NAME
        if csv and write_parquet(os.path.join(tmp, PARQUET_NAME), result):
            written["parquet"] = PARQUET_NAME
        summary = result.summary()
        summary["outputs"] = dict(written, summary=SUMMARY_NAME)
        with open(os.path.join(tmp, SUMMARY_NAME), "w", encoding="utf-8") as fh:
            json.dump(json_ready(summary), fh, indent=2, allow_nan=False)
            fh.write("\n")
    return written
