"""driftkf report: one self-contained HTML page; every figure embedded, every number equal to
the correction's summary.json (the HTML is parsed with the standard library's html.parser)."""

import base64
import hashlib
import html.parser
import json
import math
import pathlib

import pytest

from driftkf.cli import main

REPO = pathlib.Path(__file__).resolve().parent.parent
DEMO = REPO / "logs" / "demo.bin"
PER_UNIT = {"rad/s": 1.0, "deg/s": math.pi / 180, "deg/h": math.pi / 180 / 3600}


class _Page(html.parser.HTMLParser):
    """Images, tagged numbers and quoted summary texts of the page; external references."""

    def __init__(self):
        super().__init__()
        self.images, self.numbers, self.quotes, self.external = [], [], [], []
        self._num = self._quote = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("src", "href"):
            if key in a and not a[key].startswith("data:"):
                self.external.append(a[key])
        if tag == "link" or (tag == "script" and "src" in a):
            self.external.append(tag)
        if tag == "img":
            self.images.append(a)
        if tag == "span" and a.get("class") == "num":
            self._num = [json.loads(a["data-path"]), a["data-unit"], ""]
        if tag == "p" and "data-path" in a:
            self._quote = [json.loads(a["data-path"]), ""]

    def handle_data(self, data):
        if self._num is not None:
            self._num[2] += data
        if self._quote is not None:
            self._quote[1] += data

    def handle_endtag(self, tag):
        if tag == "span" and self._num is not None:
            self.numbers.append(tuple(self._num))
            self._num = None
        if tag == "p" and self._quote is not None:
            self.quotes.append(tuple(self._quote))
            self._quote = None


def _parse(path):
    page = _Page()
    page.feed(pathlib.Path(path).read_text(encoding="utf-8"))
    return page


def _at(obj, path):
    for key in path:
        obj = obj[key]
    return obj


def _sha(path):
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    base = tmp_path_factory.mktemp("report")
    before = _sha(DEMO)
    code = main(
        [
            "report",
            str(DEMO),
            "-o",
            str(base / "report.html"),
            "--keep",
            str(base / "corr"),
            "--quiet",
        ]
    )
    assert code == 0
    assert _sha(DEMO) == before  # the input is never modified
    return base


def _check_page(page, folder):
    summary = json.loads((folder / "summary.json").read_text())
    assert page.external == []  # self-contained
    plots = sorted(v for k, v in summary["outputs"].items() if k.startswith("plot_"))
    assert len(plots) == 3
    assert sorted(img["data-file"] for img in page.images) == plots
    for img in page.images:
        prefix = "data:image/png;base64,"
        assert img["src"].startswith(prefix)
        assert (
            base64.b64decode(img["src"][len(prefix) :]) == (folder / img["data-file"]).read_bytes()
        )
    assert page.numbers
    for path, unit, text in page.numbers:
        value = _at(summary, path)
        if unit in PER_UNIT:
            value = value / PER_UNIT[unit]
        assert float(text) == pytest.approx(value, rel=5e-3, abs=0), (path, unit)
    for path, text in page.quotes:
        assert text == _at(summary, path)
    return summary


def test_report_of_a_log_embeds_its_figures_and_numbers(made):
    page = _parse(made / "report.html")
    summary = _check_page(page, made / "corr")
    shown = {tuple(p) for p, _, _ in page.numbers}
    metrics = "in_sample" if "in_sample" in summary else "metrics"
    for name in summary[metrics]["still"]:  # every channel's still mean, raw and after
        for key in ("raw_mean", "corrected_mean"):
            assert (metrics, "still", name, key) in shown
    for name in summary[metrics]["between_imus"]:
        assert (metrics, "between_imus", name, "corrected_rms") in shown
    units = {u for p, u, _ in page.numbers if p[-1] == "raw_mean"}
    assert {"rad/s", "deg/s", "deg/h"} <= units
    val = summary.get("metrics", {}).get("validation")
    if isinstance(val, dict):  # once the validation is in summary.json
        for i, _ in enumerate(val["comparisons"]):
            assert ("metrics", "validation", "comparisons", i, "horizon_s") in shown


