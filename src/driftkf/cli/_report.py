"""``driftkf report INPUT -o report.html``: one self-contained HTML page about a log's drift.

INPUT is a log (the correction runs as ``driftkf correct`` would, with the
same model options) or a folder ``driftkf correct`` wrote (read as it is:
nothing is recomputed). See :mod:`driftkf.report` and docs/report.md.
"""

from __future__ import annotations

from .._errors import InputError
from ..correction import FIT_METHODS, REFERENCES, load_models
from ..report import is_correction_folder, write_report

NAME = "report"
HELP = (
    "one self-contained HTML page (figures embedded) with the plain-language drift summary "
    "and the key numbers of a log's correction"
)


def add_arguments(parser):
    parser.add_argument(
        "input",
        metavar="INPUT",
        help="a log (DataFlash .bin/.log, .tlog, .ulg: corrected first) or an "
        "output folder of driftkf correct (read as it is)",
    )
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="HTML",
        help="HTML file to write (refused if it exists, unless --force)",
    )
    parser.add_argument("--force", action="store_true", help="replace existing outputs")
    parser.add_argument(
        "--keep",
        metavar="OUTDIR",
        help="log input: also keep the correction's folder (summary.json, "
        "corrected log, plots) there",
    )
    src = parser.add_mutually_exclusive_group()
    src.add_argument("--model", metavar="FILE", help="log input: drift models, as for correct")
    src.add_argument(
        "--fit",
        choices=FIT_METHODS,
        default="gm",
        help="log input: fit the models on the log's still segments (default gm), as for correct",
    )
    parser.add_argument(
        "--average",
        type=int,
        default=1,
        metavar="N",
        help="log input, with --fit: block-average N samples, as for correct",
    )
    parser.add_argument(
        "--reference",
        choices=REFERENCES,
        default="auto",
        help="log input: attitude reference, as for correct",
    )
    parser.add_argument(
        "--causal",
        action="store_true",
        help="log input: filtered instead of smoothed drift, as for correct",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar and no report")


def run(args):
    if args.average < 1:
        raise InputError("--average must be at least 1")
    kwargs = {}
    if not is_correction_folder(args.input):
        models = load_models(args.model) if args.model else None
        kwargs = {
            "models": models,
            "fit": None if models is not None else args.fit,
            "average": args.average,
            "reference": args.reference,
            "causal": args.causal,
            "progress": not args.quiet,
        }
    summary = write_report(args.input, args.output, force=args.force, keep=args.keep, **kwargs)
    if not args.quiet:
        print(f"{summary.get('input')}: {summary.get('mode')} mode; wrote {args.output}")
    return 0
