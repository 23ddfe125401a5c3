"""Text DataFlash logs (.log): read_log against pymavlink's DFReader_text and the binary log.

The text logs are made from the real binary logs in ../shared/data/logs by pymavlink itself:
every message ``DFReader_binary`` returns is written as ``NAME, v1, v2, ...`` (the line format
``DFReader_text`` parses), the FMT messages first as in the binary file. Two precisions:

- ``repr``: Python's shortest round-trip repr of each value. Reading it back gives the same
  double, so a float32 column (repr of a float32 widened to double) is the same float32 and a
  scaled column (``c``: int / 100) the same double: no tolerance.
- ``%.7g``: 7 significant digits, the precision of ArduPilot-style text dumps. A value read
  back is within 5e-7 relative of the written one, plus float32 rounding when stored in a
  float32 column (2**-24 relative): rtol 6e-7. Zero stays zero, so no atol is needed.
"""

import os

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import driftkf
from _logio_reference import dump_text
from driftkf import LogError
from driftkf.logio._dataflash import text

pytestmark = pytest.mark.real_data

OLD = "erle_pxf_copter_6-3-2014_1.BIN"  # TimeMS, IMU + IMU2, no instance field
NEW = "bruno_2021-12-08_15-42-00.bin"  # TimeUS, IMU with instance I
RTOL = {"repr": 0.0, "%.7g": 6e-7}


def _to_text(src, dst, precision="repr"):
    """Dump a binary log as a text log with pymavlink's messages (FMT lines included)."""
    return dump_text(src, dst, precision)


@pytest.fixture(scope="module")
def text_logs(real_data, tmp_path_factory):
    """(name, precision) -> (binary path, text path)."""
    base = tmp_path_factory.mktemp("textlogs")
    out = {}
    for name in (OLD, NEW):
        for precision in RTOL:
            tag = "repr" if precision == "repr" else "g7"
            src = real_data / "logs" / name
            out[name, precision] = (src, _to_text(src, base / f"{name}.{tag}.log", precision))
    return out


def _pymavlink_text_messages(path):
    """Message name -> list of DFMessage, from pymavlink's text reader; and its params."""
    from pymavlink import DFReader

    r = DFReader.DFReader_text(str(path), zero_time_base=True)
    msgs = {}
    while True:
        m = r.recv_msg()
        if m is None:
            break
        msgs.setdefault(m.get_type(), []).append(m)
    return msgs, dict(r.params)


def _pm_column(msgs, col, char):
    vals = [getattr(m, col) for m in msgs]
    if char in "nNZ":
        return vals
    if char == "M":  # DFReader_text leaves the mode field a string
        return np.array([int(v) for v in vals])
    if char == "a":  # DFReader_text leaves an array field the string the line holds
        return np.array([[int(x) for x in v.strip()[1:-1].split()] for v in vals])
    return np.array(vals, dtype=np.float64)


# ------------------------------------------------------------------- (a) against DFReader_text


@pytest.mark.parametrize("precision", list(RTOL))
@pytest.mark.parametrize("name", [OLD, NEW])
def test_every_message_equals_pymavlink_text_reader(text_logs, name, precision):
    _, path = text_logs[name, precision]
    log = driftkf.read_log(path)
    pm, _ = _pymavlink_text_messages(path)
    formats = log.formats_info
    counts = log.message_counts()
    for mname, msgs in pm.items():
        f = formats[mname]
        ours = log.messages(mname)
        if f.format[-1] in "nNZ" and mname != "FMT":
            # pymavlink strips a line's trailing ", " and then finds a field too few (the
            # binary log's UNIT with an empty Label): those lines are kept here, as in .bin
            # (FMT lines with empty columns pymavlink repairs, as this reader does)
            ours = ours[ours[f.columns[-1]] != b""]
        assert len(ours) == len(msgs), mname
        for col, ch in zip(f.columns, f.format, strict=True):
            ref = _pm_column(msgs, col, ch)
            if ch in "nNZ":
                assert text(ours[col]) == ref, f"{mname}.{col}"
            elif ch in "fg":
                # float32 storage, as the binary decoder: within float32 rounding of the
                # double pymavlink parses (exact for repr text)
                assert_allclose(
                    ours[col].astype(np.float64),
                    ref,
                    rtol=2.0**-24,
                    atol=0,
                    err_msg=f"{mname}.{col}",
                )
            else:
                assert_array_equal(
                    ours[col].astype(np.float64), ref.astype(np.float64), err_msg=f"{mname}.{col}"
                )
    assert set(counts) <= set(pm) | {"UNIT"}


