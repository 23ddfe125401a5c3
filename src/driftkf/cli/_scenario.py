"""``driftkf scenario run FILE...``: simulate scenarios and compare drift estimators."""

from .._errors import InputError
from .._output import json_ready
from ..scenarios import RealDataMissing, format_ratio, run_scenario
from ._common import print_json

NAME = "scenario"
HELP = "run simulated scenarios (scenarios/*.toml) and compare drift estimators against the truth"


def add_arguments(parser):
    sub = parser.add_subparsers(dest="scenario_command", metavar="ACTION")
    sub.required = True
    run = sub.add_parser(
        "run",
        help="simulate, fit on the calibration segment, filter, report",
        description="Simulate each scenario over its runs, fit every estimator's "
        "drift model on its calibration segment, run the attitude filter and "
        "report drift, attitude and forecast errors against the truth, pooled "
        "over the runs, with paired ratios and 95%% run-bootstrap intervals.",
    )
    run.add_argument("files", nargs="+", metavar="FILE", help="scenario .toml file(s)")
    run.add_argument(
        "--estimators",
        help="comma-separated subset (none,constant,rw,rw-default,"
        "arima,wavelet-ar,noise,oracle,oracle-exact)",
    )
    run.add_argument(
        "--runs", type=int, help="Monte-Carlo runs (default: the file's estimation.runs)"
    )
    run.add_argument(
        "--seed",
        type=int,
        help="first seed (default: the file's seed); runs use seed .. seed + runs - 1",
    )
    run.add_argument("--json", action="store_true", help="print one JSON object")
    run.add_argument(
        "--markdown",
        action="store_true",
        help="print one Markdown table: every scenario x estimator",
    )


def run(args):
    est = (
        None
        if not args.estimators
        else [e.strip() for e in args.estimators.split(",") if e.strip()]
    )
    if args.runs is not None and args.runs < 1:
        raise InputError(f"--runs must be >= 1, got {args.runs}")
    if args.seed is not None and args.seed < 0:
        raise InputError(f"--seed must be >= 0, got {args.seed}")
    reports, skipped = [], []
    for f in args.files:
        try:
            reports.append(run_scenario(f, estimators=est, runs=args.runs, seed=args.seed))
        except RealDataMissing as exc:
            if len(args.files) == 1:
                raise
            skipped.append(str(exc))
    if args.json:
        print_json({"scenarios": [json_ready(r.to_dict()) for r in reports], "skipped": skipped})
    elif args.markdown:
        print(markdown_table(reports))
    else:
        print("\n\n".join(r.table() for r in reports))
    for s in skipped:
        print(f"skipped: {s}")
    return 0


def markdown_table(reports):
    """Scenario x estimator table: pooled RMSEs and the paired ratios with 95 % intervals."""
    lines = [
        "| scenario (runs) | estimator | att RMSE deg | in outages | drift RMSE deg/h "
        "| att / oracle-exact [95% CI] | in outages / rw [95% CI] |",
        "|---|---|---|---|---|---|---|",
    ]
    for rep in reports:
        for r in rep.results:
            head = f"| {rep.name} ({rep.runs}) | {r['estimator']} |"
            if not r.get("ok"):
                lines.append(f"{head} not run: {r.get('error', '')} |||||")
                continue
            lines.append(
                f"{head} {r['att_rmse_deg']:.3f} | {r['att_rmse_in_outage_deg']:.3f} | "
                f"{r['drift_rmse_degh']:.1f} | {format_ratio(r.get('vs_oracle_exact'))} | "
                f"{format_ratio(r.get('vs_rw_in_outage'))} |"
            )
    return "\n".join(lines)