def test_report_of_a_correction_folder_reads_it_as_is(made, tmp_path):
    out = tmp_path / "again.html"
    assert main(["report", str(made / "corr"), "-o", str(out), "--quiet"]) == 0
    page = _parse(out)
    _check_page(page, made / "corr")
    first = _parse(made / "report.html")
    assert page.numbers == first.numbers


def test_report_refuses_existing_outputs_and_the_input(made, tmp_path, capsys):
    out = made / "report.html"
    before = out.read_bytes()
    assert main(["report", str(made / "corr"), "-o", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    assert out.read_bytes() == before
    demo = _sha(DEMO)
    assert main(["report", str(DEMO), "-o", str(DEMO), "--force"]) == 2
    assert "is the input" in capsys.readouterr().err
    assert _sha(DEMO) == demo
    # --keep only applies to a log; a folder without a summary is not a log either
    assert (
        main(
            [
                "report",
                str(made / "corr"),
                "-o",
                str(tmp_path / "x.html"),
                "--keep",
                str(tmp_path / "k"),
            ]
        )
        == 2
    )
    assert main(["report", str(tmp_path), "-o", str(tmp_path / "y.html")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("error:") == 2
    assert not (tmp_path / "x.html").exists() and not (tmp_path / "y.html").exists()


def test_report_reads_the_validation_layout(tmp_path):
    """A summary that separates in-sample metrics (``in_sample``) from the out-of-sample
    validation (``metrics.validation``, ``drift_sentence``): the page shows both, and every
    number still equals the summary's."""
    from driftkf.report import build_report

    folder = tmp_path / "corr"
    folder.mkdir()
    png = b"\x89PNG\r\n\x1a\n" + b"\x00" * 16
    (folder / "drift.png").write_bytes(png)
    comparison = {
        "imu": None,
        "horizon_s": 30.0,
        "metric": "attitude_deg",
        "method": "gm",
        "baseline": "offset",
        "best_baseline": True,
        "difference": -0.41,
        "ci_low": -0.62,
        "ci_high": -0.2,
        "n": 14,
        "verdict": "better",
    }
    summary = {
        "input": "/x/flight.bin",
        "sha256": "0" * 64,
        "log_format": "dataflash",
        "mode": "still",
        "mode_reason": "test",
        "still_segments": [[1.0, 50.0]],
        "models": {"models": {"IMU[0].GyrX": {"kind": "noise-sum", "fitted": {"dt": 0.02}}}},
        "metrics": {
            "validation": {
                "method": "gm",
                "fitted_on": "data before the first origin",
                "comparisons": [comparison],
            },
            "validation_reason": None,
        },
        "drift_sentence": "IMU[0]: the gyro drifts by about 0.0123 deg/s (44.3 deg/h); "
        "the correction helps.",
        "in_sample": {
            "still": {"IMU[0].GyrX": {"samples": 2400, "raw_mean": 2.1e-4, "corrected_mean": -3e-9}}
        },
        "warnings": [],
        "outputs": {"plot_drift": "drift.png", "summary": "summary.json"},
    }
    (folder / "summary.json").write_text(json.dumps(summary))
    out = tmp_path / "r.html"
    out.write_text(build_report(folder))
    page = _parse(out)
    assert [img["data-file"] for img in page.images] == ["drift.png"]
    assert page.quotes == [(["drift_sentence"], summary["drift_sentence"])]
    shown = {tuple(p) for p, _, _ in page.numbers}
    assert ("in_sample", "still", "IMU[0].GyrX", "raw_mean") in shown
    for key in ("horizon_s", "difference", "ci_low", "ci_high", "n"):
        assert ("metrics", "validation", "comparisons", 0, key) in shown
    for path, unit, text in page.numbers:
        value = _at(summary, path)
        value = value / PER_UNIT[unit] if unit in PER_UNIT else value
        assert float(text) == pytest.approx(value, rel=5e-3, abs=0)
    assert "better" in out.read_text()