@pytest.mark.parametrize("name", [OLD, NEW])
def test_channels_equal_pymavlink_text_reader(text_logs, name):
    _, path = text_logs[name, "repr"]
    log = driftkf.read_log(path)
    pm, params = _pymavlink_text_messages(path)
    assert log.params == pytest.approx(params, rel=0, abs=0)
    chans = list(log.channels.values()) + list(log.references.values())
    assert any(c.kind == "gyro" for c in chans) and any(c.kind == "gyro_bias" for c in chans)
    for c in chans:
        mname, col = c.source
        msgs = pm[mname]
        label = c.name.rsplit(".", 1)[0]
        if "[" in label:
            inst_col = log.formats_info[mname].instance_field or "I"
            inst = label[label.index("[") + 1 : -1]
            msgs = [m for m in msgs if str(getattr(m, inst_col)) == inst]
        tcol = "SampleUS" if mname in ("GYR", "ACC") else log.formats_info[mname].columns[0]
        tscale = 1e-3 if tcol == "TimeMS" else 1e-6
        assert len(c) == len(msgs), c.name
        assert_allclose(
            c.values,
            np.array([getattr(m, col) for m in msgs]) * c.scale,
            rtol=1e-15,
            atol=0,
            err_msg=c.name,
        )
        assert_allclose(
            c.times,
            np.array([getattr(m, tcol) for m in msgs]) * tscale - log.time_origin,
            rtol=0,
            atol=1e-9,
            err_msg=c.name,
        )


ISB_LOGS = ["bruno_00061-2021-11-21_18-03-38.bin", "methodic_backend_log_80k.bin"]


@pytest.mark.parametrize("name", ISB_LOGS)
def test_array_fields_equal_pymavlink_text_reader_and_the_binary_log(real_data, tmp_path, name):
    # ISBD's x, y, z are 'a' fields (int16[32]): written "[v1 ... v32]" as Mission Planner
    # does; DFReader_text returns that string, whose integers must be ours, and the binary
    # log's own values (pymavlink's DFReader_binary) too
    from pymavlink import DFReader

    src = real_data / "logs" / name
    path = _to_text(src, tmp_path / f"{name}.log")
    log = driftkf.read_log(path)
    pm, _ = _pymavlink_text_messages(path)
    rb = DFReader.DFReader_binary(str(src), zero_time_base=True)
    binary = []
    while (m := rb.recv_match(type="ISBD")) is not None:
        binary.append(m)
    ours = log.messages("ISBD")
    assert len(ours) == len(pm["ISBD"]) == len(binary) > 0
    f = log.formats_info["ISBD"]
    for col, ch in zip(f.columns, f.format, strict=True):
        ref = _pm_column(pm["ISBD"], col, ch)
        assert_array_equal(ours[col], ref, err_msg=col)
        if ch == "a":
            assert ours[col].shape == (len(binary), 32) and ours[col].dtype == np.int16
            assert_array_equal(ours[col], np.array([list(getattr(m, col)) for m in binary]))
    # the burst channels are the binary log's, value for value
    b = driftkf.read_log(src)
    isb = [k for k in b.channels if k.startswith("ISBD[")]
    assert isb
    for k in isb:
        assert_array_equal(log.channels[k].values, b.channels[k].values, err_msg=k)
        assert_array_equal(log.channels[k].times, b.channels[k].times, err_msg=k)


