"""Input series: the three file types, units, sample rate, averaging, and every bad input."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from driftkf import InputError, block_average, load_series
from driftkf.series import check_series


@pytest.fixture
def y():
    return np.random.default_rng(1).normal(size=1000)


def test_npy_1d_with_fs_and_units(tmp_path, y):
    p = tmp_path / "a.npy"
    np.save(p, y)
    s = load_series(p, fs=100, units="deg/s")
    assert_allclose(s.values, y * math.pi / 180, rtol=1e-15)
    assert s.fs == 100 and s.dt == 0.01 and s.average == 1


def test_npy_2d_column(tmp_path, y):
    p = tmp_path / "a.npy"
    np.save(p, np.column_stack([y, 2 * y]))
    assert_array_equal(load_series(p, column=1, fs=1, units="rad/s").values, 2 * y)
    with pytest.raises(InputError, match="--column"):
        load_series(p, fs=1, units="rad/s")
    with pytest.raises(InputError, match="column 5"):
        load_series(p, column=5, fs=1, units="rad/s")


def test_npz_reads_fs_and_units_entries(tmp_path, y):
    p = tmp_path / "a.npz"
    np.savez(p, gyro=y, fs=np.float64(50.0), gyro_units=np.str_("mrad/s"))
    s = load_series(p)
    assert s.fs == 50.0
    assert_allclose(s.values, y * 1e-3, rtol=1e-15)
    with pytest.raises(InputError, match="disagrees"):
        load_series(p, fs=10)
    with pytest.raises(InputError, match="no key"):
        load_series(p, key="accel")


def test_csv_by_name_and_index(tmp_path, y):
    p = tmp_path / "a.csv"
    p.write_text("t,gx\n" + "".join(f"{i},{float(v)!r}\n" for i, v in enumerate(y)))
    assert_array_equal(load_series(p, column="gx", fs=1, units="rad/s").values, y)
    assert_array_equal(load_series(p, column=1, fs=1, units="rad/s").values, y)
    with pytest.raises(InputError, match="no column 'gy'"):
        load_series(p, column="gy", fs=1, units="rad/s")


def test_average_records_step(tmp_path, y):
    p = tmp_path / "a.npy"
    np.save(p, y)
    s = load_series(p, fs=100, units="rad/s", average=10)
    assert s.fs == 10 and s.average == 10 and s.values.size == 100
    assert_allclose(s.values, y.reshape(100, 10).mean(axis=1))


def test_block_average_drops_incomplete_tail():
    out = block_average(np.arange(10.0), 3)
    assert_array_equal(out, [1.0, 4.0, 7.0])
    with pytest.raises(InputError):
        block_average(np.arange(2.0), 3)
    with pytest.raises(InputError):
        block_average(np.arange(6.0), 0)


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.array([]), "0 samples"),
        (np.array([1.0, np.nan, 2.0]), "NaN"),
        (np.array([1.0, np.inf, 2.0]), "NaN/inf"),
        (np.ones(50), "constant"),
        (np.ones((3, 3)), "1-D"),
    ],
)
def test_check_series_rejects(bad, match):
    with pytest.raises(InputError, match=match):
        check_series(bad)


def test_missing_fs_units_unknown_type_non_numeric(tmp_path, y):
    p = tmp_path / "a.npy"
    np.save(p, y)
    with pytest.raises(InputError, match="--fs"):
        load_series(p, units="rad/s")
    with pytest.raises(InputError, match="--units"):
        load_series(p, fs=1)
    with pytest.raises(InputError, match="unknown angular-rate unit"):
        load_series(p, fs=1, units="furlongs")
    q = tmp_path / "a.xyz"
    q.write_text("1\n2\n")
    with pytest.raises(InputError, match="unknown file type"):
        load_series(q, fs=1, units="rad/s")
    c = tmp_path / "b.csv"
    c.write_text("gx\n1.0\nabc\n")
    with pytest.raises(InputError, match="not a number"):
        load_series(c, fs=1, units="rad/s")
    with pytest.raises(FileNotFoundError):
        load_series(tmp_path / "none.npy", fs=1, units="rad/s")
    junk = tmp_path / "junk.npy"
    junk.write_bytes(b"not numpy at all")
    with pytest.raises(InputError, match="not a readable"):
        load_series(junk, fs=1, units="rad/s")
