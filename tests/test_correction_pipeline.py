"""correct_log is a straight line: the result it returns is what write_correction writes.

The drift is already ``raw - stored`` (checked against pymavlink's reading of the corrected
copy), the in-sample metrics are those of the written values, and writing changes nothing.
"""

import ast
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from driftkf._output import json_ready
from driftkf.correction import correct_log, write_correction

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "logs" / "demo.bin"


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    result = correct_log(DEMO, validate=False)
    before = {c.name: (c.drift.copy(), c.drift_std.copy()) for c in result.channels}
    metrics = _plain(result.metrics)
    warnings = list(result.warnings)
    out = tmp_path_factory.mktemp("pipeline") / "out"
    write_correction(result, out, plots=False)
    return result, before, metrics, warnings, out


def _plain(obj):
    """A JSON round trip (NaN becomes null, so equal values compare equal)."""
    return json.loads(json.dumps(json_ready(obj), allow_nan=False))


def _pymavlink_gyro(path):
    """{(instance, axis): array of the logged GyrX/Y/Z} as pymavlink reads them."""
    mlog = mavutil.mavlink_connection(str(path))
    out = {}
    while True:
        m = mlog.recv_match(type="IMU")
        if m is None:
            break
        for ax in "XYZ":
            out.setdefault((int(m.I), ax.lower()), []).append(getattr(m, f"Gyr{ax}"))
    return {k: np.array(v) for k, v in out.items()}


def test_writing_changes_nothing_in_the_result(written):
    result, before, metrics, warnings, out = written
    for c in result.channels:
        np.testing.assert_array_equal(c.drift, before[c.name][0])
        np.testing.assert_array_equal(c.drift_std, before[c.name][1])
    assert _plain(result.metrics) == metrics
    assert result.warnings == warnings
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.metrics = {}


def test_summary_metrics_are_the_results(written):
    result, _, metrics, warnings, out = written
    summary = json.loads((out / "summary.json").read_text())
    assert summary["in_sample"] == metrics
    assert summary["warnings"] == warnings


def test_drift_is_raw_minus_the_value_pymavlink_reads_from_the_copy(written):
    """Independent reader: pymavlink on the corrected copy and on the input."""
    result, _, _, _, out = written
    raw = _pymavlink_gyro(DEMO)
    stored = _pymavlink_gyro(out / "corrected.bin")
    checked = 0
    for c in result.channels:
        if not c.observable:
            continue
        k = (int(c.imu.strip("IMU[]")), c.axis)
        np.testing.assert_array_equal(c.raw, raw[k])
        ok = np.isfinite(c.raw)
        np.testing.assert_array_equal(c.drift[ok], (raw[k] - stored[k])[ok])
        assert np.any(c.drift != 0)
        checked += 1
    assert checked == len(result.channels) > 0


def _module_level_imports(path):
    tree = ast.parse(path.read_text())
    for node in tree.body:
        if isinstance(node, ast.ImportFrom):
            yield "." * node.level + (node.module or "")


def test_correction_does_not_import_fleet():
    """fleet imports correction; correction importing fleet back would be a circle."""
    for path in sorted((ROOT / "src" / "driftkf" / "correction").glob("*.py")):
        for module in _module_level_imports(path):
            assert not module.endswith("fleet"), (path.name, module)