@pytest.mark.parametrize(
    "bad",
    ["[1 2 3]", "1 2 3", "[" + " ".join(["40000"] * 32) + "]", "[" + " ".join(["x"] * 32) + "]"],
)
def test_malformed_array_field_is_a_skipped_line(real_data, tmp_path, bad):
    src = real_data / "logs" / ISB_LOGS[1]
    lines = _to_text(src, tmp_path / "isb.log").read_text().splitlines()
    k = next(i for i, x in enumerate(lines) if x.startswith("ISBD, "))
    fields = lines[k].split(", ")
    fields[4] = bad  # the x array
    lines[k] = ", ".join(fields)
    path = tmp_path / "bad.log"
    path.write_text("\n".join(lines) + "\n")
    log, full = driftkf.read_log(path), driftkf.read_log(tmp_path / "isb.log")
    assert log.message_counts()["ISBD"] == full.message_counts()["ISBD"] - 1
    assert any(
        "1 line(s) skipped (0 with too few fields, 1 with bad values" in w for w in log.warnings
    )


# ------------------------------------------------------------------ (b) against the binary log


@pytest.mark.parametrize("precision", list(RTOL))
@pytest.mark.parametrize("name", [OLD, NEW])
def test_text_log_reads_as_the_binary_log(text_logs, name, precision):
    src, path = text_logs[name, precision]
    t, b = driftkf.read_log(path), driftkf.read_log(src)
    rtol = RTOL[precision]
    assert t.format == b.format == "dataflash"
    assert [i.name for i in t.imus] == [i.name for i in b.imus]
    assert sorted(t.channels) == sorted(b.channels)
    assert sorted(t.references) == sorted(b.references)
    for key in list(b.channels) + list(b.references):
        x = t.channels.get(key) or t.references[key]
        y = b.channels.get(key) or b.references[key]
        assert (x.units, x.kind, x.axis, x.source) == (y.units, y.kind, y.axis, y.source)
        assert_array_equal(x.rows, y.rows)
        assert_array_equal(x.times, y.times)  # integer timestamps: exact
        assert_allclose(x.values, y.values, rtol=rtol, atol=0, err_msg=key)
        assert (x.dead, len(x.gaps), x.duplicates, x.backwards) == (
            y.dead,
            len(y.gaps),
            y.duplicates,
            y.backwards,
        )
    assert t.params.keys() == b.params.keys()
    assert_allclose(list(t.params.values()), list(b.params.values()), rtol=rtol, atol=0)
    assert t.armed == b.armed
    assert t.time_origin == b.time_origin
    assert t.gyro_offsets.keys() == b.gyro_offsets.keys()
    # every message type, array fields' (ISBD) included, with the same count
    assert t.message_counts() == b.message_counts()
    for n, f in t.formats_info.items():
        assert f.instance_field == b.formats_info[n].instance_field
        assert f.units == b.formats_info[n].units


@pytest.fixture(scope="module")
def corrected_text(text_logs, tmp_path_factory):
    """precision -> (input text log, output folder, written, result) of driftkf correct on
    the text dump of NEW."""
    from driftkf.correction import ModelSet, correct_log, fit_log, write_correction

    out = {}
    for precision in RTOL:
        _, path = text_logs[NEW, precision]
        ms = fit_log(path, method="gm", channels=["IMU[0].GyrX"])  # one fit: keeps it fast
        result = correct_log(path, models=ModelSet({"*": ms.models["IMU[0].GyrX"]}, {}))
        folder = tmp_path_factory.mktemp("corrected") / "out"
        written = write_correction(result, folder, plots=False)
        out[precision] = (path, folder, written, result)
    return out


