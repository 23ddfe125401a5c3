"""One definition of a log's sample step: ``logio._timestamps.median_step`` (the median of the
POSITIVE differences of the times), used wherever the package needs a log's step or rate.

A log whose timestamps repeat (two samples written under one time, a logger's coarse clock)
has half or more of its differences at zero: the plain ``median(diff(t))`` is then 0, a rate
of infinity, where the log's step is the spacing of its distinct times.
"""

import ast
import pathlib

import numpy as np
from pymavlink import mavutil

import driftkf
from driftkf.correction._metrics import inter_imu_lowpass_rms
from driftkf.logio import write_dataflash
from driftkf.logio._timestamps import median_step

PACKAGE = pathlib.Path(driftkf.__file__).parent

#: Modules allowed a median of differences that is not a log's step, and what it is there.
NOT_A_LOG_STEP = {
    "evaluation.py": "the spacing of the forecast origins",
    "correction/_validation.py": "the spacing of the validation origins",
}


def _median_of_diffs(tree):
    """Lines of ``np.median(np.diff(...))`` (any spelling of the two calls) in a module."""
    lines = []
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Call) and node.args):
            continue
        inner = node.args[0]
        if (
            isinstance(node.func, ast.Attribute)
            and node.func.attr == "median"
            and isinstance(inner, ast.Call)
            and isinstance(inner.func, ast.Attribute)
            and inner.func.attr == "diff"
        ):
            lines.append(node.lineno)
    return lines


def test_no_other_definition_of_a_log_step_in_the_package():
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel == "logio/_timestamps.py":
            continue
        lines = _median_of_diffs(ast.parse(path.read_text(encoding="utf-8")))
        if lines and rel not in NOT_A_LOG_STEP:
            found[rel] = lines
    assert found == {}, f"use logio._timestamps.median_step for a log's step: {found}"


def test_the_scan_finds_a_median_of_differences():
    tree = ast.parse("import numpy as np\ndt = float(np.median(np.diff(t[sel])))\n")
    assert _median_of_diffs(tree) == [2]


def _repeated_times(n, fs):
    """``n`` distinct times at ``fs`` Hz, every one written twice (2n samples)."""
    return np.repeat(1.0 + np.arange(n) / fs, 2)


def test_written_rate_of_a_log_with_repeated_timestamps(tmp_path):
    """write_dataflash's GHz field is the rate of the distinct times (read by pymavlink)."""
    t = _repeated_times(500, 50.0)
    assert np.median(np.diff(t)) == 0.0  # what the plain median made of it
    rng = np.random.default_rng(1)
    imu = {"t": t, "gyro": rng.standard_normal((t.size, 3)) * 1e-3, "accel": np.zeros((t.size, 3))}
    path = tmp_path / "repeated.bin"
    write_dataflash(path, [imu])
    mlog = mavutil.mavlink_connection(str(path))
    msg = mlog.recv_match(type="IMU")
    assert msg is not None and msg.GHz == round(1.0 / median_step(t)) == 50


def test_inter_imu_metric_of_imus_with_repeated_timestamps():
    """The low-pass runs at the rate of A's distinct times (the plain median gave 1/0)."""
    rng = np.random.default_rng(2)
    t_a = _repeated_times(4000, 100.0)
    t_b = 1.0 + np.arange(4000) / 100.0
    common = np.cumsum(rng.standard_normal(t_b.size)) * 1e-4
    a = np.repeat(common, 2) + rng.standard_normal(t_a.size) * 1e-3
    b = common + rng.standard_normal(t_b.size) * 1e-3
    res = inter_imu_lowpass_rms(t_a, a, a, t_b, b, b, cutoff=0.1)
    assert res is not None and res["samples"] == t_a.size
    assert np.isfinite(res["raw_rms"]) and res["raw_rms"] == res["corrected_rms"]
    # a cut-off above the distinct times' Nyquist rate (50 Hz) is refused, as for any log
    assert inter_imu_lowpass_rms(t_a, a, a, t_b, b, b, cutoff=60.0) is None
