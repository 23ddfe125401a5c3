"""The Parquet tables: ``driftkf export-channels LOG -o out.parquet`` and
``corrected.parquet`` beside ``corrected.csv`` in ``driftkf correct`` outputs.

Each Parquet table is checked against the CSV the same command writes (the
CSV's numbers round-trip exactly: ``repr`` in export-channels, formerly 17 significant
digits in corrected.csv, now the shortest round-trip decimals, so float64 values compare with
assert_array_equal) and against the log itself, decoded by :func:`driftkf.read_log`.
"""

import csv
import json
import sys

import numpy as np
import pytest
from numpy.testing import assert_array_equal

import driftkf
from conftest import REPO

pa = pytest.importorskip("pyarrow", reason="pyarrow is in the test extra")
pq = pytest.importorskip("pyarrow.parquet")

DEMO = REPO / "logs" / "demo.bin"
EXPORT_LOGS = ["logs/bruno_2021-12-08_15-42-00.bin", "logs/bruno_2021-12-08-14-59-44.tlog"]
CORRECTED_COLUMNS = ["imu", "time_s"] + [
    f"{a}_{part}" for a in "xyz" for part in ("raw", "drift", "drift_std", "corrected")
]


def _read_csv_columns(path):
    """Header and columns of a CSV as lists of strings (no float parsing yet)."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    return header, [list(col) for col in zip(*body, strict=True)] if body else [[] for _ in header]


def _floats(strings):
    return np.array([float(s) for s in strings], dtype=np.float64)


# --- export-channels -------------------------------------------------------------------------


@pytest.fixture(scope="module", params=EXPORT_LOGS, ids=lambda p: p.rsplit("/", 1)[-1])
def exported(request, real_data, tmp_path_factory):
    """A real log exported with its references to .parquet and to .csv by the CLI."""
    from driftkf.cli import main

    log = real_data / request.param
    if not log.exists():
        pytest.skip(f"{log} not in the real data")
    out = tmp_path_factory.mktemp("export")
    paths = {ext: out / f"channels.{ext}" for ext in ("parquet", "csv")}
    for path in paths.values():
        assert main(["export-channels", str(log), "-o", str(path), "--references"]) == 0
    return log, paths


@pytest.mark.real_data
def test_export_parquet_schema_and_rows_are_the_logs_channels(exported):
    log_path, paths = exported
    table = pq.read_table(paths["parquet"])
    assert table.column_names == ["channel", "time_s", "value", "units"]
    assert [str(t) for t in table.schema.types] == ["string", "double", "double", "string"]
    log = driftkf.read_log(log_path)
    chans = list(log.channels.values()) + list(log.references.values())
    assert table.num_rows == sum(len(c) for c in chans) > 1000
    # channel after channel, in the log's order, values as decoded (float64, exact)
    assert table["channel"].to_pylist() == [c.name for c in chans for _ in range(len(c))]
    assert table["units"].to_pylist() == [c.units for c in chans for _ in range(len(c))]
    assert_array_equal(table["time_s"].to_numpy(), np.concatenate([c.times for c in chans]))
    assert_array_equal(table["value"].to_numpy(), np.concatenate([c.values for c in chans]))


@pytest.mark.real_data
def test_export_parquet_and_csv_hold_the_same_rows_exactly(exported):
    _, paths = exported
    table = pq.read_table(paths["parquet"])
    header, cols = _read_csv_columns(paths["csv"])
    assert header == table.column_names
    assert cols[0] == table["channel"].to_pylist()
    assert cols[3] == table["units"].to_pylist()
    # the CSV prints repr(float): the shortest decimal that reads back to the same float64
    assert_array_equal(_floats(cols[1]), table["time_s"].to_numpy())
    assert_array_equal(_floats(cols[2]), table["value"].to_numpy())


@pytest.mark.real_data
@pytest.mark.parametrize("ext", ["parquet", "csv"])
def test_export_refuses_an_existing_output_and_force_replaces_it(real_data, run_cli, tmp_path, ext):
    log = real_data / EXPORT_LOGS[0]
    out = tmp_path / f"ch.{ext}"
    out.write_bytes(b"keep me")
    code, _, err = run_cli("export-channels", log, "-o", out)
    assert code == 2 and "exists" in err and "--force" in err
    assert out.read_bytes() == b"keep me"
    assert [p.name for p in tmp_path.iterdir()] == [out.name]  # no temporary file left
    code, stdout, _ = run_cli("export-channels", log, "-o", out, "--force")
    assert code == 0 and str(out) in stdout
    n = sum(len(c) for c in driftkf.read_log(log).channels.values())
    if ext == "parquet":
        assert pq.read_table(out).num_rows == n
    else:
        assert len(out.read_text().splitlines()) == n + 1


@pytest.mark.real_data
def test_export_parquet_without_pyarrow_is_a_clear_error(real_data, run_cli, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow -> ImportError
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    out = tmp_path / "ch.parquet"
    code, _, err = run_cli("export-channels", real_data / EXPORT_LOGS[0], "-o", out)
    assert code == 2 and "pyarrow" in err and ".csv" in err
    assert list(tmp_path.iterdir()) == []


# --- corrected.parquet -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def demo_correction(tmp_path_factory):
    """``driftkf correct logs/demo.bin -o OUT`` (no plots: they play no part here)."""
    if not DEMO.exists():
        pytest.skip("logs/demo.bin not generated")
    from driftkf.cli import main

    out = tmp_path_factory.mktemp("correct") / "out"
    assert main(["correct", str(DEMO), "-o", str(out), "--no-plots", "--quiet"]) == 0
    return out


def test_corrected_parquet_is_listed_and_has_the_documented_schema(demo_correction):
    summary = json.loads((demo_correction / "summary.json").read_text())
    assert summary["outputs"]["parquet"] == "corrected.parquet"
    assert summary["outputs"]["csv"] == "corrected.csv"
    schema = pq.read_schema(demo_correction / "corrected.parquet")
    assert schema.names == CORRECTED_COLUMNS
    assert [str(t) for t in schema.types] == ["string"] + ["double"] * 13


def test_corrected_parquet_equals_corrected_csv_exactly(demo_correction):
    table = pq.read_table(demo_correction / "corrected.parquet")
    header, cols = _read_csv_columns(demo_correction / "corrected.csv")
    assert header == table.column_names == CORRECTED_COLUMNS
    assert table.num_rows == len(cols[0]) > 1000
    assert cols[0] == table["imu"].to_pylist()
    for name, strings in zip(header[1:], cols[1:], strict=True):
        # 17 significant digits: the CSV reads back to the same float64
        assert_array_equal(_floats(strings), table[name].to_numpy(), err_msg=name)


def _dictionary_encoded(path):
    """{column: whether its first row group's chunk has a dictionary page}."""
    meta = pq.ParquetFile(path).metadata
    group = meta.row_group(0)
    return {
        group.column(i).path_in_schema: group.column(i).has_dictionary_page
        for i in range(meta.num_columns)
    }


def test_corrected_parquet_has_a_dictionary_for_the_labels_only(demo_correction):
    # the floats written plain: a dictionary on nearly distinct values is dropped at its
    # page limit after costing 3.5 times the plain encoding's CPU
    encoded = _dictionary_encoded(demo_correction / "corrected.parquet")
    assert encoded == {name: name == "imu" for name in CORRECTED_COLUMNS}


@pytest.mark.real_data
def test_export_parquet_has_a_dictionary_for_the_labels_only(exported):
    encoded = _dictionary_encoded(exported[1]["parquet"])
    assert encoded == {name: name in ("channel", "units") for name in encoded}
    assert set(encoded) == {"channel", "time_s", "value", "units"}


def test_corrected_parquet_corrected_is_raw_minus_drift(demo_correction):
    table = pq.read_table(demo_correction / "corrected.parquet")
    for a in "xyz":
        raw, drift, corrected = (
            table[f"{a}_{p}"].to_numpy() for p in ("raw", "drift", "corrected")
        )
        assert np.isfinite(raw).all() and np.abs(drift).max() > 0
        assert_array_equal(corrected, raw - drift, err_msg=a)
        assert_array_equal(drift, raw - corrected, err_msg=a)  # as docs/correction.md says
        assert (table[f"{a}_drift_std"].to_numpy() > 0).all()


def test_corrected_parquet_rows_are_the_logs_samples(demo_correction):
    """raw/time_s are the input log's gyro samples, corrected the corrected log's."""
    table = pq.read_table(demo_correction / "corrected.parquet")
    imu_col = np.array(table["imu"].to_pylist())
    before = driftkf.read_log(DEMO)
    after = driftkf.read_log(demo_correction / "corrected.bin")
    assert sorted(set(imu_col)) == sorted(imu.name for imu in before.imus)
    for imu, imu_after in zip(before.imus, after.imus, strict=True):
        rows = imu_col == imu.name
        for ch, ch_after in zip(imu.gyro, imu_after.gyro, strict=True):
            assert_array_equal(table["time_s"].to_numpy()[rows], ch.times)
            assert_array_equal(table[f"{ch.axis}_raw"].to_numpy()[rows], ch.values)
            assert_array_equal(table[f"{ch.axis}_corrected"].to_numpy()[rows], ch_after.values)
