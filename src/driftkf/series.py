"""Input series: loading gyro recordings from .npy/.npz/.csv, checking them, block averaging.

A :class:`Series` is a 1-D float64 array in rad/s with its sample rate in Hz.
Block averaging is part of a drift model's definition: a series averaged over
``N`` samples at ``fs`` Hz has the step ``N / fs`` seconds and says so.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ._checks import positive
from ._errors import InputError
from ._units import normalise_rate_unit, to_rad_s

__all__ = ["Series", "load_series", "block_average", "check_series", "check_fs", "MAX_ABS_VALUE"]

#: Largest magnitude a series value may have (in the file's units or rad/s). No gyro
#: measures 1e12 of any rate unit; such values are a unit or file error, and their
#: squares and sums (variances, Allan variances) would overflow float64 near 1e154.
MAX_ABS_VALUE = 1e12


@dataclass(frozen=True)
class Series:
    """A uniformly sampled angular-rate series.

    Attributes
    ----------
    values : ndarray, shape (n,)
        Angular rate in rad/s.
    fs : float
        Sample rate of ``values`` in Hz (after any block averaging).
    source : str
        Where it came from (file and column), for reports.
    average : int
        Number of raw samples averaged into each value (1: none).
    """

    values: np.ndarray
    fs: float
    source: str = ""
    average: int = 1
    meta: dict = field(default_factory=dict)

    @property
    def dt(self) -> float:
        """Step between values in seconds."""
        return 1.0 / self.fs

    @property
    def duration(self) -> float:
        """Length of the series in seconds."""
        return self.values.size / self.fs

    def block_averaged(self, n: int) -> Series:
        """Return the series of non-overlapping means of ``n`` samples (tail dropped)."""
        return Series(
            block_average(self.values, n),
            self.fs / n,
            self.source,
            self.average * int(n),
            dict(self.meta),
        )


def block_average(y: npt.ArrayLike, n: int) -> np.ndarray:
    """Means of consecutive non-overlapping blocks of ``n`` samples.

    The incomplete block at the end, if any, is dropped, so every value is a
    mean of exactly ``n`` samples.

    Parameters
    ----------
    y : array_like, shape (m,) or (m, k)
    n : int
        Block length in samples (>= 1).
    """
    y = np.asarray(y, dtype=np.float64)
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise InputError(f"block length must be a positive integer, got {n!r}")
    n = int(n)
    if n == 1:
        return y.copy()
    m = (y.shape[0] // n) * n
    if m == 0:
        raise InputError(f"series of {y.shape[0]} samples is shorter than one block of {n}")
    return y[:m].reshape((m // n, n) + y.shape[1:]).mean(axis=1)


def check_series(y: npt.ArrayLike, *, name: str = "series", min_length: int = 2) -> np.ndarray:
    """Return ``y`` as a finite, non-constant 1-D float64 array or raise InputError."""
    try:
        y = np.asarray(y, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} is not numeric: {exc}") from None
    if y.ndim != 1:
        raise InputError(f"{name} must be 1-D, got shape {y.shape}")
    if y.size < min_length:
        raise InputError(f"{name} has {y.size} samples; at least {min_length} are needed")
    bad = ~np.isfinite(y)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise InputError(f"{name} has {int(bad.sum())} NaN/inf values (first at index {first})")
    big = np.abs(y) > MAX_ABS_VALUE
    if big.any():
        first = int(np.flatnonzero(big)[0])
        raise InputError(
            f"{name} has {int(big.sum())} values beyond +-{MAX_ABS_VALUE:g} "
            f"(first {float(y[first]):g} at index {first}): not an angular rate; "
            "check the units"
        )
    if np.ptp(y) == 0.0:
        raise InputError(f"{name} is constant ({float(y[0])!r}): nothing to model (dead channel?)")
    return y


def check_fs(fs: Any, *, source: str | None = None) -> float:
    """Return the sample rate ``fs`` (Hz) as a positive finite float or raise InputError."""
    return positive("fs" if source is None else f"sample rate of {source}", fs, unit="Hz")


def _pick_column(arr, column, source):
    if arr.ndim == 1:
        if column not in (None, 0, "0"):
            raise InputError(f"{source} is 1-D; it has no column {column!r}")
        return arr
    if arr.ndim != 2:
        raise InputError(f"{source} has shape {arr.shape}; expected 1-D or 2-D")
    if column is None:
        if arr.shape[1] == 1:
            return arr[:, 0]
        raise InputError(f"{source} has {arr.shape[1]} columns; choose one with --column K")
    try:
        k = int(column)
    except (TypeError, ValueError):
        raise InputError(f"column of {source} must be an integer index, got {column!r}") from None
    if not -arr.shape[1] <= k < arr.shape[1]:
        raise InputError(f"{source} has {arr.shape[1]} columns; column {k} does not exist")
    return arr[:, k]


def _load_npy(path, column):
    try:
        arr = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:  # EOFError: an empty or cut file
        raise InputError(f"{path} is not a readable .npy file: {exc or 'empty'}") from None
    return _pick_column(arr, column, path), {}


def _npz_scalar(npz, key):
    v = npz[key]
    return v.item() if v.shape == () else None


def _load_npz(path, column, key):
    try:
        npz = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:  # EOFError: an empty or cut file
        raise InputError(f"{path} is not a readable .npz file: {exc or 'empty'}") from None
    with npz:
        arrays = [k for k in npz.files if npz[k].ndim >= 1]
        if key is None:
            if len(arrays) != 1:
                raise InputError(f"{path} holds arrays {arrays}; choose one with --key")
            key = arrays[0]
        if key not in npz.files:
            raise InputError(f"{path} has no key {key!r} (it has {', '.join(npz.files)})")
        meta = {}
        for name in ("fs", f"{key}_fs"):
            if name in npz.files:
                meta["fs"] = _npz_scalar(npz, name)
        for name in ("units", f"{key}_units"):
            if name in npz.files:
                meta["units"] = str(_npz_scalar(npz, name))
        arr = npz[key]
    if arr.dtype.kind not in "iuf":
        raise InputError(f"{path}[{key}] is not numeric (dtype {arr.dtype})")
    return _pick_column(arr, column, f"{path}[{key}]"), meta


def _load_csv(path, column):
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except UnicodeDecodeError as exc:
        raise InputError(f"{path} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except csv.Error as exc:
        raise InputError(f"{path} is not a readable CSV file: {exc}") from None
    rows = [r for r in rows if r and not r[0].lstrip().startswith("#")]
    if not rows:
        raise InputError(f"{path} is empty")
    header = None
    try:
        [float(c) for c in rows[0]]
    except ValueError:
        header, rows = [c.strip() for c in rows[0]], rows[1:]
    if not rows:
        raise InputError(f"{path} has a header but no data rows")
    ncol = len(rows[0])
    if column is None:
        if ncol != 1:
            raise InputError(f"{path} has {ncol} columns; choose one with --column NAME|K")
        k = 0
    elif header is not None and str(column) in header:
        k = header.index(str(column))
    else:
        try:
            k = int(column)
        except (TypeError, ValueError):
            names = ", ".join(header) if header else "none (no header)"
            raise InputError(f"{path} has no column {column!r}; columns: {names}") from None
        if not 0 <= k < ncol:
            raise InputError(f"{path} has {ncol} columns; column {k} does not exist")
    values = np.empty(len(rows))
    for i, row in enumerate(rows):
        try:
            values[i] = float(row[k])
        except (ValueError, IndexError):
            raise InputError(
                f"{path}: row {i + 1 + (header is not None)} column {k} is not a number: "
                f"{row[k] if k < len(row) else '<missing>'!r}"
            ) from None
    return values, {}


def load_series(
    path: str | os.PathLike[str],
    *,
    column: str | int | None = None,
    key: str | None = None,
    fs: float | None = None,
    units: str | None = None,
    average: int = 1,
) -> Series:
    """Load one angular-rate series from a file.

    Parameters
    ----------
    path : str or os.PathLike
        ``.npy`` (1-D, or 2-D with ``column``), ``.npz`` (array ``key``; an
        ``fs`` entry and a ``<key>_units`` or ``units`` entry are read when
        present) or ``.csv`` (``column`` by header name or index).
    column : int or str, optional
    key : str, optional
    fs : float, optional
        Sample rate in Hz; required when the file has none. When both are
        given they must agree.
    units : str, optional
        Units of the values in the file (``rad/s``, ``deg/s``, ``deg/h``,
        ``mrad/s``); required when the file does not declare them.
    average : int
        Block-average over this many samples after loading.

    Returns
    -------
    Series
        Values converted to rad/s.

    Raises
    ------
    InputError
        Unknown file type, missing key/column, non-numeric or non-finite
        data, missing sample rate or units, a constant series.
    FileNotFoundError
        The file does not exist.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no such file: {path}")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".npy":
        raw, meta = _load_npy(path, column)
    elif ext == ".npz":
        raw, meta = _load_npz(path, column, key)
    elif ext in (".csv", ".txt"):
        raw, meta = _load_csv(path, column)
    else:
        raise InputError(
            f"unknown file type {ext or '(none)'!r} for {path}; use .npy, .npz or .csv"
        )
    source = path + (f"[{key}]" if key else "") + (f"[{column}]" if column is not None else "")
    if fs is None and "fs" not in meta:
        raise InputError(f"{path} has no sample rate; give it with --fs HZ")
    file_fs = meta.get("fs")
    if fs is not None and file_fs is not None and not math.isclose(float(fs), float(file_fs)):
        raise InputError(f"--fs {fs} disagrees with the file's fs = {file_fs}")
    fs = check_fs(fs if fs is not None else file_fs, source=source)
    if units is None and "units" not in meta:
        raise InputError(
            f"{path} does not declare its units; give them with --units (e.g. rad/s, deg/s)"
        )
    if (
        units is not None
        and "units" in meta
        and normalise_rate_unit(units) != normalise_rate_unit(meta["units"])
    ):
        raise InputError(f"--units {units} disagrees with the file's units {meta['units']!r}")
    unit = normalise_rate_unit(units if units is not None else meta["units"])
    values = to_rad_s(check_series(raw, name=source), unit)
    series = Series(values, fs, source, 1, {"units_in_file": unit})
    if average != 1:
        series = series.block_averaged(average)
        check_series(series.values, name=f"{source} averaged over {average}")
    return series
