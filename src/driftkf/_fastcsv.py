"""Formatting numeric tables as CSV rows, exactly (17 significant digits round-trip float64)."""

from __future__ import annotations

import io

import numpy as np

__all__ = ["format_rows"]


def format_rows(label, table):
    """CSV rows ``label,v0,v1,...`` for a 2-D float table; NaN is written as ``nan``."""
    table = np.asarray(table, dtype=np.float64)
    if table.size == 0:
        return b""
    label = str(label).replace(",", "_").replace("%", "%%")
    fmt = label + "," + ",".join(["%.17g"] * table.shape[1])
    buf = io.BytesIO()
    np.savetxt(buf, table, fmt=fmt)
    return buf.getvalue()