@pytest.mark.parametrize("precision", list(RTOL))
def test_corrected_text_log_changes_only_the_gyro_fields(corrected_text, precision):
    path, folder, written, result = corrected_text[precision]
    assert written["log"] == "corrected.log"
    src = path.read_bytes().split(b"\n")
    dst = (folder / "corrected.log").read_bytes().split(b"\n")
    assert len(src) == len(dst)
    fmt = next(x for x in src if x.startswith(b"FMT, ") and x.split(b", ")[3] == b"IMU")
    columns = b", ".join(fmt.split(b", ")[5:]).decode().split(",")
    gyro = {columns.index(c) + 1 for c in ("GyrX", "GyrY", "GyrZ")}
    changed = 0
    for a, b in zip(src, dst, strict=True):
        if a == b:
            continue
        fa, fb = a.split(b", "), b.split(b", ")
        assert fa[0] == b"IMU" and len(fa) == len(fb), a
        assert {k for k, (x, y) in enumerate(zip(fa, fb, strict=True)) if x != y} <= gyro, a
        changed += 1
    assert changed > 0.9 * sum(x.startswith(b"IMU, ") for x in src)
    # the same number formatting: repr dumps stay round-trip, %.7g stays 7 digits
    from driftkf.logio._dataflash_text_writer import _significant_digits

    digits = {
        _significant_digits(f.decode())
        for a, b in zip(src, dst, strict=True)
        if a != b
        for f, g in zip(a.split(b", "), b.split(b", "), strict=True)
        if f != g
    }
    assert max(digits) <= 7 if precision == "%.7g" else max(digits) >= 16


