"""One self-contained HTML page about a log's gyro drift: ``driftkf report``.

The page is built from a correction output folder (what ``driftkf correct LOG
-o OUTDIR`` / :func:`driftkf.write_correction` writes): its ``summary.json``
gives every number and its PNG figures are embedded as base64 images, so the
page is one file a user can send to a colleague. Nothing is recomputed: a
number on the page is a number of ``summary.json`` (in rad/s and converted to
deg/s and deg/h), and each carries the JSON path it comes from
(``data-path``), which is how the tests check them.

:func:`write_report` takes either such a folder or a log; for a log it runs
the correction exactly as ``driftkf correct`` does (:func:`correct_log` then
:func:`write_correction`, into a temporary folder unless ``keep`` names one)
and builds the page from that folder.
"""

from __future__ import annotations

import base64
import html
import json
import os
import tempfile
from typing import Any

from ._errors import InputError
from ._output import atomic_write_text, check_output
from ._units import RATE_UNITS
from .correction import correct_log, write_correction

__all__ = ["build_report", "write_report", "is_correction_folder"]

_SUMMARY = "summary.json"

# figure file -> what it shows (the figures a correction folder may hold, in page order)
_FIGURES = {
    "raw_vs_corrected.png": "Raw and corrected gyro, the correction itself (drift estimate with "
    "its ±2 sigma band) and a zoom where the correction is visible.",
    "drift.png": "Drift estimate per sensor and axis, with its ±2 sigma band.",
    "allan.png": "Allan deviation on the longest still segment, before and after correction: "
    "the corrected curve keeps falling where the raw one flattens or rises "
    "(bias instability, rate random walk).",
}

_CSS = """body{font-family:sans-serif;max-width:1300px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:0.5em 0 1.5em}td,th{border:1px solid #ccc;padding:3px 8px;
text-align:right}th{background:#f2f2f2}td.l,th.l{text-align:left}img{max-width:100%;
border:1px solid #ddd}.lead{font-size:1.1em;background:#f6f8fa;padding:0.8em;border-radius:4px}
.warn{color:#8a4b00}code{background:#f2f2f2;padding:0 3px}"""


def is_correction_folder(path: str | os.PathLike[str]) -> bool:
    """True when ``path`` is a folder holding a correction's ``summary.json``."""
    return os.path.isdir(path) and os.path.isfile(os.path.join(path, _SUMMARY))


# ------------------------------------------------------------------------------ pieces


def _esc(text):
    return html.escape(str(text), quote=True)


def _num(value, path, unit="rad/s", to=None):
    """A number of summary.json at ``path``, shown in ``to`` (default its own ``unit``)."""
    if value is None:
        return "-"
    to = to or unit
    shown = float(value)
    if unit in RATE_UNITS and to in RATE_UNITS:
        shown = shown * RATE_UNITS[unit] / RATE_UNITS[to]
    text = str(value) if isinstance(value, int) else f"{shown:.3g}"
    return (
        f'<span class="num" data-path="{_esc(json.dumps(path))}" data-unit="{_esc(to)}">'
        f"{text}</span>"
    )


def _rate3(value, path):
    """rad/s, deg/s and deg/h cells of one rate."""
    return "".join(f"<td>{_num(value, path, 'rad/s', u)}</td>" for u in ("rad/s", "deg/s", "deg/h"))


def _table(head, rows, left=1):
    ths = "".join(
        f'<th class="{"l" if i < left else ""}">{_esc(h)}</th>' for i, h in enumerate(head)
    )
    return f"<table><tr>{ths}</tr>" + "".join(f"<tr>{r}</tr>" for r in rows) + "</table>"


def _in_sample(summary):
    """(path prefix, metrics measured on the data itself): ``in_sample`` where the summary
    separates them from the out-of-sample validation, else ``metrics``."""
    if isinstance(summary.get("in_sample"), dict):
        return ["in_sample"], summary["in_sample"]
    return ["metrics"], summary.get("metrics") or {}


