"""Acceptance of log correction on the real DataFlash logs in ../shared/data/logs.

Every log is corrected once per session (fixture ``corrected``); the tests
then check the outputs with pymavlink, independently of driftkf's reader:

- the corrected log parses with pymavlink into the same message sequence;
- every non-gyro message is identical to the input's;
- each gyro field differs from the input's by exactly the drift reported in
  corrected.csv;
- the input file is unchanged (hash before/after);
- on logs with still segments, the corrected gyro's mean on them is smaller
  in magnitude than the raw one, per axis.
"""

import csv
import hashlib
import pathlib

import numpy as np
import pytest

pytestmark = pytest.mark.real_data

GYRO_MESSAGES = ("IMU", "IMU2", "IMU3", "GYR")
GYRO_FIELDS = ("GyrX", "GyrY", "GyrZ")
#: Log used to fit the model applied to logs too short (or never still) to fit their own.
DONOR = "bruno_2021-12-08_15-42-00.bin"


def _sha(path):
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


def _dataflash_logs(real_data):
    from driftkf.logio import detect_format, read_log

    out = []
    for p in sorted((real_data / "logs").iterdir()):
        try:
            if detect_format(p) != "dataflash":
                continue
            read_log(p)
        except Exception:  # no gyro data: not part of the acceptance set
            continue
        out.append(p)
    return out


@pytest.fixture(scope="session")
def donor_model(real_data):
    """A single Gauss-Markov + white-noise model, fitted on the donor log's IMU[0].GyrX."""
    from driftkf.correction import ModelSet, fit_log

    ms = fit_log(real_data / "logs" / DONOR, method="gm", channels=["IMU[0].GyrX"])
    return ModelSet({"*": ms.models["IMU[0].GyrX"]}, {"donor": DONOR})


@pytest.fixture(scope="session")
def corrected(real_data, tmp_path_factory, donor_model):
    """name -> (input path, CorrectionResult, outdir, input sha256 before the run)."""
    from driftkf._errors import ModelError
    from driftkf.correction import correct_log, write_correction

    base = tmp_path_factory.mktemp("corrected")
    out = {}
    for p in _dataflash_logs(real_data):
        before = _sha(p)
        try:
            result = correct_log(p, fit="gm")
        except ModelError:
            # no still segment long enough to fit on: use the donor's model
            result = correct_log(p, models=donor_model)
        outdir = base / p.stem
        write_correction(result, outdir, plots=False)
        out[p.name] = (p, result, outdir, before)
    return out


def test_every_dataflash_log_with_gyro_is_covered(real_data, corrected):
    names = set(corrected)
    assert len(names) >= 6
    assert {"bruno_2021-12-08_15-42-00.bin", "erle_pxf_copter_6-3-2014_1.BIN"} <= names


def _read_csv_drift(outdir):
    """imu -> {axis: drift array} from corrected.csv (rows in sample order)."""
    drift = {}
    with open(outdir / "corrected.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        for row in reader:
            d = drift.setdefault(row["imu"], {"x": [], "y": [], "z": []})
            for ax in "xyz":
                d[ax].append(float(row[f"{ax}_drift"]))
    return {k: {ax: np.array(v) for ax, v in d.items()} for k, d in drift.items()}


def _messages(path):
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path), zero_time_base=True)
    out = []
    while True:
        m = conn.recv_match()
        if m is None:
            return out
        out.append(m)


def _same(a, b):
    """Field dicts equal, NaN equal to NaN (pymavlink gives NaN for unset floats)."""
    if a.keys() != b.keys():
        return False
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, float) and isinstance(y, float) and x != x and y != y:
            continue
        if x != y:
            return False
    return True


def _imu_label(m):
    d = m.to_dict()
    if "I" in d and m.get_type() in ("IMU", "GYR"):
        return f"{m.get_type()}[{d['I']}]"
    return m.get_type()


