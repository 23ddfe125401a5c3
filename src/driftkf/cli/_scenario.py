"""``driftkf scenario run FILE...``: simulate scenarios and compare drift estimators."""

from .._output import json_ready
from ._common import print_json

NAME = "scenario"
HELP = "run simulated scenarios (scenarios/*.toml) and compare drift estimators against the truth"


def add_arguments(parser):
    sub = parser.add_subparsers(dest="scenario_command", metavar="ACTION")
    sub.required = True
    run = sub.add_parser("run", help="simulate, fit on the calibration segment, filter, report",
                         description="Simulate each scenario, fit every estimator's drift model on "
                         "its calibration segment, run the attitude filter and report drift, "
                         "attitude and forecast errors against the truth.")
    run.add_argument("files", nargs="+", metavar="FILE", help="scenario .toml file(s)")
    run.add_argument("--estimators", help="comma-separated subset (none,constant,rw,rw-default,"
                     "arima,wavelet-ar,noise,oracle)")
    run.add_argument("--json", action="store_true", help="print one JSON object")
    run.add_argument("--markdown", action="store_true",
                     help="print one Markdown table: every scenario x estimator")


def run(args):
    from ..scenarios import run_scenario
    est = None if not args.estimators else [e.strip() for e in args.estimators.split(",") if e.strip()]
    reports = [run_scenario(f, estimators=est) for f in args.files]
    if args.json:
        print_json({"scenarios": [json_ready(r.to_dict()) for r in reports]})
    elif args.markdown:
        print(markdown_table(reports))
    else:
        print("\n\n".join(r.table() for r in reports))
    return 0




def markdown_table(reports):
    """Scenario x estimator table: attitude RMSE (all / in outages), drift RMSE, forecast RMSE."""
    lines = ["| scenario | estimator | att RMSE deg | in outages | outside | drift RMSE deg/h "
             "| k-step forecast RMSE deg/h (k) | error at outage ends deg |",
             "|---|---|---|---|---|---|---|---|"]
    for rep in reports:
        for r in rep.results:
            if not r.get("ok"):
                lines.append(f"| {rep.name} | {r['estimator']} | not run: {r.get('error', '')} |||||||")
                continue
            ends = ", ".join(f"{e:.2f}" for e in r["outage_end_err_deg"])
            lines.append(f"| {rep.name} | {r['estimator']} | {r['att_rmse_deg']:.3f} | "
                         f"{r['att_rmse_in_outage_deg']:.3f} | {r['att_rmse_outside_deg']:.3f} | "
                         f"{r['drift_rmse_degh']:.1f} | {r['forecast_rmse_degh']:.1f} "
                         f"({rep.forecast_steps}) | {ends} |")
    return "\n".join(lines)