def _headline(summary):
    """The plain-language answer: how much does the gyro drift, does the correction help."""
    prefix, metrics = _in_sample(summary)
    parts = []
    sentence = summary.get("drift_sentence")
    if sentence:
        parts.append(
            f'<p class="lead" data-path="{_esc(json.dumps(["drift_sentence"]))}">'
            f"{_esc(sentence)}</p>"
        )
    still = metrics.get("still") or {}
    if still:
        worst_raw = max(still, key=lambda k: abs(still[k]["raw_mean"] or 0.0))
        worst_cor = max(still, key=lambda k: abs(still[k]["corrected_mean"] or 0.0))
        p_raw = prefix + ["still", worst_raw, "raw_mean"]
        p_cor = prefix + ["still", worst_cor, "corrected_mean"]
        parts.append(
            '<p class="lead">How much does the gyro drift? On the still segments (where a '
            "perfect gyro reads zero) the raw gyro reads up to "
            f"{_num(still[worst_raw]['raw_mean'], p_raw, to='deg/s')} deg/s "
            f"({_num(still[worst_raw]['raw_mean'], p_raw, to='deg/h')} deg/h, "
            f"{_esc(worst_raw)}). Does the correction help? After it, the largest still-segment "
            f"mean is {_num(still[worst_cor]['corrected_mean'], p_cor, to='deg/h')} deg/h "
            f"({_esc(worst_cor)}). These are measured on the data the models were fitted on "
            "(in sample)"
            + (
                "; the out-of-sample validation is below."
                if _validation(summary)
                else "; no out-of-sample validation is in this summary."
            )
            + "</p>"
        )
    elif not sentence:
        parts.append(
            '<p class="lead">No still segment in this log: the drift cannot be read '
            "off a still gyro; see the drift figures"
            + (
                " and the out-of-sample validation below"
                if _validation(summary)
                else " (this summary has no out-of-sample validation)"
            )
            + ".</p>"
        )
    return "".join(parts)


def _still_table(summary):
    prefix, metrics = _in_sample(summary)
    still = metrics.get("still") or {}
    if not still:
        return ""
    rows = []
    for name, m in still.items():
        p = prefix + ["still", name]
        rows.append(
            f'<td class="l">{_esc(name)}</td>'
            + _rate3(m["raw_mean"], p + ["raw_mean"])
            + _rate3(m["corrected_mean"], p + ["corrected_mean"])
            + f"<td>{_num(m['samples'], p + ['samples'], 'samples')}</td>"
        )
    head = [
        "channel",
        "raw [rad/s]",
        "raw [deg/s]",
        "raw [deg/h]",
        "corrected [rad/s]",
        "corrected [deg/s]",
        "corrected [deg/h]",
        "samples",
    ]
    return (
        "<h2>Mean on still segments</h2><p>What the gyro reads while the vehicle is still: "
        "its drift there, before and after correction.</p>" + _table(head, rows)
    )


def _between_table(summary):
    prefix, metrics = _in_sample(summary)
    between = metrics.get("between_imus") or {}
    if not between:
        return ""
    rows = []
    for name, m in between.items():
        p = prefix + ["between_imus", name]
        rows.append(
            f'<td class="l">{_esc(name)}</td>'
            f"<td>{_num(m['cutoff_hz'], p + ['cutoff_hz'], 'Hz')}</td>"
            + _rate3(m["raw_rms"], p + ["raw_rms"])
            + _rate3(m["corrected_rms"], p + ["corrected_rms"])
        )
    head = [
        "IMU pair.axis",
        "low-pass [Hz]",
        "raw [rad/s]",
        "raw [deg/s]",
        "raw [deg/h]",
        "corrected [rad/s]",
        "corrected [deg/s]",
        "corrected [deg/h]",
    ]
    return (
        "<h2>Between IMUs</h2><p>RMS of the low-passed difference of two IMUs (both see the "
        "same motion, so this is the difference of their drifts).</p>" + _table(head, rows)
    )


def _autopilot_table(summary):
    prefix, metrics = _in_sample(summary)
    bias = metrics.get("autopilot_bias") or {}
    if not bias:
        return ""
    rows = []
    for name, m in bias.items():
        p = prefix + ["autopilot_bias", name]
        rows.append(
            f'<td class="l">{_esc(name)}</td><td class="l">{_esc(m.get("source", ""))}'
            "</td>"
            + _rate3(m["rms_difference"], p + ["rms_difference"])
            + f"<td>{_num(m.get('correlation'), p + ['correlation'], '1')}</td>"
        )
    head = [
        "channel",
        "autopilot estimate",
        "RMS difference [rad/s]",
        "[deg/s]",
        "[deg/h]",
        "correlation",
    ]
    return "<h2>Against the autopilot's own bias estimate</h2>" + _table(head, rows, left=2)