@pytest.mark.parametrize("precision", list(RTOL))
def test_corrected_text_log_reads_in_pymavlink_as_corrected_csv(corrected_text, precision):
    import csv

    _, folder, _, result = corrected_text[precision]
    pm, _ = _pymavlink_text_messages(folder / "corrected.log")
    with open(folder / "corrected.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    checked = 0
    for c in result.channels:
        if not c.observable or c.source[0] != "IMU":
            continue
        imu = c.name.rsplit(".", 1)[0]
        want = np.array([float(r[f"{c.axis}_corrected"]) for r in table if r["imu"] == imu])
        logged = np.array([getattr(m, c.source[1]) for m in pm["IMU"]])[c.rows]
        # the text holds the value at its precision; corrected.csv the float32 it reads
        # back as (exact for round-trip text)
        rtol = 0.0 if precision == "repr" else 2.0**-24
        assert_allclose(logged, want, rtol=rtol, atol=0, err_msg=c.name)
        assert np.any(c.drift != 0), c.name
        checked += 1
    assert checked >= 3


def test_binary_rewriter_refuses_a_text_log(text_logs, tmp_path):
    _, path = text_logs[NEW, "repr"]
    with pytest.raises(LogError, match="text DataFlash"):
        driftkf.logio.rewrite_dataflash(path, tmp_path / "x.bin", {})


@pytest.mark.parametrize(
    "repl",
    [
        {("IMU", "Nope"): [0.0]},
        {("NOPE", "GyrX"): [0.0]},
        {("IMU", "GyrX"): [0.0, 1.0]},
        {"IMU": [0.0]},
    ],
)
def test_text_rewriter_bad_replacement_is_a_log_error(text_logs, tmp_path, repl):
    from driftkf.logio._dataflash_text_writer import rewrite_dataflash_text

    _, path = text_logs[NEW, "repr"]
    with pytest.raises(LogError):
        rewrite_dataflash_text(path, tmp_path / "x.log", repl)
    assert not (tmp_path / "x.log").exists()


@pytest.mark.parametrize("link", ["same", "symlink", "hardlink"])
def test_text_rewriter_refuses_to_write_over_its_input(text_logs, tmp_path, link):
    # the output may name the input through a link: refused, and the input unchanged
    from driftkf.logio._dataflash_text_writer import rewrite_dataflash_text

    _, src = text_logs[NEW, "repr"]
    path = tmp_path / "in.log"
    path.write_bytes(src.read_bytes())
    before = path.read_bytes()
    dst = {"same": path, "symlink": tmp_path / "sym.log", "hardlink": tmp_path / "hard.log"}[link]
    if link == "symlink":
        dst.symlink_to(path)
    elif link == "hardlink":
        os.link(path, dst)
    gyr = driftkf.read_log(path).messages("IMU")["GyrX"].astype(np.float64)
    with pytest.raises(LogError, match="must not be the input"):
        rewrite_dataflash_text(path, dst, {("IMU", "GyrX"): gyr + 1e-3}, force=True)
    assert path.read_bytes() == before


@pytest.mark.parametrize("precision", list(RTOL))
def test_text_copy_planned_without_writing_then_written_as_planned(text_logs, tmp_path, precision):
    """plan_dataflash_text writes nothing; writing its plan gives rewrite_dataflash_text's
    bytes, and pymavlink reads the planned stored values back from the copy."""
    from driftkf.logio._dataflash_text_writer import (
        plan_dataflash_text,
        rewrite_dataflash_text,
        write_dataflash_text,
    )

    _, path = text_logs[NEW, precision]
    gyr = driftkf.read_log(path).messages("IMU")["GyrX"].astype(np.float64)
    repl = {("IMU", "GyrX"): gyr + 1.234567e-3}
    before = sorted(tmp_path.iterdir())
    plan = plan_dataflash_text(path, repl)
    assert sorted(tmp_path.iterdir()) == before
    write_dataflash_text(path, tmp_path / "planned.log", plan)
    stored = rewrite_dataflash_text(path, tmp_path / "whole.log", repl)
    assert (tmp_path / "planned.log").read_bytes() == (tmp_path / "whole.log").read_bytes()
    assert_array_equal(stored[("IMU", "GyrX")], plan.stored[("IMU", "GyrX")])
    pm, _ = _pymavlink_text_messages(tmp_path / "planned.log")
    read_back = np.array([m.GyrX for m in pm["IMU"]])
    # pymavlink reads the text as a double; the plan holds it cast to the column's float32
    assert_array_equal(read_back.astype(np.float32), plan.stored[("IMU", "GyrX")])
    assert np.any(plan.stored[("IMU", "GyrX")] != gyr)


# ---------------------------------------------------------------------------------- bad input


def _lines(text_logs):
    _, path = text_logs[NEW, "repr"]
    return path.read_text().splitlines()


def _channels_equal(a, b):
    assert sorted(a.channels) == sorted(b.channels)
    for k, c in b.channels.items():
        assert_array_equal(a.channels[k].values, c.values)
        assert_array_equal(a.channels[k].times, c.times)


def test_truncated_last_line_is_skipped_and_counted(text_logs, tmp_path):
    lines = _lines(text_logs)
    last = lines[-1]
    cut = last[: last.index(", ", len(last) // 2)]  # ends mid-line: too few fields
    path = tmp_path / "trunc.log"
    path.write_text("\n".join(lines[:-1] + [cut]))
    log = driftkf.read_log(path)
    full = driftkf.read_log(text_logs[NEW, "repr"][1])
    name = last.split(", ")[0]
    assert log.message_counts()[name] == full.message_counts()[name] - 1
    assert any("1 line(s) skipped (1 with too few fields" in w for w in log.warnings)


def test_garbage_lines_are_skipped_and_counted(text_logs, tmp_path):
    lines = _lines(text_logs)
    imu = next(x for x in lines if x.startswith("IMU, "))
    garbage = [
        "garbage ### line",
        "IMU, 1, 2",  # too few fields
        imu.replace(", ", ", x", 3),  # non-numeric
        "IMU, " + ", ".join(["99999999999999999999999"] * 20),  # out of range
        "\ufffd\ufffd\x00\x01 binary junk",
        "NOPE, 1, 2, 3",
    ]  # unknown type
    mixed = []
    step = len(lines) // (len(garbage) + 1)
    for i, line in enumerate(lines):
        mixed.append(line)
        if i % step == step // 2 and i // step < len(garbage):
            mixed.append(garbage[i // step])
    path = tmp_path / "garbage.log"
    path.write_text("\n".join(mixed) + "\n")
    log = driftkf.read_log(path)
    _channels_equal(log, driftkf.read_log(text_logs[NEW, "repr"][1]))
    assert log._source.skipped_lines == len(garbage)
    assert any(
        f"{len(garbage)} line(s) skipped (1 with too few fields, 2 with bad values" in w
        for w in log.warnings
    )


@pytest.mark.parametrize(
    "content",
    [
        "",
        "\n\n  \n",
        "hello, this is not a log\n" * 50,
        "FMT, 128, 89\nIMU, 1, 2\n",
        "FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format,Columns\n",
    ],
)
def test_not_a_usable_text_log_is_one_line_exit_2(tmp_path, run_cli, content):
    path = tmp_path / "bad.log"
    path.write_text(content)
    with pytest.raises(LogError):
        driftkf.read_log(path)
    code, out, err = run_cli("inspect", path)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_comma_only_delimiter_reads_the_same(text_logs, tmp_path):
    # "NAME,v1,v2" (no space): pymavlink's other delimiter; FMT's Columns keep their commas
    src, path = text_logs[NEW, "repr"]
    tight = tmp_path / "tight.log"
    tight.write_text(path.read_text().replace(", ", ","))
    log, ref = driftkf.read_log(tight), driftkf.read_log(src)
    _channels_equal(log, ref)
    assert log.params == ref.params
    assert log.formats_info["IMU"].columns == ref.formats_info["IMU"].columns
    assert log.formats_info["IMU"].instance_field == "I"


def test_text_log_detected_by_content_not_extension(text_logs, tmp_path):
    _, path = text_logs[OLD, "repr"]
    renamed = tmp_path / "flight.bin"
    renamed.write_bytes(b"\n\n" + path.read_bytes())  # blank lines first: still detected
    assert driftkf.logio.detect_format(renamed) == "dataflash-text"
    _channels_equal(driftkf.read_log(renamed), driftkf.read_log(path))


# ------------------------------------------------------------------ redefinition, byte order mark


def test_second_fmt_line_keeps_the_messages_of_both_definitions(text_logs, tmp_path):
    # an IMU FMT line with one more column in the middle of the log, the IMU lines after it
    # carrying that column: both parts are kept, in file order, as pymavlink's text reader
    # (which reads each line with the FMT line last seen) returns them
    lines = _lines(text_logs)
    k = next(i for i, x in enumerate(lines) if x.startswith("FMT, ") and x.split(", ")[3] == "IMU")
    fields = lines[k].split(", ")
    imu_lines = [i for i, x in enumerate(lines) if x.startswith("IMU, ")]
    at = imu_lines[len(imu_lines) // 2]
    redef = ", ".join(
        fields[:2] + [str(int(fields[2]) + 4), "IMU", fields[4] + "f", ", ".join(fields[5:]) + ",X"]
    )
    mixed = (
        lines[:at] + [redef] + [x + ", 0.125" if x.startswith("IMU, ") else x for x in lines[at:]]
    )
    path = tmp_path / "redef.log"
    path.write_text("\n".join(mixed) + "\n")
    log = driftkf.read_log(path)
    assert any("redefined" in w for w in log.warnings)
    imu = log.messages("IMU")
    pm, _ = _pymavlink_text_messages(path)
    assert len(imu) == len(pm["IMU"]) == len(imu_lines)
    before = imu_lines.index(at)
    for col in ("TimeUS", "I", "GyrX", "AccZ", "T"):
        assert_array_equal(
            imu[col].astype(np.float64),
            np.array([float(getattr(m, col)) for m in pm["IMU"]]),
            err_msg=col,
        )
    assert np.isnan(imu["X"][:before]).all() and np.all(imu["X"][before:] == 0.125)
    # the channels come out in file order from both parts, as from the undamaged log
    _channels_equal(log, driftkf.read_log(text_logs[NEW, "repr"][1]))


def test_repeated_identical_fmt_line_is_no_redefinition(text_logs, tmp_path):
    lines = _lines(text_logs)
    fmt = next(x for x in lines if x.startswith("FMT, ") and x.split(", ")[3] == "IMU")
    path = tmp_path / "again.log"
    path.write_text("\n".join(lines[: len(lines) // 2] + [fmt] + lines[len(lines) // 2 :]) + "\n")
    log = driftkf.read_log(path)
    assert not any("redefined" in w or "layouts" in w for w in log.warnings)
    _channels_equal(log, driftkf.read_log(text_logs[NEW, "repr"][1]))


def test_text_log_with_a_utf8_byte_order_mark(text_logs, tmp_path, run_cli):
    _, path = text_logs[NEW, "repr"]
    bom = tmp_path / "bom.log"
    bom.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    assert driftkf.logio.detect_format(bom) == "dataflash-text"
    log, ref = driftkf.read_log(bom), driftkf.read_log(path)
    _channels_equal(log, ref)
    assert log.params == ref.params and log.message_counts() == ref.message_counts()
    assert_array_equal(log.offsets("IMU"), ref.offsets("IMU") + 3)  # offsets in the file
    # pymavlink's text reader starts at the first "FMT, " and reads the same messages
    pm, _ = _pymavlink_text_messages(bom)
    assert len(pm["IMU"]) == log.message_counts()["IMU"]
    code, out, err = run_cli("inspect", bom)
    assert code == 0 and "IMU[0].GyrX" in out


# ------------------------------------------- the vectorised reader against the per-line reader


def _same_decode(data):
    """The fast (per-type, pyarrow) decode of ``data`` equals the per-line one in every
    array, dtype, offset, count and warning."""
    from driftkf.logio._dataflash_text import decode_dataflash_text_data

    fast = decode_dataflash_text_data(data, "x.log")
    slow = decode_dataflash_text_data(data, "x.log", fast=False)
    assert fast.names == slow.names
    assert fast.warnings == slow.warnings
    assert (fast.skipped_lines, fast.skipped_bytes) == (slow.skipped_lines, slow.skipped_bytes)
    for name in slow.names:
        a, b = fast.messages(name), slow.messages(name)
        assert a.dtype == b.dtype, name
        for col in b.dtype.names:
            assert_array_equal(a[col], b[col], err_msg=f"{name}.{col}")
        assert_array_equal(fast.offsets(name), slow.offsets(name))
    return fast


@pytest.mark.parametrize("precision", list(RTOL))
@pytest.mark.parametrize("name", [OLD, NEW])
def test_vectorised_reader_equals_per_line_reader(text_logs, name, precision):
    log = _same_decode(text_logs[name, precision][1].read_bytes())
    assert sum(log.counts.values()) > 1000


# fields Python's float/int and pyarrow's casts may read differently, each put into one
# IMU line: the fast path must either read them as the per-line reader does or hand the
# lines to it
ODD_FIELDS = [
    "0x10",
    "05",
    "+5",
    "1e2",
    "1.0",
    "-0",
    " 5",
    "5 ",
    "",
    "1_0",
    "nan",
    "-inf",
    "infinity",
    ".5",
    "5.",
    "1e400",
    "\t5",
    "99999999999999999999",
    "-1",
    "１",
]


@pytest.mark.parametrize("field", ODD_FIELDS)
@pytest.mark.parametrize("column", [0, 1, 3])  # TimeUS (Q), I (B), GyrX (f)
def test_odd_field_reads_as_the_per_line_reader(text_logs, field, column):
    lines = _lines(text_logs)
    rows = [i for i, x in enumerate(lines) if x.startswith("IMU, ")]
    i = rows[len(rows) // 2]
    fields = lines[i].split(", ")
    fields[column + 1] = field
    lines[i] = ", ".join(fields)
    _same_decode(("\n".join(lines) + "\n").encode("utf-8"))


@pytest.mark.parametrize("how", ["crlf", "comma_only", "lead_blank", "no_final_newline"])
def test_line_layouts_read_as_the_per_line_reader(text_logs, how):
    lines = _lines(text_logs)
    if how == "crlf":
        data = "\r\n".join(lines) + "\r\n"
    elif how == "comma_only":
        data = "\n".join(x.replace(", ", ",") for x in lines) + "\n"
    elif how == "lead_blank":
        data = "\n".join((" " + x if k % 97 == 5 else x) for k, x in enumerate(lines)) + "\n"
    else:
        data = "\n".join(lines)
    _same_decode(data.encode("utf-8"))
