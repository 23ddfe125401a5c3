"""Formatting float tables as CSV rows, fast and exactly (17 significant digits).

No longer on the ``correct`` path: ``corrected.csv`` is written by Arrow
(:func:`driftkf.correction._outputs.write_csv`, shortest round-trip floats).
This is the previous writer, kept as the reference that tests/test_csv_writer.py
checks the new file against (values equal bit for bit); it is compiled only
when called.

``numpy.savetxt`` formats about 2 million numbers per second; an hour of two
400 Hz IMUs is 37 million numbers in ``corrected.csv``. This compiled
formatter writes each value as ``d.dddddddddddddddde-05``: the correctly
rounded 17-significant-digit decimal, which reads back to the same float64
(17 digits always round-trip). The decimal mantissa ``round(|x| 10^k)`` is
computed in double-double arithmetic (Dekker's exact product with a
two-part ``10^k``), so it is exact except within 1e-15 of a rounding tie.
NaN is written ``nan``; zero ``0``; values outside 1e-280..1e280 (never seen
in gyro data) make the chunk fall back to ``numpy.savetxt`` with ``%.17g``.

References
----------
.. [1] T. J. Dekker, "A floating-point technique for extending the available
   precision", Numerische Mathematik 18, 1971.
"""

from __future__ import annotations

import io
import math
from fractions import Fraction

import numba
import numpy as np

__all__ = ["format_rows", "format_value"]

_K_MIN, _K_MAX = -300, 300


def _pow10_table():
    hi = np.empty(_K_MAX - _K_MIN + 1)
    lo = np.empty_like(hi)
    for i, k in enumerate(range(_K_MIN, _K_MAX + 1)):
        exact = Fraction(10) ** k
        h = float(exact)
        hi[i] = h
        lo[i] = float(exact - Fraction(h))
    return hi, lo


_P10_HI, _P10_LO = _pow10_table()
_SPLIT = 134217729.0  # 2^27 + 1


@numba.njit(cache=True, inline="always")
def _two_prod(a, b):
    p = a * b
    c = _SPLIT * a
    ah = c - (c - a)
    al = a - ah
    c = _SPLIT * b
    bh = c - (c - b)
    bl = b - bh
    err = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, err


@numba.njit(cache=True)
def _mantissa(a, e, hi, lo):
    """round(a * 10^(16 - e)) as int64 (a > 0)."""
    i = 16 - e - _K_MIN
    p, err = _two_prod(a, hi[i])
    rest = err + a * lo[i]
    base = np.int64(p)
    frac = (p - np.float64(base)) + rest
    return base + np.int64(np.floor(frac + 0.5))


@numba.njit(cache=True)
def _write_value(x, out, pos, hi, lo, digits):
    if x != x:
        out[pos] = 110
        out[pos + 1] = 97
        out[pos + 2] = 110  # nan
        return pos + 3, True
    if x == 0.0:
        out[pos] = 48
        return pos + 1, True
    a = abs(x)
    if not (1e-280 < a < 1e280):
        return pos, False
    # decimal exponent from the binary one (off by at most one, fixed below)
    f, e2 = math.frexp(a)
    e = int(math.floor((e2 - 1) * 0.30102999566398120))
    if a >= hi[e + 1 - _K_MIN]:
        e += 1
    m = _mantissa(a, e, hi, lo)
    if m >= 100000000000000000:
        e += 1
        m = _mantissa(a, e, hi, lo)
    elif m < 10000000000000000:
        e -= 1
        m = _mantissa(a, e, hi, lo)
    if m >= 100000000000000000:  # rounding carried into an 18th digit: 9.99..95 -> 1.0e+1
        m //= 10
        e += 1
    if x < 0:
        out[pos] = 45
        pos += 1
    for j in range(16, -1, -1):
        digits[j] = m % 10
        m //= 10
    last = 16
    while last > 0 and digits[last] == 0:
        last -= 1
    out[pos] = 48 + digits[0]
    pos += 1
    if last > 0:
        out[pos] = 46
        pos += 1
        for j in range(1, last + 1):
            out[pos] = 48 + digits[j]
            pos += 1
    out[pos] = 101
    pos += 1
    if e < 0:
        out[pos] = 45
        e = -e
    else:
        out[pos] = 43
    pos += 1
    if e >= 100:
        out[pos] = 48 + e // 100
        pos += 1
    out[pos] = 48 + (e // 10) % 10
    out[pos + 1] = 48 + e % 10
    return pos + 2, True


@numba.njit(cache=True, nogil=True)
def _format_table(prefix, table, hi, lo):
    n, k = table.shape
    # at most 25 bytes per value + separators and the prefix per row
    out = np.empty(n * (k * 26 + prefix.size + 2), dtype=np.uint8)
    digits = np.empty(17, dtype=np.int64)
    pos = 0
    for r in range(n):
        for j in range(prefix.size):
            out[pos] = prefix[j]
            pos += 1
        for c in range(k):
            if c > 0:
                out[pos] = 44
                pos += 1
            pos, ok = _write_value(table[r, c], out, pos, hi, lo, digits)
            if not ok:
                return out[:0], False
        out[pos] = 10
        pos += 1
    return out[:pos], True


def format_rows(label: str, table: np.ndarray) -> memoryview | bytes:
    """CSV rows ``label,v0,v1,...`` for a 2-D float table (a bytes-like buffer)."""
    table = np.ascontiguousarray(table, dtype=np.float64)
    if table.ndim != 2 or table.size == 0:
        return memoryview(b"")
    label = str(label).replace(",", "_")
    prefix = np.frombuffer((label + ",").encode(), dtype=np.uint8)
    data, ok = _format_table(prefix, table, _P10_HI, _P10_LO)
    if ok:
        return memoryview(data)
    buf = io.BytesIO()
    np.savetxt(
        buf, table, fmt=label.replace("%", "%%") + "," + ",".join(["%.17g"] * table.shape[1])
    )
    return buf.getvalue()


def format_value(x: float) -> str:
    """One value as :func:`format_rows` writes it (for tests)."""
    return bytes(format_rows("", np.array([[x]])))[1:-1].decode()