def _validation(summary):
    metrics = summary.get("metrics") or {}
    return metrics.get("validation") if isinstance(metrics.get("validation"), dict) else None


def _validation_section(summary):
    metrics = summary.get("metrics") or {}
    val = _validation(summary)
    if val is None:
        reason = metrics.get("validation_reason")
        if "validation_reason" not in metrics:
            return ""
        return (
            f"<h2>Out-of-sample validation</h2><p>Not available: {_esc(reason or 'not run')}.</p>"
        )
    rows = []
    for i, c in enumerate(val.get("comparisons") or []):
        p = ["metrics", "validation", "comparisons", i]
        rows.append(
            f'<td class="l">{_esc(c.get("imu") or "all")}</td>'
            f"<td>{_num(c.get('horizon_s'), p + ['horizon_s'], 's')}</td>"
            f'<td class="l">{_esc(c.get("metric", ""))}</td>'
            f'<td class="l">{_esc(c.get("baseline", ""))}'
            f"{' (best)' if c.get('best_baseline') else ''}</td>"
            f"<td>{_num(c.get('difference'), p + ['difference'], 'deg')}</td>"
            f"<td>{_num(c.get('ci_low'), p + ['ci_low'], 'deg')}</td>"
            f"<td>{_num(c.get('ci_high'), p + ['ci_high'], 'deg')}</td>"
            f"<td>{_num(c.get('n'), p + ['n'], 'origins')}</td>"
            f'<td class="l">{_esc(c.get("verdict", ""))}</td>'
        )
    head = [
        "IMU",
        "horizon [s]",
        "metric",
        "against",
        "difference [deg]",
        "95% low [deg]",
        "95% high [deg]",
        "origins",
        "verdict",
    ]
    text = (
        f"<h2>Out-of-sample validation</h2><p>Method <code>{_esc(val.get('method'))}"
        f"</code>: attitude dead-reckoned from the corrected gyro over aiding outages, "
        f"against the baselines; models fitted on {_esc(val.get('fitted_on', ''))}. "
        "Difference = RMS error of the method minus that of the baseline (negative: the "
        "correction is better), with its paired 95% interval.</p>"
    )
    return text + (_table(head, rows, left=1) if rows else "<p>No comparison could be scored.</p>")


def _model_table(summary):
    models = (summary.get("models") or {}).get("models") or {}
    rows = []
    for name, m in models.items():
        fitted = m.get("fitted") or {}
        comps = m.get("components") or (m.get("params") or {}).get("components") or ""
        if isinstance(comps, (list, tuple)):
            comps = " + ".join(comps)
        rows.append(
            f'<td class="l">{_esc(name)}</td><td class="l">{_esc(m.get("kind", ""))}</td>'
            f'<td class="l">{_esc(comps)}</td>'
            f"<td>{_num(fitted.get('dt'), ['models', 'models', name, 'fitted', 'dt'], 's')}"
            "</td>"
        )
    if not rows:
        return ""
    return "<h2>Drift models</h2>" + _table(["channel", "model", "terms", "step [s]"], rows, 3)


def _figures(folder, summary):
    out = []
    names = set((summary.get("outputs") or {}).values())
    for name, caption in _FIGURES.items():
        path = os.path.join(folder, name)
        if name not in names or not os.path.isfile(path):
            continue
        with open(path, "rb") as fh:
            data = base64.b64encode(fh.read()).decode("ascii")
        out.append(
            f'<figure><img alt="{_esc(name)}" data-file="{_esc(name)}" '
            f'src="data:image/png;base64,{data}"><figcaption>{_esc(caption)}'
            "</figcaption></figure>"
        )
    if not out:
        return "<h2>Figures</h2><p>This correction was written without plots.</p>"
    return "<h2>Figures</h2>" + "".join(out)