@pytest.mark.parametrize(
    "name",
    [
        "bruno_2021-12-08_15-42-00.bin",
        "bruno_00000-2021-12-02_13-34-15.bin",
        "bruno_00061-2021-11-21_18-03-38.bin",
        "ardusub_small.BIN",
        "erle_pxf_copter_6-3-2014_1.BIN",
        "erle_pxf_rover_2-8-2014_mpu9250-ms5611_10.BIN",
        "methodic_backend_log_80k.bin",
        "pymavlink_test.BIN",
    ],
)
def test_corrected_log_matches_input_except_gyro_by_exactly_the_drift(corrected, name):
    if name not in corrected:
        pytest.skip(f"{name} not in the data folder")
    src, result, outdir, _ = corrected[name]
    dst = outdir / "corrected.bin"
    assert dst.stat().st_size == src.stat().st_size
    a, b = _messages(src), _messages(dst)
    assert len(a) == len(b) > 0
    drift = _read_csv_drift(outdir)
    corrected_imus = {c.imu for c in result.channels}
    index = {}
    n_gyro = 0
    for ma, mb in zip(a, b, strict=True):
        assert ma.get_type() == mb.get_type()
        da, db = ma.to_dict(), mb.to_dict()
        label = _imu_label(ma) if ma.get_type() in GYRO_MESSAGES else None
        if label is None or label not in corrected_imus:
            assert _same(da, db), f"non-gyro message {ma.get_type()} changed"
            continue
        k = index.get(label, 0)
        index[label] = k + 1
        for f in da:
            if f in GYRO_FIELDS:
                axis = f[-1].lower()
                # corrected = raw - drift, exactly as reported
                assert da[f] - db[f] == drift[label][axis][k], (label, f, k)
                n_gyro += 1
            else:
                assert _same({f: da[f]}, {f: db[f]}), (label, f, k)
    for label in corrected_imus:
        assert index.get(label, 0) == drift[label]["x"].size
    assert n_gyro > 0


def test_drift_is_not_trivially_zero(corrected):
    """The correction does change the gyro (else the test above proves nothing)."""
    for name, (_, result, _, _) in corrected.items():
        moved = [c for c in result.channels if c.observable and np.any(c.drift != 0)]
        assert moved, name


def test_input_logs_are_not_modified(corrected):
    for name, (src, result, _, before) in corrected.items():
        assert _sha(src) == before == result.sha256, name


@pytest.fixture(scope="session")
def corrected_still(corrected, tmp_path_factory):
    """The logs with still segments, corrected in still-segment mode.

    Logs that ``auto`` sent to the attitude mode are corrected again with
    ``reference="none"``: the acceptance criterion is about the still mode
    (the attitude mode trades the still-segment mean for the whole flight and
    gives no such guarantee; docs/correction.md shows its numbers).
    """
    from driftkf.correction import correct_log, write_correction

    base = tmp_path_factory.mktemp("still")
    out = {}
    for name, (src, result, outdir, _) in corrected.items():
        if not result.still_segments:
            continue
        if result.mode != "still":
            result = correct_log(src, fit="gm", reference="none")
            outdir = base / src.stem
            write_correction(result, outdir, plots=False, log_copy=False)
        out[name] = (src, result, outdir)
    return out


