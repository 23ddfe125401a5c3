"""corrected.csv / corrected.parquet from Arrow's writers (issue 18): values round-trip exactly.

The reference is the float64 arrays themselves (every CSV field parsed by Python's ``float``
must give back the same bits) and the previous compiled formatter
(:mod:`driftkf.correction._csv`, 17 significant digits), whose values the new file must equal
bit for bit wherever that formatter was exact (it wrote -0.0 as ``0``).
"""

import csv
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pyarrow.parquet as pq
import pytest
from numpy.testing import assert_allclose

from driftkf.correction import _outputs
from driftkf.correction._csv import format_rows
from driftkf.correction._outputs import _header, write_csv


def _random_doubles(rng, n):
    """Random bit patterns (all exponents: subnormals, huge, NaN, inf) plus the edge cases."""
    x = rng.integers(0, 2**64, n, dtype=np.uint64).view(np.float64)
    edge = np.array(
        [
            0.0,
            -0.0,
            np.nan,
            np.inf,
            -np.inf,
            5e-324,
            -5e-324,
            2.2250738585072014e-308,
            2.225073858507201e-308,
            1.7976931348623157e308,
            0.1,
            1e-5,
            1e16,
            1e22,
            123456.789,
            -1.5,
        ]
    )
    x[: edge.size] = edge
    return x


def _gyro_like(rng, n):
    return rng.normal(0.0, 1e-3, n) * rng.choice([1.0, 1e-3, 1e3], n)


def _result(rng, n_rows, values, axes_of=("xyz", "xy")):
    chans = []
    for k, axes in enumerate(axes_of):
        times = np.cumsum(np.full(n_rows, 0.0025)) + 5.0
        for ax in axes:
            cols = [values(rng, n_rows) for _ in range(4)]
            chans.append(
                SimpleNamespace(
                    imu=f"IMU[{k}]",
                    axis=ax,
                    times=times,
                    raw=cols[0],
                    drift=cols[1],
                    drift_std=cols[2],
                    corrected=cols[3],
                )
            )
    return SimpleNamespace(channels=chans)


def _expected_rows(result):
    """(imu, (rows, 13) float64) per sensor in the documented column order."""
    out = {}
    for c in result.channels:
        out.setdefault(c.imu, {"t": c.times})[c.axis] = c
    blocks = []
    for imu, d in out.items():
        cols = [d["t"]]
        for ax in "xyz":
            c = d.get(ax)
            cols += (
                [np.full(d["t"].shape, np.nan)] * 4
                if c is None
                else [c.raw, c.drift, c.drift_std, c.corrected]
            )
        blocks.append((imu, np.stack(cols, axis=1)))
    return blocks


def _parse(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return (
        rows[0],
        [r[0] for r in rows[1:]],
        np.array([[float(v) for v in r[1:]] for r in rows[1:]]),
    )


def _same_bits(a, b):
    """Bit equality, any NaN equal to any NaN (the CSV has one NaN spelling)."""
    nan = np.isnan(a)
    return np.array_equal(nan, np.isnan(b)) and np.array_equal(
        a[~nan].view(np.uint64), b[~nan].view(np.uint64)
    )


@pytest.mark.parametrize("seed,chunk_rows", [(0, None), (1, None), (2, None), (5, 257)])
def test_csv_values_round_trip_bit_exactly_on_random_doubles(
    tmp_path, monkeypatch, seed, chunk_rows
):
    # chunk_rows: many batches, written in order
    if chunk_rows is not None:
        monkeypatch.setattr(_outputs, "_CHUNK_ROWS", chunk_rows)
    rng = np.random.default_rng(seed)
    result = _result(rng, 3000, _random_doubles)
    write_csv(tmp_path / "c.csv", result, tmp_path / "c.parquet")
    header, imus, values = _parse(tmp_path / "c.csv")
    assert header == _header()
    blocks = _expected_rows(result)
    assert imus == [imu for imu, t in blocks for _ in range(t.shape[0])]
    expected = np.concatenate([t for _, t in blocks])
    assert _same_bits(values, expected)
    # -0.0 keeps its sign (the previous writer wrote it as "0")
    assert (
        np.signbit(values[expected == 0]).tolist() == np.signbit(expected[expected == 0]).tolist()
    )
    table = pq.read_table(tmp_path / "c.parquet")
    assert table.column_names == header
    assert table["imu"].to_pylist() == imus
    pq_values = np.stack([table[name].to_numpy() for name in header[1:]], axis=1)
    assert _same_bits(pq_values, expected)


@pytest.mark.parametrize("seed", [3, 4])
def test_new_csv_parses_equal_to_the_previous_formatter(tmp_path, seed):
    rng = np.random.default_rng(seed)
    result = _result(rng, 2000, _gyro_like)
    write_csv(tmp_path / "new.csv", result)
    old = b"".join(bytes(format_rows(imu, t)) for imu, t in _expected_rows(result))
    (tmp_path / "old.csv").write_bytes((",".join(_header()) + "\n").encode() + old)
    h_new, imu_new, v_new = _parse(tmp_path / "new.csv")
    h_old, imu_old, v_old = _parse(tmp_path / "old.csv")
    assert h_new == h_old and imu_new == imu_old
    assert _same_bits(v_new, v_old)


def test_writing_the_tables_does_not_import_pandas(tmp_path):
    # pa.array imports pandas on its first call (0.9 s of every `driftkf correct`); the
    # columns are made from their buffers instead
    code = f"""
import sys
import numpy as np
from types import SimpleNamespace
from driftkf.correction._outputs import write_csv
t = np.arange(5.0)
c = SimpleNamespace(imu="IMU[0]", axis="x", times=t, raw=t, drift=t, drift_std=t, corrected=t)
write_csv({str(tmp_path / "c.csv")!r}, SimpleNamespace(channels=[c]), {str(tmp_path / "c.pq")!r})
print("pandas" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
    header, imus, values = _parse(tmp_path / "c.csv")
    assert imus == ["IMU[0]"] * 5
    assert_allclose(values[:, 0], np.arange(5.0))