def _facts(summary):
    segs = summary.get("still_segments") or []
    seg_text = ", ".join(f"{a:.1f}-{b:.1f} s" for a, b in segs) or "none"
    return (
        f"<p>Log <code>{_esc(summary.get('input', ''))}</code> "
        f"({_esc(summary.get('log_format', ''))}, SHA-256 <code>"
        f"{_esc(summary.get('sha256', ''))}</code>). Mode <b>{_esc(summary.get('mode', ''))}"
        f"</b>: {_esc(summary.get('mode_reason', ''))}. Still segments: {_esc(seg_text)}."
        "</p>"
    )


def _warnings(summary):
    ws = summary.get("warnings") or []
    if not ws:
        return ""
    return (
        "<h2>Warnings</h2><ul>" + "".join(f'<li class="warn">{_esc(w)}</li>' for w in ws) + "</ul>"
    )


# ------------------------------------------------------------------------------- the page


def _read_summary(folder):
    path = os.path.join(folder, _SUMMARY)
    try:
        with open(path, encoding="utf-8") as fh:
            summary = json.load(fh)
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: not a readable correction summary ({exc})") from None
    if not isinstance(summary, dict) or "mode" not in summary:
        raise InputError(f"{path}: not a driftkf correction summary (no 'mode')")
    return summary


def build_report(folder: str | os.PathLike[str]) -> str:
    """The HTML page of a correction output folder (a string; images embedded).

    Parameters
    ----------
    folder : str or path-like
        What :func:`driftkf.write_correction` wrote: ``summary.json`` and the PNG plots.

    Returns
    -------
    str
    """
    folder = os.fspath(folder)
    summary = _read_summary(folder)
    title = f"driftkf report: {os.path.basename(summary.get('input', '')) or folder}"
    body = (
        f"<h1>{_esc(title)}</h1>"
        + _headline(summary)
        + _facts(summary)
        + _validation_section(summary)
        + _figures(folder, summary)
        + _still_table(summary)
        + _between_table(summary)
        + _autopilot_table(summary)
        + _model_table(summary)
        + _warnings(summary)
        + "<p><small>Every number is read from the correction's <code>summary.json</code>"
        " (rad/s inside; 1 deg/s = 3600 deg/h).</small></p>"
    )
    return (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{_esc(title)}'
        f"</title><style>{_CSS}</style></head><body>{body}</body></html>\n"
    )


def write_report(
    source: str | os.PathLike[str],
    output: str | os.PathLike[str],
    *,
    force: bool = False,
    keep: str | os.PathLike[str] | None = None,
    **correct_kwargs: Any,
) -> dict[str, Any]:
    """Write the report of ``source`` (a log, or a correction output folder) to ``output``.

    Parameters
    ----------
    source : str or path-like
        A log (the correction runs as :func:`driftkf.correct_log` with
        ``correct_kwargs`` and is written by :func:`driftkf.write_correction`)
        or a folder that holds a correction's ``summary.json`` (read as it is).
    output : str or path-like
        The HTML file; written atomically, refused if it exists unless
        ``force``, and never equal to ``source``.
    keep : str or path-like, optional
        With a log: also keep the correction folder there (refused if it
        exists unless ``force``); by default it is a temporary folder.

    Returns
    -------
    dict
        The correction's summary the page was built from.
    """
    source, output = os.fspath(source), os.fspath(output)
    # every output check before the correction runs (not after minutes of work)
    check_output(output, inputs=[source], force=force)
    if keep is not None:
        check_output(keep, inputs=[source, output], force=force, folder=True)
    if is_correction_folder(source):
        if keep is not None:
            raise InputError(
                "keep applies to a log input; this input is already a correction folder"
            )
        atomic_write_text(output, build_report(source), force=force, inputs=[source])
        return _read_summary(source)

    result = correct_log(source, **correct_kwargs)
    if keep is not None:
        write_correction(result, keep, force=force, csv=False)
        atomic_write_text(output, build_report(keep), force=force, inputs=[source])
        return _read_summary(keep)
    with tempfile.TemporaryDirectory(prefix=".driftkf-report-") as tmp:
        folder = os.path.join(tmp, "correction")
        write_correction(result, folder, csv=False)
        atomic_write_text(output, build_report(folder), force=force, inputs=[source])
        return _read_summary(folder)