def test_still_segment_residual_mean_is_reduced_per_axis(corrected_still):
    """Corrected mean on the still segments is below the raw one in magnitude, per axis.

    Computed here from the CSV and the reader's still segments (the same the
    correction used), not from the summary.
    """
    from driftkf.logio import detect_still_segments, read_log

    checked = 0
    assert len(corrected_still) >= 5
    for name, (src, _, outdir) in corrected_still.items():
        segs = detect_still_segments(read_log(src))
        with open(outdir / "corrected.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        for imu in {r["imu"] for r in rows}:
            t = np.array([float(r["time_s"]) for r in rows if r["imu"] == imu])
            mask = np.zeros(t.shape, bool)
            for t0, t1 in segs:
                mask |= (t >= t0) & (t <= t1)
            assert mask.sum() > 50
            for ax in "xyz":
                raw = np.array([float(r[f"{ax}_raw"]) for r in rows if r["imu"] == imu])
                cor = np.array([float(r[f"{ax}_corrected"]) for r in rows if r["imu"] == imu])
                r_mean, c_mean = abs(raw[mask].mean()), abs(cor[mask].mean())
                # Where the raw mean is itself indistinguishable from zero (below
                # two standard errors of a mean of white noise), no estimate can
                # be required to beat it; the corrected one must then stay
                # inside that noise band too.
                se = raw[mask].std() / np.sqrt(mask.sum())
                if r_mean > 2 * se:
                    assert c_mean < r_mean, (name, imu, ax, r_mean, c_mean)
                else:
                    assert c_mean <= 2 * se, (name, imu, ax, r_mean, c_mean, se)
                checked += 1
    assert checked >= 12


def test_summary_reports_input_hash_mode_and_metrics(corrected):
    import json

    for _, result, outdir, before in corrected.values():
        s = json.loads((outdir / "summary.json").read_text())
        assert s["sha256"] == before
        assert s["mode"] in ("still", "attitude")
        assert s["mode_reason"]
        assert set(s["channels"]) == {c.name for c in result.channels}
        assert s["models"]["format"] == "driftkf-models"
        if s["mode"] == "still":
            assert s["in_sample"]["still"]


# the ArduSub log has 1967 packets with bad checksums between the good ones
TLOGS = ["ardusub_2023-04-18_11-03-34.tlog"]


@pytest.mark.parametrize("name", TLOGS)
def test_corrected_tlog_reencoded_with_pymavlink(real_data, tmp_path, name):
    """Same packet sequence; non-gyro messages identical; gyro fields differ by the drift."""
    from driftkf.correction import correct_log, write_correction

    src = real_data / "logs" / name
    before = _sha(src)
    result = correct_log(src, fit="gm")
    out = tmp_path / "out"
    write_correction(result, out, plots=False)
    assert _sha(src) == before
    dst = out / "corrected.tlog"
    assert dst.exists(), result.warnings
    a = [m for m in _messages(src) if m.get_type() != "BAD_DATA"]
    b = [m for m in _messages(dst) if m.get_type() != "BAD_DATA"]
    assert len(a) == len(b) > 0
    chans = {c.source: c for c in result.channels}
    index = {}
    n_changed = 0
    for ma, mb in zip(a, b, strict=True):
        t = ma.get_type()
        assert t == mb.get_type()
        da, db = ma.to_dict(), mb.to_dict()
        if not any((t, f) in chans for f in da):
            assert _same(da, db), t
            continue
        k = index.get(t, 0)
        index[t] = k + 1
        for f in da:
            c = chans.get((t, f))
            if c is None:
                assert _same({f: da[f]}, {f: db[f]}), (t, f)
            else:
                # ArduPilot's int16 mrad/s: reported drift = raw - stored, exactly
                assert da[f] * 1e-3 - db[f] * 1e-3 == c.drift[k], (t, f, k)
                n_changed += da[f] != db[f]
    assert n_changed > 0


def test_nothing_to_estimate_from_is_a_clear_error(real_data, run_cli, tmp_path):
    """A log without still segments: 'none' forbids the reference -> one-line error, exit 2,
    no output; a slow telemetry gyro without still segments is refused for the attitude mode."""
    code, _, err = run_cli(
        "correct",
        real_data / "logs" / "pymavlink_test.BIN",
        "--reference",
        "none",
        "-o",
        tmp_path / "a",
        "--quiet",
    )
    assert code == 2 and "no still segment" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "a").exists()
    code, _, err = run_cli(
        "correct", real_data / "logs" / "ardusub_small.tlog", "-o", tmp_path / "b", "--quiet"
    )
    # integrating a 2 Hz telemetry gyro is meaningless: the error says what would work instead
    assert code == 2 and "too slow for the attitude mode" in err and "--model FILE" in err
